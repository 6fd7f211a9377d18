"""The large JSON channels of the archive: cells, cubes and the sub-cube graph.

Cubes and graph nodes can number in the millions, so tables are written by columns (one array
per field, row i of a block being table row ``first + i``: far cheaper to encode and to decode
than one object per row) and split into parts. A part holds at most ``budget // worst_row``
rows, where ``worst_row`` is what one row adds to the message when every float is as long as a
float's JSON can be and every integer as wide as the table allows: each message then stays
under :data:`MAX_MESSAGE_BYTES` whatever the data, the number of parts is known before the
first is written, and only one part is in memory at a time.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import orjson

from pcg.model import Boxes, GraphRecord, PlanOutput, Proof, Stats
from pcg.tunnel import Tunnel

from .schemas import MAX_MESSAGE_BYTES

_WORST_FLOAT = -1.2345678901234567e-308  # the longest repr a float64 has (24 characters)
_HEADER_ALLOWANCE = 16 * 1024  # room for a part's header fields next to its rows

Column = tuple[str, Callable[[int, int], Any], Any]
"""(name, values(lo, hi) -> rows lo..hi-1 as a C-contiguous array, the widest value it holds)."""


def dumps(obj: Any) -> bytes:
    """Compact strict JSON (NaN and infinities are refused)."""
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()


def _dumps_np(obj: Any) -> bytes:
    # orjson writes numpy arrays directly (and round-trips floats exactly), an order of
    # magnitude faster than json on millions of rows; it would write NaN as null, so every
    # float column is checked finite before (see _finite).
    return orjson.dumps(obj, option=orjson.OPT_SERIALIZE_NUMPY)


def _finite(name: str, values: np.ndarray) -> np.ndarray:
    if not np.all(np.isfinite(values)):
        raise ValueError(f"{name} holds non-finite values; JSON cannot carry them")
    return np.ascontiguousarray(values, dtype=float)


def cell_messages(output: PlanOutput, radius: float) -> list[dict[str, Any]]:
    """One message per non-empty cell (the distinct walls and bounds of the convex sets)."""
    cells: dict[tuple[tuple[int, ...], tuple[float, ...], tuple[float, ...]], dict[str, Any]] = {}
    for i, rec in enumerate(output.sets):
        lower = np.asarray(rec.lower, float).tolist()
        upper = np.asarray(rec.upper, float).tolist()
        walls = [int(v) + 1 for v in rec.walls]
        key = (tuple(walls), tuple(lower), tuple(upper))
        cell = cells.setdefault(
            key, {"index": len(cells), "walls": walls, "lower": lower, "upper": upper, "sets": []}
        )
        cell["sets"].append(
            {
                "set": i,
                "orientation": int(rec.orientation) + 1,
                "A": np.asarray(rec.A, float).reshape(-1, 3).tolist(),
                "b": np.asarray(rec.b, float).reshape(-1).tolist(),
                "reach_radius": radius,
            }
        )
    return list(cells.values())


@dataclass(frozen=True)
class _Table:
    """A table of ``count`` rows written as column blocks under ``key`` of each message."""

    key: str
    count: int
    columns: Sequence[Column]

    def block(self, lo: int, hi: int) -> dict[str, Any]:
        return {"first": lo, "count": hi - lo, **{name: f(lo, hi) for name, f, _ in self.columns}}

    def _worst(self, rows: int) -> int:
        wide = -(10 ** len(str(max(self.count, 1))))
        return len(
            _dumps_np(
                {"first": wide, "count": wide, **{name: [w] * rows for name, _, w in self.columns}}
            )
        )

    def rows_per_part(self, budget: int) -> int:
        row = self._worst(2) - self._worst(1)
        return max(1, (budget - self._worst(1)) // row)


def _box_columns(boxes: Boxes, parent_key: str, parent: np.ndarray) -> list[Column]:
    """Corners, parent, orientation (1-based; 0 = none) and liftable limbs of each box."""
    lower = _finite("lower corners", np.asarray(boxes.lower).reshape(-1, 3))
    upper = _finite("upper corners", np.asarray(boxes.upper).reshape(-1, 3))
    orient = np.ascontiguousarray(np.maximum(np.asarray(boxes.orientation, dtype=np.int64), -1) + 1)
    lift = np.ascontiguousarray(np.asarray(boxes.liftable, dtype=bool).reshape(-1, 3))
    parent = np.ascontiguousarray(parent, dtype=np.int64)
    parent_width = _width(parent)
    corner = [_WORST_FLOAT] * 3
    return [
        ("lower", lambda lo, hi: lower[lo:hi], corner),
        ("upper", lambda lo, hi: upper[lo:hi], corner),
        (parent_key, lambda lo, hi: parent[lo:hi], parent_width),
        ("orientation", lambda lo, hi: orient[lo:hi], 3),
        ("liftable", lambda lo, hi: lift[lo:hi], [False] * 3),
    ]


def _width(values: np.ndarray) -> int:
    """A negative integer at least as wide in JSON as any of ``values``."""
    biggest = int(np.max(np.abs(values))) if values.size else 0
    return -int(10 ** len(str(max(biggest, 1))))


def cube_messages(cubes: Boxes | None, output: PlanOutput, tunnel: Tunnel) -> Iterator[bytes]:
    """The ``/pcg/cubes`` messages (none without cubes).

    A cube's cell is found from its centre (a cube lies in one cell). Its ``set`` is the
    planner's ``set_index`` when that names, for every cube, a convex set of the cube's own
    cell; otherwise (the automatic mode numbers its boxes instead) the column is -1 throughout.
    """
    if cubes is None:
        return
    centre = 0.5 * (np.asarray(cubes.lower, float) + np.asarray(cubes.upper, float))
    walls = np.ascontiguousarray(tunnel.wall_of(centre).reshape(-1, 3) + 1, dtype=np.int64)
    set_walls = np.array(
        [[int(v) + 1 for v in rec.walls] for rec in output.sets], dtype=np.int64
    ).reshape(-1, 3)
    sets = np.asarray(cubes.set_index, dtype=np.int64).reshape(-1)
    header: dict[str, Any] = {"total": len(cubes)}
    valid = bool(np.all((sets >= 0) & (sets < len(set_walls))))
    if not (valid and np.array_equal(set_walls[sets] if len(sets) else walls, walls)):
        sets = np.full(len(cubes), -1, dtype=np.int64)
        header["note"] = "set is -1: the planner's boxes are not numbered by convex set"
    columns = _box_columns(cubes, "set", sets) + [
        ("cell", lambda lo, hi: walls[lo:hi], [_width(walls)] * 3)
    ]
    yield from _parts(header, [_Table("cubes", len(cubes), columns)])


def graph_messages(
    graph: GraphRecord | None, start: Any, target: Any, stats: Stats | None = None
) -> Iterator[bytes]:
    """The ``/pcg/subcube_graph`` messages: the node parts, then the edge parts, each under
    :data:`MAX_MESSAGE_BYTES` (a single part with empty blocks when there is no graph)."""
    terminals = {"S": {"node": -1, "posture": start}, "T": {"node": -2, "posture": target}}
    counts = (
        {}
        if stats is None
        else {
            "planner_counts": {
                k: int(getattr(stats, k)) for k in ("subcubes", "graph_nodes", "graph_edges")
            }
        }
    )
    if graph is None:
        header: dict[str, Any] = {
            "implicit": False,
            "note": "the planner returned no graph",
            "total_nodes": 0,
            "total_edges": 0,
            "terminals": terminals,
            **counts,
        }
        empty = np.zeros((0, 3))
        nodes = _Table(
            "nodes",
            0,
            _box_columns(
                Boxes(empty, empty, np.zeros(0), np.zeros(0), np.zeros((0, 3), bool)),
                "cube",
                np.zeros(0),
            ),
        )
        yield from _parts(header, [nodes, _Table("edges", 0, _edge_columns(np.zeros((0, 3))))])
        return
    n = len(graph.nodes)
    edges = np.column_stack(
        [
            np.asarray(graph.edges, dtype=np.int64).reshape(-1, 2),
            np.asarray(graph.edge_limb, dtype=np.int64).reshape(-1) + 1,
        ]
    )
    header = {
        "implicit": bool(graph.implicit),
        "total_nodes": n,
        "total_edges": int(edges.shape[0]),
        "terminals": terminals,
        **counts,
    }
    if graph.implicit:
        header["note"] = (
            "implicit graph: the search generated it lazily; these nodes and "
            "edges are the ones it recorded, not every edge of the arrangement"
        )
    nodes = _Table("nodes", n, _box_columns(graph.nodes, "cube", graph.nodes.set_index))
    yield from _parts(header, [nodes, _Table("edges", int(edges.shape[0]), _edge_columns(edges))])


def _edge_columns(edges: np.ndarray) -> list[Column]:
    wide = _width(edges[:, :2]) if edges.size else -10
    a, b, limb = (np.ascontiguousarray(edges[:, j]) for j in range(3))
    return [
        ("a", lambda lo, hi: a[lo:hi], wide),
        ("b", lambda lo, hi: b[lo:hi], wide),
        ("limb", lambda lo, hi: limb[lo:hi], 3),
    ]


def _parts(header: dict[str, Any], tables: Sequence[_Table]) -> Iterator[bytes]:
    """Messages ``{part, parts, **header, <key>: block}``: each table's rows in order, cut into
    parts of at most ``rows_per_part`` rows; every message has a block for every table (an empty
    one where the part holds none of its rows)."""
    budget = MAX_MESSAGE_BYTES - _HEADER_ALLOWANCE - len(_dumps_np(header))
    spans: list[tuple[int, int, int]] = []
    for t, table in enumerate(tables):
        per_part = table.rows_per_part(budget)
        spans += [
            (t, lo, min(lo + per_part, table.count)) for lo in range(0, table.count, per_part)
        ]
    if not spans:
        spans = [(0, 0, 0)]
    for k, (t, lo, hi) in enumerate(spans):
        message: dict[str, Any] = {"part": k, "parts": len(spans), **header}
        for u, table in enumerate(tables):
            message[table.key] = table.block(lo, hi) if u == t else table.block(0, 0)
        yield _dumps_np(message)


MAX_PROOF_BOXES = 20_000
"""The /pcg/proof message lists at most this many boxes of the reachable region."""


def proof_message(proof: Proof, n_walls: int) -> dict[str, Any]:
    """The /pcg/proof message (schemas.archive.ProofMessage) of a proof of no path."""
    k = min(MAX_PROOF_BOXES, int(proof.lower.shape[0]))
    reached = [int(w) for w in proof.reached_walls]
    return {
        "kind": proof.kind,
        "resolution": float(proof.resolution),
        "boxes": int(proof.boxes),
        "reached_walls": reached,
        "never_reached_walls": [w for w in range(1, n_walls + 1) if w not in reached],
        "reached_boxes": int(proof.lower.shape[0]),
        "lower": _finite("proof.lower", proof.lower[:k]).tolist(),
        "upper": _finite("proof.upper", proof.upper[:k]).tolist(),
        "walls": (np.asarray(proof.walls[:k], dtype=int) + 1).tolist(),
        "truncated": k < proof.lower.shape[0],
    }
