"""Widen the footpad segments of a found gait with one convex program over the whole gait.

The search fixes the sequence of walls and moved limbs; every placement of a limb (from one
move to its next) then gets an interval [lo, hi] on its wall. Each posture box of the gait must
stay inside the convex set its two bracing pairs define: the friction rows hold at the worst
corner (linear in lo, hi) and every corner is reachable with its own disc centre (second-order
cones), exactly the constraints of the paper's cube program. Maximising the sum of the logs of
the widths balances the tolerance over all placements. The result is checked corner by corner;
if anything fails, the search's own segments are kept.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np

from .constraints import CORNER_SIGNS, EQUILIBRIUM_MARGIN, box_liftable, cell_constraints
from .cubes import accepting_inaccurate
from .search import BoxPath
from .tunnel import Tunnel

_SAFETY = 4.0  # the program keeps this many times the certification margins


def widen_path(
    tunnel: Tunnel,
    path: BoxPath,
    walls: list[tuple[int, int, int]],
    start: np.ndarray,
    target: np.ndarray,
    mu: float,
    radius: float,
    min_width: float,
) -> BoxPath:
    k = path.lower.shape[0]
    if k == 0:
        return path
    limbs = path.limb
    last_move = {l: max(i for i in range(k + 1) if limbs[i] == l) for l in set(limbs.tolist())}
    # placement[j][l]: variable index of limb l's interval at state j, or -1 when fixed.
    placement = -np.ones((k, 3), dtype=int)
    fixed = np.zeros((k, 3, 2))
    original: list[tuple[float, float]] = []
    bounds: list[tuple[float, float]] = []
    for l in range(3):
        current, value = -1, (start[l], start[l])
        for j in range(k):
            if limbs[j] == l:
                if last_move[l] == j:
                    current, value = -1, (target[l], target[l])
                else:
                    nxt = next(i for i in range(j + 1, k + 1) if limbs[i] == l)
                    current = len(original)
                    original.append((path.lower[nxt - 1, l], path.upper[nxt - 1, l]))
                    w = walls[j][l]
                    bounds.append((tunnel.offset[w], tunnel.offset[w] + tunnel.length[w]))
            placement[j, l] = current
            fixed[j, l] = value
    n = len(original)
    if n == 0:
        return path
    scale = radius
    orig = np.array(original) / scale
    wall_lo, wall_hi = (np.array(bounds, float) / scale).T
    # lo/hi of (state, limb) as affine maps of x = [lo_0..lo_{n-1}, hi_0..hi_{n-1}].
    lo_map = np.zeros((k, 3, 2 * n))
    hi_map = np.zeros((k, 3, 2 * n))
    lo_c = fixed[..., 0] / scale
    hi_c = fixed[..., 1] / scale
    for j in range(k):
        for l in range(3):
            p = placement[j, l]
            if p >= 0:
                lo_map[j, l, p] = 1.0
                hi_map[j, l, n + p] = 1.0
                lo_c[j, l] = hi_c[j, l] = 0.0
    centre_map, centre_c = 0.5 * (lo_map + hi_map), 0.5 * (lo_c + hi_c)
    half_map, half_c = 0.5 * (hi_map - lo_map), 0.5 * (hi_c - lo_c)
    x = cp.Variable(2 * n)
    rows_g, rows_h = [], []
    for j in range(k):
        cell = cell_constraints(tunnel, walls[j], mu)
        for pair in {int(limbs[j]), int(limbs[j + 1])}:
            for r in cell.pairs[pair]:
                coef, c0 = r[:3] * scale, r[3]
                # coef.centre + |coef|.half + c0 <= -margin (all in units of R after scaling).
                g = coef @ centre_map[j] + np.abs(coef) @ half_map[j]
                const = coef @ centre_c[j] + np.abs(coef) @ half_c[j] + c0
                rows_g.append(g / scale)
                rows_h.append((-_SAFETY * EQUILIBRIUM_MARGIN * radius - const) / scale)
    cons = [np.array(rows_g) @ x <= np.array(rows_h)]
    # Reach: the corner point of limb l is start_w + (s - offset_w) t_w, affine in x.
    corner_maps, corner_cs = [], []
    for j in range(k):
        on = list(walls[j])
        base = (tunnel.start[on] - tunnel.offset[on][:, None] * tunnel.tangent[on]) / scale
        for signs in CORNER_SIGNS:
            s_map = centre_map[j] + signs[:, None] * half_map[j]  # (3, 2n)
            s_c = centre_c[j] + signs * half_c[j]
            for l in range(3):
                corner_maps.append(np.outer(tunnel.tangent[on[l]], s_map[l]))
                corner_cs.append(base[l] + tunnel.tangent[on[l]] * s_c[l])
    pts_map = np.concatenate(corner_maps)  # (k*8*3*2, 2n)
    pts_c = np.concatenate(corner_cs)
    z = cp.Variable((k * 8, 2))
    pts = cp.reshape(pts_map @ x + pts_c, (k * 8 * 3, 2), order="C")
    zz = cp.reshape(cp.hstack([z, z, z]), (k * 8 * 3, 2), order="C")
    cons.append(cp.norm(pts - zz, 2, axis=1) <= 1.0 - 1e-7)
    lo_v, hi_v = x[:n], x[n:]
    floor = np.minimum(orig[:, 1] - orig[:, 0], min_width / scale)
    cons += [lo_v >= wall_lo, hi_v <= wall_hi, hi_v - lo_v >= floor * (1 - 1e-6)]
    problem = cp.Problem(cp.Maximize(cp.sum(cp.log(hi_v - lo_v))), cons)
    try:
        with accepting_inaccurate():
            problem.solve(solver=cp.CLARABEL)
    except cp.SolverError:
        return path
    if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or x.value is None:
        return path
    # Solver tolerance may leave an end a hair outside its wall: clip, then certify.
    sol = x.value * scale
    sol[:n] = np.clip(sol[:n], wall_lo * scale, wall_hi * scale)
    sol[n:] = np.clip(sol[n:], sol[:n], wall_hi * scale)
    lower = np.where(placement >= 0, sol[np.maximum(placement, 0)], fixed[..., 0])
    upper = np.where(placement >= 0, sol[n + np.maximum(placement, 0)], fixed[..., 1])
    lower = np.where(path.point, path.lower, lower)
    upper = np.where(path.point, path.upper, upper)
    widened = BoxPath(lower, upper, path.point, path.box, path.limb)
    return widened if _certified(tunnel, widened, walls, mu, radius) else path


def _certified(tunnel, path: BoxPath, walls, mu, radius) -> bool:
    for j in range(path.lower.shape[0]):
        cell = cell_constraints(tunnel, walls[j], mu)
        ok = box_liftable(tunnel, cell, radius, path.lower[j : j + 1], path.upper[j : j + 1])[0]
        if not (ok[path.limb[j]] and ok[path.limb[j + 1]]):
            return False
        if np.any(path.upper[j] < path.lower[j]):
            return False
    return True
