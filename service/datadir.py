"""The data directory on disk: its layout, free space, full disks, and no half-written files.

A full disk must never turn into a 500 or a job that claims success: the service refuses new
jobs below ``min_free_bytes`` (507), recognises ENOSPC and SQLite's "database or disk is full"
(:func:`is_disk_full`, answered 507 too), and removes what an interrupted write left behind.
Temporary files are those of :func:`service.atomic.atomic_file`: ``.NAME.PID.THREAD.tmp``
beside their target. A :class:`SpaceReserve` beside the job store keeps room for the scheduler to
record how running jobs end once the disk is full.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import sqlite3
from dataclasses import dataclass
from pathlib import Path

DB_FILE = "jobs.sqlite3"
JOBS_DIR = "jobs"
PLAN_FILE = "plan.json"  # in a job's folder, JOBS_DIR/<job id>/
ARCHIVE_FILE = "archive.mcap"  # beside it
RESERVE_FILE = DB_FILE + ".reserve"
RESERVE_BYTES = 1024 * 1024
RESERVE_STEP = 64 * 1024  # more than one write of the store needs (a few 4 KiB pages)
PARTIAL_SUFFIX = ".tmp"
_FULL_ERRNOS = {errno.ENOSPC, errno.EDQUOT}
_SQLITE_FULL = "database or disk is full"


@dataclass(frozen=True)
class Space:
    """Free bytes of the data directory (the smaller of its own and its jobs folder's
    filesystems, which may be different mounts) against the configured floor."""

    free_bytes: int
    min_free_bytes: int

    @property
    def low(self) -> bool:
        return self.free_bytes < self.min_free_bytes

    def reason(self, data_dir: Path) -> str:
        return (
            f"low disk space in {data_dir}: {self.free_bytes} bytes free, "
            f"{self.min_free_bytes} needed (min_free_bytes)"
        )


def free_space(data_dir: Path, min_free_bytes: int) -> Space:
    """Bytes an unprivileged process may still write under ``data_dir`` (statvfs)."""
    free = []
    for path in (data_dir, data_dir / JOBS_DIR):
        with contextlib.suppress(OSError):  # the jobs folder may not exist yet
            free.append(free_bytes(path))
    return Space(min(free) if free else 0, min_free_bytes)


def free_bytes(path: Path) -> int:
    """Bytes an unprivileged process may still write on the file system of ``path``."""
    stat = os.statvfs(path)
    return stat.f_bavail * stat.f_frsize


def is_disk_full(exc: BaseException) -> bool:
    """Whether ``exc`` says the disk (or the user's quota) is full."""
    if isinstance(exc, OSError) and exc.errno in _FULL_ERRNOS:
        return True
    if isinstance(exc, sqlite3.DatabaseError):
        code = getattr(exc, "sqlite_errorcode", None)
        return code == sqlite3.SQLITE_FULL or _SQLITE_FULL in str(exc)
    return False


class SpaceReserve:
    """A file of ``size`` bytes held in the data dir for the job store's last writes.

    Once the disk is full, the scheduler gives it back ``step`` bytes at a time, each just
    before it retries a write that records how a job ended, so that the write finds room while
    workers and new jobs still find the disk full (they fail, or wait). It fills the file again
    when there is room. Allocated with ``posix_fallocate``, so the bytes are really taken.
    """

    def __init__(self, path: Path, size: int = RESERVE_BYTES, step: int = RESERVE_STEP) -> None:
        self.path = path
        self.size = size
        self.step = step

    def held(self) -> int:
        """Bytes the file holds now (0 when it does not exist)."""
        try:
            return min(self.size, os.stat(self.path).st_size)
        except FileNotFoundError:
            return 0

    def refill(self) -> bool:
        """Grow the file back to ``size`` bytes; whether it has them (False: the disk is full).
        Raises OSError when the file cannot be allocated for another reason."""
        try:
            fd = os.open(self.path, os.O_WRONLY | os.O_CREAT, 0o600)
            try:
                os.posix_fallocate(fd, 0, self.size)
            finally:
                os.close(fd)
        except OSError as exc:
            if exc.errno in _FULL_ERRNOS:
                return False
            raise
        return True

    def give_back(self) -> bool:
        """Free ``step`` bytes of the file to the file system; False when none is left."""
        held = self.held()
        if held == 0:
            return False
        os.truncate(self.path, max(0, held - self.step))
        return True


def remove_partial_files(directory: Path) -> list[Path]:
    """Delete the temporary files of interrupted atomic writes in ``directory``."""
    removed = []
    with contextlib.suppress(FileNotFoundError, NotADirectoryError):
        for path in directory.iterdir():
            if path.name.endswith(PARTIAL_SUFFIX) and path.is_file():
                with contextlib.suppress(FileNotFoundError):
                    path.unlink()
                    removed.append(path)
    return removed


def discard_job_files(job_dir: Path) -> None:
    """Remove a job's folder with everything in it (a failed or canceled job keeps no files)."""
    shutil.rmtree(job_dir, ignore_errors=True)


def tidy_job_dir(job_dir: Path, keep_results: bool) -> None:
    """After an attempt ends: drop partial files, and the results too unless they stand."""
    if keep_results:
        remove_partial_files(job_dir)
    else:
        discard_job_files(job_dir)


def folder_bytes(directory: Path) -> int:
    """Bytes of the regular files under ``directory`` (0 if it does not exist)."""
    total = 0
    for root, _, files in os.walk(directory):
        for name in files:
            with contextlib.suppress(OSError):
                total += os.lstat(os.path.join(root, name)).st_size
    return total
