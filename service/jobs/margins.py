"""The margin coordinator: one thread that advances every active design margin.

A margin's probes are ordinary plan jobs of the job queue, so the scheduler runs them on the
local pool or the Dask cluster like any other job (same limits, archive and cancel). Every
``interval`` seconds, or when notified, the coordinator looks at each queued or running margin:
it creates the jobs of probes that have none yet, and once every probe of the margin has
finished it asks :func:`pcg.margin.next_values` for the next round (up to ``parallel`` values)
or, when there is none, builds the report and marks the margin succeeded.

All state is in the store (the margins and margin_probes tables): a probe's row is written
before its job, and the job is created with an idempotency key naming the margin and the value,
so a server killed at any moment resumes every margin where it stopped, with the same probes.
"""

from __future__ import annotations

import hashlib
import json
import logging
import sqlite3
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

from pydantic import ValidationError

from pcg.errors import InfeasiblePosture, InvalidRequest
from pcg.margin import next_values
from pcg.validate import validate
from schemas.convert import RequestLimits, request_to_input
from schemas.jobs import JobStatus
from schemas.margin import (
    MONOTONE,
    MarginRequest,
    Probe,
    ProbeStatus,
    build_report,
    probe_from_result,
    probe_refused,
    probe_request,
    probe_undecided,
)
from schemas.request import PlanRequest
from service.datadir import PLAN_FILE
from service.jobs.store import JobRecord, JobStore, MarginRecord, ProbeRecord, QueueFull

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ProbeAnswer:
    """A probe's certified answer once decided (None while its job is queued or running), and
    the reason when it is not the plan's own (a refused request, a failed or canceled job)."""

    answer: ProbeStatus | None
    reason: str | None
    job: JobRecord | None


def probe_answer(store: JobStore, probe: ProbeRecord) -> ProbeAnswer:
    """What ``probe`` answered so far (the one place that maps job states to answers)."""
    if probe.refused is not None:
        return ProbeAnswer("no_path", probe.refused, None)
    if probe.job_id is None:
        return ProbeAnswer(None, None, None)
    job = store.get(probe.job_id)
    if job is None:
        return ProbeAnswer("undecided", "the probe's plan job no longer exists", None)
    if job.status == JobStatus.succeeded:
        return ProbeAnswer(cast(ProbeStatus, job.result_status), None, job)
    if job.status == JobStatus.failed:
        return ProbeAnswer("undecided", f"the probe's plan job failed: {job.error}", job)
    if job.status == JobStatus.canceled:
        return ProbeAnswer("undecided", "the probe's plan job was canceled", job)
    return ProbeAnswer(None, None, job)


class MarginCoordinator:
    """Advances the store's active margins from a background thread; see the module docstring.

    ``notify_jobs`` is called after new probe jobs were queued (the scheduler's ``notify``).
    """

    def __init__(
        self,
        store: JobStore,
        jobs_dir: Path,
        limits: RequestLimits,
        max_queue: int,
        notify_jobs: Callable[[], None],
        interval: float = 0.2,
    ) -> None:
        self._store = store
        self._jobs_dir = jobs_dir
        self._limits = limits
        self._max_queue = max_queue
        self._notify_jobs = notify_jobs
        self._interval = interval
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="pcg-margins", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def notify(self) -> None:
        """A margin was created or canceled: look now, not at the next tick."""
        self._wake.set()

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        self._thread.join(10.0)

    def _run(self) -> None:
        while not self._stop.is_set():
            self._wake.wait(self._interval)
            self._wake.clear()
            try:
                self.advance_all()
            except Exception:  # keep coordinating; a bug here must not stop the service
                log.exception("margin coordinator tick failed")

    def advance_all(self) -> None:
        for margin in self._store.active_margins():
            if self._stop.is_set():
                return
            try:
                self._advance(margin)
            except sqlite3.Error:
                log.exception("margin %s: store error; retrying at the next tick", margin.id)
            except Exception as exc:
                log.exception("margin %s failed", margin.id)
                error = f"internal error: {type(exc).__name__}: {exc}"
                if self._store.finish_margin(margin.id, JobStatus.failed, None, error):
                    self._notify_jobs()  # its probe jobs were canceled: free their workers

    # --- one margin -----------------------------------------------------------------------

    def _advance(self, margin: MarginRecord) -> None:
        spec = MarginRequest.model_validate_json(margin.request)
        base = spec.request.model_dump(mode="json", exclude_unset=True)
        probes = self._store.margin_probes(margin.id)
        if not probes and not self._next_round(margin, spec, probes):
            return
        probes = self._store.margin_probes(margin.id)
        for probe in probes:
            if probe.job_id is None and probe.refused is None:
                self._submit(margin, spec, base, probe)
        probes = self._store.margin_probes(margin.id)
        answers = [probe_answer(self._store, p) for p in probes]
        if margin.status == JobStatus.queued and any(
            a.job is not None and a.job.status != JobStatus.queued for a in answers
        ):
            self._store.start_margin(margin.id)
        if any(a.answer is None for a in answers):
            return
        if self._next_round(margin, spec, probes):
            self.notify()  # submit the new round's jobs right away
            return
        reported = [self._report_probe(p, a) for p, a in zip(probes, answers, strict=True)]
        report = build_report(spec, reported)
        if self._store.finish_margin(
            margin.id, JobStatus.succeeded, report.model_dump_json(), None
        ):
            log.info("margin %s succeeded: %s", margin.id, report.message)

    def _next_round(
        self, margin: MarginRecord, spec: MarginRequest, probes: list[ProbeRecord]
    ) -> bool:
        """Record the next round's values; False when there are none (the margin is done)."""
        done = {p.value: probe_answer(self._store, p).answer for p in probes}
        values = next_values(
            margin.low,
            margin.high,
            margin.precision,
            cast(dict[float, str], done),
            parallel=margin.parallel,
            levels=margin.levels,
            monotone=MONOTONE[spec.vary],
        )
        if not values:
            return False
        round_ = max((p.round for p in probes), default=-1) + 1
        self._store.add_margin_probes(margin.id, round_, values)
        return True

    def _submit(
        self, margin: MarginRecord, spec: MarginRequest, base: dict[str, Any], probe: ProbeRecord
    ) -> None:
        """Create the probe's plan job, or record why its request is refused at this value."""
        document = probe_request(base, spec.vary, probe.value)
        try:
            validate(request_to_input(PlanRequest.model_validate(document), self._limits))
        except InfeasiblePosture as exc:
            # The start or target is infeasible at this value: no gait exists (as pcg margin).
            self._store.refuse_probe(margin.id, probe.value, f"{exc.field}: {exc.reason}")
            return
        except (ValidationError, InvalidRequest):
            pass  # invalid at this value in another way: its job fails, the value is undecided
        canonical = json.dumps(document, sort_keys=True)
        digest = hashlib.sha256(canonical.encode()).hexdigest()
        # The key makes the creation idempotent: a server killed between creating the job and
        # recording it finds the same job again at its next start.
        key = f"margin:{margin.id}:{probe.value!r}"
        try:
            job, _ = self._store.create(json.dumps(document), digest, key, self._max_queue)
        except QueueFull:
            return  # tried again at the next tick
        self._store.attach_probe_job(margin.id, probe.value, job.id)
        now = self._store.get_margin(margin.id)
        if now is not None and now.status.finished:
            self._store.cancel(job.id)  # the margin was canceled meanwhile
        self._notify_jobs()

    def _report_probe(self, probe: ProbeRecord, answer: ProbeAnswer) -> Probe:
        job = answer.job
        seconds = 0.0
        if job is not None and job.started_at is not None and job.finished_at is not None:
            seconds = max(0.0, job.finished_at - job.started_at)
        if probe.refused is not None:
            return probe_refused(probe.value, probe.refused, 0.0)
        if job is not None and job.status == JobStatus.succeeded:
            path = self._jobs_dir / job.id / PLAN_FILE
            result = json.loads(path.read_text(encoding="utf-8"))
            return probe_from_result(probe.value, result, seconds, job.id)
        return probe_undecided(probe.value, answer.reason, seconds, probe.job_id)
