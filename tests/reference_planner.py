"""Brute-force reference: fewest foothold exchanges over a grid of the exact feasible set.

No cubes, no boxes: states are grid postures (s1, s2, s3) that are gait-feasible (reachable, at
least two pairs in strict equilibrium), plus the start and the target. Moving limb a from X to X'
(differing only in coordinate a) is allowed when the other two limbs are in equilibrium at X (hence
at X'), X' is reachable and X' is the target or gait-feasible. Breadth-first search from the start.

Grid: on each wall, evenly spaced points at spacing <= ``spacing`` including both endpoints, nudged
inward by 1e-6 * length so each point lies on exactly one wall; on axis a also start[a], target[a]
on their walls (``start_walls`` / ``target_walls``, else the endpoint convention): a grid point is
an s on a wall, so a foot on a vertex is on one wall and moves to be on the other.

Efficiency: only wall triples whose walls are pairwise within 2R are visited; inside a triple the
2-D pair tables (equilibrium and distance <= 2R) are combined by broadcasting, and reach is
evaluated only on the survivors. The BFS is compressed along fibres: all states sharing the two
coordinates other than a form a line; once one state on it can lift limb a, every state on the line
is one exchange away, so each line is expanded once (O(states) total).

Geometry helpers come from ``plan_checker`` (the other oracle), never from the planner.
"""

from __future__ import annotations

import functools
import json
import math
import time
from dataclasses import dataclass

import numpy as np
from plan_checker import (  # tests/ is on sys.path (pytest's pythonpath)
    PAIR_EXCLUDING,
    WallGeometry,
    _pair_eq0,
    _pairs0,
    _points0,
    _reach0,
    _wall_of0,
    enclosing_radius,
    posture_walls,
    wall_geometry,
)

CHUNK = 4_000_000
"""Largest 3-D boolean block built at once inside one wall triple."""


@dataclass(frozen=True)
class ReferenceResult:
    """Outcome of the reference search.

    exchanges : fewest exchanges found, None if the target is unreachable on this grid;
    path : (exchanges + 1, 3) footholds from start to target (None if unreachable);
    walls : (exchanges + 1, 3) 1-based walls of the path's footholds;
    n_states : number of search states; seconds : wall-clock time of the search.
    """

    exchanges: int | None
    path: np.ndarray | None
    walls: np.ndarray | None
    n_states: int
    seconds: float


def _axis_grids(g: WallGeometry, start, target, spacing: float, w_start=None, w_target=None):
    """Per limb axis: grid values (m_a,) sorted by (value, wall) and their 0-based walls
    (m_a,). start[a] and target[a] are on their walls w_start[a], w_target[a] (default: the
    endpoint convention); on a vertex the same value may appear once per wall."""
    base, base_walls = [], []
    for i in range(g.n):
        length = float(g.lengths[i])
        if length <= 0:
            continue
        eps = 1e-6 * length
        m = max(2, math.ceil((length - 2 * eps) / spacing) + 1)
        base.append(np.linspace(g.offsets[i] + eps, g.offsets[i] + length - eps, m))
        base_walls.append(np.full(m, i))
    w_start = _wall_of0(g, start) if w_start is None else np.asarray(w_start)
    w_target = _wall_of0(g, target) if w_target is None else np.asarray(w_target)
    grids, gwalls = [], []
    for a in range(3):
        values = np.concatenate(base + [[start[a], target[a]]])
        walls = np.concatenate(base_walls + [[w_start[a], w_target[a]]]).astype(np.int64)
        order = np.lexsort((walls, values))
        values, walls = values[order], walls[order]
        fresh = np.ones(values.size, bool)
        fresh[1:] = (values[1:] != values[:-1]) | (walls[1:] != walls[:-1])
        grids.append(values[fresh])
        gwalls.append(walls[fresh])
    return grids, gwalls


def _segment_distance(p0, p1, q0, q1) -> float:
    """Euclidean distance between 2-D segments p0p1 and q0q1."""

    def point_seg(x, a, b):
        ab = b - a
        den = float(ab @ ab)
        t = 0.0 if den == 0 else min(1.0, max(0.0, float((x - a) @ ab) / den))
        return float(np.hypot(*(a + t * ab - x)))

    def orient(a, b, c):
        return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])

    o1, o2 = orient(p0, p1, q0), orient(p0, p1, q1)
    o3, o4 = orient(q0, q1, p0), orient(q0, q1, p1)
    if o1 * o2 < 0 and o3 * o4 < 0:
        return 0.0
    return min(
        point_seg(q0, p0, p1), point_seg(q1, p0, p1), point_seg(p0, q0, q1), point_seg(p1, q0, q1)
    )


def _triple_states(g, grids, gwalls, walls3):
    """Feasible grid postures of one wall triple: (N, 3) global indices and (N, 3) pair flags."""
    idx = [np.nonzero(gwalls[a] == walls3[a])[0] for a in range(3)]
    if any(ix.size == 0 for ix in idx):
        return None
    pts = [_points0(g, grids[a][idx[a]], walls3[a]) for a in range(3)]
    two_r = 2.0 * g.R * (1.0 + 1e-9)
    eq, near = {}, {}
    for a, b in ((0, 1), (0, 2), (1, 2)):
        pa, pb = pts[a][:, None, :], pts[b][None, :, :]
        eq[a, b] = _pairs_table(g, pa, pb, walls3[a], walls3[b])
        near[a, b] = np.hypot(*np.moveaxis(pb - pa, -1, 0)) <= two_r
    if sum(bool(t.any()) for t in eq.values()) < 2:
        return None
    n1, n2, n3 = (ix.size for ix in idx)
    rows = max(1, CHUNK // (n2 * n3))
    out_idx, out_flags = [], []
    for r0 in range(0, n1, rows):
        sl = slice(r0, r0 + rows)
        e12, e13, e23 = eq[0, 1][sl, :, None], eq[0, 2][sl, None, :], eq[1, 2][None, :, :]
        cand = ((e12 & (e13 | e23)) | (e13 & e23)) & near[0, 1][sl, :, None]
        cand &= near[0, 2][sl, None, :] & near[1, 2][None, :, :]
        i, j, k = np.nonzero(cand)
        if i.size == 0:
            continue
        i = i + r0
        p = np.stack([pts[0][i], pts[1][j], pts[2][k]], axis=1)
        ok = enclosing_radius(p) <= g.R * (1.0 + 1e-9)
        i, j, k = i[ok], j[ok], k[ok]
        out_idx.append(np.stack([idx[0][i], idx[1][j], idx[2][k]], axis=1))
        out_flags.append(np.stack([eq[0, 1][i, j], eq[0, 2][i, k], eq[1, 2][j, k]], axis=1))
    if not out_idx:
        return None
    return np.concatenate(out_idx), np.concatenate(out_flags)


def _pairs_table(g, pa, pb, wa: int, wb: int) -> np.ndarray:
    """Equilibrium table of points pa (n_a, 1, 2) x pb (1, n_b, 2) on walls wa, wb."""
    if wa == wb:
        return np.zeros((pa.shape[0], pb.shape[1]), dtype=bool)
    return _pair_eq0(g, pa, pb, wa, wb)


def _ranges(starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Concatenation of arange(starts[i], starts[i] + lengths[i]) for all i."""
    total = int(lengths.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    offsets = np.repeat(starts - np.concatenate([[0], np.cumsum(lengths)[:-1]]), lengths)
    return offsets + np.arange(total)


def _bfs(states: np.ndarray, flags: np.ndarray, sizes, s_id: int, t_id: int):
    """Fibre-compressed BFS; returns (dist (N,), parent (N,)), dist -1 where unreached."""
    n = states.shape[0]
    fibres = []
    for a in range(3):
        b, c = [x for x in range(3) if x != a]
        key = states[:, b].astype(np.int64) * sizes[c] + states[:, c]
        _, fid = np.unique(key, return_inverse=True)
        order = np.argsort(fid, kind="stable")
        counts = np.bincount(fid)
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        fibres.append((fid, order, counts, starts, np.zeros(counts.size, dtype=bool)))
    dist = np.full(n, -1, dtype=np.int64)
    parent = np.full(n, -1, dtype=np.int64)
    dist[s_id] = 0
    frontier = np.array([s_id])
    level = 0
    while frontier.size and dist[t_id] < 0:
        reached = []
        for a in range(3):
            fid, order, counts, starts, expanded = fibres[a]
            movers = frontier[flags[frontier, PAIR_EXCLUDING[a]]]
            f, first = np.unique(fid[movers], return_index=True)
            fresh = ~expanded[f]
            f, reps = f[fresh], movers[first[fresh]]
            if f.size == 0:
                continue
            expanded[f] = True
            members = order[_ranges(starts[f], counts[f])]
            rep_of = np.repeat(reps, counts[f])
            new = dist[members] < 0
            members, rep_of = members[new], rep_of[new]
            dist[members] = level + 1
            parent[members] = rep_of
            reached.append(members)
        frontier = np.concatenate(reached) if reached else np.zeros(0, dtype=np.int64)
        level += 1
    return dist, parent


def _search(request: dict, spacing: float) -> ReferenceResult:
    t0 = time.perf_counter()
    if not spacing > 0:
        raise ValueError(f"spacing must be positive, got {spacing!r}")
    g = wall_geometry(request)
    start = np.asarray(request["start"], dtype=float)
    target = np.asarray(request["target"], dtype=float)
    w_start = posture_walls(request, "start") - 1
    w_target = posture_walls(request, "target") - 1
    if np.array_equal(start, target) and np.array_equal(w_start, w_target):
        return ReferenceResult(
            0, start[None].copy(), w_start[None] + 1, 1, time.perf_counter() - t0
        )
    grids, gwalls = _axis_grids(g, start, target, spacing, w_start, w_target)
    sizes = [gr.size for gr in grids]

    near = np.zeros((g.n, g.n), dtype=bool)
    for i in range(g.n):
        for j in range(g.n):
            near[i, j] = (
                g.lengths[i] > 0
                and g.lengths[j] > 0
                and _segment_distance(g.starts[i], g.ends[i], g.starts[j], g.ends[j])
                <= 2.0 * g.R * (1.0 + 1e-9)
            )
    all_idx, all_flags = [], []
    for i, j, k in np.argwhere(near[:, :, None] & near[:, None, :] & near[None, :, :]):
        found = _triple_states(g, grids, gwalls, (int(i), int(j), int(k)))
        if found is not None:
            all_idx.append(found[0])
            all_flags.append(found[1])
    states = np.concatenate(all_idx) if all_idx else np.zeros((0, 3), dtype=np.int64)
    flags = np.concatenate(all_flags) if all_flags else np.zeros((0, 3), dtype=bool)
    keys = (states[:, 0] * sizes[1] + states[:, 1]) * sizes[2] + states[:, 2]

    def locate(posture, w0, require_reach: bool):
        nonlocal states, flags, keys
        ix = np.array(
            [np.flatnonzero((grids[a] == posture[a]) & (gwalls[a] == w0[a]))[0] for a in range(3)]
        )
        key = (ix[0] * sizes[1] + ix[1]) * sizes[2] + ix[2]
        hit = np.nonzero(keys == key)[0]
        if hit.size:
            return int(hit[0])
        if require_reach and not _reach0(g, posture, w0):
            return None
        states = np.vstack([states, ix[None]])
        flags = np.vstack([flags, _pairs0(g, posture, w0)[None]])
        keys = np.append(keys, key)
        return states.shape[0] - 1

    s_id = locate(start, w_start, require_reach=False)
    t_id = locate(target, w_target, require_reach=True)
    if t_id is None:
        return ReferenceResult(None, None, None, states.shape[0], time.perf_counter() - t0)
    dist, parent = _bfs(states, flags, sizes, s_id, t_id)
    if dist[t_id] < 0:
        return ReferenceResult(None, None, None, states.shape[0], time.perf_counter() - t0)
    chain = [t_id]
    while chain[-1] != s_id:
        chain.append(int(parent[chain[-1]]))
    ids = states[chain[::-1]]
    path = np.stack([grids[a][ids[:, a]] for a in range(3)], axis=1)
    walls = np.stack([gwalls[a][ids[:, a]] for a in range(3)], axis=1) + 1
    return ReferenceResult(int(dist[t_id]), path, walls, states.shape[0], time.perf_counter() - t0)


@functools.lru_cache(maxsize=32)
def _search_cached(request_json: str, spacing: float) -> ReferenceResult:
    return _search(json.loads(request_json), spacing)


def reference_search(request: dict, spacing: float) -> ReferenceResult:
    """Full reference result (cached per request and spacing)."""
    return _search_cached(json.dumps(request, sort_keys=True), float(spacing))


def reference_exchanges(request: dict, spacing: float) -> int | None:
    """Fewest foothold exchanges on the grid of the exact feasible set; None if unreachable."""
    return reference_search(request, spacing).exchanges


def reference_plan(request: dict, spacing: float) -> list[list[float]] | None:
    """Footholds of one shortest grid gait, start first and target last (None if unreachable)."""
    path = reference_search(request, spacing).path
    return None if path is None else path.tolist()


def path_to_plan(request: dict, path, walls=None) -> dict:
    """A contract plan (point segments everywhere) for a list of footholds (K, 3).

    walls (K, 3): 1-based walls of the footholds (None: the endpoint convention).
    """
    g = wall_geometry(request)
    f = np.asarray(path, dtype=float)
    w0 = _wall_of0(g, f) if walls is None else np.asarray(walls, dtype=int) - 1
    pts = _points0(g, f, w0)
    steps = []
    for k in range(f.shape[0]):
        moved = None
        if k:
            diff = np.nonzero((f[k] != f[k - 1]) | (w0[k] != w0[k - 1]))[0]
            moved = int(diff[0]) + 1 if diff.size else None
        steps.append(
            {
                "footholds": f[k].tolist(),
                "points": pts[k].tolist(),
                "walls": (w0[k] + 1).tolist(),
                "moved_limb": moved,
                "segments": [[float(s), float(s)] for s in f[k]],
            }
        )
    return {"status": "found", "exchanges": len(steps) - 1, "steps": steps}


__all__ = [
    "ReferenceResult",
    "reference_search",
    "reference_exchanges",
    "reference_plan",
    "path_to_plan",
]
