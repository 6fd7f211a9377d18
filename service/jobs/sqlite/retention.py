"""What retention (:mod:`service.jobs.retention`, ``pcg gc``) reads and deletes: finished jobs
and margins, never an active one, and never the probe jobs of a margin still in progress."""

from __future__ import annotations

from schemas.jobs import JobStatus
from service.jobs.sqlite.database import Database
from service.jobs.sqlite.records import ACTIVE_SQL, FINISHED_SQL

# Retention keeps the probe jobs of margins still in progress: their coordinator reads them.
_NOT_A_LIVE_PROBE = (
    "id NOT IN (SELECT p.job_id FROM margin_probes p JOIN margins m ON m.id = p.margin_id"
    f" WHERE m.status IN ({ACTIVE_SQL}) AND p.job_id IS NOT NULL)"
)


class RetentionQueries(Database):
    """Finished rows of the jobs and margins tables, and their deletion."""

    def finished_jobs(self) -> list[tuple[str, float]]:
        """(id, finished_at) of every finished job that no active margin still reads (a
        probe's answer), oldest finish first."""
        rows = self._read(
            "SELECT id, COALESCE(finished_at, created_at) AS t FROM jobs"
            f" WHERE status IN ({FINISHED_SQL}) AND {_NOT_A_LIVE_PROBE}"
            " ORDER BY t, seq"
        )
        return [(str(i), float(str(t))) for i, t in rows]

    def job_ids(self) -> set[str]:
        return set(self.job_statuses())

    def job_statuses(self) -> dict[str, JobStatus]:
        return {str(i): JobStatus(str(s)) for i, s in self._read("SELECT id, status FROM jobs")}

    def delete_finished(self, job_id: str) -> bool:
        """Delete a finished job's row (never a queued or running one); whether it was deleted."""
        with self._tx(durable=True) as db:
            cur = db.execute(
                f"DELETE FROM jobs WHERE id = ? AND status IN ({FINISHED_SQL})"
                f" AND {_NOT_A_LIVE_PROBE}",
                (job_id,),
            )
            return cur.rowcount == 1

    def finished_margins(self) -> list[tuple[str, float]]:
        """(id, finished_at) of every finished margin, oldest first."""
        rows = self._read(
            "SELECT id, COALESCE(finished_at, created_at) AS t FROM margins"
            f" WHERE status IN ({FINISHED_SQL}) ORDER BY t, seq"
        )
        return [(str(i), float(str(t))) for i, t in rows]

    def delete_finished_margin(self, margin_id: str) -> bool:
        """Delete a finished margin's row and its probe rows (never an active margin's); its
        probe jobs are ordinary jobs, deleted by their own retention. Whether it was deleted."""
        with self._tx(durable=True) as db:
            cur = db.execute(
                f"DELETE FROM margins WHERE id = ? AND status IN ({FINISHED_SQL})",
                (margin_id,),
            )
            if cur.rowcount != 1:
                return False
            db.execute("DELETE FROM margin_probes WHERE margin_id = ?", (margin_id,))
            return True
