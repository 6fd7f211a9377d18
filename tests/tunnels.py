"""Canonical tiny tunnels shared by the tests, as contract request dicts (JSON-ready).

Straight tunnel (80 wide): wall 1 runs (-40, 300) -> (-40, 0), so s in [0, 300] is the point
(-40, 300 - s) with inward normal +x; wall 2 runs (40, 0) -> (40, 300), s in [300, 600] is
(40, s - 300) with inward normal -x. For a limb on each wall both friction conditions read
|dy| < mu * 80 = 40 (mu = 0.5).

Everything here is plain data built from the contract's JSON (and the packaged generators for
the corridors); nothing runs the planner.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np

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
