"""The service's own writes stay in the data dir: the temporary file of an atomic write is created
afresh, never through a symlink planted under its name, and a job folder that is a symlink (out
of the data dir) is refused instead of written into."""

from __future__ import annotations

import errno
import os
import threading
from pathlib import Path

import pytest

from service.atomic import job_folder, write_bytes_atomic


def test_a_symlink_under_the_temporary_name_is_not_followed(tmp_path: Path) -> None:
    data, outside = tmp_path / "data", tmp_path / "outside"
    data.mkdir()
    outside.mkdir()
    victim = outside / "precious"
    victim.write_bytes(b"keep me\n")
    target = data / "plan.json"
    planted = target.with_name(f".{target.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    planted.symlink_to(victim)
    write_bytes_atomic(target, b"{}\n")
    assert target.read_bytes() == b"{}\n" and not target.is_symlink()
    assert victim.read_bytes() == b"keep me\n"
    assert sorted(p.name for p in data.iterdir()) == ["plan.json"]


def test_a_symlink_at_the_file_itself_is_replaced_not_followed(tmp_path: Path) -> None:
    victim = tmp_path / "outside"
    victim.write_bytes(b"keep me\n")
    target = tmp_path / "data-plan.json"
    target.symlink_to(victim)
    write_bytes_atomic(target, b"{}\n")
    assert not target.is_symlink() and target.read_bytes() == b"{}\n"
    assert victim.read_bytes() == b"keep me\n"


def test_a_job_folder_that_is_a_symlink_is_refused(tmp_path: Path) -> None:
    jobs, outside = tmp_path / "data" / "jobs", tmp_path / "outside"
    jobs.mkdir(parents=True)
    outside.mkdir()
    (jobs / "abc").symlink_to(outside)
    with pytest.raises(OSError) as caught:
        job_folder(jobs / "abc")
    assert caught.value.errno == errno.ELOOP
    assert job_folder(jobs / "def") == jobs / "def" and (jobs / "def").is_dir()
    assert list(outside.iterdir()) == []
