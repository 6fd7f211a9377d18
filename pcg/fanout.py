"""Steps 1.1-1.2 as independent work units, so cells can be solved in parallel.

The candidate wall triples are split into chunks; ``solve_triples`` decides every set of a chunk
and approximates it with its cubes, from plain arrays (picklable, so a process pool or a Dask
cluster can run it); ``expand`` permutes the solved sorted triples into all their cells.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass

import numpy as np

from .cells import FeasibleSet, set_bounds
from .constraints import CellConstraints, cell_constraints
from .cubes import solve_cubes_checked
from .tunnel import Tunnel, WallTriple, build_tunnel, wall_triple

# The six limb permutations, in itertools' order.
_PERMUTATIONS: list[tuple[int, int, int]] = [
    (a, b, c) for a, b, c in itertools.permutations(range(3))
]


@dataclass(frozen=True)
class SetSolution:
    """One non-empty set of a sorted wall triple with its bounds and cubes (k, 3) in global s."""

    triple: tuple[int, int, int]
    orientation: int
    lower: np.ndarray
    upper: np.ndarray
    cube_lower: np.ndarray
    cube_upper: np.ndarray


@dataclass(frozen=True)
class ChunkResult:
    solutions: list[SetSolution]
    seconds_cells: float
    seconds_cubes: float
    solver_failures: int = 0


def solve_triples(
    walls: np.ndarray,
    mu: float,
    radius: float,
    triples: list[tuple[int, int, int]],
    p: int,
    max_iter: int | None = None,
) -> ChunkResult:
    """Decide and approximate every set of the given sorted triples with p cubes each
    (``max_iter`` caps the cube solver's iterations; failures are counted, not raised)."""
    tunnel = build_tunnel(walls)
    solutions = []
    t_cells = t_cubes = 0.0
    memo: dict[tuple[int, int, bool], tuple[np.ndarray, np.ndarray] | None] = {}
    polygons: dict = {}
    failures = 0
    for triple in triples:
        t0 = time.perf_counter()
        cell = cell_constraints(tunnel, triple, mu, memo)
        found = []
        for orientation in range(3):
            box = set_bounds(tunnel, cell, orientation, radius, polygons)
            if box is not None:
                found.append((orientation, box))
        t1 = time.perf_counter()
        t_cells += t1 - t0
        for orientation, (lower, upper) in found:
            fset = FeasibleSet(cell, orientation, -1, (0, 1, 2), lower, upper)
            lo, hi, failed = solve_cubes_checked(tunnel, fset, radius, p, max_iter)
            failures += failed
            solutions.append(SetSolution(wall_triple(triple), orientation, lower, upper, lo, hi))
        t_cubes += time.perf_counter() - t1
    return ChunkResult(solutions, t_cells, t_cubes, failures)


def chunked(items: list, chunks: int) -> list[list]:
    chunks = max(1, min(chunks, len(items)))
    return [items[i::chunks] for i in range(chunks)]


def permuted_sets(
    tunnel: Tunnel, mu: float, solutions: list[SetSolution]
) -> tuple[list[FeasibleSet], list[tuple[np.ndarray, np.ndarray]]]:
    """All sets (the six limb permutations of each solved triple, distinct cells only) and the
    cubes of each, as (lower, upper) with the axes permuted."""
    sets: list[FeasibleSet] = []
    cubes: list[tuple[np.ndarray, np.ndarray]] = []
    cells: dict[WallTriple, CellConstraints] = {}
    memo: dict[tuple[int, int, bool], tuple[np.ndarray, np.ndarray] | None] = {}
    for index, sol in enumerate(solutions):
        seen = set()
        for perm in _PERMUTATIONS:
            walls = wall_triple(sol.triple[perm[l]] for l in range(3))
            orientation = perm.index(sol.orientation)
            if (walls, orientation) in seen:
                continue
            seen.add((walls, orientation))
            if walls not in cells:
                cells[walls] = cell_constraints(tunnel, walls, mu, memo)
            order = list(perm)
            sets.append(
                FeasibleSet(
                    cells[walls], orientation, index, perm, sol.lower[order], sol.upper[order]
                )
            )
            cubes.append((sol.cube_lower[:, order], sol.cube_upper[:, order]))
    return sets, cubes
