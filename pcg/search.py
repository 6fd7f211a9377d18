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

import dataclasses
from dataclasses import dataclass

import numpy as np

from .model import Boxes
from .runs import expand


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


@dataclass(frozen=True)
class _Batch:
    """The states of one search depth: their intervals (k, 3) as values (lo, hi) and as ranks
    (rlo, rhi), which intervals are still start footholds (pt), the cube each lies in (box;
    -1 for S), the global index of its parent state and the limb placed to enter it (k,)."""

    lo: np.ndarray
    hi: np.ndarray
    rlo: np.ndarray
    rhi: np.ndarray
    pt: np.ndarray
    box: np.ndarray
    parent: np.ndarray
    limb: np.ndarray

    @classmethod
    def joined(cls, batches: list[_Batch]) -> _Batch:
        """Every state of ``batches``, in order."""
        return cls(
            *(
                np.concatenate([getattr(b, f.name) for b in batches])
                for f in dataclasses.fields(cls)
            )
        )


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
    truncated: bool = False  # stopped at max_states with states left to expand

    @property
    def states(self) -> int:
        return int(self.box.shape[0])


def _fits(
    s_lo: np.ndarray | float,
    s_hi: np.ndarray | float,
    s_pt: np.ndarray | bool,
    b_lo: np.ndarray,
    b_hi: np.ndarray,
    min_width: float,
) -> np.ndarray:
    """Elementwise (broadcasting): state interval [s_lo, s_hi] compatible with box interval
    [b_lo, b_hi]: an overlap of at least ``min_width``, or the point s_lo inside when s_pt."""
    overlap = np.minimum(s_hi, b_hi) - np.maximum(s_lo, b_lo) >= min_width
    if not np.any(s_pt):  # the usual case away from the start
        return overlap
    inside = (b_lo <= s_lo + 1e-12) & (s_lo <= b_hi + 1e-12)
    return np.where(s_pt, inside, overlap)


@dataclass(frozen=True)
class CubeIndex:
    """The cubes limbs are placed into, looked up by walls: ``by_key[a][key]`` lists the cubes
    that let limb a be placed whose other two limbs are on the walls encoded by ``key``
    (wall of the lower limb * n_walls + wall of the higher).

    For a state in cube C entered by limb e, lifting limb a: its e-interval is all of C's, so
    which cubes it can be compatible with along e does not depend on the state.
    ``neighbours[offsets[k]:offsets[k + 1]]``, k = C * 9 + a * 3 + e, lists them: the cubes
    of C's wall group for a whose e-interval overlaps C's by at least ``min_width``."""

    lower: np.ndarray
    upper: np.ndarray
    walls: np.ndarray
    start_walls: np.ndarray
    n_walls: int
    by_key: list[dict[int, np.ndarray]]
    min_width: float
    neighbours: np.ndarray
    offsets: np.ndarray


def index_cubes(
    boxes: Boxes, box_walls: np.ndarray, start_walls: np.ndarray, min_width: float
) -> CubeIndex:
    n_walls = int(max(box_walls.max(initial=0), start_walls.max())) + 1
    by_key: list[dict[int, np.ndarray]] = []
    for a in range(3):
        others = [x for x in range(3) if x != a]
        members = np.flatnonzero(boxes.liftable[:, a])
        keys = box_walls[members, others[0]] * n_walls + box_walls[members, others[1]]
        order = np.argsort(keys, kind="stable")
        uniq, first = np.unique(keys[order], return_index=True)
        groups = np.split(members[order], first[1:]) if uniq.size else []
        by_key.append(dict(zip(uniq.tolist(), groups, strict=True)))
    # A cube's wall group for limb a holds the cube itself, so sources and targets are one set.
    combos, targets = [], []
    for a in range(3):
        for group in by_key[a].values():
            lo, hi = boxes.lower[group], boxes.upper[group]
            for e in (x for x in range(3) if x != a):
                src = group[boxes.liftable[group, e]]
                if not src.size:
                    continue
                ok = _fits(
                    boxes.lower[src, e][:, None],
                    boxes.upper[src, e][:, None],
                    False,
                    lo[None, :, e],
                    hi[None, :, e],
                    min_width,
                )
                si, ti = np.nonzero(ok)
                combos.append(src[si] * 9 + a * 3 + e)
                targets.append(group[ti])
    combo = np.concatenate(combos) if combos else np.empty(0, int)
    order = np.argsort(combo, kind="stable")
    neighbours = np.concatenate(targets)[order] if targets else np.empty(0, int)
    offsets = np.searchsorted(combo[order], np.arange(len(boxes) * 9 + 1))
    return CubeIndex(
        boxes.lower,
        boxes.upper,
        box_walls,
        start_walls,
        n_walls,
        by_key,
        min_width,
        neighbours,
        offsets,
    )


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

    def __init__(self) -> None:
        self.runs: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    @staticmethod
    def _sorted(
        q: np.ndarray, h: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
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
    target_walls: np.ndarray,
    max_states: int = 2_000_000,
    tol: float = 1e-9,
) -> SearchResult:
    """Breadth-first search from posture ``start`` to ``target`` through ``boxes``.

    start_liftable / target_liftable (3,) bool: which limbs may be lifted at S / placed into T.
    start_walls / target_walls (3,) int: the 0-based walls of S's and T's footholds; a limb
    left standing is on its state's wall, which must be T's (the same s on another wall, at a
    vertex, is another foothold).
    """
    n = len(boxes)
    blo, bhi, lift = boxes.lower, boxes.upper, boxes.liftable
    cubes = index_cubes(boxes, box_walls, start_walls, min_width)
    # Interval ends as integer ranks, carried beside the values: a cut-down interval's ends are
    # ends of the intervals it was cut from, and ranks keep their order.
    ranks = _Ranks(np.concatenate([blo.ravel(), bhi.ravel(), start]), tol)
    box_rlo, box_rhi = ranks.of(blo), ranks.of(bhi)
    visited = _IntervalIndex()
    # The states, one batch per depth; the frontier's states are all in the last batch.
    start_rank = ranks.of(start)[None]
    batches = [
        _Batch(
            start[None].copy(),
            start[None].copy(),
            start_rank,
            start_rank.copy(),
            np.ones((1, 3), bool),
            np.array([-1]),
            np.array([-1]),
            np.array([-1]),
        )
    ]
    first = 0  # global index of the last batch's first state
    f_lift = np.flatnonzero(start_liftable)  # frontier half-states: (local state, limb to lift)
    f_state = np.zeros_like(f_lift)
    count = 1
    depth = 0
    reached = np.zeros(n, bool)
    t_tol = tol * (1 + np.abs(target))
    same_foothold = (np.abs(start - target) <= t_tol) & (start_walls == target_walls)

    def result(
        depth: int, last: int | None = None, final_limb: int = -1, truncated: bool = False
    ) -> SearchResult:
        """Every state kept, and the path ending with state ``last`` if T was reached."""
        a = _Batch.joined(batches)
        path = None
        if last is not None:
            path = _backtrack(a.lo, a.hi, a.pt, a.box, a.parent, a.limb, last, final_limb)
        return SearchResult(
            path,
            np.flatnonzero(reached),
            depth,
            a.lo,
            a.hi,
            a.box,
            a.parent,
            a.limb,
            truncated,
        )

    while f_state.size and count < max_states:
        frontier = batches[-1]
        flo, fhi, fpt, fbox = frontier.lo, frontier.hi, frontier.pt, frontier.box
        frlo, frhi = frontier.rlo, frontier.rhi
        # Can T be entered from a frontier half-state? (Not by "moving" a limb that still stands
        # on a start foothold equal to its target: that is no exchange at all.)
        ok = target_liftable[f_lift] & ~(fpt[f_state, f_lift] & same_foothold[f_lift])
        # The walls the limbs stand on: S's in S, the cube's once one was placed into.
        walls = box_walls[fbox] if fbox[0] >= 0 else start_walls[None]
        for x in range(3):
            inside = (flo[f_state, x] - t_tol[x] <= target[x]) & (
                target[x] <= fhi[f_state, x] + t_tol[x]
            )
            inside &= walls[f_state, x] == target_walls[x]
            ok &= inside | (f_lift == x)
        hit = np.flatnonzero(ok)
        if hit.size:
            return result(depth + 1, first + int(f_state[hit[0]]), int(f_lift[hit[0]]))
        depth += 1
        if fbox[0] < 0:  # S: nothing placed yet
            pairs = _expand_start(start, f_lift, cubes)
        else:
            pairs = _expand_placed(flo, fhi, fpt, fbox, frontier.limb, f_state, f_lift, cubes)
        if pairs is None:
            break
        src, box, placed = pairs
        # A child's half-states lift one of the two limbs it did not just place, y, keeping the
        # other one's interval (cut down to the new cube unless it is a start foothold).
        size = src.size
        pair = np.concatenate([np.arange(size), np.arange(size)])
        lifted = np.concatenate([(placed + 1) % 3, (placed + 2) % 3])
        third = np.concatenate([(placed + 2) % 3, (placed + 1) % 3])
        liftable = lift[box[pair], lifted]
        pair, lifted, third = pair[liftable], lifted[liftable], third[liftable]
        s_of, b_of = src[pair], box[pair]
        third_pt = fpt[s_of, third]
        lo_rank = np.where(
            third_pt, frlo[s_of, third], np.maximum(frlo[s_of, third], box_rlo[b_of, third])
        )
        hi_rank = np.where(
            third_pt, frhi[s_of, third], np.minimum(frhi[s_of, third], box_rhi[b_of, third])
        )
        key = ((b_of * 3 + lifted) * 3 + third) * 4 + third_pt * 2 + fpt[s_of, lifted]
        key *= ranks.size
        admitted = visited.admit(key + lo_rank, key + hi_rank)
        if not admitted.size:
            break
        kept, local = np.unique(pair[admitted], return_inverse=True)
        batches.append(
            _children(
                frontier, src[kept], box[kept], placed[kept], first, blo, bhi, box_rlo, box_rhi
            )
        )
        reached[box[kept]] = True
        first = count
        count += kept.size
        f_state, f_lift = local, lifted[admitted]
    return result(depth, truncated=bool(f_state.size) and count >= max_states)


def _children(
    frontier: _Batch,
    src: np.ndarray,
    box: np.ndarray,
    placed: np.ndarray,
    first: int,
    blo: np.ndarray,
    bhi: np.ndarray,
    box_rlo: np.ndarray,
    box_rhi: np.ndarray,
) -> _Batch:
    """The new states of placing limb ``placed[i]`` of frontier state ``src[i]`` (local index;
    global ``first + src[i]``) into cube ``box[i]``: the placed limb gets the cube's interval
    (values ``blo``/``bhi`` and ranks ``box_rlo``/``box_rhi``, (n_cubes, 3)), the others are
    cut down to the cube's unless they are start footholds."""
    rows = np.arange(src.size)
    pt = frontier.pt[src]

    def interval(state: np.ndarray, cube: np.ndarray, cut: np.ufunc) -> np.ndarray:
        mine, theirs = state[src], cube[box]
        value = np.where(pt, mine, cut(mine, theirs))
        value[rows, placed] = theirs[rows, placed]
        return value

    lo = interval(frontier.lo, blo, np.maximum)
    hi = interval(frontier.hi, bhi, np.minimum)
    rlo = interval(frontier.rlo, box_rlo, np.maximum)
    rhi = interval(frontier.rhi, box_rhi, np.minimum)
    placed_pt = pt.copy()
    placed_pt[rows, placed] = False
    return _Batch(lo, hi, rlo, rhi, placed_pt, box, first + src, placed)


def _expand_start(
    start: np.ndarray, f_lift: np.ndarray, cubes: CubeIndex
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Every placement from S (one state, every limb on its start foothold) as (source local
    state, cube, placed limb) arrays, or None if there are none: limb a into a cube on the
    same walls for the other two limbs whose intervals hold their start footholds."""
    pairs_box, pairs_limb = [], []
    for a in f_lift.tolist():
        others = [x for x in range(3) if x != a]
        walls = cubes.start_walls[others]
        targets = cubes.by_key[a].get(int(walls[0] * cubes.n_walls + walls[1]))
        if targets is None:
            continue
        ok = np.ones(targets.size, bool)
        for x in others:
            ok &= _fits(
                start[x], start[x], True, cubes.lower[targets, x], cubes.upper[targets, x], 0
            )
        pairs_box.append(targets[ok])
        pairs_limb.append(np.full(int(ok.sum()), a))
    if not pairs_box or not sum(b.size for b in pairs_box):
        return None
    box = np.concatenate(pairs_box)
    return np.zeros(box.size, int), box, np.concatenate(pairs_limb)


def _expand_placed(
    flo: np.ndarray,
    fhi: np.ndarray,
    fpt: np.ndarray,
    fbox: np.ndarray,
    flimb: np.ndarray,
    f_state: np.ndarray,
    f_lift: np.ndarray,
    cubes: CubeIndex,
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """As _expand_start, for half-states of states entered by a placement (all but S): the cubes
    compatible along the entered limb come from the index, leaving one axis to test."""
    entered = flimb[f_state]
    combo = fbox[f_state] * 9 + f_lift * 3 + entered
    first, count = cubes.offsets[combo], cubes.offsets[combo + 1] - cubes.offsets[combo]
    total = int(count.sum())
    if not total:
        return None
    src = np.repeat(f_state, count)
    placed = np.repeat(f_lift, count)
    third = np.repeat(3 - f_lift - entered, count)
    box = expand(cubes.neighbours, first, count)
    ok = _fits(
        flo[src, third],
        fhi[src, third],
        fpt[src, third],
        cubes.lower[box, third],
        cubes.upper[box, third],
        cubes.min_width,
    )
    if not ok.any():
        return None
    return src[ok], box[ok], placed[ok]


def _backtrack(
    lo: np.ndarray,
    hi: np.ndarray,
    pt: np.ndarray,
    box: np.ndarray,
    parent: np.ndarray,
    limb: np.ndarray,
    last: int,
    final_limb: int,
) -> BoxPath:
    chain = []
    i = last
    while i > 0:
        chain.append(i)
        i = parent[i]
    chain.reverse()
    idx = np.array(chain, dtype=int)
    limbs = np.concatenate([limb[idx], [final_limb]]) if idx.size else np.array([final_limb])
    return BoxPath(lo[idx], hi[idx], pt[idx], box[idx], limbs)
