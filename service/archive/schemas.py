"""Names and JSON schemas of the MCAP plan archive, in one place.

The topic names are fixed by the contract (``docs/contract.md``); the JSON schemas of the
``/pcg/*`` channels are generated from the pydantic models of :mod:`schemas.archive`, which
describe exactly what :mod:`service.archive.writer` writes on each of them. Walls and limbs
are 1-based in every message, as in the plan result; sub-cube graph nodes ``-1`` and ``-2``
stand for the start S and the target T. Lengths and s are in the request's unit.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel

from schemas.archive import CellMessage, CubeBatch, GaitStep, ProofMessage, SubcubeGraphPart
from schemas.request import PlanRequest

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

MESSAGE_MODELS: dict[str, type[BaseModel]] = {
    TOPIC_REQUEST: PlanRequest,
    TOPIC_CELLS: CellMessage,
    TOPIC_CUBES: CubeBatch,
    TOPIC_GRAPH: SubcubeGraphPart,
    TOPIC_GAIT: GaitStep,
    TOPIC_PROOF: ProofMessage,
}
"""The pydantic model (``schemas.archive``) of every message on each JSON topic."""

_DRAFT = "https://json-schema.org/draft/2020-12/schema"


def _inline(node: Any, defs: dict[str, Any]) -> Any:
    """``node`` with every ``{"$ref": "#/$defs/X"}`` replaced by X (the models nest, never
    recurse): readers of the archive that do not resolve references see whole schemas."""
    if isinstance(node, dict):
        ref = node.get("$ref")
        if isinstance(ref, str) and ref.startswith("#/$defs/"):
            rest = {k: v for k, v in node.items() if k != "$ref"}
            return {**_inline(defs[ref.removeprefix("#/$defs/")], defs), **_inline(rest, defs)}
        return {k: _inline(v, defs) for k, v in node.items()}
    if isinstance(node, list):
        return [_inline(v, defs) for v in node]
    return node


def message_schema(topic: str) -> dict[str, Any]:
    """The JSON schema (draft 2020-12, self-contained) of the messages on ``topic``, generated
    from its model and titled with the topic's schema name."""
    schema = MESSAGE_MODELS[topic].model_json_schema()
    defs = schema.pop("$defs", {})
    inlined: dict[str, Any] = _inline(schema, defs)
    return {"$schema": _DRAFT, **inlined, "title": SCHEMA_NAMES[topic]}


JSON_SCHEMAS: dict[str, dict[str, Any]] = {topic: message_schema(topic) for topic in JSON_TOPICS}
"""The schema stored for each JSON topic (``/pcg/*``) of an archive."""

LIMB_COLORS: tuple[tuple[float, float, float, float], ...] = (
    (0.84, 0.15, 0.16, 1.0),  # limb 1: red
    (0.17, 0.63, 0.17, 1.0),  # limb 2: green
    (0.12, 0.47, 0.71, 1.0),  # limb 3: blue
)
"""RGBA of limbs 1, 2, 3 (and of the c-space axes s1, s2, s3) in every picture."""
