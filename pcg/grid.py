"""Aligned grid cubes: the automatic mode's approximation of the feasible postures.

Every wall is cut into cells of at most ``h``; a box of contact c-space is a product of three
cells (one per limb). Boxes of one grid have the paper's projection property by construction
(two boxes share a projection or have disjoint ones), so no arrangement is needed and the
sub-cube graph is implicit: moving limb a joins all boxes on one line ("fibre") along axis a.
The start's footholds are extra degenerate cells, so the postures of a limb not yet moved are
represented exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .cells import FeasibleSet
from .constraints import EQUILIBRIUM_MARGIN, REACH_MARGIN, boxes_within_reach, pair_margins
from .tunnel import Tunnel


@dataclass(frozen=True)
class AxisGrid:
    """Cells of the s-axis: lo/hi/wall (G + 1,); the last cell is limb-specific (its start
    foothold), so each axis has its own copy."""

    lower: np.ndarray
    upper: np.ndarray
    wall: np.ndarray

    @property
    def point_index(self) -> int:
        return int(self.lower.shape[0] - 1)


@dataclass
class GridBoxes:
    """Feasible grid boxes: cell indices (M, 3), intervals (M, 3) and liftable limbs (M, 3)."""

    index: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    liftable: np.ndarray
    wall: np.ndarray  # (M, 3) 0-based wall of each limb


def wall_edges(length: float, h: float, needs: list[tuple[float, float, float]]) -> np.ndarray:
    """Cell edges along one wall (local s from 0 to ``length``).

    Cells start at most ``h`` long and are halved wherever a requirement (lo, hi, size) asks for
    cells of at most ``size`` over [lo, hi]: thin feasible sets get fine cells, the rest of the
    wall stays coarse.
    """
    n = max(1, int(np.ceil(length / h - 1e-9)))
    edges = np.linspace(0.0, length, n + 1)
    if not needs:
        return edges
    need = np.array(needs, float)
    for _ in range(40):
        lo, hi = edges[:-1], edges[1:]
        overlap = (lo[:, None] < need[None, :, 1]) & (hi[:, None] > need[None, :, 0])
        required = np.where(overlap, need[None, :, 2], np.inf).min(axis=1)
        split = (hi - lo) > required * (1 + 1e-9)
        if not split.any():
            break
        mids = 0.5 * (lo[split] + hi[split])
        edges = np.sort(np.concatenate([edges, mids]))
    return edges


def axis_grids(
    tunnel: Tunnel,
    h: float,
    start: np.ndarray,
    start_walls: np.ndarray,
    needs: dict[int, list[tuple[float, float, float]]] | None = None,
) -> list[AxisGrid]:
    """Per-axis cells: every wall's cells (the same for all limbs) plus the limb's start cell.

    needs[w] lists (lo, hi, size) requirements in global s on wall w.
    """
    lows, highs, walls = [], [], []
    for w in range(tunnel.n_walls):
        local = [
            (lo - tunnel.offset[w], hi - tunnel.offset[w], size)
            for lo, hi, size in (needs or {}).get(w, [])
        ]
        edges = tunnel.offset[w] + wall_edges(float(tunnel.length[w]), h, local)
        lows.append(edges[:-1])
        highs.append(edges[1:])
        walls.append(np.full(edges.size - 1, w))
    lo, hi, wall = np.concatenate(lows), np.concatenate(highs), np.concatenate(walls)
    return [
        AxisGrid(np.append(lo, start[a]), np.append(hi, start[a]), np.append(wall, start_walls[a]))
        for a in range(3)
    ]


def _cells_on_wall(grid: AxisGrid, wall: int) -> np.ndarray:
    return np.flatnonzero(grid.wall == wall)


def _pair_table(
    fset: FeasibleSet,
    pair: int,
    limb_l: int,
    limb_m: int,
    cl: np.ndarray,
    cm: np.ndarray,
    grids: list[AxisGrid],
    margin: float,
) -> np.ndarray:
    """(len(cl), len(cm)) bool: pair (by excluded limb) holds over each 2-D cell product."""
    rows = fset.cell.pairs[pair]  # (4, 4) over the 3 axes
    gl, gm = grids[limb_l], grids[limb_m]
    l_lo, l_hi = gl.lower[cl][:, None], gl.upper[cl][:, None]
    m_lo, m_hi = gm.lower[cm][None, :], gm.upper[cm][None, :]
    ok = np.ones((cl.size, cm.size), bool)
    for r in rows:
        cl_, cm_ = r[limb_l], r[limb_m]
        worst = np.maximum(cl_ * l_lo, cl_ * l_hi) + np.maximum(cm_ * m_lo, cm_ * m_hi) + r[3]
        ok &= worst < -margin
    return ok


# A wall triple's boxes are collected in a dense boolean table over its cells' index ranges
# when the table stays below this many entries (else as index lists, de-duplicated by sorting).
DENSE_TABLE_LIMIT = 20_000_000


def enumerate_boxes(
    tunnel: Tunnel, sets: list[FeasibleSet], grids: list[AxisGrid], radius: float, max_boxes: int
) -> GridBoxes | None:
    """All grid boxes lying in some gait-feasible set; None when more than ``max_boxes``.

    Boxes come grouped by wall triple (in the order the sets first name it), each group in
    lexicographic order of its cell indices."""
    margin = EQUILIBRIUM_MARGIN * radius
    groups: dict[tuple[int, int, int], list[tuple[FeasibleSet, list[np.ndarray], np.ndarray]]] = {}
    total = 0
    for fset in sets:
        o = fset.orientation
        a, b = fset.liftable
        walls = fset.cell.walls
        cand = [_cells_on_wall(grids[x], walls[x]) for x in range(3)]
        cand = [
            c[
                (grids[x].upper[c] >= fset.lower[x] - 1e-9)
                & (grids[x].lower[c] <= fset.upper[x] + 1e-9)
            ]
            for x, c in enumerate(cand)
        ]
        if any(c.size == 0 for c in cand):
            continue
        pair_a = _pair_table(fset, b, o, a, cand[o], cand[a], grids, margin)  # limbs o, a
        pair_b = _pair_table(fset, a, o, b, cand[o], cand[b], grids, margin)  # limbs o, b
        # (cand[o], cand[a], cand[b]) table, axes put back in limb order 0, 1, 2.
        inside = np.transpose(pair_a[:, :, None] & pair_b[:, None, :], np.argsort([o, a, b]))
        count = int(np.count_nonzero(inside))
        if not count:
            continue
        total += count
        if total > 4 * max_boxes:
            return None
        groups.setdefault(walls, []).append((fset, cand, inside))
    index_parts, lo_parts, hi_parts, lift_parts, wall_parts = [], [], [], [], []
    kept = 0
    for walls, members in groups.items():
        idx = _group_indices(members)
        lo = np.stack([grids[x].lower[idx[:, x]] for x in range(3)], axis=1)
        hi = np.stack([grids[x].upper[idx[:, x]] for x in range(3)], axis=1)
        cell = members[0][0].cell
        lift = _liftable(tunnel, cell, radius, lo, hi, margin)
        keep = lift.sum(axis=1) >= 2
        kept += int(keep.sum())
        if kept > max_boxes:
            return None
        index_parts.append(idx[keep])
        lo_parts.append(lo[keep])
        hi_parts.append(hi[keep])
        lift_parts.append(lift[keep])
        wall_parts.append(np.tile(np.array(walls), (int(keep.sum()), 1)))
    if not index_parts:
        empty = np.empty((0, 3))
        return GridBoxes(
            empty.astype(np.int64), empty, empty, empty.astype(bool), empty.astype(int)
        )
    return GridBoxes(
        np.concatenate(index_parts),
        np.concatenate(lo_parts),
        np.concatenate(hi_parts),
        np.concatenate(lift_parts),
        np.concatenate(wall_parts),
    )


def _group_indices(
    members: list[tuple[FeasibleSet, list[np.ndarray], np.ndarray]],
) -> np.ndarray:
    """Distinct cell indices (K, 3), sorted lexicographically, of the boxes of one wall triple's
    sets (each set: its candidate cells per limb and its table over them)."""
    first = [np.min([m[1][x][0] for m in members]) for x in range(3)]
    last = [np.max([m[1][x][-1] for m in members]) for x in range(3)]
    shape = tuple(int(last[x] - first[x] + 1) for x in range(3))
    if len(members) > 1 and int(np.prod(shape)) > DENSE_TABLE_LIMIT:
        parts = []
        for _, cand, inside in members:
            i0, i1, i2 = np.nonzero(inside)
            parts.append(np.stack([cand[0][i0], cand[1][i1], cand[2][i2]], axis=1))
        idx = np.concatenate(parts)
        base = np.int64(max(last) + 1)
        keys = (idx[:, 0] * base + idx[:, 1]) * base + idx[:, 2]
        _, unique = np.unique(keys, return_index=True)
        return idx[unique]
    if len(members) == 1:
        _, cand, inside = members[0]
        i0, i1, i2 = np.nonzero(inside)
        return np.stack([cand[0][i0], cand[1][i1], cand[2][i2]], axis=1).astype(np.int64)
    table = np.zeros(shape, bool)
    for _, cand, inside in members:
        table[np.ix_(cand[0] - first[0], cand[1] - first[1], cand[2] - first[2])] |= inside
    i0, i1, i2 = np.nonzero(table)
    return np.stack([i0 + first[0], i1 + first[1], i2 + first[2]], axis=1).astype(np.int64)


def _liftable(tunnel, cell, radius, lo, hi, margin, chunk: int = 200_000) -> np.ndarray:
    out = np.empty((lo.shape[0], 3), bool)
    for c0 in range(0, lo.shape[0], chunk):
        sl = slice(c0, c0 + chunk)
        pairs = pair_margins(cell, lo[sl], hi[sl]) < -margin
        reach = boxes_within_reach(tunnel, cell.walls, lo[sl], hi[sl], radius * (1 - REACH_MARGIN))
        out[sl] = pairs & reach[:, None]
    return out
