"""Explicit conversions between the contract's JSON models and the planner's data types.

``request_to_input`` turns a validated :class:`PlanRequest` into a :class:`pcg.model.PlanInput`,
enforcing the deployment's size limits (:mod:`schemas.limits`); ``output_to_result`` turns a
:class:`pcg.model.PlanOutput` into the contract's :class:`PlanResult`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from pcg.model import PlanInput, PlanOutput, Stats, Step
from schemas.limits import RequestLimits, check_limits, plan_options
from schemas.request import PlanRequest
from schemas.result import PlanResult

__all__ = ["RequestLimits", "check_limits", "jsonable", "output_to_result", "request_to_input"]


def request_to_input(
    req: PlanRequest, limits: RequestLimits | None = None, workers: int = 1
) -> PlanInput:
    """Convert a validated request into the planner's input.

    Returns a PlanInput whose ``walls`` is an (n, 2, 2) float array and ``start``/``target``
    (3,) float arrays. ``workers`` is PlanOptions.workers: the service keeps 1 (its jobs are its
    unit of parallelism), the CLI passes its ``--workers``. Raises InvalidRequest when
    ``limits`` are exceeded (the geometry itself is validated by the planner).
    """
    limits = limits or RequestLimits()
    check_limits(req, limits)
    walls = np.array([[w.start, w.end] for w in req.tunnel.walls], dtype=float).reshape(-1, 2, 2)
    options = plan_options(req, limits, workers)
    return PlanInput(
        walls=walls,
        friction=float(req.friction),
        robot_radius=float(req.robot_radius),
        start=np.array(req.start, dtype=float),
        target=np.array(req.target, dtype=float),
        cubes_per_cell=req.cubes_per_cell,
        options=options,
        start_walls=req.start_walls,
        target_walls=req.target_walls,
    )


def output_to_result(output: PlanOutput) -> PlanResult:
    """The plan result of a pipeline output, validated against the contract's model.

    Walls and limbs in ``Step`` are already 1-based. ``.model_dump(mode="json")`` gives the
    JSON document (what ``pcg plan`` prints and the service stores).
    """
    return PlanResult.model_validate(
        {
            "status": output.status,
            "exchanges": output.exchanges,
            "steps": [_step(step) for step in output.steps],
            "stats": _stats(output.stats),
            "diagnosis": (
                jsonable(dataclasses.asdict(output.diagnosis))
                if output.diagnosis is not None
                else None
            ),
            "certificate": _certificate(output),
            "proof": _proof(output),
            "undecided": _undecided(output),
        }
    )


def _certificate(output: PlanOutput) -> dict[str, Any] | None:
    c = output.certificate
    if c is None:
        return None
    return {
        "lower_bound": int(c.lower_bound),
        "optimal": bool(c.optimal),
        "resolution": float(c.resolution),
    }


def _proof(output: PlanOutput) -> dict[str, Any] | None:
    p = output.proof
    if p is None:
        return None
    return {
        "kind": p.kind,
        "resolution": float(p.resolution),
        "boxes": int(p.boxes),
        "reached_walls": [int(w) for w in p.reached_walls],
    }


def _undecided(output: PlanOutput) -> dict[str, Any] | None:
    u = output.undecided
    if u is None:
        return None
    bound = None if u.lower_bound is None else int(u.lower_bound)
    return {"reason": u.reason, "lower_bound": bound, "message": u.message}


def _step(step: Step) -> dict[str, Any]:
    return {
        "footholds": [float(v) for v in np.asarray(step.footholds, dtype=float).reshape(3)],
        "points": np.asarray(step.points, dtype=float).reshape(3, 2).tolist(),
        "walls": [int(w) for w in step.walls],
        "moved_limb": None if step.moved_limb is None else int(step.moved_limb),
        "segments": np.asarray(step.segments, dtype=float).reshape(3, 2).tolist(),
    }


def _stats(stats: Stats) -> dict[str, Any]:
    return {
        "cells": int(stats.cells),
        "convex_sets": int(stats.convex_sets),
        "cubes": int(stats.cubes),
        "subcubes": int(stats.subcubes),
        "graph_nodes": int(stats.graph_nodes),
        "graph_edges": int(stats.graph_edges),
        "seconds": {str(k): float(v) for k, v in stats.seconds.items()},
        "mode": str(stats.mode),
        "detail": jsonable(stats.detail),
    }


def jsonable(value: Any) -> Any:
    """``value`` with numpy scalars/arrays, tuples and sets turned into JSON values.

    Non-finite floats become None (JSON has no NaN), so the result always serialises strictly.
    """
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (list, tuple, set, frozenset)):
        return [jsonable(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        return f if math.isfinite(f) else None
    if value is None or isinstance(value, str):
        return value
    return str(value)
