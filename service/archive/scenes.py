"""Foxglove ``SceneUpdate`` messages of a plan: the tunnel, the cubes in c-space, the gait.

Everything lives in one frame (:data:`FRAME_ID`). The tunnel is drawn in the plane z = 0 with its
coordinates multiplied by ``layout.scale`` (a power of ten, so that the tunnel spans a few to a few
tens of metres in Foxglove: cm become m for the examples). Contact c-space [0, L]^3 is drawn as a
cube beside the tunnel, scaled so that its side equals the tunnel's width on screen.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CubePrimitive_pb2 import CubePrimitive
from foxglove_schemas_protobuf.CylinderPrimitive_pb2 import CylinderPrimitive
from foxglove_schemas_protobuf.KeyValuePair_pb2 import KeyValuePair
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.Point3_pb2 import Point3
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneEntityDeletion_pb2 import SceneEntityDeletion
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
from foxglove_schemas_protobuf.TextPrimitive_pb2 import TextPrimitive
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp

from pcg.constraints import enclosing_centre
from pcg.model import Boxes
from pcg.tunnel import Tunnel

from .schemas import FRAME_ID, LIMB_COLORS, MAX_MESSAGE_BYTES

MAX_VIZ_CUBES = 50_000
"""Cube primitives shown in /viz/cspace at most (the largest); /pcg/cubes always has all."""

_NONE_RGBA = (0.55, 0.55, 0.55, 1.0)  # boxes without a single orientation
_WALL_RGBA = (0.15, 0.15, 0.15, 1.0)
_HIGHLIGHT_RGBA = (1.0, 0.8, 0.0, 1.0)


@dataclass(frozen=True)
class VizLayout:
    """Where the pictures go: tunnel point p -> p * scale; posture s -> origin + s * cs_scale."""

    scale: float
    cspace_scale: float
    cspace_origin: tuple[float, float, float]

    def as_metadata(self) -> dict[str, str]:
        return {
            "viz.scale": repr(self.scale),
            "viz.cspace_scale": repr(self.cspace_scale),
            "viz.cspace_origin": ",".join(repr(v) for v in self.cspace_origin),
        }


def make_layout(tunnel: Tunnel) -> VizLayout:
    pts = np.concatenate([tunnel.start, tunnel.end])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    extent = float(max(hi - lo))
    scale = 10.0 ** -math.floor(math.log10(extent / 3.0))  # tunnel spans [3, 30) m
    width = extent * scale
    origin = (float(hi[0]) * scale + 0.25 * width, float(lo[1]) * scale, 0.0)
    return VizLayout(scale, width / tunnel.total_length, origin)


def _color(rgba: Sequence[float], alpha: float | None = None) -> Color:
    r, g, b, a = rgba
    return Color(r=r, g=g, b=b, a=a if alpha is None else alpha)


def _p3(x: float, y: float, z: float = 0.0) -> Point3:
    return Point3(x=float(x), y=float(y), z=float(z))


def _at(p: np.ndarray, z: float = 0.0) -> Point3:
    """Point3 of a planar point (2,) lifted to height z."""
    return Point3(x=float(p[0]), y=float(p[1]), z=float(z))


def _pose(x: float, y: float, z: float = 0.0) -> Pose:
    return Pose(
        position=Vector3(x=float(x), y=float(y), z=float(z)),
        orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
    )


def _text(
    x: float, y: float, z: float, text: str, rgba: Sequence[float], size: float = 14.0
) -> TextPrimitive:
    return TextPrimitive(
        pose=_pose(x, y, z),
        billboard=True,
        font_size=size,
        scale_invariant=True,
        color=_color(rgba),
        text=text,
    )


def _line(
    points: Sequence[Point3],
    rgba: Sequence[float],
    thickness: float = 3.0,
    kind: LinePrimitive.Type.ValueType = LinePrimitive.LINE_STRIP,
) -> LinePrimitive:
    return LinePrimitive(
        type=kind,
        pose=_pose(0, 0),
        thickness=thickness,
        scale_invariant=True,
        points=list(points),
        color=_color(rgba),
    )


def _entity(
    entity_id: str, seconds: int, meta: dict[str, str] | None = None, **primitives: Any
) -> SceneEntity:
    return SceneEntity(
        timestamp=Timestamp(seconds=seconds),
        frame_id=FRAME_ID,
        id=entity_id,
        metadata=[KeyValuePair(key=k, value=v) for k, v in (meta or {}).items()],
        **primitives,
    )


def tunnel_scene(tunnel: Tunnel, layout: VizLayout) -> SceneUpdate:
    """The walls as lines, each labelled W1..Wn outside the free space, with a tick for the
    inward normal (the side the robot braces from)."""
    k = layout.scale
    segs: list[Point3] = []
    ticks: list[Point3] = []
    texts = []
    tick = 0.02 * float(np.sum(tunnel.length)) / max(1, tunnel.n_walls)
    for i in range(tunnel.n_walls):
        a, b, n = tunnel.start[i], tunnel.end[i], tunnel.normal[i]
        segs += [_at(a * k), _at(b * k)]
        mid = 0.5 * (a + b)
        ticks += [_at(mid * k), _at((mid + tick * n) * k)]
        label = (mid - 3 * tick * n) * k
        texts.append(_text(label[0], label[1], 0.0, f"W{i + 1}", _WALL_RGBA))
    walls = _entity(
        "tunnel/walls",
        0,
        {"unit_scale": repr(k)},
        lines=[
            _line(segs, _WALL_RGBA, 4.0, LinePrimitive.LINE_LIST),
            _line(ticks, _WALL_RGBA, 2.0, LinePrimitive.LINE_LIST),
        ],
        texts=texts,
    )
    return SceneUpdate(entities=[walls])


def _cspace_frame(tunnel: Tunnel, layout: VizLayout) -> SceneEntity:
    """Wireframe of [0, L]^3 with the wall boundaries marked on the three axes."""
    ox, oy, oz = layout.cspace_origin
    side = tunnel.total_length * layout.cspace_scale
    corners = [(x, y, z) for x in (0, side) for y in (0, side) for z in (0, side)]
    edges = [
        (0, 1),
        (0, 2),
        (0, 4),
        (1, 3),
        (1, 5),
        (2, 3),
        (2, 6),
        (3, 7),
        (4, 5),
        (4, 6),
        (5, 7),
        (6, 7),
    ]
    pts = [
        _p3(ox + corners[e][0], oy + corners[e][1], oz + corners[e][2])
        for pair in edges
        for e in pair
    ]
    ticks: list[Point3] = []
    texts = []
    t = 0.02 * side
    for i, off in enumerate(np.append(tunnel.offset, tunnel.total_length)):
        v = float(off) * layout.cspace_scale
        ticks += [
            _p3(ox + v, oy - t, oz),
            _p3(ox + v, oy, oz),
            _p3(ox - t, oy + v, oz),
            _p3(ox, oy + v, oz),
            _p3(ox - t, oy, oz + v),
            _p3(ox, oy, oz + v),
        ]
        if i < tunnel.n_walls:
            mid = (float(off) + 0.5 * float(tunnel.length[i])) * layout.cspace_scale
            texts += [
                _text(ox + mid, oy - 3 * t, oz, f"W{i + 1}", _WALL_RGBA, 11),
                _text(ox - 3 * t, oy + mid, oz, f"W{i + 1}", _WALL_RGBA, 11),
                _text(ox - 3 * t, oy, oz + mid, f"W{i + 1}", _WALL_RGBA, 11),
            ]
    for axis, (dx, dy, dz) in enumerate([(1, 0, 0), (0, 1, 0), (0, 0, 1)]):
        texts.append(
            _text(
                ox + dx * 1.08 * side,
                oy + dy * 1.08 * side,
                oz + dz * 1.08 * side,
                f"s{axis + 1}",
                LIMB_COLORS[axis],
                16,
            )
        )
        # Legend: a cube's colour is the limb it cannot lift (its orientation vector).
        texts.append(
            _text(
                ox,
                oy + 1.1 * side,
                oz + (1.2 - 0.08 * axis) * side,
                f"cube colour: limb {axis + 1} braces (cannot be lifted)",
                LIMB_COLORS[axis],
                12,
            )
        )
    return _entity(
        "cspace/frame",
        0,
        {"cspace_scale": repr(layout.cspace_scale)},
        lines=[
            _line(pts, (0.5, 0.5, 0.5, 1.0), 1.5, LinePrimitive.LINE_LIST),
            _line(ticks, _WALL_RGBA, 1.5, LinePrimitive.LINE_LIST),
        ],
        texts=texts,
    )


# The most a CubePrimitive can add to a message: every field set, plus its tag and length.
_CUBE_BYTES = (
    CubePrimitive(
        pose=Pose(
            position=Vector3(x=1.5, y=1.5, z=1.5),
            orientation=Quaternion(x=0.5, y=0.5, z=0.5, w=0.5),
        ),
        size=Vector3(x=1.5, y=1.5, z=1.5),
        color=Color(r=0.5, g=0.5, b=0.5, a=0.5),
    ).ByteSize()
    + 4
)


def _cube_order(cubes: Boxes) -> np.ndarray:
    if len(cubes) <= MAX_VIZ_CUBES:
        return np.arange(len(cubes))
    vol = np.prod(cubes.upper - cubes.lower, axis=1)
    return np.sort(np.argsort(-vol, kind="stable")[:MAX_VIZ_CUBES])


def cspace_scenes(
    tunnel: Tunnel, cubes: Boxes | None, footholds: np.ndarray, layout: VizLayout
) -> Iterator[SceneUpdate]:
    """The cubes coloured by orientation (the limb that cannot be lifted), and the gait as a
    path through c-space; split into several SceneUpdates so each stays under the size bound."""
    ox, oy, oz = layout.cspace_origin
    cs = layout.cspace_scale
    path = [_p3(ox + f[0] * cs, oy + f[1] * cs, oz + f[2] * cs) for f in footholds]
    first = [_cspace_frame(tunnel, layout)]
    if path:
        first.append(
            _entity(
                "cspace/gait",
                0,
                lines=[_line(path, _HIGHLIGHT_RGBA, 3.0)],
                spheres=[
                    _sphere(path[0], 0.01 * tunnel.total_length * cs, (0.0, 0.0, 0.0, 1.0)),
                    _sphere(path[-1], 0.01 * tunnel.total_length * cs, _HIGHLIGHT_RGBA),
                ],
            )
        )
    yield SceneUpdate(entities=first)
    if cubes is None or len(cubes) == 0:
        return
    order = _cube_order(cubes)
    centre = (0.5 * (cubes.lower + cubes.upper))[order] * cs + np.array([ox, oy, oz])
    size = (cubes.upper - cubes.lower)[order] * cs
    orient = cubes.orientation[order].astype(int)
    per_part = max(1, (MAX_MESSAGE_BYTES - 4096) // _CUBE_BYTES)
    meta = {"cubes_total": str(len(cubes)), "cubes_shown": str(len(order))}
    colors = {o: _color(LIMB_COLORS[o] if o >= 0 else _NONE_RGBA, 0.3) for o in (-1, 0, 1, 2)}
    centres, sizes, orients = centre.tolist(), size.tolist(), orient.tolist()
    for part, lo in enumerate(range(0, len(order), per_part)):
        entity = _entity(f"cspace/cubes/{part}", 0, meta)
        # Filled in place (the same bytes as CubePrimitive(pose=..., size=..., color=...),
        # about 3x faster: tens of thousands of cubes were half of a job's archive time).
        for i in range(lo, min(lo + per_part, len(order))):
            cube = entity.cubes.add()
            position = cube.pose.position
            position.x, position.y, position.z = centres[i]
            cube.pose.orientation.w = 1.0
            extent = cube.size
            extent.x, extent.y, extent.z = sizes[i]
            cube.color.CopyFrom(colors[orients[i]])
        yield SceneUpdate(entities=[entity])


def _sphere(p: Point3, radius: float, rgba: Sequence[float]) -> SpherePrimitive:
    d = 2.0 * radius
    return SpherePrimitive(
        pose=_pose(p.x, p.y, p.z), size=Vector3(x=d, y=d, z=d), color=_color(rgba)
    )


def gait_scene(
    index: int,
    steps: Sequence[dict[str, Any]],
    tunnel: Tunnel,
    robot_radius: float,
    layout: VizLayout,
) -> SceneUpdate:
    """Step ``index`` at t = index s: footholds, legs to the reach disc's centre, the reach disc
    (radius R around the smallest enclosing circle's centre), the moved limb highlighted (its
    previous foothold, the move, its tolerance segment), and the posture in c-space."""
    step = steps[index]
    k, cs = layout.scale, layout.cspace_scale
    pts = np.asarray(step["points"], dtype=float)
    centre = enclosing_centre(pts)
    moved = step["moved_limb"]
    foot_r = 0.05 * robot_radius * k
    spheres = [
        _sphere(
            _at(p * k),
            foot_r * (1.6 if moved == limb + 1 else 1.0),
            _HIGHLIGHT_RGBA if moved == limb + 1 else LIMB_COLORS[limb],
        )
        for limb, p in enumerate(pts)
    ]
    texts = [
        _text(p[0] * k, p[1] * k, 0.02, f"L{limb + 1}", LIMB_COLORS[limb])
        for limb, p in enumerate(pts)
    ]
    ang = np.linspace(0.0, 2.0 * np.pi, 73)
    disc = [
        _p3(
            (centre[0] + robot_radius * math.cos(a)) * k,
            (centre[1] + robot_radius * math.sin(a)) * k,
        )
        for a in ang
    ]
    legs = [q for p in pts for q in (_at(centre * k, 0.01), _at(p * k, 0.01))]
    lines = [
        _line(disc, (0.3, 0.3, 0.8, 1.0), 2.0),
        _line(legs, (0.2, 0.2, 0.2, 1.0), 3.0, LinePrimitive.LINE_LIST),
    ]
    cylinders = [
        CylinderPrimitive(
            pose=_pose(centre[0] * k, centre[1] * k, -0.005),
            size=Vector3(x=2 * robot_radius * k, y=2 * robot_radius * k, z=0.01),
            bottom_scale=1.0,
            top_scale=1.0,
            color=_color((0.3, 0.3, 0.8, 1.0), 0.12),
        )
    ]
    for limb in range(3):
        lo, hi = step["segments"][limb]
        if hi > lo:
            ends = tunnel.point(np.array([lo, hi]), np.full(2, step["walls"][limb] - 1)) * k
            lines.append(_line([_at(ends[0], 0.01), _at(ends[1], 0.01)], LIMB_COLORS[limb], 8.0))
    label = f"step {index}/{len(steps) - 1}"
    if moved is not None and index > 0:
        prev = np.asarray(steps[index - 1]["points"][moved - 1], dtype=float) * k
        new = pts[moved - 1] * k
        lines.append(_line([_at(prev, 0.02), _at(new, 0.02)], _HIGHLIGHT_RGBA, 5.0))
        spheres.append(_sphere(_at(prev), foot_r * 0.7, (0.6, 0.6, 0.6, 0.6)))
        label += f": limb {moved} moved to s = {step['footholds'][moved - 1]:.6g}"
    top = float(np.max(np.concatenate([tunnel.start[:, 1], tunnel.end[:, 1]]))) * k
    texts.append(
        _text(centre[0] * k, top + 0.5 * robot_radius * k, 0.0, label, (0.0, 0.0, 0.0, 1.0), 16)
    )
    ox, oy, oz = layout.cspace_origin
    f = np.asarray(step["footholds"], dtype=float)
    seg = np.asarray(step["segments"], dtype=float)
    box_c = 0.5 * (seg[:, 0] + seg[:, 1]) * cs
    # A point segment still gets a visible thickness.
    box_s = np.maximum(seg[:, 1] - seg[:, 0], 0.004 * tunnel.total_length) * cs
    posture = _p3(ox + f[0] * cs, oy + f[1] * cs, oz + f[2] * cs)
    cspace = _entity(
        "gait/cspace",
        index,
        spheres=[_sphere(posture, 0.012 * tunnel.total_length * cs, _HIGHLIGHT_RGBA)],
        cubes=[
            CubePrimitive(
                pose=_pose(ox + box_c[0], oy + box_c[1], oz + box_c[2]),
                size=Vector3(x=box_s[0], y=box_s[1], z=box_s[2]),
                color=_color(_HIGHLIGHT_RGBA, 0.35),
            )
        ],
    )
    meta = {
        "step": str(index),
        "moved_limb": "" if moved is None else str(moved),
        "footholds": ",".join(f"{v:.6g}" for v in f),
    }
    robot = _entity(
        "gait/robot", index, meta, spheres=spheres, lines=lines, texts=texts, cylinders=cylinders
    )
    # Clear what the previous step drew (its entities are older than this message).
    wipe = SceneEntityDeletion(timestamp=Timestamp(seconds=index), type=SceneEntityDeletion.ALL)
    return SceneUpdate(deletions=[wipe], entities=[robot, cspace])


_REACHED_RGBA = (0.17, 0.63, 0.17, 1.0)
_BLOCKED_RGBA = (0.84, 0.15, 0.16, 1.0)


def proof_scene(tunnel: Tunnel, reached_walls: Sequence[int], layout: VizLayout) -> SceneUpdate:
    """Where a design is blocked: the walls the proof's reachable region touches in green, the
    walls it never reaches in red (``reached_walls`` 1-based)."""
    k = layout.scale
    reached: list[Point3] = []
    blocked: list[Point3] = []
    for i in range(tunnel.n_walls):
        ends = [_at(tunnel.start[i] * k, 0.01), _at(tunnel.end[i] * k, 0.01)]
        (reached if i + 1 in set(reached_walls) else blocked).extend(ends)
    lines = []
    if reached:
        lines.append(_line(reached, _REACHED_RGBA, 8.0, LinePrimitive.LINE_LIST))
    if blocked:
        lines.append(_line(blocked, _BLOCKED_RGBA, 8.0, LinePrimitive.LINE_LIST))
    entity = _entity(
        "proof/walls",
        0,
        {"reached_walls": ",".join(str(w) for w in reached_walls)},
        lines=lines,
    )
    return SceneUpdate(entities=[entity])
