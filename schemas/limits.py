"""The limits a plan request must respect, defined once for the CLI and the HTTP service.

Two kinds (docs/contract.md has them in one table):

- Magnitudes, fixed by what float64 geometry resolves (their reasons are in
  :mod:`pcg.validate`): wall coordinates, ``robot_radius`` and ``friction`` have upper bounds in
  the request's schema (``schemas.request``, 422 naming the exact field), and the planner's own
  input checks (``pcg.validate``) refuse the same values and the relative ones (the length scale
  against the tunnel's extent) whoever calls it.
- Sizes and budgets (:class:`RequestLimits`). The planner's budgets (boxes, states, sub-cubes,
  time) and the cap on an integer ``cubes_per_cell`` are :data:`PLANNER_LIMITS`, all that
  ``pcg plan``, ``check`` and ``margin`` apply on the user's own machine. The deployment limits
  (walls, request body size) are the service's alone: :data:`DEFAULT_LIMITS` adds them, and the
  ``PCG_*`` settings (``service.settings``) start from these constants and may change them.

Importing this module loads neither FastAPI nor a solver.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from pcg.bounds import (
    MAX_COORDINATE,
    MAX_FRICTION,
    MAX_ROBOT_RADIUS,
    MIN_LENGTH_SCALE,
    MIN_SCALE_FRACTION,
)
from pcg.errors import InvalidRequest
from pcg.model import PlanOptions
from schemas.request import PlanRequest

__all__ = [
    "DEFAULT_LIMITS",
    "JOB_TIMEOUT",
    "MAX_BODY_BYTES",
    "MAX_COORDINATE",
    "MAX_CUBES_PER_CELL",
    "MAX_FRICTION",
    "MAX_ROBOT_RADIUS",
    "MAX_WALLS",
    "MIN_LENGTH_SCALE",
    "MIN_SCALE_FRACTION",
    "PLANNER_LIMITS",
    "TIME_BUDGET_SHARE",
    "RequestLimits",
    "body_too_large",
    "check_body_size",
    "check_limits",
    "check_time_budget",
    "plan_options",
]

MAX_BODY_BYTES = 1_048_576
"""Largest request document in bytes (HTTP: 413; CLI: exit 2)."""
MAX_WALLS = 600
"""Most walls in ``tunnel.walls`` a service accepts by default (``PCG_MAX_WALLS``; the command
line has no wall limit): what a job plans inside its timeout with the default budgets
(``benchmarks/long_tunnels.py --as-job``: the generated 600-wall tunnel in 122 s on a loaded
2-core machine, 1.3 GB; at 700 walls and more the box budgets leave the answer undecided)."""
MAX_CUBES_PER_CELL = 64
"""Largest integer ``cubes_per_cell`` (the paper's p); ``"auto"`` is always allowed."""
JOB_TIMEOUT = 600.0
"""Wall-clock seconds a service job may run (``PCG_JOB_TIMEOUT``)."""
TIME_BUDGET_SHARE = 0.8
"""The planner's time budget is this share of the job timeout: certification stops refining in
time for the plan to finish within the job's limit."""


@dataclass(frozen=True)
class RequestLimits:
    """Size limits and budgets a deployment puts on requests (None: unlimited, or the planner's
    own default for the PlanOptions fields).

    max_body_bytes : largest request document; max_walls : most walls in ``tunnel.walls``;
    max_cubes_per_cell : largest integer ``cubes_per_cell``; max_subcubes, max_grid_boxes,
    max_states, time_budget : passed to :class:`pcg.model.PlanOptions` (seconds for the budget).
    """

    max_body_bytes: int | None = None
    max_walls: int | None = None
    max_cubes_per_cell: int | None = None
    max_subcubes: int | None = None
    max_grid_boxes: int | None = None
    max_states: int | None = None
    time_budget: float | None = None


PLANNER_LIMITS = RequestLimits(
    max_cubes_per_cell=MAX_CUBES_PER_CELL,
    max_subcubes=PlanOptions.max_subcubes,
    max_grid_boxes=PlanOptions.max_grid_boxes,
    max_states=PlanOptions.max_states,
    time_budget=TIME_BUDGET_SHARE * JOB_TIMEOUT,
)
"""What ``pcg plan``, ``check`` and ``margin`` enforce: the planner's budgets (``--time-budget``
and ``--budget NAME=N`` change them) and the integer ``cubes_per_cell`` cap, no walls or body
size limit (a long tunnel is the user's machine's business)."""

DEFAULT_LIMITS = dataclasses.replace(
    PLANNER_LIMITS, max_body_bytes=MAX_BODY_BYTES, max_walls=MAX_WALLS
)
"""What the service enforces with its default settings."""


def body_too_large(max_bytes: int) -> str:
    """The reason given for a request document over ``max_bytes`` (HTTP 413 and the CLI)."""
    return f"request body is larger than the limit of {max_bytes} bytes"


def check_body_size(size: int, limits: RequestLimits) -> None:
    """Raise :class:`InvalidRequest` (field ``request``) when a document of ``size`` bytes is
    over ``limits.max_body_bytes``."""
    if limits.max_body_bytes is not None and size > limits.max_body_bytes:
        raise InvalidRequest(
            "request", f"{body_too_large(limits.max_body_bytes)}, got {size} bytes"
        )


def check_time_budget(seconds: float) -> None:
    """Raise :class:`InvalidRequest` (field ``time_budget``) unless ``seconds`` is a positive,
    finite plan time budget (``pcg plan --time-budget``)."""
    if not (math.isfinite(seconds) and seconds > 0):
        raise InvalidRequest(
            "time_budget", f"must be a positive, finite number of seconds, got {seconds:g}"
        )


def check_limits(req: PlanRequest, limits: RequestLimits) -> None:
    """Raise :class:`InvalidRequest` naming the field when ``req`` exceeds ``limits``."""
    n_walls = len(req.tunnel.walls)
    if limits.max_walls is not None and n_walls > limits.max_walls:
        raise InvalidRequest(
            "tunnel.walls", f"at most {limits.max_walls} walls are allowed, got {n_walls}"
        )
    p = req.cubes_per_cell
    if (
        isinstance(p, int)
        and limits.max_cubes_per_cell is not None
        and p > limits.max_cubes_per_cell
    ):
        raise InvalidRequest(
            "cubes_per_cell",
            f"at most {limits.max_cubes_per_cell} cubes per cell are allowed, got {p}; "
            'use "auto" to let the planner choose',
        )


def plan_options(req: PlanRequest, limits: RequestLimits, workers: int) -> PlanOptions:
    """The planner's options for ``req`` under ``limits`` (unset budgets keep the defaults)."""
    defaults = PlanOptions()
    return PlanOptions(
        min_segment_fraction=req.min_segment_fraction,
        arrangement=req.arrangement,
        certify=req.certify,
        max_subcubes=limits.max_subcubes or defaults.max_subcubes,
        max_grid_boxes=limits.max_grid_boxes or defaults.max_grid_boxes,
        max_states=limits.max_states or defaults.max_states,
        time_budget=limits.time_budget,
        workers=workers,
    )
