"""pcg.conic builds Clarabel's sparse matrices without scipy, in scipy's layout; pcg.cubes'
largest-cube program as one array is the row-by-row program."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import sparse

from pcg import conic, cubes
from pcg.conic import CscMatrix, SparseRows
from pcg.constraints import CORNER_SIGNS
from pcg.cubes import PROGRAM_MARGIN, _ProgramData


def _scipy_layout(matrix: sparse.csc_matrix) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return matrix.data, matrix.indices, matrix.indptr


@pytest.mark.parametrize("seed", range(20))
def test_sparse_rows_match_scipy_coo_with_duplicates_and_zeros(seed: int) -> None:
    rng = np.random.default_rng(seed)
    m, n = rng.integers(1, 9, size=2)
    k = int(rng.integers(0, 30))
    row, col = rng.integers(0, m, size=k), rng.integers(0, n, size=k)
    data = rng.choice([0.0, 1.0, -2.5, 0.125], size=k)
    ours = CscMatrix.from_rows(SparseRows.of((m, n), data, row, col))
    theirs = sparse.csr_matrix((data, (row, col)), shape=(m, n)).tocsc()
    for a, b in zip(_scipy_layout(theirs), (ours.data, ours.indices, ours.indptr), strict=True):
        np.testing.assert_array_equal(a, b)
    assert ours.shape == theirs.shape


@pytest.mark.parametrize("seed", range(10))
def test_stacked_blocks_match_scipy_vstack(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(2, 8))
    dense = [rng.choice([0.0, 0.5, -1.0], size=(int(rng.integers(1, 4)), n)) for _ in range(2)]
    # Two disjoint column selections, as pcg.widen's lo and hi variables.
    columns = rng.permutation(n)
    lo, hi = columns[: n // 2], columns[n // 2 : 2 * (n // 2)]
    blocks: list[np.ndarray | SparseRows] = [
        dense[0],
        SparseRows.select(lo, n, -1.0),
        SparseRows.select(lo, n) + SparseRows.select(hi, n, -1.0),
        dense[1],
    ]
    eye = sparse.identity(n, format="csr")
    theirs = sparse.vstack(
        [sparse.csr_matrix(dense[0]), -eye[lo], eye[lo] - eye[hi], sparse.csr_matrix(dense[1])],
        format="csc",
    )
    ours = CscMatrix.from_rows(conic.stack_rows(n, blocks))
    for a, b in zip(_scipy_layout(theirs), (ours.data, ours.indices, ours.indptr), strict=True):
        np.testing.assert_array_equal(a, b)


def test_solve_a_small_program_with_every_cone() -> None:
    """min -t with t <= log(x), x <= 2 (exponential cone) and ||(x, y)|| <= 3 (second order):
    t = log 2 at x = 2."""
    n = 3  # x, y, t
    program = conic.ConicRows(n)
    program.at_most(SparseRows.select(np.array([0]), n), np.array([2.0]))
    program.second_order(-np.eye(n)[[2, 0, 1]] * [[0], [1], [1]], np.array([3.0, 0.0, 0.0]), 3)
    # (t, 1, x) in the exponential cone: s = b - a x = (t, 1, x).
    program.exponential(SparseRows.of((3, n), [-1.0, -1.0], [0, 2], [2, 0]), np.array([0, 1, 0.0]))
    q = np.zeros(n)
    q[2] = -1.0
    x, _ = conic.solve(q, program)
    assert x is not None
    assert x[0] == pytest.approx(2.0, abs=1e-6)
    assert x[2] == pytest.approx(np.log(2.0), abs=1e-6)


def _largest_cube_program_row_by_row(data: _ProgramData) -> conic.ConicRows:
    """cube_program(1) built row block by row block, as pcg.cubes did before _cube_rows."""
    n = 6 + 16 + 2
    c, h, z, u, t = np.arange(3), 3 + np.arange(3), 6, 22, 23
    program = conic.ConicRows(n)
    eye = np.eye(n)
    program.at_most(-eye[c] + 0.5 * eye[h], np.zeros(3))
    program.at_most(eye[c] + 0.5 * eye[h], data.ub)
    rows = np.zeros((8, n))
    rows[:, c], rows[:, h] = data.A, 0.5 * np.abs(data.A)
    program.at_most(rows, data.b - PROGRAM_MARGIN)
    program.at_most(-eye[h], np.zeros(3))
    for k, signs in enumerate(CORNER_SIGNS):
        zk = z + 2 * k + np.arange(2)
        for limb in range(3):
            a = np.zeros((3, n))
            a[1:, c[limb]] = -data.tan[limb]
            a[1:, h[limb]] = -0.5 * signs[limb] * data.tan[limb]
            a[1:, zk] = np.eye(2)
            program.second_order(a, np.concatenate([[1.0 - PROGRAM_MARGIN], data.base[limb]]), 3)
    program.power(-eye[[h[0], h[1], u]], np.zeros(3), 0.5)
    program.power(-eye[[u, h[2], t]], np.zeros(3), 2.0 / 3.0)
    return program


@pytest.mark.parametrize("seed", range(20))
def test_largest_cube_rows_match_the_row_by_row_program(seed: int) -> None:
    rng = np.random.default_rng(200 + seed)
    # Zeros where walls are axis-aligned or a friction row misses a limb: dropped entries.
    angles = rng.choice([0.0, np.pi / 2, np.pi, rng.uniform(0, 2 * np.pi)], size=3)
    A = rng.normal(size=(8, 3)) * (rng.random((8, 3)) > 0.3)
    data = _ProgramData(
        A,
        rng.normal(size=8),
        rng.normal(size=(3, 2)),
        np.stack([np.cos(angles), np.sin(angles)], axis=1).round(12),
        rng.uniform(0.1, 5.0, size=3),
    )
    reference = _largest_cube_program_row_by_row(data)
    a, b = cubes._cube_rows(data)
    ours = CscMatrix.from_dense(a)
    theirs = CscMatrix.from_rows(conic.stack_rows(reference.n, reference.rows))
    for x, y in zip(
        (ours.data, ours.indices, ours.indptr),
        (theirs.data, theirs.indices, theirs.indptr),
        strict=True,
    ):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(b, np.concatenate(reference.rhs))
    assert cubes._CUBE_CONES == reference.cones
