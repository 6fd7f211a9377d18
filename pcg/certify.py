"""Certified answers: refine the outer cover (pcg.outer) for a lower bound or a proof of no path.

Each level halves the cover's cells, starting at R/4; every level's fewest moves is a lower bound
on every gait (so the best bound is the largest over levels), and a level that disconnects S from
T proves that no gait exists. Refinement stops when the bound meets the gait found (optimal),
when a level proves no path, or when the next level would not fit the budget: its boxes are
estimated from its cell pairs before it is built, and its time from the last level's time per
estimated box.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .model import Certificate, Proof
from .outer import CoverResult, outer_cover
from .tunnel import Tunnel

COVER_FIRST_FRACTION = 1 / 4  # first cover: cells of at most R/4
COVER_MAX_LEVELS = 9
MIN_BUDGET_SECONDS = 0.05
RATE_MARGIN = 1.5  # a level this cheap is always worth running


@dataclass
class CoverOutcome:
    """What the refinement found: the best bound (None if never connected), the level that
    proved no path (None if none did), why it stopped, and every level."""

    lower_bound: int | None = None
    resolution: float = 0.0
    proof: CoverResult | None = None
    stopped: str = ""
    levels: list[CoverResult] = field(default_factory=list)
    seconds: float = 0.0

    def certificate(self, exchanges: int) -> Certificate | None:
        if self.lower_bound is None:
            return None
        return Certificate(self.lower_bound, self.lower_bound >= exchanges, self.resolution)

    def as_proof(self) -> Proof | None:
        level = self.proof
        if level is None:
            return None
        return Proof(
            "disconnected",
            level.resolution,
            level.boxes,
            tuple(w + 1 for w in level.reached_walls),
            level.reached_lower,
            level.reached_upper,
            level.reached_box_walls,
        )

    def history(self) -> list[dict[str, object]]:
        return [
            {
                "cell": c.resolution,
                "boxes": c.boxes,
                "lower_bound": c.lower_bound,
                "disconnected": c.disconnected,
                "over_budget": c.over_budget,
                "seconds": round(c.seconds, 4),
            }
            for c in self.levels
        ]


def refine_cover(
    tunnel: Tunnel,
    mu: float,
    radius: float,
    start: np.ndarray,
    start_walls,
    target: np.ndarray,
    *,
    exchanges: int | None,
    budget_seconds: float,
    max_boxes: int,
    previous: CoverOutcome | None = None,
) -> CoverOutcome:
    """Refine the cover until optimal (bound >= ``exchanges``), disconnected, or out of budget.

    ``previous`` continues an earlier refinement (its levels are kept, its budget is not)."""
    out = previous or CoverOutcome()
    if out.proof is not None:
        return out
    spent = 0.0
    h = out.levels[-1].resolution / 2 if out.levels else COVER_FIRST_FRACTION * radius
    for _ in range(COVER_MAX_LEVELS - len(out.levels)):
        if exchanges is not None and out.lower_bound is not None and out.lower_bound >= exchanges:
            out.stopped = "optimal"
            return out
        # The next level's time is predicted from its estimated boxes at the last level's rate,
        # with a margin: finer levels cost somewhat more per box (measured up to 1.5x).
        last = out.levels[-1] if out.levels else None
        rate = RATE_MARGIN * last.seconds / max(1, last.estimate) if last else 0.0
        left = max(budget_seconds, MIN_BUDGET_SECONDS) - spent
        level = outer_cover(
            tunnel, mu, radius, start, start_walls, target, h, max_boxes, left, rate
        )
        spent += level.seconds
        out.seconds += level.seconds
        if level.over_budget is not None:
            out.stopped = level.over_budget
            return out
        out.levels.append(level)
        if level.disconnected:
            out.proof = level
            out.stopped = "disconnected"
            return out
        if level.lower_bound is not None and (
            out.lower_bound is None or level.lower_bound > out.lower_bound
        ):
            out.lower_bound, out.resolution = level.lower_bound, level.resolution
        h /= 2
    if exchanges is not None and out.lower_bound is not None and out.lower_bound >= exchanges:
        out.stopped = "optimal"
    else:
        out.stopped = "max_levels"
    return out


def budget_for(mode: str, planning_seconds: float, found: bool, time_left: float | None) -> float:
    """Seconds the certificate may take: as much again as planning for a bound ("bound"), more
    when no gait was found (a proof or an honest "undecided" is the whole answer then), as
    much as the time limit allows for "optimal"."""
    if mode == "optimal":
        budget = float("inf")
    elif found:
        budget = planning_seconds
    else:
        budget = max(2.0 * planning_seconds, 1.0)
    if time_left is not None:
        budget = min(budget, max(0.0, time_left))
    return budget
