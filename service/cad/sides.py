"""The tunnel's walls from the pieces of a drawing, however they were drawn.

The pieces' segments are joined where their ends meet, in any order and direction, by ezdxf's
edge miner, into the tunnel's two sides (or one side: a dead end, or one closed outline).
Where three ends meet, or the pieces make more than two chains, the drawing is refused with
the place. The direction comes from the geometry: the sides and the mouths between them bound
the free space, a polygon that is walked counter-clockwise, so the free space is on the LEFT
of every wall (the request's convention). The order too: standing in the lowest mouth (the
one whose midpoint has the least y, then the least x) and facing into the tunnel, side 1 is
the one on the right, walked away from that mouth, and s = 0 is where it starts; side 2 walks
back to that mouth. A closed outline starts at its lowest vertex (least y, then least x).
So the same tunnel drawn any way gives the same walls in the same order.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from service.cad.entities import Piece, Point
from service.cad.errors import CadError, xy

if TYPE_CHECKING:
    from ezdxf.edgeminer import Deposit, Edge

SNAP = 1e-9
"""Ends closer than this fraction of the drawing's extent meet (rounding in the DXF text)."""


@dataclass(frozen=True)
class Wall:
    """A wall as read: its ends (drawing units) and the entity it came from."""

    start: Point
    end: Point
    source: str


@dataclass
class _Side:
    points: list[Point]
    sources: list[str]
    """``sources[k]`` drew the segment from ``points[k]`` to ``points[k + 1]``."""

    def reversed(self) -> _Side:
        return _Side(self.points[::-1], self.sources[::-1])


def tunnel_walls(
    pieces: Sequence[Piece],
    layer: str,
    mouths: Sequence[Point] = (),
    tolerance: float = 0.0,
    unit: str = "",
) -> tuple[list[Wall], int]:
    """The walls in request order and the number of sides (1 or 2). ``mouths`` are points on
    the segments of a closed outline that are its mouths (within ``tolerance``, drawing
    units; ``unit`` names them): those segments are left out, opening the outline into
    its sides. Raises CadError."""
    from ezdxf import edgeminer
    from ezdxf.math import Vec3

    segments = [
        (a, b, piece.label)
        for piece in pieces
        for a, b in zip(piece.points, piece.points[1:], strict=False)
    ]
    gap = SNAP * max(_extent([p for a, b, _ in segments for p in (a, b)]), 1e-300)
    edges = [
        edgeminer.make_edge(Vec3(a[0], a[1], 0), Vec3(b[0], b[1], 0), payload=label)
        for a, b, label in segments
    ]
    deposit = edgeminer.Deposit(edges, gap_tol=gap)
    _refuse_junctions(deposit, edges, layer)
    chains = [_side(chain, gap) for chain in edgeminer.find_all_simple_chains(deposit)]
    closed = [side for side in chains if side.points[0] == side.points[-1]]
    if mouths and not (len(chains) == 1 and closed):
        raise CadError(
            f"mouths: the walls on layer {layer} are not one closed outline, so they have no "
            f"mouths to open (the gaps between the sides are the mouths)"
        )
    if len(chains) == 1 and closed and mouths:
        sides = _opened(closed[0], mouths, tolerance, unit)
    elif len(chains) == 1 and closed:
        sides = [_outline(closed[0])]
    elif len(chains) == 1:
        sides = [chains[0] if _area(chains[0].points) > 0 else chains[0].reversed()]
    elif len(chains) == 2 and not closed:
        sides = _two_sides(chains[0], chains[1])
    else:
        raise CadError(_too_many(chains, closed, layer))
    walls = [
        Wall(a, b, source)
        for side in sides
        for a, b, source in zip(side.points, side.points[1:], side.sources, strict=False)
    ]
    return walls, len(sides)


def _extent(points: Sequence[Point]) -> float:
    xs, ys = zip(*points, strict=True)
    return float(max(max(xs) - min(xs), max(ys) - min(ys)))


def _refuse_junctions(deposit: Deposit, edges: Sequence[Edge], layer: str) -> None:
    for edge in edges:
        for end in (edge.start, edge.end):
            linked = deposit.edges_linked_to(end)
            if len(linked) > 2:
                names = ", ".join(sorted({str(e.payload) for e in linked}))
                raise CadError(
                    f"layer {layer}: {len(linked)} wall ends meet at {xy(end)} ({names}), but a "
                    f"tunnel's side does not branch: remove the extra piece (or a copy drawn "
                    f"twice)"
                )


def _side(chain: Sequence[Edge], gap: float) -> _Side:
    """A chain of the edge miner (edges in order, each possibly reversed) as points; where two
    ends meet within the gap, at their midpoint (the same whichever was drawn first)."""
    first = chain[0]
    points: list[Point] = [(first.start.x, first.start.y)]
    for edge in chain:
        start, end = edge.start, edge.end
        last = points[-1]
        if (start.x, start.y) != last:
            points[-1] = ((last[0] + start.x) / 2, (last[1] + start.y) / 2)
        points.append((end.x, end.y))
    if len(chain) > 1 and math.dist(points[0], points[-1]) <= gap:
        if points[0] != points[-1]:
            joint = ((points[0][0] + points[-1][0]) / 2, (points[0][1] + points[-1][1]) / 2)
            points[0] = points[-1] = joint
    return _Side(points, [str(edge.payload) for edge in chain])


def _area(points: Sequence[Point]) -> float:
    """Twice the signed area of the polygon through the points (closed by its last edge)."""
    return sum(
        a[0] * b[1] - b[0] * a[1] for a, b in zip(points, [*points[1:], points[0]], strict=True)
    )


def _outline(side: _Side) -> _Side:
    """A closed outline counter-clockwise from its lowest vertex."""
    if _area(side.points) < 0:
        side = side.reversed()
    ring, sources = side.points[:-1], side.sources
    k = min(range(len(ring)), key=lambda i: (ring[i][1], ring[i][0]))
    ring, sources = ring[k:] + ring[:k], sources[k:] + sources[:k]
    return _Side([*ring, ring[0]], sources)


def _opened(outline: _Side, mouths: Sequence[Point], tolerance: float, unit: str) -> list[_Side]:
    """A closed outline without the segments nearest the mouth points: its sides."""
    from service.cad.postures import distance_to_segment

    if len(mouths) > 2:
        raise CadError(f"mouths: a tunnel has at most two mouths, got {len(mouths)} points")
    ring = outline.points
    cut: list[int] = []
    for k, point in enumerate(mouths):
        gaps = [distance_to_segment(point, a, b) for a, b in zip(ring, ring[1:], strict=False)]
        nearest = min(range(len(gaps)), key=lambda i: (gaps[i], i))
        if gaps[nearest] > tolerance:
            raise CadError(
                f"mouths[{k}]: the point {xy(point)} is {gaps[nearest]:.6g}{unit} from the "
                f"closed outline ({outline.sources[nearest]}), more than the snap tolerance "
                f"{tolerance:.6g}{unit}"
            )
        if nearest in cut:
            raise CadError(
                f"mouths: both points are on the same segment of the outline "
                f"({outline.sources[nearest]} from {xy(ring[nearest])} to "
                f"{xy(ring[nearest + 1])})"
            )
        cut.append(nearest)
    n = len(outline.sources)
    first = sorted(cut)[0]
    # Walk the ring from just after the first mouth; each mouth ends a side.
    order = [(first + 1 + k) % n for k in range(n)]
    sides: list[_Side] = []
    for i in order:
        if i in cut:
            continue
        if not sides or (i - 1) % n in cut:
            sides.append(_Side([ring[i]], []))
        sides[-1].points.append(ring[i + 1])
        sides[-1].sources.append(outline.sources[i])
    if len(sides) == 1:  # one mouth, or two side by side: a dead end
        return [sides[0] if _area(sides[0].points) > 0 else sides[0].reversed()]
    return _two_sides(sides[0], sides[1])


def _two_sides(a: _Side, b: _Side) -> list[_Side]:
    """The two sides paired so that the mouths between them do not cross (else with the
    larger area), counter-clockwise, the one leaving the lowest mouth first."""

    def crossing(b: _Side) -> bool:
        return _cross(a.points[-1], b.points[0], b.points[-1], a.points[0])

    candidates = [b, b.reversed()]
    candidates.sort(key=lambda c: (crossing(c), -abs(_area(a.points + c.points))))
    b = candidates[0]
    if _area(a.points + b.points) < 0:
        a, b = a.reversed(), b.reversed()
    # Mouths: a's end to b's start (then b), b's end to a's start (then a).
    into_b = _midpoint(a.points[-1], b.points[0])
    into_a = _midpoint(b.points[-1], a.points[0])
    return [b, a] if (into_b[1], into_b[0]) < (into_a[1], into_a[0]) else [a, b]


def _midpoint(p: Point, q: Point) -> Point:
    return ((p[0] + q[0]) / 2, (p[1] + q[1]) / 2)


def _cross(p1: Point, p2: Point, q1: Point, q2: Point) -> bool:
    """True when the segments p1-p2 and q1-q2 intersect (touching counts)."""

    def turn(a: Point, b: Point, c: Point) -> float:
        return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])

    d1, d2 = turn(q1, q2, p1), turn(q1, q2, p2)
    d3, d4 = turn(p1, p2, q1), turn(p1, p2, q2)
    return d1 * d2 <= 0 and d3 * d4 <= 0 and max(abs(d1), abs(d2), abs(d3), abs(d4)) > 0


def _too_many(chains: Sequence[_Side], closed: Sequence[_Side], layer: str) -> str:
    head = (
        f"layer {layer} holds {len(chains)} separate pieces, but a tunnel is drawn as its two "
        f"sides (or one closed outline)"
    )
    ends = [
        (side.points[k], side.sources[k if k == 0 else -1], i)
        for i, side in enumerate(chains)
        if side not in closed
        for k in (0, -1)
    ]
    pairs = [(p, q) for p in ends for q in ends if p[2] < q[2]]
    if not pairs:
        outline = closed[0]
        return f"{head}: {outline.sources[0]} closes on itself at {xy(outline.points[0])}"
    (p, p_source, _), (q, q_source, _) = min(pairs, key=lambda pq: math.dist(pq[0][0], pq[1][0]))
    return (
        f"{head}; the closest ends of two of them: {p_source} at {xy(p)} and {q_source} at "
        f"{xy(q)}, a gap of {math.dist(p, q):.6g}: make them meet, or move a piece that is "
        f"not a wall to another layer"
    )
