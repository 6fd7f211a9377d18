"""What ``/healthz`` and ``/metrics`` read from the store: jobs by state, attempts by outcome,
and the planning times of succeeded attempts."""

from __future__ import annotations

from schemas.jobs import AttemptOutcome, JobStatus
from service.jobs.sqlite.database import Database
from service.jobs.sqlite.records import PlanningTimes


class MetricsQueries(Database):
    """Counts over the jobs and attempts tables."""

    def counts(self) -> dict[str, int]:
        rows = self._read("SELECT status, COUNT(*) FROM jobs GROUP BY status")
        return {s.value: 0 for s in JobStatus} | {str(k): int(str(v)) for k, v in rows}

    def attempt_outcomes(self) -> dict[str, int]:
        """How many stored attempts ended with each outcome (``running`` for open ones)."""
        rows = self._read("SELECT outcome, COUNT(*) FROM attempts GROUP BY outcome")
        counts = {o.value: 0 for o in AttemptOutcome} | {"running": 0}
        for outcome, n in rows:
            counts["running" if outcome is None else str(outcome)] = int(str(n))
        return counts

    def planning_times(self, bounds: tuple[float, ...]) -> dict[str, PlanningTimes]:
        """Planning seconds of the succeeded attempts by mode, counted at each upper bound."""
        below = ", ".join(f"SUM(planning_seconds <= {float(b)!r})" for b in bounds)
        rows = self._read(
            f"SELECT mode, COUNT(*), SUM(planning_seconds), {below} FROM attempts"
            " WHERE outcome = 'succeeded' AND planning_seconds IS NOT NULL GROUP BY mode"
        )
        times: dict[str, PlanningTimes] = {}
        for mode, count, total, *counts in rows:
            times["unknown" if mode is None else str(mode)] = PlanningTimes(
                [(b, int(str(c))) for b, c in zip(bounds, counts, strict=True)],
                int(str(count)),
                float(str(total)),
            )
        return times
