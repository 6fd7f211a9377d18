"""PCG: Partitioned Cubes Gaiting foothold planning for 3-limb spider robots in planar tunnels.

The public API: :func:`plan` turns a :class:`PlanInput` (walls, friction, robot radius, start and
target postures, :class:`PlanOptions`) into a :class:`PlanOutput`: a gait with a
:class:`Certificate`, a :class:`Proof` that none exists, or :class:`Undecided`. Bad input raises
:class:`InvalidRequest` (or :class:`InfeasiblePosture`) naming the field; every error the
planner raises on purpose is a :class:`PCGError`.

Importing ``pcg`` is cheap: the solvers (cvxpy, HiGHS) load on the first call of :func:`plan`.

Examples
--------
Plan the packaged "straight" example, a vertical corridor 80 wide (``certify="off"`` skips
the lower bound that comes with a gait by default):

>>> import json
>>> from importlib.resources import files
>>> import numpy as np
>>> import pcg
>>> doc = json.loads(files("pcg.examples").joinpath("straight.json").read_text())
>>> walls = np.array([[w["start"], w["end"]] for w in doc["tunnel"]["walls"]], dtype=float)
>>> walls.shape
(2, 2, 2)
>>> problem = pcg.PlanInput(
...     walls,
...     friction=doc["friction"],
...     robot_radius=doc["robot_radius"],
...     start=np.array(doc["start"], dtype=float),
...     target=np.array(doc["target"], dtype=float),
...     options=pcg.PlanOptions(certify="off"),
... )
>>> out = pcg.plan(problem)
>>> out.status, out.exchanges
('found', 10)
>>> len(out.steps), out.steps[0].moved_limb, out.steps[1].moved_limb in (1, 2, 3)
(11, None, True)
>>> out.steps[-1].walls, out.steps[-1].footholds.tolist()
((1, 2, 2), [30.0, 560.0, 580.0])

Bad input raises an error naming the field; here all three limbs stand on wall 1, so no
pair of them is braced:

>>> pcg.plan(pcg.PlanInput(walls, 0.5, 60.0, np.array([100.0, 150, 200]), problem.target))
Traceback (most recent call last):
    ...
pcg.errors.InfeasiblePosture: start: not a gait-feasible posture: it needs two braced ...
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .errors import (
    Cancelled,
    InfeasiblePosture,
    InvalidRequest,
    PCGError,
    ProblemTooLarge,
    SolverFailure,
)
from .model import (
    Certificate,
    PlanInput,
    PlanOptions,
    PlanOutput,
    ProgressCallback,
    Proof,
    Undecided,
)

if TYPE_CHECKING:
    from .pipeline import Mapper

__version__ = "0.1.0"

__all__ = [
    "plan",
    "PlanInput",
    "PlanOptions",
    "PlanOutput",
    "Certificate",
    "Proof",
    "Undecided",
    "PCGError",
    "InvalidRequest",
    "InfeasiblePosture",
    "ProblemTooLarge",
    "SolverFailure",
    "Cancelled",
]


def plan(
    problem: PlanInput,
    progress: ProgressCallback | None = None,
    mapper: Mapper | None = None,
) -> PlanOutput:
    """Plan a 3-2-3 gait from ``problem.start`` to ``problem.target``.

    Parameters
    ----------
    problem : PlanInput
        The tunnel, the robot and the two postures; lengths in the walls' unit.
    progress : callable, optional
        Called as ``progress(stage, fraction)`` while the stages run ("cells", "cubes",
        "graph", "search", "certify", "done"); raising from it (e.g. :class:`Cancelled`)
        stops the plan.
    mapper : callable, optional
        ``mapper(fn, args_list)`` returning ``[fn(*args) for args in args_list]``, computed
        anywhere (a process pool, a cluster): the cell work units are then split into
        ``4 * problem.options.workers`` chunks and handed to it. Without one, everything runs
        in this process. The plan does not depend on where the cells were solved.

    Returns
    -------
    PlanOutput
        ``status`` "found" with the gait's ``steps`` (and a ``certificate`` unless
        ``options.certify`` is "off"), "no_path" with a ``proof``, or "undecided" with its
        reason; without a gait, a ``diagnosis`` too.

    Raises
    ------
    InvalidRequest
        A field is malformed or out of range (``InfeasiblePosture`` for a start or target
        that is not gait-feasible).
    ProblemTooLarge
        The full arrangement was asked for past its size limits.
    Cancelled
        Raised by ``progress``.

    See Also
    --------
    pcg.pipeline.plan : the pipeline this calls.
    """
    from .pipeline import plan as run

    return run(problem, progress, mapper)
