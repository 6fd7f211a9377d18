"""Breadth-first search over aligned grid boxes, one fibre at a time.

Moving limb a from a box keeps the other two cells, so every box on that line along axis a
(with limb a liftable in it) is one exchange away. Each fibre is expanded once, so the search
costs O(boxes) in all. Degenerate cells (start footholds) can be lifted from but never placed
into. T is entered from a box that lets the last limb be lifted and whose other intervals hold
T's footholds, as the paper joins T to a sub-cube containing its projection.

The fibre tables (``fibre_tables``) serve the outer cover's searches too (pcg.certify): its
boxes are other boxes, but of the same kind (three cell indices and three liftable limbs).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .grid import GridBoxes
from .runs import expand

# Box numbers, depths and fibre numbers are below M, so 32 bits hold them (a long tunnel's
# levels have millions of boxes, each with these per-box arrays; int64 doubled their memory).
BOX_DTYPE = np.int32
NO_OWNER = np.iinfo(BOX_DTYPE).max
# A fibre key and a position packed in one int64 are sorted by np.sort (a vectorised sort,
# several times faster than np.argsort) when they fit in this many bits.
PACKED_BITS = 63
CHUNK = 1 << 16  # boxes numbered at a time (no (M,) int64 array of box numbers)


@dataclass(frozen=True)
class FibreTable:
    """The fibres along one axis a: the boxes where limb a is liftable, grouped by their other
    two cells. ``of`` (M,) int32 is each box's fibre, ``count`` where limb a is not liftable (a
    fibre of no boxes, so that a frontier needs no filter); ``boxes`` (L,) int32 the liftable
    boxes grouped by fibre, fibre f's being boxes[start[f]:start[f + 1]], its members (the
    boxes the limb may be placed into) first, up to cut[f], each part in box order. Fibres are
    numbered in the order of their (cell, cell) keys, as np.unique numbers them."""

    of: np.ndarray
    boxes: np.ndarray
    start: np.ndarray
    cut: np.ndarray

    @property
    def count(self) -> int:
        return int(self.cut.shape[0])


def fibre_tables(
    index: np.ndarray, liftable: np.ndarray, member: np.ndarray | None = None
) -> list[FibreTable]:
    """The fibre table of each axis of boxes with cell indices ``index`` (M, 3), ``liftable``
    (M, 3) bool and ``member`` (M, 3) bool (None: every liftable box is one): one sort of M keys
    per axis. The axes share their scratch arrays: a fresh array costs a page fault per 4 KB
    on first touch, about as much as a pass over it."""
    m = index.shape[0]
    span = np.int64(index.max()) + 1 if m else np.int64(1)
    absent = int(span * span)  # the key of boxes that cannot lift the limb: after every fibre
    position_bits = max(1, (m - 1).bit_length())
    packed = (2 * absent + 1).bit_length() + position_bits <= PACKED_BITS
    keys = np.empty(m, np.int64)
    order = np.empty(m, BOX_DTYPE)
    flags = np.empty(m, bool)
    numbers = np.arange(min(m, CHUNK), dtype=np.int64)  # box numbers, a chunk at a time
    chunk = np.empty_like(numbers)
    tables = []
    for a in range(3):
        l, r = [x for x in range(3) if x != a]
        # key = 2 (cell l, cell r) + (not a member): members first within each fibre.
        np.multiply(index[:, l], span, out=keys, dtype=np.int64)
        keys += index[:, r]
        np.logical_not(liftable[:, a], out=flags)
        keys[flags] = absent
        keys <<= 1
        if member is not None:
            np.logical_not(member[:, a], out=flags)
            keys |= flags
        if packed:
            # Sorting (key, box) pairs sorts the keys stably; the boxes come back in the low
            # bits.
            keys <<= position_bits
            for lo in range(0, m, CHUNK):
                part = keys[lo : lo + CHUNK]
                np.add(numbers[: part.shape[0]], lo, out=chunk[: part.shape[0]])
                part |= chunk[: part.shape[0]]
            keys.sort()
            np.bitwise_and(keys, (1 << position_bits) - 1, out=order, casting="unsafe")
            keys >>= position_bits
        else:
            stable = np.argsort(keys, kind="stable")
            order[:] = stable
            keys[:] = keys[stable]
            del stable
        n = int(np.searchsorted(keys, 2 * absent))  # the liftable boxes
        boxes = order[:n].copy()
        # The key changes where a fibre starts and where its non-members start.
        first = flags[:n]
        first[:1] = True
        np.not_equal(keys[1:n], keys[: max(n - 1, 0)], out=first[1:])
        edges = np.flatnonzero(first).astype(BOX_DTYPE)
        edge_keys = keys[edges]
        starts_fibre = np.ones(edges.shape[0], bool)
        np.not_equal(edge_keys[1:] >> 1, edge_keys[:-1] >> 1, out=starts_fibre[1:])
        start = np.append(edges[starts_fibre], BOX_DTYPE(n))
        count = start.shape[0] - 1
        cut = start[1:].copy()
        outside = (edge_keys & 1).astype(bool)
        cut[(np.cumsum(starts_fibre, dtype=BOX_DTYPE) - 1)[outside]] = edges[outside]
        first[edges[~starts_fibre]] = False
        rank = order[:n]
        np.cumsum(first, dtype=BOX_DTYPE, out=rank)
        rank -= 1
        of = np.full(m, count, BOX_DTYPE)
        of[boxes] = rank
        tables.append(FibreTable(of, boxes, start, cut))
    return tables


@dataclass
class FibreSearch:
    depth: np.ndarray  # (M,) int32 exchanges to reach each box, -1 if never
    parent: np.ndarray  # (M,) int32 the box it was reached from (-1 for the start)
    limb: np.ndarray  # (M,) int8 the limb moved to reach it
    goal_box: int  # the box T is entered from, -1 if T is unreachable
    goal_limb: int
    fibres: int


def search_fibres(
    boxes: GridBoxes,
    start_box: int | np.ndarray,
    goal_ok: np.ndarray,
    placeable: np.ndarray,
    check: Callable[[], None] | None = None,
) -> FibreSearch:
    """goal_ok (M, 3): T can be entered from box m by moving limb a; placeable (M, 3): limb a
    may be placed into box m (liftable and a regular, wide enough cell). ``start_box`` may be
    several boxes (a search from a set, all at depth 0).

    Ties are broken by box number: a fibre's boxes are entered from its smallest source, T
    from the smallest box of the first level that can enter it (with its smallest limb), and a
    box reached along two axes at once keeps the smaller axis. (That is what a frontier in
    box order, each fibre owned by its first source, gives; no frontier is sorted.)"""
    m = boxes.index.shape[0]
    depth = np.full(m, -1, dtype=BOX_DTYPE)
    parent = np.full(m, -1, dtype=BOX_DTYPE)
    limb = np.full(m, -1, dtype=np.int8)
    # A fibre holds the boxes sharing the other two cells; sources lift, members get placed.
    tables = fibre_tables(boxes.index, boxes.liftable, placeable)
    # NO_OWNER until a fibre is expanded; then its smallest source.
    owner = [np.full(t.count + 1, NO_OWNER, BOX_DTYPE) for t in tables]
    for owners in owner:
        owners[-1] = -1  # the boxes that cannot lift the limb: never expanded
    goal_any = goal_ok[:, 0] | goal_ok[:, 1] | goal_ok[:, 2]
    frontier = np.unique(np.atleast_1d(np.asarray(start_box, dtype=BOX_DTYPE)))
    depth[frontier] = 0
    d = 0
    while frontier.size:
        if check is not None:
            check()  # the plan's deadline (pcg.gridclock), once per depth
        hits = frontier[goal_any[frontier]]
        if hits.size:
            box = int(hits.min())
            return FibreSearch(
                depth,
                parent,
                limb,
                box,
                int(np.argmax(goal_ok[box])),
                sum(int(np.count_nonzero(x != NO_OWNER)) - 1 for x in owner),
            )
        d += 1
        reached: list[np.ndarray] = []
        for a, t in enumerate(tables):
            ids = t.of[frontier]
            fresh = np.flatnonzero(owner[a][ids] == NO_OWNER)
            if not fresh.size:
                continue
            ids, src = ids[fresh], frontier[fresh]
            # Each fibre's owner is its smallest source (ufunc.at applies every pair, so the
            # minimum does not depend on the order). Sources are distinct boxes, so exactly one
            # position per fibre holds its owner. Every step costs O(the level's own size),
            # never O(all boxes or fibres): a long tunnel has thousands of levels.
            np.minimum.at(owner[a], ids, src)
            own = owner[a][ids] == src
            ids, src = ids[own], src[own]
            lo = t.start[ids]
            counts = t.cut[ids] - lo
            new = expand(t.boxes, lo, counts)
            by = np.repeat(src, counts)
            # A box lies on one fibre per axis, so an axis never yields it twice.
            fresh_members = depth[new] < 0
            new, by = new[fresh_members], by[fresh_members]
            depth[new] = d
            parent[new] = by
            limb[new] = a
            reached.append(new)
        frontier = np.concatenate(reached) if reached else np.empty(0, BOX_DTYPE)
    return FibreSearch(
        depth, parent, limb, -1, -1, sum(int(np.count_nonzero(x != NO_OWNER)) - 1 for x in owner)
    )


def fibre_path(search: FibreSearch) -> tuple[list[int], list[int]]:
    """Boxes from the start's successor to the goal box, and the limbs moved (last enters T)."""
    chain, limbs = [], [search.goal_limb]
    box = search.goal_box
    while search.parent[box] >= 0:
        chain.append(box)
        limbs.append(int(search.limb[box]))
        box = int(search.parent[box])
    chain.reverse()
    limbs.reverse()
    return chain, limbs
