"""Aligned grid cubes: the automatic mode's approximation of the feasible postures.

Every wall is cut into cells of at most ``h``; a box of contact c-space is a product of three
cells (one per limb). Boxes of one grid have the paper's projection property by construction
(two boxes share a projection or have disjoint ones), so no arrangement is needed and the
sub-cube graph is implicit: moving limb a joins all boxes on one line ("fibre") along axis a.
The start's footholds are extra degenerate cells, so the postures of a limb not yet moved are
represented exactly.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .cells import FeasibleSet
from .constraints import (
    EQUILIBRIUM_MARGIN,
    PAIR_LIMBS,
    REACH_MARGIN,
    REACH_NEVER,
    REACH_OPEN,
    CellConstraints,
    corner_distances_of_points,
    limb_corner_points,
    pair_margin_values,
    reach_bound,
    worst_radius_squared,
)
from .runs import run_products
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
    return refined_edges(np.linspace(0.0, length, n + 1), needs)


def refined_edges(
    edges: np.ndarray, needs: list[tuple[float, float, float]], smallest: float = 0.0
) -> np.ndarray:
    """Sorted cell ``edges`` with every cell halved (again) while a requirement (lo, hi, size)
    overlapping it asks for cells of at most ``size``, and its halves are at least
    ``smallest`` long; every edge given stays an edge."""
    if not needs:
        return edges
    need = np.array(needs, float)
    for _ in range(40):
        lo, hi = edges[:-1], edges[1:]
        overlap = (lo[:, None] < need[None, :, 1]) & (hi[:, None] > need[None, :, 0])
        required = np.where(overlap, need[None, :, 2], np.inf).min(axis=1)
        split = (hi - lo) > np.maximum(required, 2 * smallest) * (1 + 1e-9)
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


def _cells_by_wall(grid: AxisGrid) -> tuple[np.ndarray, dict[int, int], dict[int, np.ndarray]]:
    """One axis's cells ordered by wall (ascending within a wall), where each wall's run
    starts in that order, and each wall's cells."""
    order = np.argsort(grid.wall, kind="stable")
    walls, first = np.unique(grid.wall[order], return_index=True)
    cells = dict(zip(walls.tolist(), np.split(order, first[1:]), strict=True))
    return order, dict(zip(walls.tolist(), first.tolist(), strict=True)), cells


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
# MEMBER_BIT << p = pair p holds by the feasible sets' own test (_member_values).
REACH_BITS = np.zeros(3, np.uint8)  # REACH_SURE: no bit
REACH_BITS[REACH_OPEN], REACH_BITS[REACH_NEVER] = 8, 16
MEMBER_BIT = 32
_CODES = np.arange(256) % 32
_TWO_BRACED = (_CODES & 1) + (_CODES >> 1 & 1) + (_CODES >> 2 & 1) >= 2
CODE_KEPT = _TWO_BRACED & (_CODES < 8)  # reach for sure, two pairs braced
CODE_EXACT = _TWO_BRACED & (_CODES >= 8) & (_CODES < 16)  # reach open, two pairs braced
CODE_MAYBE = CODE_KEPT | CODE_EXACT
# Pair code entries (and exact radii) computed at once: temporaries that stay in cache.
CHUNK = 1 << 15
# A pair table this large is computed by itself, its rows' terms broadcast against its
# columns' (a few dozen numpy calls per CHUNK entries, far fewer than its entries' gathers).
BROADCAST_MIN_ENTRIES = 4 * CHUNK


def _no_check() -> None:
    """The default ``check`` of enumerate_boxes: no deadline."""


class BoxFilter(Protocol):
    """A restriction of an enumeration to part of c-space (pcg.corridor: the outer cover's
    boxes a shorter gait may pass). Both tests may keep more than the part, never less."""

    def cells(self, walls: tuple[int, int, int], axis: int, cells: np.ndarray) -> np.ndarray:
        """(len(cells),) bool: which of ``axis``'s cells (indices into its AxisGrid) of a box
        of wall triple ``walls`` may lie in the part."""
        ...

    def boxes(self, walls: tuple[int, int, int], index: np.ndarray) -> np.ndarray:
        """(K,) bool: which boxes of wall triple ``walls`` (cell indices (K, 3)) may lie in it."""
        ...

    def table(self, walls: tuple[int, int, int], cells: list[np.ndarray]) -> np.ndarray:
        """The same test of every product of the limbs' ``cells`` (a dense bool table)."""
        ...


PAIRS_IN_ORDER = ((0, 1), (0, 2), (1, 2))  # limbs l < m of pairs 2, 1, 0
PairKey = tuple[int, int, int, int, bytes]  # limbs l < m, their walls, the pair's rows


def _member_values(
    rows_l: np.ndarray,
    rows_m: np.ndarray,
    const: np.ndarray,
    ends_l: tuple[np.ndarray, np.ndarray],
    ends_m: tuple[np.ndarray, np.ndarray],
    margin: float,
) -> np.ndarray:
    """(N,) bool: a pair's rows (coefficients (4, N) on limbs l and m, constant) hold with
    ``margin`` at every corner of the intervals ends_l, ends_m ((N,) lower and upper each):
    the feasible sets' own test of their two pairs, max(c lo, c hi) per limb plus the constant,
    with the very floats of that formula."""
    (l_lo, l_hi), (m_lo, m_hi) = ends_l, ends_m
    ok = np.ones(np.broadcast_shapes(l_lo.shape, m_lo.shape), bool)  # (N,), or a table's
    for r in range(4):
        # max(c lo, c hi) is one of the two products: by the sign of c, rounding being monotone.
        term_l = rows_l[r] * np.where(rows_l[r] > 0, l_hi, l_lo)
        term_m = rows_m[r] * np.where(rows_m[r] > 0, m_hi, m_lo)
        ok &= term_l + term_m + const[r] < -margin
    return ok


class _PairCodes:
    """Code tables of one enumeration's pairs. For limbs l < m on walls w_l, w_m (and the
    pair's rows), a table of the codes of cells of wall w_l on axis l against cells of wall w_m
    on axis m (positions in _cells_by_wall's lists, over the span the sets ask for). Wall
    triples and sets sharing a wall pair share its table; all tables are computed together
    (build), so each costs its entries, not a round of numpy calls."""

    def __init__(
        self,
        tunnel: Tunnel,
        grids: list[AxisGrid],
        by_wall: list[tuple[np.ndarray, dict[int, int], dict[int, np.ndarray]]],
        radius: float,
        margin: float,
    ) -> None:
        self.by_wall = by_wall
        self.limit, self.margin = radius * (1 - REACH_MARGIN), margin
        # Per cell, numbered over the three axes (axis * cells_per_axis + cell): its interval
        # and its end points (x[end], y[end]); each axis's cells in _cells_by_wall's order.
        self.cells_per_axis = n = grids[0].lower.size
        self.lower = np.concatenate([g.lower for g in grids])
        self.upper = np.concatenate([g.upper for g in grids])
        x, y = limb_corner_points(
            tunnel, np.concatenate([g.wall for g in grids]), self.lower, self.upper
        )
        self.x, self.y = (x[:, 0].copy(), x[:, 1].copy()), (y[:, 0].copy(), y[:, 1].copy())
        self.order = np.concatenate([b[0] + axis * n for axis, b in enumerate(by_wall)])
        self.spans: dict[PairKey, list[int]] = {}
        self.rows: dict[PairKey, np.ndarray] = {}
        self.tables: dict[PairKey, tuple[np.ndarray, int, int]] = {}

    @staticmethod
    def key(cell: CellConstraints, l: int, m: int) -> PairKey:
        pair = PAIR_LIMBS.index((l, m))
        return l, m, cell.walls[l], cell.walls[m], cell.pairs[pair].tobytes()

    def request(
        self, cell: CellConstraints, l: int, m: int, pos_l: np.ndarray, pos_m: np.ndarray
    ) -> None:
        """Ask for the table of limbs l < m over (sorted) positions pos_l x pos_m."""
        key = self.key(cell, l, m)
        span = self.spans.get(key)
        if span is None:
            self.spans[key] = [int(pos_l[0]), int(pos_l[-1]), int(pos_m[0]), int(pos_m[-1])]
            self.rows[key] = cell.pairs[PAIR_LIMBS.index((l, m))]
        else:
            span[0], span[1] = min(span[0], int(pos_l[0])), max(span[1], int(pos_l[-1]))
            span[2], span[3] = min(span[2], int(pos_m[0])), max(span[3], int(pos_m[-1]))

    def build(self, check: Callable[[], None] = _no_check) -> None:
        """Compute every requested table (``check()`` before each chunk of work): the small
        ones' entries one after the other (each row-major), CHUNK at a time whatever their
        sizes; a table of BROADCAST_MIN_ENTRIES or more by itself, its rows' and columns'
        terms broadcast (_broadcast_table)."""
        keys = list(self.spans)
        spans = [self.spans[k] for k in keys]
        shapes = [(s[1] - s[0] + 1, s[3] - s[2] + 1) for s in spans]
        sizes = np.array([r * c for r, c in shapes], np.int64)
        large = sizes >= BROADCAST_MIN_ENTRIES
        flat_sizes = np.where(large, 0, sizes)  # the large tables take no entry below
        ends = np.cumsum(flat_sizes)
        starts = ends - flat_sizes
        n = self.cells_per_axis
        # Per table: its columns, where its rows and columns start in self.order, its limbs
        # and its pair's rows.
        first_l = [
            k[0] * n + self.by_wall[k[0]][1][k[2]] + s[0] for k, s in zip(keys, spans, strict=True)
        ]
        first_m = [
            k[1] * n + self.by_wall[k[1]][1][k[3]] + s[2] for k, s in zip(keys, spans, strict=True)
        ]
        per_table = {
            "ncols": np.array([c for _, c in shapes], np.int64),
            "first_l": np.array(first_l, np.int64),
            "first_m": np.array(first_m, np.int64),
            "l_axis": np.array([k[0] for k in keys], np.int64),
            "m_axis": np.array([k[1] for k in keys], np.int64),
        }
        rows = np.stack([self.rows[k] for k in keys]) if keys else np.empty((0, 4, 4))
        every = np.arange(len(keys))
        per_table["rows_l"] = np.ascontiguousarray(rows[every, :, per_table["l_axis"]].T)
        per_table["rows_m"] = np.ascontiguousarray(rows[every, :, per_table["m_axis"]].T)
        per_table["const"] = np.ascontiguousarray(rows[:, :, 3].T)  # (4, K) each
        total = int(ends[-1]) if keys else 0
        codes = np.empty(total, np.uint8)
        for e0 in range(0, total, CHUNK):
            check()
            entry = np.arange(e0, min(e0 + CHUNK, total), dtype=np.int64)
            table = np.searchsorted(ends, entry, side="right")
            codes[e0 : e0 + entry.size] = self._codes(entry - starts[table], table, per_table)
        for j, key in enumerate(keys):
            if large[j]:
                values = self._broadcast_table(j, shapes[j], per_table, check)
            else:
                values = codes[starts[j] : ends[j]].reshape(shapes[j])
            self.tables[key] = (values, spans[j][0], spans[j][2])

    def _broadcast_table(
        self,
        j: int,
        shape: tuple[int, int],
        per_table: dict[str, np.ndarray],
        check: Callable[[], None],
    ) -> np.ndarray:
        """Table j's codes (shape), a block of rows at a time: the same operations as _codes,
        on the rows' terms broadcast against the columns' (so the very floats), without
        gathering the cells and the pair's rows again for every entry. The thin sets of a
        threshold probe ask for tables of millions of entries (the cone at friction 0.185:
        54 million in 84 tables)."""
        n_rows, n_cols = shape
        cl = self.order[per_table["first_l"][j] + np.arange(n_rows)]
        cm = self.order[per_table["first_m"][j] + np.arange(n_cols)]
        rows_l = per_table["rows_l"][:, j, None, None]  # (4, 1, 1): each row's coefficient
        rows_m = per_table["rows_m"][:, j, None, None]
        const = per_table["const"][:, j, None, None]
        ends_m = (self.lower[cm][None], self.upper[cm][None])
        points_m = self._end_points(cm[None])
        bit = np.uint8(3 - per_table["l_axis"][j] - per_table["m_axis"][j])
        out = np.empty(shape, np.uint8)
        step = max(1, CHUNK // n_cols)
        for r0 in range(0, n_rows, step):
            check()
            rows = cl[r0 : r0 + step, None]
            ends_l = (self.lower[rows], self.upper[rows])
            out[r0 : r0 + step] = self._pair_codes(
                rows_l, rows_m, const, ends_l, ends_m, self._end_points(rows), points_m, bit
            )
        return out

    def _codes(
        self, entry: np.ndarray, table: np.ndarray, per_table: dict[str, np.ndarray]
    ) -> np.ndarray:
        """Codes of entries (their positions ``entry`` in their tables ``table``). Each
        entry's arithmetic is elementwise on 1-D arrays, the same operations as
        pair_margin_values, _member_values and corner_distances_of_points."""
        ncol = per_table["ncols"][table]
        row = entry // ncol
        col = entry - row * ncol
        cl = self.order[per_table["first_l"][table] + row]  # entries' cells, over the axes
        cm = self.order[per_table["first_m"][table] + col]
        del ncol, row, col
        rows_l = per_table["rows_l"][:, table]  # (4, N)
        rows_m = per_table["rows_m"][:, table]
        const = per_table["const"][:, table]
        ends_l = (self.lower[cl], self.upper[cl])
        ends_m = (self.lower[cm], self.upper[cm])
        # Pair p excludes limb 3 - l - m.
        bit = (3 - per_table["l_axis"] - per_table["m_axis"])[table].astype(np.uint8)
        return self._pair_codes(
            rows_l, rows_m, const, ends_l, ends_m, self._end_points(cl), self._end_points(cm), bit
        )

    def _end_points(self, cells: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """(x, y) of the cells' lower and upper end points."""
        return [(self.x[end][cells], self.y[end][cells]) for end in (0, 1)]

    def _pair_codes(
        self,
        rows_l: np.ndarray,
        rows_m: np.ndarray,
        const: np.ndarray,
        ends_l: tuple[np.ndarray, np.ndarray],
        ends_m: tuple[np.ndarray, np.ndarray],
        points_l: list[tuple[np.ndarray, np.ndarray]],
        points_m: list[tuple[np.ndarray, np.ndarray]],
        bit: np.ndarray | np.uint8,
    ) -> np.ndarray:
        """Codes from the entries' operands, elementwise: one per entry (1-D), or broadcast
        (a table's rows down, its columns across). The operations are those of
        pair_margin_values, _member_values and corner_distances_of_points."""
        braced = pair_margin_values(rows_l, rows_m, const, *ends_l, *ends_m) < -self.margin
        member = _member_values(rows_l, rows_m, const, ends_l, ends_m, self.margin)
        longest = np.zeros(np.broadcast_shapes(ends_l[0].shape, ends_m[0].shape))
        for x_l, y_l in points_l:
            for x_m, y_m in points_m:
                dx = x_l - x_m
                dy = y_l - y_m
                np.maximum(longest, dx * dx + dy * dy, out=longest)
        code = braced.astype(np.uint8) << bit
        code |= REACH_BITS[reach_bound(longest, self.limit)]
        code |= member.astype(np.uint8) << (bit + 5)  # MEMBER_BIT << p
        return code

    def table(
        self, cell: CellConstraints, l: int, m: int, pos_l: np.ndarray, pos_m: np.ndarray
    ) -> np.ndarray:
        """Codes (len(pos_l), len(pos_m)) of limbs l < m over positions (requested before)."""
        table, r0, c0 = self.tables[self.key(cell, l, m)]
        return _rows_cols(table, pos_l - r0, pos_m - c0)


# One feasible set of a wall triple: its position in the sets, the set, and the positions of
# its candidate cells (those meeting its bounds) among their wall's cells, per limb.
Member = tuple[int, FeasibleSet, list[np.ndarray]]


def enumerate_boxes(
    tunnel: Tunnel,
    sets: list[FeasibleSet],
    grids: list[AxisGrid],
    radius: float,
    max_boxes: int,
    check: Callable[[], None] | None = None,
    within: BoxFilter | None = None,
) -> GridBoxes | None:
    """All grid boxes lying in some gait-feasible set; None when more than ``max_boxes`` (or
    the sets hold more than 4 * max_boxes boxes in all). ``check()`` is called between chunks
    of the work (pcg.gridclock.GridClock.check raises there once the plan is out of time).
    ``within``: only the boxes it keeps (and only its cells are looked at).

    Boxes come grouped by wall triple (in the order the sets first give it a box), each group
    in lexicographic order of its cell indices. A box is kept when it lets at least two limbs
    be lifted; which ones is decided exactly as box_liftable decides it (_group_boxes)."""
    check = check or _no_check
    margin = EQUILIBRIUM_MARGIN * radius
    by_wall = [_cells_by_wall(g) for g in grids]
    codes = _PairCodes(tunnel, grids, by_wall, radius, margin)
    groups: dict[tuple[int, int, int], list[Member]] = {}
    for i, fset in enumerate(sets):
        walls = fset.cell.walls
        if any(walls[x] not in by_wall[x][2] for x in range(3)):
            continue
        pos = []
        for x in range(3):
            c = by_wall[x][2][walls[x]]
            overlap = (grids[x].upper[c] >= fset.lower[x] - 1e-9) & (
                grids[x].lower[c] <= fset.upper[x] + 1e-9
            )
            if within is not None:
                overlap &= within.cells(walls, x, c)
            pos.append(np.flatnonzero(overlap))
        if any(q.size == 0 for q in pos):
            continue
        members = groups.setdefault(walls, [])
        members.append((i, fset, pos))
        # The set's own tables (its membership) and its wall triple's first set's (the
        # boxes' liftability), which are the same unless their constraints' floats differ.
        for cell in {id(c): c for c in (fset.cell, members[0][1].cell)}.values():
            for l, m in PAIRS_IN_ORDER:
                codes.request(cell, l, m, pos[l], pos[m])
    codes.build(check)
    parts: list[tuple[int, tuple[int, int, int], np.ndarray, np.ndarray]] = []
    total = sure = 0
    for walls, members in groups.items():
        check()
        grouped = _group_boxes(codes, by_wall, members, 4 * max_boxes - total, within)
        if grouped is None:
            return None
        index, code, counts, filtered = grouped
        if within is not None and not filtered:
            inside = within.boxes(walls, index)
            index, code = index[inside], code[inside]
        total += sum(counts)
        sure += int(np.count_nonzero(CODE_KEPT[code]))
        if total > 4 * max_boxes or sure > max_boxes:
            return None
        given = [i for (i, _, _), n in zip(members, counts, strict=True) if n]
        if given:
            parts.append((min(given), walls, index, code))
    del codes, groups
    parts.sort(key=lambda part: part[0])  # the order in which sets first give a triple boxes
    return _kept_boxes(
        tunnel,
        grids,
        [part[1] for part in parts],
        [part[2] for part in parts],
        [part[3] for part in parts],
        radius,
        max_boxes,
        check,
    )


def _group_boxes(
    codes: _PairCodes,
    by_wall: list,
    members: list[Member],
    room: int,
    within: BoxFilter | None = None,
) -> tuple[np.ndarray, np.ndarray, list[int], bool] | None:
    """Cell indices (K, 3) int32 and codes (K,) of one wall triple's boxes that may let two
    limbs be lifted (CODE_KEPT: they do; CODE_EXACT: if the exact radius permits), in
    lexicographic order, how many boxes each set holds, and whether ``within`` was applied
    (on the dense table of a single set); None when the sets hold more than ``room`` boxes
    (counted before any box is built).

    A box's code is the OR of its three pairs' codes: pair p's margin over a box depends only
    on the cells of its two limbs (pair_margin_values gives pair_margins' very value), and so
    do the squared distances between those two limbs' corner points and the sets' own test of
    the pair. boxes_within_reach's shortcut looks at the longest of the box's 12 corner
    distances, the largest of its three pairs' longest, so its outcome is the worst of the
    pairs' reach_bound. As before, liftability uses the first set's constraints and each set
    its own for membership (the same rows for one wall triple).

    Boxes are read from a dense table over the triple's candidate cells while it has at most
    DENSE_TABLE_LIMIT entries; beyond, each set's boxes are listed from its two pair tables
    (_set_keys), in time and memory proportional to its boxes: the candidate cells of a thin
    set refined to fine cells can span billions of products holding a few thousand boxes."""
    cell = members[0][1].cell
    if len(members) == 1:
        on_wall = members[0][2]
    else:
        on_wall = [np.unique(np.concatenate([m[2][x] for m in members])) for x in range(3)]
    cells = [by_wall[x][2][cell.walls[x]][on_wall[x]] for x in range(3)]
    t01, t02, t12 = (codes.table(cell, l, m, on_wall[l], on_wall[m]) for l, m in PAIRS_IN_ORDER)
    shape = (t01.shape[0], t01.shape[1], t02.shape[1])
    own: list[tuple[np.ndarray, ...]]
    if len(members) == 1:  # the set's own tables are the triple's (its cells, its rows)
        own = [(t01, t02, t12)]
    else:
        own = [
            tuple(codes.table(fset.cell, l, m, pos[l], pos[m]) for l, m in PAIRS_IN_ORDER)
            for _, fset, pos in members
        ]
    pairs = [_set_pairs(tables, fset) for tables, (_, fset, _) in zip(own, members, strict=True)]
    counts = [int(with_a.sum(axis=1) @ with_b.sum(axis=1)) for with_a, with_b in pairs]
    if sum(counts) > room:
        return None
    if int(np.prod(shape)) <= DENSE_TABLE_LIMIT:
        if len(members) == 1 and within is not None:
            # The part keeps a few of the table's products (a corridor: about 1 in 8 on the
            # paper example): their codes are looked up, not computed over the whole table.
            local = np.nonzero(within.table(cell.walls, cells))
            code = t01[local[0], local[1]] | t02[local[0], local[2]] | t12[local[1], local[2]]
            held = _in_set(code, members[0][1]) & CODE_MAYBE[code]
            local, code = tuple(q[held] for q in local), code[held]
        elif len(members) == 1:
            # Codes of every box of the set's table (one byte each), no lookup per box.
            every = t01[:, :, None] | t02[:, None, :] | t12[None, :, :]
            inside = _in_set(every, members[0][1])
            inside &= CODE_MAYBE[every]
            local = np.nonzero(inside)
            code = every[inside]
        else:
            table = np.zeros(shape, bool)
            for (s01, s02, s12), (_, fset, pos) in zip(own, members, strict=True):
                held = _in_set(s01[:, :, None] | s02[:, None, :] | s12[None, :, :], fset)
                where = [np.searchsorted(on_wall[x], pos[x]) for x in range(3)]
                table[np.ix_(*where)] |= held
            local = np.nonzero(table)
            code = None
    else:
        keys = []
        for (with_a, with_b), (_, fset, pos) in zip(pairs, members, strict=True):
            where = [np.searchsorted(on_wall[x], pos[x]) for x in range(3)]
            keys.append(_set_keys(with_a, with_b, fset, where, shape))
        distinct = np.unique(np.concatenate(keys))
        plane = np.int64(shape[1]) * shape[2]
        local = (distinct // plane, distinct // shape[2] % shape[1], distinct % shape[2])
        code = None
    if code is None:
        code = t01[local[0], local[1]] | t02[local[0], local[2]] | t12[local[1], local[2]]
        maybe = CODE_MAYBE[code]
        local, code = tuple(q[maybe] for q in local), code[maybe]
    index = np.empty((code.size, 3), np.int32)
    for x in range(3):
        index[:, x] = cells[x][local[x]]
    filtered = within is not None and len(members) == 1 and int(np.prod(shape)) <= DENSE_TABLE_LIMIT
    return index, code, counts, filtered


def _set_pairs(tables: tuple[np.ndarray, ...], fset: FeasibleSet) -> tuple[np.ndarray, np.ndarray]:
    """The set's two pairs as bool tables with limb o's cells as rows: (o, a) where pair b
    holds by the sets' test and (o, b) where pair a does (o: the set's orientation, a and b its
    liftable limbs; both pairs contain o, so a box (i, j, k) of limbs (o, a, b) is in the set
    iff with_a[i, j] and with_b[i, k])."""
    o, (a, b) = fset.orientation, fset.liftable

    def rows_of_o(p: int, other: int) -> np.ndarray:
        l, m = sorted((o, other))
        held = (tables[PAIRS_IN_ORDER.index((l, m))] & np.uint8(MEMBER_BIT << p)) != 0
        return held if l == o else held.T

    return rows_of_o(b, a), rows_of_o(a, b)


def _set_keys(
    with_a: np.ndarray,
    with_b: np.ndarray,
    fset: FeasibleSet,
    where: list[np.ndarray],
    shape: tuple[int, int, int],
) -> np.ndarray:
    """int64 keys (i0 * shape[1] + i1) * shape[2] + i2 of the set's boxes, in limb order over
    the triple's candidate cells (``where[x]``: the set's cells among them), listed for each
    cell of limb o as the product of the cells of a and of b that pair with it."""
    o, (a, b) = fset.orientation, fset.liftable
    # Each table as compressed rows over o's cells (np.nonzero is row-major).
    ptr_a, ptr_b = (np.concatenate([[0], np.cumsum(t.sum(axis=1))]) for t in (with_a, with_b))
    cols_a, cols_b = np.nonzero(with_a)[1], np.nonzero(with_b)[1]
    rows, cell_a, cell_b = run_products(ptr_a, cols_a, ptr_b, cols_b, np.arange(with_a.shape[0]))
    local = [np.empty(0, np.int64)] * 3
    local[o] = where[o][rows].astype(np.int64)
    local[a] = where[a][cell_a].astype(np.int64)
    local[b] = where[b][cell_b].astype(np.int64)
    return (local[0] * shape[1] + local[1]) * shape[2] + local[2]


def _in_set(every: np.ndarray, fset: FeasibleSet) -> np.ndarray:
    """Where both pairs of the set (those excluding its liftable limbs) pass the sets' test."""
    a, b = fset.liftable
    need = np.uint8((MEMBER_BIT << a) | (MEMBER_BIT << b))
    return (every & need) == need


def _kept_boxes(
    tunnel: Tunnel,
    grids: list[AxisGrid],
    walls: list[tuple[int, int, int]],
    index_parts: list[np.ndarray],
    code_parts: list[np.ndarray],
    radius: float,
    max_boxes: int,
    check: Callable[[], None] = _no_check,
) -> GridBoxes | None:
    """The GridBoxes of the groups' boxes that let two limbs be lifted: the CODE_EXACT ones
    get box_reach_radius's exact radius (same corner points and operations, all groups at
    once)."""
    counts = np.array([part.shape[0] for part in index_parts], np.int64)
    index = np.concatenate(index_parts) if index_parts else np.empty((0, 3), np.int32)
    del index_parts
    code = np.concatenate(code_parts) if code_parts else np.empty(0, np.uint8)
    del code_parts
    keep = CODE_KEPT[code]
    exact = np.flatnonzero(CODE_EXACT[code])
    limit = radius * (1 - REACH_MARGIN)
    points = [limb_corner_points(tunnel, g.wall, g.lower, g.upper) for g in grids]
    for c0 in range(0, exact.size, CHUNK):
        check()
        rows = exact[c0 : c0 + CHUNK]
        corner = [(points[x][0][index[rows, x]], points[x][1][index[rows, x]]) for x in range(3)]
        d01 = corner_distances_of_points(corner[0], corner[1])
        d02 = corner_distances_of_points(corner[0], corner[2])
        d12 = corner_distances_of_points(corner[1], corner[2])
        keep[rows] = np.sqrt(worst_radius_squared(d01, d02, d12)) <= limit
    dropped = np.flatnonzero(~keep)
    if index.shape[0] - dropped.size > max_boxes:
        return None
    group_kept = counts - np.bincount(
        np.searchsorted(np.cumsum(counts), dropped, side="right"), minlength=counts.size
    )
    if dropped.size:
        index, code = index[keep], code[keep]
    del keep, exact, dropped
    liftable = np.empty(index.shape, bool)
    for x in range(3):
        liftable[:, x] = code >> x & 1
    del code
    wall = np.empty(index.shape, np.int32)
    end = 0
    for triple, n in zip(walls, group_kept.tolist(), strict=True):
        wall[end : end + n] = triple
        end += n
    lower = np.empty(index.shape)
    upper = np.empty(index.shape)
    for x in range(3):
        column = index[:, x].astype(np.intp)  # contiguous: np.take is fastest on it
        lower[:, x] = np.take(grids[x].lower, column)
        upper[:, x] = np.take(grids[x].upper, column)
        del column
    return GridBoxes(index, lower, upper, liftable, wall)
