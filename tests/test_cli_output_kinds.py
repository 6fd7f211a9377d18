"""Whatever an output path of a ``pcg`` command names stays what it is (service.outputs): a FIFO
gives its reader the whole document, a symlink stays a link and its target gets the document, a
character device stays that device, ``-`` and ``/dev/stdout`` are stdout; a missing directory
exits 2 with one line. Every output of every command is tried: each run points all of a
command's outputs at paths of one kind.

Devices are made with ``os.mknod`` in a temporary directory (never the machine's /dev/null).
"""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import threading
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path

import ezdxf
import pytest

from service.archive.reader import validate_archive

ROOT = Path(__file__).resolve().parents[1]
STRAIGHT = ROOT / "pcg" / "examples" / "straight.json"
OLD = b"the previous content\n"

pytestmark = pytest.mark.timeout(180)


def _json(data: bytes, tmp: Path) -> None:
    assert isinstance(json.loads(data), dict)


def _svg(data: bytes, tmp: Path) -> None:
    assert data.rstrip().endswith(b"</svg>") and b"<svg" in data, data[:80]


def _junit(data: bytes, tmp: Path) -> None:
    assert ET.fromstring(data).tag == "testsuites"


def _mcap(data: bytes, tmp: Path) -> None:
    copy = tmp / "copy.mcap"
    copy.write_bytes(data)
    validate_archive(copy)


Check = Callable[[bytes, Path], None]


def _drawing(directory: Path) -> Path:
    request = json.loads(STRAIGHT.read_text())
    doc = ezdxf.new()
    for wall in request["tunnel"]["walls"]:
        doc.modelspace().add_lwpolyline([wall["start"], wall["end"]], dxfattribs={"layer": "WALLS"})
    path = directory / "straight.dxf"
    doc.saveas(path)
    path.with_suffix(".json").write_text(
        json.dumps({k: v for k, v in request.items() if k != "tunnel"})
    )
    return path


MARGIN = ["margin", str(STRAIGHT), "--vary", "friction", "--levels", "2", "--precision", "0.5"]
# command -> (the arguments before the outputs, [(option, what its document must be)])
COMMANDS: dict[str, tuple[list[str], list[tuple[str, Check]]]] = {
    "plan": (["plan", str(STRAIGHT)], [("-o", _json), ("--mcap", _mcap), ("--svg", _svg)]),
    "check": (["check", str(STRAIGHT)], [("--junit", _junit)]),
    "margin": (
        [*MARGIN, "--workers", "1"],
        [("-o", _json), ("--svg", _svg), ("--plan-svg", _svg)],
    ),
    "convert": (["convert", "DRAWING"], [("-o", _json)]),
}


def run(command: str, paths: list[Path], tmp: Path) -> subprocess.CompletedProcess[bytes]:
    head, outputs = COMMANDS[command]
    argv = [str(_drawing(tmp)) if a == "DRAWING" else a for a in head]
    for (option, _), path in zip(outputs, paths, strict=True):
        argv += [option, str(path)]
    return subprocess.run(
        [sys.executable, "-m", "service.cli", *argv],
        cwd=ROOT,
        capture_output=True,
        timeout=150,
    )


class FifoReader:
    """A FIFO with a thread that reads it to the end (what a pipeline's reader would get)."""

    def __init__(self, path: Path) -> None:
        os.mkfifo(path)
        self.path = path
        self.data = b""
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self) -> None:
        with open(self.path, "rb") as fifo:  # blocks until the command opens it
            self.data = fifo.read()

    def finish(self) -> bytes:
        self.thread.join(30)
        if self.thread.is_alive():  # never opened by the command: release the reader
            os.close(os.open(self.path, os.O_WRONLY | os.O_NONBLOCK))
            self.thread.join(5)
        return self.data


@pytest.mark.parametrize("command", COMMANDS)
def test_a_fifo_reader_gets_the_whole_document(tmp_path: Path, command: str) -> None:
    outputs = COMMANDS[command][1]
    readers = [FifoReader(tmp_path / f"out{i}") for i in range(len(outputs))]
    proc = run(command, [r.path for r in readers], tmp_path)
    assert proc.returncode == 0, proc.stderr
    for reader, (option, check) in zip(readers, outputs, strict=True):
        data = reader.finish()
        assert data, f"{option}: the reader got nothing"
        check(data, tmp_path)
        assert stat.S_ISFIFO(os.lstat(reader.path).st_mode), option


@pytest.mark.parametrize("command", COMMANDS)
def test_a_symlink_stays_and_its_target_gets_the_document(tmp_path: Path, command: str) -> None:
    outputs = COMMANDS[command][1]
    dated = tmp_path / "results"
    dated.mkdir()
    links, targets = [], []
    for i in range(len(outputs)):
        target = dated / f"2026-12-22-{i}"
        if i % 2 == 0:
            target.write_bytes(OLD)  # a link to a file that exists ...
        links.append(tmp_path / f"latest{i}")  # ... and one to a file not yet written
        links[-1].symlink_to(Path("results") / target.name)
        targets.append(target)
    proc = run(command, links, tmp_path)
    assert proc.returncode == 0, proc.stderr
    for link, target, (option, check) in zip(links, targets, outputs, strict=True):
        assert link.is_symlink() and os.readlink(link) == f"results/{target.name}", option
        check(target.read_bytes(), tmp_path)
    assert sorted(p.name for p in dated.iterdir()) == sorted(t.name for t in targets)


@pytest.mark.parametrize("command", COMMANDS)
def test_a_character_device_stays_a_device(tmp_path: Path, command: str) -> None:
    if os.geteuid() != 0:
        pytest.skip("os.mknod of a character device needs root (CAP_MKNOD)")
    outputs = COMMANDS[command][1]
    devices = [tmp_path / f"null{i}" for i in range(len(outputs))]
    try:
        for device in devices:
            os.mknod(device, stat.S_IFCHR | 0o666, os.makedev(1, 3))  # a second /dev/null
    except PermissionError as exc:
        pytest.skip(f"os.mknod refused in this container: {exc}")
    proc = run(command, devices, tmp_path)
    assert proc.returncode == 0, proc.stderr
    for device, (option, _) in zip(devices, outputs, strict=True):
        mode = os.lstat(device)
        assert stat.S_ISCHR(mode.st_mode) and mode.st_rdev == os.makedev(1, 3), option
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


@pytest.mark.parametrize("command", COMMANDS)
def test_a_missing_directory_exits_2_with_one_line(tmp_path: Path, command: str) -> None:
    outputs = COMMANDS[command][1]
    paths = [tmp_path / "no" / f"out{i}" for i in range(len(outputs))]
    proc = run(command, paths, tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.decode().splitlines()
    option = outputs[0][0]
    assert lines == [f"{option} {paths[0]}: cannot write: No such file or directory"], lines
    assert not (tmp_path / "no").exists()


@pytest.mark.parametrize("path", ["-", "/dev/stdout"])
def test_dash_and_dev_stdout_are_stdout(tmp_path: Path, path: str) -> None:
    proc = run("plan", [Path(path), tmp_path / "plan.mcap", tmp_path / "plan.svg"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["status"] == "found"
    assert not Path("-").exists() and not (ROOT / "-").exists()


def test_dev_stdout_redirected_to_a_file_is_written_in_place(tmp_path: Path) -> None:
    """The shell's file behind /dev/stdout is written through the open descriptor (as ``>``
    would), not replaced by a new file the shell's descriptor no longer names."""
    out = tmp_path / "stdout.txt"
    with open(out, "wb") as stream:
        proc = subprocess.run(
            [sys.executable, "-m", "service.cli", "plan", str(STRAIGHT), "-o", "/dev/stdout"],
            cwd=ROOT,
            stdout=stream,
            stderr=subprocess.PIPE,
            timeout=150,
        )
        inode = os.fstat(stream.fileno()).st_ino
    assert proc.returncode == 0, proc.stderr
    assert os.stat(out).st_ino == inode
    assert json.loads(out.read_bytes())["status"] == "found"


def test_a_unix_socket_is_connected_to_and_given_the_document(tmp_path: Path) -> None:
    import socket

    path = tmp_path / "plan.sock"
    received = bytearray()
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as listener:
        listener.bind(str(path))
        listener.listen(1)

        def serve() -> None:
            connection, _ = listener.accept()
            with connection:
                while chunk := connection.recv(65536):
                    received.extend(chunk)

        thread = threading.Thread(target=serve, daemon=True)
        thread.start()
        proc = run("plan", [path, tmp_path / "plan.mcap", tmp_path / "plan.svg"], tmp_path)
        thread.join(30)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(bytes(received))["status"] == "found"
    assert stat.S_ISSOCK(os.lstat(path).st_mode)
