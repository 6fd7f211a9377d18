"""The ``pcg`` command: plan (exit codes, one-line errors, outputs) and check (JUnit report)."""

from __future__ import annotations

import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from plan_checker import assert_valid_plan  # noqa: E402
from tunnels import GAP  # noqa: E402

from schemas.examples import example_names, load_example  # noqa: E402
from service.cli import main  # noqa: E402
from service.cli.check import check_processes  # noqa: E402
from service.local_fanout import available_cpus  # noqa: E402

pytestmark = pytest.mark.timeout(300)


def _write(path: Path, data: object) -> Path:
    path.write_text(json.dumps(data) if not isinstance(data, str) else data)
    return path


def test_examples_are_packaged():
    assert {"straight", "bend", "paper"} <= set(example_names())
    with pytest.raises(KeyError, match="known examples"):
        load_example("nope")


def test_plan_example_straight(capsys):
    assert main(["plan", "--example", "straight"]) == 0
    plan = json.loads(capsys.readouterr().out)
    assert plan["status"] == "found" and plan["exchanges"] == len(plan["steps"]) - 1
    assert_valid_plan(load_example("straight"), plan)


def test_plan_writes_outputs(tmp_path, capsys):
    request = _write(tmp_path / "req.json", {**load_example("straight"), "cubes_per_cell": 10})
    out, mcap, svg = tmp_path / "plan.json", tmp_path / "plan.mcap", tmp_path / "plan.svg"
    code = main(["plan", str(request), "-o", str(out), "--mcap", str(mcap), "--svg", str(svg)])
    assert code == 0 and capsys.readouterr().out == ""
    assert json.loads(out.read_text())["status"] == "found"
    assert mcap.read_bytes().startswith(b"\x89MCAP0\r\n")
    assert "<svg" in svg.read_text()


def test_proven_no_path_exits_3(tmp_path, capsys):
    request = _write(tmp_path / "req.json", GAP)
    assert main(["plan", str(request)]) == 3
    captured = capsys.readouterr()
    plan = json.loads(captured.out)
    assert plan["status"] == "no_path" and plan["steps"] == []
    assert plan["proof"]["kind"] == "disconnected" and plan["proof"]["reached_walls"] == [1, 2]
    assert captured.err.startswith("pcg plan: NOT traversable (proven at cells of ")


def test_undecided_exits_4(tmp_path, capsys):
    # Two cubes per set lose the straight tunnel's gait, and the outer cover proves nothing.
    request = _write(tmp_path / "req.json", {**load_example("straight"), "cubes_per_cell": 2})
    assert main(["plan", str(request)]) == 4
    captured = capsys.readouterr()
    plan = json.loads(captured.out)
    assert plan["status"] == "undecided" and plan["proof"] is None
    assert plan["undecided"]["reason"] == "cubes" and plan["undecided"]["lower_bound"] >= 1
    assert captured.err.startswith("pcg plan: undecided (cubes): ")


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"robot_radius": -1}, "robot_radius"),
        ({"friction": "NaN"}, "friction"),
        ({"start": [280, 310]}, "start"),
        ({"extra": 1}, "extra"),
        ({"cubes_per_cell": 0}, "cubes_per_cell"),
        ({"start": [250, 260, 270]}, "start"),  # all on one wall: infeasible (from pcg)
        ({"target": [30, 560, 9000]}, "target[2]"),
        # s = 300 ends wall 1 at (-40, 0) and starts wall 2 at (40, 0): two points
        ({"start": [300, 310, 330]}, "start[0]"),
        ({"target": [30, 300, 580]}, "target[1]"),
        ({"start_walls": [1, 1, 2]}, "start_walls[1]"),  # s = 310 is on wall 2
        ({"target_walls": [1, 2, 3]}, "target_walls[2]"),  # there are 2 walls
        ({"start_walls": [0, 2, 2]}, "start_walls[0]"),
    ],
)
def test_invalid_request_exits_2_with_one_line(tmp_path, capsys, change, field):
    document = {**load_example("straight"), **change}
    text = json.dumps(document).replace('"NaN"', "NaN")
    request = _write(tmp_path / "req.json", text)
    assert main(["plan", str(request)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1 and field in lines[0], lines


@pytest.mark.parametrize("text", ["{not json", "[1, 2]", ""])
def test_malformed_json_exits_2(tmp_path, capsys, text):
    assert main(["plan", str(_write(tmp_path / "bad.json", text))]) == 2
    assert len(capsys.readouterr().err.splitlines()) == 1


def test_missing_file_exits_2(tmp_path, capsys):
    assert main(["plan", str(tmp_path / "absent.json")]) == 2
    err = capsys.readouterr().err
    assert "cannot read" in err and len(err.splitlines()) == 1


def test_console_entry_point_subprocess(tmp_path):
    request = _write(tmp_path / "req.json", {**load_example("straight"), "robot_radius": 0})
    run = subprocess.run(
        [sys.executable, "-m", "service.cli", "plan", str(request)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 2 and run.stdout == ""
    assert run.stderr.strip().startswith("invalid request: robot_radius:")


def test_check_with_junit(tmp_path, capsys):
    good = _write(tmp_path / "good.json", {**load_example("straight"), "cubes_per_cell": 10})
    blocked = _write(tmp_path / "blocked.json", GAP)
    unsure = _write(tmp_path / "unsure.json", {**load_example("straight"), "cubes_per_cell": 2})
    broken = _write(tmp_path / "broken.json", {**load_example("straight"), "friction": 0})
    report = tmp_path / "report.xml"
    names = [str(good), str(blocked), str(unsure), str(broken)]
    assert main(["check", *names, "--junit", str(report)]) == 1
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 4
    assert lines[0].startswith(f"PASS {good}: traversable (") and lines[0].endswith(" s")
    assert "exchanges, optimal" in lines[0]
    assert lines[1].startswith(f"FAIL {blocked}: NOT traversable (proven at cells of ")
    assert lines[2].startswith(f"UNDECIDED {unsure}: undecided (cubes): ")
    assert lines[3].startswith(f"ERROR {broken}: invalid request: friction")

    suite = ET.parse(report).getroot().find("testsuite")
    assert suite is not None
    counts = (suite.get("tests"), suite.get("failures"), suite.get("errors"), suite.get("skipped"))
    assert counts == ("4", "1", "2", "0")
    cases = {c.get("name"): c for c in suite.findall("testcase")}
    assert cases[str(good)].find("failure") is None and cases[str(good)].find("error") is None
    assert cases[str(blocked)].find("failure").get("type") == "no_path"
    assert cases[str(unsure)].find("error").get("type") == "undecided"
    assert cases[str(broken)].find("error").get("type") == "invalid"

    assert main(["check", str(good)]) == 0
    assert main(["check", str(good), str(unsure)]) == 1
    capsys.readouterr()
    # Teams that accept "undecided" pass it, and the report skips it.
    assert main(["check", str(good), str(unsure), "--undecided-ok", "--junit", str(report)]) == 0
    suite = ET.parse(report).getroot().find("testsuite")
    assert (suite.get("errors"), suite.get("skipped")) == ("0", "1")


def test_check_plans_designs_side_by_side_with_the_same_verdicts(tmp_path, capsys):
    designs = [
        _write(tmp_path / f"d{k}.json", {**load_example(name), "cubes_per_cell": p})
        for k, (name, p) in enumerate([("straight", 10), ("bend", 10)])
    ] + [_write(tmp_path / "d2.json", GAP)]
    names = [str(d) for d in designs]
    assert check_processes(0, 3) == min(3, available_cpus()) and check_processes(4, 1) == 1
    verdicts = {}
    for workers in ("1", "2"):
        assert main(["check", *names, "--workers", workers]) == 1
        lines = capsys.readouterr().out.splitlines()
        # Order of the files; everything but the planning time is the same.
        assert [line.split(":")[0] for line in lines] == [
            f"PASS {names[0]}",
            f"PASS {names[1]}",
            f"FAIL {names[2]}",
        ]
        verdicts[workers] = [line.rsplit(",", 1)[0] for line in lines]
    assert verdicts["1"] == verdicts["2"]
