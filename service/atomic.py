"""Atomic file writes: a reader sees the old file or the whole new one, even after a crash.

Every job file (plan JSON, MCAP archive, SVG) is written through :func:`atomic_file`: a temporary
file in the same directory, fsynced, renamed over the target with :func:`os.replace`, and the
directory fsynced so that the rename itself survives a power loss. The temporary file is created
afresh (``O_EXCL | O_NOFOLLOW``: a symlink planted under its name is not followed), and the rename
replaces a symlink at ``path`` rather than its target, so a write into the data dir never lands
outside it. Files a command writes for its user go through :mod:`service.outputs`, which keeps a
symlink, a device or a FIFO there.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any, BinaryIO


@contextlib.contextmanager
def atomic_file(path: Path) -> Iterator[BinaryIO]:
    """A binary stream whose content replaces ``path`` when the block ends without an error.

    On an error the temporary file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    # Unique per process and thread: two writers of one path never share a temporary file.
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    try:
        with _create(tmp) as stream:
            yield stream
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise
    fsync_dir(path.parent)


def _create(tmp: Path) -> BinaryIO:
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(tmp, flags, 0o666)
    except FileExistsError:  # left by a killed process of the same pid, or planted: not ours
        tmp.unlink()
        fd = os.open(tmp, flags, 0o666)
    return os.fdopen(fd, "wb")


def job_folder(directory: Path) -> Path:
    """``directory`` (a job's folder in the data dir), made if missing; OSError (ELOOP) when it
    is a symlink, which would take the job's files out of the data dir."""
    directory.mkdir(parents=True, exist_ok=True)
    if directory.is_symlink():
        raise OSError(errno.ELOOP, "a symlink, not a folder of the data dir", str(directory))
    return directory


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (:func:`atomic_file`)."""
    with atomic_file(path) as stream:
        stream.write(data)


def write_json_atomic(path: Path, data: Any) -> None:
    """Write ``data`` as strict, compact JSON to ``path`` atomically (:func:`atomic_file`)."""
    text = json.dumps(data, allow_nan=False, separators=(",", ":"))
    write_bytes_atomic(path, text.encode("utf-8"))


def fsync_dir(directory: Path) -> None:
    """Flush a directory's entries (a rename into it) to disk, where the platform allows it."""
    with contextlib.suppress(OSError):  # not every platform can open a directory
        fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
