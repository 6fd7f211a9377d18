"""Postures given as drawing points: each foothold snapped to its nearest wall, as an s value.

s runs over the walls in request order (wall i covers [l_i, l_i + length_i]), in drawing
units here; the reader scales it to the request's unit with the walls.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from service.cad.entities import Point
from service.cad.errors import CadError, xy
from service.cad.sides import Wall


@dataclass(frozen=True)
class Snapped:
    """A foothold point on its wall: the point given, its wall (0-based), s and the distance."""

    point: Point
    wall: int
    s: float
    distance: float


def offsets(walls: Sequence[Wall]) -> list[float]:
    """Where each wall's s interval starts (l_i)."""
    starts, total = [], 0.0
    for wall in walls:
        starts.append(total)
        total += math.dist(wall.start, wall.end)
    return starts


def snap_posture(
    name: str, points: Sequence[Point], walls: Sequence[Wall], tolerance: float, unit: str
) -> list[Snapped]:
    """The three footholds of ``name`` (``start_points``) snapped to their nearest walls;
    CadError naming the point, its distance and nearest wall when it is farther than
    ``tolerance`` (drawing units, ``unit`` names them)."""
    starts = offsets(walls)
    snapped = []
    for limb, point in enumerate(points):
        candidates = [(_project(point, w), i) for i, w in enumerate(walls)]
        (t, distance), wall = min(candidates, key=lambda c: (c[0][1], c[1]))
        if distance > tolerance:
            raise CadError(
                f"{name}[{limb}]: the point {xy(point)} is {distance:.6g}{unit} from the nearest "
                f"wall (wall {wall + 1} = {walls[wall].source}), more than the snap tolerance "
                f"{tolerance:.6g}{unit} (--snap, or the sidecar's snap)"
            )
        length = math.dist(walls[wall].start, walls[wall].end)
        snapped.append(Snapped(point, wall, starts[wall] + t * length, distance))
    return snapped


def distance_to_segment(p: Point, a: Point, b: Point) -> float:
    """How far ``p`` is from the segment a-b."""
    return _project(p, Wall(a, b, ""))[1]


def _project(p: Point, wall: Wall) -> tuple[float, float]:
    """(t, distance): the foot of ``p`` on the wall as a fraction of it, and how far it is."""
    a, b = wall.start, wall.end
    dx, dy = b[0] - a[0], b[1] - a[1]
    t = ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / (dx * dx + dy * dy)
    t = min(1.0, max(0.0, t))
    return t, math.hypot(p[0] - a[0] - t * dx, p[1] - a[1] - t * dy)


def wall_of(s: float, starts: Sequence[float]) -> int:
    """The 0-based wall of s (a shared end point goes to the later wall, as in the planner)."""
    index = 0
    for i, start in enumerate(starts):
        if s >= start:
            index = i
    return index
