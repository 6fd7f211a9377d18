"""The planner's error hierarchy: every error names the input field at fault and why."""

from __future__ import annotations


class PCGError(Exception):
    """Base class of every error the planner raises on purpose."""


class InvalidRequest(PCGError):
    """An input field is malformed or out of range.

    Attributes
    ----------
    field : str
        Dotted path of the offending field, e.g. ``"tunnel.walls[2]"``.
    reason : str
        What is wrong with it, phrased so that a user can fix it.
    """

    def __init__(self, field: str, reason: str) -> None:
        super().__init__(f"{field}: {reason}")
        self.field = field
        self.reason = reason


class InfeasiblePosture(InvalidRequest):
    """The start or target posture is not a gait-feasible 3-limb posture."""


class ProblemTooLarge(PCGError):
    """A stage would exceed a configured size limit (e.g. the full sub-cube arrangement).

    Attributes
    ----------
    what : str
        What would have been built, e.g. ``"the full sub-cube graph"``.
    size : int
        Its estimated number of elements.
    limit : int
        The limit it exceeds.
    budget : str
        The PlanOptions field that holds the limit (e.g. ``"max_subcubes"``), so that a caller
        can say how to raise it.
    """

    def __init__(self, what: str, size: int, limit: int, hint: str, budget: str = "") -> None:
        super().__init__(
            f"{what} would have {size:,} elements, over the limit of {limit:,}"
            f"{f' ({budget})' if budget else ''}; {hint}"
        )
        self.what = what
        self.size = size
        self.limit = limit
        self.budget = budget


class SolverFailure(PCGError):
    """A convex program could not be solved reliably."""


class Cancelled(PCGError):
    """The caller asked the pipeline to stop (raised from a progress callback)."""
