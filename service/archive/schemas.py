"""Names and JSON schemas of the MCAP plan archive, in one place.

The topic names are fixed by the contract (``docs/contract.md``); the schemas describe exactly
what :mod:`service.archive.writer` writes on each JSON channel. Walls and limbs are 1-based in
every message, as in the plan result; sub-cube graph nodes ``-1`` and ``-2`` stand for the start
S and the target T. Lengths and s are in the request's unit.
"""

from __future__ import annotations

from typing import Any

from schemas.archive import ProofMessage

TOPIC_REQUEST = "/pcg/request"
TOPIC_CELLS = "/pcg/cells"
TOPIC_CUBES = "/pcg/cubes"
TOPIC_GRAPH = "/pcg/subcube_graph"
TOPIC_GAIT = "/pcg/gait"
TOPIC_VIZ_TUNNEL = "/viz/tunnel"
TOPIC_VIZ_CSPACE = "/viz/cspace"
TOPIC_VIZ_GAIT = "/viz/gait"
TOPIC_PROOF = "/pcg/proof"
TOPIC_VIZ_PROOF = "/viz/proof"

JSON_TOPICS = (TOPIC_REQUEST, TOPIC_CELLS, TOPIC_CUBES, TOPIC_GRAPH, TOPIC_GAIT, TOPIC_PROOF)
VIZ_TOPICS = (TOPIC_VIZ_TUNNEL, TOPIC_VIZ_CSPACE, TOPIC_VIZ_GAIT, TOPIC_VIZ_PROOF)
ALL_TOPICS = JSON_TOPICS + VIZ_TOPICS

SCENE_UPDATE = "foxglove.SceneUpdate"
FRAME_ID = "pcg"
"""All scene entities share one frame, so Foxglove needs no transforms to show them together."""

METADATA_NAME = "pcg"
"""Name of the metadata record (planner version, parameters, run times, result summary)."""

MAX_MESSAGE_BYTES = 1 << 20
"""Upper bound on one serialized message; large tables are split into parts below it."""

SCHEMA_NAMES = {
    TOPIC_REQUEST: "pcg.PlanRequest",
    TOPIC_CELLS: "pcg.Cell",
    TOPIC_CUBES: "pcg.CubeBatch",
    TOPIC_GRAPH: "pcg.SubcubeGraphPart",
    TOPIC_GAIT: "pcg.GaitStep",
    TOPIC_PROOF: "pcg.Proof",
}

_DRAFT = "https://json-schema.org/draft/2020-12/schema"


def _vec(n: int, item: dict[str, Any], description: str) -> dict[str, Any]:
    return {
        "type": "array",
        "items": item,
        "minItems": n,
        "maxItems": n,
        "description": description,
    }


_NUM = {"type": "number"}
_INT = {"type": "integer"}
_LIMB = {"type": "integer", "minimum": 1, "maximum": 3}
_WALL = {"type": "integer", "minimum": 1}
_POINT = _vec(2, _NUM, "[x, y] in the plane")
_S3 = _vec(3, _NUM, "(s1, s2, s3): s of limbs 1, 2, 3")
_WALLS3 = _vec(3, _WALL, "1-based wall of limbs 1, 2, 3")


def _part_fields(what: str) -> dict[str, Any]:
    return {
        "part": {"type": "integer", "minimum": 0, "description": "0-based index of this part"},
        "parts": {
            "type": "integer",
            "minimum": 1,
            "description": f"number of parts the {what} "
            "is split into (each message stays under the size bound)",
        },
    }


REQUEST_SCHEMA: dict[str, Any] = {
    "$schema": _DRAFT,
    "title": SCHEMA_NAMES[TOPIC_REQUEST],
    "description": "The plan request as received (the contract's request document).",
    "type": "object",
    "required": ["tunnel", "friction", "robot_radius", "start", "target"],
    "additionalProperties": False,
    "properties": {
        "tunnel": {
            "type": "object",
            "required": ["walls"],
            "additionalProperties": False,
            "properties": {
                "walls": {
                    "type": "array",
                    "minItems": 2,
                    "description": "directed walls; free space on the LEFT of start -> end",
                    "items": {
                        "type": "object",
                        "required": ["start", "end"],
                        "additionalProperties": False,
                        "properties": {"start": _POINT, "end": _POINT},
                    },
                }
            },
        },
        "friction": {"type": "number", "description": "lower bound on the friction coefficient"},
        "robot_radius": {"type": "number", "description": "length R of a fully stretched limb"},
        "start": _S3,
        "target": _S3,
        "cubes_per_cell": {
            "oneOf": [{"type": "integer", "minimum": 1}, {"const": "auto"}],
            "description": "cubes per convex set (the paper's p) or auto",
        },
        "min_segment_fraction": {
            "type": "number",
            "description": "smallest tolerance of a "
            "moved limb in auto mode, as a fraction of robot_radius",
        },
        "arrangement": {
            "enum": ["lazy", "full"],
            "description": "sub-cube graph: implicit "
            "(lazy) or the paper's whole arrangement (full)",
        },
    },
}

CELL_SCHEMA: dict[str, Any] = {
    "$schema": _DRAFT,
    "title": SCHEMA_NAMES[TOPIC_CELLS],
    "description": "One non-empty cell I_i x I_j x I_k of contact c-space with its gait-feasible "
    "convex sets. A posture s lies in a set iff lower <= s <= upper, A s <= b, and "
    "its three footholds fit in a disc of radius reach_radius.",
    "type": "object",
    "required": ["index", "walls", "lower", "upper", "sets"],
    "properties": {
        "index": {"type": "integer", "minimum": 0, "description": "0-based cell number"},
        "walls": _WALLS3,
        "lower": _vec(3, _NUM, "lower cell bound in s per limb"),
        "upper": _vec(3, _NUM, "upper cell bound in s per limb"),
        "sets": {
            "type": "array",
            "minItems": 1,
            "items": {
                "type": "object",
                "required": ["set", "orientation", "A", "b", "reach_radius"],
                "properties": {
                    "set": {
                        "type": "integer",
                        "minimum": 0,
                        "description": "0-based index of the convex set (cubes refer to it)",
                    },
                    "orientation": {
                        **_LIMB,
                        "description": "the limb shared by both equilibria: "
                        "it cannot be lifted (the set's orientation vector)",
                    },
                    "A": {
                        "type": "array",
                        "items": _vec(3, _NUM, "one row of A"),
                        "description": "linear constraints A s <= b (friction, with margin)",
                    },
                    "b": {"type": "array", "items": _NUM},
                    "reach_radius": {"type": "number", "description": "robot radius R"},
                },
            },
        },
    },
}


def _column(item: dict[str, Any], description: str) -> dict[str, Any]:
    return {"type": "array", "items": item, "description": description}


def _block(what: str, columns: dict[str, Any]) -> dict[str, Any]:
    """A block of table rows by columns: every column has ``count`` entries, entry i being
    row ``first + i``."""
    return {
        "type": "object",
        "description": f"a block of {what} by columns: entry i of every column is row first + i",
        "required": ["first", "count", *columns],
        "additionalProperties": False,
        "properties": {
            "first": {
                "type": "integer",
                "minimum": 0,
                "description": "0-based index of the block's first row",
            },
            "count": {
                "type": "integer",
                "minimum": 0,
                "description": "rows in this block (length of each column)",
            },
            **columns,
        },
    }


_BOX_COLUMNS: dict[str, Any] = {
    "lower": _column(_vec(3, _NUM, "(s1, s2, s3)"), "lower corner of each box"),
    "upper": _column(_vec(3, _NUM, "(s1, s2, s3)"), "upper corner of each box"),
    "orientation": _column(
        {"type": "integer", "minimum": 0, "maximum": 3},
        "limb that cannot be lifted (the orientation vector); 0 when there "
        "is none (a box in several sets, or a start/target state)",
    ),
    "liftable": _column(
        _vec(3, {"type": "boolean"}, "limbs 1, 2, 3"),
        "per limb: may it be lifted from (or placed into) every posture of the box",
    ),
}

CUBES_SCHEMA: dict[str, Any] = {
    "$schema": _DRAFT,
    "title": SCHEMA_NAMES[TOPIC_CUBES],
    "description": "A block of the maximal cubes (axis-aligned boxes in contact c-space) inside "
    "the convex sets. Cube first + i has corners lower[i], upper[i].",
    "type": "object",
    "required": ["part", "parts", "total", "cubes"],
    "properties": {
        **_part_fields("cube table"),
        "total": {"type": "integer", "minimum": 0, "description": "number of cubes in all parts"},
        "note": {"type": "string"},
        "cubes": _block(
            "cubes",
            {
                **_BOX_COLUMNS,
                "set": _column(
                    {"type": "integer", "minimum": -1},
                    "owning convex set (the set field of /pcg/cells); -1 when the "
                    "planner does not number its boxes by set (see note)",
                ),
                "cell": _column(_WALLS3, "1-based walls of the owning cell"),
            },
        ),
    },
}

GRAPH_SCHEMA: dict[str, Any] = {
    "$schema": _DRAFT,
    "title": SCHEMA_NAMES[TOPIC_GRAPH],
    "description": "One part of the sub-cube graph the search used: a block of nodes (sub-cubes) "
    "or of edges (an edge lifts one limb and places it again). Parts come nodes "
    "first, then edges; the other block of a part is empty. Node -1 is S, -2 T.",
    "type": "object",
    "required": [
        "part",
        "parts",
        "implicit",
        "total_nodes",
        "total_edges",
        "terminals",
        "nodes",
        "edges",
    ],
    "properties": {
        **_part_fields("graph"),
        "implicit": {
            "type": "boolean",
            "description": "true when the search explored the graph "
            "lazily: nodes and edges are those it created, not the whole arrangement",
        },
        "note": {"type": "string"},
        "total_nodes": {"type": "integer", "minimum": 0},
        "total_edges": {"type": "integer", "minimum": 0},
        "planner_counts": {
            "type": "object",
            "description": "the plan's stats: subcubes, and graph_nodes / graph_edges as the "
            "planner counts them (graph_nodes may count S and T, or only the "
            "states the search reached)",
            "properties": {
                k: {"type": "integer", "minimum": 0}
                for k in ("subcubes", "graph_nodes", "graph_edges")
            },
        },
        "terminals": {
            "type": "object",
            "description": "the special nodes: -1 is the start S, -2 the target T",
            "properties": {
                "S": {"type": "object", "properties": {"node": {"const": -1}, "posture": _S3}},
                "T": {"type": "object", "properties": {"node": {"const": -2}, "posture": _S3}},
            },
        },
        "nodes": _block(
            "sub-cubes",
            {
                **_BOX_COLUMNS,
                "cube": _column(
                    {"type": "integer", "minimum": -1},
                    "parent cube (index into /pcg/cubes); -1 for none (S or T)",
                ),
            },
        ),
        "edges": _block(
            "edges",
            {
                "a": _column({"type": "integer", "minimum": -2}, "first node"),
                "b": _column({"type": "integer", "minimum": -2}, "second node"),
                "limb": _column(_LIMB, "the limb lifted and placed again"),
            },
        ),
    },
}

GAIT_SCHEMA: dict[str, Any] = {
    "$schema": _DRAFT,
    "title": SCHEMA_NAMES[TOPIC_GAIT],
    "description": "One 3-limb posture of the plan (a step of the plan result), logged at "
    "t = index seconds. Without the index fields it equals result.steps[index].",
    "type": "object",
    "required": ["index", "step_count", "footholds", "points", "walls", "moved_limb", "segments"],
    "properties": {
        "index": {"type": "integer", "minimum": 0, "description": "0 = start, last = target"},
        "step_count": {"type": "integer", "minimum": 1},
        "footholds": _S3,
        "points": _vec(3, _POINT, "the footholds in the plane"),
        "walls": _WALLS3,
        "moved_limb": {
            "oneOf": [_LIMB, {"type": "null"}],
            "description": "limb placed to reach this posture (null at the start)",
        },
        "segments": _vec(
            3,
            _vec(2, _NUM, "[lo, hi] in s"),
            "per limb the wall interval within which its footpad may lie",
        ),
    },
}

JSON_SCHEMAS: dict[str, dict[str, Any]] = {
    TOPIC_REQUEST: REQUEST_SCHEMA,
    TOPIC_CELLS: CELL_SCHEMA,
    TOPIC_CUBES: CUBES_SCHEMA,
    TOPIC_GRAPH: GRAPH_SCHEMA,
    TOPIC_GAIT: GAIT_SCHEMA,
    TOPIC_PROOF: ProofMessage.model_json_schema(),
}

LIMB_COLORS: tuple[tuple[float, float, float, float], ...] = (
    (0.84, 0.15, 0.16, 1.0),  # limb 1: red
    (0.17, 0.63, 0.17, 1.0),  # limb 2: green
    (0.12, 0.47, 0.71, 1.0),  # limb 3: blue
)
"""RGBA of limbs 1, 2, 3 (and of the c-space axes s1, s2, s3) in every picture."""
