"""Helpers of the pcg tests: contract JSON <-> pcg data, and running plans through the checker.

Requests become ``PlanInput`` and outputs become plan dicts through ``schemas.convert``, the
conversions the CLI and the service use (the request is validated by ``schemas.request`` on the
way). Every plan a test produces goes through ``plan_checked``, which runs the independent
checker (tests/plan_checker.py) on it. Access to pipeline internals (the sets and cubes of a
tunnel) is wrapped here, so that a change of those internals is fixed in one place.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from plan_checker import check_plan

from pcg.cells import candidate_triples
from pcg.fanout import permuted_sets, solve_triples
from pcg.model import PlanInput, PlanOptions, PlanOutput, Stats, Step
from pcg.pipeline import plan
from pcg.planning import Planning
from pcg.tunnel import Tunnel, build_tunnel
from pcg.validate import planning_radius, validate
from schemas import convert
from schemas.request import PlanRequest

# PlanOptions that schemas.convert takes from a deployment's RequestLimits.
LIMIT_FIELDS = ("max_subcubes", "max_grid_boxes")


def request_to_input(request: dict, **options) -> PlanInput:
    """PlanInput of a contract request, by ``schemas.convert.request_to_input``; ``options``
    override PlanOptions (e.g. max_subcubes, max_graph_edges, workers). Unlike the service
    (workers = 1), ``workers`` keeps PlanOptions' default unless given."""
    workers = options.pop("workers", PlanOptions().workers)
    limits = convert.RequestLimits(**{k: options.pop(k) for k in LIMIT_FIELDS if k in options})
    problem = convert.request_to_input(PlanRequest.model_validate(request), limits, workers)
    if options:
        problem = dataclasses.replace(
            problem, options=dataclasses.replace(problem.options, **options)
        )
    return problem


def walls_array(request: dict) -> np.ndarray:
    """(n, 2, 2) wall array of a request's ``tunnel.walls``."""
    return request_to_input(request).walls


def output_to_result(output: PlanOutput) -> dict:
    """The contract plan JSON of a pipeline output (``schemas.convert.output_to_result``)."""
    return convert.output_to_result(output).model_dump(mode="json")


def steps_to_result(steps: list[Step]) -> dict:
    """The contract plan dict of a gait's steps (status "found")."""
    return output_to_result(PlanOutput("found", steps, Stats()))


def run(request: dict, **options) -> tuple[PlanOutput, dict]:
    """Plan ``request``; returns the pipeline output and its contract plan dict (unchecked)."""
    output = plan(request_to_input(request, **options))
    return output, output_to_result(output)


def plan_checked(request: dict, min_segment: float = 0.0, **options) -> tuple[PlanOutput, dict]:
    """Plan ``request`` and assert that the independent checker accepts the result."""
    output, result = run(request, **options)
    assert_checked(request, result, min_segment)
    return output, result


def assert_checked(request: dict, result: dict, min_segment: float = 0.0) -> None:
    violations = check_plan(request, result, min_segment)
    assert not violations, (
        f"{len(violations)} checker violation(s) for mode {request.get('cubes_per_cell')!r}, "
        f"start {request['start']}, target {request['target']}:\n  " + "\n  ".join(violations[:20])
    )


def moved_segment_widths(result: dict) -> list[float]:
    """Widths of the segments of footpads in flight: moved, not yet at their final foothold
    (the footpads whose tolerance the contract asks to be wide)."""
    steps = result["steps"]
    moved = [s["moved_limb"] for s in steps]
    widths = []
    for k in range(1, len(steps)):
        limb = moved[k]
        if limb in moved[k + 1 :]:
            lo, hi = steps[k]["segments"][limb - 1]
            widths.append(hi - lo)
    return widths


def tunnel_of(request: dict) -> Tunnel:
    return build_tunnel(walls_array(request))


def sets_and_cubes(request: dict, p: int):
    """Every non-empty convex set of the request's tunnel and its p cubes, as the literal
    pipeline computes them: (tunnel, sets, cubes) with cubes[i] = (lower, upper) (k, 3) of
    sets[i]."""
    from pcg.cells import candidate_triples
    from pcg.fanout import permuted_sets, solve_triples

    tunnel = tunnel_of(request)
    mu, radius = float(request["friction"]), float(request["robot_radius"])
    chunk = solve_triples(walls_array(request), mu, radius, candidate_triples(tunnel, radius), p)
    sets, cubes = permuted_sets(tunnel, mu, chunk.solutions)
    return tunnel, sets, cubes


def planning_before_auto(problem: PlanInput) -> tuple[PlanInput, Planning]:
    """The planner's state before the automatic mode runs, as pcg.pipeline.plan builds it."""
    tunnel, ends = validate(problem)
    radius = planning_radius(tunnel, float(problem.robot_radius))
    problem = dataclasses.replace(problem, robot_radius=radius)
    walls = np.asarray(problem.walls, float)
    triples = candidate_triples(tunnel, radius)
    result = solve_triples(walls, float(problem.friction), radius, triples, 1, None)
    solutions = sorted(result.solutions, key=lambda s: (s.triple, s.orientation))
    sets, set_cubes = permuted_sets(tunnel, float(problem.friction), solutions)
    stats = Stats(mode="auto", seconds={"cubes": 0.0})
    return problem, Planning(tunnel, sets, set_cubes, ends, stats, lambda stage, f: None)
