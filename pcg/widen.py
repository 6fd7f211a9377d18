"""Widen the footpad segments of a found gait with one convex program over the whole gait.

The search fixes the sequence of walls and moved limbs; every placement of a limb (from one
move to its next) then gets an interval [lo, hi] on its wall. Each posture box of the gait must
stay inside the convex set its two bracing pairs define: the friction rows hold at the worst
corner (linear in lo, hi) and every corner is reachable with its own disc centre (second-order
cones), exactly the constraints of the paper's cube program. Maximising the sum of the logs of
the widths balances the tolerance over all placements (exponential cones). The program goes to
Clarabel directly (pcg.conic) as sparse rows, so its size grows with the gait's length only.
The result is checked corner by corner; if anything fails, the search's own segments are kept.
"""

from __future__ import annotations

import numpy as np

from . import conic
from .conic import SparseRows
from .constraints import CORNER_SIGNS, EQUILIBRIUM_MARGIN, box_liftable, cell_constraints
from .errors import SolverFailure
from .search import BoxPath
from .tunnel import Tunnel, WallTriple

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
    # Variables: x = [lo (n), hi (n)] in units of R, a disc centre (2) per state and corner,
    # t (n) with t_i <= log(hi_i - lo_i); maximise sum(t).
    n_z = 2 * k * 8
    size = 2 * n + n_z + n
    fixed_scaled = fixed / scale
    program = conic.ConicRows(size)
    friction = _friction_rows(tunnel, walls, limbs, placement, fixed_scaled, mu, radius, n, size)
    program.at_most(*friction)
    reach = _reach_rows(tunnel, walls, placement, fixed_scaled, radius, n, size)
    program.second_order(*reach, 3)
    floor = np.minimum(orig[:, 1] - orig[:, 0], min_width / scale)
    lo_i, hi_i, t_i = np.arange(n), n + np.arange(n), 2 * n + n_z + np.arange(n)
    program.at_most(SparseRows.select(lo_i, size, -1.0), -wall_lo)
    program.at_most(SparseRows.select(hi_i, size), wall_hi)
    program.at_most(
        SparseRows.select(lo_i, size) + SparseRows.select(hi_i, size, -1.0), -floor * (1 - 1e-6)
    )
    # (t_i, 1, hi_i - lo_i) in the exponential cone, i.e. exp(t_i) <= hi_i - lo_i.
    cone = np.arange(n)
    exp_rows = SparseRows.of(
        (3 * n, size),
        np.concatenate([-np.ones(n), np.ones(n), -np.ones(n)]),
        np.concatenate([3 * cone, 3 * cone + 2, 3 * cone + 2]),
        np.concatenate([t_i, lo_i, hi_i]),
    )
    program.exponential(exp_rows, np.tile([0.0, 1.0, 0.0], n))
    q = np.zeros(size)
    q[t_i] = -1.0
    try:
        solution, _ = conic.solve(q, program)
    except SolverFailure:
        return path
    if solution is None:
        return path
    # Solver tolerance may leave an end a hair outside its wall: clip, then certify.
    sol = solution[: 2 * n] * scale
    sol[:n] = np.clip(sol[:n], wall_lo * scale, wall_hi * scale)
    sol[n:] = np.clip(sol[n:], sol[:n], wall_hi * scale)
    lower = np.where(placement >= 0, sol[np.maximum(placement, 0)], fixed[..., 0])
    upper = np.where(placement >= 0, sol[n + np.maximum(placement, 0)], fixed[..., 1])
    lower = np.where(path.point, path.lower, lower)
    upper = np.where(path.point, path.upper, upper)
    widened = BoxPath(lower, upper, path.point, path.box, path.limb)
    return widened if _certified(tunnel, widened, walls, mu, radius) else path


def _friction_rows(
    tunnel: Tunnel,
    walls: list[tuple[int, int, int]],
    limbs: np.ndarray,
    placement: np.ndarray,
    fixed: np.ndarray,
    mu: float,
    radius: float,
    n: int,
    size: int,
) -> tuple[SparseRows, np.ndarray]:
    """The friction rows of both bracing pairs of every state at the worst corner:
    coef.centre + |coef|.half + c0 <= -margin, in units of R (variables lo, hi of x)."""
    data, rows, cols, rhs = [], [], [], []
    row = 0
    memo: dict = {}  # the wall pairs' rows, shared by many states
    for j in range(placement.shape[0]):
        cell = cell_constraints(tunnel, walls[j], mu, memo)
        for pair in {int(limbs[j]), int(limbs[j + 1])}:
            for r in cell.pairs[pair]:
                coef = r[:3] * radius
                const = r[3]
                for l in range(3):
                    p = placement[j, l]
                    if p >= 0:
                        # coef (lo + hi) / 2 + |coef| (hi - lo) / 2, over R.
                        rows += [row, row]
                        cols += [p, n + p]
                        data += [
                            0.5 * (coef[l] - abs(coef[l])) / radius,
                            0.5 * (coef[l] + abs(coef[l])) / radius,
                        ]
                    else:
                        centre = 0.5 * (fixed[j, l, 0] + fixed[j, l, 1])
                        half = 0.5 * (fixed[j, l, 1] - fixed[j, l, 0])
                        const += coef[l] * centre + abs(coef[l]) * half
                rhs.append((-_SAFETY * EQUILIBRIUM_MARGIN * radius - const) / radius)
                row += 1
    return SparseRows.of((row, size), data, rows, cols), np.array(rhs, float)


def _reach_rows(
    tunnel: Tunnel,
    walls: list[tuple[int, int, int]],
    placement: np.ndarray,
    fixed: np.ndarray,
    radius: float,
    n: int,
    size: int,
) -> tuple[SparseRows, np.ndarray]:
    """Second-order cone rows, 3 per state, corner and limb: the corner point of limb l,
    (start_w + (s - offset_w) t_w) / R with s its interval's lo or hi (a variable, or fixed),
    lies within 1 - 1e-7 of the state's disc centre for that corner."""
    k = placement.shape[0]
    # One cone per (state j, corner, limb l), in that order: block b = 24 j + 3 corner + l.
    j, corner, l = (x.ravel() for x in np.meshgrid(range(k), range(8), range(3), indexing="ij"))
    on = np.asarray(walls, dtype=int).reshape(k, 3)[j, l]
    tangent = tunnel.tangent[on]  # (B, 2)
    base = (tunnel.start[on] - tunnel.offset[on][:, None] * tangent) / radius
    end = (CORNER_SIGNS[corner, l] > 0).astype(int)  # the interval's lo (0) or hi (1)
    p = placement[j, l]
    moving = np.flatnonzero(p >= 0)
    z = 2 * n + 2 * (8 * j + corner)
    top = 3 * np.arange(len(j))
    # s = b - a x = (1 - 1e-7, point - z): z with +1 on both axes, a placed end with -tangent.
    placed = np.where(end == 0, p, n + p)[moving]  # the variable of a moving limb's end
    rows = [top + 1, top + 2, top[moving] + 1, top[moving] + 2]
    cols = [z, z + 1, placed, placed]
    data = [np.ones(len(j)), np.ones(len(j)), -tangent[moving, 0], -tangent[moving, 1]]
    point = np.where((p >= 0)[:, None], base, base + tangent * fixed[j, l, end][:, None])
    rhs = np.concatenate([np.full((len(j), 1), 1.0 - 1e-7), point], axis=1)
    matrix = SparseRows.of(
        (3 * len(j), size), np.concatenate(data), np.concatenate(rows), np.concatenate(cols)
    )
    return matrix, rhs.reshape(-1)


def _certified(
    tunnel: Tunnel, path: BoxPath, walls: list[WallTriple], mu: float, radius: float
) -> bool:
    memo: dict[tuple[int, int, bool], tuple[np.ndarray, np.ndarray] | None] = {}
    for j in range(path.lower.shape[0]):
        cell = cell_constraints(tunnel, walls[j], mu, memo)
        ok = box_liftable(tunnel, cell, radius, path.lower[j : j + 1], path.upper[j : j + 1])[0]
        if not (ok[path.limb[j]] and ok[path.limb[j + 1]]):
            return False
        if np.any(path.upper[j] < path.lower[j]):
            return False
    return True
