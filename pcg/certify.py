"""Certified answers: refine the outer cover (pcg.outer) for a lower bound or a proof of no path.

Level 0 has cells of at most R/4 and holds every box that may hold a feasible posture. Each
next level doubles every wall's cells and keeps only the children of the boxes of the level
before that can lie on a gait short enough to matter. Why that is sound: a real gait
x_0..x_k maps to a path of the finer cover (each posture to the box of its cells), whose
parents form a path of the coarser cover, so the coarser box of x_i is at most i moves from S
and at most k - i moves from T (both distances are searched, T's backwards). With a gait of K
exchanges known, a gait of fewer exchanges can only pass through coarse boxes with
d_S + d_T <= K - 1; with none known, through boxes on some S-T path (both distances finite).

So at every level, the fewest moves from S to T (or K, when the pruned level has no path
although a gait of K is known) is a lower bound on every gait, the best bound is the largest
over the levels, and a level without an S-T path while no gait is known proves that none
exists. Refinement stops when the bound meets the gait (optimal), at a proof, or when the next
level would not fit the budget: its boxes are estimated before it is built (the cell pairs'
degrees at level 0, 8 children per kept box after), its time from the last level's time per
estimated box.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .fibres import FibreTable, fibre_tables
from .model import Certificate, PlanInput, Proof
from .outer import (
    CoverBoxes,
    CoverCells,
    _csr,
    cell_counts,
    count_boxes,
    cover_cells,
    enumerate_cover,
    pair_relation,
    refined_boxes,
)
from .runs import expand
from .tunnel import Tunnel
from .validate import Endpoints

COVER_FIRST_FRACTION = 1 / 4  # level 0: cells of at most R/4
COVER_MAX_LEVELS = 10
MIN_BUDGET_SECONDS = 0.05  # a level this cheap is always worth running
COVER_MIN_BOXES = 200_000  # "bound" may always build levels this large (about 0.5 s)
COVER_MIN_BOXES_NO_GAIT = 2_000_000
RATE_MARGIN = 1.5  # finer levels cost somewhat more per estimated box (measured up to 1.5x)
DEPTH = np.int32  # box numbers and moves (a level has far fewer than 2**31 boxes)


@dataclass(frozen=True)
class CoverProblem:
    """What the outer cover bounds: the tunnel, friction, robot radius, start footholds (3,)
    with their 0-based walls, and the target (3,) with its walls."""

    tunnel: Tunnel
    mu: float
    radius: float
    start: np.ndarray
    start_walls: np.ndarray
    target: np.ndarray
    target_walls: np.ndarray

    @classmethod
    def of(cls, tunnel: Tunnel, ends: Endpoints, problem: PlanInput) -> CoverProblem:
        """The cover of a validated problem (``pcg.validate``'s tunnel and end postures)."""
        return cls(
            tunnel,
            float(problem.friction),
            float(problem.robot_radius),
            ends.start,
            np.asarray(ends.start_walls),
            ends.target,
            np.asarray(ends.target_walls),
        )


@dataclass
class CoverLevel:
    """One level of the outer cover and its searches.

    resolution : the largest cell length; boxes : boxes in the level (0 when not built);
    estimate : its boxes as estimated before building it; lower_bound : the bound it proves
    (None when it disconnects S from T, or was not built: ``over_budget`` then names the budget
    its estimate exceeded); reached_* : the boxes reachable from S (the proof's region) and the
    0-based walls they touch; seconds : time spent. ``grid``, ``cells``, ``from_start`` and
    ``to_target`` (the moves from S and to T of every box, -1 if none) seed the next level and
    are dropped once it is built.
    """

    resolution: float
    boxes: int
    estimate: int
    lower_bound: int | None
    over_budget: str | None
    reached_walls: tuple[int, ...]
    reached_lower: np.ndarray
    reached_upper: np.ndarray
    reached_box_walls: np.ndarray
    seconds: float
    counts: np.ndarray | None = None
    grid: CoverBoxes | None = None
    cells: CoverCells | None = None
    from_start: np.ndarray | None = None
    to_target: np.ndarray | None = None

    @property
    def disconnected(self) -> bool:
        return self.lower_bound is None and self.over_budget is None


@dataclass
class CoverOutcome:
    """What the refinement found: the best bound (None if never connected), the level that
    proved no path (None if none did), why it stopped, and every level."""

    lower_bound: int | None = None
    resolution: float = 0.0
    proof: CoverLevel | None = None
    stopped: str = ""
    levels: list[CoverLevel] = field(default_factory=list)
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
                "seconds": round(c.seconds, 4),
            }
            for c in self.levels
        ]


def search_both_ways(
    boxes: CoverBoxes, cells: CoverCells, target: np.ndarray, target_walls: np.ndarray
) -> tuple[int | None, np.ndarray, np.ndarray]:
    """Fewest moves from S to T in the cover (None if none) and every box's moves from S and
    to T (-1: none). Backwards, a limb may also be put back on its point cell (forwards it
    never is): that only shortens the distances to T, so pruning by them stays sound. T's
    footholds are in the cells on its walls (``target_walls``, 0-based) that hold them: a
    gait ends with each foot on its target wall, so its last boxes are among those."""
    m = boxes.index.shape[0]
    none = np.full(m, -1, dtype=DEPTH)
    # Column by column: reductions along the rows of (M, 3) arrays are several times slower.
    cell = [boxes.index[:, a] for a in range(3)]
    is_start = cell[0] == cells.point_cell[0]
    for a in (1, 2):
        is_start &= cell[a] == cells.point_cell[a]
    if not is_start.any():
        return None, none, none
    tol = 1e-9 * (1.0 + np.abs(target))
    holds = (cells.lower[:, None] - tol <= target[None]) & (
        target[None] <= cells.upper[:, None] + tol
    )
    holds &= cells.wall[:, None] == np.asarray(target_walls)[None]
    inside = [holds[:, a][cell[a]] for a in range(3)]
    # Members first in each fibre: the boxes whose cell of the moved limb is regular.
    tables = fibre_tables(boxes.index, boxes.liftable, cells.regular[boxes.index])
    forward = _distances(tables, np.flatnonzero(is_start), True)
    backward = _distances(tables, np.flatnonzero(inside[0] & inside[1] & inside[2]), False)
    # T is entered from a box whose other two cells hold T's footholds, lifting a braced limb.
    entry = np.zeros(m, bool)
    for a in range(3):
        l, r = [x for x in range(3) if x != a]
        entry |= boxes.liftable[:, a] & inside[l] & inside[r]
    entry &= forward >= 0
    bound = int(forward[entry].min()) + 1 if entry.any() else None
    return bound, forward, backward


def _distances(tables: list[FibreTable], sources: np.ndarray, regular_only: bool) -> np.ndarray:
    """(M,) fewest moves from ``sources`` (distinct boxes) to every box (-1: unreachable):
    limb a is lifted from a box where it is liftable and placed into any box of the same fibre
    (only into the fibre's members, whose cell of limb a is regular, if ``regular_only``). The
    same distances as pcg.fibres.search_fibres with those sources and members (a breadth-first
    search: each fibre is expanded once, at the first level that reaches it), without its
    parents; each level costs its own size."""
    depth = np.full(tables[0].of.shape[0], -1, DEPTH)
    frontier = sources.astype(DEPTH)  # distinct boxes (np.flatnonzero's)
    depth[frontier] = 0
    pending = [np.ones(t.count + 1, bool) for t in tables]
    for p in pending:
        p[-1] = False  # the boxes that cannot lift the limb
    slot = [np.zeros(t.count + 1, DEPTH) for t in tables]
    d = 0
    while frontier.size:
        d += 1
        reached = []
        for a, t in enumerate(tables):
            ids = t.of[frontier]
            ids = ids[pending[a][ids]]
            if not ids.size:
                continue
            pending[a][ids] = False
            # Each fibre once (whichever of its positions is written last): no sort needed.
            at = np.arange(ids.shape[0], dtype=DEPTH)
            slot[a][ids] = at
            ids = ids[slot[a][ids] == at]
            lo = t.start[ids]
            boxes = expand(t.boxes, lo, (t.cut[ids] if regular_only else t.start[ids + 1]) - lo)
            boxes = boxes[depth[boxes] < 0]
            depth[boxes] = d
            reached.append(boxes)
        frontier = np.concatenate(reached) if reached else np.empty(0, DEPTH)
    return depth


def build_level(
    problem: CoverProblem,
    previous: CoverLevel | None,
    exchanges: int | None,
    max_boxes: int,
    max_seconds: float = float("inf"),
    seconds_per_box: float = 0.0,
) -> CoverLevel:
    """The next level after ``previous`` (level 0 if None), searched; ``exchanges`` is the
    shortest gait known (None: none). Not built when its estimate exceeds ``max_boxes`` or,
    at ``seconds_per_box``, would take more than ``max_seconds``."""
    t0 = time.perf_counter()
    tunnel, mu, radius = problem.tunnel, problem.mu, problem.radius
    target = np.asarray(problem.target, float)
    if previous is None:
        counts = cell_counts(tunnel, COVER_FIRST_FRACTION * radius)
    else:
        assert previous.counts is not None and previous.grid is not None
        counts = previous.counts * 2
    cells = cover_cells(tunnel, counts, problem.start, problem.start_walls)
    resolution = float(np.max(tunnel.length / counts))
    if previous is None:
        indptr, neighbours = _csr(pair_relation(tunnel, mu, radius, cells), len(cells.lower))
        estimate = count_boxes(indptr)
    else:
        keep = _on_short_paths(previous, exchanges)
        estimate = 8 * int(keep.sum())
    over = None
    if estimate > max_boxes:
        over = "box_budget"
    elif estimate * seconds_per_box > max_seconds:
        over = "time_budget"
    if over is not None:
        none3 = np.empty((0, 3))
        return CoverLevel(
            resolution, 0, estimate, None, over, (), none3, none3, none3.astype(int), 0.0
        )
    if previous is None:
        grid = enumerate_cover(tunnel, cells, radius, indptr, neighbours)
    else:
        assert previous.counts is not None and previous.grid is not None
        coarse_regular = int(previous.counts.sum())
        grid = refined_boxes(tunnel, mu, radius, cells, previous.grid.index[keep], coarse_regular)
        previous.grid = previous.cells = previous.from_start = previous.to_target = None
    bound, from_start, to_target = search_both_ways(grid, cells, target, problem.target_walls)
    if previous is not None and exchanges is not None and (bound is None or bound > exchanges):
        bound = exchanges  # no gait shorter than the known one passes the kept boxes
    # Only a proof needs its region's boxes; a connected level keeps just the walls.
    reached = from_start >= 0
    touched = np.zeros(cells.wall.shape[0], bool)  # the cells of the boxes reached
    touched[grid.index[reached]] = True
    region = grid.index[reached] if bound is None else grid.index[:0]
    return CoverLevel(
        resolution,
        int(grid.index.shape[0]),
        estimate,
        bound,
        None,
        tuple(int(w) for w in np.unique(cells.wall[touched])),
        cells.lower[region],
        cells.upper[region],
        cells.wall[region],
        time.perf_counter() - t0,
        counts,
        grid,
        cells,
        from_start,
        to_target,
    )


def _on_short_paths(level: CoverLevel, exchanges: int | None) -> np.ndarray:
    """(M,) bool: boxes of ``level`` a gait shorter than ``exchanges`` (any gait, if None) may
    pass through."""
    assert level.from_start is not None and level.to_target is not None
    ok = (level.from_start >= 0) & (level.to_target >= 0)
    if exchanges is not None:
        ok &= level.from_start + level.to_target <= exchanges - 1
    return ok


def refine_cover(
    problem: CoverProblem,
    *,
    exchanges: int | None,
    budget_seconds: float,
    max_boxes: int,
    first_level_max_boxes: int | None = None,
    previous: CoverOutcome | None = None,
    new_levels: int = COVER_MAX_LEVELS,
) -> CoverOutcome:
    """Refine the cover until optimal (bound >= ``exchanges``), disconnected, or out of budget:
    ``max_boxes`` estimated boxes per level (level 0: ``first_level_max_boxes``, default the
    same), ``budget_seconds`` in all, at most ``new_levels`` levels more. ``previous``
    continues an earlier refinement (its levels are kept, its budget is not)."""
    out = previous or CoverOutcome()
    if out.proof is not None:
        return out
    spent = 0.0
    last_level = min(COVER_MAX_LEVELS, len(out.levels) + new_levels)
    while len(out.levels) < last_level:
        if exchanges is not None and out.lower_bound is not None and out.lower_bound >= exchanges:
            out.stopped = "optimal"
            return out
        last = out.levels[-1] if out.levels else None
        rate = RATE_MARGIN * last.seconds / max(1, last.estimate) if last else 0.0
        left = max(budget_seconds, MIN_BUDGET_SECONDS) - spent
        cap = max_boxes if out.levels or first_level_max_boxes is None else first_level_max_boxes
        level = build_level(problem, last, exchanges, cap, left, rate)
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
    met = exchanges is not None and out.lower_bound is not None and out.lower_bound >= exchanges
    if met:
        out.stopped = "optimal"
    elif len(out.levels) >= COVER_MAX_LEVELS:
        out.stopped = "max_levels"
    return out


def cover_box_budget(mode: str, planner_boxes: int, found: bool, max_boxes: int) -> int:
    """Largest estimated boxes of one cover level. ``"bound"`` sizes it by the planner's own
    work (the grid boxes it enumerated; a level costs about as much per box), so that the
    certificate costs about as much again as planning and, being counted in boxes rather than
    seconds, comes out the same on every run. Without a gait the proof is the whole answer,
    so it may go four times as far. ``"optimal"`` goes up to ``max_boxes``."""
    if mode == "optimal":
        return max_boxes
    if found:
        return min(max_boxes, max(COVER_MIN_BOXES, planner_boxes))
    return min(max_boxes, max(COVER_MIN_BOXES_NO_GAIT, 4 * planner_boxes))
