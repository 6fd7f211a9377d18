"""Tunnel geometry: walls as directed segments, the arc-length parameter s over them.

Free space lies on the LEFT of each wall (start -> end). Wall i covers s in
[offset[i], offset[i] + length[i]]; x(s) = start[i] + (s - offset[i]) * tangent[i], and the
inward normal is the tangent rotated by +90 degrees.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from .bounds import MAX_COORDINATE
from .errors import InvalidRequest

SHORTEST_WALL_FRACTION = 1e-9
"""A wall shorter than this fraction of the tunnel's extent (its largest |coordinate| or its
bounding-box diagonal) has no well-defined direction in float64: it counts as zero length."""

WallTriple = tuple[int, int, int]
"""The 0-based wall of each of the three limbs."""


def wall_triple(walls: Iterable[int | np.integer]) -> WallTriple:
    """Three wall indices (a sequence or an array) as a tuple of Python ints."""
    a, b, c = (int(w) for w in walls)
    return a, b, c


@dataclass(frozen=True)
class Tunnel:
    """Stacked wall geometry; all arrays are indexed by 0-based wall number.

    start, end, tangent, normal : (n, 2); length, offset : (n,).
    """

    start: np.ndarray
    end: np.ndarray
    tangent: np.ndarray
    normal: np.ndarray
    length: np.ndarray
    offset: np.ndarray

    @property
    def n_walls(self) -> int:
        return int(self.length.shape[0])

    @property
    def diagonal(self) -> float:
        """Length of the diagonal of the walls' bounding box (> 0)."""
        points = np.concatenate([self.start, self.end])
        return float(np.hypot(*(points.max(axis=0) - points.min(axis=0))))

    @property
    def total_length(self) -> float:
        return float(self.offset[-1] + self.length[-1])

    def wall_of(self, s: np.ndarray) -> np.ndarray:
        """0-based wall index of each s (a point shared by two walls goes to the later wall,
        except at the very end of the last one): the contract's default for a start or target
        foothold that names no wall."""
        s = np.asarray(s, dtype=float)
        idx = np.searchsorted(self.offset, s, side="right") - 1
        return np.clip(idx, 0, self.n_walls - 1)

    def walls_holding(self, s: float, slack: float) -> list[int]:
        """The 0-based walls whose interval [l_i, l_i + length_i] holds s to within ``slack``:
        one wall, or two consecutive ones when s is (next to) the end of one and the start of
        the next."""
        lo, hi = self.offset - slack, self.offset + self.length + slack
        return np.flatnonzero((lo <= s) & (s <= hi)).tolist()

    def gap_after(self, wall: int) -> float:
        """Distance from the end of ``wall`` (0-based) to the start of the next wall: 0 where
        they join at a vertex."""
        return float(np.hypot(*(self.start[wall + 1] - self.end[wall])))

    def point(self, s: np.ndarray, wall: np.ndarray | None = None) -> np.ndarray:
        """Planar point(s) of s; ``wall`` picks the wall where s lies on a shared endpoint."""
        s = np.asarray(s, dtype=float)
        w = self.wall_of(s) if wall is None else np.asarray(wall)
        local = (s - self.offset[w])[..., None]
        return self.start[w] + local * self.tangent[w]


def build_tunnel(walls: np.ndarray) -> Tunnel:
    """Validate an (n, 2, 2) wall array and return its geometry.

    Raises InvalidRequest naming ``tunnel.walls`` or the exact coordinate
    (``tunnel.walls[i].start[0]``) when there are fewer than two walls, a coordinate is not
    finite or larger than MAX_COORDINATE in magnitude, or a wall has (next to) zero length.
    """
    arr = np.asarray(walls, dtype=float)
    if arr.ndim != 3 or arr.shape[1:] != (2, 2):
        raise InvalidRequest("tunnel.walls", "each wall needs a start and an end point [x, y]")
    if arr.shape[0] < 2:
        raise InvalidRequest("tunnel.walls", f"a tunnel needs at least 2 walls, got {arr.shape[0]}")
    for i, end, axis in zip(*np.nonzero(~(np.abs(arr) <= MAX_COORDINATE)), strict=True):
        field = f"tunnel.walls[{i}].{('start', 'end')[end]}[{axis}]"
        value = arr[i, end, axis]
        if not np.isfinite(value):
            raise InvalidRequest(field, "coordinates must be finite numbers")
        raise InvalidRequest(
            field, f"|{value:g}| is larger than {MAX_COORDINATE:g}; use a larger length unit"
        )
    start, end = arr[:, 0], arr[:, 1]
    delta = end - start
    length = np.hypot(delta[:, 0], delta[:, 1])
    points = arr.reshape(-1, 2)
    extent = max(
        float(np.max(np.abs(points))),
        float(np.hypot(*(points.max(axis=0) - points.min(axis=0)))),
    )
    for bad in np.flatnonzero(length <= SHORTEST_WALL_FRACTION * extent).tolist():
        reason = (
            "wall has zero length (start equals end)"
            if length[bad] == 0
            else f"wall has next to zero length ({length[bad]:g}, less than "
            f"{SHORTEST_WALL_FRACTION:g} of the tunnel's extent {extent:g})"
        )
        raise InvalidRequest(f"tunnel.walls[{bad}]", reason)
    tangent = delta / length[:, None]
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    offset = np.concatenate([[0.0], np.cumsum(length)[:-1]])
    return Tunnel(start, end, tangent, normal, length, offset)


def segment_distances(tunnel: Tunnel) -> np.ndarray:
    """(n, n) matrix of the smallest distance between every pair of walls."""
    a0, a1 = tunnel.start, tunnel.end

    def point_segment(p: np.ndarray, s0: np.ndarray, s1: np.ndarray) -> np.ndarray:
        # p: (n, 1, 2) against segments (1, n, 2)
        d = s1 - s0
        t = np.clip(np.sum((p - s0) * d, axis=-1) / np.sum(d * d, axis=-1), 0.0, 1.0)
        return np.linalg.norm(p - (s0 + t[..., None] * d), axis=-1)

    p0, p1 = a0[:, None, :], a1[:, None, :]
    q0, q1 = a0[None, :, :], a1[None, :, :]
    dist = np.minimum.reduce(
        [
            point_segment(p0, q0, q1),
            point_segment(p1, q0, q1),
            point_segment(q0.transpose(1, 0, 2), p0.transpose(1, 0, 2), p1.transpose(1, 0, 2)).T,
            point_segment(q1.transpose(1, 0, 2), p0.transpose(1, 0, 2), p1.transpose(1, 0, 2)).T,
        ]
    )
    # Crossing segments have distance 0 although no endpoint is close.
    cross = _segments_cross(a0, a1)
    dist[cross] = 0.0
    return dist


def _segments_cross(a0: np.ndarray, a1: np.ndarray) -> np.ndarray:
    def orient(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
        return np.sign(
            (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
            - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])
        )

    p, q = a0[:, None], a1[:, None]
    r, t = a0[None, :], a1[None, :]
    return (orient(p, q, r) * orient(p, q, t) < 0) & (orient(r, t, p) * orient(r, t, q) < 0)
