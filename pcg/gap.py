"""Closing the gap between a gait and its bound: corridor-driven refinement of both covers.

After the automatic mode found a gait of K exchanges and the outer cover bounded every gait
from below, a shorter gait can only pass through the corridor (pcg.corridor): the cover
boxes with moves from S plus moves to T of at most K - 1. So the two covers are refined in
turn, each where the other says it matters:

- the inner grid is refined inside the corridor only (its cells finer each round), searched
  for a gait of fewer than K exchanges; a shorter gait shrinks the corridor;
- the outer cover gets one more level, pruned to the corridor of the shortest gait known,
  which raises the bound (or leaves it).

It stops when the gait meets the bound (``optimal``), when a budget would be exceeded
(``box_budget``: the inner boxes, the boxes alive at once, or the cover's next level;
``time_budget``), when a finer inner level reaches no corridor box the coarser one did not
(``no_new_boxes``), or at the cover's last level (``max_levels``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from . import auto
from .certify import CoverLevel, CoverOutcome
from .corridor import Corridor
from .gridclock import GridClock, LevelOutOfTime

# The thin sets' cells of an inner level of cells h are those a level of NEEDS_RATIO * h
# asks for: finer ones multiply the boxes (measured on the paper example: 0.8 against 1.3
# million boxes at the cells that find its shortest gait) and find the same gaits.
NEEDS_RATIO = 8.0
MAX_ROUNDS = 8
GAP_MIN_BOXES = 2_000_000  # "bound" may always enumerate this many inner boxes
GAP_PLANNER_FACTOR = 2  # and twice what the planner's levels enumerated


@dataclass
class GapOutcome:
    """The gait to return (``chosen``), the cover, why the refinement stopped, its rounds,
    and the shortest gait found that misses the footpad tolerance (exchanges, narrowest
    segment), if it is shorter than the returned one."""

    chosen: auto._Attempt
    cover: CoverOutcome
    stopped: str
    rounds: list[dict[str, object]] = field(default_factory=list)
    narrower: tuple[int, float] | None = None

    def detail(self) -> dict[str, object]:
        out: dict[str, object] = {"stopped": self.stopped, "rounds": self.rounds}
        if self.narrower is not None:
            out["shorter_gait_below_tolerance"] = {
                "exchanges": self.narrower[0],
                "narrowest_segment": self.narrower[1],
            }
        return out


def close_gap(
    run: auto.AutoRun,
    cover: CoverOutcome,
    next_cover_level: Callable[[int, CoverOutcome], CoverOutcome],
    inner_box_budget: int,
    clock: GridClock,
) -> GapOutcome:
    """Refine ``run``'s gait and ``cover``'s bound towards each other (see the module).
    ``next_cover_level(exchanges, cover)`` refines the cover by at most one level for the
    shortest gait known; ``inner_box_budget`` bounds the inner boxes of all rounds. A round
    also keeps the boxes alive at once within ``max_grid_boxes`` (the planner's own bound on
    memory): its boxes and those of the levels still held (the planner's chosen level, for
    the output, and the shortest corridor gait's) at most that many."""
    best = run.chosen
    alive_limit = run.levels.problem.options.max_grid_boxes
    assert best.path is not None
    tolerance = run.tolerance * (1 - 1e-6)
    known = best.exchanges  # the shortest gait found, whatever its segments' widths
    # The first inner level's cells are at most half the planner's: the planner's level
    # searched the whole tunnel at its cells, and a corridor level of the cover's cells (3/4
    # of the planner's on the paper example, the bend and winding30 and 60) found no shorter
    # gait on any of them (its boxes cost 13% of winding60's plan).
    first_cell = best.h / 2
    cell = math.inf
    out = GapOutcome(best, cover, "")
    spent = 0
    previous: tuple[int, np.ndarray] | None = None  # cover level and touched cover boxes
    last: tuple[int, float] | None = None  # the last round's boxes and corridor volume
    # The corridor is kept while its cover level and the gait it shortens stay the same.
    corridor: Corridor | None = None
    corridor_of: tuple[CoverLevel | None, int] = (None, 0)
    for _ in range(MAX_ROUNDS):
        if out.cover.lower_bound is not None and out.cover.lower_bound >= out.chosen.exchanges:
            out.stopped = "optimal"
            return out
        level = out.cover.levels[-1] if out.cover.levels else None
        if level is None or level.grid is None:
            out.stopped = out.cover.stopped or "max_levels"
            return out
        if corridor is None or corridor_of[0] is not level or corridor_of[1] != known:
            corridor, corridor_of = Corridor.of(level, known), (level, known)
        cell = min(cell, level.resolution)
        while cell > first_cell:
            cell /= 2
        needs = run.levels.needs(NEEDS_RATIO * cell, best.floor)
        inner = corridor.inner_grid(cell, needs, best.floor)
        # The boxes to expect, from the last round's density of boxes in its corridor's volume
        # (a level that would not fit is not enumerated: the budget counts boxes, not time).
        volume = corridor.boxes * (level.resolution / cell) ** 3
        held = _boxes_held(run.chosen, out.chosen)
        room = min(inner_box_budget - spent, alive_limit - held)
        if room <= 0 or (last is not None and last[0] * volume / last[1] > room):
            out.rounds.append(_round(level, corridor, cell, None, None))
            out.stopped = "box_budget"
            return out
        t0 = time.perf_counter()
        try:
            attempt, boxes = auto.corridor_attempt(
                run.levels,
                inner,
                best.floor,
                run.stats,
                room,
                known,
                clock.check,
                alive_limit - held,
            )
        except LevelOutOfTime:
            out.stopped = "time_budget"
            return out
        found = attempt.exchanges if attempt.path is not None else None
        out.rounds.append(_round(level, corridor, attempt.h, boxes, found))
        out.rounds[-1]["seconds"] = round(time.perf_counter() - t0, 4)
        if boxes is None:
            out.stopped = "box_budget"
            return out
        spent += boxes
        last = (boxes, volume)
        touched = inner.touched(auto.reached_boxes(attempt))
        if found is not None and found < known:
            known = found
            if attempt.narrowest >= tolerance or out.chosen.narrowest < tolerance:
                out.chosen = attempt
                out.narrower = None
            else:
                out.narrower = (found, attempt.narrowest)
        elif previous is not None and not _new_boxes(out.cover, previous, touched):
            out.stopped = "no_new_boxes"
            return out
        previous = (len(out.cover.levels), touched)
        cell = min(cell, attempt.h) / 2
        del attempt
        if out.cover.lower_bound is None or out.cover.lower_bound < known:
            out.cover = next_cover_level(known, out.cover)
    out.stopped = "max_rounds"
    return out


def _boxes_held(*attempts: auto._Attempt) -> int:
    """Boxes of the distinct levels the attempts hold (an attempt without its level: none)."""
    held = {id(a): a.boxes for a in attempts if a.boxes is not None}
    return sum(int(boxes.index.shape[0]) for boxes in held.values())


def _round(
    level: CoverLevel, corridor: Corridor, cell: float, boxes: int | None, found: int | None
) -> dict[str, object]:
    """One round's figures (``stats.detail.gap.rounds``); ``found``: the exchanges of the
    corridor's gait (None: none), ``boxes`` None: over the budget."""
    return {
        "cover_cell": level.resolution,
        "corridor_boxes": corridor.boxes,
        "cell": cell,
        "boxes": boxes,
        "exchanges": found,
    }


def _new_boxes(cover: CoverOutcome, previous: tuple[int, np.ndarray], touched: np.ndarray) -> bool:
    """Whether ``touched`` (cover-box keys of the cover's last level) holds a box outside the
    boxes ``previous`` touched (at its own, coarser or equal, level)."""
    then, before = previous
    depth = len(cover.levels)
    n = _cells_at(cover.levels[depth - 1])
    triples = np.stack([touched // (n * n), touched // n % n, touched % n], axis=1)
    for k in range(depth - 1, then - 1, -1):
        triples = _parents(cover.levels[k], cover.levels[k - 1], triples)
    m = _cells_at(cover.levels[then - 1])
    keys = (triples[:, 0] * m + triples[:, 1]) * m + triples[:, 2]
    return bool(np.setdiff1d(keys, before).size)


def _cells_at(level: CoverLevel) -> np.int64:
    """Cover cells of a level: its regular cells and the three point cells."""
    assert level.counts is not None
    return np.int64(int(level.counts.sum()) + 3)


def _parents(fine: CoverLevel, coarse: CoverLevel, triples: np.ndarray) -> np.ndarray:
    """The cells of the coarser level holding ``fine``'s cells: every regular cell is split in
    two (cell c into 2c and 2c + 1), the point cells come after the regular ones."""
    assert fine.counts is not None and coarse.counts is not None
    g_fine, g_coarse = int(fine.counts.sum()), int(coarse.counts.sum())
    return np.where(triples < g_fine, triples // 2, triples - g_fine + g_coarse)


def gap_inner_budget(mode: str, planner_boxes: int, max_grid_boxes: int) -> int:
    """Inner boxes all rounds may enumerate: with ``"bound"``, twice what the planner's
    levels did (at least GAP_MIN_BOXES, at most ``max_grid_boxes``), counted in boxes so
    that a plan comes out the same on every run; with ``"optimal"``, ``max_grid_boxes`` per
    round for every round."""
    if mode == "optimal":
        return MAX_ROUNDS * max_grid_boxes
    return min(max_grid_boxes, max(GAP_MIN_BOXES, GAP_PLANNER_FACTOR * planner_boxes))
