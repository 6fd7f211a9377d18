"""The facade: run the PCG pipeline on one problem and return the plan with every artefact."""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from . import auto
from .cells import FeasibleSet, candidate_triples
from .certify import CoverOutcome, CoverProblem, cover_box_budget, refine_cover
from .cubes import cubes_as_boxes
from .diagnosis import diagnose
from .fanout import ChunkResult, chunked, permuted_sets, solve_triples
from .gait import make_step, realise
from .gap import close_gap, gap_inner_budget
from .gridclock import GridClock
from .model import (
    Boxes,
    Certificate,
    ConvexSetRecord,
    GaitSearch,
    GraphRecord,
    PlanInput,
    PlanOutput,
    ProgressCallback,
    Stats,
    Status,
    Undecided,
)
from .partition import count_subcubes, search_graph, subcube_graph, subcubes
from .planning import Planning
from .search import BoxPath, SearchResult, search_boxes
from .tunnel import wall_triple
from .validate import planning_radius, validate

Mapper = Callable[[Callable[..., ChunkResult], list[tuple[Any, ...]]], Sequence[ChunkResult]]
"""``mapper(fn, args_list)`` returns ``[fn(*args) for args in args_list]``, computed anywhere
(a process pool, a cluster); ``fn`` is pcg.fanout.solve_triples, whose arguments and result
are plain picklable values."""


class Pending(Protocol):
    """A call started beside the planning process: ``result()`` waits for its value (or raises
    its exception), ``cancel()`` abandons it."""

    def result(self) -> Any: ...

    def cancel(self) -> None: ...


Beside = Callable[[Callable[[], Any]], Pending]
"""``beside(fn)`` starts ``fn()`` on another core and returns it as Pending. ``fn`` closes over
the planning process's state (the tunnel, the clock), so it runs in a process forked from this
one (service.local_fanout.forked_beside) or a thread; its result is picklable."""

# Literal mode: the paper's sub-cube compatibility is a shared projection of positive area.
LITERAL_MIN_WIDTH_FRACTION = 1e-9
# While the outer cover connects S and T, the automatic mode retries with footpad tolerances
# ten times finer, down to this fraction of R.
AUTO_FINEST_FRACTION = 1e-4


@contextmanager
def _timed(stats: Stats, stage: str) -> Iterator[None]:
    t0 = time.perf_counter()
    try:
        yield
    finally:
        stats.seconds[stage] = stats.seconds.get(stage, 0.0) + time.perf_counter() - t0


def plan(
    problem: PlanInput,
    progress: ProgressCallback | None = None,
    mapper: Mapper | None = None,
    beside: Beside | None = None,
) -> PlanOutput:
    """Plan a 3-2-3 gait from ``problem.start`` to ``problem.target``.

    Raises InvalidRequest / InfeasiblePosture for bad input and ProblemTooLarge when the full
    arrangement is requested past its limit. A search that finds no gait returns status
    "no_path" with a proof, or "undecided" with its reason, and a diagnosis either way.
    ``progress(stage, fraction)`` is called as the stages run. Everything runs in this process
    unless a ``mapper`` (see Mapper) is given: the cell work units are then split into
    4 * ``options.workers`` chunks (at least 4) and handed to it, e.g. to run on a process pool
    or a cluster. Plans do not depend on where or in how many units the cells were solved.
    With ``beside`` (see Beside), the automatic mode starts the outer cover of its final gait
    there as soon as the gait's exchanges are known, and widens the gait meanwhile (_CoverAhead);
    the certificate is the same as without it.
    """
    report = progress or (lambda stage, fraction: None)
    stats = Stats(mode=str(problem.cubes_per_cell))
    t_start = time.perf_counter()
    tunnel, ends = validate(problem)
    # Every stage works with the planning radius (R capped at the tunnel's diagonal): the same
    # feasible postures, and tolerances that are fractions of R stay at the tunnel's scale.
    problem = dataclasses.replace(
        problem, robot_radius=planning_radius(tunnel, float(problem.robot_radius))
    )
    mu, radius = float(problem.friction), float(problem.robot_radius)
    start, target = ends.start, ends.target
    same_walls = np.array_equal(ends.start_walls, ends.target_walls)
    if same_walls and np.all(np.abs(start - target) <= 1e-9 * (radius + np.abs(target))):
        # Already there: the gait is the start posture alone.
        steps = [make_step(tunnel, np.stack([start, start], 1), ends.start_wall_triple, None)]
        stats.seconds["total"] = time.perf_counter() - t_start
        certificate = Certificate(0, True, 0.0) if problem.options.certify != "off" else None
        return PlanOutput("found", steps, stats, certificate=certificate)
    report("cells", 0.0)
    # The automatic mode needs each set's largest cube (p = 1) to size its grid.
    p = 1 if problem.cubes_per_cell == "auto" else int(problem.cubes_per_cell)
    t0 = time.perf_counter()
    triples = candidate_triples(tunnel, radius)
    workers = max(1, problem.options.workers) if mapper is not None else 1
    stats.detail["workers"] = workers
    chunks = chunked(triples, workers * 4 if mapper is not None else 1)
    walls = np.asarray(problem.walls, float)
    max_iter = problem.options.solver_max_iter
    args = [(walls, mu, radius, chunk, p, max_iter) for chunk in chunks]
    if mapper is not None:
        results = list(mapper(solve_triples, args))
    else:
        results = [solve_triples(*a) for a in args]
    # In triple order, so that plans do not depend on how the units were split.
    solutions = sorted(
        (sol for r in results for sol in r.solutions), key=lambda s: (s.triple, s.orientation)
    )
    sets, set_cubes = permuted_sets(tunnel, mu, solutions)
    elapsed = time.perf_counter() - t0
    # Split the wall-clock time by the share each stage had inside the work units.
    work_cells = sum(r.seconds_cells for r in results)
    work_cubes = sum(r.seconds_cubes for r in results)
    share = work_cells / max(1e-12, work_cells + work_cubes)
    stats.seconds["cells"] = elapsed * share
    stats.seconds["cubes"] = elapsed * (1 - share)
    stats.detail["work_units"] = len(chunks)
    stats.detail["work_unit_seconds"] = work_cells + work_cubes
    stats.detail["solver_failures"] = sum(r.solver_failures for r in results)
    report("cells", 1.0)
    planning = Planning(tunnel, sets, set_cubes, ends, stats, report)
    clock = GridClock.for_budget(problem.options.time_budget, t_start)
    cover = None
    if problem.options.certify != "off":
        cover, found = _certify(planning, problem, clock, beside)
    else:
        found = _search(planning, problem, clock)
    if problem.cubes_per_cell == "auto":
        stats.detail["grid_stopped"] = "time_budget" if clock.stopped else None
    path, boxes, used_sets, graph = found.path, found.boxes, found.used_sets, found.graph
    certificate, proof, undecided = None, None, None
    status: Status
    if path is not None:
        state_walls = [wall_triple(found.box_walls[int(b)]) for b in path.box]
        steps = realise(
            path,
            start,
            target,
            state_walls,
            ends.start_wall_triple,
            ends.target_wall_triple,
            tunnel,
        )
        status, diagnosis = "found", None
        if cover is not None:
            certificate = cover.certificate(len(steps) - 1)
    else:
        steps = []
        proof = cover.as_proof() if cover is not None else None
        if proof is None:
            undecided = _undecided(problem, stats, cover)
        status = "no_path" if proof is not None else "undecided"
        diagnosis = diagnose(
            tunnel,
            boxes,
            found.box_walls,
            found.reached,
            start,
            target,
            problem,
            stats,
            proof,
            undecided,
            ends.start_walls,
            ends.target_walls,
        )
    stats.cells = len({sets[i].cell.walls for i in used_sets})
    stats.convex_sets = len(used_sets)
    stats.cubes = len(boxes)
    stats.seconds["total"] = time.perf_counter() - t_start
    records = [_set_record(sets[i]) for i in used_sets]
    report("done", 1.0)
    return PlanOutput(
        status, steps, stats, diagnosis, records, boxes, graph, certificate, proof, undecided
    )


def _search(
    planning: Planning,
    problem: PlanInput,
    clock: GridClock,
    on_final_route: Callable[[int], None] | None = None,
) -> GaitSearch:
    if problem.cubes_per_cell == "auto":
        return auto.plan_auto(planning, problem, clock=clock, on_final_route=on_final_route)
    return _plan_literal(planning, problem)


@dataclass
class _CoverAhead:
    """The outer cover, started beside the planner for the gait the automatic mode's final
    level found, while that gait is widened. Its call is kept with its arguments: it is used
    only if the plan's own cover call has the same ones (the same exchanges and box budget),
    so the certificate is the one computed after planning would be. Only the time budget it
    got may be larger, since it started earlier towards the same deadline."""

    beside: Beside
    arguments: tuple[Any, ...] | None = None
    pending: Pending | None = None

    def start(self, call: functools.partial[CoverOutcome]) -> None:
        self.cancel()
        self.arguments, self.pending = _cover_arguments(call), self.beside(call)

    def take(self, call: functools.partial[CoverOutcome]) -> CoverOutcome | None:
        """The cover started for ``call``'s arguments, or None (any other is abandoned)."""
        if self.pending is None or self.arguments != _cover_arguments(call):
            self.cancel()
            return None
        pending, self.pending = self.pending, None
        return pending.result()

    def cancel(self) -> None:
        if self.pending is not None:
            self.pending.cancel()
            self.pending = None


def _cover_arguments(call: functools.partial[CoverOutcome]) -> tuple[Any, ...]:
    """What makes two of one plan's first cover calls differ, but the time budget (the cover
    problem is the plan's own, and a first call continues no earlier cover)."""
    keywords = call.keywords
    return (keywords["exchanges"], keywords["max_boxes"], keywords["first_level_max_boxes"])


def _certify(
    planning: Planning, problem: PlanInput, clock: GridClock, beside: Beside | None = None
) -> tuple[CoverOutcome, GaitSearch]:
    """Search, then refine the outer cover for a bound (or a proof); in the automatic mode,
    while the cover still connects S and T but the grid found no gait, plan again with finer
    tolerances. Returns the cover and the last search result. The search runs here so that
    this function holds its only reference: a retry enumerates its levels after the previous
    result's boxes are freed (a long tunnel's level is most of the plan's memory).
    ``clock`` holds the plan's deadline: the cover's levels get the time it leaves, the grid
    levels keep within it, and a retry starts only when it allows the retry's first level
    (estimated at the plan's first level, see pcg.gridclock). With ``beside``, the cover of
    the final level's gait is started there before the gait is widened (_CoverAhead)."""
    options = problem.options
    tunnel, ends, stats = planning.tunnel, planning.ends, planning.stats
    bounded = CoverProblem.of(tunnel, ends, problem)

    def cover_call(
        exchanges: int | None, previous: CoverOutcome | None, **more: Any
    ) -> functools.partial[CoverOutcome]:
        planner_boxes = _grid_boxes_enumerated(stats)
        # The automatic mode's gait is first bounded as "bound" bounds it: with "optimal",
        # the levels after that are built for the shorter gaits closing the gap finds.
        mode = options.certify
        if problem.cubes_per_cell == "auto" and exchanges is not None and previous is None:
            mode = "bound"
        return functools.partial(
            refine_cover,
            bounded,
            exchanges=exchanges,
            budget_seconds=max(0.0, clock.left()),  # infinite without a time budget
            max_boxes=cover_box_budget(
                mode, planner_boxes, exchanges is not None, options.max_cover_boxes
            ),
            first_level_max_boxes=options.max_cover_boxes,
            previous=previous,
            **more,
        )

    def exchanges_of(path: BoxPath | None) -> int | None:
        return len(path.limb) if path is not None else None

    ahead = _CoverAhead(beside) if beside is not None else None
    try:
        on_final_route = (lambda n: ahead.start(cover_call(n, None))) if ahead else None
        run: auto.AutoRun | None = None
        if problem.cubes_per_cell == "auto":
            run = auto.plan_auto_run(planning, problem, clock=clock, on_final_route=on_final_route)
            found = run.search()
        else:
            found = _plan_literal(planning, problem)
        planning.report("certify", 0.0)
        call = cover_call(exchanges_of(found.path), None)
        early = ahead.take(call) if ahead is not None else None
        stats.detail["cover_ahead"] = early is not None
        cover = early if early is not None else call()
    finally:
        if ahead is not None:
            ahead.cancel()
    fraction = options.min_segment_fraction
    while (
        found.path is None
        and cover.proof is None
        and problem.cubes_per_cell == "auto"
        and fraction > AUTO_FINEST_FRACTION * (1 + 1e-9)
        and clock.allows(clock.first_level_estimate())
    ):
        # The outer cover connects S and T: the gait may need finer footpads than asked for.
        fraction = max(AUTO_FINEST_FRACTION, fraction / 10)
        finer = dataclasses.replace(
            problem, options=dataclasses.replace(options, min_segment_fraction=fraction)
        )
        del found, run
        run = auto.plan_auto_run(planning, finer, persist=True, clock=clock)
        found = run.search()
        stats.detail["min_segment_fraction_used"] = fraction
        cover = cover_call(exchanges_of(found.path), cover)()
    if run is not None and found.path is not None and not cover.proof:
        # A gait and a bound below it: refine both where a shorter gait could lie.
        gap = close_gap(
            run,
            cover,
            lambda exchanges, previous: cover_call(exchanges, previous, new_levels=1)(),
            gap_inner_budget(
                options.certify, _grid_boxes_enumerated(stats), options.max_grid_boxes
            ),
            clock,
        )
        cover = gap.cover
        stats.detail["gap"] = gap.detail()
        if gap.chosen is not run.chosen:
            del found
            found = dataclasses.replace(run, chosen=gap.chosen).search()
    stats.seconds["certify"] = cover.seconds
    stats.detail["cover_levels"] = cover.history()
    stats.detail["cover_stopped"] = cover.stopped
    return cover, found


def _grid_boxes_enumerated(stats: Stats) -> int:
    """Grid boxes the automatic mode enumerated over all its levels (0 in the literal mode)."""
    levels = stats.detail.get("grid_levels")
    if not isinstance(levels, list):
        return 0
    return sum(int(h.get("boxes") or 0) for h in levels if isinstance(h, dict))


def _undecided(problem: PlanInput, stats: Stats, cover: CoverOutcome | None) -> Undecided:
    """Why there is neither a gait nor a proof, and what a larger budget would do."""
    bound = cover.lower_bound if cover is not None else None
    known = f" (lower bound {bound} exchanges)" if bound is not None else ""
    if stats.detail.get("grid_stopped") == "time_budget":
        return Undecided(
            "time_budget",
            bound,
            "the automatic mode stopped refining its grid at the time budget of "
            f"{problem.options.time_budget:g} s before it found a gait{known}; a longer time "
            "limit may find one or prove that none exists",
        )
    failures = stats.detail.get("solver_failures", 0)
    failures = failures if isinstance(failures, int) else 0
    if failures:
        return Undecided(
            "solver_failure",
            bound,
            f"{failures} cube program(s) failed to solve, so their sets hold no cubes; the "
            f"outer cover still connects start and target{known}",
        )
    if stats.detail.get("search_truncated"):
        return Undecided(
            "state_limit",
            bound,
            f"the search stopped at its limit of {problem.options.max_states:,} states before "
            f"reaching the target{known}; a larger limit may find a gait",
        )
    if cover is None:
        return Undecided(
            "certify_off",
            None,
            'no gait was found and certify is "off", so none was proven impossible',
        )
    resolution = cover.levels[-1].resolution if cover.levels else 0.0
    where = f"the outer cover with cells of {resolution:.3g} still connects start and target"
    if problem.cubes_per_cell != "auto":
        return Undecided(
            "cubes",
            bound,
            f"the paper's {problem.cubes_per_cell} cubes per set found no gait, but {where}"
            f'{known}: try cubes_per_cell "auto" or a larger p',
        )
    if cover.stopped == "box_budget":
        return Undecided(
            "box_budget",
            bound,
            f"{where}{known}; its next level would exceed {problem.options.max_cover_boxes:,} "
            "boxes (max_cover_boxes), so no proof was attempted past it",
        )
    if cover.stopped == "time_budget":
        return Undecided(
            "time_budget",
            bound,
            f'{where}{known}; a longer time limit (or certify "optimal") refines it further '
            "and may prove that no gait exists",
        )
    return Undecided(
        "tolerance",
        bound,
        f"{where}{known}, but no gait was found down to footpad tolerances of "
        f"{AUTO_FINEST_FRACTION:g} R",
    )


def _set_record(fset: FeasibleSet) -> ConvexSetRecord:
    rows = fset.rows
    return ConvexSetRecord(
        fset.cell.walls,
        fset.orientation,
        rows[:, :3].copy(),
        -rows[:, 3].copy(),
        fset.cell.lower.copy(),
        fset.cell.upper.copy(),
    )


def _plan_literal(planning: Planning, problem: PlanInput) -> GaitSearch:
    """The paper's mode: search its p cubes per set, implicitly or on the full arrangement."""
    sets, set_cubes = planning.sets, planning.set_cubes
    ends, stats, report = planning.ends, planning.stats, planning.report
    radius = float(problem.robot_radius)
    cubes, used = cubes_as_boxes(sets, set_cubes)
    start, target = ends.start, ends.target
    box_walls = np.array([sets[i].cell.walls for i in cubes.set_index], dtype=int).reshape(-1, 3)
    options = problem.options
    report("graph", 0.0)
    with _timed(stats, "graph"):
        stats.subcubes = count_subcubes(cubes) if len(cubes) else 0
        if options.arrangement == "full":
            nodes, grid = subcubes(cubes, options.max_subcubes, LITERAL_MIN_WIDTH_FRACTION * radius)
            graph_nx = subcube_graph(nodes, grid, ends, options.max_graph_edges)
            stats.subcubes = len(nodes)  # as built: without the slivers
            stats.graph_nodes = graph_nx.number_of_nodes()
            stats.graph_edges = graph_nx.number_of_edges()
    report("search", 0.0)
    with _timed(stats, "search"):
        if options.arrangement == "full":
            path = search_graph(graph_nx, nodes, ends)
            edges = np.array([(u, v) for u, v, _ in graph_nx.edges(keys=True)], dtype=int)
            limbs = np.array([k for _, _, k in graph_nx.edges(keys=True)], dtype=int)
            graph = GraphRecord(nodes, edges.reshape(-1, 2), limbs, implicit=False)
            reached = np.unique(nodes.set_index)
        else:
            found = search_boxes(
                cubes,
                start,
                target,
                ends.start_liftable,
                ends.target_liftable,
                LITERAL_MIN_WIDTH_FRACTION * radius,
                box_walls,
                ends.start_walls,
                ends.target_walls,
                max_states=options.max_states,
            )
            path = found.path
            stats.detail["search_truncated"] = found.truncated
            graph = _search_graph_record(found, cubes)
            stats.graph_nodes = found.states
            stats.graph_edges = max(0, found.states - 1)
            reached = found.reached_boxes
    stats.detail["arrangement"] = options.arrangement
    return GaitSearch(path, cubes, used, graph, box_walls, reached)


def _search_graph_record(found: SearchResult, cubes: Boxes) -> GraphRecord:
    """The implicit graph as searched: states as nodes, parent -> child transitions as edges."""
    box = found.box
    safe = np.maximum(box, 0)
    walls = cubes.walls if cubes.walls is not None and len(cubes) else None
    nodes = Boxes(
        found.lower,
        found.upper,
        box.copy(),
        np.where(box >= 0, cubes.orientation[safe] if len(cubes) else -1, -1),
        np.where(box[:, None] >= 0, cubes.liftable[safe] if len(cubes) else False, True),
        np.where(box[:, None] >= 0, walls[safe] if walls is not None else -1, -1),
    )
    child = np.flatnonzero(found.parent >= 0)
    edges = np.stack([found.parent[child], child], axis=1)
    return GraphRecord(nodes, edges, found.limb[child], implicit=True)


__all__ = ["plan", "BoxPath"]
