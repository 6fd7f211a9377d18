"""Plan requests from CAD drawings (DXF): the walls from one layer, the rest from a sidecar.

The walls are read by service.cad.entities (blocks exploded, curves flattened) and joined and
ordered by service.cad.sides (any order and direction). The other request fields come from
a sidecar JSON (``design.json`` beside ``design.dxf``, or ``CadOptions.sidecar``; its
``tunnel``, if any, is replaced by the drawing's) and from options, which override it. The
sidecar may also hold the reading's own fields, CAD_FIELDS, which are not request fields:
``layer``, ``units`` (the unit of the sidecar's lengths: service.cad.units), ``chord`` and
``snap`` (request units), ``start_points`` and ``target_points`` (drawing points, snapped to
the walls: service.cad.postures) and ``mouths`` (drawing points on the mouth segments of a
closed outline, which are left out: service.cad.sides).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from service.cad.entities import Pieces, Point, wall_pieces
from service.cad.errors import CadError, xy
from service.cad.postures import Snapped, offsets, snap_posture, wall_of
from service.cad.sides import Wall, tunnel_walls
from service.cad.units import Units, resolve_units

if TYPE_CHECKING:
    from ezdxf.document import Drawing

DEFAULT_LAYER = "WALLS"
CHORD_FRACTION = 0.01
"""The default chord error: this fraction of the robot radius."""
SNAP_FRACTION = 0.05
"""The default snap tolerance of posture points: this fraction of the robot radius (at least
the chord error, so a point drawn on a curve snaps to its chords)."""

CAD_FIELDS = ("layer", "units", "chord", "snap", "start_points", "target_points", "mouths")
"""Sidecar fields that say how to read the drawing (not request fields)."""

REQUIRED_FIELDS = {
    "friction": "--friction",
    "robot_radius": "--robot-radius",
    "start": "--start or --start-points",
    "target": "--target or --target-points",
}
"""The request fields a drawing cannot give, with the options that give each."""

Posture = tuple[float, float, float]
PosturePoints = tuple[Point, Point, Point]


@dataclass(frozen=True)
class CadOptions:
    """How to read a drawing: the walls' layer, the sidecar and fields that override it.

    ``start`` and ``target`` are postures [s1, s2, s3] and ``robot_radius``, ``chord`` and
    ``snap`` lengths, in the request's unit; ``start_points`` and ``target_points`` three
    drawing points each; ``units`` a key of LENGTH_UNITS (the request's unit) or None. None
    leaves a field to the sidecar (the layer to the sidecar or DEFAULT_LAYER)."""

    layer: str | None = None
    sidecar: Path | None = None
    friction: float | None = None
    robot_radius: float | None = None
    start: Posture | None = None
    target: Posture | None = None
    start_points: PosturePoints | None = None
    target_points: PosturePoints | None = None
    units: str | None = None
    chord: float | None = None
    snap: float | None = None
    mouths: tuple[Point, ...] | None = None


@dataclass
class CadReading:
    """A drawing read: its request and how it was read (for ``pcg convert`` and errors)."""

    request: dict[str, Any]
    layer: str
    walls: list[Wall]
    """As drawn, in drawing units; the request's are these times ``units.factor``."""
    sides: int
    units: Units
    pieces: Pieces
    chord: float
    """The chord error bound, in request units."""
    snapped: dict[str, list[Snapped]] = field(default_factory=dict)
    snap: float = 0.0

    def summary(self) -> list[str]:
        """What was read, one line each: walls, units, curves, skipped entities, postures."""
        unit = f" {self.units.request_unit}" if self.units.request_unit else ""
        kind = "a closed outline" if self._closed() else f"{self.sides} side(s)"
        lines = [f"layer {self.layer}: {len(self.walls)} walls in {kind}", self.units.statement]
        if self.pieces.curves:
            lines.append(
                f"curves: {self.pieces.curves} flattened with a chord error of at most "
                f"{self.chord:.4g}{unit} (--chord; largest measured "
                f"{self.pieces.chord * self.units.factor:.3g}{unit})"
            )
        else:
            lines.append("curves: none, the walls are straight as drawn")
        if self.pieces.skipped:
            kinds = ", ".join(f"{n} {k}" for k, n in sorted(self.pieces.skipped.items()))
            lines.append(f"skipped on layer {self.layer}: {kinds} (annotations)")
        for name, feet in self.snapped.items():
            limbs = "; ".join(
                f"limb {k + 1} {xy(f.point)} -> wall {f.wall + 1}, s = "
                f"{f.s * self.units.factor:.6g} ({f.distance * self.units.factor:.3g} off)"
                for k, f in enumerate(feet)
            )
            lines.append(f"{name}_points snapped within {self.snap:.4g}{unit}: {limbs}")
        starts = offsets(self.walls)
        for i, wall in enumerate(self.walls):
            f = self.units.factor
            a, b = (wall.start[0] * f, wall.start[1] * f), (wall.end[0] * f, wall.end[1] * f)
            end = starts[i] + math.dist(wall.start, wall.end)
            lines.append(
                f"wall {i + 1} = {wall.source}: {xy(a)} -> {xy(b)}, s {starts[i] * f:.6g} to "
                f"{end * f:.6g}"
            )
        return lines

    def _closed(self) -> bool:
        return self.sides == 1 and self.walls[0].start == self.walls[-1].end

    def posture_context(self, name: str) -> str:
        """The drawing's unit and the walls of posture ``name``'s footholds, for an error."""
        posture = self.request.get(name)
        starts = [s * self.units.factor for s in offsets(self.walls)]
        walls: list[int] = []
        if isinstance(posture, list):
            for s in posture:
                if isinstance(s, int | float) and not isinstance(s, bool):
                    if wall_of(float(s), starts) not in walls:
                        walls.append(wall_of(float(s), starts))
        named = ", ".join(f"wall {w + 1} = {self.walls[w].source}" for w in sorted(walls))
        how = f" (snapped from {name}_points)" if name in self.snapped else ""
        return f"{self.units.statement}; {name}'s footholds{how} are on {named}"


def is_drawing(path: str | Path) -> bool:
    """True for a path this module reads (``*.dxf``, any case)."""
    return str(path).lower().endswith(".dxf")


def sidecar_path(path: Path) -> Path:
    """The default sidecar of a drawing: the same name with ``.json``, beside it."""
    return path.with_suffix(".json")


def read_request(path: Path, options: CadOptions | None = None) -> dict[str, Any]:
    """The plan request document of drawing ``path`` (read_drawing's request)."""
    return read_drawing(path, options).request


def read_drawing(path: Path, options: CadOptions | None = None) -> CadReading:
    """Read drawing ``path``: walls from the layer, other fields from the sidecar and
    ``options``. Raises CadError naming what is wrong and where; a start or target posture
    the planner refuses is named with the drawing's unit and the walls of its footholds."""
    options = options or CadOptions()
    where = options.sidecar or sidecar_path(path)
    document = _read_sidecar(path, options)
    reading_fields = {k: document.pop(k) for k in CAD_FIELDS if k in document}
    document.pop("tunnel", None)
    layer = options.layer or _text(reading_fields, "layer", where) or DEFAULT_LAYER
    drawing = _read_drawing(path)
    code = int(drawing.header.get("$INSUNITS", 0))
    units = resolve_units(code, options.units, _text(reading_fields, "units", where), str(where))
    _scale_sidecar(document, reading_fields, units.sidecar)
    for name in ("friction", "robot_radius"):
        if getattr(options, name) is not None:
            document[name] = getattr(options, name)
        _require(document, name, where)
    radius = _positive(document["robot_radius"], "robot_radius")
    chord = _length(options.chord, reading_fields, "chord", CHORD_FRACTION * radius)
    snap = _length(options.snap, reading_fields, "snap", max(SNAP_FRACTION * radius, chord))
    pieces = wall_pieces(drawing, layer, chord / units.factor)
    mouths = options.mouths
    if mouths is None and "mouths" in reading_fields:
        mouths = _mouths(reading_fields["mouths"])
    unit = f" {units.drawing_unit}" if units.drawing_unit else ""
    walls, sides = tunnel_walls(pieces.pieces, layer, mouths or (), snap / units.factor, unit)
    f = units.factor
    document["tunnel"] = {
        "walls": [
            {"start": [w.start[0] * f, w.start[1] * f], "end": [w.end[0] * f, w.end[1] * f]}
            for w in walls
        ]
    }
    reading = CadReading({}, layer, walls, sides, units, pieces, chord, snap=snap)
    for name in ("start", "target"):
        _posture(document, reading_fields, options, name, reading)
        _require(document, name, where)
    reading.request = {"tunnel": document.pop("tunnel"), **document}
    _check_postures(reading)
    return reading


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


def _text(fields: dict[str, Any], name: str, where: Path) -> str | None:
    value = fields.get(name)
    if value is not None and not (isinstance(value, str) and value.strip()):
        raise CadError(f"{name}: must be a non-empty string in the sidecar {where}, got {value!r}")
    return value


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _positive(value: object, name: str) -> float:
    if not (_is_number(value) and float(value) > 0):  # type: ignore[arg-type]
        raise CadError(f"{name}: must be a number greater than 0, got {value!r}")
    return float(value)  # type: ignore[arg-type]


def _scale_sidecar(document: dict[str, Any], fields: dict[str, Any], factor: float) -> None:
    """The sidecar's lengths (robot_radius, start, target, chord, snap) in request units."""
    if factor == 1:
        return
    for target, name in ((document, "robot_radius"), (fields, "chord"), (fields, "snap")):
        if _is_number(target.get(name)):
            target[name] = target[name] * factor
    for name in ("start", "target"):
        posture = document.get(name)
        if isinstance(posture, list) and all(_is_number(s) for s in posture):
            document[name] = [s * factor for s in posture]


def _length(flag: float | None, fields: dict[str, Any], name: str, default: float) -> float:
    value = flag if flag is not None else fields.get(name)
    return default if value is None else _positive(value, name)


def _require(document: dict[str, Any], name: str, where: Path) -> None:
    if name not in document:
        raise CadError(f"{name}: missing: give it in {where} or with {REQUIRED_FIELDS[name]}")


def _posture(
    document: dict[str, Any],
    fields: dict[str, Any],
    options: CadOptions,
    name: str,
    reading: CadReading,
) -> None:
    """Set ``document[name]`` from the flags (s values or points), else from the sidecar's
    points; points are snapped to the walls."""
    flag_s, flag_points = getattr(options, name), getattr(options, f"{name}_points")
    if flag_s is not None:
        document[name] = list(flag_s)
        return
    points = flag_points
    if points is None and f"{name}_points" in fields:
        if name in document:
            raise CadError(
                f"{name}: the sidecar gives both {name} and {name}_points; keep one of them"
            )
        points = _points(fields[f"{name}_points"], f"{name}_points")
    if points is None:
        return
    unit = f" {reading.units.drawing_unit}" if reading.units.drawing_unit else ""
    tolerance = reading.snap / reading.units.factor
    feet = snap_posture(f"{name}_points", points, reading.walls, tolerance, unit)
    reading.snapped[name] = feet
    document[name] = [float(f"{foot.s * reading.units.factor:.12g}") for foot in feet]


def _is_point_list(value: Any, fewest: int, most: int) -> bool:
    """Whether ``value`` is a list of ``fewest`` to ``most`` drawing points [x, y]."""
    return (
        isinstance(value, list)
        and fewest <= len(value) <= most
        and all(
            isinstance(p, list) and len(p) == 2 and all(_is_number(c) for c in p) for p in value
        )
    )


def _points(value: Any, name: str) -> PosturePoints:
    if not _is_point_list(value, 3, 3):
        raise CadError(
            f"{name}: must be three drawing points [[x, y], [x, y], [x, y]] (limbs 1, 2, 3), "
            f"got {json.dumps(value)[:80]}"
        )
    a, b, c = ((float(p[0]), float(p[1])) for p in value)
    return a, b, c


def _mouths(value: Any) -> tuple[Point, ...]:
    if not _is_point_list(value, 1, 2):
        raise CadError(
            f"mouths: must be one or two drawing points [[x, y], [x, y]] on the mouths of a "
            f"closed outline, got {json.dumps(value)[:80]}"
        )
    return tuple((float(p[0]), float(p[1])) for p in value)


def _check_postures(reading: CadReading) -> None:
    """The planner's own check of the start and target postures, so that a refused posture
    is named with the drawing's unit and walls (other faults are left to planning)."""
    from pydantic import ValidationError

    from pcg.errors import InvalidRequest
    from pcg.validate import validate
    from schemas.convert import request_to_input
    from schemas.request import PlanRequest

    try:
        validate(request_to_input(PlanRequest.model_validate(reading.request)))
    except ValidationError:
        return
    except InvalidRequest as exc:
        name = exc.field.split("[")[0]
        if name in ("start", "target"):
            context = reading.posture_context(name)
            raise CadError(f"invalid request: {exc.field}: {exc.reason} ({context})") from None
