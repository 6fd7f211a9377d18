"""Cell work units on local processes, for tunnels large enough to pay for them.

The pool is forked from the planning process after the cube program is compiled, so the workers
start in milliseconds with everything imported and compiled; where fork is unavailable (or a
single CPU is) the units run in this process. A pool lives for one plan.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor

# Below this many candidate wall triples (about 5 ms of work each) a pool costs more than it
# saves: forking and collecting results takes some 30-60 ms.
PARALLEL_MIN_TRIPLES = 64


def available_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def local_workers(requested: int, n_triples: int) -> int:
    """Processes to solve ``n_triples`` candidate triples with: ``requested`` (0 = one per CPU),
    capped so that each process gets at least PARALLEL_MIN_TRIPLES; 1 where fork is missing."""
    wanted = available_cpus() if requested <= 0 else requested
    if sys.platform != "linux" or "fork" not in multiprocessing.get_all_start_methods():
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
