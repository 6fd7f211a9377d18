"""The search this project replaced, kept for the benchmark's before/after comparison (4g).

States are whole 3-D boxes; every reachable limb is lifted from every state (also the one just
placed), and a new state is dropped only when an earlier or larger state of the same cube and
point pattern contains it in all three intervals, checked group by group. It returns the same
exchange counts as pcg.search.search_boxes, about ten times slower on winding60.
"""

from __future__ import annotations

import numpy as np

from pcg.search import _backtrack, _fits, index_cubes

_CHUNK = 512


def _compatible(lo, hi, point, blo, bhi, axis, min_width):
    """(F, N) bool: along ``axis``, state intervals (F,) vs box intervals (N,) compatible."""
    return _fits(
        lo[:, None, axis],
        hi[:, None, axis],
        point[:, None, axis],
        blo[None, :, axis],
        bhi[None, :, axis],
        min_width,
    )


def naive_search(
    boxes,
    start,
    target,
    start_liftable,
    target_liftable,
    min_width,
    box_walls,
    start_walls,
    max_states=2_000_000,
    tol=1e-9,
):
    """(exchanges or None, states kept)."""
    blo, bhi, lift = boxes.lower, boxes.upper, boxes.liftable
    index = index_cubes(boxes, box_walls, start_walls, min_width)
    by_key, n_walls = index.by_key, index.n_walls
    st = {"lo": [start[None].copy()], "hi": [start[None].copy()], "pt": [np.ones((1, 3), bool)]}
    st.update(box=[np.array([-1])], parent=[np.array([-1])], limb=[np.array([-1])])
    visited: dict = {}
    frontier, count, depth = np.array([0]), 1, 0
    t_tol = tol * (1 + np.abs(target))
    while frontier.size and count < max_states:
        flo, fhi, fpt, fbox = st["lo"][-1], st["hi"][-1], st["pt"][-1], st["box"][-1]
        flift = np.where(fbox[:, None] >= 0, lift[np.maximum(fbox, 0)], start_liftable[None])
        for a in range(3):
            if not target_liftable[a]:
                continue
            ok = flift[:, a].copy()
            if abs(start[a] - target[a]) <= t_tol[a]:
                ok &= ~fpt[:, a]
            for x in (x for x in range(3) if x != a):
                ok &= (flo[:, x] - t_tol[x] <= target[x]) & (target[x] <= fhi[:, x] + t_tol[x])
            hit = np.flatnonzero(ok)
            if hit.size:
                arrays = [
                    np.concatenate(st[k]) for k in ("lo", "hi", "pt", "box", "parent", "limb")
                ]
                path = _backtrack(*arrays, frontier[hit[0]], a)
                return len(path.limb), count
        depth += 1
        new = {k: [] for k in st}
        fwalls = np.where(fbox[:, None] >= 0, box_walls[np.maximum(fbox, 0)], start_walls[None])
        for a in range(3):
            others = [x for x in range(3) if x != a]
            src_key = fwalls[:, others[0]] * n_walls + fwalls[:, others[1]]
            sources = np.flatnonzero(flift[:, a])
            for key in np.unique(src_key[sources]):
                targets = by_key[a].get(int(key))
                if targets is None:
                    continue
                tlo, thi = blo[targets], bhi[targets]
                group = sources[src_key[sources] == key]
                for c0 in range(0, group.size, _CHUNK):
                    src = group[c0 : c0 + _CHUNK]
                    ok = _compatible(flo[src], fhi[src], fpt[src], tlo, thi, others[0], min_width)
                    ok &= _compatible(flo[src], fhi[src], fpt[src], tlo, thi, others[1], min_width)
                    si, ti = np.nonzero(ok)
                    if not si.size:
                        continue
                    lo, hi, pt = flo[src][si].copy(), fhi[src][si].copy(), fpt[src][si].copy()
                    box_lo, box_hi = tlo[ti], thi[ti]
                    lo = np.where(pt, lo, np.maximum(lo, box_lo))
                    hi = np.where(pt, hi, np.minimum(hi, box_hi))
                    lo[:, a], hi[:, a], pt[:, a] = box_lo[:, a], box_hi[:, a], False
                    for k, v in zip(
                        ("lo", "hi", "pt", "box", "parent", "limb"),
                        (lo, hi, pt, targets[ti], frontier[src][si], np.full(si.size, a)),
                        strict=True,
                    ):
                        new[k].append(v)
        if not new["lo"]:
            break
        batch = {k: np.concatenate(v) for k, v in new.items()}
        keep = _undominated(visited, batch["lo"], batch["hi"], batch["pt"], batch["box"], tol)
        if not keep.size:
            break
        first = count
        for k in st:
            st[k].append(batch[k][keep])
        count += keep.size
        frontier = np.arange(first, count)
    return None, count


def _containment(lo, hi, olo, ohi, tol) -> np.ndarray:
    """(n, m) bool: box i (lo, hi) lies inside box j (olo, ohi)."""
    return np.all(olo[None] <= lo[:, None] + tol, -1) & np.all(ohi[None] >= hi[:, None] - tol, -1)


def _undominated(visited: dict, lo, hi, pt, bx, tol) -> np.ndarray:
    """Indices of new states not contained in an earlier (or a larger new) state of the same box
    and point pattern; records the kept ones in ``visited`` (key -> (lo, hi) arrays)."""
    keys = bx.astype(np.int64) * 8 + pt @ np.array([1, 2, 4])
    order = np.lexsort((-(hi - lo).sum(axis=1), keys))
    sorted_keys = keys[order]
    uniq, first, counts = np.unique(sorted_keys, return_index=True, return_counts=True)
    seen = np.fromiter((int(k) in visited for k in uniq), bool, uniq.size)
    # Most keys are new and hold one state: keep those without any comparison.
    fast = (counts == 1) & ~seen
    kept = [order[first[fast]]]
    for k, idx in zip(uniq[fast].tolist(), order[first[fast]].tolist(), strict=True):
        visited[k] = (lo[idx : idx + 1], hi[idx : idx + 1])
    for g in np.flatnonzero(~fast):
        key = int(uniq[g])
        group = order[first[g] : first[g] + counts[g]]
        glo, ghi = lo[group], hi[group]
        alive = np.ones(group.size, bool)
        old = visited.get(key)
        if old is not None:
            for c0 in range(0, group.size, _CHUNK):
                sl = slice(c0, c0 + _CHUNK)
                alive[sl] &= ~_containment(glo[sl], ghi[sl], old[0], old[1], tol).any(axis=1)
        if group.size > 1:
            # Largest first: drop a state inside an earlier one of this batch.
            idx = np.flatnonzero(alive)
            inside = _containment(glo[idx], ghi[idx], glo[idx], ghi[idx], tol)
            alive[idx[np.tril(inside, k=-1).any(axis=1)]] = False
        chosen = np.flatnonzero(alive)
        if chosen.size:
            kept.append(group[chosen])
            new = (glo[chosen], ghi[chosen])
            visited[key] = (
                new
                if old is None
                else (np.concatenate([old[0], new[0]]), np.concatenate([old[1], new[1]]))
            )
    return np.sort(np.concatenate(kept))
