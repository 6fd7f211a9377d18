"""Cell work units on local processes, for tunnels large enough to pay for them.

The pool is forked from the planning process after the cube program is compiled, so the workers
start in milliseconds with everything imported and compiled. Where fork is unavailable, or the
process runs other threads, the units run in this process. A pool lives for one plan.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import threading
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor

# Forking pays when it saves a perceptible tenth of a second or more: two workers save about
# 40% of the work-unit time minus some 25 ms of pool start-up, so the estimated serial work has
# to reach PARALLEL_MIN_WORK. The estimate per candidate wall triple, 2 ms + 0.4 ms per cube,
# is fitted to benchmarks/bench.py on this machine (paper example: 2.5 ms at p = 1, 3.9 ms at
# p = 5, 5.9 ms at p = 10). On the paper example at p = 10 (0.18 s of work) two forked workers
# saved about 50 ms, so it stays in one process; winding60 (3 s) forks.
PARALLEL_MIN_WORK = 0.3  # seconds
WORK_PER_TRIPLE = 2.0e-3  # seconds
WORK_PER_TRIPLE_AND_CUBE = 0.4e-3  # seconds


def estimated_work(n_triples: int, p: int) -> float:
    """Seconds the cell work units of ``n_triples`` candidate triples take in one process, for
    p cubes per set."""
    return n_triples * (WORK_PER_TRIPLE + WORK_PER_TRIPLE_AND_CUBE * p)


def available_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def local_workers(requested: int, n_triples: int, p: int) -> int:
    """Processes to solve ``n_triples`` candidate triples with p cubes per set: ``requested``
    (0 = one per CPU), capped so that each gets at least half of PARALLEL_MIN_WORK; 1 below
    PARALLEL_MIN_WORK, where fork is missing, and in a process running other threads (forking
    those can deadlock the child)."""
    wanted = available_cpus() if requested <= 0 else requested
    if sys.platform != "linux" or "fork" not in multiprocessing.get_all_start_methods():
        return 1
    if threading.active_count() > 1:
        return 1
    work = estimated_work(n_triples, p)
    if work < PARALLEL_MIN_WORK:
        return 1
    return max(1, min(wanted, int(work / (PARALLEL_MIN_WORK / 2))))


def process_context():
    """Fork where it is available (workers start at once with everything imported), else
    spawn."""
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods else "spawn")


def forked_mapper(workers: int) -> Callable[[Callable, list[tuple]], list]:
    """A ``mapper`` for pcg.pipeline.plan running the work units on ``workers`` forked
    processes; results come back in order."""

    def mapper(fn: Callable, args_list: list[tuple]) -> list:
        context = multiprocessing.get_context("fork")
        with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
            return list(pool.map(fn, *zip(*args_list, strict=True)))

    return mapper
