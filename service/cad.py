"""Plan requests from CAD drawings (DXF): the walls from one layer, the rest from a sidecar.

The walls are the LINE, LWPOLYLINE and POLYLINE entities of one layer (``WALLS`` by default),
in drawing order. Consecutive entities whose ends meet (the next one starts where the previous
one ends) form one chain, as do a polyline's vertices; each chain's segments become walls in
that order, so the first chain's walls are numbered first. A tunnel is drawn as its two sides
(two chains, like ``pcg/examples/paper.json``: the gap between them is the tunnel's mouths) or
as one chain (a dead end, a loop); a third chain means two pieces that were meant to meet do
not, and is refused with the break where the gap is smallest. Each wall must be drawn with the
free space on its left, as in the request.

The other request fields come from a sidecar JSON (``design.json`` beside ``design.dxf``, or
``CadOptions.sidecar``; its ``tunnel``, if any, is replaced by the drawing's) and from options,
which override it.

Units: the request's lengths are in the drawing's unit unless ``CadOptions.units`` names the
request's unit; the coordinates are then converted from the drawing's ``$INSUNITS``, and a
drawing without a length unit there is refused (nothing to convert from).
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

if TYPE_CHECKING:  # ezdxf takes a second to import: only drawings need it
    from ezdxf.document import Drawing
    from ezdxf.entities import DXFGraphic, Line, LWPolyline, Polyline

DEFAULT_LAYER = "WALLS"
LENGTH_UNITS = {"mm": 4, "cm": 5, "dm": 14, "m": 6, "km": 7, "in": 1, "ft": 2, "yd": 10, "mi": 3}
"""The request units ``--units`` accepts, as DXF ``$INSUNITS`` codes."""

REQUIRED_FIELDS = {
    "friction": "--friction",
    "robot_radius": "--robot-radius",
    "start": "--start",
    "target": "--target",
}
"""The request fields a drawing cannot give, with the option that gives each."""

Point = tuple[float, float]
"""A point (x, y) of the drawing's plan view (z is ignored)."""

_SNAP = 1e-9
"""Ends closer than this fraction of the drawing's extent meet (rounding in the DXF text)."""


class CadError(ValueError):
    """The drawing cannot be turned into a request: one line saying what and where."""


@dataclass(frozen=True)
class CadOptions:
    """How to read a drawing: the walls' layer, the sidecar and fields that override it.

    ``start`` and ``target`` are postures [s1, s2, s3]; ``units`` is a key of LENGTH_UNITS or
    None (the request is in the drawing's unit)."""

    layer: str = DEFAULT_LAYER
    sidecar: Path | None = None
    friction: float | None = None
    robot_radius: float | None = None
    start: tuple[float, float, float] | None = None
    target: tuple[float, float, float] | None = None
    units: str | None = None


@dataclass
class _Chain:
    """Connected points in drawing order, and the entities they came from."""

    points: list[Point]
    entities: list[DXFGraphic]
    closed: bool
    first_end: Point
    """Where the chain's first entity ends."""


def is_drawing(path: str | Path) -> bool:
    """True for a path this module reads (``*.dxf``, any case)."""
    return str(path).lower().endswith(".dxf")


def read_request(path: Path, options: CadOptions | None = None) -> dict[str, Any]:
    """The plan request document of drawing ``path``: walls from the layer, other fields from
    the sidecar and ``options``. Raises CadError naming what is wrong and where."""
    options = options or CadOptions()
    document = _read_sidecar(path, options)
    drawing = _read_drawing(path)
    factor = _unit_factor(drawing, options.units)
    walls = walls_of(drawing, options.layer)
    document["tunnel"] = {
        "walls": [
            {"start": [a[0] * factor, a[1] * factor], "end": [b[0] * factor, b[1] * factor]}
            for a, b in walls
        ]
    }
    overrides = {
        "friction": options.friction,
        "robot_radius": options.robot_radius,
        "start": None if options.start is None else list(options.start),
        "target": None if options.target is None else list(options.target),
    }
    document.update({k: v for k, v in overrides.items() if v is not None})
    for name, flag in REQUIRED_FIELDS.items():
        if name not in document:
            where = options.sidecar or sidecar_path(path)
            raise CadError(f"{name}: missing: give it in {where} or with {flag}")
    return {"tunnel": document.pop("tunnel"), **document}


def sidecar_path(path: Path) -> Path:
    """The default sidecar of a drawing: the same name with ``.json``, beside it."""
    return path.with_suffix(".json")


def _read_sidecar(path: Path, options: CadOptions) -> dict[str, Any]:
    sidecar = options.sidecar or sidecar_path(path)
    if options.sidecar is None and not sidecar.is_file():
        return {}
    try:
        data = json.loads(sidecar.read_text(encoding="utf-8"))
    except OSError as exc:
        raise CadError(f"cannot read the sidecar {sidecar}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise CadError(f"the sidecar {sidecar} is not UTF-8 text") from None
    except json.JSONDecodeError as exc:
        raise CadError(
            f"the sidecar {sidecar} is malformed JSON: {exc.msg} (line {exc.lineno}, column "
            f"{exc.colno})"
        ) from None
    if not isinstance(data, dict):
        raise CadError(f"the sidecar {sidecar} must be a JSON object")
    return data


def _read_drawing(path: Path) -> Drawing:
    import ezdxf

    try:
        return ezdxf.readfile(path)
    except OSError as exc:
        if exc.strerror:  # no such file, permission denied, ...
            raise CadError(f"cannot read {path}: {exc.strerror}") from None
        raise CadError(f"{path} is not a readable DXF drawing") from None
    except (ezdxf.DXFError, UnicodeDecodeError, ValueError) as exc:
        raise CadError(f"{path} is not a readable DXF drawing: {exc}") from None


def _unit_factor(drawing: Drawing, wanted: str | None) -> float:
    """The factor from the drawing's unit to the request's (1 without ``wanted``)."""
    from ezdxf import units

    if wanted is None:
        return 1.0
    if wanted not in LENGTH_UNITS:
        raise CadError(f"units: unknown unit {wanted!r}; known: {', '.join(LENGTH_UNITS)}")
    code = int(drawing.header.get("$INSUNITS", 0))
    if code == 0:
        raise CadError(
            f"units: the drawing has no unit ($INSUNITS 0, unitless), so it cannot be converted "
            f"to {wanted}: set $INSUNITS in the drawing or leave out --units"
        )
    try:
        source, target = units.InsertUnits(code), units.InsertUnits(LENGTH_UNITS[wanted])
        return units.conversion_factor(source, target)
    except (TypeError, ValueError):
        raise CadError(
            f"units: cannot convert the drawing's unit ($INSUNITS {code}, "
            f"{units.unit_name(code)}) to {wanted}"
        ) from None


def walls_of(drawing: Drawing, layer: str = DEFAULT_LAYER) -> list[tuple[Point, Point]]:
    """The walls (start, end) of the LINE/LWPOLYLINE/POLYLINE entities on ``layer`` of the
    model space, chained in drawing order. Raises CadError for anything else on the layer,
    for an empty layer (listing the layers in use) and for more than two chains."""
    wanted = layer.casefold()
    entities = [e for e in drawing.modelspace() if e.dxf.layer.casefold() == wanted]
    if not entities:
        raise CadError(f"no entities on layer {layer}; {_layers_in_use(drawing)}")
    pieces = [_piece(e) for e in entities]
    extent = _extent(p for piece in pieces for p in piece.points)
    chains = _chain(pieces, _SNAP * max(extent, 1e-300))
    if len(chains) > 2:
        raise CadError(_break_message(chains, layer))
    walls: list[tuple[Point, Point]] = []
    for chain in chains:
        walls += list(zip(chain.points, chain.points[1:], strict=False))
    return walls


def _layers_in_use(drawing: Drawing) -> str:
    counts = Counter(e.dxf.layer for e in drawing.modelspace())
    if not counts:
        return "the model space is empty"
    listed = ", ".join(f"{name} ({n} entities)" for name, n in sorted(counts.items()))
    return f"the drawing's layers with entities: {listed} (choose one with --layer)"


def _piece(entity: DXFGraphic) -> _Chain:
    """One entity as a chain of points; anything but straight lines is refused."""
    kind = entity.dxftype()
    if kind == "LINE":
        line = cast("Line", entity)
        a, b = line.dxf.start, line.dxf.end
        points = [(float(a.x), float(a.y)), (float(b.x), float(b.y))]
        closed = False
    elif kind == "LWPOLYLINE":
        light = cast("LWPolyline", entity)
        for i, (x, y, bulge) in enumerate(light.get_points("xyb")):
            if bulge:
                raise CadError(_arc_in_polyline(entity, i, (x, y), bulge))
        points = [(float(v.x), float(v.y)) for v in light.vertices_in_wcs()]
        closed = bool(light.closed)
    elif kind == "POLYLINE":
        polyline = cast("Polyline", entity)
        if not (polyline.is_2d_polyline or polyline.is_3d_polyline):
            raise CadError(f"{_name(entity)}: a mesh is not supported on the walls' layer")
        if polyline.dxf.flags & (
            polyline.CURVE_FIT_VERTICES_ADDED | polyline.SPLINE_FIT_VERTICES_ADDED
        ):
            raise CadError(f"{_name(entity)}: a curve- or spline-fit POLYLINE is not supported")
        for i, vertex in enumerate(polyline.vertices):
            bulge = float(vertex.dxf.get("bulge", 0.0))
            if bulge:
                loc = vertex.dxf.location
                raise CadError(_arc_in_polyline(entity, i, (loc.x, loc.y), bulge))
        points = [(float(v.x), float(v.y)) for v in polyline.points_in_wcs()]
        closed = bool(polyline.is_closed)
    else:
        raise CadError(
            f"{_name(entity)}: {kind} is not supported on the walls' layer (only LINE, "
            f"LWPOLYLINE and POLYLINE; {_advice(kind)})"
        )
    points = [p for i, p in enumerate(points) if i == 0 or p != points[i - 1]]
    if closed and len(points) > 2 and points[-1] == points[0]:
        points.pop()
    if len(points) < 2:
        raise CadError(f"{_name(entity)}: has no length")
    if closed:
        points.append(points[0])
    return _Chain(points, [entity], closed, points[-1])


def _advice(kind: str) -> str:
    if kind == "INSERT":
        return "explode the block"
    if kind in ("ARC", "CIRCLE", "ELLIPSE", "SPLINE"):
        return "approximate it by straight segments"
    return "move it to another layer"


def _arc_in_polyline(entity: DXFGraphic, index: int, at: Sequence[float], bulge: float) -> str:
    return (
        f"{_name(entity)}: an arc segment (bulge {bulge:.3g}) starts at vertex {index + 1} "
        f"{_xy(at)}; arcs are not supported: approximate it by straight segments"
    )


def _name(entity: DXFGraphic) -> str:
    """An entity as a user finds it in CAD: type, handle and a location."""
    return f"{entity.dxftype()} (handle {entity.dxf.handle}) at {_xy(_location(entity))}"


def _location(entity: DXFGraphic) -> Sequence[float]:
    for attribute in ("start", "center", "insert", "location"):
        if entity.dxf.hasattr(attribute):
            point: Sequence[float] = entity.dxf.get(attribute)
            return point
    if entity.dxftype() == "LWPOLYLINE" and len(light := cast("LWPolyline", entity)):
        return light[0][:2]
    control = getattr(entity, "control_points", None) or getattr(entity, "fit_points", None)
    if control is not None and len(control):
        return tuple(control[0])
    if entity.dxftype() == "POLYLINE" and len(vertices := cast("Polyline", entity).vertices):
        return tuple(vertices[0].dxf.location)
    return (math.nan, math.nan)


def _xy(point: Sequence[float]) -> str:
    return f"({point[0]:.6g}, {point[1]:.6g})"


def _extent(points: Iterable[Point]) -> float:
    xs, ys = zip(*points, strict=True)
    return float(max(max(xs) - min(xs), max(ys) - min(ys)))


def _chain(pieces: list[_Chain], snap: float) -> list[_Chain]:
    """Join each piece to the previous chain when it starts where that chain ends."""
    chains: list[_Chain] = []
    for piece in pieces:
        last = chains[-1] if chains else None
        if last is not None and not last.closed and not piece.closed:
            if _distance(last.points[-1], piece.points[0]) <= snap:
                last.points += piece.points[1:]
                last.entities += piece.entities
                continue
        chains.append(
            _Chain(list(piece.points), list(piece.entities), piece.closed, piece.first_end)
        )
    return chains


def _distance(a: Point, b: Point) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def _break_message(chains: list[_Chain], layer: str) -> str:
    """Where two chains come closest to meeting (the likeliest drafting slip): the next one
    starts near where the previous one ends, or its first entity ends there (drawn
    backwards)."""

    def miss(pair: tuple[_Chain, _Chain]) -> float:
        before, after = pair
        end = before.points[-1]
        return min(_distance(end, after.points[0]), _distance(end, after.first_end))

    before, after = min(zip(chains, chains[1:], strict=False), key=miss)
    end, start = before.points[-1], after.points[0]
    head = (
        f"layer {layer} holds {len(chains)} chains, but a tunnel is drawn as its two sides: "
        f"{_entity_label(before.entities[-1])} ends at {_xy(end)} and "
        f"{_entity_label(after.entities[0])}"
    )
    gap = _distance(end, start)
    if _distance(end, after.first_end) < gap:
        return (
            f"{head} ends there too (it starts at {_xy(start)}): is it drawn backwards? Each "
            f"wall runs with the free space on its left"
        )
    return f"{head} starts at {_xy(start)}, a gap of {gap:.6g}; make them meet"


def _entity_label(entity: DXFGraphic) -> str:
    return f"{entity.dxftype()} (handle {entity.dxf.handle})"
