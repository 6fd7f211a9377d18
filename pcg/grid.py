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
from .constraints import (
    EQUILIBRIUM_MARGIN,
    PAIR_LIMBS,
    REACH_MARGIN,
    REACH_NEVER,
    REACH_OPEN,
    CellConstraints,
    box_reach_radius,
    corner_distance_table,
    limb_corner_points,
    pair_margin_table,
    reach_bound,
)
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
    """Feasible grid boxes: cell indices (M, 3), intervals (M, 3) and liftable limbs (M, 3).

    enumerate_boxes gives int32 index and wall (the cover's boxes, pcg/outer.py, int64): keys
    made from them must be computed in int64 (cast the first operand, or use an np.int64 base).
    """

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


def _cells_by_wall(grid: AxisGrid) -> dict[int, np.ndarray]:
    """Each wall's cells (ascending indices) of one axis."""
    order = np.argsort(grid.wall, kind="stable")
    walls, first = np.unique(grid.wall[order], return_index=True)
    return dict(zip(walls.tolist(), np.split(order, first[1:]), strict=True))


def _member_table(
    rows: np.ndarray,
    c_l: int,
    c_m: int,
    ends_l: tuple[np.ndarray, np.ndarray],
    ends_m: tuple[np.ndarray, np.ndarray],
    margin: float,
) -> np.ndarray:
    """(P, Q) bool: a pair's rows (columns c_l, c_m of its limbs) hold with ``margin`` at every
    corner of each product of a cell of limb l (lower, upper (P,)) and one of limb m (Q,):
    the feasible sets' own test of their two pairs."""
    (l_lo, l_hi), (m_lo, m_hi) = ends_l, ends_m
    ok = np.ones((l_lo.size, m_lo.size), bool)
    for r in rows:
        # max(c lo, c hi) is one of the two products: by the sign of c, as rounding is monotone.
        term_l = r[c_l] * (l_hi if r[c_l] > 0 else l_lo)
        term_m = r[c_m] * (m_hi if r[c_m] > 0 else m_lo)
        ok &= (term_l[:, None] + term_m[None, :]) + r[3] < -margin
    return ok


def _rows_cols(table: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """table[np.ix_(rows, cols)] for sorted positions, a view where they are ranges (as a
    set's cells along a wall are, but for a start foothold)."""

    def span(q: np.ndarray) -> slice | np.ndarray:
        return slice(int(q[0]), int(q[-1]) + 1) if int(q[-1]) - int(q[0]) + 1 == q.size else q

    r, c = span(rows), span(cols)
    if isinstance(r, slice) or isinstance(c, slice):
        return table[r][:, c] if isinstance(r, slice) else table[:, c][r]
    return table[np.ix_(r, c)]


# A wall triple's boxes are collected in a dense boolean table over its cells when the table
# stays below this many entries (else as index lists, de-duplicated by sorting).
DENSE_TABLE_LIMIT = 20_000_000

# Bits of a pair code (_PairCodes): bit p = pair p braced over the box by pair_margins' test
# (limb p liftable, reach permitting); REACH_BITS[bound] = what the corner distances of the
# pair's two limbs say of reach (a box's codes OR-ed give the bound of its longest distance);
# MEMBER_BIT = the pair holds by the feasible sets' own test (_member_table).
REACH_BITS = np.zeros(3, np.uint8)  # REACH_SURE: no bit
REACH_BITS[REACH_OPEN], REACH_BITS[REACH_NEVER] = 8, 16
MEMBER_BIT = 32
_CODES = np.arange(64) % 32
CODE_LIFTABLE = (_CODES[:, None] >> np.arange(3)[None, :] & 1).astype(bool)  # (64, 3)
_TWO_BRACED = CODE_LIFTABLE.sum(axis=1) >= 2
CODE_KEPT = _TWO_BRACED & (_CODES < 8)  # reach for sure, two pairs braced
CODE_EXACT = _TWO_BRACED & (_CODES >= 8) & (_CODES < 16)  # reach open, two pairs braced
# Pair code tables kept during one enumeration, at most this many entries (bytes) in all.
PAIR_CODE_CACHE_LIMIT = 50_000_000


class _PairCodes:
    """Code tables of one enumeration's pairs: for limbs (l, m) (l < m) on walls (w_l, w_m),
    the code of every cell of wall w_l on axis l with every cell of wall w_m on axis m, in the
    order of _cells_by_wall. Wall triples (and their sets) sharing a wall pair share its table."""

    def __init__(
        self,
        tunnel: Tunnel,
        grids: list[AxisGrid],
        by_wall: list[dict[int, np.ndarray]],
        radius: float,
        margin: float,
    ) -> None:
        self.tunnel, self.grids, self.by_wall = tunnel, grids, by_wall
        self.limit, self.margin = radius * (1 - REACH_MARGIN), margin
        self.tables: dict[tuple[int, int, int, int, bytes], np.ndarray] = {}
        self.entries = 0

    def table(self, cell: CellConstraints, pair: int) -> np.ndarray:
        l, m = PAIR_LIMBS[pair]
        w_l, w_m = cell.walls[l], cell.walls[m]
        rows = cell.pairs[pair]
        key = (l, m, w_l, w_m, rows.tobytes())
        table = self.tables.get(key)
        if table is None:
            ends_l, ends_m = self._ends(l, w_l), self._ends(m, w_m)
            braced = pair_margin_table(cell, pair, *ends_l, *ends_m) < -self.margin
            member = _member_table(rows, l, m, ends_l, ends_m, self.margin)
            d = corner_distance_table(
                limb_corner_points(self.tunnel, w_l, *ends_l),
                limb_corner_points(self.tunnel, w_m, *ends_m),
            )
            longest = np.maximum(
                np.maximum(d[..., 0, 0], d[..., 0, 1]), np.maximum(d[..., 1, 0], d[..., 1, 1])
            )
            bound = reach_bound(longest, self.limit)
            table = (braced.astype(np.uint8) << pair) | REACH_BITS[bound]
            table |= member.astype(np.uint8) * np.uint8(MEMBER_BIT)
            if self.entries + table.size > PAIR_CODE_CACHE_LIMIT:
                self.tables.clear()
                self.entries = 0
            self.tables[key] = table
            self.entries += table.size
        return table

    def member(self, cell: CellConstraints, limbs: tuple[int, int], pos: list[np.ndarray]):
        """(len(pos[i]), len(pos[j])) bool: the pair of ``limbs`` (i, j) holds by the sets'
        test over the cells at positions pos[i], pos[j] of their walls."""
        i, j = limbs
        l, m = min(i, j), max(i, j)
        table = _rows_cols(self.table(cell, PAIR_LIMBS.index((l, m))), pos[l], pos[m])
        ok = (table & MEMBER_BIT).astype(bool)
        return ok if i < j else ok.T

    def _ends(self, axis: int, wall: int) -> tuple[np.ndarray, np.ndarray]:
        cells = self.by_wall[axis][wall]
        return self.grids[axis].lower[cells], self.grids[axis].upper[cells]


# One feasible set of a wall triple: the set, its candidate cells per limb, their positions
# among their wall's cells, and the tables of its two pairs (limbs o, a and o, b) over them.
Member = tuple[FeasibleSet, list[np.ndarray], list[np.ndarray], np.ndarray, np.ndarray]


def enumerate_boxes(
    tunnel: Tunnel, sets: list[FeasibleSet], grids: list[AxisGrid], radius: float, max_boxes: int
) -> GridBoxes | None:
    """All grid boxes lying in some gait-feasible set; None when more than ``max_boxes``.

    Boxes come grouped by wall triple (in the order the sets first name it), each group in
    lexicographic order of its cell indices. A box is kept when it lets at least two limbs be
    lifted; which ones is decided by _group_boxes exactly as box_liftable decides it."""
    margin = EQUILIBRIUM_MARGIN * radius
    by_wall = [_cells_by_wall(g) for g in grids]
    codes = _PairCodes(tunnel, grids, by_wall, radius, margin)
    groups: dict[tuple[int, int, int], list[Member]] = {}
    total = 0
    for fset in sets:
        o = fset.orientation
        a, b = fset.liftable
        walls = fset.cell.walls
        if any(walls[x] not in by_wall[x] for x in range(3)):
            continue
        pos = []
        for x in range(3):
            c = by_wall[x][walls[x]]
            overlap = (grids[x].upper[c] >= fset.lower[x] - 1e-9) & (
                grids[x].lower[c] <= fset.upper[x] + 1e-9
            )
            pos.append(np.flatnonzero(overlap))
        if any(q.size == 0 for q in pos):
            continue
        pair_a = codes.member(fset.cell, (o, a), pos)  # pair b: limbs o, a
        pair_b = codes.member(fset.cell, (o, b), pos)  # pair a: limbs o, b
        # Boxes of the set: a cell of limb o with a cell of limb a and one of limb b that both
        # pair with it.
        count = int(pair_a.sum(axis=1) @ pair_b.sum(axis=1))
        if not count:
            continue
        total += count
        if total > 4 * max_boxes:
            return None
        cand = [by_wall[x][walls[x]][pos[x]] for x in range(3)]
        groups.setdefault(walls, []).append((fset, cand, pos, pair_a, pair_b))
    index_parts, lift_parts = [], []
    kept = 0
    for members in groups.values():
        part = _group_boxes(tunnel, grids, codes, members, radius)
        kept += part[0].shape[0]
        if kept > max_boxes:
            return None
        index_parts.append(part[0])
        lift_parts.append(part[1])
    del codes
    index = np.concatenate(index_parts) if index_parts else np.empty((0, 3), np.int32)
    wall = np.empty(index.shape, np.int32)
    end = 0
    for walls, rows in zip(groups, index_parts, strict=True):
        wall[end : end + rows.shape[0]] = walls
        end += rows.shape[0]
    del index_parts, groups
    liftable = np.concatenate(lift_parts) if lift_parts else np.empty((0, 3), bool)
    del lift_parts
    lower = np.empty(index.shape)
    upper = np.empty(index.shape)
    for x in range(3):
        lower[:, x] = grids[x].lower[index[:, x]]
        upper[:, x] = grids[x].upper[index[:, x]]
    return GridBoxes(index, lower, upper, liftable, wall)


def _inside(member: Member) -> np.ndarray:
    """The set's table over its candidate cells, axes in limb order 0, 1, 2."""
    fset, _, _, pair_a, pair_b = member
    o, (a, b) = fset.orientation, fset.liftable
    return np.transpose(pair_a[:, :, None] & pair_b[:, None, :], np.argsort([o, a, b]))


def _group_cells(members: list[Member]) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The sorted cells per limb that some set of one wall triple may use, and their positions
    among their wall's cells."""
    if len(members) == 1:
        return members[0][1], members[0][2]
    pos = [np.unique(np.concatenate([m[2][x] for m in members])) for x in range(3)]
    cells = [np.unique(np.concatenate([m[1][x] for m in members])) for x in range(3)]
    return cells, pos


def _group_local_indices(members: list[Member], cells: list[np.ndarray]) -> tuple[np.ndarray, ...]:
    """Positions in ``cells`` (3 arrays of K) of the distinct boxes of one wall triple's sets,
    in lexicographic order (of positions, so of cell indices too)."""
    if len(members) == 1:
        return tuple(np.nonzero(_inside(members[0])))
    shape = tuple(c.size for c in cells)
    positions = [[np.searchsorted(cells[x], m[1][x]) for x in range(3)] for m in members]
    if int(np.prod(shape)) <= DENSE_TABLE_LIMIT:
        table = np.zeros(shape, bool)
        for pos, member in zip(positions, members, strict=True):
            table[np.ix_(*pos)] |= _inside(member)
        return tuple(np.nonzero(table))
    parts = []
    for pos, member in zip(positions, members, strict=True):
        i0, i1, i2 = np.nonzero(_inside(member))
        parts.append((pos[0][i0] * np.int64(shape[1]) + pos[1][i1]) * shape[2] + pos[2][i2])
    keys = np.unique(np.concatenate(parts))
    return keys // (shape[1] * shape[2]), keys // shape[2] % shape[1], keys % shape[2]


def _group_boxes(
    tunnel: Tunnel,
    grids: list[AxisGrid],
    codes: _PairCodes,
    members: list[Member],
    radius: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Cell indices (K, 3) int32 and liftable limbs (K, 3) of one wall triple's boxes that let
    two limbs be lifted.

    A box's liftable limbs are box_liftable(tunnel, cell, radius, lower, upper), decided float
    for float from tables over pairs of cells instead of per-box arithmetic: pair p's margin
    over a box depends only on the cells of its two limbs (pair_margin_table gives
    pair_margins' very value), and so do the squared distances between those two limbs' corner
    points (corner_distance_table). boxes_within_reach's shortcut looks at the longest of the
    box's 12 corner distances, the largest of its three pairs' longest, so its outcome is the
    worst of the pairs' reach_bound; the boxes it leaves open get box_reach_radius, as there.
    A box dropped anyway (fewer than two pairs braced) needs no exact radius."""
    cell = members[0][0].cell
    cells, on_wall = _group_cells(members)
    local = _group_local_indices(members, cells)
    code = np.zeros(local[0].size, np.uint8)
    for p, (l, m) in enumerate(PAIR_LIMBS):
        table = _rows_cols(codes.table(cell, p), on_wall[l], on_wall[m])
        code |= table[local[l], local[m]]
    keep = CODE_KEPT[code]
    exact = np.flatnonzero(CODE_EXACT[code])
    if exact.size:
        chosen = [cells[x][local[x][exact]] for x in range(3)]
        lo = np.stack([grids[x].lower[chosen[x]] for x in range(3)], axis=1)
        hi = np.stack([grids[x].upper[chosen[x]] for x in range(3)], axis=1)
        keep[exact] = box_reach_radius(tunnel, cell.walls, lo, hi) <= radius * (1 - REACH_MARGIN)
    index = np.empty((int(np.count_nonzero(keep)), 3), np.int32)
    for x in range(3):
        index[:, x] = cells[x][local[x][keep]]
    return index, CODE_LIFTABLE[code[keep]]
