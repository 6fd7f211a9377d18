"""The terminal: ``pcg plan`` and ``pcg check`` draw a progress line on stderr when it is a
terminal (run here under a pseudo-terminal), stay silent when it is not or with ``--quiet``,
and print the diagnosis for people; ``--version`` and the examples in the help."""

from __future__ import annotations

import json
import os
import pty
import re
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from tunnels import STRAIGHT  # noqa: E402

from schemas.examples import example_names  # noqa: E402
from service.cli import main  # noqa: E402

ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")

pytestmark = pytest.mark.timeout(120)


def run_on_terminal(tmp_path: Path, *argv: str) -> tuple[int, str, str]:
    """Run ``pcg ARGV`` with stderr on a pseudo-terminal and stdout to a file; returns the exit
    code, stdout, and what the terminal showed (escape sequences removed)."""
    master, slave = pty.openpty()
    out_path = tmp_path / "stdout.txt"
    with out_path.open("wb") as out:
        process = subprocess.Popen(
            [sys.executable, "-m", "service.cli", *argv],
            cwd=ROOT,
            stdin=subprocess.DEVNULL,
            stdout=out,
            stderr=slave,
            env={**os.environ, "COLUMNS": "100", "TERM": "xterm"},
        )
    os.close(slave)
    shown = bytearray()
    while True:
        try:
            chunk = os.read(master, 65536)
        except OSError:  # EIO: the process closed the terminal
            break
        if not chunk:
            break
        shown += chunk
    os.close(master)
    code = process.wait(timeout=60)
    return code, out_path.read_text(), ANSI.sub("", shown.decode("utf-8", "replace"))


def test_plan_shows_stages_and_fraction_on_a_terminal(tmp_path):
    code, out, shown = run_on_terminal(tmp_path, "plan", "--example", "straight", "--workers", "1")
    assert code == 0
    assert json.loads(out)["status"] == "found"  # stdout is the plan, untouched
    for stage in ("straight: cells", "straight: search", "straight: certify"):
        assert stage in shown, shown
    assert re.search(r"straight: cells .* 100%", shown), shown
    assert re.search(r"\b\d{1,3}%", shown)


def test_quiet_terminal_gets_the_verdict_and_diagnosis_only(tmp_path):
    # Two cubes per set lose the straight tunnel's gait; uncertified, that is undecided.
    request = tmp_path / "req.json"
    request.write_text(json.dumps({**STRAIGHT, "cubes_per_cell": 2}))
    argv = ("plan", str(request), "--quiet", "--certify", "off")
    code, out, shown = run_on_terminal(tmp_path, *argv)
    assert code == 4 and json.loads(out)["status"] == "undecided"
    lines = shown.strip().splitlines()
    assert len(lines) == 2, shown
    assert lines[0].startswith("pcg plan: undecided (certify off): ")
    assert lines[1].startswith("pcg plan: diagnosis: reachable postures touch walls ")


def test_check_lines_stay_whole_under_the_progress_line(tmp_path):
    # One design to plan, and one refused at once (its line comes while the display is live).
    names = [str(tmp_path / "a.json"), str(tmp_path / "b.json")]
    Path(names[0]).write_text(json.dumps(STRAIGHT))
    Path(names[1]).write_text(json.dumps({**STRAIGHT, "friction": -1}))
    argv = ("check", *names, "--workers", "1", "--certify", "off")
    code, out, shown = run_on_terminal(tmp_path, *argv)
    assert code == 1
    lines = out.splitlines()
    assert [line.split(":")[0] for line in lines] == [f"PASS {names[0]}", f"ERROR {names[1]}"]
    assert lines[1].startswith(f"ERROR {names[1]}: invalid request: friction: ")
    assert f"{names[0]}: cells" in shown and f"{names[1]}: starting" in shown
    assert "PASS" not in shown and "ERROR" not in shown  # stdout's lines stay on stdout


def test_not_a_terminal_no_progress(capsys):
    assert main(["plan", "--example", "straight", "--workers", "1", "--certify", "off"]) == 0
    captured = capsys.readouterr()
    assert captured.err == "" and json.loads(captured.out)["status"] == "found"


def test_version_and_examples_in_help(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out == f"pcg {version('pcg-planner')}\n"
    with pytest.raises(SystemExit):
        main(["plan", "--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    assert f"plan a packaged example: {', '.join(example_names())}" in help_text
    assert main(["plan", "--example", "nope"]) == 2
    assert capsys.readouterr().err == (
        f"unknown example 'nope'; known examples: {', '.join(example_names())}\n"
    )


def test_the_progress_line_runs_no_thread_so_large_plans_still_fan_out() -> None:
    # service.local_fanout forks cell workers only from a single-threaded process.
    import threading

    from service.cli.progress import ProgressLine
    from service.local_fanout import local_workers

    before = threading.active_count()
    with ProgressLine(enabled=True, label="winding60") as line:
        line.update("cubes", 0.5)
        assert threading.active_count() == before
        if before == 1:
            assert local_workers(2, n_triples=10_000, p=10) == 2
