"""Step 4: shortest 3-2-3 gait over boxes, searching the sub-cube graph implicitly.

A state is the box of postures reachable with a given number of exchanges inside one cube: after
limb e is placed into cube C its e-interval is all of C's, while the other limbs keep their
intervals cut down to C's. Boxes stay boxes under these moves, and the union of the states at
depth d is exactly the union of the paper's sub-cubes at graph distance d, so a breadth-first
search over states gives the paper's exchange count without building the arrangement. Two
intervals are compatible when they overlap by at least ``min_width`` (the paper: a shared
sub-cube projection); a degenerate interval (a footpad still at its start foothold) must lie in
the other.

The frontier holds half-states: a state together with the limb x to lift next. Lifting e again
is never needed (the parent state could have placed e there directly, one exchange earlier), so
x is one of the two other limbs, and what a move from (state, x) can reach depends only on the
box, e's interval (all of the box's) and the third limb's interval. A half-state is therefore
dropped when an earlier one of the same box, limbs and point pattern has a third-limb interval
containing its own: a one-dimensional test, done for all half-states of a depth at once on
integer ranks of the interval ends (every end is a face of some box or a start coordinate).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import Boxes

_CHUNK = 512


@dataclass
class BoxPath:
    """A gait as a sequence of states between S and T.

    lower/upper (k, 3): each intermediate state's intervals; point (k, 3): which intervals are
    still the start foothold; box (k,): the cube (or node) each state lies in; limb (k + 1,): the
    limb moved to enter state i (the last entry enters T).
    """

    lower: np.ndarray
    upper: np.ndarray
    point: np.ndarray
    box: np.ndarray
    limb: np.ndarray


@dataclass
class SearchResult:
    """The path (None if T was not reached) and every state the search kept: its
    intervals (M, 3), box (M,; -1 for S), parent state (M,) and the limb moved into it (M,)."""

    path: BoxPath | None
    reached_boxes: np.ndarray
    depth: int
    lower: np.ndarray
    upper: np.ndarray
    box: np.ndarray
    parent: np.ndarray
    limb: np.ndarray

    @property
    def states(self) -> int:
        return int(self.box.shape[0])


def _compatible(lo, hi, point, blo, bhi, axis, min_width):
    """(F, N) bool: along ``axis``, state intervals (F,) vs box intervals (N,) compatible."""
    s_lo, s_hi = lo[:, None, axis], hi[:, None, axis]
    b_lo, b_hi = blo[None, :, axis], bhi[None, :, axis]
    overlap = np.minimum(s_hi, b_hi) - np.maximum(s_lo, b_lo) >= min_width
    if not point[:, axis].any():  # the usual case away from the start
        return overlap
    inside = (b_lo <= s_lo + 1e-12) & (s_lo <= b_hi + 1e-12)
    return np.where(point[:, None, axis], inside, overlap)


class _Ranks:
    """Integer ranks of interval ends; ends closer than ``tol`` share a rank."""

    def __init__(self, values: np.ndarray, tol: float):
        self.values = np.unique(values)
        gaps = np.diff(self.values) > tol * (1.0 + np.abs(self.values[1:]))
        self.rank = np.concatenate([[0], np.cumsum(gaps)]).astype(np.int64)
        self.size = int(self.rank[-1]) + 2 if self.rank.size else 2

    def of(self, x: np.ndarray) -> np.ndarray:
        idx = np.clip(np.searchsorted(self.values, x), 0, self.values.size - 1)
        return self.rank[idx]


class _IntervalIndex:
    """Intervals grouped by an integer key, asked "does a stored interval of the same key contain
    this one?" for many at once. Entries are encoded as key * size + lo rank (sort key) and
    key * size + hi rank; within sorted runs a running maximum of the latter answers the question
    by one binary search. Runs merge like a binary counter, so adding is O(log n) amortised."""

    def __init__(self):
        self.runs: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    @staticmethod
    def _sorted(q: np.ndarray, h: np.ndarray):
        order = np.lexsort((-h, q))
        return order, q[order], h[order], np.maximum.accumulate(h[order])

    def contained(self, q: np.ndarray, h: np.ndarray) -> np.ndarray:
        out = np.zeros(q.size, bool)
        for run_q, _, run_max in self.runs:
            pos = np.searchsorted(run_q, q, side="right") - 1
            ok = pos >= 0
            out[ok] |= run_max[pos[ok]] >= h[ok]
        return out

    def add(self, q: np.ndarray, h: np.ndarray) -> None:
        while self.runs and self.runs[-1][0].size <= 2 * q.size:
            run_q, run_h, _ = self.runs.pop()
            q, h = np.concatenate([run_q, q]), np.concatenate([run_h, h])
        _, sq, sh, smax = self._sorted(q, h)
        self.runs.append((sq, sh, smax))

    def admit(self, q: np.ndarray, h: np.ndarray) -> np.ndarray:
        """Indices of the entries contained neither in a stored one nor in another new one (of
        exact duplicates the first is kept); stores those."""
        order, sq, sh, smax = self._sorted(q, h)
        inside = np.zeros(q.size, bool)
        inside[1:] = smax[:-1] >= sh[1:]
        inside |= self.contained(sq, sh)
        keep = order[~inside]
        if keep.size:
            self.add(q[keep], h[keep])
        return np.sort(keep)


def search_boxes(
    boxes: Boxes,
    start: np.ndarray,
    target: np.ndarray,
    start_liftable: np.ndarray,
    target_liftable: np.ndarray,
    min_width: float,
    box_walls: np.ndarray,
    start_walls: np.ndarray,
    max_states: int = 2_000_000,
    tol: float = 1e-9,
) -> SearchResult:
    """Breadth-first search from posture ``start`` to ``target`` through ``boxes``.

    start_liftable / target_liftable (3,) bool: which limbs may be lifted at S / placed into T.
    """
    n = len(boxes)
    blo, bhi, lift = boxes.lower, boxes.upper, boxes.liftable
    n_walls = int(max(box_walls.max(initial=0), start_walls.max())) + 1
    by_key: list[dict[int, np.ndarray]] = []
    for a in range(3):
        others = [x for x in range(3) if x != a]
        members = np.flatnonzero(lift[:, a])
        keys = box_walls[members, others[0]] * n_walls + box_walls[members, others[1]]
        order = np.argsort(keys, kind="stable")
        uniq, first = np.unique(keys[order], return_index=True)
        by_key.append(dict(zip(uniq.tolist(), np.split(members[order], first[1:]), strict=True)))
    ranks = _Ranks(np.concatenate([blo.ravel(), bhi.ravel(), start]), tol)
    visited = _IntervalIndex()
    # State arrays, one batch per depth; the frontier's states are all in the last batch.
    st_lo = [start[None].copy()]
    st_hi = [start[None].copy()]
    st_pt = [np.ones((1, 3), bool)]
    st_box = [np.array([-1])]
    st_parent = [np.array([-1])]
    st_limb = [np.array([-1])]
    first = 0  # global index of the last batch's first state
    f_state = np.flatnonzero(start_liftable) * 0  # frontier half-states: (local state, limb)
    f_lift = np.flatnonzero(start_liftable)
    count = 1
    depth = 0
    reached = np.zeros(n, bool)
    t_tol = tol * (1 + np.abs(target))
    same_foothold = np.abs(start - target) <= t_tol

    def arrays(with_point: bool):
        fields = (st_lo, st_hi, st_pt, st_box, st_parent, st_limb)
        return [np.concatenate(x) for x in fields if with_point or x is not st_pt]

    while f_state.size and count < max_states:
        flo, fhi, fpt, fbox = st_lo[-1], st_hi[-1], st_pt[-1], st_box[-1]
        # Can T be entered from a frontier half-state? (Not by "moving" a limb that still stands
        # on a start foothold equal to its target: that is no exchange at all.)
        ok = target_liftable[f_lift] & ~(fpt[f_state, f_lift] & same_foothold[f_lift])
        for x in range(3):
            inside = (flo[f_state, x] - t_tol[x] <= target[x]) & (
                target[x] <= fhi[f_state, x] + t_tol[x]
            )
            ok &= inside | (f_lift == x)
        hit = np.flatnonzero(ok)
        if hit.size:
            full = arrays(with_point=True)
            path = _backtrack(*full, first + f_state[hit[0]], int(f_lift[hit[0]]))
            return SearchResult(
                path, np.flatnonzero(reached), depth + 1, *(full[i] for i in (0, 1, 3, 4, 5))
            )
        depth += 1
        children = _expand(
            flo, fhi, fpt, fbox, f_state, f_lift, blo, bhi, box_walls, start_walls, n_walls,
            by_key, min_width,
        )
        if children is None:
            break
        lo, hi, pt, bx, src, lb = children
        # Each child's half-states: lift one of the two limbs it did not just place.
        both = np.arange(lb.size)
        c_idx = np.concatenate([both, both])
        c_lift = np.concatenate([(lb + 1) % 3, (lb + 2) % 3])
        liftable = lift[bx[c_idx], c_lift]
        c_idx, c_lift = c_idx[liftable], c_lift[liftable]
        c_third = 3 - lb[c_idx] - c_lift
        key = ((bx[c_idx] * 3 + c_lift) * 3 + c_third) * 4
        key += pt[c_idx, c_third] * 2 + pt[c_idx, c_lift]
        key *= ranks.size
        admitted = visited.admit(
            key + ranks.of(lo[c_idx, c_third]), key + ranks.of(hi[c_idx, c_third])
        )
        if not admitted.size:
            break
        kept_children, local = np.unique(c_idx[admitted], return_inverse=True)
        reached[bx[kept_children]] = True
        parent = first + src[kept_children]
        first = count
        st_lo.append(lo[kept_children])
        st_hi.append(hi[kept_children])
        st_pt.append(pt[kept_children])
        st_box.append(bx[kept_children])
        st_parent.append(parent)
        st_limb.append(lb[kept_children])
        count += kept_children.size
        f_state, f_lift = local, c_lift[admitted]
    full = arrays(with_point=False)
    return SearchResult(None, np.flatnonzero(reached), depth, *full)


def _expand(
    flo, fhi, fpt, fbox, f_state, f_lift, blo, bhi, box_walls, start_walls, n_walls, by_key,
    min_width,
):
    """Every compatible placement from the frontier half-states: the new states' intervals,
    point flags, boxes, source (local) states and placed limbs, or None if there are none."""
    fwalls = np.where(fbox[:, None] >= 0, box_walls[np.maximum(fbox, 0)], start_walls[None])
    pairs_src, pairs_box, pairs_limb = [], [], []
    for a in range(3):
        others = [x for x in range(3) if x != a]
        # Intervals on different walls never overlap: only cubes whose other two limbs are
        # on the same walls as the state's can be compatible.
        sources = np.unique(f_state[f_lift == a])
        src_key = fwalls[sources, others[0]] * n_walls + fwalls[sources, others[1]]
        for key in np.unique(src_key):
            targets = by_key[a].get(int(key))
            if targets is None:
                continue
            tlo, thi = blo[targets], bhi[targets]
            group = sources[src_key == key]
            for c0 in range(0, group.size, _CHUNK):
                src = group[c0 : c0 + _CHUNK]
                slo, shi, spt = flo[src], fhi[src], fpt[src]
                ok = _compatible(slo, shi, spt, tlo, thi, others[0], min_width)
                ok &= _compatible(slo, shi, spt, tlo, thi, others[1], min_width)
                si, ti = np.nonzero(ok)
                pairs_src.append(src[si])
                pairs_box.append(targets[ti])
                pairs_limb.append(np.full(si.size, a))
    src = np.concatenate(pairs_src) if pairs_src else np.empty(0, int)
    if not src.size:
        return None
    box, limb = np.concatenate(pairs_box), np.concatenate(pairs_limb)
    lo, hi, pt = flo[src], fhi[src], fpt[src]
    box_lo, box_hi = blo[box], bhi[box]
    lo = np.where(pt, lo, np.maximum(lo, box_lo))
    hi = np.where(pt, hi, np.minimum(hi, box_hi))
    rows = np.arange(src.size)
    lo[rows, limb], hi[rows, limb] = box_lo[rows, limb], box_hi[rows, limb]
    pt[rows, limb] = False
    return lo, hi, pt, box, src, limb


def _backtrack(lo, hi, pt, box, parent, limb, last: int, final_limb: int) -> BoxPath:
    chain = []
    i = last
    while i > 0:
        chain.append(i)
        i = parent[i]
    chain.reverse()
    idx = np.array(chain, dtype=int)
    limbs = np.concatenate([limb[idx], [final_limb]]) if idx.size else np.array([final_limb])
    return BoxPath(lo[idx], hi[idx], pt[idx], box[idx], limbs)
