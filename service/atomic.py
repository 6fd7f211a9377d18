"""Atomic file writes: a reader sees the old file or the whole new one, even after a crash.

Every job file (plan JSON, MCAP archive, SVG) is written through :func:`atomic_file`: a temporary
file in the same directory, fsynced, renamed over the target with :func:`os.replace`, and the
directory fsynced so that the rename itself survives a power loss.
"""

from __future__ import annotations

import contextlib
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
        with open(tmp, "wb") as stream:
            yield stream
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise
    fsync_dir(path.parent)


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
