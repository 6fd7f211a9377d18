"""Conic programs handed to Clarabel directly, in its own form: minimise q.x subject to
A x + s = b with s in a product of cones.

The automatic mode's two programs (a set's largest cube, and the widening of a gait) are small
and built once per call, so cvxpy's modelling layer cost more than the solves, and importing
cvxpy (which imports scipy.stats) took most of a ``pcg plan`` process. The programs here are
the same mathematics as before, written as constraint rows.

Clarabel's Python interface reads a sparse matrix by its attributes only (``data``,
``indices``, ``indptr``, ``shape``, ``has_canonical_format``), so :class:`CscMatrix` builds that
form with numpy and scipy.sparse (whose import took about 0.12 s of a ``pcg plan`` process) is
never loaded. The layout is scipy's for the same rows: entries sorted by column, then row;
duplicates summed; an explicit zero of sparse rows kept, a zero of dense rows dropped.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .errors import SolverFailure


@dataclass(frozen=True)
class SparseRows:
    """Rows given as entries: ``data[i]`` at (``row[i]``, ``col[i]``) of a ``shape`` matrix,
    duplicates summed (scipy's COO convention)."""

    shape: tuple[int, int]
    data: np.ndarray
    row: np.ndarray
    col: np.ndarray

    @classmethod
    def of(
        cls, shape: tuple[int, int], data: ArrayLike, row: ArrayLike, col: ArrayLike
    ) -> SparseRows:
        return cls(
            shape,
            np.asarray(data, float).reshape(-1),
            np.asarray(row, np.int64).reshape(-1),
            np.asarray(col, np.int64).reshape(-1),
        )

    @classmethod
    def dense(cls, a: np.ndarray) -> SparseRows:
        """The nonzero entries of a dense (m, n) array."""
        row, col = np.nonzero(a)
        return cls.of(a.shape, a[row, col], row, col)

    @classmethod
    def select(cls, indices: np.ndarray, n: int, value: float = 1.0) -> SparseRows:
        """Rows of ``value`` times the n x n identity: row i holds ``value`` at indices[i]."""
        m = len(indices)
        return cls.of((m, n), np.full(m, value), np.arange(m), indices)

    def __add__(self, other: SparseRows) -> SparseRows:
        """Both entries; where they meet they are summed (a zero sum stays an entry)."""
        if self.shape != other.shape:
            raise ValueError(f"shapes {self.shape} and {other.shape} differ")
        return SparseRows.of(
            self.shape,
            np.concatenate([self.data, other.data]),
            np.concatenate([self.row, other.row]),
            np.concatenate([self.col, other.col]),
        )


@dataclass(frozen=True)
class CscMatrix:
    """A compressed sparse column matrix in the attributes Clarabel reads: row ``indices`` and
    values ``data`` of column j at ``indptr[j]:indptr[j + 1]``, rows ascending, no duplicates."""

    shape: tuple[int, int]
    data: np.ndarray
    indices: np.ndarray
    indptr: np.ndarray
    has_canonical_format: bool = True

    @classmethod
    def from_rows(cls, rows: SparseRows) -> CscMatrix:
        m, n = rows.shape
        order = np.lexsort((rows.row, rows.col))
        row, col, data = rows.row[order], rows.col[order], rows.data[order]
        first = np.ones(len(row), bool)
        first[1:] = (row[1:] != row[:-1]) | (col[1:] != col[:-1])
        starts = np.flatnonzero(first)
        summed = np.add.reduceat(data, starts) if len(starts) else data
        indptr = np.zeros(n + 1, np.int64)
        np.cumsum(np.bincount(col[starts], minlength=n), out=indptr[1:])
        return cls((m, n), summed, row[starts], indptr)

    @classmethod
    def from_dense(cls, a: np.ndarray) -> CscMatrix:
        """The nonzero entries of a dense (m, n) array (``from_rows(SparseRows.dense(a))``
        without the sort: a.T's nonzeros come in column, then row order)."""
        col, row = np.nonzero(a.T)
        indptr = np.zeros(a.shape[1] + 1, np.int64)
        np.cumsum(np.bincount(col, minlength=a.shape[1]), out=indptr[1:])
        return cls(a.shape, a.T[col, row], row.astype(np.int64), indptr)


@dataclass
class ConicRows:
    """Rows of A x + s = b grouped by cone, in the order added (Clarabel needs cones in the
    order of their rows)."""

    n: int
    rows: list[np.ndarray | SparseRows] = field(default_factory=list)
    rhs: list[np.ndarray] = field(default_factory=list)
    cones: list[tuple[str, int, float]] = field(default_factory=list)

    def at_most(self, a: np.ndarray | SparseRows, b: np.ndarray) -> None:
        """a x <= b, row-wise ((m, n), (m,))."""
        self._add(a, np.asarray(b, float).reshape(-1), ("nonneg", a.shape[0], 0.0))

    def second_order(self, a: np.ndarray | SparseRows, b: np.ndarray, size: int) -> None:
        """Consecutive second-order cones of ``size`` rows each: for every block, with
        s = b - a x, ||s[1:]|| <= s[0]."""
        for _ in range(a.shape[0] // size):
            self.cones.append(("soc", size, 0.0))
        self._add(a, b, None)

    def power(self, a: np.ndarray, b: np.ndarray, alpha: float) -> None:
        """(u, v, w) = b - a x with u^alpha v^(1 - alpha) >= |w|, u, v >= 0."""
        self._add(a, b, ("pow", 3, alpha))

    def exponential(self, a: np.ndarray | SparseRows, b: np.ndarray) -> None:
        """Consecutive exponential cones, 3 rows each: (u, v, w) = b - a x with
        v exp(u / v) <= w, v > 0."""
        for _ in range(a.shape[0] // 3):
            self.cones.append(("exp", 3, 0.0))
        self._add(a, b, None)

    def _add(
        self, a: np.ndarray | SparseRows, b: np.ndarray, cone: tuple[str, int, float] | None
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
    a = CscMatrix.from_rows(stack_rows(program.n, program.rows))
    return solve_matrix(q, a, np.concatenate(program.rhs), program.cones, max_iter)


def solve_matrix(
    q: np.ndarray,
    a: CscMatrix,
    b: np.ndarray,
    cones: list[tuple[str, int, float]],
    max_iter: int | None = None,
) -> tuple[np.ndarray | None, bool]:
    """``solve`` of a program given as its matrix: A x + s = b, s in ``cones`` (ConicRows'
    cone list: kind, rows, power cone exponent)."""
    import clarabel  # type: ignore[import-untyped]

    kinds = {
        "nonneg": lambda size, _: clarabel.NonnegativeConeT(size),
        "soc": lambda size, _: clarabel.SecondOrderConeT(size),
        "pow": lambda _, alpha: clarabel.PowerConeT(alpha),
        "exp": lambda _, __: clarabel.ExponentialConeT(),
    }
    clarabel_cones = [kinds[kind](size, alpha) for kind, size, alpha in cones]
    n = a.shape[1]
    p = CscMatrix((n, n), np.zeros(0), np.zeros(0, np.int64), np.zeros(n + 1, np.int64))

    def attempt(refine: bool) -> Any:
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.iterative_refinement_enable = refine
        if max_iter is not None:
            settings.max_iter = max_iter
        try:
            solver = clarabel.DefaultSolver(p, np.asarray(q, float), a, b, clarabel_cones, settings)
            return solver.solve()
        except Exception as exc:
            raise SolverFailure(f"Clarabel failed: {exc}") from None

    # Without iterative refinement an iteration took 40% less on the widening of winding60
    # (as many iterations, the objective the same to 1e-8 relative); a program it does not
    # solve is solved again with Clarabel's defaults.
    result = attempt(refine=False)
    if str(result.status) != "Solved":
        result = attempt(refine=True)
    status = str(result.status)
    if status == "Solved":
        return np.array(result.x), False
    if status.startswith("Almost") and "Solved" in status:
        return np.array(result.x), True
    return None, False


def stack_rows(n: int, blocks: list[np.ndarray | SparseRows]) -> SparseRows:
    """The blocks one below the other as one (sum of rows, n) SparseRows."""
    parts = [
        block if isinstance(block, SparseRows) else SparseRows.dense(block) for block in blocks
    ]
    offsets = np.cumsum([0] + [part.shape[0] for part in parts])
    return SparseRows.of(
        (int(offsets[-1]), n),
        np.concatenate([part.data for part in parts]),
        np.concatenate(
            [part.row + offset for part, offset in zip(parts, offsets[:-1], strict=True)]
        ),
        np.concatenate([part.col for part in parts]),
    )
