"""The walls' entities of a drawing as straight pieces: blocks exploded, curves flattened.

Every entity of the model space on the walls' layer counts, and so does every entity of a block
inserted there: INSERTs are exploded with their transforms (nested ones too, MINSERT grids
cell by cell), and an entity on layer 0 inside a block takes the layer of the INSERT that
places it, as in AutoCAD. LINEs are one piece; LWPOLYLINEs and POLYLINEs are taken apart by
ezdxf into their LINE and ARC segments; ARC, CIRCLE, ELLIPSE and SPLINE are flattened by
ezdxf into chords that stay within the chord error of the curve. Annotations (text,
dimensions, points) are not walls: they are skipped and counted. Anything else is refused.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, cast

from service.cad.errors import CadError, xy

if TYPE_CHECKING:  # ezdxf takes a second to import: only drawings need it
    from ezdxf.document import Drawing
    from ezdxf.entities import DXFGraphic, Insert, Polyline

Point = tuple[float, float]
"""A point (x, y) of the drawing's plan view (z is ignored)."""

CURVES = ("ARC", "CIRCLE", "ELLIPSE", "SPLINE")
POLYLINES = ("LWPOLYLINE", "POLYLINE")
ANNOTATIONS = frozenset(
    {"TEXT", "MTEXT", "DIMENSION", "ARC_DIMENSION", "LARGE_RADIAL_DIMENSION", "LEADER"}
    | {"MLEADER", "MULTILEADER", "POINT", "ATTRIB", "ATTDEF", "TOLERANCE"}
)
"""Entity types that annotate a drawing: skipped on the walls' layer (and counted)."""

_REFINE = 6
"""How often a flattening whose measured chord error exceeds the bound is redone finer."""

_CHECK = 32
"""The chord error is measured against the curve flattened this much finer."""


@dataclass(frozen=True)
class Piece:
    """Straight walls from one entity, in its own direction: ``points[k]`` to ``points[k+1]``.

    ``label`` names the entity as a CAD user finds it (type, handle, the block it is in);
    ``chord`` is the measured largest distance of the curve from its chords (0 if straight)."""

    points: list[Point]
    label: str
    chord: float = 0.0


@dataclass
class Pieces:
    """What the walls' layer holds: the pieces, the annotations skipped, the curves flattened."""

    pieces: list[Piece] = field(default_factory=list)
    skipped: Counter[str] = field(default_factory=Counter)
    curves: int = 0

    @property
    def chord(self) -> float:
        """The largest chord error measured over every flattened curve (0 without curves)."""
        return max((p.chord for p in self.pieces), default=0.0)


def wall_pieces(drawing: Drawing, layer: str, chord: float) -> Pieces:
    """The pieces of every entity on ``layer`` (its name compared without case) of the model
    space, blocks included; curves flattened within ``chord`` (drawing units). Raises
    CadError for an entity that cannot be a wall and for an empty layer."""
    found = Pieces()
    wanted = layer.casefold()
    for entity, where in _entities(drawing.modelspace(), wanted, None, "", ()):
        kind = entity.dxftype()
        if kind in ANNOTATIONS:
            found.skipped[kind] += 1
        elif kind == "LINE":
            found.pieces.append(_line(entity, _label(entity, where)))
        elif kind in POLYLINES:
            found.pieces += _polyline(entity, _label(entity, where), chord, found)
        elif kind in CURVES:
            found.curves += 1
            found.pieces.append(_curve(entity, _label(entity, where), chord))
        else:
            raise CadError(
                f"{_label(entity, where)} at {xy(_location(entity))}: {kind} is not supported "
                f"on the walls' layer (LINE, LWPOLYLINE, POLYLINE, ARC, CIRCLE, ELLIPSE, SPLINE "
                f"and blocks of them are); move it to another layer"
            )
    if not found.pieces and found.skipped:
        kinds = ", ".join(f"{n} {kind}" for kind, n in sorted(found.skipped.items()))
        raise CadError(f"no walls on layer {layer}, only annotations ({kinds})")
    if not found.pieces:
        raise CadError(f"no entities on layer {layer}; {_layers_in_use(drawing)}")
    return found


def _entities(
    entities: Any, wanted: str, inherited: str | None, where: str, blocks: tuple[str, ...]
) -> Iterator[tuple[DXFGraphic, str]]:
    """The entities on the wanted layer, INSERTs exploded; ``inherited`` is the layer of the
    INSERT whose block holds ``entities`` (None in the model space), ``where`` names it and
    ``blocks`` are the blocks it is inside (a block inside itself is refused)."""
    for entity in entities:
        own = str(entity.dxf.get("layer", "0"))
        layer = inherited if inherited is not None and own == "0" else own
        if entity.dxftype() == "INSERT":
            insert = cast("Insert", entity)
            handle = insert.dxf.get("handle")
            tag = f" (INSERT handle {handle})" if handle else ""
            inner = f" in block {insert.dxf.name}{tag}{where}"
            if insert.dxf.name in blocks:
                raise CadError(f"INSERT{inner}: the block {insert.dxf.name} contains itself")
            copies = list(insert.multi_insert()) if insert.mcount > 1 else [insert]
            for copy in copies:
                inside = (*blocks, insert.dxf.name)
                yield from _entities(_block(copy, inner), wanted, layer, inner, inside)
        elif layer.casefold() == wanted:
            yield entity, where


def _block(insert: Insert, where: str) -> list[DXFGraphic]:
    try:
        return list(insert.virtual_entities())
    except Exception as exc:  # ezdxf raises several kinds for a block it cannot transform
        raise CadError(f"INSERT{where}: its block cannot be exploded: {exc}") from None


def _label(entity: DXFGraphic, where: str) -> str:
    """``LINE handle 2F``, or ``LINE in block SIDE (INSERT handle 31)`` for a block's entity."""
    handle = entity.dxf.get("handle")
    if where or not handle:
        return f"{entity.dxftype()}{where}"
    return f"{entity.dxftype()} handle {handle}"


def _xy(point: Any) -> Point:
    return (float(point[0]), float(point[1]))


def _line(entity: DXFGraphic, label: str) -> Piece:
    points = [_xy(entity.dxf.start), _xy(entity.dxf.end)]
    if points[0] == points[1]:
        raise CadError(f"{label} at {xy(points[0])}: has no length")
    return Piece(points, label)


def _polyline(entity: DXFGraphic, label: str, chord: float, found: Pieces) -> list[Piece]:
    if entity.dxftype() == "POLYLINE":
        polyline = cast("Polyline", entity)
        if not (polyline.is_2d_polyline or polyline.is_3d_polyline):
            raise CadError(f"{label} at {xy(_location(entity))}: a mesh is not a wall")
        if polyline.dxf.flags & (
            polyline.CURVE_FIT_VERTICES_ADDED | polyline.SPLINE_FIT_VERTICES_ADDED
        ):
            raise CadError(
                f"{label} at {xy(_location(entity))}: a curve- or spline-fit POLYLINE is not "
                f"supported; draw the curve as a SPLINE"
            )
    pieces = []
    for number, segment in enumerate(entity.virtual_entities(), start=1):  # type: ignore[attr-defined]
        part = f"{label} segment {number}"
        if segment.dxftype() == "ARC":
            found.curves += 1
            pieces.append(_curve(segment, part, chord))
        elif _xy(segment.dxf.start) != _xy(segment.dxf.end):
            pieces.append(_line(segment, part))
    if not pieces:
        raise CadError(f"{label} at {xy(_location(entity))}: has no length")
    return pieces


def _curve(entity: DXFGraphic, label: str, chord: float) -> Piece:
    """A curve's chords, each within ``chord`` of the curve, measured (and refined if a
    flattening's own estimate was too optimistic, as it can be for a spline)."""
    if not chord > 0:
        raise CadError(f"chord: must be greater than 0, got {chord:g}")
    tolerance = chord
    for _ in range(_REFINE):
        points = _flattened(entity, tolerance)
        if len(points) < 2:
            raise CadError(f"{label} at {xy(_location(entity))}: has no length")
        error = _chord_error(points, _flattened(entity, tolerance / _CHECK))
        if error <= chord:
            return Piece(points, label, error)
        tolerance /= 4
    raise CadError(
        f"{label} at {xy(_location(entity))}: cannot be flattened within the chord error "
        f"{chord:g} (still {error:g}); give a larger --chord"
    )


def _flattened(entity: DXFGraphic, tolerance: float) -> list[Point]:
    kind = entity.dxftype()
    if kind in ("ARC", "CIRCLE"):
        vertices = entity.flattening(tolerance)  # type: ignore[attr-defined]
    else:  # ELLIPSE, SPLINE: ezdxf's adaptive flattening
        vertices = entity.flattening(tolerance, segments=4)  # type: ignore[attr-defined]
    points: list[Point] = []
    for vertex in vertices:
        point = _xy(vertex)
        if not points or point != points[-1]:
            points.append(point)
    return points


def _chord_error(chords: Sequence[Point], curve: Sequence[Point]) -> float:
    """The largest distance of the curve's points from the chords (a polyline)."""
    import numpy as np

    a, b = np.asarray(chords[:-1])[None], np.asarray(chords[1:])[None]
    p = np.asarray(curve)[:, None]
    d = b - a
    length2 = np.maximum((d * d).sum(axis=-1), 1e-300)
    t = np.clip(((p - a) * d).sum(axis=-1) / length2, 0.0, 1.0)
    gaps = np.hypot(*np.moveaxis(p - a - t[..., None] * d, -1, 0))
    return float(gaps.min(axis=1).max())


def _location(entity: DXFGraphic) -> Sequence[float]:
    """Where a user finds the entity: its defining point, else its bounding box's corner."""
    for attribute in ("start", "center", "insert", "location", "defpoint"):
        if entity.dxf.hasattr(attribute):
            point: Sequence[float] = entity.dxf.get(attribute)
            return point
    from ezdxf import bbox

    try:
        box = bbox.extents([entity])
    except Exception:  # an entity ezdxf cannot measure
        return (math.nan, math.nan)
    return tuple(box.extmin) if box.has_data else (math.nan, math.nan)


def _layers_in_use(drawing: Drawing) -> str:
    counts = Counter(e.dxf.layer for e in drawing.modelspace())
    if not counts:
        return "the model space is empty"
    listed = ", ".join(f"{name} ({n} entities)" for name, n in sorted(counts.items()))
    return f"the drawing's layers with entities: {listed} (choose one with --layer)"
