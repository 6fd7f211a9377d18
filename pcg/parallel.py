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

# Fewer candidate wall triples than this per process are solved here: on the 30-triple paper
# example two forked workers saved 15-17% (about 30 ms) at p = 10 and 0-3% in the automatic
# mode (benchmarks/bench.py, section 4e); the pool pays clearly from about this size on.
PARALLEL_MIN_TRIPLES = 64


def available_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def local_workers(requested: int, n_triples: int) -> int:
    """Processes to solve ``n_triples`` candidate triples with: ``requested`` (0 = one per CPU),
    capped so that each process gets at least PARALLEL_MIN_TRIPLES. 1 where fork is missing,
    and in a process running other threads (forking those can deadlock the child)."""
    wanted = available_cpus() if requested <= 0 else requested
    if sys.platform != "linux" or "fork" not in multiprocessing.get_all_start_methods():
        return 1
    if threading.active_count() > 1:
        return 1
    return max(1, min(wanted, n_triples // PARALLEL_MIN_TRIPLES))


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
