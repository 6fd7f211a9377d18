"""Independent oracle for plan results: recomputes every contract property from the request JSON.

Nothing here imports the planner (``pcg``, ``schemas``, ``service``). Geometry follows
``docs/algorithm.md`` ("Conventions"): wall i covers s in [l_i, l_i + len_i],
x(s) = start_i + (s - l_i) t_i, n_i = t_i rotated +90 degrees (inward). Limbs and walls are
1-based in every public function and in the JSON; 0-based indices appear only in private
helpers (suffix ``0``).

Tolerances, all relative to the length scale h = min(R, D), the robot radius R capped at the
diagonal D of the walls' bounding box (a robot larger than the tunnel does not make the tunnel's
geometry coarser; any three points of the tunnel fit in a disc of radius D / 2):
- equilibrium is strict: mu d.n - |d.t| > 1e-9 h (slack only towards strictness);
- reach: enclosing radius <= R (1 + 1e-9);
- footholds vs start/target and points vs x(footholds): 1e-6 h;
- containment (footholds in segments, segments in walls) and "identical"/"point" segments: 1e-9 h.

A foothold is an s on a wall (docs/contract.md, "Footholds on a vertex"): the first step's walls
must be the start's (``start_walls``, or by default the wall whose interval holds s, the later
of two walls meeting at a vertex) and the last step's the target's, and a foot that keeps its s
but changes its wall has moved.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

EQ_SLACK = 1e-9
REACH_SLACK = 1e-9
MATCH_TOL = 1e-6
EXACT_TOL = 1e-9

PAIRS = ((0, 1), (0, 2), (1, 2))
"""0-based limb pairs, in the order (1,2), (1,3), (2,3) used by every pair array."""
PAIR_EXCLUDING = (2, 1, 0)
"""PAIR_EXCLUDING[a]: index in PAIRS of the pair that does not contain 0-based limb a."""


@dataclass(frozen=True)
class WallGeometry:
    """Stacked wall geometry, arrays indexed by 0-based wall.

    starts, ends, tangents, normals : (n, 2); lengths, offsets : (n,) (offsets = l_i);
    total : L; mu : friction; R : robot radius; scale : min(R, bounding-box diagonal), the
    length the tolerances are fractions of.
    """

    starts: np.ndarray
    ends: np.ndarray
    tangents: np.ndarray
    normals: np.ndarray
    lengths: np.ndarray
    offsets: np.ndarray
    total: float
    mu: float
    R: float
    scale: float

    @property
    def n(self) -> int:
        return int(self.lengths.shape[0])

    def interval(self, wall0: int) -> tuple[float, float]:
        """[l_i, l_i + len_i] of 0-based wall i."""
        return float(self.offsets[wall0]), float(self.offsets[wall0] + self.lengths[wall0])


def wall_geometry(request: dict | WallGeometry) -> WallGeometry:
    """Geometry of ``request["tunnel"]["walls"]`` plus mu and R (a WallGeometry passes through)."""
    if isinstance(request, WallGeometry):
        return request
    walls = request["tunnel"]["walls"]
    starts = np.array([w["start"] for w in walls], dtype=float).reshape(-1, 2)
    ends = np.array([w["end"] for w in walls], dtype=float).reshape(-1, 2)
    vec = ends - starts
    lengths = np.hypot(vec[:, 0], vec[:, 1])
    tangents = vec / np.where(lengths > 0, lengths, 1.0)[:, None]
    normals = np.stack([-tangents[:, 1], tangents[:, 0]], axis=1)
    offsets = np.concatenate([[0.0], np.cumsum(lengths)[:-1]])
    corners = np.concatenate([starts, ends])
    diagonal = float(np.hypot(*(corners.max(axis=0) - corners.min(axis=0))))
    return WallGeometry(
        starts,
        ends,
        tangents,
        normals,
        lengths,
        offsets,
        float(lengths.sum()),
        float(request["friction"]),
        float(request["robot_radius"]),
        min(float(request["robot_radius"]), diagonal),
    )


def _wall_of0(g: WallGeometry, s) -> np.ndarray:
    """0-based wall of each s (...,) by the convention: a shared endpoint goes to the later wall,
    s = L to the last wall; zero-length walls are never chosen; out-of-range s is clipped."""
    s = np.asarray(s, dtype=float)
    pos = np.nonzero(g.lengths > 0)[0]
    k = np.searchsorted(g.offsets[pos], s, side="right") - 1
    return pos[np.clip(k, 0, pos.size - 1)]


def wall_of(request, s) -> np.ndarray:
    """1-based wall of each s (...,) by the endpoint convention."""
    return _wall_of0(wall_geometry(request), s) + 1


def posture_walls(request: dict, name: str) -> np.ndarray:
    """1-based walls (3,) of the request's ``name`` posture ("start" or "target"): its
    ``start_walls`` / ``target_walls`` when given, else the endpoint convention, with an s
    within 1e-9 h of the start of a wall (but s = 0) on that wall: at a vertex shared by two
    walls, the later one."""
    named = request.get(f"{name}_walls")
    if named is not None:
        return np.asarray(named, dtype=int)
    g = wall_geometry(request)
    s = np.asarray(request[name], dtype=float)
    w0 = _wall_of0(g, s)
    following = np.minimum(w0 + 1, g.n - 1)
    at_its_start = (w0 + 1 < g.n) & (np.abs(g.offsets[following] - s) <= EXACT_TOL * g.scale)
    return np.where(at_its_start, following, w0) + 1


def _walls0(g: WallGeometry, s, walls) -> np.ndarray:
    return _wall_of0(g, s) if walls is None else np.asarray(walls, dtype=int) - 1


def _points0(g: WallGeometry, s, w0) -> np.ndarray:
    """x(s) on 0-based walls w0: s, w0 (...,) -> (..., 2)."""
    s = np.asarray(s, dtype=float)
    w0 = np.asarray(w0, dtype=int)
    return g.starts[w0] + (s - g.offsets[w0])[..., None] * g.tangents[w0]


def points_of(request, s, walls=None) -> np.ndarray:
    """Planar points of arc-length values s (...,) -> (..., 2).

    ``walls`` (...,) are 1-based wall numbers (as in a plan step); None applies the convention.
    """
    g = wall_geometry(request)
    return _points0(g, s, _walls0(g, s, walls))


def _pair_eq0(g: WallGeometry, pl, pm, wl, wm) -> np.ndarray:
    """Strict 2-limb equilibrium of points pl, pm (..., 2) on 0-based walls wl, wm (...,)."""
    d = np.asarray(pm, dtype=float) - np.asarray(pl, dtype=float)
    wl = np.asarray(wl, dtype=int)
    wm = np.asarray(wm, dtype=int)
    slack = EQ_SLACK * g.scale
    at_l = g.mu * np.sum(d * g.normals[wl], -1) - np.abs(np.sum(d * g.tangents[wl], -1)) > slack
    at_m = g.mu * np.sum(-d * g.normals[wm], -1) - np.abs(np.sum(-d * g.tangents[wm], -1)) > slack
    return at_l & at_m & (wl != wm)


def pair_in_equilibrium(request, s_l, s_m, wall_l=None, wall_m=None) -> np.ndarray:
    """Whether limbs at s_l and s_m (broadcastable (...,)) are in strict 2-limb equilibrium.

    wall_l, wall_m : 1-based walls (None: the endpoint convention). Same wall -> False.
    """
    g = wall_geometry(request)
    wl, wm = _walls0(g, s_l, wall_l), _walls0(g, s_m, wall_m)
    return _pair_eq0(g, _points0(g, s_l, wl), _points0(g, s_m, wm), wl, wm)


def enclosing_radius(points) -> np.ndarray:
    """Radius of the smallest circle enclosing three points: (..., 3, 2) -> (...).

    Right, obtuse or degenerate triangle: half the longest side; acute: the circumradius.
    """
    p = np.asarray(points, dtype=float)
    sides2 = np.stack(
        [np.sum((p[..., i, :] - p[..., j, :]) ** 2, -1) for i, j in ((1, 2), (0, 2), (0, 1))], -1
    )
    longest2 = sides2.max(-1)
    not_acute = longest2 >= sides2.sum(-1) - longest2
    e1, e2 = p[..., 1, :] - p[..., 0, :], p[..., 2, :] - p[..., 0, :]
    area2 = np.abs(e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        circum = np.sqrt(np.prod(sides2, -1)) / (2.0 * area2)
    return np.where(not_acute, 0.5 * np.sqrt(longest2), circum)


def _pairs0(g: WallGeometry, footholds, w0) -> np.ndarray:
    """Equilibrium of pairs (1,2), (1,3), (2,3): footholds, w0 (..., 3) -> (..., 3) bool."""
    p = _points0(g, footholds, w0)
    w0 = np.asarray(w0, dtype=int)
    return np.stack(
        [_pair_eq0(g, p[..., a, :], p[..., b, :], w0[..., a], w0[..., b]) for a, b in PAIRS], -1
    )


def _reach0(g: WallGeometry, footholds, w0) -> np.ndarray:
    return enclosing_radius(_points0(g, footholds, w0)) <= g.R * (1.0 + REACH_SLACK)


def posture_pairs(request, footholds, walls=None) -> np.ndarray:
    """Equilibrium of pairs (1,2), (1,3), (2,3) of postures footholds (..., 3) -> (..., 3) bool.

    ``walls`` (..., 3): 1-based walls of the limbs (None: the endpoint convention).
    """
    g = wall_geometry(request)
    return _pairs0(g, footholds, _walls0(g, footholds, walls))


def is_reachable(request, footholds, walls=None) -> np.ndarray:
    """Whether the three footholds (..., 3) fit in a disc of radius R -> (...) bool."""
    g = wall_geometry(request)
    return _reach0(g, footholds, _walls0(g, footholds, walls))


def is_gait_feasible(request, footholds, walls=None) -> np.ndarray:
    """Reachable and at least two pairs in equilibrium: footholds (..., 3) -> (...) bool."""
    g = wall_geometry(request)
    w0 = _walls0(g, footholds, walls)
    return _reach0(g, footholds, w0) & (_pairs0(g, footholds, w0).sum(-1) >= 2)


# ----------------------------------------------------------------------------- plan checking


def _finite_array(value, shape) -> np.ndarray | None:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        return None
    return arr if arr.shape == shape and np.all(np.isfinite(arr)) else None


def _parse_steps(g: WallGeometry, steps) -> tuple[tuple | None, list[str]]:
    """Steps -> (F (K,3), P (K,3,2), W0 (K,3), M0 (K,) -1 for None, S (K,3,2)), violations."""
    if not isinstance(steps, list) or not steps:
        return None, ["a 'found' plan needs a non-empty 'steps' list"]
    v: list[str] = []
    F, P, W, M, S = [], [], [], [], []
    for k, st in enumerate(steps):
        if not isinstance(st, dict):
            v.append(f"step {k}: not an object")
            continue
        f = _finite_array(st.get("footholds"), (3,))
        p = _finite_array(st.get("points"), (3, 2))
        seg = _finite_array(st.get("segments"), (3, 2))
        walls, moved = st.get("walls"), st.get("moved_limb")
        for name, val in (("footholds", f), ("points", p), ("segments", seg)):
            if val is None:
                v.append(f"step {k}: '{name}' missing or malformed")
        good_walls = (
            isinstance(walls, list)
            and len(walls) == 3
            and all(type(w) is int and 1 <= w <= g.n for w in walls)
        )
        if not good_walls:
            v.append(f"step {k}: 'walls' must be three wall numbers in 1..{g.n}, got {walls!r}")
        if not (moved is None or (type(moved) is int and 1 <= moved <= 3)):
            v.append(f"step {k}: 'moved_limb' must be null or 1..3, got {moved!r}")
        if seg is not None and np.any(seg[:, 0] > seg[:, 1]):
            v.append(f"step {k}: a segment has lo > hi: {seg.tolist()}")
        F.append(f), P.append(p), S.append(seg)
        W.append(np.array(walls) - 1 if good_walls else None)
        M.append(-1 if moved is None or not isinstance(moved, int) else moved - 1)
    if v:
        return None, v
    return (np.array(F), np.array(P), np.array(W), np.array(M), np.array(S)), []


def _check_step_geometry(g, k, f, p, w0, seg) -> list[str]:
    """Points match x(footholds); footholds in segments; segments inside their walls."""
    v = []
    tol, exact = MATCH_TOL * g.scale, EXACT_TOL * g.scale
    err = np.abs(p - _points0(g, f, w0)).max()
    if err > tol:
        v.append(f"step {k}: 'points' differ from x(footholds) by {err:.3g}")
    for a in range(3):
        lo_w, hi_w = g.interval(int(w0[a]))
        lo, hi = seg[a]
        if not lo - exact <= f[a] <= hi + exact:
            v.append(f"step {k}: limb {a + 1} foothold {f[a]} outside its segment [{lo}, {hi}]")
        if lo < lo_w - exact or hi > hi_w + exact:
            v.append(
                f"step {k}: limb {a + 1} segment [{lo}, {hi}] leaves wall {w0[a] + 1} "
                f"[{lo_w}, {hi_w}]"
            )
    return v


def _box_corners(seg: np.ndarray) -> np.ndarray:
    """Distinct corners of the box of three segments (3, 2) -> (C, 3), C <= 8."""
    axes = [sorted({float(lo), float(hi)}) for lo, hi in seg]
    return np.array(list(itertools.product(*axes)))


def _check_box(g, k, w0, seg, needed: list[tuple[int, str]]) -> list[str]:
    """Every corner of step k's box: reachable, the needed pairs, at least two pairs overall.

    needed : (pair index, reason) pairs that must hold over the whole box.
    """
    v = []
    corners = _box_corners(seg)
    wc = np.broadcast_to(w0, corners.shape)
    pairs = _pairs0(g, corners, wc)
    radius = enclosing_radius(_points0(g, corners, wc))
    for c, corner in enumerate(corners):
        where = f"step {k}: box corner {corner.tolist()}"
        if radius[c] > g.R * (1.0 + REACH_SLACK):
            v.append(f"{where} out of reach (enclosing radius {radius[c]:.6g} > R = {g.R})")
        for idx, reason in needed:
            if not pairs[c, idx]:
                a, b = PAIRS[idx]
                v.append(f"{where}: pair ({a + 1},{b + 1}) not in equilibrium ({reason})")
        if pairs[c].sum() < 2:
            v.append(f"{where} has fewer than two equilibrium pairs")
    return v


def check_plan(request: dict, plan: dict, min_segment: float = 0.0) -> list[str]:
    """All contract violations of ``plan`` for ``request`` (empty list: the plan is valid).

    Steps are named by their 0-based index in ``plan["steps"]``. ``min_segment``: the smallest
    allowed segment width of a footpad in flight (moved, not yet at its final target foothold).
    """
    g = wall_geometry(request)
    if not isinstance(plan, dict):
        return ["plan is not a JSON object"]
    status, steps = plan.get("status"), plan.get("steps")
    if status in ("no_path", "undecided"):
        v = []
        if not (isinstance(steps, list) and not steps):
            v.append(f"a {status!r} plan must have an empty 'steps' list")
        if not isinstance(plan.get("diagnosis"), dict):
            v.append(f"a {status!r} plan must carry a 'diagnosis' object")
        # A "no" is only ever said with a proof; otherwise the plan must say why it is undecided.
        evidence = "proof" if status == "no_path" else "undecided"
        if not isinstance(plan.get(evidence), dict):
            v.append(f"a {status!r} plan must carry a {evidence!r} object")
        return v
    if status != "found":
        return [f"status must be 'found', 'no_path' or 'undecided', got {status!r}"]
    certificate = plan.get("certificate")
    if isinstance(certificate, dict) and isinstance(steps, list):
        bound = certificate.get("lower_bound")
        if not isinstance(bound, int) or bound > len(steps) - 1:
            v0 = f"certificate lower_bound {bound!r} exceeds the gait's {len(steps) - 1} exchanges"
            return [v0]
    parsed, v = _parse_steps(g, steps)
    if parsed is None:
        return v
    F, P, W, M, S = parsed
    K = len(F)
    tol, exact = MATCH_TOL * g.scale, EXACT_TOL * g.scale
    start = np.asarray(request["start"], dtype=float)
    target = np.asarray(request["target"], dtype=float)

    if plan.get("exchanges") != K - 1:
        v.append(f"'exchanges' is {plan.get('exchanges')!r}, expected len(steps) - 1 = {K - 1}")
    if np.abs(F[0] - start).max() > tol:
        v.append(f"step 0 footholds {F[0].tolist()} != request start {start.tolist()}")
    if np.abs(F[-1] - target).max() > tol:
        v.append(f"last step footholds {F[-1].tolist()} != request target {target.tolist()}")
    if M[0] != -1:
        v.append(f"step 0: moved_limb must be null, got {M[0] + 1}")
    # A foothold is an s on a wall: at a vertex shared by two walls, the same s on the other
    # wall is another foothold (braced by another friction cone).
    for k, name in ((0, "start"), (K - 1, "target")):
        expected = posture_walls(request, name) - 1
        for a in np.flatnonzero(W[k] != expected).tolist():
            v.append(
                f"step {k}: limb {a + 1} is on wall {W[k, a] + 1}, but its {name} foothold is "
                f"on wall {expected[a] + 1}"
            )

    for k in range(K):
        v += _check_step_geometry(g, k, F[k], P[k], W[k], S[k])
        if not _reach0(g, F[k], W[k]):
            v.append(f"step {k}: footholds out of reach")
        if _pairs0(g, F[k], W[k]).sum() < 2:
            v.append(f"step {k}: footholds have fewer than two equilibrium pairs")

    moved = M.copy()  # the limb that really moved (declared one when that is ambiguous)
    for k in range(1, K):
        changed = [
            a for a in range(3) if abs(F[k, a] - F[k - 1, a]) > tol or W[k, a] != W[k - 1, a]
        ]
        if len(changed) != 1:
            v.append(
                f"step {k}: exactly one foothold must change, limbs "
                f"{[a + 1 for a in changed]} changed"
            )
        if M[k] == -1:
            v.append(f"step {k}: moved_limb is null")
        elif len(changed) == 1 and changed[0] != M[k]:
            v.append(f"step {k}: moved_limb is {M[k] + 1} but limb {changed[0] + 1} moved")
        if len(changed) == 1:
            moved[k] = changed[0]
        if moved[k] == -1:
            continue
        a = int(moved[k])
        pair = PAIR_EXCLUDING[a]
        for kk in (k - 1, k):
            if not _pairs0(g, F[kk], W[kk])[pair]:
                b, c = PAIRS[pair]
                v.append(
                    f"step {k}: lifting limb {a + 1} leaves limbs {b + 1},{c + 1} "
                    f"unbraced at step {kk}'s footholds"
                )
        for b in range(3):
            if b != a and (np.abs(S[k, b] - S[k - 1, b]).max() > exact or W[k, b] != W[k - 1, b]):
                v.append(
                    f"step {k}: limb {b + 1} did not move but its segment/wall changed "
                    f"({S[k - 1, b].tolist()} on {W[k - 1, b] + 1} -> "
                    f"{S[k, b].tolist()} on {W[k, b] + 1})"
                )

    v += _check_segments_kind(g, F, moved, S, min_segment)
    for k in range(K):
        needed = []
        if k >= 1 and moved[k] >= 0:
            needed.append((PAIR_EXCLUDING[moved[k]], f"limb {moved[k] + 1} is placed at step {k}"))
        if k + 1 < K and moved[k + 1] >= 0:
            needed.append(
                (PAIR_EXCLUDING[moved[k + 1]], f"limb {moved[k + 1] + 1} is lifted after step {k}")
            )
        v += _check_box(g, k, W[k], S[k], needed)
    return v


def _check_segments_kind(g, F, M, S, min_segment: float) -> list[str]:
    """Point segments for limbs not yet moved or past their final move; min width otherwise."""
    v = []
    K = len(F)
    exact = EXACT_TOL * g.scale
    for a in range(3):
        moves = [k for k in range(1, K) if M[k] == a]
        first = moves[0] if moves else K
        last = moves[-1] if moves else K
        for k in range(K):
            lo, hi = S[k, a]
            if k < first or k >= last:
                kind = "still at its start foothold" if k < first else "at its target foothold"
                if hi - lo > exact or abs(lo - F[k, a]) > exact:
                    v.append(
                        f"step {k}: limb {a + 1} is {kind} but its segment [{lo}, {hi}] "
                        f"is not the point [{F[k, a]}, {F[k, a]}]"
                    )
            elif hi - lo < min_segment:
                v.append(
                    f"step {k}: limb {a + 1} segment width {hi - lo:.6g} < "
                    f"min_segment {min_segment}"
                )
    return v


def assert_valid_plan(request: dict, plan: dict, min_segment: float = 0.0) -> None:
    """Raise AssertionError listing every violation of ``check_plan``."""
    violations = check_plan(request, plan, min_segment)
    if violations:
        shown = violations[:40]
        more = f"\n  ... and {len(violations) - 40} more" if len(violations) > 40 else ""
        listing = "\n  ".join(shown)
        raise AssertionError(f"{len(violations)} plan violation(s):\n  {listing}{more}")


__all__ = [
    "WallGeometry",
    "wall_geometry",
    "wall_of",
    "posture_walls",
    "points_of",
    "pair_in_equilibrium",
    "enclosing_radius",
    "posture_pairs",
    "is_reachable",
    "is_gait_feasible",
    "check_plan",
    "assert_valid_plan",
    "PAIRS",
    "PAIR_EXCLUDING",
]
