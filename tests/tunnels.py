"""Canonical tiny tunnels shared by the tests, as contract request dicts (JSON-ready).

Straight tunnel (80 wide): wall 1 runs (-40, 300) -> (-40, 0), so s in [0, 300] is the point
(-40, 300 - s) with inward normal +x; wall 2 runs (40, 0) -> (40, 300), s in [300, 600] is
(40, s - 300) with inward normal -x. For a limb on each wall both friction conditions read
|dy| < mu * 80 = 40 (mu = 0.5).

Everything here is plain data built from the contract's JSON (and the packaged generators for
the corridors; the postures with feet on wall vertices are chosen by the independent checker's
geometry); nothing runs the planner.
"""

from __future__ import annotations

import copy
import functools
import itertools
import json
from pathlib import Path

import numpy as np
from plan_checker import is_gait_feasible, wall_of

from pcg.examples.generate import corridor_walls, find_posture

MU, R = 0.5, 60.0
EXAMPLES_DIR = Path(__file__).resolve().parents[1] / "pcg" / "examples"
EXAMPLE_NAMES = ("straight", "paper", "bend")

STRAIGHT_WALLS = [{"start": [-40, 300], "end": [-40, 0]}, {"start": [40, 0], "end": [40, 300]}]

# Two straight corridors side by side, 200 apart (x = 40 to x = 240): no limb spans the gap.
GAP_WALLS = STRAIGHT_WALLS + [
    {"start": [240, 300], "end": [240, 0]},
    {"start": [320, 0], "end": [320, 300]},
]


def request(
    walls, start, target, cubes_per_cell="auto", mu: float = MU, radius: float = R, **extra
) -> dict:
    """A contract plan request; ``extra`` adds fields such as ``arrangement``."""
    return {
        "tunnel": {"walls": copy.deepcopy(walls)},
        "friction": mu,
        "robot_radius": radius,
        "start": [float(x) for x in start],
        "target": [float(x) for x in target],
        "cubes_per_cell": cubes_per_cell,
        **extra,
    }


def with_mode(req: dict, cubes_per_cell, **extra) -> dict:
    """A copy of ``req`` with another ``cubes_per_cell`` (and extra fields)."""
    return {**copy.deepcopy(req), "cubes_per_cell": cubes_per_cell, **extra}


def example(name: str) -> dict:
    """The packaged example ``pcg/examples/<name>.json``."""
    return json.loads((EXAMPLES_DIR / f"{name}.json").read_text(encoding="utf-8"))


STRAIGHT = request(STRAIGHT_WALLS, [280, 310, 330], [30, 560, 580])
"""The straight example: limb 1 at (-40, 20), limbs 2, 3 at (40, 10), (40, 30); 250 cm up."""


def straight_request(length: float, **extra) -> dict:
    """Two parallel walls 80 apart and ``length`` long; climb from the bottom to the top."""
    L = float(length)
    return {
        "tunnel": {
            "walls": [{"start": [-40, L], "end": [-40, 0]}, {"start": [40, 0], "end": [40, L]}]
        },
        "friction": 0.5,
        "robot_radius": 60.0,
        "start": [L - 20, L + 10, L + 30],
        "target": [30, 2 * L - 40, 2 * L - 20],
        **extra,
    }


GAP = request(GAP_WALLS, [280, 310, 330], [880, 910, 930])
"""Start in the left corridor, target in the right one: no gait exists."""


def corridor(
    centre, widths, mu: float = MU, radius: float = R, spread: float = 20.0, cubes_per_cell="auto"
) -> dict | None:
    """A generated corridor along ``centre`` (k + 1, 2) with ``widths`` (k + 1,), or None when no
    start or target posture is found.

    The corridor has k right walls (1..k, first to last vertex) and k left walls (k+1..2k, back).
    Start: limb 1 on the last left wall, limbs 2, 3 on the first right wall, as far back as
    possible; target: limb 1 on the first left wall, limbs 2, 3 on the last right wall, as far
    ahead as possible (the packaged examples are built the same way).
    """
    centre = np.asarray(centre, float)
    walls = corridor_walls(centre, np.asarray(widths, float))
    k = len(centre) - 1
    n = len(walls)
    back = centre[0] - centre[1]
    ahead = centre[-1] - centre[-2]
    start = find_posture(walls, mu, radius, (n - 1, 0, 0), back / np.linalg.norm(back), spread)
    target = find_posture(
        walls, mu, radius, (k, k - 1, k - 1), ahead / np.linalg.norm(ahead), spread
    )
    if start is None or target is None:
        return None
    return request(walls, start, target, cubes_per_cell, mu, radius)


def winding_centre(lengths, turns_deg) -> np.ndarray:
    """Centre line starting at the origin heading +y: segment k has length lengths[k], then the
    heading turns by turns_deg[k] degrees (counter-clockwise positive)."""
    heading = np.pi / 2
    points = [np.zeros(2)]
    for length, turn in zip(lengths, list(turns_deg) + [0.0] * len(lengths), strict=False):
        points.append(points[-1] + length * np.array([np.cos(heading), np.sin(heading)]))
        heading += np.deg2rad(turn)
    return np.array(points)


# Small generated corridors (2 walls each) whose full sub-cube arrangement stays small.
CONE_CENTRE, CONE_WIDTHS = [[0, 0], [0, 100]], [90, 70]
"""A closing cone, 100 long, 90 -> 70 wide (walls 1 right, 2 left)."""
NARROW_CENTRE, NARROW_WIDTHS = [[0, 0], [0, 120]], [76, 76]
"""A parallel corridor, 120 long and 76 wide."""

SMALL_BEND_CENTRE = winding_centre([110, 110], [30])
SMALL_BEND_WIDTHS = [76, 76, 76]
"""One 30-degree left turn, 76 wide (4 walls)."""


def cone_walls() -> list[dict]:
    return corridor_walls(np.array(CONE_CENTRE, float), np.array(CONE_WIDTHS, float))


def narrow_walls() -> list[dict]:
    return corridor_walls(np.array(NARROW_CENTRE, float), np.array(NARROW_WIDTHS, float))


# ------------------------------------------------------------ footholds on a vertex (issue 27)


def joined_vertices(walls: list[dict]) -> list[tuple[int, float, bool]]:
    """The vertices where wall i ends and wall i + 1 starts at the same point: (i, s, concave),
    0-based i, s = the end of wall i. ``concave``: the free space's angle there is below 180
    degrees (the walls turn left, as a room's inside corner), else the corner is convex."""
    out = []
    offset = 0.0
    for i in range(len(walls) - 1):
        a0, a1 = np.asarray(walls[i]["start"], float), np.asarray(walls[i]["end"], float)
        offset += float(np.hypot(*(a1 - a0)))
        b0, b1 = np.asarray(walls[i + 1]["start"], float), np.asarray(walls[i + 1]["end"], float)
        if np.array_equal(a1, b0):
            u, v = a1 - a0, b1 - b0
            out.append((i, offset, bool(u[0] * v[1] - u[1] * v[0] > 0)))
    return out


def vertex_corridor(
    seed: int, mu: float = MU, radius: float = R, small_bend: bool = False
) -> dict | None:
    """``_vertex_corridor`` (below), built once per seed: a fresh copy each call."""
    text = _vertex_corridor_json(seed, mu, radius, small_bend)
    return None if text is None else json.loads(text)


@functools.lru_cache(maxsize=32)
def _vertex_corridor_json(seed: int, mu: float, radius: float, small_bend: bool) -> str | None:
    req = _vertex_corridor(seed, mu, radius, small_bend)
    return None if req is None else json.dumps(req)


def _vertex_corridor(seed: int, mu: float, radius: float, small_bend: bool) -> dict | None:
    """A random corridor (1 or 2 turns of 20-40 degrees either way) whose start puts one limb
    and whose target puts two limbs exactly on joined wall vertices (the s where one wall ends
    and the next starts), or None when no such postures exist.

    Every posture is gait-feasible (by the independent checker) whichever of its two walls
    each vertex foot is taken on, so the request stays valid with ``start_walls`` /
    ``target_walls`` naming either. The request carries ``_vertex_limbs``: {"start": [[limb,
    wall_before, wall_after]...], "target": [...]}, 0-based limbs and 1-based walls (drop it
    before planning: ``without_vertex_info``). ``small_bend``: the corridor is SMALL_BEND's
    (4 walls, small enough for the full arrangement), only the postures are random."""
    rng = np.random.default_rng(seed)
    k = int(rng.integers(2, 4))
    lengths = rng.uniform(80, 130, size=k)
    turns = rng.uniform(20, 40, size=k - 1) * rng.choice([-1, 1], size=k - 1)
    widths = rng.uniform(66, 90, size=k + 1)
    centre = winding_centre(lengths, turns)
    if small_bend:
        k, centre, widths = 2, SMALL_BEND_CENTRE, np.asarray(SMALL_BEND_WIDTHS, float)
    walls = corridor_walls(centre, widths)
    req = request(walls, [0, 0, 0], [0, 0, 0], mu=mu, radius=radius)
    vertices = joined_vertices(walls)
    # The first turn's vertices for the start, the last turn's for the target: a right wall's
    # vertex i (i < k - 1) and the left wall's vertex across from it (k + (k - 2 - i)).
    right = [v for v in vertices if v[0] < k - 1]
    left = [v for v in vertices if v[0] >= k][::-1]
    grid = np.arange(0.5, sum(np.hypot(*np.subtract(w["end"], w["start"])) for w in walls), 2.0)
    info: dict[str, list[list[int]]] = {}
    for name, on in (
        ("start", [right[0]] if seed % 2 else [left[0]]),
        ("target", [right[-1], left[-1]]),
    ):
        limbs = [int(x) for x in rng.permutation(3)[: len(on)]]
        free = [x for x in range(3) if x not in limbs]
        cand = np.zeros((grid.size ** len(free), 3))
        mesh = np.meshgrid(*([grid] * len(free)), indexing="ij")
        for x, m in zip(free, mesh, strict=True):
            cand[:, x] = m.ravel()
        for limb, (_, s, _) in zip(limbs, on, strict=True):
            cand[:, limb] = s
        default = np.asarray(wall_of(req, cand))
        ok = np.ones(cand.shape[0], bool)
        for choice in itertools.product((False, True), repeat=len(on)):
            walls_1 = default.copy()
            for limb, (i, _, _), after in zip(limbs, on, choice, strict=True):
                walls_1[:, limb] = i + 2 if after else i + 1
            ok &= is_gait_feasible(req, cand, walls_1)
        if not ok.any():
            return None
        pick = cand[rng.choice(np.flatnonzero(ok))]
        req[name] = [float(x) for x in pick]
        info[name] = [[limb, i + 1, i + 2] for limb, (i, _, _) in zip(limbs, on, strict=True)]
    req["_vertex_limbs"] = info
    return req


def vertex_walls(req: dict, on_earlier: bool) -> dict[str, list[int]]:
    """``start_walls`` and ``target_walls`` of a ``vertex_corridor`` request: every limb on
    its default wall (the endpoint convention), the vertex feet on the earlier of their two
    walls if ``on_earlier`` (the other wall than the default), else on the later one."""
    out = {}
    for name, feet in req["_vertex_limbs"].items():
        walls = [int(w) for w in wall_of(req, np.asarray(req[name], float))]
        for limb, before, after in feet:
            walls[limb] = before if on_earlier else after
        out[f"{name}_walls"] = walls
    return out


def without_vertex_info(req: dict, **extra) -> dict:
    """A ``vertex_corridor`` request as the planner takes it (plus ``extra`` fields)."""
    return {k: v for k, v in req.items() if k != "_vertex_limbs"} | extra
