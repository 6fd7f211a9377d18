"""The ``pcg`` commands' output files are written atomically: a write that fails (a full disk,
a target that is a directory) exits 2 with one line naming the option and the path, leaves the
previous file as it was, and leaves no temporary file behind.

A full disk is the real thing for one process: its file-size limit (``RLIMIT_FSIZE``; Python
ignores SIGXFSZ, so a write past it fails with EFBIG) is set below the output's size.
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
from pathlib import Path

import ezdxf
import pytest

ROOT = Path(__file__).resolve().parents[1]
STRAIGHT = ROOT / "pcg" / "examples" / "straight.json"
OLD = b"the previous output\n"

pytestmark = pytest.mark.timeout(120)


def pcg(*argv: str, file_size_limit: int | None = None) -> subprocess.CompletedProcess[str]:
    """``pcg ARGV`` in a process whose files may not grow past ``file_size_limit`` bytes."""

    def limit() -> None:
        if file_size_limit is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (file_size_limit, file_size_limit))

    return subprocess.run(
        [sys.executable, "-m", "service.cli", *argv],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=100,
        preexec_fn=limit,
    )


def straight_drawing(directory: Path) -> Path:
    """The straight example as a DXF drawing (its two sides) with its sidecar."""
    request = json.loads(STRAIGHT.read_text())
    doc = ezdxf.new()
    doc.header["$INSUNITS"] = 5
    for wall in request["tunnel"]["walls"]:
        doc.modelspace().add_lwpolyline([wall["start"], wall["end"]], dxfattribs={"layer": "WALLS"})
    path = directory / "straight.dxf"
    doc.saveas(path)
    fields = {k: v for k, v in request.items() if k != "tunnel"}
    path.with_suffix(".json").write_text(json.dumps(fields))
    return path


def assert_refused(proc: subprocess.CompletedProcess[str], option: str, path: Path) -> None:
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{option} {path}: cannot write: "), lines


# Each command with one output file, on the straight example (under a second to plan).
OUTPUTS = {
    "plan -o": (["plan", str(STRAIGHT), "-o"], "-o"),
    "plan --svg": (["plan", str(STRAIGHT), "--svg"], "--svg"),
    "check --junit": (["check", str(STRAIGHT), "--junit"], "--junit"),
}


@pytest.mark.parametrize("case", OUTPUTS)
def test_a_full_disk_leaves_the_previous_output_and_no_temporary_file(
    tmp_path: Path, case: str
) -> None:
    argv, option = OUTPUTS[case]
    target = tmp_path / "out"
    target.write_bytes(OLD)
    # Below every output (a JUnit report of one design is some 400 bytes).
    proc = pcg(*argv, str(target), file_size_limit=128)
    assert_refused(proc, option, target)
    assert target.read_bytes() == OLD
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_an_interrupted_archive_leaves_no_file_under_its_name(tmp_path: Path) -> None:
    """The archive streams: its writer has written 4 kB of the file when the disk is full."""
    target = tmp_path / "plan.mcap"
    proc = pcg("plan", str(STRAIGHT), "--mcap", str(target), file_size_limit=4096)
    assert_refused(proc, "--mcap", target)
    assert list(tmp_path.iterdir()) == []


def test_convert_on_a_full_disk(tmp_path: Path) -> None:
    drawing = straight_drawing(tmp_path)
    target = tmp_path / "request.json"
    target.write_bytes(OLD)
    proc = pcg("convert", str(drawing), "-o", str(target), "--indent", "2", file_size_limit=300)
    assert_refused(proc, "-o", target)
    assert target.read_bytes() == OLD
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "request.json",
        "straight.dxf",
        "straight.json",
    ]
    assert pcg("convert", str(drawing), "-o", str(target)).returncode == 0
    assert json.loads(target.read_text())["tunnel"]["walls"]


def test_margin_writes_its_report_whole_and_refuses_the_picture(tmp_path: Path) -> None:
    report, picture = tmp_path / "report.json", tmp_path / "break.svg"
    picture.write_bytes(OLD)
    argv = ["margin", str(STRAIGHT), "--vary", "friction", "--levels", "2", "--precision", "0.5"]
    argv += ["--workers", "1", "-o", str(report), "--plan-svg", str(picture)]
    proc = pcg(*argv, file_size_limit=8192)  # the report is some 1.6 kB, the picture 25 kB
    assert_refused(proc, "--plan-svg", picture)
    assert json.loads(report.read_text())["vary"] == "friction"
    assert picture.read_bytes() == OLD
    assert sorted(p.name for p in tmp_path.iterdir()) == ["break.svg", "report.json"]


def test_an_output_that_is_a_directory_is_refused_and_kept(tmp_path: Path) -> None:
    target = tmp_path / "plan.json"
    target.mkdir()
    (target / "inside").write_bytes(OLD)
    proc = pcg("plan", str(STRAIGHT), "-o", str(target))
    assert_refused(proc, "-o", target)
    assert [p.name for p in target.iterdir()] == ["inside"]
    assert [p.name for p in tmp_path.iterdir()] == ["plan.json"]
    missing = tmp_path / "no" / "plan.json"
    assert_refused(pcg("plan", str(STRAIGHT), "--svg", str(missing)), "--svg", missing)


@pytest.mark.parametrize("workers", ["1", "2"])
def test_a_probe_archive_that_cannot_be_written_exits_2(tmp_path: Path, workers: str) -> None:
    """``pcg margin --mcap``: each probe writes its archive where it is planned, in this
    process (one worker) or in a pool's; a full disk there is the command's exit 2 naming the
    archive, not a probe that "died"."""
    directory = tmp_path / "archives"
    proc = pcg(
        "margin",
        str(STRAIGHT),
        "--vary",
        "friction",
        "--range",
        "0.4",
        "0.5",
        "--precision",
        "0.06",
        "--workers",
        workers,
        "--mcap",
        str(directory),
        file_size_limit=128,
    )
    assert proc.returncode == 2, proc.stderr
    line = proc.stderr.strip().splitlines()[-1]
    assert line.startswith(f"--mcap {directory}/friction-") and ": cannot write: " in line, line
    assert "died" not in proc.stdout + proc.stderr
