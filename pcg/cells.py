"""Step 1.1: find the cells I_i x I_j x I_k that hold a non-empty gait-feasible convex set.

Every cell holds up to three convex sets, one per unliftable limb (its orientation). Cells are
decided by geometry and small linear programs: wall triples further apart than the robot can
span are skipped outright; the rest get one LP over an outer (octagon) approximation of the
reach disc. The six limb permutations of a wall triple are the same set with axes permuted, so
only the sorted triple is examined and its sets are permuted into the other cells.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

# The public highspy.Highs wrapper prints a banner on stdout when constructed; the core class with
# output switched off before any other call prints nothing (stdout may carry a plan).
from highspy._core import HighsModelStatus, _Highs

from .constraints import EQUILIBRIUM_MARGIN, PAIR_LIMBS, CellConstraints
from .tunnel import Tunnel, segment_distances

_OCTAGON = np.array([[np.cos(a), np.sin(a)] for a in np.arange(8) * np.pi / 4])


@dataclass(frozen=True)
class FeasibleSet:
    """One convex set P^{o,a} and P^{o,b} and R of a cell, o = ``orientation``.

    ``canonical`` indexes the set of the sorted wall triple it was permuted from and ``perm`` maps
    axes: axis l of this set is axis perm[l] of the canonical one. ``lower``/``upper`` bound the
    set (from its LP outer approximation), in global s.
    """

    cell: CellConstraints
    orientation: int
    canonical: int
    perm: tuple[int, int, int]
    lower: np.ndarray
    upper: np.ndarray

    @property
    def rows(self) -> np.ndarray:
        return self.cell.set_rows(self.orientation)

    @property
    def liftable(self) -> tuple[int, int]:
        a, b = (x for x in range(3) if x != self.orientation)
        return a, b


def candidate_triples(tunnel: Tunnel, radius: float) -> list[tuple[int, int, int]]:
    """Sorted wall triples (repeats allowed, not all one wall) whose walls pairwise lie within
    the robot's span 2R."""
    near = segment_distances(tunnel) <= 2.0 * radius
    n = tunnel.n_walls
    triples = []
    for i in range(n):
        for j in np.flatnonzero(near[i, i:]) + i:
            for k in np.flatnonzero(near[i, j:] & near[j, j:]) + j:
                if not (i == j == k):
                    triples.append((i, int(j), int(k)))
    return triples


def _set_lp(
    tunnel: Tunnel, cell: CellConstraints, orientation: int, radius: float
) -> tuple[np.ndarray, np.ndarray]:
    """Constraint matrices of the LP outer approximation of one set, variables (s0, s1, s2, z)."""
    rows = cell.set_rows(orientation)
    a_ub = [np.concatenate([rows[:, :3], np.zeros((len(rows), 2))], axis=1)]
    b_ub = [-rows[:, 3] - EQUILIBRIUM_MARGIN * radius]
    for limb, wall in enumerate(cell.walls):
        # u.(x_l(s_l) - z) <= R for the octagon's directions u.
        base = tunnel.start[wall] - tunnel.offset[wall] * tunnel.tangent[wall]
        block = np.zeros((8, 5))
        block[:, limb] = _OCTAGON @ tunnel.tangent[wall]
        block[:, 3:] = -_OCTAGON
        a_ub.append(block)
        b_ub.append(radius - _OCTAGON @ base)
    return np.concatenate(a_ub), np.concatenate(b_ub)


def _polygon_bounds(
    rows: np.ndarray, lower: np.ndarray, upper: np.ndarray, margin: float
) -> tuple[np.ndarray, np.ndarray] | None:
    """Bounding box of {x in R^2 : rows[:, :2] x + rows[:, 2] <= -margin, lower <= x <= upper}
    by vertex enumeration (a handful of half-planes), or None when it is empty."""
    a = np.concatenate([rows[:, :2], _BOX_ROWS])
    b = np.concatenate([-rows[:, 2] - margin, upper, -lower])
    i, j = _line_pairs(a.shape[0])
    ai, aj = a[i], a[j]
    det = ai[:, 0] * aj[:, 1] - ai[:, 1] * aj[:, 0]
    ok = np.abs(det) > 1e-12
    ai, aj, bi, bj, det = ai[ok], aj[ok], b[i[ok]], b[j[ok]], det[ok]
    pts = np.empty((len(det), 2))
    pts[:, 0] = (bi * aj[:, 1] - bj * ai[:, 1]) / det
    pts[:, 1] = (ai[:, 0] * bj - aj[:, 0] * bi) / det
    inside = np.all(pts @ a.T <= b + 1e-9 * (1 + np.abs(b)), axis=1)
    if not inside.any():
        return None
    return pts[inside].min(axis=0), pts[inside].max(axis=0)


_BOX_ROWS = np.concatenate([np.eye(2), -np.eye(2)])  # x <= upper, -x <= -lower
_OTHER_PAIRS = ((1, 2), (0, 2), (0, 1))  # the two bracing pairs of each orientation


@lru_cache(maxsize=8)
def _line_pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Every pair i < j of n lines (np.triu_indices(n, 1)), built once per n."""
    return np.triu_indices(n, 1)


def set_bounds(
    tunnel: Tunnel,
    cell: CellConstraints,
    orientation: int,
    radius: float,
    memo: dict[tuple[int, int, bool], tuple[np.ndarray, np.ndarray] | None] | None = None,
) -> tuple[np.ndarray, np.ndarray] | None:
    """A bounding box of the set, or None when the set is empty: a friction polygon is empty,
    their ranges of the shared limb miss each other, or the LPs with an octagon around the
    reach disc are infeasible. The cheap polygon test runs first.

    ``memo`` (a dict kept by the caller for one tunnel, mu and radius) saves the first pair's
    polygon, which many cells share: it depends only on that pair's two walls, which of them
    holds the unliftable limb (its rows come from cell_constraints' memo of the wall pair), and
    those walls' whole lengths (the bounds before any tightening), so a saved result is the
    very arrays the computation gives."""
    pairs = _OTHER_PAIRS[orientation]
    if not (cell.pair_possible(pairs[0]) and cell.pair_possible(pairs[1])):
        return None
    margin = EQUILIBRIUM_MARGIN * radius
    lower, upper = cell.lower.astype(float), cell.upper.astype(float)  # copies
    for index, pair in enumerate(pairs):
        limbs = [orientation, 3 - pair - orientation]  # the pair's two limbs
        if index == 0 and memo is not None:
            l, m = PAIR_LIMBS[pair]
            key = (cell.walls[l], cell.walls[m], orientation == l)
            if key not in memo:
                rows = cell.pairs[pair][:, limbs + [3]]
                memo[key] = _polygon_bounds(rows, lower[limbs], upper[limbs], margin)
            box = memo[key]
        else:
            rows = cell.pairs[pair][:, limbs + [3]]
            box = _polygon_bounds(rows, lower[limbs], upper[limbs], margin)
        if box is None:
            return None
        lower[limbs] = np.maximum(lower[limbs], box[0])
        upper[limbs] = np.minimum(upper[limbs], box[1])
    if np.any(upper < lower):
        return None
    a_ub, b_ub = _set_lp(tunnel, cell, orientation, radius)
    # The reach disc bounds the set far more tightly than the polygons along long walls.
    box = _lp_box(a_ub, b_ub, lower, upper)
    if box is None:
        return None
    lower, upper = np.maximum(lower, box[0]), np.minimum(upper, box[1])
    if np.any(upper < lower):
        return None
    return lower, upper


@lru_cache(maxsize=8)
def _dense_layout(n_rows: int, n_cols: int) -> tuple[np.ndarray, np.ndarray]:
    """Row starts and column indices (int32) of a dense n_rows x n_cols matrix, row-wise."""
    starts = np.arange(0, n_rows * n_cols, n_cols, dtype=np.int32)
    return starts, np.tile(np.arange(n_cols, dtype=np.int32), n_rows)


def _lp_box(
    a_ub: np.ndarray, b_ub: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> tuple[np.ndarray, np.ndarray] | None:
    """Smallest and largest s_0, s_1, s_2 over {a_ub (s, z) <= b_ub, lower <= s <= upper}, or
    None when that is empty: up to six objectives over one HiGHS model, each warm-started from
    the last basis.

    An objective is skipped when an optimum found before it, in this model, already lies on
    its bound (s_i <= lower_i for a minimum, >= upper_i for a maximum): that point is in the
    feasible set (within HiGHS's tolerance, as any answer of the LP is), so the skipped LP's
    optimum is at most lower_i (resp. at least upper_i) and the caller's clamp to the bound
    makes it lower_i whatever it returned. The LP, feasible (the first one was optimal) and
    bounded (s is boxed, z only enters the constraints), is optimal. Most bounds of a set
    are reached this way (about 40% of the LPs on winding60 are skipped). Skipping changes
    which basis the next LP starts from, so a bound that an LP does tighten can move by the
    LP's rounding (1e-12 on winding60's sets); the planner's boxes are checked exactly
    (box_liftable), and a box is at most that much larger, an outer bound still."""
    n_rows, n_cols = a_ub.shape
    highs = _reused_highs()
    highs.clearModel()
    inf = highs.getInfinity()
    free = np.full(n_cols - 3, inf)
    highs.addVars(n_cols, np.concatenate([lower, -free]), np.concatenate([upper, free]))
    starts, columns = _dense_layout(n_rows, n_cols)
    highs.addRows(n_rows, np.full(n_rows, -inf), b_ub, a_ub.size, starts, columns, a_ub.ravel())
    found = np.stack([lower, upper]).astype(float)
    reached = np.zeros((2, 3), bool)  # an optimum so far lies on lower_i (row 0), upper_i (1)
    for axis in range(3):
        for side, sign in enumerate((1.0, -1.0)):
            if reached[side, axis]:
                continue
            cost = np.zeros(n_cols)
            cost[axis] = sign
            highs.changeColsCost(n_cols, columns[:n_cols], cost)
            highs.run()
            if highs.getModelStatus() != HighsModelStatus.kOptimal:
                return None
            point = np.asarray(highs.getSolution().col_value[:3])
            reached[0] |= point <= lower
            reached[1] |= point >= upper
            found[side, axis] = point[axis]
    return found[0], found[1]


_HIGHS = threading.local()


def _reused_highs() -> _Highs:
    """This thread's HiGHS instance, output and presolve off (options outlive clearModel):
    building one per set cost about a fifth of the LP time."""
    highs = getattr(_HIGHS, "instance", None)
    if highs is None:
        highs = _Highs()
        highs.setOptionValue("output_flag", False)
        highs.setOptionValue("presolve", "off")  # five columns: presolve costs more than it saves
        _HIGHS.instance = highs
    return highs
