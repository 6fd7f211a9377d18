"""The one writer of the files a command writes for its user (``-o``, ``--svg``, ``--mcap``,
``--junit``, ...): whatever the path names is kept as what it is.

- a regular file, or a path that does not exist yet: replaced atomically
  (:func:`service.atomic.atomic_file`: a reader sees the old file or the whole new one);
- a symlink: its target is replaced atomically (or created, for a dangling link); the link
  stays;
- anything else (a character or block device such as ``/dev/null``, a FIFO, a socket, a file
  descriptor such as ``/dev/stdout``): opened and written in place, never renamed over, since
  a rename would put a regular file where the device or the pipe was;
- ``-``: this process's stdout.
"""

from __future__ import annotations

import contextlib
import io
import os
import socket
import stat
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO, cast

from service.atomic import atomic_file

STDOUT = "-"
_SYMLINK_HOPS = 40  # as the kernel's limit on nested links (ELOOP)


@contextlib.contextmanager
def output_file(path: str | Path) -> Iterator[BinaryIO]:
    """A binary stream whose content becomes the output ``path`` when the block ends without an
    error (see the module's rules). On an error an atomically replaced file is left as it was;
    a device or a pipe has been given what was written before the error. OSError for a path
    that cannot be written (its directory missing, a directory, a socket nobody listens on)."""
    if str(path) == STDOUT:
        sys.stdout.flush()
        yield _sequential(sys.stdout.buffer)
        sys.stdout.buffer.flush()
        return
    path = Path(path)
    target = replaceable_target(path)
    if target is not None:
        with atomic_file(target) as stream:
            yield stream
        return
    if stat.S_ISSOCK(os.stat(path).st_mode):
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
            sock.connect(str(path))
            with sock.makefile("wb") as raw:
                yield _sequential(cast("BinaryIO", raw))
        return
    # O_TRUNC is harmless on a device or a FIFO, and what ``>`` does to a regular file behind
    # /dev/stdout.
    with open(path, "wb") as raw:
        yield _sequential(raw)


def write_output_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` as the output ``path`` (:func:`output_file`)."""
    with output_file(path) as stream:
        stream.write(data)


def replaceable_target(path: Path) -> Path | None:
    """The regular file to replace atomically for the output ``path`` (its own path, a
    symlink's resolved target, or where a missing path or a dangling link will be created),
    or None when ``path`` is to be written in place (not a regular file, or a file descriptor
    of this process such as /dev/stdout, whose file the shell opened and may be appending
    to). OSError when the path cannot be examined (a parent that is not a directory...)."""
    try:
        mode = os.stat(path).st_mode  # follows symlinks: what a write would reach
    except FileNotFoundError:
        if _names_open_descriptor(path):
            return None
        return Path(os.path.realpath(path))  # the directory may be missing: atomic_file says so
    if not stat.S_ISREG(mode) or _names_open_descriptor(path):
        return None
    return Path(os.path.realpath(path))


def _names_open_descriptor(path: Path) -> bool:
    """Whether ``path`` or a link it goes through lies in /proc (/dev/stdout, /dev/fd/1 and
    /proc/self/fd/1 are links into /proc/self/fd, whose entries stand for open files)."""
    for _ in range(_SYMLINK_HOPS):
        parent = Path(os.path.realpath(path.parent))
        if parent.parts[:2] == ("/", "proc"):
            return True
        path = parent / path.name
        if not path.is_symlink():
            return False
        path = parent / os.readlink(path)
    return False


def _sequential(raw: BinaryIO) -> BinaryIO:
    return cast("BinaryIO", _Sequential(raw))


class _Sequential(io.RawIOBase):
    """A stream written front to back that knows its position, for writers that ask for
    ``tell()`` (the MCAP writer) on a FIFO or stdout, where the OS cannot say it."""

    def __init__(self, raw: BinaryIO) -> None:
        super().__init__()
        self._raw = raw
        self._position = 0

    def writable(self) -> bool:
        return True

    def write(self, data: bytes | bytearray | memoryview) -> int:  # type: ignore[override]
        view = memoryview(data)
        written = 0
        while written < len(view):  # a pipe may take part of a large write
            n = self._raw.write(view[written:])
            written += len(view[written:]) if n is None else n
        self._position += written
        return written

    def tell(self) -> int:
        return self._position

    def flush(self) -> None:
        if not self._raw.closed:
            self._raw.flush()
