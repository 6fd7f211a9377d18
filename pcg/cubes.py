"""Step 1.2: approximate each convex set by p maximal cubes (section 3.2 of the paper).

Cube q has centre c_q and sides h_q; the program maximises the normalised volume
sum_q (h_q1 h_q2 h_q3)^(1/3) with the cubes inside the cell, inside the set's friction
half-spaces (a.c + |a|.h/2 <= b at the worst corner), each of the 8 corners reachable with its own
disc centre (second-order cones), and consecutive cubes separated along one axis orthogonal to
the set's orientation. The program is compiled once per p with cvxpy Parameters and re-solved
for every set; coordinates are local to the cell and scaled by R for conditioning. With p = 1
(the automatic mode's thickness measure) the same program goes to Clarabel directly
(pcg.conic), so the automatic mode never imports cvxpy.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from . import conic
from .cells import FeasibleSet
from .constraints import CORNER_SIGNS, box_liftable
from .errors import SolverFailure
from .model import Boxes
from .tunnel import Tunnel

if TYPE_CHECKING:
    import cvxpy as cp

# Extra clearance inside the program (scaled units) so solver tolerance never breaks strictness.
PROGRAM_MARGIN = 1e-5
MIN_SIDE_FRACTION = 1e-4  # cubes thinner than this (times R) along any axis are dropped


@dataclass
class CubeProgram:
    problem: cp.Problem
    c: cp.Variable
    h: cp.Variable
    A: cp.Parameter
    absA: cp.Parameter
    b: cp.Parameter
    base: cp.Parameter
    tan: cp.Parameter
    ub: cp.Parameter


@lru_cache(maxsize=8)
def cube_program(p: int) -> CubeProgram:
    """The parametrised program for p cubes separated along local axis 0."""
    import cvxpy as cp

    c = cp.Variable((p, 3))
    h = cp.Variable((p, 3), nonneg=True)
    A = cp.Parameter((8, 3))
    absA = cp.Parameter((8, 3), nonneg=True)
    b = cp.Parameter(8)
    base = cp.Parameter((3, 2))
    tan = cp.Parameter((3, 2))
    ub = cp.Parameter(3, nonneg=True)
    ones = np.ones((p, 1))
    cons = [
        c - h / 2 >= 0,
        c + h / 2 <= ones @ cp.reshape(ub, (1, 3), order="C"),
        c @ A.T + h @ absA.T / 2 <= ones @ cp.reshape(b, (1, 8), order="C") - PROGRAM_MARGIN,
    ]
    if p > 1:
        cons.append(c[1:, 0] - h[1:, 0] / 2 >= c[:-1, 0] + h[:-1, 0] / 2)
    for signs in CORNER_SIGNS:
        z = cp.Variable((p, 2))
        for limb in range(3):
            coord = cp.reshape(c[:, limb] + signs[limb] * h[:, limb] / 2, (p, 1), order="C")
            pts = ones @ base[limb : limb + 1, :] + coord @ tan[limb : limb + 1, :]
            cons.append(cp.norm(pts - z, 2, axis=1) <= 1.0 - PROGRAM_MARGIN)
    objective = cp.Maximize(cp.sum(cp.hstack([cp.geo_mean(h[q]) for q in range(p)])))
    problem = cp.Problem(objective, cons)
    # cvxpy types is_dcp through its compute_once decorator, which drops the dpp argument.
    if not problem.is_dcp(dpp=True):  # type: ignore[call-arg]
        raise SolverFailure("cube program is not DPP; cannot be re-solved with parameters")
    return CubeProgram(problem, c, h, A, absA, b, base, tan, ub)


def uses_compiled_program(p: int) -> bool:
    """Whether sets of p cubes are solved with the compiled cvxpy program (cube_program(p));
    p = 1 goes to Clarabel directly (_largest_cube), with neither cvxpy nor a compilation."""
    return p > 1


def separation_axis(fset: FeasibleSet) -> int:
    """The liftable axis along which the set is longest (ties to the lower index)."""
    a, b = fset.liftable
    extent = fset.upper - fset.lower
    return b if extent[b] > extent[a] + 1e-9 else a


@contextmanager
def accepting_inaccurate() -> Iterator[None]:
    """Silence cvxpy's "Solution may be inaccurate": callers accept OPTIMAL_INACCURATE on
    purpose and certify every result against the exact constraints."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "Solution may be inaccurate", UserWarning)
        yield


def solve_cubes(
    tunnel: Tunnel, fset: FeasibleSet, radius: float, p: int
) -> tuple[np.ndarray, np.ndarray]:
    """Maximal cubes of one set: (lower, upper) each (k, 3) in global s, k <= p cubes kept."""
    lo, hi, _ = solve_cubes_checked(tunnel, fset, radius, p)
    return lo, hi


def solve_cubes_checked(
    tunnel: Tunnel, fset: FeasibleSet, radius: float, p: int, max_iter: int | None = None
) -> tuple[np.ndarray, np.ndarray, bool]:
    """``solve_cubes`` that also says whether the solver failed (then no cubes come back);
    ``max_iter`` caps the solver's iterations."""
    sep = separation_axis(fset)
    order = [sep] + [x for x in range(3) if x != sep]  # local axis i = set axis order[i]
    cell = fset.cell
    rows = fset.rows[:, [*order, 3]]
    lower = cell.lower[order]
    walls = [cell.walls[x] for x in order]
    A = rows[:, :3] * radius
    norms = np.linalg.norm(A, axis=1, keepdims=True)
    data = _ProgramData(
        A / norms,
        -(rows[:, :3] @ lower + rows[:, 3]) / norms[:, 0],
        (tunnel.start[walls] - tunnel.start[walls].mean(axis=0)) / radius,
        tunnel.tangent[walls],
        tunnel.length[walls] / radius,
    )
    solved = (
        _solve_compiled(data, p, max_iter)
        if uses_compiled_program(p)
        else _largest_cube(data, max_iter)
    )
    if solved is None:
        return np.empty((0, 3)), np.empty((0, 3)), True
    c, h = solved
    h = np.maximum(h, 0.0)
    lo_local = lower + radius * (c - h / 2)
    hi_local = lower + radius * (c + h / 2)
    inverse = np.argsort(order)
    lo, hi = lo_local[:, inverse], hi_local[:, inverse]
    lo = np.clip(lo, cell.lower, cell.upper)
    hi = np.clip(hi, cell.lower, cell.upper)
    keep = np.min(hi - lo, axis=1) > MIN_SIDE_FRACTION * radius
    lo, hi = _certify(tunnel, fset, radius, lo[keep], hi[keep])
    return lo, hi, False


@dataclass(frozen=True)
class _ProgramData:
    """One set's program data in scaled local coordinates: friction rows A (8, 3) with right
    sides b (8,), the three walls' starts (3, 2) about their mean and tangents (3, 2), and the
    walls' lengths (3,) (the cell's upper bounds)."""

    A: np.ndarray
    b: np.ndarray
    base: np.ndarray
    tan: np.ndarray
    ub: np.ndarray


def _solve_compiled(
    data: _ProgramData, p: int, max_iter: int | None
) -> tuple[np.ndarray, np.ndarray] | None:
    """The compiled cvxpy program with p cubes: (c, h) each (p, 3), None if it failed."""
    import cvxpy as cp

    prog = cube_program(p)
    prog.A.value = data.A
    prog.absA.value = np.abs(data.A)
    prog.b.value = data.b
    prog.base.value = data.base
    prog.tan.value = data.tan
    prog.ub.value = data.ub
    try:
        # No warm start: the optimum is not unique, and results must not depend on history.
        options = {} if max_iter is None else {"max_iter": max_iter}
        with accepting_inaccurate():
            prog.problem.solve(solver=cp.CLARABEL, warm_start=False, **options)
    except cp.SolverError:
        return None
    if prog.problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or prog.h.value is None:
        return None
    return np.asarray(prog.c.value), np.asarray(prog.h.value)


def _largest_cube(data: _ProgramData, max_iter: int | None) -> tuple[np.ndarray, np.ndarray] | None:
    """cube_program(1) as Clarabel rows (_cube_rows): variables c (3), h (3), a disc centre (2)
    per corner, and u <= sqrt(h0 h1), t <= u^(2/3) h2^(1/3) = geo_mean(h) (two power cones);
    maximise t. Returns (c, h) each (1, 3), None if the solver failed."""
    a, b = _cube_rows(data)
    try:
        x, _ = conic.solve_matrix(
            _CUBE_OBJECTIVE, conic.CscMatrix.from_dense(a), b, _CUBE_CONES, max_iter
        )
    except SolverFailure:
        return None  # counted as a failed set, as cvxpy's SolverError is
    if x is None:
        return None
    return x[_C][None], x[_H][None]


# cube_program(1)'s layout: variables c, h, 8 disc centres z, u, t; 17 linear rows (c - h/2 >= 0,
# c + h/2 <= ub, the 8 friction rows, h >= 0), then a second-order cone of 3 rows per corner
# and limb, then the two power cones.
_N = 6 + 16 + 2
_C, _H, _Z, _U, _T = np.arange(3), 3 + np.arange(3), 6, 22, 23
_LINEAR, _SOC = 17, 3 * 8 * 3
_CUBE_CONES = [
    ("nonneg", _LINEAR, 0.0),
    *[("soc", 3, 0.0)] * 24,
    ("pow", 3, 0.5),
    ("pow", 3, 2 / 3),
]
_CUBE_OBJECTIVE = -np.eye(_N)[_T]
# Cone block q = 3 corner + limb starts at row _LINEAR + 3 q; its s = b - A x is
# (1 - margin, point - z), point = base + (c + sign h / 2) tan the limb's corner foothold.
_CORNER, _LIMB = np.divmod(np.arange(24), 3)
_SOC_ROW = _LINEAR + 3 * np.arange(24)


def _cube_template() -> tuple[np.ndarray, np.ndarray]:
    """The rows and right side of cube_program(1) that do not depend on the set."""
    eye = np.eye(_N)
    a = np.zeros((_LINEAR + _SOC + 6, _N))
    b = np.zeros(a.shape[0])
    a[0:3] = -eye[_C] + 0.5 * eye[_H]  # c - h/2 >= 0
    a[3:6] = eye[_C] + 0.5 * eye[_H]  # c + h/2 <= ub
    a[14:17] = -eye[_H]  # h >= 0
    for axis in range(2):
        a[_SOC_ROW + 1 + axis, _Z + 2 * _CORNER + axis] = 1.0
    b[_SOC_ROW] = 1.0 - PROGRAM_MARGIN
    power = _LINEAR + _SOC
    a[power : power + 3] = -eye[[_H[0], _H[1], _U]]
    a[power + 3 : power + 6] = -eye[[_U, _H[2], _T]]
    return a, b


_CUBE_A, _CUBE_B = _cube_template()


def _cube_rows(data: _ProgramData) -> tuple[np.ndarray, np.ndarray]:
    """cube_program(1)'s rows A (95, 24) and right side b (95,) of one set (A x + s = b, s in
    _CUBE_CONES): ||base + (c + sign h / 2) tan - z|| <= 1 - margin for every corner and limb,
    the friction rows at the worst corner, the cube inside the cell."""
    a, b = _CUBE_A.copy(), _CUBE_B.copy()
    b[3:6] = data.ub
    a[6:14, _C], a[6:14, _H] = data.A, 0.5 * np.abs(data.A)
    b[6:14] = data.b - PROGRAM_MARGIN
    tangent = data.tan[_LIMB]  # (24, 2)
    half_sign = -0.5 * CORNER_SIGNS[_CORNER, _LIMB]
    for axis in range(2):
        a[_SOC_ROW + 1 + axis, _LIMB] = -tangent[:, axis]
        a[_SOC_ROW + 1 + axis, 3 + _LIMB] = half_sign * tangent[:, axis]
        b[_SOC_ROW + 1 + axis] = data.base[_LIMB, axis]
    return a, b


def _certify(
    tunnel: Tunnel, fset: FeasibleSet, radius: float, lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Shrink cubes towards their centres until exact evaluation confirms every corner."""
    a, b = fset.liftable
    for _ in range(30):
        ok = box_liftable(tunnel, fset.cell, radius, lo, hi)
        good = ok[:, a] & ok[:, b]
        if good.all():
            return lo, hi
        centre, half = (lo + hi) / 2, (hi - lo) / 2
        half[~good] *= 0.999
        lo, hi = centre - half, centre + half
    good = box_liftable(tunnel, fset.cell, radius, lo, hi)
    keep = good[:, a] & good[:, b]
    return lo[keep], hi[keep]


def cubes_as_boxes(
    sets: list[FeasibleSet], cubes: list[tuple[np.ndarray, np.ndarray]]
) -> tuple[Boxes, list[int]]:
    """Stack the cubes of every set (liftable = the two limbs other than the orientation, as in
    the paper) and list the sets that received cubes."""
    lows = [lo for lo, _ in cubes]
    highs = [hi for _, hi in cubes]
    owner = [np.full(lo.shape[0], i) for i, (lo, _) in enumerate(cubes)]
    lower = np.concatenate(lows) if lows else np.empty((0, 3))
    upper = np.concatenate(highs) if highs else np.empty((0, 3))
    set_index = np.concatenate(owner).astype(int) if owner else np.empty(0, int)
    orientation = np.array([sets[i].orientation for i in set_index], dtype=int)
    liftable = np.ones((len(set_index), 3), bool)
    liftable[np.arange(len(set_index)), orientation] = False
    used = sorted(set(set_index.tolist()))
    walls = np.array([sets[i].cell.walls for i in set_index], dtype=int).reshape(-1, 3)
    return Boxes(lower, upper, set_index, orientation, liftable, walls), used
