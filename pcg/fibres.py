"""Breadth-first search over aligned grid boxes, one fibre at a time.

Moving limb a from a box keeps the other two cells, so every box on that line along axis a
(with limb a liftable in it) is one exchange away. Each fibre is expanded once, so the search
costs O(boxes) in all. Degenerate cells (start footholds) can be lifted from but never placed
into. T is entered from a box that lets the last limb be lifted and whose other intervals hold
T's footholds, as the paper joins T to a sub-cube containing its projection.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .grid import GridBoxes

# Fibres are numbered through a table over all (cell, cell) keys when it has at most this many
# entries per box (or DENSE_KEYS_MIN in all); beyond, by sorting the keys.
DENSE_KEYS_PER_BOX = 8
DENSE_KEYS_MIN = 1 << 20
# Box numbers, depths and fibre numbers are below M, so 32 bits hold them (a long tunnel's
# levels have millions of boxes, each with these per-box arrays; int64 doubled their memory).
BOX_DTYPE = np.int32


@dataclass
class FibreSearch:
    depth: np.ndarray  # (M,) int32 exchanges to reach each box, -1 if never
    parent: np.ndarray  # (M,) int32 the box it was reached from (-1 for the start)
    limb: np.ndarray  # (M,) int8 the limb moved to reach it
    goal_box: int  # the box T is entered from, -1 if T is unreachable
    goal_limb: int
    fibres: int


def _fibre_ids(boxes: GridBoxes, axis: int, members: np.ndarray) -> np.ndarray:
    """(M,) int32: the number of box m's fibre along ``axis`` (-1 where not a member)."""
    others = [x for x in range(3) if x != axis]
    ids = np.full(boxes.index.shape[0], -1, dtype=BOX_DTYPE)
    if members.any():
        span = np.int64(boxes.index.max()) + 1
        keys = boxes.index[members, others[0]].astype(np.int64) * span
        keys += boxes.index[members, others[1]]
        if span * span <= max(DENSE_KEYS_PER_BOX * keys.size, DENSE_KEYS_MIN):
            # The rank of each key among the distinct keys (what np.unique's inverse is),
            # from a table over all keys instead of a sort.
            present = np.zeros(int(span * span), bool)
            present[keys] = True
            rank = np.cumsum(present, dtype=BOX_DTYPE)
            rank -= 1
            ids[members] = rank[keys]
        else:
            # np.unique's inverse, in int32 and with fewer (M,) temporaries.
            order = np.argsort(keys)
            keys = keys[order]
            new = np.empty(keys.size, bool)
            new[0] = True
            np.not_equal(keys[1:], keys[:-1], out=new[1:])
            del keys
            rank = np.cumsum(new, dtype=BOX_DTYPE)
            rank -= 1
            ids[np.flatnonzero(members)[order]] = rank
    return ids


def search_fibres(
    boxes: GridBoxes,
    start_box: int | np.ndarray,
    goal_ok: np.ndarray,
    placeable: np.ndarray,
) -> FibreSearch:
    """goal_ok (M, 3): T can be entered from box m by moving limb a; placeable (M, 3): limb a
    may be placed into box m (liftable and a regular, wide enough cell). ``start_box`` may be
    several boxes (a search from a set, all at depth 0)."""
    m = boxes.index.shape[0]
    depth = np.full(m, -1, dtype=BOX_DTYPE)
    parent = np.full(m, -1, dtype=BOX_DTYPE)
    limb = np.full(m, -1, dtype=np.int8)
    # A fibre holds the boxes sharing the other two cells; sources lift, members get placed.
    source_ids, member_order, member_start, activated = [], [], [], []
    for a in range(3):
        ids = _fibre_ids(boxes, a, boxes.liftable[:, a])
        source_ids.append(ids)
        n_fibres = int(ids.max()) + 1 if m else 0
        members = np.flatnonzero(placeable[:, a] & (ids >= 0)).astype(BOX_DTYPE)
        order = members[np.argsort(ids[members], kind="stable")]
        del members
        member_order.append(order)
        member_start.append(np.searchsorted(ids[order], np.arange(n_fibres + 1)).astype(BOX_DTYPE))
        activated.append(np.zeros(n_fibres, bool))
    frontier = np.unique(np.atleast_1d(np.asarray(start_box, dtype=BOX_DTYPE)))
    depth[frontier] = 0
    d = 0
    while frontier.size:
        hit = np.argwhere(goal_ok[frontier])
        if hit.size:
            return FibreSearch(
                depth,
                parent,
                limb,
                int(frontier[hit[0, 0]]),
                int(hit[0, 1]),
                int(sum(x.sum() for x in activated)),
            )
        d += 1
        reached: list[np.ndarray] = []
        for a in range(3):
            ids = source_ids[a][frontier]
            ok = ids >= 0
            ids, src = ids[ok], frontier[ok]
            fresh = ~activated[a][ids]
            ids, src = ids[fresh], src[fresh]
            if not ids.size:
                continue
            # Each fibre's owner is its first source in frontier order. Every step of a level
            # costs O(k log k) in the level's own size k, never O(all boxes or fibres): a long
            # tunnel has thousands of levels.
            fibres, first = np.unique(ids, return_index=True)
            owner_of = src[first]
            activated[a][fibres] = True
            lo, hi = member_start[a][fibres], member_start[a][fibres + 1]
            counts = (hi - lo).astype(np.int64)
            total = int(counts.sum())
            if not total:
                continue
            pos = np.repeat(lo - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts) + np.arange(
                total
            )
            # A box lies on one fibre per axis, so an axis never yields it twice.
            members = member_order[a][pos]
            owner = np.repeat(owner_of, counts)
            fresh_members = depth[members] < 0
            members, owner = members[fresh_members], owner[fresh_members]
            depth[members] = d
            parent[members] = owner
            limb[members] = a
            reached.append(members)
        # In box order, as a scan of depth == d would give (the owners depend on the order).
        frontier = np.sort(np.concatenate(reached)) if reached else np.empty(0, BOX_DTYPE)
    return FibreSearch(depth, parent, limb, -1, -1, int(sum(x.sum() for x in activated)))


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
