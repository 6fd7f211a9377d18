"""The command line's fork policy (service.local_fanout): large tunnels fork their cells, small
ones stay in one process, and the plan is the same either way."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from tunnels import STRAIGHT, example, with_mode

from pcg.pipeline import plan
from schemas.convert import request_to_input
from schemas.request import PlanRequest
from service.local_fanout import (
    PARALLEL_MIN_WORK,
    ForkedCall,
    estimated_work,
    forked_beside,
    forked_mapper,
    local_fanout,
    local_workers,
    plan_locally,
)


def _input(document: dict, workers: int):
    return request_to_input(PlanRequest.model_validate(document), workers=workers)


def _stays_here(problem) -> bool:
    fanned, mapper = local_fanout(problem)
    return fanned is problem and mapper is None


def test_forked_workers_give_the_same_cubes_and_plan_as_one_process():
    winding = with_mode(example("winding60"), 5)
    serial = plan(_input(winding, 1))
    forked = plan_locally(_input(winding, 2))
    assert serial.stats.detail["workers"] == 1 and forked.stats.detail["workers"] == 2
    assert forked.stats.detail["work_units"] == 8
    np.testing.assert_array_equal(serial.cubes.lower, forked.cubes.lower)
    np.testing.assert_array_equal(serial.cubes.upper, forked.cubes.upper)
    assert serial.status == forked.status and serial.exchanges == forked.exchanges


PARENT = os.getpid()


def _slow_pid(unit: int) -> tuple[int, int]:
    time.sleep(0.02)
    return unit, os.getpid()


def _fails_in_a_fork(unit: int) -> int:
    time.sleep(0.02)
    if os.getpid() != PARENT:
        raise ValueError(f"unit {unit} failed in a fork")
    return unit


def _dies_in_a_fork(unit: int) -> int:
    time.sleep(0.02)
    if os.getpid() != PARENT:
        os._exit(3)
    return unit


def test_the_units_are_shared_by_this_process_and_its_forks_and_come_back_in_order():
    done = forked_mapper(3)(_slow_pid, [(unit,) for unit in range(30)])
    assert [unit for unit, _ in done] == list(range(30))
    pids = {pid for _, pid in done}
    assert PARENT in pids and len(pids) == 3


def test_a_fork_that_fails_or_dies_fails_the_map():
    with pytest.raises(ValueError, match="failed in a fork"):
        forked_mapper(2)(_fails_in_a_fork, [(unit,) for unit in range(10)])
    with pytest.raises(RuntimeError, match="ended without its results"):
        forked_mapper(2)(_dies_in_a_fork, [(unit,) for unit in range(10)])


def test_small_tunnels_are_solved_in_this_process():
    problem = _input(with_mode(STRAIGHT, 5), 2)
    assert _stays_here(problem)
    assert plan_locally(problem).stats.detail["workers"] == 1
    below = int(PARALLEL_MIN_WORK / estimated_work(1, 10)) - 1
    assert local_workers(0, below, 10) == 1
    assert local_workers(3, 10 * below, 10) == 3
    # More cubes per set make the same tunnel worth forking for.
    assert local_workers(2, below, 64) == 2


def test_one_worker_and_invalid_tunnels_stay_here():
    winding = with_mode(example("winding60"), 5)
    problem = _input(winding, 1)
    assert _stays_here(problem)
    flat = {**winding, "tunnel": {"walls": [{"start": [0, 0], "end": [0, 0]}] * 2}}
    invalid = _input(flat, 2)
    assert _stays_here(invalid)


def test_the_automatic_modes_forked_cells_neither_import_nor_compile_cvxpy():
    """At p = 1 (the automatic mode) the sets go to Clarabel directly, so the mapper does not
    compile cube_program(1) for the workers (it imported cvxpy: 0.9 s of a fresh process).
    A fresh interpreter, since this one may have imported cvxpy already."""
    script = (
        "import sys\n"
        "from service.local_fanout import forked_mapper\n"
        "assert forked_mapper(2, 1)(abs, [(-1,), (-2,), (-3,)]) == [1, 2, 3]\n"
        "print('cvxpy' in sys.modules)\n"
    )
    root = Path(__file__).resolve().parents[2]
    done = subprocess.run(
        [sys.executable, "-c", script], cwd=root, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "False"


def _cover_levels(out) -> list[dict]:
    return [
        {k: v for k, v in level.items() if k != "seconds"}
        for level in out.stats.detail["cover_levels"]
    ]


def test_the_cover_started_beside_the_widening_is_the_one_planning_alone_gives():
    """plan_locally starts winding60's outer cover in a fork once its final level has a gait,
    and widens meanwhile: the gait, the certificate and every cover level are those of one
    process."""
    winding = example("winding60")
    alone = plan(_input(winding, 1))
    beside = plan_locally(_input(winding, 2))
    assert alone.stats.detail["cover_ahead"] is False
    assert beside.stats.detail["cover_ahead"] is True
    assert beside.certificate == alone.certificate and beside.certificate is not None
    assert _cover_levels(beside) == _cover_levels(alone)
    assert [s.segments.tolist() for s in beside.steps] == [s.segments.tolist() for s in alone.steps]


def test_a_cover_started_for_other_arguments_is_abandoned():
    """Phase A's gait starts a cover; phase B then enumerates a level of its own, which
    changes the cover's box budget: the cover started is not the plan's and is not used."""
    document = {**STRAIGHT, "min_segment_fraction": 0.5, "certify": "bound"}
    started = []

    def counting(fn):
        started.append(fn.keywords["exchanges"])
        return forked_beside(fn)

    alone = plan(_input(document, 1))
    beside = plan(_input(document, 1), beside=counting)
    assert started and beside.stats.detail["cover_ahead"] is False
    assert beside.certificate == alone.certificate and beside.certificate is not None
    assert _cover_levels(beside) == _cover_levels(alone)


def _raises() -> None:
    raise ValueError("failed beside")


def test_a_forked_call_returns_its_value_raises_its_error_and_can_be_abandoned():
    assert ForkedCall(os.getpid).result() != PARENT
    with pytest.raises(ValueError, match="failed beside"):
        ForkedCall(_raises).result()
    sleeping = ForkedCall(lambda: time.sleep(60))
    t0 = time.perf_counter()
    sleeping.cancel()
    assert time.perf_counter() - t0 < 10


def test_without_a_process_to_fork_the_work_is_done_here(monkeypatch):
    """Forking fails (no processes or memory left, injected here as os.fork's OSError): the
    units and the call beside run in this process, and the answers are the same."""

    def no_fork():
        raise OSError(11, "Resource temporarily unavailable")

    monkeypatch.setattr(os, "fork", no_fork)
    done = forked_mapper(3)(_slow_pid, [(unit,) for unit in range(6)])
    assert done == [(unit, PARENT) for unit in range(6)]
    assert forked_beside(os.getpid).result() == PARENT
