"""docs/foxglove-layout.json: a Foxglove layout whose panels are all placed, whose every topic
exists in an archive ``pcg plan --mcap`` writes, and whose playback runs on log time, on which
the archive puts gait step k at t = k s (so the step slider walks the gait)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from mcap.reader import make_reader

from service.archive.schemas import SCENE_UPDATE, TOPIC_GAIT, TOPIC_VIZ_GAIT, VIZ_TOPICS
from service.cli import main

ROOT = Path(__file__).resolve().parents[1]
LAYOUT = ROOT / "docs" / "foxglove-layout.json"


def leaves(node: Any) -> Iterator[str]:
    """The panel ids of a layout tree (a panel id, or a split with first and second)."""
    if isinstance(node, str):
        yield node
    else:
        yield from leaves(node["first"])
        yield from leaves(node["second"])


def named_topics(config: dict[str, Any]) -> set[str]:
    """Every topic a panel config names: a 3D panel's ``topics`` keys, a ``topicPath``."""
    topics = set(config.get("topics", {}))
    if "topicPath" in config:
        topics.add(config["topicPath"])
    return topics


def test_layout_panels_and_topics_match_an_archive(tmp_path, capsys):
    layout = json.loads(LAYOUT.read_text(encoding="utf-8"))
    panels = layout["configById"]
    assert sorted(leaves(layout["layout"])) == sorted(panels)
    assert {panel.split("!")[0] for panel in panels} == {"3D", "RawMessages"}
    three_d = next(config for panel, config in panels.items() if panel.startswith("3D!"))
    assert set(three_d["topics"]) == set(VIZ_TOPICS)  # robot, tunnel, c-space and proof scenes
    assert all(topic["visible"] for topic in three_d["topics"].values())
    assert three_d["followTf"] == "pcg"
    raw = next(config for panel, config in panels.items() if panel.startswith("RawMessages!"))
    assert raw["topicPath"] == TOPIC_GAIT
    assert layout["playbackConfig"]["messageOrder"] == "receiveTime"  # MCAP log time

    archive = tmp_path / "straight.mcap"
    argv = ["plan", "--example", "straight", "--certify", "off", "--workers", "1"]
    assert main([*argv, "-o", str(tmp_path / "plan.json"), "--mcap", str(archive)]) == 0
    capsys.readouterr()
    with archive.open("rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert summary is not None
        channels = {c.topic: c for c in summary.channels.values()}
        for config in panels.values():
            assert named_topics(config) <= set(channels), named_topics(config) - set(channels)
        for topic in VIZ_TOPICS:
            assert summary.schemas[channels[topic].schema_id].name == SCENE_UPDATE
        times: dict[str, list[int]] = {TOPIC_GAIT: [], TOPIC_VIZ_GAIT: []}
        for _, channel, message in reader.iter_messages(topics=list(times)):
            times[channel.topic].append(message.log_time)
    steps = json.loads((tmp_path / "plan.json").read_text())["steps"]
    assert len(steps) > 1
    for topic_times in times.values():
        assert topic_times == [k * 1_000_000_000 for k in range(len(steps))]
