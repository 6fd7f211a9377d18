"""The corridor: the outer cover's boxes a gait shorter than the one known may pass through.

Once a gait of K exchanges is known, every gait of fewer exchanges maps to a path of the outer
cover (pcg.outer, pcg.certify) whose boxes have moves from S plus moves to T of at most K - 1:
the posture x_i of a gait of k < K exchanges lies in a box at most i moves from S and k - i
from T. So a shorter gait lies in those boxes, the corridor, and the planner's inner grid
needs refining there and only there.

The inner grid of a corridor is the cover level's own cells, each cut into ``split`` equal
parts (every wall alike, so inner cell i of the regular cells lies in cover cell i // split,
and each limb's start foothold is the point cell of both). Its boxes are the grid boxes of the
feasible sets (pcg.grid, each certified inside the feasible postures: a gait found among them
is real) whose cover box, the product of their cells' cover cells, is in the corridor. A
posture of a shorter gait lies in a corridor box, so the inner boxes around it are kept: the
restriction drops no box a shorter gait could use, and it costs what the corridor holds, not
what the tunnel does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .certify import CoverLevel
from .grid import AxisGrid, refined_edges
from .outer import CoverCells


@dataclass(frozen=True)
class TripleCells:
    """The corridor's boxes of one wall triple: the sorted cover cells each limb uses
    (``limb0``, ``limb1``, ``limb2``) and ``table`` (their sizes) true at the corridor's
    boxes (a dense table: a lookup per inner box, not a search among all the keys)."""

    limb0: np.ndarray
    limb1: np.ndarray
    limb2: np.ndarray
    table: np.ndarray

    def local(self, axis: int, cover: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions of cover cells among the limb's cells, and whether they are among them."""
        used = (self.limb0, self.limb1, self.limb2)[axis]
        where = np.minimum(np.searchsorted(used, cover), used.size - 1)
        return where, used[where] == cover


@dataclass(frozen=True)
class Corridor:
    """The corridor of one cover level for gaits of fewer than ``exchanges`` exchanges.

    cells : the level's cover cells; keys : sorted int64 keys (c0 * C + c1) * C + c2 of the
    corridor's boxes (C cells); allowed : per wall triple (in limb order), the sorted cover
    cells its corridor boxes use per limb and which of their products are corridor boxes;
    resolution : the level's largest cell."""

    cells: CoverCells
    keys: np.ndarray
    allowed: dict[tuple[int, int, int], TripleCells]
    exchanges: int
    resolution: float

    @property
    def boxes(self) -> int:
        return int(self.keys.shape[0])

    @classmethod
    def of(cls, level: CoverLevel, exchanges: int) -> Corridor:
        """The corridor of ``level`` (its grid and both distances still held) for gaits of
        fewer than ``exchanges``."""
        assert level.grid is not None and level.cells is not None
        assert level.from_start is not None and level.to_target is not None
        cells = level.cells
        near = (level.from_start >= 0) & (level.to_target >= 0)
        near &= level.from_start + level.to_target <= exchanges - 1
        index = level.grid.index[near].astype(np.int64)
        n = np.int64(cells.lower.shape[0])
        keys = np.sort((index[:, 0] * n + index[:, 1]) * n + index[:, 2])
        walls = cells.wall[index]
        triple_keys = (walls[:, 0] * np.int64(1 << 20) + walls[:, 1]) * np.int64(1 << 20)
        triple_keys += walls[:, 2]
        order = np.argsort(triple_keys, kind="stable")
        starts = np.flatnonzero(np.diff(triple_keys[order], prepend=-1))
        allowed: dict[tuple[int, int, int], TripleCells] = {}
        for part in np.split(order, starts[1:]) if order.size else []:
            w = walls[part[0]]
            triple = (int(w[0]), int(w[1]), int(w[2]))
            axes = [np.unique(index[part, a], return_inverse=True) for a in range(3)]
            table = np.zeros(tuple(u.size for u, _ in axes), bool)
            table[tuple(inverse.ravel() for _, inverse in axes)] = True
            allowed[triple] = TripleCells(axes[0][0], axes[1][0], axes[2][0], table)
        return cls(cells, keys, allowed, exchanges, level.resolution)

    def inner_grid(
        self, cell: float, needs: dict[int, list[tuple[float, float, float]]], floor: float
    ) -> InnerGrid:
        """The inner grid of this corridor: every cover cell cut into equal parts of at most
        ``cell``, then halved where ``needs`` asks (per wall, (lo, hi, size) in global s, as
        pcg.grid.axis_grids takes them: the thin sets' finer cells) while the halves stay at
        least ``floor`` long (a narrower cell could not take a placed limb)."""
        grids, parents = _nested_grids(self.cells, cell, needs, floor)
        return InnerGrid(self, grids, parents)


@dataclass(frozen=True)
class InnerGrid:
    """A corridor's inner grid (``grids``, one per limb, and the cover cell holding each of
    their cells, ``parents``) and the restriction of an enumeration to the corridor
    (pcg.grid.BoxFilter)."""

    corridor: Corridor
    grids: list[AxisGrid]
    parents: list[np.ndarray]

    def cover_cells(self, axis: int, cells: np.ndarray) -> np.ndarray:
        """The cover cell of each of ``axis``'s inner cells."""
        return self.parents[axis][np.asarray(cells, np.int64)]

    def cells(self, walls: tuple[int, int, int], axis: int, cells: np.ndarray) -> np.ndarray:
        allowed = self.corridor.allowed.get(walls)
        if allowed is None:
            return np.zeros(len(cells), bool)
        return allowed.local(axis, self.cover_cells(axis, cells))[1]

    def boxes(self, walls: tuple[int, int, int], index: np.ndarray) -> np.ndarray:
        allowed = self.corridor.allowed.get(walls)
        if allowed is None:
            return np.zeros(index.shape[0], bool)
        found = [allowed.local(a, self.cover_cells(a, index[:, a])) for a in range(3)]
        inside = found[0][1] & found[1][1] & found[2][1]
        inside[inside] = allowed.table[tuple(where[inside] for where, _ in found)]
        return inside

    def table(self, walls: tuple[int, int, int], cells: list[np.ndarray]) -> np.ndarray:
        """(len(cells[0]), len(cells[1]), len(cells[2])) bool: which products of the limbs'
        inner cells ``cells`` are boxes the corridor keeps."""
        allowed = self.corridor.allowed.get(walls)
        if allowed is None:
            return np.zeros(tuple(len(c) for c in cells), bool)
        parents = [self.cover_cells(a, cells[a]) for a in range(3)]
        if not all(p.size and bool(np.all(p[1:] >= p[:-1])) for p in parents):
            return _looked_up(allowed, parents)
        # A wall's cells in order lie in its cover cells in order: the table of the distinct
        # cover cells, each repeated over its run of inner cells (a gather over the whole
        # product costs several times more).
        runs = [np.flatnonzero(np.diff(p, prepend=p[0] - 1)) for p in parents]
        inside = _looked_up(allowed, [p[r] for p, r in zip(parents, runs, strict=True)])
        for a, (p, r) in enumerate(zip(parents, runs, strict=True)):
            inside = np.repeat(inside, np.diff(r, append=p.size), axis=a)
        return inside

    def touched(self, index: np.ndarray) -> np.ndarray:
        """Sorted distinct cover-box keys of inner boxes of the corridor (cell indices (K, 3)).
        Marked among the corridor's sorted keys rather than sorted themselves: the boxes come
        grouped by wall triple, so their keys are nearly sorted and the look-ups cheap."""
        keys = self.corridor.keys
        marked = np.zeros(keys.shape[0], bool)
        marked[np.searchsorted(keys, self._keys(index))] = True
        return keys[marked]

    def _keys(self, index: np.ndarray) -> np.ndarray:
        n = np.int64(self.corridor.cells.lower.shape[0])
        c = [self.cover_cells(a, index[:, a]) for a in range(3)]
        return (c[0] * n + c[1]) * n + c[2]


def _looked_up(allowed: TripleCells, cover: list[np.ndarray]) -> np.ndarray:
    """Which products of the limbs' cover cells ``cover`` are corridor boxes (a dense table)."""
    found = [allowed.local(a, cover[a]) for a in range(3)]
    inside = allowed.table[np.ix_(*[np.where(ok, at, 0) for at, ok in found])]
    inside &= found[0][1][:, None, None] & found[1][1][None, :, None]
    inside &= found[2][1][None, None, :]
    return inside


def _nested_grids(
    cells: CoverCells,
    cell: float,
    needs: dict[int, list[tuple[float, float, float]]],
    floor: float,
) -> tuple[list[AxisGrid], list[np.ndarray]]:
    """Per limb: the cover's regular cells, each cut into 2^k equal parts of at most ``cell``
    and halved where ``needs`` asks (the cover's edges stay edges, so every inner cell lies in
    one cover cell), then the limb's start foothold (the cover's point cell of that limb); and
    each inner cell's cover cell."""
    lows, highs, walls, parents = [], [], [], []
    regular = np.flatnonzero(cells.regular)
    for w in np.unique(cells.wall[regular]).tolist():
        own = regular[cells.wall[regular] == w]
        lo, hi = cells.lower[own], cells.upper[own]
        parts = 2 ** max(0, math.ceil(math.log2(float(np.max(hi - lo)) / cell) - 1e-9))
        t = np.arange(parts + 1) / parts
        edges = lo[:, None] + (hi - lo)[:, None] * t[None]
        edges[:, -1] = hi
        edges = refined_edges(np.append(edges[:, :-1].ravel(), hi[-1]), needs.get(w, []), floor)
        mids = 0.5 * (edges[:-1] + edges[1:])
        parents.append(own[np.clip(np.searchsorted(hi, mids), 0, own.size - 1)])
        lows.append(edges[:-1])
        highs.append(edges[1:])
        walls.append(np.full(edges.size - 1, w))
    lower, upper = np.concatenate(lows), np.concatenate(highs)
    wall, parent = np.concatenate(walls), np.concatenate(parents)
    points = cells.point_cell
    grids = [
        AxisGrid(
            np.append(lower, cells.lower[points[a]]),
            np.append(upper, cells.upper[points[a]]),
            np.append(wall, cells.wall[points[a]]),
        )
        for a in range(3)
    ]
    return grids, [np.append(parent, points[a]) for a in range(3)]
