"""The automatic mode: PCG on adaptively refined aligned grid cubes, then widened segments.

Beyond the paper (see the README's algorithm section):
- cubes are the cells of an aligned grid over the walls instead of p volume-maximising cubes per
  set, so they tile each feasible set up to its boundary and need no arrangement (a product grid
  has the projection property);
- a limb moves along a whole fibre of boxes, so one exchange can span a set's whole length in
  the directions a limb can move (long strides), not one cube side;
- the grid adapts to the sets: the paper's own program with p = 1 measures how thick each set
  is, and the walls get cells fine enough for every set to hold boxes (the narrow passages are
  the thin sets, e.g. a limb braced at a corner); while start and target stay disconnected the
  whole grid is refined, and once more after the first success when affordable, keeping the
  shorter gait (again while it keeps shortening and stays affordable); refinement stops when it
  no longer reaches new cells, with a diagnosis, or when the next level would likely run past
  the plan's time budget (pcg.gridclock: the rule; a level still running when the time is up
  is abandoned), with the best gait so far;
- the found gait's segments are then widened by one convex program over the whole gait
  (pcg.widen), so every footpad gets as much tolerance as the feasible sets allow.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .cells import FeasibleSet
from .corridor import InnerGrid
from .fibres import BOX_DTYPE, FibreSearch, fibre_path, search_fibres
from .grid import AxisGrid, GridBoxes, axis_grids, enumerate_boxes
from .gridclock import GridClock, LevelOutOfTime
from .model import Boxes, GaitSearch, GraphRecord, PlanInput, ProgressCallback, Stats
from .planning import Planning
from .search import BoxPath
from .tunnel import Tunnel, wall_triple
from .validate import Endpoints
from .widen import widen_path

COARSEST_CELL_FRACTION = 1 / 6  # first grid: cells of at most R/6
MAX_LEVELS = 6
EXTRA_LEVEL_BOX_BUDGET = 1_500_000  # refine once more after success if the next grid stays below
# Phase A lets thin sets hold boxes down to this fraction of the requested tolerance.
FALLBACK_TOLERANCE_FACTOR = 0.1

# A level's search route: the chain of boxes from S and the limb moved into each (the last
# one enters T).
Route = tuple[list[int], list[int]]


def plan_auto(
    planning: Planning,
    problem: PlanInput,
    persist: bool = False,
    clock: GridClock | None = None,
    on_final_route: Callable[[int], None] | None = None,
) -> GaitSearch:
    """plan_auto_run's search (see there)."""
    return plan_auto_run(planning, problem, persist, clock, on_final_route).search()


@dataclass
class AutoRun:
    """What the automatic mode planned: the levels' common data, the chosen level's attempt,
    the requested tolerance and the stats filled in."""

    levels: _Levels
    chosen: _Attempt
    tolerance: float
    stats: Stats

    def search(self) -> GaitSearch:
        """The chosen level's output (its figures written to the stats)."""
        return _gait_search(self.levels, self.chosen, self.tolerance, self.stats)


def plan_auto_run(
    planning: Planning,
    problem: PlanInput,
    persist: bool = False,
    clock: GridClock | None = None,
    on_final_route: Callable[[int], None] | None = None,
) -> AutoRun:
    """Plan on refined grids. ``planning.set_cubes[i]`` holds set i's largest cube (p = 1) as
    (lower, upper) (1, 3) arrays. ``persist``: keep refining where no new cells are reached
    (the outer cover says S and T may still connect), up to the finest level and the box
    limit. ``clock``: the plan's time budget (None: no limit); a level it does not allow to
    start (see pcg.gridclock) ends the refinement with the best gait so far, and
    ``clock.stopped`` says so. ``on_final_route(exchanges)`` is called when a level's search
    ends a phase's refinement with a gait, before that gait is widened: the gait's exchanges
    are then known (widening keeps them), though a later phase may still find another."""
    clock = clock or GridClock()
    options = problem.options
    radius = float(problem.robot_radius)
    tolerance = options.min_segment_fraction * radius
    usable, sides = _set_thickness(planning.set_cubes, tolerance * FALLBACK_TOLERANCE_FACTOR)
    levels = _Levels(planning.tunnel, planning.sets, usable, sides, problem, planning.ends)
    stats = planning.stats
    stats.seconds["search"] = 0.0
    stats.seconds["widen"] = 0.0
    history: list[dict[str, object]] = []
    # Filled as the levels go (the caller of on_final_route reads it).
    stats.detail["grid_levels"] = history
    # Phase A lets thin sets hold boxes below the tolerance (widening usually restores it);
    # phase B insists on the tolerance when phase A's widened gait falls short of it.
    # A retry (persist) accepts phase A's gait: it exists because the tolerance was lowered.
    # Phase B enumerates its own grid rather than reuse phase A's: its floor coarsens the cells
    # of sets thinner than twice the floor (_needs), so its grid differs (8.0 against 8.6
    # million boxes on the 600-wall tunnel) and searching A's boxes would change its gaits.
    phases = [tolerance * FALLBACK_TOLERANCE_FACTOR] + ([] if persist else [tolerance])
    fallback: _Attempt | None = None
    attempt = _Attempt()
    for floor in phases:
        # Phase B may need phase A's level built again (when it ends without a better gait):
        # that time is kept in reserve, and a phase B that cannot start leaves phase A's level
        # as it is (not dropped, so not rebuilt).
        reserve = fallback.seconds if fallback is not None else 0.0
        if fallback is not None and not clock.allows(clock.first_level_estimate(), reserve):
            break
        # The previous phase's level goes before this one enumerates (fallback keeps its gait).
        attempt = _Attempt()
        attempt = _refine(
            levels, floor, stats, history, planning.report, clock, reserve, persist, on_final_route
        )
        if attempt.path is None:
            break
        if attempt.narrowest >= tolerance * (1 - 1e-6):
            break
        if fallback is None or attempt.narrowest > fallback.narrowest:
            # Only its gait and how to build its level again are kept while the next phase
            # enumerates a grid of about the same size (holding both levels doubled the peak).
            fallback = attempt.without_level_data()
    chosen = attempt
    if fallback is not None and (chosen.path is None or chosen.narrowest < fallback.narrowest):
        del attempt, chosen  # the phase that lost: free its level before rebuilding
        chosen = _rebuilt(levels, fallback, stats)
    return AutoRun(levels, chosen, tolerance, stats)


def corridor_attempt(
    levels: _Levels,
    inner: InnerGrid,
    floor: float,
    stats: Stats,
    max_boxes: int,
    shorter_than: int,
    check: Callable[[], None] | None = None,
    memory_boxes: int | None = None,
) -> tuple[_Attempt, int | None]:
    """Plan on a corridor's inner grid (pcg.corridor) with footpad floor ``floor``: the
    attempt (its gait widened, if the search found one of fewer than ``shorter_than``
    exchanges) and its boxes (None: more than ``max_boxes``, and no attempt's boxes). May
    raise LevelOutOfTime from ``check``. ``memory_boxes`` (default ``max_grid_boxes``): the
    boxes memory leaves this level, the enumeration's own guard."""
    t0 = time.perf_counter()
    # Enumerated up to what memory allows (the guard counts the boxes before the corridor's
    # filter), then held to ``max_boxes``.
    limit = levels.problem.options.max_grid_boxes if memory_boxes is None else memory_boxes
    boxes = enumerate_boxes(
        levels.tunnel,
        [levels.sets[i] for i in levels.usable],
        inner.grids,
        float(levels.problem.robot_radius),
        limit,
        check,
        within=inner,
    )
    stats.seconds["cubes"] += time.perf_counter() - t0
    h = float(np.max(inner.grids[0].upper - inner.grids[0].lower))
    if boxes is None or boxes.index.shape[0] > max_boxes:
        return _Attempt(h=h, floor=floor), None
    t0 = time.perf_counter()
    search, route = levels.search(boxes, inner.grids, floor, check)
    stats.seconds["search"] += time.perf_counter() - t0
    attempt = _Attempt(None, 0.0, boxes, search, h, floor=floor)
    if route is not None and len(route[1]) < shorter_than:
        t0 = time.perf_counter()
        attempt.path, attempt.narrowest = _widened(levels, boxes, inner.grids, route, floor)
        stats.seconds["widen"] += time.perf_counter() - t0
    return attempt, int(boxes.index.shape[0])


def reached_boxes(attempt: _Attempt) -> np.ndarray:
    """(K, 3) cell indices of the boxes the attempt's search reached."""
    assert attempt.boxes is not None and attempt.search is not None
    return attempt.boxes.index[attempt.search.depth >= 0]


def _gait_search(levels: _Levels, chosen: _Attempt, tolerance: float, stats: Stats) -> GaitSearch:
    """The output of the chosen level (its boxes, the graph as searched, the reached boxes)
    and its figures in ``stats``."""
    if chosen.boxes is None or chosen.search is None:
        empty = Boxes(
            np.empty((0, 3)),
            np.empty((0, 3)),
            np.empty(0, int),
            np.empty(0, int),
            np.empty((0, 3), bool),
            np.empty((0, 3), int),
        )
        return GaitSearch(None, empty, [], None, np.empty((0, 3), int), np.empty(0, int))
    boxes, search = chosen.boxes, chosen.search
    stats.detail["cell"] = chosen.h
    stats.detail["tolerance"] = tolerance
    if chosen.path is not None:
        stats.detail["narrowest_segment"] = chosen.narrowest
        stats.detail["tolerance_met"] = bool(chosen.narrowest >= tolerance * (1 - 1e-6))
    stats.detail["finer_may_help"] = chosen.path is None and chosen.stopped_by_size
    out_boxes = _as_boxes(boxes)
    graph = _graph_record(out_boxes, search)
    stats.subcubes = len(out_boxes)
    stats.graph_nodes = int((search.depth >= 0).sum()) + 2
    stats.graph_edges = int((search.parent >= 0).sum())
    cells_with_boxes = _distinct_walls(boxes.wall)
    used = [i for i in levels.usable if levels.sets[i].cell.walls in cells_with_boxes]
    reached = np.flatnonzero(search.depth >= 0).astype(BOX_DTYPE)
    return GaitSearch(chosen.path, out_boxes, used, graph, boxes.wall, reached)


@dataclass(frozen=True)
class _Levels:
    """What every grid level of one plan is built from: the tunnel, the usable sets and their
    largest cubes' sides (``sides[i]``), the problem and its end postures."""

    tunnel: Tunnel
    sets: list[FeasibleSet]
    usable: list[int]
    sides: dict[int, np.ndarray]
    problem: PlanInput
    ends: Endpoints

    def cell(self, scale: float, floor: float) -> float:
        radius = float(self.problem.robot_radius)
        return max(COARSEST_CELL_FRACTION * radius * scale, floor)

    def needs(self, cell: float, floor: float) -> dict[int, list[tuple[float, float, float]]]:
        """The thin sets' cell requirements of a grid of cells of at most ``cell`` (as a
        level of that cell size asks for them)."""
        scale = cell / (COARSEST_CELL_FRACTION * float(self.problem.robot_radius))
        return _needs(self.sets, self.usable, self.sides, scale, floor, cell)

    def enumerate(
        self, scale: float, floor: float, check: Callable[[], None] | None = None
    ) -> tuple[list[AxisGrid], GridBoxes | None]:
        """The level's cells per axis and its boxes (None past ``max_grid_boxes``); ``check``
        as for enumerate_boxes."""
        h = self.cell(scale, floor)
        needs = _needs(self.sets, self.usable, self.sides, scale, floor, h)
        grids = axis_grids(self.tunnel, h, self.ends.start, self.ends.start_walls, needs)
        boxes = enumerate_boxes(
            self.tunnel,
            [self.sets[i] for i in self.usable],
            grids,
            float(self.problem.robot_radius),
            self.problem.options.max_grid_boxes,
            check,
        )
        return grids, boxes

    def search(
        self,
        boxes: GridBoxes,
        grids: list[AxisGrid],
        floor: float,
        check: Callable[[], None] | None = None,
    ) -> tuple[FibreSearch, Route | None]:
        return _search_level(boxes, grids, self.ends.target, self.ends, floor, check)


@dataclass
class _Attempt:
    """One grid level's outcome: its widened gait (None if none) with its narrowest moved
    segment, the boxes and search of the level (None once dropped: ``scale`` and ``floor``
    build them again), and its cell size."""

    path: BoxPath | None = None
    narrowest: float = 0.0
    boxes: GridBoxes | None = None
    search: FibreSearch | None = None
    h: float = 0.0
    stopped_by_size: bool = False
    scale: float = 1.0
    floor: float = 0.0
    seconds: float = 0.0  # the level's enumeration, search and widening

    @property
    def exchanges(self) -> int:
        """The gait's exchanges (an attempt without a gait has none to compare)."""
        assert self.path is not None
        return len(self.path.limb)

    def without_level_data(self) -> _Attempt:
        return dataclasses.replace(self, boxes=None, search=None)


def _rebuilt(levels: _Levels, attempt: _Attempt, stats: Stats) -> _Attempt:
    """``attempt`` with its level's boxes and search built again (the same as the first time:
    enumeration and search are deterministic), for the output; its gait is kept as it was.
    Counted in the cubes and search seconds, not as a new grid level."""
    t0 = time.perf_counter()
    grids, boxes = levels.enumerate(attempt.scale, attempt.floor)
    stats.seconds["cubes"] += time.perf_counter() - t0
    if boxes is None:
        raise RuntimeError("a grid level enumerated before is refused when built again")
    t0 = time.perf_counter()
    search, route = levels.search(boxes, grids, attempt.floor)
    stats.seconds["search"] += time.perf_counter() - t0
    if attempt.path is not None and (route is None or route[0] != attempt.path.box.tolist()):
        raise RuntimeError("a grid level built again found another route")
    stats.detail["grid_level_rebuilt"] = True
    return dataclasses.replace(attempt, boxes=boxes, search=search)


def _refine(
    levels: _Levels,
    floor: float,
    stats: Stats,
    history: list[dict[str, object]],
    report: ProgressCallback,
    clock: GridClock,
    reserve: float = 0.0,
    persist: bool = False,
    on_final_route: Callable[[int], None] | None = None,
) -> _Attempt:
    """Refine the grid until a gait is found (then once more if affordable), refining stops
    reaching new cells, or ``clock`` does not allow the next level (keeping ``reserve``
    seconds); return the best widened gait of this floor (plan_auto tells ``on_final_route``)."""
    best: _Attempt | None = None
    last = _Attempt()
    previous_reach = None
    scale = 1.0
    estimate = clock.first_level_estimate()
    for _ in range(MAX_LEVELS):
        if not clock.allows(estimate, reserve):
            break
        h = levels.cell(scale, floor)
        report("cubes", min(0.95, len(history) / (2 * MAX_LEVELS)))
        t_level = t0 = time.perf_counter()
        try:
            grids, boxes = levels.enumerate(scale, floor, clock.check)
        except LevelOutOfTime:  # abandoned, as if not started: the best gait so far stands
            stats.seconds["cubes"] += time.perf_counter() - t0
            history.append(_abandoned(h, floor))
            break
        stats.seconds["cubes"] += time.perf_counter() - t0
        if boxes is None:
            history.append({"cell": h, "floor": floor, "boxes": None, "exchanges": None})
            last.stopped_by_size = True
            break
        report("search", min(0.95, len(history) / (2 * MAX_LEVELS)))
        t0 = time.perf_counter()
        try:
            search, route = levels.search(boxes, grids, floor, clock.check)
        except LevelOutOfTime:
            stats.seconds["search"] += time.perf_counter() - t0
            history.append(_abandoned(h, floor))
            break
        stats.seconds["search"] += time.perf_counter() - t0
        exchanges = len(route[1]) if route is not None else None
        history.append(
            {"cell": h, "floor": floor, "boxes": int(boxes.index.shape[0]), "exchanges": exchanges}
        )
        last = _Attempt(None, 0.0, boxes, search, h, scale=scale, floor=floor)
        path: BoxPath | None = None
        narrowest = 0.0
        # Decided before widening, which keeps the gait's limbs (so its exchanges).
        shorter = route is not None and (best is None or len(route[1]) < best.exchanges)
        # Refining once more pays while the next grid (about 8x) stays affordable.
        finest = boxes.index.shape[0] * 8 > EXTRA_LEVEL_BOX_BUDGET or h <= floor
        if route is not None and on_final_route is not None and (finest or not shorter):
            on_final_route(best.exchanges if not shorter and best is not None else len(route[1]))
        if route is not None:
            t0 = time.perf_counter()
            path, narrowest = _widened(levels, boxes, grids, route, floor)
            stats.seconds["widen"] += time.perf_counter() - t0
        seconds = time.perf_counter() - t_level
        clock.level_done(seconds)
        estimate = clock.next_level_estimate(seconds)
        last.seconds = seconds
        if path is not None:
            current = _Attempt(path, narrowest, boxes, search, h, scale=scale, floor=floor)
            current.seconds = seconds
            if not shorter:
                break  # refining no longer shortens the gait
            best = current
            if finest:
                break
        else:
            reach = _reached_cells(boxes, search)
            if previous_reach is not None and reach <= previous_reach and not persist:
                break  # refining no longer reaches anything new
            previous_reach = reach
            if h <= floor:
                break
        # The next level is enumerated without this one's arrays but those kept in best/last.
        # Those are kept, not built again if chosen: every level halves every cell (about 8x
        # the boxes), so they add about 1/8 to the next level's peak, and a level without a
        # gait is returned exactly when the next one is refused (building it again would cost
        # a whole enumeration each time, e.g. in every retry with finer tolerances).
        del boxes, search
        scale /= 2
    return best if best is not None else last


def _abandoned(h: float, floor: float) -> dict[str, object]:
    """The history entry of a level abandoned when the plan ran out of time."""
    return {"cell": h, "floor": floor, "boxes": None, "exchanges": None, "stopped": "time_budget"}


def _widened(
    levels: _Levels, boxes: GridBoxes, grids: list[AxisGrid], route: Route, floor: float
) -> tuple[BoxPath, float]:
    tunnel, problem, ends = levels.tunnel, levels.problem, levels.ends
    chain, limbs = route
    point = np.array([g.point_index for g in grids])
    path = BoxPath(
        boxes.lower[chain],
        boxes.upper[chain],
        boxes.index[chain] == point[None],
        np.array(chain, dtype=int),
        np.array(limbs, dtype=int),
    )
    walls = [wall_triple(boxes.wall[b]) for b in chain]
    path = widen_path(
        tunnel,
        path,
        walls,
        ends.start,
        ends.target,
        float(problem.friction),
        float(problem.robot_radius),
        floor,
    )
    return path, narrowest_moved_segment(path)


def narrowest_moved_segment(path: BoxPath) -> float:
    """Smallest segment width of a placement that is not the limb's final one (those are
    points at the target)."""
    k = path.lower.shape[0]
    widths = []
    for j in range(k):
        limb = int(path.limb[j])
        if limb in path.limb[j + 1 :].tolist():
            widths.append(path.upper[j, limb] - path.lower[j, limb])
    return float(min(widths)) if widths else float("inf")


def _set_thickness(
    set_cubes: list[tuple[np.ndarray, np.ndarray]], smallest: float
) -> tuple[list[int], dict[int, np.ndarray]]:
    """Sets whose largest cube (the paper's program with p = 1) has every side >= ``smallest``,
    and those sides."""
    usable: list[int] = []
    sides: dict[int, np.ndarray] = {}
    for i, (lo, hi) in enumerate(set_cubes):
        if len(lo) and (hi - lo)[0].min() >= smallest * (1 - 1e-6):
            usable.append(i)
            sides[i] = (hi - lo)[0]
    return usable, sides


def _needs(
    sets: list[FeasibleSet],
    usable: list[int],
    sides: dict[int, np.ndarray],
    scale: float,
    floor: float,
    h: float,
) -> dict[int, list[tuple[float, float, float]]]:
    """Per wall, (lo, hi, size): cells of at most half a set's largest cube side over its span."""
    needs: dict[int, list[tuple[float, float, float]]] = {}
    for i in usable:
        fset = sets[i]
        for x in range(3):
            size = min(h, max(floor, 0.5 * sides[i][x] * scale))
            if size < h:
                needs.setdefault(fset.cell.walls[x], []).append(
                    (float(fset.lower[x]), float(fset.upper[x]), size)
                )
    return needs


def _reached_cells(boxes: GridBoxes, search: FibreSearch) -> set[tuple[int, int, int]]:
    return _distinct_walls(boxes.wall[search.depth >= 0])


def _distinct_walls(wall: np.ndarray) -> set[tuple[int, int, int]]:
    """The distinct wall triples of (M, 3) rows: the rows where a run of equal rows starts
    (a level's boxes come grouped by wall triple, so there are about as many runs as triples;
    sorting M keys cost 20 ms on winding60's level)."""
    if not wall.shape[0]:
        return set()
    starts = np.empty(wall.shape[0], bool)
    starts[0] = True
    np.not_equal(wall[1:, 0], wall[:-1, 0], out=starts[1:])
    for x in (1, 2):
        starts[1:] |= wall[1:, x] != wall[:-1, x]
    return {wall_triple(w) for w in wall[starts].tolist()}


def _search_level(
    boxes: GridBoxes,
    grids: list[AxisGrid],
    target: np.ndarray,
    ends: Endpoints,
    min_width: float,
    check: Callable[[], None] | None = None,
) -> tuple[FibreSearch, Route | None]:
    point = [g.point_index for g in grids]
    # Column by column throughout: a reduction over the rows of an (M, 3) array is several
    # times slower. What depends on a box's interval on axis a is decided per cell and
    # gathered by the boxes' cells: their intervals are their cells' (the very floats), and a
    # gather from a small table costs less than arithmetic on (M,) float columns.
    cell = [boxes.index[:, a] for a in range(3)]
    is_start = (cell[0] == point[0]) & (cell[1] == point[1]) & (cell[2] == point[2])
    if not is_start.any():
        return _empty_search(boxes), None
    start_box = int(np.argmax(is_start))
    del is_start
    shape = boxes.liftable.shape
    placeable, goal_ok = np.empty(shape, bool), np.empty(shape, bool)
    inside = []
    for a, grid in enumerate(grids):
        wide = grid.upper - grid.lower >= min_width * (1 - 1e-9)
        wide[point[a]] = False  # a start foothold's cell: lifted from, never placed into
        placeable[:, a] = boxes.liftable[:, a] & wide[cell[a]]
        tol = 1e-9 * (1 + abs(target[a]))
        holds = (grid.lower - tol <= target[a]) & (target[a] <= grid.upper + tol)
        holds &= grid.wall == ends.target_walls[a]  # a foot on a vertex: on the target's wall
        inside.append(holds[cell[a]])
    for a in range(3):
        goal_ok[:, a] = boxes.liftable[:, a] & inside[(a + 1) % 3] & inside[(a + 2) % 3]
        goal_ok[:, a] &= bool(ends.target_liftable[a])
        if ends.unmoved_at_target[a]:
            goal_ok[:, a] &= cell[a] != point[a]  # "moving" a limb onto its own foothold
    del inside, cell
    search = search_fibres(boxes, start_box, goal_ok, placeable, check)
    if search.goal_box < 0:
        return search, None
    return search, fibre_path(search)


def _empty_search(boxes: GridBoxes) -> FibreSearch:
    m = boxes.index.shape[0]
    none = np.full(m, -1, dtype=BOX_DTYPE)
    return FibreSearch(none, none.copy(), np.full(m, -1, dtype=np.int8), -1, -1, 0)


def _as_boxes(boxes: GridBoxes) -> Boxes:
    """The output's boxes; small integer dtypes (int8 orientation, int32 set index), since a
    long tunnel's level has millions of boxes and they stay alive through certification."""
    count = boxes.liftable.sum(axis=1, dtype=np.int8)
    orientation = np.where(count == 2, np.argmin(boxes.liftable, axis=1), -1).astype(np.int8)
    none = np.full(boxes.index.shape[0], -1, dtype=BOX_DTYPE)
    return Boxes(boxes.lower, boxes.upper, none, orientation, boxes.liftable, boxes.wall)


def _graph_record(boxes: Boxes, search: FibreSearch) -> GraphRecord:
    """The grid graph as searched: every box is a node (its own parent cube); the edges are the
    tree of the breadth-first search (each reached box with the box it was reached from)."""
    nodes = Boxes(
        boxes.lower,
        boxes.upper,
        np.arange(len(boxes), dtype=BOX_DTYPE),
        boxes.orientation,
        boxes.liftable,
        boxes.walls,
    )
    reached = np.flatnonzero(search.depth >= 0).astype(BOX_DTYPE)
    child = reached[search.parent[reached] >= 0]
    edges = np.stack([search.parent[child], child], axis=1)
    return GraphRecord(nodes, edges, search.limb[child], implicit=True)
