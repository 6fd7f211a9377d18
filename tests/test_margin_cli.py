"""``pcg margin`` end to end (real plans on a process pool) and ``pcg check --margin``.

Probes near a threshold are the expensive ones (on the cone, a gait at friction 0.2 has about
160 exchanges and takes about a minute), so the ranges and precisions here are chosen to probe
only values whose answers come in seconds; the bisection itself is covered on made-up answers in
tests/pcg/test_margin.py.
"""

from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from plan_checker import assert_valid_plan  # noqa: E402

from schemas.examples import load_example  # noqa: E402
from schemas.margin import probe_request  # noqa: E402
from service.cli import main  # noqa: E402
from service.cli.common import EXIT_FOUND, EXIT_NO_PATH, Outcome  # noqa: E402
from service.cli.margin import check_margin  # noqa: E402

pytestmark = pytest.mark.timeout(300)
TAN_10 = math.tan(math.radians(10))


def run_margin(tmp_path: Path, example: str, *flags: str) -> tuple[dict, Path]:
    report, plans = tmp_path / "report.json", tmp_path / "plans"
    argv = ["margin", "--example", example, "--vary", "friction"]
    argv += [*flags, "-o", str(report), "--plans", str(plans)]
    assert main(argv) == 0
    return json.loads(report.read_text()), plans


def assert_certified_and_consistent(example: str, report: dict, plans: Path) -> None:
    """Every gait passes the checker; no proof lies above a gait (friction is monotone: a gait
    at mu is valid at every larger mu, a proof at mu holds at every smaller one)."""
    base = load_example(example)
    gaits = [p for p in report["probes"] if p["status"] == "found"]
    proofs = [p for p in report["probes"] if p["status"] == "no_path"]
    assert gaits and proofs
    for probe in gaits:
        plan = json.loads((plans / f"friction-{probe['value']:g}.json").read_text())
        assert plan["exchanges"] == probe["exchanges"] >= probe["lower_bound"]
        assert_valid_plan(probe_request(base, "friction", probe["value"]), plan)
    assert max(p["value"] for p in proofs) < min(p["value"] for p in gaits)


def test_cone_is_impassable_up_to_tan_10_degrees(tmp_path, capsys):
    """The hand-built cone (pcg/examples/cone.json): walls tilted by 10 degrees over 160 > 2R,
    so a braced pair must cross the cone, which needs friction > tan 10 deg = 0.176."""
    # Two probes side by side: a proof 0.006 below the threshold, a gait well above it (gaits
    # just above it take minutes: 164 exchanges at 0.2).
    plot, where = tmp_path / "plot.svg", tmp_path / "break.svg"
    flags = ("--range", "0.17", "0.45", "--precision", "0.28", "--levels", "2", "--workers", "2")
    report, plans = run_margin(
        tmp_path, "cone", *flags, "--svg", str(plot), "--plan-svg", str(where)
    )
    out = capsys.readouterr().out
    impassable = [r for r in report["ranges"] if r["status"] == "impassable"]
    assert impassable and TAN_10 - 0.02 <= impassable[-1]["high"] < TAN_10
    assert report["ranges"][-1]["status"] == "traversable"
    by_value = {p["value"]: p for p in report["probes"]}
    proof = by_value[0.17]
    assert proof["status"] == "no_path" and proof["refused"] is None
    assert proof["reached_walls"] == [1, 6] and proof["blocked_walls"] == [2, 3, 4, 5]
    assert by_value[0.45]["status"] == "found"
    assert_certified_and_consistent("cone", report, plans)
    assert "friction 0.17: NOT traversable (proven" in out
    assert "traversable for friction >= 0.45 (proven impassable <= 0.17)" in out
    picture = where.read_text()
    assert 'id="blocked-2"' in picture and 'id="blocked-5"' in picture
    assert "friction 0.17: proven impassable (cells of" in picture
    drawn = plot.read_text()
    assert 'id="exchanges"' in drawn and 'id="impassable"' in drawn and 'id="range-0"' in drawn


def test_paper_threshold_is_bracketed_by_a_gait_and_a_proof(tmp_path, capsys):
    # One worker: the two ends, then one bisection (two workers would cut in three parts).
    flags = ("--range", "0.38", "0.5", "--precision", "0.06", "--levels", "2", "--workers", "1")
    plot = tmp_path / "plot.svg"
    report, plans = run_margin(tmp_path, "paper", *flags, "--svg", str(plot))
    assert report["thresholds"] == [[0.44, 0.5]]
    (a, b) = report["thresholds"][0]
    assert b - a <= report["precision"] + 1e-9
    by_value = {p["value"]: p for p in report["probes"]}
    assert sorted(by_value) == [0.38, 0.44, 0.5]  # the two ends, then one bisection
    assert by_value[a]["status"] == "no_path" and by_value[a]["refused"] is None
    assert by_value[b]["status"] == "found"
    assert "not a gait-feasible posture" in by_value[0.38]["refused"]
    assert_certified_and_consistent("paper", report, plans)
    assert report["message"] == "traversable for friction >= 0.5 (proven impassable <= 0.44)"
    # The refused probe (0.38) and the proof (0.44) have marks of their own, each in the legend.
    drawn = plot.read_text()
    assert _marks(drawn, "impassable") == 1 and _marks(drawn, "refused") == 1
    texts = re.findall(r"<text[^>]*>([^<]*)</text>", drawn) or re.findall(r"<!-- (.*?) -->", drawn)
    assert "proof of no path" in texts and "refused (start or target infeasible)" in texts, texts


def _marks(svg: str, gid: str) -> int:
    """How many markers the plotted line with this id draws (matplotlib: one <use> each)."""
    found = re.search(rf'<g id="{gid}">(.*?)</g>', svg, re.S)
    return 0 if found is None else found.group(1).count("<use ")


@pytest.mark.parametrize(
    ("flags", "reason"),
    [
        (["--range", "0.8", "0.2"], "invalid margin: range: low must be below high"),
        (["--range", "0.3", "0.3"], "invalid margin: range: low must be below high"),
        (["--range", "-0.1", "0.5"], "invalid margin: range: values must be positive"),
        (["--range", "0.2", "0.3", "--precision", "0.5"], "invalid margin: precision: 0.5 is more"),
        (["--precision", "0"], "invalid margin: precision: must be positive"),
        (["--levels", "1"], "invalid margin: levels:"),
    ],
)
def test_bad_ranges_exit_2_with_the_reason(flags, reason, capsys):
    code = main(["margin", "--example", "straight", "--vary", "friction", *flags])
    captured = capsys.readouterr()
    assert code == 2 and captured.out == ""
    assert captured.err.startswith(reason) and captured.err.count("\n") == 1


def test_a_parameter_not_in_the_request_or_an_invalid_base_exits_2(tmp_path, capsys):
    assert main(["margin", "--example", "straight", "--vary", "radius"]) == 2
    assert capsys.readouterr().err.startswith("vary: 'radius' is not a request field")
    missing = {k: v for k, v in load_example("straight").items() if k != "friction"}
    path = tmp_path / "missing.json"
    path.write_text(json.dumps(missing))
    assert main(["margin", str(path), "--vary", "friction"]) == 2
    assert capsys.readouterr().err.startswith("invalid margin: request.friction: Field required")
    infeasible = {**load_example("straight"), "friction": 0.01}
    path.write_text(json.dumps(infeasible))
    assert main(["margin", str(path), "--vary", "friction"]) == 2
    assert capsys.readouterr().err.startswith("invalid base request: invalid request: start:")


def test_check_margin_requires_headroom(tmp_path, capsys):
    design = ROOT / "pcg" / "examples" / "straight.json"
    junit = tmp_path / "report.xml"
    # The design itself uncertified; its margin probe is certified all the same.
    argv = ["check", str(design), "--margin", "friction=0.1", "--certify", "off", "--quiet"]
    assert main([*argv, "--workers", "1", "--junit", str(junit)]) == 0
    line = capsys.readouterr().out
    assert line.startswith("PASS ") and "no bound: certify off" in line
    assert "; margin friction=0.1: at friction 0.4 traversable (" in line
    assert "optimal" in line.split("; margin")[1]
    assert "margin friction=0.1" in junit.read_text()
    # 0.45 leaves friction 0.05, where the start posture cannot brace: refused, so FAIL.
    found = Outcome(EXIT_FOUND, {"status": "found", "exchanges": 10}, seconds=1.0)
    outcome = check_margin(found, load_example("straight"), ("friction", 0.45), None)
    assert outcome.code == EXIT_NO_PATH
    assert outcome.margin.startswith("margin friction=0.45: at friction 0.05 NOT traversable")
    too_much = check_margin(found, load_example("straight"), ("robot_radius", 60.0), None)
    assert too_much.result is None and "no positive robot_radius" in too_much.error
    assert main(["check", str(design), "--margin", "friction=-1"]) == 2
    assert capsys.readouterr().err.startswith("margin: the amount must be a positive number")
