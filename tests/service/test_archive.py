"""The MCAP plan archive: round trip against the real pipeline, schemas, CRCs, message sizes."""

from __future__ import annotations

import dataclasses
import functools
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jsonschema_rs
import numpy as np
import pytest
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from mcap.reader import make_reader
from pydantic import ValidationError
from tunnels import GAP, STRAIGHT, with_mode

from pcg.model import Boxes, GraphRecord, PlanOutput, Stats
from pcg.pipeline import plan
from schemas.convert import output_to_result, request_to_input
from schemas.examples import load_example
from schemas.request import PlanRequest
from service.archive.scenes import MAX_VIZ_CUBES
from service.archive.schemas import (
    ALL_TOPICS,
    JSON_SCHEMAS,
    JSON_TOPICS,
    MAX_MESSAGE_BYTES,
    MESSAGE_MODELS,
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
from service.archive.tables import graph_messages
from service.archive.writer import (
    ArchiveCorruptError,
    read_archive,
    validate_archive,
    write_archive,
)

STEP_KEYS = ("footholds", "points", "walls", "moved_limb", "segments")


@dataclasses.dataclass
class Planned:
    name: str
    request: dict[str, Any]
    output: PlanOutput
    result: dict[str, Any]
    path: Path


CASES: dict[str, dict[str, Any]] = {
    **{name: load_example(name) for name in ("straight", "paper", "bend")},
    # The paper's p cubes per set, searched lazily and on the whole arrangement.
    "p10_lazy": with_mode(STRAIGHT, 10),
    "p10_full": with_mode(STRAIGHT, 10, arrangement="full"),
    "proof": GAP,  # two corridors 200 apart: proven impassable
    "undecided": with_mode(GAP, "auto", certify="off"),  # no gait, and no proof sought
}
"""Requests whose archives the tests read back, one per kind of plan."""


def _plan(name: str, directory: Path) -> Planned:
    request = CASES[name]
    output = plan(request_to_input(PlanRequest.model_validate(request)))
    result = output_to_result(output).model_dump(mode="json")
    path = directory / f"{name}.mcap"
    write_archive(path, request, output, result, {"job_id": f"job-{name}", "run": {"attempt": 1}})
    return Planned(name, request, output, result, path)


@pytest.fixture(scope="module")
def plans(tmp_path_factory: pytest.TempPathFactory) -> Callable[[str], Planned]:
    """``plans(name)`` plans ``CASES[name]`` and writes its archive, once per module."""
    directory = tmp_path_factory.mktemp("archive")
    return functools.cache(lambda name: _plan(name, directory))


@pytest.fixture(scope="module")
def straight(plans: Callable[[str], Planned]) -> Planned:
    return plans("straight")


_GAITS = ["straight", pytest.param("bend", marks=pytest.mark.slow), "paper", "p10_lazy", "p10_full"]


@pytest.fixture(scope="module", params=_GAITS)
def planned(request: pytest.FixtureRequest, plans: Callable[[str], Planned]) -> Planned:
    """An archive with a gait."""
    return plans(request.param)


@pytest.fixture(scope="module", params=[*_GAITS, "proof", "undecided"])
def any_planned(request: pytest.FixtureRequest, plans: Callable[[str], Planned]) -> Planned:
    """An archive of any kind of plan: a gait, a proof of no path, or undecided."""
    return plans(request.param)


def _rows(messages: list[dict], key: str, column: str) -> list[Any]:
    out: list[Any] = []
    for m in messages:
        out += m[key][column]
    return out


def _check_parts(messages: list[dict]) -> None:
    assert [m["part"] for m in messages] == list(range(len(messages)))
    assert {m["parts"] for m in messages} == {len(messages)}


def _expected_nodes(request: dict[str, Any], stats: Stats) -> int:
    """The graph nodes an archive holds, from the plan's stats (S and T have no rows)."""
    if request.get("cubes_per_cell", "auto") == "auto":
        # The automatic mode's graph has the cover's boxes as nodes, stats.subcubes of them;
        # its graph_nodes counts only the boxes the search reached, plus S and T.
        return stats.subcubes
    if request.get("arrangement", "lazy") == "full":
        # The whole arrangement: every sub-cube is a node; graph_nodes also counts S and T.
        assert stats.graph_nodes == stats.subcubes + 2
        return stats.subcubes
    # Lazy literal search: the nodes are the states it created, graph_nodes of them;
    # stats.subcubes counts the sub-cubes of the arrangement it did not build.
    return stats.graph_nodes


def test_round_trip_matches_the_plan(planned: Planned) -> None:
    out, stats, result = planned.output, planned.output.stats, planned.result
    archive = read_archive(planned.path)
    assert set(ALL_TOPICS) <= set(archive["channels"])
    assert archive[TOPIC_REQUEST] == [planned.request]

    cells = archive[TOPIC_CELLS]
    assert len(cells) == stats.cells
    sets = [s for c in cells for s in c["sets"]]
    assert len(sets) == stats.convex_sets == len(out.sets)
    for s in sets:
        rec = out.sets[s["set"]]
        assert np.array_equal(np.array(s["A"]).reshape(-1, 3), rec.A)
        assert np.array_equal(np.array(s["b"]), rec.b)
        assert s["orientation"] == rec.orientation + 1

    cubes = archive[TOPIC_CUBES]
    _check_parts(cubes)
    assert out.cubes is not None
    assert {m["total"] for m in cubes} == {stats.cubes} == {len(out.cubes)}
    assert [m["cubes"]["first"] for m in cubes] == list(
        np.cumsum([0] + [m["cubes"]["count"] for m in cubes[:-1]])
    )
    assert np.array_equal(np.array(_rows(cubes, "cubes", "lower")), out.cubes.lower)
    assert np.array_equal(np.array(_rows(cubes, "cubes", "upper")), out.cubes.upper)
    assert np.array_equal(np.array(_rows(cubes, "cubes", "liftable")), out.cubes.liftable)

    graph = archive[TOPIC_GRAPH]
    _check_parts(graph)
    assert out.graph is not None
    assert {m["implicit"] for m in graph} == {out.graph.implicit}
    nodes = _rows(graph, "nodes", "lower")
    assert len(nodes) == graph[0]["total_nodes"] == len(out.graph.nodes)
    assert len(nodes) == _expected_nodes(planned.request, stats)
    assert len(_rows(graph, "edges", "a")) == graph[0]["total_edges"] == stats.graph_edges
    assert graph[0]["planner_counts"] == {
        "subcubes": stats.subcubes,
        "graph_nodes": stats.graph_nodes,
        "graph_edges": stats.graph_edges,
    }

    gait = archive[TOPIC_GAIT]
    assert len(gait) == len(out.steps) == len(result["steps"])
    assert [{k: m[k] for k in STEP_KEYS} for m in gait] == result["steps"]
    assert [m["index"] for m in gait] == list(range(len(gait)))
    if result["status"] == "found":
        assert len(gait) == result["exchanges"] + 1

    assert len(archive[TOPIC_VIZ_TUNNEL]) == 1
    walls = archive[TOPIC_VIZ_TUNNEL][0].entities[0]
    assert [t.text for t in walls.texts] == [
        f"W{i + 1}" for i in range(len(planned.request["tunnel"]["walls"]))
    ]
    shown = sum(
        len(e.cubes)
        for u in archive[TOPIC_VIZ_CSPACE]
        for e in u.entities
        if e.id.startswith("cspace/cubes/")
    )
    assert shown == min(len(out.cubes), MAX_VIZ_CUBES)
    assert len(archive[TOPIC_VIZ_GAIT]) == len(out.steps)

    meta = archive["metadata"]["pcg"]
    assert meta["planner_version"]
    assert json.loads(meta["parameters.friction"]) == planned.request["friction"]
    assert json.loads(meta["parameters.robot_radius"]) == planned.request["robot_radius"]
    assert meta["status"] == result["status"]
    for stage, seconds in stats.seconds.items():
        assert float(meta[f"seconds.{stage}"]) == pytest.approx(seconds)
    assert meta["job_id"] == f"job-{planned.name}" and meta["run.attempt"] == "1"


def test_log_times_and_summary(straight: Planned) -> None:
    with open(straight.path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        times: dict[str, list[int]] = {}
        for _, channel, message in reader.iter_messages(log_time_order=False):
            times.setdefault(channel.topic, []).append(message.log_time)
            assert len(message.data) < MAX_MESSAGE_BYTES
    assert summary is not None and summary.statistics is not None
    n = len(straight.output.steps)
    assert summary.statistics.message_count == sum(len(v) for v in times.values())
    assert summary.chunk_indexes and {c.compression for c in summary.chunk_indexes} == {"zstd"}
    assert all(c.message_index_offsets for c in summary.chunk_indexes)
    assert summary.metadata_indexes and summary.metadata_indexes[0].name == "pcg"
    # Scrubbing the timeline animates the gait: step k at t = k seconds.
    assert sorted(times[TOPIC_VIZ_GAIT]) == [k * 10**9 for k in range(n)]
    assert sorted(times[TOPIC_GAIT]) == [k * 10**9 for k in range(n)]


def _stored_schemas(path: Path) -> dict[str, tuple[str, dict[str, Any]]]:
    """JSON topic -> (schema name, JSON schema) as stored in the archive."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    out = {}
    for ch in summary.channels.values():
        schema = summary.schemas[ch.schema_id]
        if schema.encoding == "jsonschema":
            out[ch.topic] = (schema.name, json.loads(schema.data))
    return out


def test_every_message_matches_its_model_and_the_stored_schema(any_planned: Planned) -> None:
    archive = read_archive(any_planned.path)
    stored = _stored_schemas(any_planned.path)
    assert set(stored) == set(JSON_TOPICS)
    status = any_planned.result["status"]
    for topic in JSON_TOPICS:
        name, schema = stored[topic]
        assert name == SCHEMA_NAMES[topic] == schema["title"]
        assert schema == JSON_SCHEMAS[topic]  # generated from the model, nothing hand-written
        assert archive["channels"][topic]["message_encoding"] == "json"
        validator = jsonschema_rs.validator_for(schema)
        model = MESSAGE_MODELS[topic]
        for message in archive[topic]:
            errors = [e.message for e in validator.iter_errors(message)]
            assert not errors, (topic, errors[:3])
            # Every model forbids unknown fields: the message holds nothing it does not describe.
            model.model_validate(message)
    steps = any_planned.result["steps"]
    assert len(archive[TOPIC_GAIT]) == len(steps) and bool(steps) == (status == "found")
    assert len(archive[TOPIC_PROOF]) == (status == "no_path")
    for topic in (TOPIC_REQUEST, TOPIC_CELLS, TOPIC_CUBES, TOPIC_GRAPH):
        assert archive[topic], topic


@pytest.mark.parametrize(
    "change",
    [
        {"friction": 0},
        {"friction": True},
        {"robot_radius": -60},
        {"min_segment_fraction": 0},
        {"min_segment_fraction": 0.6},
        {"cubes_per_cell": 0},
        {"cubes_per_cell": "many"},
        {"certify": "maybe"},
        {"arrangement": "eager"},
        {"start": [1, 2]},
        {"colour": "red"},
    ],
)
def test_the_request_schema_refuses_what_the_model_refuses(change: dict[str, Any]) -> None:
    document = {**STRAIGHT, **change}
    with pytest.raises(ValidationError):
        PlanRequest.model_validate(document)
    assert not jsonschema_rs.validator_for(JSON_SCHEMAS[TOPIC_REQUEST]).is_valid(document)


@pytest.mark.parametrize(
    "change",
    [{}, {"certify": "optimal"}, {"min_segment_fraction": 0.5}, {"arrangement": "full"}],
)
def test_the_request_schema_accepts_what_the_model_accepts(change: dict[str, Any]) -> None:
    document = {**STRAIGHT, **change}
    PlanRequest.model_validate(document)
    assert jsonschema_rs.validator_for(JSON_SCHEMAS[TOPIC_REQUEST]).is_valid(document)


def test_viz_channels_are_foxglove_scene_updates(straight: Planned) -> None:
    with open(straight.path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        by_topic = {
            ch.topic: (ch, summary.schemas[ch.schema_id]) for ch in summary.channels.values()
        }
        for topic in VIZ_TOPICS:
            channel, schema = by_topic[topic]
            assert schema.name == "foxglove.SceneUpdate"
            assert schema.encoding == "protobuf" and channel.message_encoding == "protobuf"
        for _, _channel, message in reader.iter_messages(topics=list(VIZ_TOPICS)):
            update = SceneUpdate.FromString(message.data)  # the well-known type itself parses
            assert update.entities
            assert {e.frame_id for e in update.entities} == {"pcg"}


def test_gait_scene_shows_footholds_reach_disc_and_moved_limb(straight: Planned) -> None:
    scenes = read_archive(straight.path, topics=[TOPIC_VIZ_GAIT])[TOPIC_VIZ_GAIT]
    radius = straight.request["robot_radius"]
    for k, (scene, step) in enumerate(zip(scenes, straight.result["steps"], strict=True)):
        robot = next(e for e in scene.entities if e.id == "gait/robot")
        assert robot.timestamp.seconds == k
        assert len(robot.spheres) >= 3 and robot.cylinders
        disc = robot.cylinders[0]
        scale = disc.size.x / (2 * radius)
        centre = np.array([disc.pose.position.x, disc.pose.position.y]) / scale
        pts = np.array(step["points"])
        assert np.max(np.linalg.norm(pts - centre, axis=1)) <= radius * (1 + 1e-9)
        meta = {kv.key: kv.value for kv in robot.metadata}
        assert meta["moved_limb"] == ("" if step["moved_limb"] is None else str(step["moved_limb"]))


def test_full_crc_read_passes_and_a_flipped_byte_is_detected(
    straight: Planned, tmp_path: Path
) -> None:
    counts = validate_archive(straight.path)
    assert counts[TOPIC_GAIT] == len(straight.output.steps)
    with open(straight.path, "rb") as f:
        list(make_reader(f, validate_crcs=True).iter_messages())
    data = straight.path.read_bytes()
    rng = np.random.default_rng(7)
    # Head, every region's ends and the tail (summary, footer, magic), plus random spots.
    positions = {
        0,
        9,
        20,
        100,
        len(data) // 2,
        len(data) - 1,
        len(data) - 9,
        len(data) - 20,
        len(data) - 37,
        len(data) - 60,
        len(data) - 200,
    }
    positions |= set(rng.integers(0, len(data), 40).tolist())
    bad = tmp_path / "bad.mcap"
    for pos in sorted(positions):
        flipped = bytearray(data)
        flipped[pos] ^= 0x10
        bad.write_bytes(bytes(flipped))
        with pytest.raises(ArchiveCorruptError):
            validate_archive(bad)
    with pytest.raises(ArchiveCorruptError):
        read_archive(bad)
    bad.write_bytes(data[:-100])
    with pytest.raises(ArchiveCorruptError):
        validate_archive(bad)


def _synthetic_graph(n: int, seed: int = 0) -> GraphRecord:
    rng = np.random.default_rng(seed)
    lower = rng.uniform(0.0, 1000.0, (n, 3))
    upper = lower + rng.uniform(0.1, 5.0, (n, 3))
    orientation = rng.integers(0, 3, n)
    liftable = np.ones((n, 3), bool)
    liftable[np.arange(n), orientation] = False
    nodes = Boxes(lower, upper, rng.integers(0, n, n), orientation, liftable)
    edges = rng.integers(-2, n, (3 * n, 2))
    return GraphRecord(nodes, edges, rng.integers(0, 3, 3 * n), implicit=False)


def test_a_large_graph_splits_into_messages_under_the_bound() -> None:
    graph = _synthetic_graph(200_000)
    messages = list(graph_messages(graph, [1.0, 2.0, 3.0], [4.0, 5.0, 6.0]))
    assert len(messages) > 1
    assert max(len(m) for m in messages) < min(4 << 20, MAX_MESSAGE_BYTES)
    decoded = [json.loads(m) for m in messages]
    _check_parts(decoded)
    assert np.array_equal(np.array(_rows(decoded, "nodes", "lower")), graph.nodes.lower)
    assert np.array_equal(np.array(_rows(decoded, "nodes", "upper")), graph.nodes.upper)
    assert np.array_equal(np.array(_rows(decoded, "edges", "a")), graph.edges[:, 0])
    assert np.array_equal(np.array(_rows(decoded, "edges", "limb")), graph.edge_limb + 1)
    validator = jsonschema_rs.validator_for(JSON_SCHEMAS[TOPIC_GRAPH])
    assert validator.is_valid(decoded[0]) and validator.is_valid(decoded[-1])


def test_a_large_graph_archive_keeps_every_message_under_the_bound(
    straight: Planned, tmp_path: Path
) -> None:
    output = dataclasses.replace(straight.output, graph=_synthetic_graph(200_000, seed=1))
    path = tmp_path / "large.mcap"
    write_archive(path, straight.request, output, straight.result, {})
    with open(path, "rb") as f:
        sizes = [len(m.data) for _, _, m in make_reader(f).iter_messages()]
    assert max(sizes) < 4 << 20
    assert validate_archive(path)[TOPIC_GRAPH] > 1


@pytest.mark.parametrize("name", ["proof", "undecided"])
def test_an_archive_without_a_gait_has_the_diagnosis(
    plans: Callable[[str], Planned], name: str
) -> None:
    planned = plans(name)
    archive = read_archive(planned.path)
    assert archive[TOPIC_GAIT] == [] and archive.get(TOPIC_VIZ_GAIT, []) == []
    meta = archive["metadata"]["pcg"]
    assert meta["status"] == planned.result["status"] == {"proof": "no_path"}.get(name, name)
    assert planned.result["diagnosis"] is not None
    assert json.loads(meta["diagnosis"]) == planned.result["diagnosis"]


def test_proof_archive_shows_where_the_design_is_blocked(
    plans: Callable[[str], Planned],
) -> None:
    proof = plans("proof")
    assert proof.output.status == "no_path" and proof.output.proof is not None
    archive = read_archive(proof.path)
    (message,) = archive[TOPIC_PROOF]
    assert message["reached_walls"] == [1, 2] and message["never_reached_walls"] == [3, 4]
    assert message["reached_boxes"] == len(message["lower"]) > 0 and not message["truncated"]
    # Every box of the reachable region lies on the start corridor's walls.
    assert {w for box in message["walls"] for w in box} <= {1, 2}
    assert len(archive[TOPIC_VIZ_PROOF]) == 1
    assert validate_archive(proof.path)[TOPIC_VIZ_PROOF] == 1


def test_write_is_atomic(
    straight: Planned, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "archive.mcap"
    renames: list[tuple[str, str]] = []
    real_replace = os.replace

    def spy(src: Any, dst: Any) -> None:
        renames.append((str(src), str(dst)))
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", spy)
    write_archive(path, straight.request, straight.output, straight.result, {})
    assert [dst for _, dst in renames] == [str(path)]
    assert Path(renames[0][0]).parent == tmp_path  # from a temporary file in the same directory
    good = path.read_bytes()
    assert straight.output.cubes is not None
    broken = dataclasses.replace(
        straight.output,
        cubes=dataclasses.replace(
            straight.output.cubes, lower=np.full_like(straight.output.cubes.lower, np.nan)
        ),
    )
    with pytest.raises(ValueError, match="non-finite"):
        write_archive(path, straight.request, broken, straight.result, {})
    assert path.read_bytes() == good  # the old archive stands
    assert sorted(p.name for p in tmp_path.iterdir()) == ["archive.mcap"]
