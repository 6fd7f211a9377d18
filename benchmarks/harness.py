"""Measuring: timed calls, warm plans, medians over repeats, peak memory, and every case in its
own subprocess (``bench.py --worker SPEC``).

Heavy modules (numpy, pcg, cvxpy, ...) are imported inside the functions that use them, so a
case process loads only what its case needs and its ``ru_maxrss`` is the case's own.
"""

from __future__ import annotations

import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
ENTRY = Path(__file__).resolve().parent / "bench.py"
STAGES = ("cells", "cubes", "graph", "search", "widen", "total")
COUNTS = ("cells", "convex_sets", "cubes", "subcubes", "graph_nodes", "graph_edges")
RESULT_TAG = "BENCH-RESULT:"

Worker = Callable[[dict], dict]


def timed(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> tuple[float, Any]:
    """(seconds, result) of one call of ``fn``."""
    t0 = time.perf_counter()
    result = fn(*args, **kwargs)
    return time.perf_counter() - t0, result


def median_seconds(fn: Callable[[], Any], repeats: int) -> tuple[float, list[Any]]:
    """The median seconds of ``repeats`` calls of ``fn`` and the results of all of them."""
    runs = [timed(fn) for _ in range(repeats)]
    return statistics.median(t for t, _ in runs), [r for _, r in runs]


@contextmanager
def replaced(module: Any, name: str, value: Any) -> Iterator[Any]:
    """``module.name`` set to ``value`` inside the block (the original is yielded, and put back
    whatever happens)."""
    original = getattr(module, name)
    setattr(module, name, value)
    try:
        yield original
    finally:
        setattr(module, name, original)


def warm(mode) -> None:
    """Import everything and compile the cube program a mode uses (untimed), on the small
    straight example, so the timed runs measure a warm process."""
    from benchmarks.cases import load_input
    from pcg.pipeline import plan

    plan(load_input("straight", mode))


def run_plan(inp, mapper=None) -> dict:
    """One timed ``plan()``: status, exchanges, counts, stage seconds, wall clock, workers.
    Without a ``mapper`` the cells go where the CLI puts them (service.local_fanout: forked
    processes for large tunnels unless ``inp.options.workers`` is 1)."""
    from pcg.pipeline import plan
    from service.local_fanout import plan_locally

    if mapper is None:
        wall, out = timed(plan_locally, inp)
    else:
        wall, out = timed(plan, inp, mapper=mapper)
    s = out.stats
    return {
        "status": out.status,
        "exchanges": out.exchanges,
        "counts": {k: int(getattr(s, k)) for k in COUNTS},
        "seconds": {k: float(v) for k, v in s.seconds.items()},
        "wall": wall,
        "workers": int(s.detail.get("workers", 1)),
        "work_unit_seconds": float(s.detail.get("work_unit_seconds", 0.0)),
    }


def median_run(runs: list[dict]) -> dict:
    """Median seconds per stage over repeats; counts/status of the first run (with a flag
    when repeats disagree)."""
    seconds = {}
    for k in STAGES:
        vals = [r["seconds"][k] for r in runs if k in r["seconds"]]
        seconds[k] = statistics.median(vals) if vals else None
    first = runs[0]
    stable = all(
        r["counts"] == first["counts"] and r["exchanges"] == first["exchanges"] for r in runs
    )
    return {
        "status": first["status"],
        "exchanges": first["exchanges"],
        "counts": first["counts"],
        "seconds": seconds,
        "wall": statistics.median(r["wall"] for r in runs),
        "repeats": len(runs),
        "stable": stable,
        "workers": max(r.get("workers", 1) for r in runs),
    }


def maxrss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def children_maxrss_mb() -> float:
    """The largest peak of any (forked cell worker) child process so far."""
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0


def worker_main(spec_text: str, workers: Mapping[str, Worker]) -> int:
    """The case process: run ``workers[spec["kind"]](spec)`` and print its result as one tagged
    JSON line (``ok`` False with the error on any exception)."""
    spec = json.loads(spec_text)
    try:
        result = {"ok": True, **workers[spec["kind"]](spec)}
    except Exception as exc:  # report, never crash the run
        result = {
            "ok": False,
            "error": f"{type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc(),
        }
    sys.stdout.write(RESULT_TAG + json.dumps(result, default=str) + "\n")
    return 0


def spawn(spec: dict, timeout: float) -> dict:
    """Run one worker in its own process; always return a dict (ok False on any failure).
    While it runs, the proportional set size of its process tree (it and any forked cell
    workers) is sampled every 50 ms: ``tree_pss_mb`` is the largest sum seen."""
    cmd = [sys.executable, str(ENTRY), "--worker", json.dumps(spec)]
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    t0 = time.perf_counter()
    peak_kb = 0
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=out, stderr=err, text=True)
        while proc.poll() is None:
            if time.perf_counter() - t0 > timeout:
                proc.kill()
                proc.wait()
                return {"ok": False, "error": f"timed out after {timeout:.0f} s"}
            peak_kb = max(peak_kb, _tree_pss_kb(proc.pid))
            time.sleep(0.05)
        out.seek(0)
        err.seek(0)
        stdout, stderr = out.read(), err.read()
    for line in reversed(stdout.splitlines()):
        if line.startswith(RESULT_TAG):
            result = json.loads(line[len(RESULT_TAG) :])
            result["process_s"] = time.perf_counter() - t0
            result["tree_pss_mb"] = peak_kb / 1024.0
            return result
    tail = (stderr or stdout).strip().splitlines()[-3:]
    return {"ok": False, "error": f"exit {proc.returncode}: {' | '.join(tail)}"}


def _tree_pss_kb(pid: int) -> int:
    """Pss of a process and its descendants, in KiB (0 for processes already gone)."""
    total = 0
    try:
        for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
            if line.startswith("Pss:"):
                total += int(line.split()[1])
                break
        children = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    except OSError:
        return total
    return total + sum(_tree_pss_kb(int(child)) for child in children)
