"""The scheduler's writes to the job store, and the data dir's full disk.

:class:`StoreWrites` runs one write at a time and tells the scheduler whether it failed, so that
the scheduler keeps what it could not store for its next tick. A kind of write that fails is
logged once, not at every retry. A write that finds the disk full puts the data dir in the
*full* state: the scheduler then starts no queued job and records no progress, and the writes
that end jobs get room from the store's :class:`~service.datadir.SpaceReserve`, given back a
step at a time. When the store's file system has room for the whole reserve and as much again
(checked every second), the reserve is refilled and the full state ends.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from service.datadir import RESERVE_BYTES, RESERVE_FILE, SpaceReserve, free_bytes, is_disk_full

log = logging.getLogger(__name__)

ROOM_CHECK_SECONDS = 1.0

T = TypeVar("T")


class StoreWrites:
    """Writes to the store of ``data_dir`` (``jobs.sqlite3``), with its reserve beside it."""

    def __init__(self, data_dir: Path) -> None:
        self._data_dir = data_dir
        self._reserve: SpaceReserve | None = SpaceReserve(data_dir / RESERVE_FILE)
        self._failing: dict[str, int] = {}  # kind of write -> failures since it last worked
        self._last_room_check = 0.0
        self.full = False

    def start(self) -> None:
        if not self._refill():
            log.warning("no room for the store's reserve yet (the data dir is full)")

    def write(self, kind: str, write: Callable[[], T]) -> tuple[T | None, Exception | None]:
        """Run one store write; returns (its result, None) or (None, the exception). A kind of
        write that fails is logged once: until it works again, or while the disk is full,
        until there is room."""
        try:
            result = write()
        except Exception as exc:
            full = is_disk_full(exc)
            if kind not in self._failing and full:
                log.warning("could not store a job's %s: %s (logged once)", kind, exc)
            elif kind not in self._failing:
                log.exception("could not store a job's %s; retrying (logged once)", kind)
            self._failing[kind] = self._failing.get(kind, 0) + 1
            if full:
                self._disk_full(exc)
            return None, exc
        if not self.full and (failures := self._failing.pop(kind, 0)):
            log.info("stored a job's %s again, after %d failed write(s)", kind, failures)
        return result, None

    def give_back_reserve(self) -> bool:
        """Free one step of the reserve for a write that ends a job; False when none is left."""
        if self._reserve is None:
            return False
        try:
            return self._reserve.give_back()
        except OSError as exc:
            log.warning("cannot use the store's reserve %s: %s", self._reserve.path, exc)
            self._reserve = None
            return False

    def check_room(self) -> None:
        """Every second while the disk is full (or the reserve is short): when the store's file
        system has room for the missing part of the reserve and a whole reserve more, refill
        it and end the full state."""
        now = time.monotonic()
        reserve = self._reserve
        short = reserve is not None and reserve.held() < reserve.size
        if not (self.full or short) or now - self._last_room_check < ROOM_CHECK_SECONDS:
            return
        self._last_room_check = now
        try:
            free = free_bytes(self._data_dir)
        except OSError:
            return
        missing = reserve.size - reserve.held() if reserve is not None else 0
        if free < missing + RESERVE_BYTES or not self._refill():
            return
        if self.full:
            self.full = False
            failed = sum(self._failing.values())
            self._failing.clear()  # a later full disk is logged again
            log.info(
                "the data dir has room again (%d bytes free, %d write(s) had failed): jobs"
                " start again",
                free,
                failed,
            )

    def _disk_full(self, exc: Exception) -> None:
        if self.full:
            return
        self.full = True
        log.warning(
            "the job store found the data dir full (%s): queued jobs wait and progress is not"
            " recorded until there is room; the ends of running jobs are recorded in the"
            " store's reserve",
            exc,
        )

    def _refill(self) -> bool:
        """Fill the reserve to its size; whether it has it (True without a reserve)."""
        if self._reserve is None:
            return True
        try:
            if self._reserve.refill():
                return True
        except OSError as exc:
            log.warning("cannot keep a reserve %s: %s", self._reserve.path, exc)
            self._reserve = None
            return True
        return False
