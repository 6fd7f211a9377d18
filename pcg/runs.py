"""Index arithmetic over runs: the slices of one array that several searches and enumerations
gather at once (a fibre's boxes, a cell's neighbours, a set's cells paired with one cell)."""

from __future__ import annotations

import numpy as np


def expand(values: np.ndarray, lo: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """values[lo[i]:lo[i] + counts[i]] for each i, one after the other."""
    ends = np.cumsum(counts, dtype=np.int64)
    total = int(ends[-1]) if ends.shape[0] else 0
    shift = np.repeat(lo - (ends - counts), counts)
    shift += np.arange(total, dtype=shift.dtype)
    return values[shift]


def run_products(
    ptr_a: np.ndarray,
    values_a: np.ndarray,
    ptr_b: np.ndarray,
    values_b: np.ndarray,
    rows: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each row r of ``rows`` in turn, every value of r's run in (ptr_a, values_a) with
    every value of its run in (ptr_b, values_b) (compressed rows: row r's run is
    values[ptr[r]:ptr[r + 1]]), the first one varying slower: (position in ``rows``, value a,
    value b) arrays."""
    deg_a = ptr_a[rows + 1] - ptr_a[rows]
    deg_b = ptr_b[rows + 1] - ptr_b[rows]
    total = deg_a * deg_b
    which = np.repeat(np.arange(rows.shape[0]), total)
    k = np.arange(which.shape[0]) - np.repeat(np.cumsum(total) - total, total)
    a = values_a[ptr_a[rows][which] + k // deg_b[which]]
    b = values_b[ptr_b[rows][which] + k % deg_b[which]]
    return which, a, b
