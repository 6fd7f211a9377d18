"""The naive paths the project replaced, which section 4 measures against the project's.

The previous search (4g) is in ``benchmarks/naive_search.py``.
"""

from __future__ import annotations


def fresh_cube_program(compiled):
    """4a: ``pcg.cubes.cube_program`` without its cache and compiled parameters: a fresh cvxpy
    problem is built, canonicalised and solved for every set."""
    return lambda p: compiled.__wrapped__(p)


def exact_nonempty(tunnel, cell, orientation, radius) -> str:
    """4b: exact conic feasibility of one set, built fresh: 'nonempty', 'empty' or the status."""
    import cvxpy as cp

    from pcg.constraints import EQUILIBRIUM_MARGIN

    rows = cell.set_rows(orientation)
    s = cp.Variable(3)
    z = cp.Variable(2)
    cons = [
        rows[:, :3] @ s + rows[:, 3] <= -EQUILIBRIUM_MARGIN * radius,
        s >= cell.lower,
        s <= cell.upper,
    ]
    for limb, wall in enumerate(cell.walls):
        base = tunnel.start[wall] - tunnel.offset[wall] * tunnel.tangent[wall]
        point = base + s[limb] * tunnel.tangent[wall]
        cons.append(cp.norm(point - z, 2) <= radius)
    prob = cp.Problem(cp.Minimize(0), cons)
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.SolverError as exc:
        return f"error: {exc}"
    if prob.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        return "nonempty"
    if prob.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        return "empty"
    return str(prob.status)


def lp_box_linprog(a_ub, b_ub, lower, upper):
    """4f: the reach bounds by scipy.optimize.linprog from scratch for each of six objectives
    (a drop-in for ``pcg.cells._lp_box``)."""
    import numpy as np
    from scipy.optimize import linprog

    bounds = [(lo, hi) for lo, hi in zip(lower, upper, strict=True)]
    bounds += [(None, None)] * (a_ub.shape[1] - 3)
    found = np.empty((2, 3))
    for axis in range(3):
        for side, sign in enumerate((1.0, -1.0)):
            cost = np.zeros(a_ub.shape[1])
            cost[axis] = sign
            res = linprog(cost, A_ub=a_ub, b_ub=b_ub, bounds=bounds, method="highs")
            if res.status != 0:
                return None
            found[side, axis] = res.x[axis]
    return found[0], found[1]
