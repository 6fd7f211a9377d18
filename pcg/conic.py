"""Conic programs handed to Clarabel directly, in its own form: minimise q.x subject to
A x + s = b with s in a product of cones.

The automatic mode's two programs (a set's largest cube, and the widening of a gait) are small
and built once per call, so cvxpy's modelling layer cost more than the solves, and importing
cvxpy (which imports scipy.stats) took most of a ``pcg plan`` process. The programs here are
the same mathematics as before, written as constraint rows.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import sparse

from .errors import SolverFailure


@dataclass
class ConicRows:
    """Rows of A x + s = b grouped by cone, in the order added (Clarabel needs cones in the
    order of their rows)."""

    n: int
    rows: list[np.ndarray | sparse.spmatrix] = field(default_factory=list)
    rhs: list[np.ndarray] = field(default_factory=list)
    cones: list[tuple[str, int, float]] = field(default_factory=list)

    def at_most(self, a: np.ndarray | sparse.spmatrix, b: np.ndarray) -> None:
        """a x <= b, row-wise ((m, n), (m,))."""
        self._add(a, np.asarray(b, float).reshape(-1), ("nonneg", a.shape[0], 0.0))

    def second_order(self, a: np.ndarray | sparse.spmatrix, b: np.ndarray, size: int) -> None:
        """Consecutive second-order cones of ``size`` rows each: for every block, with
        s = b - a x, ||s[1:]|| <= s[0]."""
        for _ in range(a.shape[0] // size):
            self.cones.append(("soc", size, 0.0))
        self._add(a, b, None)

    def power(self, a: np.ndarray, b: np.ndarray, alpha: float) -> None:
        """(u, v, w) = b - a x with u^alpha v^(1 - alpha) >= |w|, u, v >= 0."""
        self._add(a, b, ("pow", 3, alpha))

    def exponential(self, a: np.ndarray | sparse.spmatrix, b: np.ndarray) -> None:
        """Consecutive exponential cones, 3 rows each: (u, v, w) = b - a x with
        v exp(u / v) <= w, v > 0."""
        for _ in range(a.shape[0] // 3):
            self.cones.append(("exp", 3, 0.0))
        self._add(a, b, None)

    def _add(
        self, a: np.ndarray | sparse.spmatrix, b: np.ndarray, cone: tuple[str, int, float] | None
    ) -> None:
        if a.shape[0]:
            self.rows.append(a)
            self.rhs.append(np.asarray(b, float))
            if cone is None:
                return
            last = self.cones[-1] if self.cones else None
            if last is not None and cone[0] == "nonneg" and last[0] == "nonneg":
                self.cones[-1] = ("nonneg", last[1] + cone[1], 0.0)
            else:
                self.cones.append(cone)


def solve(
    q: np.ndarray, program: ConicRows, max_iter: int | None = None
) -> tuple[np.ndarray | None, bool]:
    """Minimise q.x over the program. Returns (x, inaccurate): x None when Clarabel reports no
    (almost) solved status; ``inaccurate`` for its "almost solved" (cvxpy's
    OPTIMAL_INACCURATE, which callers accept and certify)."""
    import clarabel  # type: ignore[import-untyped]

    kinds = {
        "nonneg": lambda size, _: clarabel.NonnegativeConeT(size),
        "soc": lambda size, _: clarabel.SecondOrderConeT(size),
        "pow": lambda _, alpha: clarabel.PowerConeT(alpha),
        "exp": lambda _, __: clarabel.ExponentialConeT(),
    }
    cones = [kinds[kind](size, alpha) for kind, size, alpha in program.cones]
    if any(sparse.issparse(rows) for rows in program.rows):
        a = sparse.vstack([sparse.csr_matrix(rows) for rows in program.rows], format="csc")
    else:
        a = sparse.csc_matrix(np.concatenate(program.rows))
    b = np.concatenate(program.rhs)
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    if max_iter is not None:
        settings.max_iter = max_iter
    p = sparse.csc_matrix((program.n, program.n))
    try:
        result = clarabel.DefaultSolver(p, np.asarray(q, float), a, b, cones, settings).solve()
    except Exception as exc:
        raise SolverFailure(f"Clarabel failed: {exc}") from None
    status = str(result.status)
    if status == "Solved":
        return np.array(result.x), False
    if status.startswith("Almost") and "Solved" in status:
        return np.array(result.x), True
    return None, False
