"""The soak benchmark shortened to about a minute: mixed jobs on a real server while workers
are SIGKILLed, the server is SIGKILLed and restarted, jobs are cancelled and the disk is filled
to the service's free-space floor once (benchmarks/soak.py has the full ten-minute run)."""

from __future__ import annotations

import pytest

from benchmarks.soak import Soak, SoakConfig, print_report

pytestmark = pytest.mark.timeout(400)


def test_every_accepted_job_finishes_valid_through_kills_restart_cancels_and_a_full_disk(
    capsys: pytest.CaptureFixture[str],
) -> None:
    config = SoakConfig(
        jobs=30, duration=36, kill_every=8, cancels=3, finish_timeout=300, stall_timeout=120
    )
    soak = Soak(config)
    report = soak.run()
    print_report(report, config)
    assert report.ok, capsys.readouterr().out + "\n" + soak.log()
    assert report.accepted == config.jobs
    assert report.succeeded + report.failed + report.canceled == report.accepted
    assert report.lost == report.invalid == report.orphan_processes == 0
    assert report.server_restarts == 1
    assert report.worker_kills >= 3
    assert report.cancels_asked == config.cancels
    if soak.fill_disk:
        assert report.disk_full_refusals >= 1
        assert report.disk_full_retry_after and report.healthz_degraded_seen
    assert report.succeeded >= config.jobs // 2, "most jobs must succeed despite the faults"
