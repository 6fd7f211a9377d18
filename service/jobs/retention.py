"""Retention: which finished jobs to delete, and deleting them safely beside a running server.

One policy for the server's background sweep (``PCG_RETENTION_*``) and for ``pcg gc``:

- a finished job (succeeded, failed, canceled) goes when it finished more than ``max_age``
  seconds ago, and, while the job folders together hold more than ``max_bytes``, the oldest
  finished jobs go first. Queued and running jobs are never deleted;
- a deleted job is gone: its id answers 404 and it leaves the listings;
- the row goes before the folder, in a durable transaction: a crash in between leaves a folder
  without a row (an orphan, removed by the next sweep or start-up), never a row whose files
  are missing. A folder no row names is an orphan as well;
- a finished design margin (``/v1/margins``) goes when it finished more than ``max_age``
  seconds ago (it has no folder, so ``max_bytes`` does not count it), and then answers 404.
  Its probe jobs are ordinary jobs under the rules above, except that none goes while its
  margin is queued or running (the store's ``finished_jobs`` leaves them out). A probe job
  finishes before its margin does, so by age it goes in the same sweep or an earlier one.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from schemas.jobs import JobStatus
from service.datadir import discard_job_files, folder_bytes, remove_partial_files
from service.jobs.store import JobStore

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Policy:
    """``max_age`` seconds after finishing (0 = forever); ``max_bytes`` of job folders (0 = any)."""

    max_age: float = 0.0
    max_bytes: int = 0

    @property
    def active(self) -> bool:
        return self.max_age > 0 or self.max_bytes > 0


@dataclass(frozen=True)
class Victim:
    """A job (or an orphan folder, ``job_id`` its name, or a margin, ``job_id`` its id) to
    delete, and why."""

    job_id: str
    reason: str
    size: int  # bytes of its folder
    orphan: bool = False
    margin: bool = False


def select(
    store: JobStore, jobs_dir: Path, policy: Policy, now: float | None = None
) -> list[Victim]:
    """What a sweep deletes under ``policy`` now, oldest first (orphan folders first of all)."""
    now = time.time() if now is None else now
    # Folders before rows: a job's folder appears only after its row, so a folder listed here
    # whose id the store does not know is a real orphan, not a job created meanwhile.
    listed = {p.name for p in jobs_dir.iterdir() if p.is_dir()} if jobs_dir.is_dir() else set()
    known = store.job_ids()
    sizes: dict[str, int] = {}

    def size(name: str) -> int:  # walked once, and only where needed
        if name not in sizes:
            sizes[name] = folder_bytes(jobs_dir / name) if name in listed else 0
        return sizes[name]

    victims = [
        Victim(name, "orphan folder (no job row)", size(name), orphan=True)
        for name in sorted(listed - known)
    ]
    total = sum(size(name) for name in listed & known) if policy.max_bytes > 0 else 0
    for job_id, finished_at in store.finished_jobs():
        if policy.max_age > 0 and now - finished_at > policy.max_age:
            reason = f"finished {_age(now - finished_at)} ago"
        elif policy.max_bytes > 0 and total > policy.max_bytes:
            reason = f"job folders hold {total} bytes, more than {policy.max_bytes}"
        else:
            continue
        victims.append(Victim(job_id, reason, size(job_id)))
        total -= size(job_id)
    if policy.max_age > 0:
        for margin_id, finished_at in store.finished_margins():
            if now - finished_at > policy.max_age:
                reason = f"finished {_age(now - finished_at)} ago"
                victims.append(Victim(margin_id, reason, 0, margin=True))
    return victims


def sweep(
    store: JobStore,
    jobs_dir: Path,
    policy: Policy,
    dry_run: bool = False,
    on_delete: Callable[[Victim], None] = lambda victim: None,
) -> list[Victim]:
    """Delete what :func:`select` names (only report it with ``dry_run``); returns the victims
    actually deleted (or that would be)."""
    done = []
    for victim in select(store, jobs_dir, policy):
        if not dry_run and victim.margin:
            if not store.delete_finished_margin(victim.job_id):
                continue  # gone already (another sweep)
        elif not dry_run:
            if not victim.orphan and not store.delete_finished(victim.job_id):
                continue  # gone already (another sweep)
            discard_job_files(jobs_dir / victim.job_id)
        done.append(victim)
        on_delete(victim)
    return done


def tidy_at_startup(store: JobStore, jobs_dir: Path) -> int:
    """Before any worker runs: drop partial files, the files of failed and canceled jobs, and
    orphan folders (a crash mid-write or mid-sweep). Returns how many paths were removed."""
    removed = 0
    if not jobs_dir.is_dir():
        return 0
    statuses = store.job_statuses()
    for folder in sorted(p for p in jobs_dir.iterdir() if p.is_dir()):
        status = statuses.get(folder.name)
        if status is None or status in (JobStatus.failed, JobStatus.canceled):
            discard_job_files(folder)
            removed += 1
        else:
            removed += len(remove_partial_files(folder))
    return removed


class Sweeper:
    """The server's background sweep: :func:`sweep` every ``interval`` seconds."""

    def __init__(self, store: JobStore, jobs_dir: Path, policy: Policy, interval: float) -> None:
        self._store = store
        self._jobs_dir = jobs_dir
        self._policy = policy
        self._interval = interval
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="pcg-retention", daemon=True)

    def start(self) -> None:
        if self._policy.active:
            self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(10.0)

    def _run(self) -> None:
        while not self._stop.wait(self._interval):
            try:
                deleted = sweep(self._store, self._jobs_dir, self._policy)
            except Exception:  # a sweep that failed (e.g. a full disk) is retried next period
                log.exception("retention sweep failed")
                continue
            if deleted:
                freed = sum(v.size for v in deleted)
                margins = sum(1 for v in deleted if v.margin)
                log.info(
                    "retention: deleted %d job(s), %d margin(s), %d bytes",
                    len(deleted) - margins,
                    margins,
                    freed,
                )


def _age(seconds: float) -> str:
    for unit, size in (("d", 86400), ("h", 3600), ("m", 60)):
        if seconds >= size:
            return f"{seconds / size:.1f}{unit}"
    return f"{seconds:.0f}s"
