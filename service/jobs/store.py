"""The job store: one SQLite database (WAL) under the data directory, ``<data_dir>/jobs.sqlite3``.

The database is the queue: a job is committed as ``queued`` before ``POST /v1/jobs`` answers, the
scheduler claims the oldest queued job, and on start-up every ``running`` job (whose server died)
goes back to ``queued``. Every update made on behalf of a worker names the attempt it belongs to,
so a late message from a stopped attempt cannot overwrite a newer state.

One writer connection guarded by a lock serves every thread (each statement a short
transaction), beside one reader connection that never waits for a commit.

:class:`JobStore` is composed of one part per concern, all over the same connections
(:mod:`service.jobs.sqlite`): the database with its tables, migrations and transactions
(``database``), the jobs as requests and as the scheduler moves them (``jobs``), their attempts
(``attempts``), design margins and their probes (``margins``), what retention reads and deletes
(``retention``) and what the health and metrics endpoints count (``metrics``).
"""

from __future__ import annotations

from service.jobs.sqlite.attempts import AttemptQueries
from service.jobs.sqlite.jobs import JobQueries
from service.jobs.sqlite.margins import MarginQueries
from service.jobs.sqlite.metrics import MetricsQueries
from service.jobs.sqlite.records import (
    AttemptEnded,
    AttemptRecord,
    DataDirInUse,
    IdempotencyConflict,
    JobRecord,
    MarginRecord,
    PlanningTimes,
    ProbeRecord,
    QueueFull,
)
from service.jobs.sqlite.retention import RetentionQueries

__all__ = [
    "AttemptEnded",
    "AttemptRecord",
    "DataDirInUse",
    "IdempotencyConflict",
    "JobRecord",
    "JobStore",
    "MarginRecord",
    "PlanningTimes",
    "ProbeRecord",
    "QueueFull",
]


class JobStore(JobQueries, AttemptQueries, MarginQueries, RetentionQueries, MetricsQueries):
    """Thread-safe access to the job store of one data directory (see the module's docstring);
    ``JobStore(path, exclusive=True)`` holds the data directory's lock until :meth:`close`."""
