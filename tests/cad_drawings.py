"""A tunnel request drawn with ezdxf the ways CAD users draw it (for tests/test_cad_as_drawn.py
and the example drawing of docs/cad.md).

Every drawing holds the same tunnel as the request: LINEs in a shuffled order and direction,
one polyline per side (the sides in the other order, the second one drawn backwards), one
side inside a block (nested, rotated, its entities on layer 0), scaled to mm, or with one
wall replaced by a shallow arc through its ends. ``posture_points`` gives a posture as the
drawing points of its footholds (for a sidecar's ``start_points``).

    python tests/cad_drawings.py docs/cad-example.dxf   # the example drawing and its sidecar
"""

from __future__ import annotations

import json
import math
import random
import sys
from pathlib import Path

import ezdxf

Point = tuple[float, float]
FIELDS = ("friction", "robot_radius", "cubes_per_cell")


def sides_of(request: dict) -> list[list[Point]]:
    """The request's walls as chains of points, one per side."""
    chains: list[list[Point]] = []
    walls = request["tunnel"]["walls"]
    for k, wall in enumerate(walls):
        if k == 0 or wall["start"] != walls[k - 1]["end"]:
            chains.append([tuple(wall["start"])])
        chains[-1].append(tuple(wall["end"]))
    return chains


def posture_points(request: dict, name: str) -> list[list[float]]:
    """The drawing points of posture ``name``'s footholds (s walked along the walls)."""
    points = []
    for s in request[name]:
        for wall in request["tunnel"]["walls"]:
            (x0, y0), (x1, y1) = wall["start"], wall["end"]
            length = math.hypot(x1 - x0, y1 - y0)
            if s <= length:
                points.append([x0 + (x1 - x0) * s / length, y0 + (y1 - y0) * s / length])
                break
            s -= length
    return points


def new_drawing(insunits: int = 5) -> ezdxf.document.Drawing:
    doc = ezdxf.new()
    doc.header["$INSUNITS"] = insunits
    return doc


def draw_lines(request: dict, path: Path, seed: int = 24, layer: str = "WALLS") -> Path:
    """Each wall a LINE on ``layer``, in a shuffled order, about half drawn end to start."""
    doc = new_drawing()
    rng = random.Random(seed)
    segments = [(w["start"], w["end"]) for w in request["tunnel"]["walls"]]
    rng.shuffle(segments)
    for a, b in segments:
        if rng.random() < 0.5:
            a, b = b, a
        doc.modelspace().add_line(a, b, dxfattribs={"layer": layer})
    doc.saveas(path)
    return path


def draw_polylines(request: dict, path: Path) -> Path:
    """One LWPOLYLINE per side: the last side first, drawn backwards."""
    doc = new_drawing()
    first, *others = sides_of(request)
    for chain in [*others[::-1], first[::-1]]:
        doc.modelspace().add_lwpolyline(chain, dxfattribs={"layer": "WALLS"})
    doc.saveas(path)
    return path


def draw_block(request: dict, path: Path, angle: float = 30.0) -> Path:
    """The first side inside block SIDE, inserted on layer WALLS at its first point turned by
    ``angle`` degrees; its entities on layer 0; its last wall a nested block WALL of its own.
    The other side as LINEs on WALLS."""
    doc = new_drawing()
    first, *others = sides_of(request)
    origin = first[0]
    turn = math.radians(-angle)

    def local(p: Point) -> Point:  # block coordinates: undo the insert's move and turn
        x, y = p[0] - origin[0], p[1] - origin[1]
        return (x * math.cos(turn) - y * math.sin(turn), x * math.sin(turn) + y * math.cos(turn))

    side = doc.blocks.new("SIDE")
    for a, b in zip(first[:-2], first[1:-1], strict=True):
        side.add_line(local(a), local(b))  # layer 0: takes the INSERT's layer
    (ax, ay), (bx, by) = local(first[-2]), local(first[-1])
    doc.blocks.new("WALL").add_line((0, 0), (bx - ax, by - ay))
    side.add_blockref("WALL", local(first[-2]), dxfattribs={"layer": "0"})
    doc.modelspace().add_blockref("SIDE", origin, dxfattribs={"layer": "WALLS", "rotation": angle})
    for chain in others:
        for a, b in zip(chain, chain[1:], strict=False):
            doc.modelspace().add_line(a, b, dxfattribs={"layer": "WALLS"})
    doc.saveas(path)
    return path


def draw_scaled(request: dict, path: Path, factor: float = 10.0, insunits: int = 4) -> Path:
    """The sides as LWPOLYLINEs with every coordinate times ``factor`` (cm to mm: 10, 4)."""
    doc = new_drawing(insunits)
    for chain in sides_of(request):
        scaled = [(x * factor, y * factor) for x, y in chain]
        doc.modelspace().add_lwpolyline(scaled, dxfattribs={"layer": "WALLS"})
    doc.saveas(path)
    return path


def draw_with_arc(request: dict, path: Path, wall: int = 1, sagitta: float = 2.0) -> Path:
    """LINEs, but wall ``wall`` (0-based) an ARC through its ends that bulges ``sagitta``
    into the rock (to the wall's right). Returns the path; ``arc_of`` gives the circle."""
    doc = new_drawing()
    msp = doc.modelspace()
    for k, w in enumerate(request["tunnel"]["walls"]):
        if k != wall:
            msp.add_line(w["start"], w["end"], dxfattribs={"layer": "WALLS"})
            continue
        center, radius, start_angle, end_angle = arc_of(w["start"], w["end"], sagitta)
        msp.add_arc(center, radius, start_angle, end_angle, dxfattribs={"layer": "WALLS"})
    doc.saveas(path)
    return path


def arc_of(start: Point, end: Point, sagitta: float) -> tuple[Point, float, float, float]:
    """Centre, radius and angles (degrees, counter-clockwise) of the arc from ``start`` to
    ``end`` that bulges ``sagitta`` to the right of the chord (into the rock)."""
    (x0, y0), (x1, y1) = start, end
    chord = math.hypot(x1 - x0, y1 - y0)
    radius = (chord * chord / 4 + sagitta * sagitta) / (2 * sagitta)
    tx, ty = (x1 - x0) / chord, (y1 - y0) / chord
    inward = (-ty, tx)  # the free space's side: the centre is there, beyond the chord
    depth = radius - sagitta
    cx = (x0 + x1) / 2 + inward[0] * depth
    cy = (y0 + y1) / 2 + inward[1] * depth
    # The wall keeps the centre on its left: it runs counter-clockwise, as an ARC does.
    a_start = math.degrees(math.atan2(y0 - cy, x0 - cx))
    a_end = math.degrees(math.atan2(y1 - cy, x1 - cx))
    return (cx, cy), radius, a_start, a_end


def write_sidecar(drawing: Path, request: dict, points: bool = False, **extra: object) -> Path:
    """The drawing's sidecar: the request's fields, the postures as s values or points."""
    fields: dict[str, object] = {k: request[k] for k in FIELDS if k in request}
    for name in ("start", "target"):
        if points:
            fields[f"{name}_points"] = posture_points(request, name)
        else:
            fields[name] = request[name]
    fields.update(extra)
    sidecar = drawing.with_suffix(".json")
    sidecar.write_text(json.dumps(fields, indent=1) + "\n")
    return sidecar


if __name__ == "__main__":
    root = Path(__file__).resolve().parents[1]
    paper = json.loads((root / "pcg" / "examples" / "paper.json").read_text())
    target = Path(sys.argv[1])
    draw_with_arc(paper, target)
    write_sidecar(target, paper, points=True)
