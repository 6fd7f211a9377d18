"""The MCAP plan archive: one file per job, readable by Foxglove and by programs.

JSON channels (``/pcg/*``, jsonschema schemas from :mod:`service.archive.schemas`) hold the
request, the non-empty cells with their convex sets, every maximal cube, the sub-cube graph and
the gait; protobuf channels (``/viz/*``, schema ``foxglove.SceneUpdate``) draw the tunnel, the
cubes in contact c-space and one scene per step at t = k s. Chunks are zstd-compressed; the file
has a summary (statistics, chunk/message/metadata indexes), chunk and data-section CRCs, and a
metadata record ``pcg`` with the planner version, parameters and run times.

Examples
--------
>>> write_archive(path, request, output, result, {"job_id": "abc"})  # doctest: +SKIP
>>> read_archive(path)["/pcg/gait"][0]["footholds"]  # doctest: +SKIP
[280.0, 310.0, 330.0]
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import platform
import time
from collections.abc import Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, BinaryIO

import mcap
import numpy as np
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from mcap.writer import CompressionType, Writer
from mcap_protobuf.schema import build_file_descriptor_set

import pcg
from pcg.model import PlanOutput
from pcg.tunnel import Tunnel, build_tunnel
from service.atomic import atomic_file

from .reader import ArchiveCorruptError, read_archive, validate_archive
from .scenes import cspace_scenes, gait_scene, make_layout, proof_scene, tunnel_scene
from .schemas import (
    JSON_SCHEMAS,
    JSON_TOPICS,
    METADATA_NAME,
    SCENE_UPDATE,
    SCHEMA_NAMES,
    TOPIC_CELLS,
    TOPIC_CUBES,
    TOPIC_GAIT,
    TOPIC_GRAPH,
    TOPIC_PROOF,
    TOPIC_REQUEST,
    TOPIC_VIZ_CSPACE,
    TOPIC_VIZ_GAIT,
    TOPIC_VIZ_PROOF,
    TOPIC_VIZ_TUNNEL,
    VIZ_TOPICS,
)
from .tables import cell_messages, cube_messages, dumps, graph_messages, proof_message

__all__ = [
    "ArchiveCorruptError",
    "graph_messages",
    "read_archive",
    "validate_archive",
    "write_archive",
    "write_archive_to",
]

_NS = 1_000_000_000
_PARAMETERS = ("friction", "robot_radius", "cubes_per_cell", "min_segment_fraction", "arrangement")


class _ArchiveWriter(contextlib.AbstractContextManager["_ArchiveWriter"]):
    """One MCAP writer lifecycle. Every topic of the contract is registered up front, so an
    archive has all of them even when some carry no message (no gait without a path)."""

    def __init__(self, stream: BinaryIO) -> None:
        self._writer = Writer(
            stream, compression=CompressionType.ZSTD, enable_crcs=True, enable_data_crcs=True
        )
        self._writer.start(profile="", library=f"pcg {pcg.__version__}; mcap {mcap.__version__}")
        self._channels: dict[str, int] = {}
        self._sequence: dict[str, int] = {}
        for topic in JSON_TOPICS:
            schema = self._writer.register_schema(
                name=SCHEMA_NAMES[topic],
                encoding="jsonschema",
                data=json.dumps(JSON_SCHEMAS[topic]).encode(),
            )
            self._register(topic, schema, "json")
        scene = self._writer.register_schema(
            name=SCENE_UPDATE,
            encoding="protobuf",
            data=build_file_descriptor_set(SceneUpdate).SerializeToString(),
        )
        for topic in VIZ_TOPICS:
            self._register(topic, scene, "protobuf")

    def _register(self, topic: str, schema_id: int, encoding: str) -> None:
        self._channels[topic] = self._writer.register_channel(
            topic=topic, message_encoding=encoding, schema_id=schema_id
        )
        self._sequence[topic] = 0

    def _add(self, topic: str, data: bytes, seconds: float) -> None:
        t = int(round(seconds * _NS))
        self._writer.add_message(
            channel_id=self._channels[topic],
            log_time=t,
            publish_time=t,
            data=data,
            sequence=self._sequence[topic],
        )
        self._sequence[topic] += 1

    def json(self, topic: str, data: bytes, seconds: float = 0.0) -> None:
        self._add(topic, data, seconds)

    def scene(self, topic: str, update: SceneUpdate, seconds: float = 0.0) -> None:
        self._add(topic, update.SerializeToString(), seconds)

    def metadata(self, name: str, data: dict[str, str]) -> None:
        self._writer.add_metadata(name, data)

    def __exit__(self, *exc: object) -> None:
        if exc[0] is None:
            self._writer.finish()


def write_archive(
    path: Path,
    request: dict[str, Any],
    output: PlanOutput,
    result: dict[str, Any],
    metadata: dict[str, str],
) -> None:
    """Write the plan archive of one job to ``path``, atomically.

    The file is written through :func:`service.atomic.atomic_file` (a temporary file in the
    same directory, fsynced and renamed over ``path``): a crash leaves either no archive or a
    whole one under that name.

    Parameters
    ----------
    request : the plan request as received (contract JSON).
    output : the planner's output (cells, cubes, graph and stats come from here).
    result : the plan result JSON; ``/pcg/gait`` holds exactly its ``steps``.
    metadata : extra key-values for the ``pcg`` metadata record (nested dicts become dotted
        keys, non-strings JSON); they override the derived ones.
    """
    with atomic_file(Path(path)) as stream:
        write_archive_to(stream, request, output, result, metadata)


def write_archive_to(
    stream: BinaryIO,
    request: dict[str, Any],
    output: PlanOutput,
    result: dict[str, Any],
    metadata: dict[str, str],
) -> None:
    """Write the plan archive (:func:`write_archive`) to ``stream`` front to back (it may be a
    pipe: only ``write`` and ``tell`` are used)."""
    tunnel = _tunnel_of(request)
    with _ArchiveWriter(stream) as w:
        _write_all(w, tunnel, request, output, result, metadata)


def _tunnel_of(request: Mapping[str, Any]) -> Tunnel:
    walls = np.array([[w["start"], w["end"]] for w in request["tunnel"]["walls"]], dtype=float)
    return build_tunnel(walls)


def _write_all(
    w: _ArchiveWriter,
    tunnel: Tunnel,
    request: dict[str, Any],
    output: PlanOutput,
    result: dict[str, Any],
    extra: dict[str, str],
) -> None:
    t0 = time.perf_counter()
    w.json(TOPIC_REQUEST, dumps(request))
    radius = float(request.get("robot_radius", 0.0))
    for msg in cell_messages(output, radius):
        w.json(TOPIC_CELLS, dumps(msg))
    for data in cube_messages(output.cubes, output, tunnel):
        w.json(TOPIC_CUBES, data)
    for data in graph_messages(
        output.graph, request.get("start"), request.get("target"), output.stats
    ):
        w.json(TOPIC_GRAPH, data)
    steps = list(result.get("steps") or [])
    for k, step in enumerate(steps):
        w.json(TOPIC_GAIT, dumps({"index": k, "step_count": len(steps), **step}), float(k))
    layout = make_layout(tunnel)
    w.scene(TOPIC_VIZ_TUNNEL, tunnel_scene(tunnel, layout))
    footholds = np.array([s["footholds"] for s in steps], dtype=float).reshape(-1, 3)
    for update in cspace_scenes(tunnel, output.cubes, footholds, layout):
        w.scene(TOPIC_VIZ_CSPACE, update)
    for k in range(len(steps)):
        w.scene(TOPIC_VIZ_GAIT, gait_scene(k, steps, tunnel, radius, layout), float(k))
    if output.proof is not None:
        w.json(TOPIC_PROOF, dumps(proof_message(output.proof, tunnel.n_walls)))
        w.scene(TOPIC_VIZ_PROOF, proof_scene(tunnel, output.proof.reached_walls, layout))
    meta = _derived_metadata(request, output, result)
    meta.update(layout.as_metadata())
    meta["archive.write_seconds"] = f"{time.perf_counter() - t0:.6f}"
    meta.update(_flatten(extra))
    w.metadata(METADATA_NAME, meta)


def _derived_metadata(
    request: dict[str, Any], output: PlanOutput, result: dict[str, Any]
) -> dict[str, str]:
    stats = output.stats
    seconds = {k: float(v) for k, v in stats.seconds.items()}
    meta: dict[str, Any] = {
        "planner": "pcg",
        "planner_version": pcg.__version__,
        "python_version": platform.python_version(),
        "mcap_version": mcap.__version__,
        "written_at": datetime.now(UTC).isoformat(timespec="seconds"),
        "parameters": {k: request.get(k) for k in _PARAMETERS if k in request},
        "parameters.walls": len(request["tunnel"]["walls"]),
        "status": result.get("status", output.status),
        "exchanges": result.get("exchanges", output.exchanges),
        "stats": {
            k: getattr(stats, k)
            for k in (
                "cells",
                "convex_sets",
                "cubes",
                "subcubes",
                "graph_nodes",
                "graph_edges",
                "mode",
            )
        },
        "stats.detail": stats.detail,
        "seconds": {"total": sum(seconds.values()), **seconds},
        "graph.implicit": bool(output.graph.implicit) if output.graph is not None else None,
    }
    if output.diagnosis is not None or result.get("diagnosis") is not None:
        own = dataclasses.asdict(output.diagnosis) if output.diagnosis is not None else None
        meta["diagnosis"] = result.get("diagnosis", own)
    return _flatten(meta)


def _flatten(values: Mapping[str, Any], prefix: str = "") -> dict[str, str]:
    """Dotted string keys and string values (MCAP metadata holds only strings)."""
    out: dict[str, str] = {}
    for key, value in values.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping) and key != "stats.detail" and key != "diagnosis":
            out.update(_flatten(value, name + "."))
        elif isinstance(value, str):
            out[name] = value
        else:
            out[name] = json.dumps(value, default=_json_default, sort_keys=True)
    return out


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return str(value)
