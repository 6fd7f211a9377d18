"""The outer cover: boxes that MAY hold a feasible posture, for lower bounds and proofs of no path.

The planner's boxes lie inside the feasible postures F, so a gait found in them is real, but
"none found" proves nothing. This module covers F from outside: every wall is cut into cells of
at most ``h``, and a box (one cell per limb) is kept unless a sound test shows it holds no
feasible posture. The same moves are searched (lifting limb a moves along axis a between boxes
that share the other two cells, allowed when those two limbs may be braced there), so:

- every real gait maps to a path of the cover with no more moves (each posture to the box of
  its cells), hence the fewest moves from S to T in the cover is a lower bound on every gait;
- if S and T are disconnected in the cover, no gait exists.

The model bounded is the checker's: a posture is feasible when its footholds fit in a disc of
radius R (1 + 1e-9) and two distinct limb pairs are in strict equilibrium with a slack of
1e-9 R in the cone form mu d.n - |d.t| (every planner mode keeps more than that).

Tests, all sound (they never drop a box holding a feasible posture):
- pair (two cells): exact. d = x_m - x_l is affine in the two wall positions, the friction
  conditions are four linear inequalities in d, and the best common slack over the cell
  rectangle is a two-variable LP solved by enumerating its candidate vertices. So d = 0 (two
  cells meeting at a wall vertex) is decided by the directions d takes there, and two feet on
  one wall are never braced. Cells further apart than 2R are never paired.
- reach (three cells): the smallest enclosing radius is 1-Lipschitz in the footholds, so the
  radius of the cell centres minus the largest half cell length must not exceed R.
The start footholds are extra point cells, as in the planner's grid: a limb that has not moved
stays exactly at its start foothold and is never placed back into a point cell.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass

import numpy as np

from .fibres import search_fibres
from .grid import GridBoxes
from .tunnel import Tunnel, segment_distances

CHECKER_SLACK = 1e-9  # the model's equilibrium slack and reach tolerance, times R
_ROW_PAIRS = list(itertools.combinations(range(4), 2))
_ROW_TRIPLES = list(itertools.combinations(range(4), 3))
_BOX_CHUNK = 2_000_000


@dataclass(frozen=True)
class CoverCells:
    """Cells of the cover: regular cells of every wall, then one point cell per limb (its
    start foothold). lower/upper : (C,) global s; wall : (C,) 0-based; regular : (C,) bool."""

    lower: np.ndarray
    upper: np.ndarray
    wall: np.ndarray
    regular: np.ndarray

    @property
    def point_cell(self) -> np.ndarray:
        """(3,) index of each limb's point cell."""
        return np.arange(self.lower.shape[0] - 3, self.lower.shape[0])


@dataclass(frozen=True)
class CoverResult:
    """One outer cover and its search.

    resolution : the largest cell length; boxes : boxes in the cover (0 when over budget);
    estimate : the upper bound on its boxes made before building it;
    lower_bound : fewest exchanges from S to T in the cover, None when they are disconnected
    (a proof of no path) or when the cover was not built: ``over_budget`` then names the
    budget ("box_budget" or "time_budget") its estimate exceeded;
    reached_walls : 0-based walls touched by the boxes reachable from S;
    reached_lower/reached_upper/reached_walls_per_box : (K, 3) the reachable boxes (for a proof);
    seconds : time spent.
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

    @property
    def disconnected(self) -> bool:
        return self.lower_bound is None and self.over_budget is None


def cover_cells(tunnel: Tunnel, h: float, start: np.ndarray, start_walls) -> CoverCells:
    """Uniform cells of at most ``h`` on every wall, plus the three start point cells."""
    lows, highs, walls = [], [], []
    for w in range(tunnel.n_walls):
        n = max(1, int(np.ceil(float(tunnel.length[w]) / h - 1e-9)))
        edges = tunnel.offset[w] + np.linspace(0.0, float(tunnel.length[w]), n + 1)
        lows.append(edges[:-1])
        highs.append(edges[1:])
        walls.append(np.full(n, w))
    lower = np.concatenate(lows + [np.asarray(start, float)])
    upper = np.concatenate(highs + [np.asarray(start, float)])
    wall = np.concatenate(walls + [np.asarray(start_walls, int)])
    regular = np.ones(lower.shape[0], bool)
    regular[-3:] = False
    return CoverCells(lower, upper, wall, regular)


def _pair_slack(tunnel: Tunnel, mu: float, wi: int, wj: int, ui, vi) -> np.ndarray:
    """Best common slack of the four friction inequalities over cell rectangles.

    ui (N, 2) local [lo, hi] positions on wall ``wi`` of limb l, vi (N, 2) on wall ``wj`` of
    limb m. Returns (N,) max over the rectangle of min_k -g_k.d / |g_k| (plane units): the pair
    can be braced somewhere in the rectangle with slack > x iff the value is > x.
    """
    t_i, n_i = tunnel.tangent[wi], tunnel.normal[wi]
    t_j, n_j = tunnel.tangent[wj], tunnel.normal[wj]
    g = np.array([t_i - mu * n_i, -t_i - mu * n_i, t_j + mu * n_j, -t_j + mu * n_j])
    g /= np.linalg.norm(g, axis=1, keepdims=True)
    # g_k.d = alpha_k u + beta_k v + gamma_k with d = (P_j + v t_j) - (P_i + u t_i).
    alpha, beta = -(g @ t_i), g @ t_j
    gamma = g @ (tunnel.start[wj] - tunnel.start[wi])
    u0, u1, v0, v1 = ui[:, 0:1], ui[:, 1:2], vi[:, 0:1], vi[:, 1:2]
    cu = [u0, u1, u0, u1]
    cv = [v0, v0, v1, v1]
    with np.errstate(divide="ignore", invalid="ignore"):
        for k, m in _ROW_PAIRS:
            da, db, dg = alpha[k] - alpha[m], beta[k] - beta[m], gamma[k] - gamma[m]
            for u in (u0, u1):
                cu.append(u)
                cv.append(-(dg + da * u) / db)
            for v in (v0, v1):
                cu.append(-(dg + db * v) / da)
                cv.append(v)
        for k, m, q in _ROW_TRIPLES:
            a = np.array(
                [[alpha[k] - alpha[m], beta[k] - beta[m]], [alpha[k] - alpha[q], beta[k] - beta[q]]]
            )
            rhs = -np.array([gamma[k] - gamma[m], gamma[k] - gamma[q]])
            det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
            x = (rhs[0] * a[1, 1] - rhs[1] * a[0, 1]) / det
            y = (a[0, 0] * rhs[1] - a[1, 0] * rhs[0]) / det
            cu.append(np.broadcast_to(x, u0.shape))
            cv.append(np.broadcast_to(y, v0.shape))
    u = np.clip(np.nan_to_num(np.concatenate(cu, axis=1), nan=0.0), u0, u1)
    v = np.clip(np.nan_to_num(np.concatenate(cv, axis=1), nan=0.0), v0, v1)
    values = alpha[:, None, None] * u + beta[:, None, None] * v + gamma[:, None, None]
    return (-values.max(axis=0)).max(axis=1)


def pair_relation(tunnel: Tunnel, mu: float, radius: float, cells: CoverCells) -> np.ndarray:
    """(P, 2) cell pairs (on different walls) that may be braced: within 2R and with a
    positive best slack over their rectangle."""
    threshold = 0.1 * CHECKER_SLACK * radius / np.sqrt(1.0 + mu * mu)
    near = segment_distances(tunnel) <= 2.0 * radius * (1 + CHECKER_SLACK)
    local_lo = cells.lower - tunnel.offset[cells.wall]
    local_hi = cells.upper - tunnel.offset[cells.wall]
    mid = (
        tunnel.start[cells.wall]
        + (0.5 * (local_lo + local_hi))[:, None] * tunnel.tangent[cells.wall]
    )
    half = 0.5 * (local_hi - local_lo)
    by_wall = [np.flatnonzero(cells.wall == w) for w in range(tunnel.n_walls)]
    found = []
    for wi in range(tunnel.n_walls):
        for wj in range(wi + 1, tunnel.n_walls):
            if not near[wi, wj]:
                continue
            ci, cj = by_wall[wi], by_wall[wj]
            gap = np.linalg.norm(mid[ci][:, None] - mid[cj][None], axis=-1)
            close = gap - half[ci][:, None] - half[cj][None] <= 2.0 * radius * (1 + CHECKER_SLACK)
            a, b = np.nonzero(close)
            if not a.size:
                continue
            ia, jb = ci[a], cj[b]
            ui = np.stack([local_lo[ia], local_hi[ia]], axis=1)
            vi = np.stack([local_lo[jb], local_hi[jb]], axis=1)
            ok = _pair_slack(tunnel, mu, wi, wj, ui, vi) > threshold
            found.append(np.stack([ia[ok], jb[ok]], axis=1))
    pairs = np.concatenate(found) if found else np.empty((0, 2), int)
    return pairs


def _csr(pairs: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    both = np.concatenate([pairs, pairs[:, ::-1]])
    order = np.lexsort((both[:, 1], both[:, 0]))
    both = both[order]
    indptr = np.searchsorted(both[:, 0], np.arange(n + 1))
    return indptr, both[:, 1]


def _reach_ok(tunnel: Tunnel, cells: CoverCells, radius: float, idx: np.ndarray) -> np.ndarray:
    """(M,) bool: the three cells may hold footholds within reach (1-Lipschitz radius test)."""
    from .constraints import _radius_squared

    local = 0.5 * (cells.lower + cells.upper) - tunnel.offset[cells.wall]
    mid = tunnel.start[cells.wall] + local[:, None] * tunnel.tangent[cells.wall]
    half = 0.5 * (cells.upper - cells.lower)
    p = mid[idx]  # (M, 3, 2)

    def sq(a: int, b: int) -> np.ndarray:
        d = p[:, a] - p[:, b]
        return np.einsum("ij,ij->i", d, d)

    r = np.sqrt(np.maximum(_radius_squared(sq(1, 2), sq(0, 2), sq(0, 1)), 0.0))
    return r - half[idx].max(axis=1) <= radius * (1 + CHECKER_SLACK) + 1e-12 * radius


def count_boxes(indptr: np.ndarray, neighbours: np.ndarray, cells: CoverCells) -> int:
    """Upper bound on the boxes the cover enumerates (before the reach test)."""
    degree = np.diff(indptr)
    return int(3 * np.sum(degree.astype(np.int64) ** 2))


def enumerate_cover(
    tunnel: Tunnel, cells: CoverCells, radius: float, indptr, neighbours
) -> GridBoxes:
    """Every box (one cell per limb) with two pairs that may be braced and possible reach."""
    n = cells.lower.shape[0]
    points = cells.point_cell
    axis_ok = np.tile(cells.regular[:, None], (1, 3))
    axis_ok[points, np.arange(3)] = True  # limb a may use its own point cell
    parts = []
    for o in range(3):
        a, b = [x for x in range(3) if x != o]
        centre = np.flatnonzero(axis_ok[:, o])
        for c in centre:
            nb = neighbours[indptr[c] : indptr[c + 1]]
            na, nb_ = nb[axis_ok[nb, a]], nb[axis_ok[nb, b]]
            if not na.size or not nb_.size:
                continue
            idx = np.empty((na.size * nb_.size, 3), dtype=np.int64)
            idx[:, o] = c
            idx[:, a] = np.repeat(na, nb_.size)
            idx[:, b] = np.tile(nb_, na.size)
            parts.append(idx)
    if not parts:
        empty = np.empty((0, 3))
        return GridBoxes(
            empty.astype(np.int64), empty, empty, empty.astype(bool), empty.astype(int)
        )
    idx = np.concatenate(parts)
    keys = (idx[:, 0] * n + idx[:, 1]) * n + idx[:, 2]
    _, first = np.unique(keys, return_index=True)
    idx = idx[np.sort(first)]
    keep = np.concatenate(
        [
            _reach_ok(tunnel, cells, radius, idx[c : c + _BOX_CHUNK])
            for c in range(0, len(idx), _BOX_CHUNK)
        ]
    )
    idx = idx[keep]
    pair_keys = np.sort(neighbours.astype(np.int64) + n * np.repeat(np.arange(n), np.diff(indptr)))
    liftable = np.empty(idx.shape, bool)
    for x in range(3):
        l, m = [y for y in range(3) if y != x]
        key = idx[:, l] * n + idx[:, m]
        if not pair_keys.size:
            liftable[:, x] = False
            continue
        pos = np.minimum(np.searchsorted(pair_keys, key), pair_keys.size - 1)
        liftable[:, x] = pair_keys[pos] == key
    lower = cells.lower[idx]
    upper = cells.upper[idx]
    return GridBoxes(idx, lower, upper, liftable, cells.wall[idx])


def search_cover(
    boxes: GridBoxes, cells: CoverCells, target: np.ndarray
) -> tuple[int | None, np.ndarray]:
    """Fewest moves from the start box to T (None if unreachable) and the (M,) depths."""
    points = cells.point_cell
    is_start = np.all(boxes.index == points[None], axis=1)
    if not is_start.any():
        return None, np.full(boxes.index.shape[0], -1)
    start_box = int(np.flatnonzero(is_start)[0])
    tol = 1e-9 * (1.0 + np.abs(target))
    inside = (boxes.lower - tol <= target[None]) & (target[None] <= boxes.upper + tol)
    goal_ok = boxes.liftable.copy()
    for a in range(3):
        others = [x for x in range(3) if x != a]
        goal_ok[:, a] &= inside[:, others].all(axis=1)
    placeable = boxes.liftable & cells.regular[boxes.index]
    search = search_fibres(boxes, start_box, goal_ok, placeable)
    if search.goal_box < 0:
        return None, search.depth
    return int(search.depth[search.goal_box]) + 1, search.depth


def outer_cover(
    tunnel: Tunnel,
    mu: float,
    radius: float,
    start: np.ndarray,
    start_walls,
    target: np.ndarray,
    h: float,
    max_boxes: int,
    max_seconds: float = float("inf"),
    seconds_per_box: float = 0.0,
) -> CoverResult:
    """Build the outer cover with cells of at most ``h`` and search it from S to T.

    It is not built (``over_budget`` says why) when its estimated boxes exceed ``max_boxes``
    or, at ``seconds_per_box``, would take more than ``max_seconds``."""
    t0 = time.perf_counter()
    cells = cover_cells(tunnel, h, start, start_walls)
    pairs = pair_relation(tunnel, mu, radius, cells)
    indptr, neighbours = _csr(pairs, cells.lower.shape[0])
    estimate = count_boxes(indptr, neighbours, cells)
    over = None
    if estimate > max_boxes:
        over = "box_budget"
    elif estimate * seconds_per_box > max_seconds:
        over = "time_budget"
    if over is not None:
        none3 = np.empty((0, 3))
        return CoverResult(
            h,
            0,
            estimate,
            None,
            over,
            (),
            none3,
            none3,
            none3.astype(int),
            time.perf_counter() - t0,
        )
    boxes = enumerate_cover(tunnel, cells, radius, indptr, neighbours)
    bound, depth = search_cover(boxes, cells, np.asarray(target, float))
    reached = depth >= 0
    walls = tuple(sorted({int(w) for w in np.unique(boxes.wall[reached])}))
    return CoverResult(
        h,
        int(boxes.index.shape[0]),
        estimate,
        bound,
        None,
        walls,
        boxes.lower[reached],
        boxes.upper[reached],
        boxes.wall[reached],
        time.perf_counter() - t0,
    )
