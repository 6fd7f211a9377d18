"""One plan's cell work units on forked local processes, for tunnels large enough to pay for it.

``pcg.pipeline.plan`` solves everything in its own process unless it is given a mapper; this is
the command line's policy for giving it one (``plan_locally``). The pool is forked from the
planning process after the cube program is compiled, so the workers start in milliseconds with
everything imported and compiled. Where fork is unavailable, or the process runs other threads,
the units run in this process. A pool lives for one plan. The service plans each job in one
process instead: its jobs are its unit of parallelism.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import sys
import threading
from collections.abc import Callable, Sequence
from multiprocessing.context import BaseContext
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pcg.pipeline pulls in cvxpy: imported only where a plan is made
    from pcg.model import PlanInput, PlanOutput, ProgressCallback
    from pcg.pipeline import Mapper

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
    """The CPUs this process may run on."""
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


def process_context() -> BaseContext:
    """Fork where it is available (workers start at once with everything imported), else
    spawn."""
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods else "spawn")


def forked_mapper(workers: int, p: int | None = None) -> Mapper:
    """A ``mapper`` for pcg.pipeline.plan running the work units on ``workers`` processes:
    this one and ``workers - 1`` forked from it (_shared_with_forks); results come back in
    order. With ``p``, the cube program of p cubes per set is compiled first, once, for the
    workers to inherit, where the sets use it: at p = 1 (the automatic mode) they do not, and
    compiling it (importing cvxpy) took 0.9 s of a fresh ``pcg plan`` process for nothing."""

    def mapper(fn: Any, args_list: list[tuple[Any, ...]]) -> Sequence[Any]:
        from pcg.cubes import cube_program, uses_compiled_program

        if p is not None and uses_compiled_program(p):
            cube_program(p)
        if workers <= 1 or len(args_list) <= 1:
            return [fn(*args) for args in args_list]
        return _shared_with_forks(fn, args_list, min(workers, len(args_list)) - 1)

    return mapper


class ForkedCall:
    """``fn()`` computed in a process forked when this is made (see pcg.pipeline.Beside)."""

    def __init__(self, fn: Callable[[], Any]) -> None:
        context = multiprocessing.get_context("fork")
        self._receive, send = context.Pipe(duplex=False)
        self._child = context.Process(target=_send_outcome, args=(fn, send), daemon=True)
        self._child.start()
        send.close()

    def result(self) -> Any:
        try:
            return _received(self._receive)
        finally:
            self.cancel()

    def cancel(self) -> None:
        if self._child.is_alive():
            self._child.terminate()
        self._child.join()
        self._receive.close()


class InlineCall:
    """``fn()`` computed when its result is asked for, where forking is not safe."""

    def __init__(self, fn: Callable[[], Any]) -> None:
        self._fn = fn

    def result(self) -> Any:
        return self._fn()

    def cancel(self) -> None:
        pass


def forked_beside(fn: Callable[[], Any]) -> ForkedCall | InlineCall:
    """pcg.pipeline.plan's ``beside``: a forked process, or this one while it runs other
    threads (forking those can deadlock the child) or when no process can be forked."""
    if threading.active_count() == 1:
        try:
            return ForkedCall(fn)
        except OSError:  # out of processes or memory: the plan goes on without
            pass
    return InlineCall(fn)


def _send_outcome(fn: Callable[[], Any], pipe: Any) -> None:
    """In a fork: send ("done", fn()) or ("failed", its exception) to the parent."""
    try:
        pipe.send(("done", fn()))
    except BaseException as exc:  # re-raised in the parent
        pipe.send(("failed", exc))
    finally:
        pipe.close()


def _received(pipe: Any) -> Any:
    """What a fork sent with _send_outcome: its value, or its exception raised here."""
    try:
        kind, value = pipe.recv()
    except EOFError:
        raise RuntimeError("a forked worker ended without its results") from None
    if kind == "failed":
        raise value
    return value


def _shared_with_forks(fn: Any, args_list: list[tuple[Any, ...]], forks: int) -> list[Any]:
    """fn over args_list, in order, by this process and ``forks`` processes forked from it,
    each taking the next unit from one shared counter until none is left. This process works
    rather than waits, with its caches warm: on winding60 the cells took 0.36 s on a pool of
    two forked workers and 0.28 s this way. A fork sends its results once it has no unit left
    (sending each as it came could block it on a full pipe while this process is busy)."""
    context = multiprocessing.get_context("fork")
    counter = context.Value("q", 0)
    n = len(args_list)

    def take() -> int:
        with counter.get_lock():
            unit = counter.value
            counter.value = unit + 1
        return int(unit)

    def work() -> dict[int, Any]:
        done: dict[int, Any] = {}
        while (unit := take()) < n:
            done[unit] = fn(*args_list[unit])
        return done

    children: list[ForkedCall] = []
    try:
        for _ in range(forks):
            try:
                children.append(ForkedCall(work))
            except OSError:  # out of processes or memory: the others do the rest
                break
        results = work()
        for child in children:
            results.update(child.result())
    finally:
        for child in children:
            child.cancel()
    return [results[unit] for unit in range(n)]


def local_fanout(problem: PlanInput) -> tuple[PlanInput, Mapper | None]:
    """Where ``problem``'s cells are solved: the problem with ``options.workers`` set to the
    processes to use and a mapper forking them, or the problem unchanged and None (this
    process). ``problem.options.workers`` is the request: 0 = one per CPU, 1 = this process.

    Sized by local_workers from the candidate wall triples; a problem whose tunnel is invalid
    stays here, for pcg.pipeline.plan to report what is wrong."""
    from pcg.cells import candidate_triples
    from pcg.errors import PCGError
    from pcg.tunnel import build_tunnel

    requested = problem.options.workers
    if requested == 1:
        return problem, None
    try:
        n_triples = len(candidate_triples(build_tunnel(problem.walls), problem.robot_radius))
        # The automatic mode solves each set's largest cube (p = 1) to size its grid.
        p = 1 if problem.cubes_per_cell == "auto" else int(problem.cubes_per_cell)
    except (PCGError, TypeError, ValueError):
        return problem, None
    workers = local_workers(requested, n_triples, p)
    if workers <= 1:
        return problem, None
    options = dataclasses.replace(problem.options, workers=workers)
    return dataclasses.replace(problem, options=options), forked_mapper(workers, p)


def plan_locally(problem: PlanInput, progress: ProgressCallback | None = None) -> PlanOutput:
    """``pcg.pipeline.plan`` with the cells on forked local processes when the tunnel is large
    enough (local_fanout); the plan is the same either way."""
    from pcg.pipeline import plan

    problem, mapper = local_fanout(problem)
    # Where the cells fork, the outer cover does too (beside the widening of the gait).
    return plan(problem, progress, mapper, forked_beside if mapper is not None else None)
