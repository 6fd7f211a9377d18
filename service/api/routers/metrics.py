"""``GET /metrics``: the service's state in the Prometheus text format.

Everything is computed when Prometheus scrapes, from the job store (jobs by state, attempts by
outcome, planning seconds by mode), the executor (worker restarts) and the file system (free
bytes of the data dir), by one custom collector: nothing is counted in worker processes, so the
numbers are the same whichever process serves the scrape, and they survive a server restart.
Counts that come from the store drop when the retention sweep deletes old jobs (Prometheus reads
that as a counter reset). With ``PCG_API_TOKEN`` set, the scrape needs the bearer token like
every endpoint but ``/healthz``.
"""

from __future__ import annotations

import shutil
from collections.abc import Iterator
from pathlib import Path

from fastapi import APIRouter, Request, Response
from prometheus_client import CollectorRegistry, generate_latest
from prometheus_client.core import (
    CounterMetricFamily,
    GaugeMetricFamily,
    HistogramMetricFamily,
    Metric,
)
from prometheus_client.exposition import CONTENT_TYPE_LATEST
from prometheus_client.registry import Collector

from schemas.jobs import AttemptOutcome
from service.jobs.scheduler import Scheduler
from service.jobs.store import JobStore

router = APIRouter(tags=["monitoring"])

PLANNING_BUCKETS = (0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0, 120.0, 300.0, 600.0)
"""Upper bounds (seconds) of the planning-time histogram: a tenth of a second to the default
job time limit."""


class ServiceCollector(Collector):
    """Reads the service's state at each scrape (see the module docstring)."""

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
        attempts = CounterMetricFamily(
            "pcg_job_attempts",
            "Finished attempts (runs of a job on a worker) of the stored jobs, by outcome.",
            labels=["outcome"],
        )
        for outcome in AttemptOutcome:
            attempts.add_metric([outcome.value], outcomes.get(outcome.value, 0))
        yield attempts

        planning = HistogramMetricFamily(
            "pcg_planning_seconds",
            "Planning time of the succeeded attempts (without the archive), by mode: automatic "
            '(cubes_per_cell "auto") or literal (the paper\'s p).',
            labels=["mode"],
        )
        for mode, times in sorted(self._store.planning_times(PLANNING_BUCKETS).items()):
            buckets = [(_bound(b), float(n)) for b, n in times.buckets]
            planning.add_metric([mode], buckets + [("+Inf", float(times.count))], times.total)
        yield planning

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


def _bound(seconds: float) -> str:
    return repr(float(seconds))


def registry_of(request: Request) -> CollectorRegistry:
    """The app's registry, made at the first scrape (the store exists once the app started)."""
    state = request.app.state
    registry: CollectorRegistry | None = getattr(state, "metrics_registry", None)
    if registry is None:
        registry = CollectorRegistry(auto_describe=False)
        data_dir = state.settings.data_dir.resolve()
        registry.register(ServiceCollector(state.store, state.scheduler, data_dir))
        state.metrics_registry = registry
    return registry


@router.get(
    "/metrics",
    summary="Prometheus metrics",
    response_class=Response,
    responses={200: {"content": {CONTENT_TYPE_LATEST: {}}, "description": "Text format."}},
)
def metrics(request: Request) -> Response:
    return Response(generate_latest(registry_of(request)), media_type=CONTENT_TYPE_LATEST)
