"""What is benchmarked: the packaged examples as requests and planner inputs, the winding
tunnels of section 3b, the canonical sets of section 4, and the case lists of each section.

Requests become a :class:`pcg.model.PlanInput` through :func:`schemas.convert.request_to_input`,
the conversion the CLI and the service use.
"""

from __future__ import annotations

import json
import sys

from benchmarks.harness import ROOT

EXAMPLES = ROOT / "pcg" / "examples"

# Section 1 (and 3, which divides its winding60 totals by the paper's).
PIPELINE_EXAMPLES = ("straight", "paper", "bend", "winding60")
PIPELINE_MODES = (5, 10, "auto")
# Section 2: the paper example through the CLI.
CLI_MODES = (10, "auto")
# Section 3b: winding_centre(k, seed=0) for these k, per (mode, workers); workers 0 = default.
SERIES_SEGMENTS = (3, 6, 12, 24, 30)
SERIES_RUNS = ((10, 1), (10, 0), ("auto", 0))
# Section 4d: (example, p) planned with both arrangements.
ARRANGEMENT_CASES = (("straight", 3), ("straight", 5), ("straight", 10), ("bend", 3))
# Section 4e: below the forking threshold, forced to fork.
FORCED_PARALLEL_EXAMPLES = ("paper", "bend")
# Section 4g: (example, p) whose search stage is timed alone.
SEARCH_CASES = (("bend", 10), ("winding60", 10))


def example_request(name: str, mode) -> dict:
    """The packaged example ``name`` (a request document) with ``cubes_per_cell`` = mode."""
    doc = json.loads((EXAMPLES / f"{name}.json").read_text(encoding="utf-8"))
    doc["cubes_per_cell"] = mode
    return doc


def request_input(doc: dict, workers: int | None = None):
    """The PlanInput of a request document, as the CLI converts it; ``workers`` None keeps
    PlanOptions' default (one process per CPU for tunnels large enough)."""
    from pcg.model import PlanOptions
    from schemas.convert import request_to_input
    from schemas.request import PlanRequest

    if workers is None:
        workers = PlanOptions().workers
    return request_to_input(PlanRequest.model_validate(doc), workers=workers)


def load_input(name: str, mode, arrangement: str = "lazy", workers: int | None = None):
    """The packaged example ``name`` as a PlanInput with cubes_per_cell = mode."""
    return request_input({**example_request(name, mode), "arrangement": arrangement}, workers)


def series_request(segments: int, mode) -> dict | None:
    """The request of section 3b's winding tunnel of ``segments`` segments (None when the
    corridor has no start or target posture)."""
    tests = str(ROOT / "tests")
    if tests not in sys.path:
        sys.path.insert(0, tests)
    import tunnels

    from pcg.examples.generate import winding_centre

    return tunnels.corridor(*winding_centre(segments, seed=0), cubes_per_cell=mode)


def canonical_sets(name: str):
    """The non-empty sets of the sorted wall triples (what pcg.fanout solves)."""
    from pcg.cells import FeasibleSet, candidate_triples, set_bounds
    from pcg.constraints import cell_constraints
    from pcg.tunnel import build_tunnel

    inp = load_input(name, 5)
    tunnel = build_tunnel(inp.walls)
    radius, mu = inp.robot_radius, inp.friction
    sets = []
    for triple in candidate_triples(tunnel, radius):
        cell = cell_constraints(tunnel, triple, mu)
        for o in range(3):
            box = set_bounds(tunnel, cell, o, radius)
            if box is not None:
                sets.append(FeasibleSet(cell, o, -1, (0, 1, 2), box[0], box[1]))
    return inp, tunnel, sets
