"""``GET /metrics``: the service's state in the Prometheus text format.

Two kinds of figures:

- Counters since this server process started (prometheus_client ``Counter`` and ``Histogram``):
  attempts by outcome and the planning time of succeeded attempts by mode, counted as the
  store commits each attempt's end (:meth:`service.jobs.store.JobStore.on_attempt_end`, in
  the server process, whoever ended it: the scheduler, a cancel, a restart's recovery), and
  worker restarts (the executor's count). They only go up while the server runs; deleting
  jobs (retention, ``pcg gc``) does not lower them, and a restart starts them at 0, which
  Prometheus' ``rate()`` and ``increase()`` read as the reset it is.
- Gauges read at each scrape from the job store (stored jobs by state, the queue, stored
  attempts by outcome), the executor (workers) and the file system (free bytes): totals of
  what is stored, which go down when jobs are deleted.

Plus ``pcg_build_info`` (the version). With ``PCG_API_TOKEN`` set, the scrape needs the bearer
token like every endpoint but ``/healthz``. The body is the classic text format, served as
``text/plain; version=0.0.4`` (prometheus_client's default content type now says 1.0.0, a
format that only differs for names outside the classic character set, which these are not).
"""

from __future__ import annotations

import platform
import shutil
from collections.abc import Iterator
from pathlib import Path

from fastapi import APIRouter, Request, Response
from prometheus_client import CollectorRegistry, Counter, Histogram, Info, generate_latest
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily, Metric
from prometheus_client.exposition import CONTENT_TYPE_PLAIN_0_0_4
from prometheus_client.registry import Collector

import pcg
from schemas.jobs import AttemptOutcome
from service.jobs.scheduler import Scheduler
from service.jobs.store import AttemptEnded, JobStore

router = APIRouter(tags=["monitoring"])

CONTENT_TYPE = CONTENT_TYPE_PLAIN_0_0_4
PLANNING_BUCKETS = (0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0, 120.0, 300.0, 600.0)
"""Upper bounds (seconds) of the planning-time histogram: a tenth of a second to the default
job time limit."""


class ServiceMetrics:
    """The app's registry: the counters, fed by the store from the moment the app starts (make
    it before the scheduler runs), and the gauges of :class:`StoreGauges`."""

    def __init__(self, store: JobStore, scheduler: Scheduler, data_dir: Path) -> None:
        self.registry = CollectorRegistry(auto_describe=False)
        self.attempts = Counter(
            "pcg_job_attempts",
            "Attempts (runs of a job on a worker) that ended since the server started, by outcome.",
            ["outcome"],
            registry=self.registry,
        )
        for outcome in AttemptOutcome:
            self.attempts.labels(outcome.value)  # every outcome is a series from 0
        self.planning = Histogram(
            "pcg_planning_seconds",
            "Planning time (without the archive) of the attempts that succeeded since the "
            'server started, by mode: automatic (cubes_per_cell "auto") or literal (the '
            "paper's p).",
            ["mode"],
            buckets=PLANNING_BUCKETS,
            registry=self.registry,
        )
        build = Info("pcg_build", "The running service's version.", registry=self.registry)
        build.info({"version": pcg.__version__, "python": platform.python_version()})
        self.registry.register(StoreGauges(store, scheduler, data_dir))
        store.on_attempt_end(self.attempt_ended)

    def attempt_ended(self, event: AttemptEnded) -> None:
        self.attempts.labels(event.outcome.value).inc(event.count)
        if event.outcome == AttemptOutcome.succeeded and event.planning_seconds is not None:
            self.planning.labels(event.mode or "literal").observe(event.planning_seconds)


class StoreGauges(Collector):
    """Reads the stored totals, the workers and the disk at each scrape; and the executor's
    worker restarts (a count it keeps since the server started)."""

    def __init__(self, store: JobStore, scheduler: Scheduler, data_dir: Path) -> None:
        self._store = store
        self._scheduler = scheduler
        self._data_dir = data_dir

    def collect(self) -> Iterator[Metric]:
        counts = self._store.counts()
        jobs = GaugeMetricFamily("pcg_jobs", "Stored jobs by state.", labels=["state"])
        for state, n in sorted(counts.items()):
            jobs.add_metric([state], n)
        yield jobs
        yield GaugeMetricFamily(
            "pcg_queue_depth", "Jobs waiting for a worker.", value=counts.get("queued", 0)
        )
        outcomes = self._store.attempt_outcomes()
        stored = GaugeMetricFamily(
            "pcg_stored_attempts",
            "Attempts of the stored jobs by outcome (running: not ended yet); deleting jobs "
            "lowers it.",
            labels=["outcome"],
        )
        for outcome in ["running", *(o.value for o in AttemptOutcome)]:
            stored.add_metric([outcome], outcomes.get(outcome, 0))
        yield stored

        executor = self._scheduler.executor
        yield CounterMetricFamily(
            "pcg_worker_restarts",
            "Workers replaced since the server started (died, or stopped to end a job).",
            value=executor.restarts(),
        )
        workers = executor.workers()
        alive = GaugeMetricFamily("pcg_workers", "Workers by state.", labels=["state"])
        alive.add_metric(["alive"], sum(1 for w in workers if w.alive))
        alive.add_metric(["busy"], sum(1 for w in workers if w.job_id))
        yield alive
        yield GaugeMetricFamily(
            "pcg_data_dir_free_bytes",
            "Free bytes of the file system that holds the data dir.",
            value=shutil.disk_usage(self._data_dir).free,
        )


@router.get(
    "/metrics",
    summary="Prometheus metrics",
    response_class=Response,
    responses={200: {"content": {CONTENT_TYPE: {}}, "description": "Text format 0.0.4."}},
)
def metrics(request: Request) -> Response:
    service: ServiceMetrics = request.app.state.metrics
    return Response(generate_latest(service.registry), media_type=CONTENT_TYPE)
