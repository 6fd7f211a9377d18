"""How one 60-wall plan scales over the workers of a Dask cluster (the service's job task).

Runs :func:`service.executors.dask_job.run_job` - exactly what ``pcg serve --executor
tcp://...`` submits: the cells of the tunnel fan out as tasks over every worker, the search runs
in the job task, the MCAP archive is written to memory - for pcg/examples/winding60.json with
``cubes_per_cell`` 10 and "auto", on a local cluster of 1 and then 2 single-threaded worker
processes. Run from the repository root:

    .venv/bin/python benchmarks/dask_fanout.py [--repeat N] [--workers 1,2]

Each cluster is warmed first (every worker compiles the cube programs on the straight example),
so the figures are for warm workers. With one worker the job solves its cells itself (no fan-out).
The table says where the cell tasks ran (count and busy seconds per worker), and a calibration
line says how fast two CPU-bound processes run side by side on this machine compared with one
alone: the speed-up of the cells stage cannot beat that.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))

from distributed import Client, LocalCluster, get_task_stream  # noqa: E402

from benchmarks.cases import example_request  # noqa: E402
from schemas.convert import RequestLimits  # noqa: E402
from service.executors.dask_job import JobOutcome, JobPlanned, run_job  # noqa: E402
from service.executors.worker import WorkerConfig  # noqa: E402

MODES: tuple[int | str, ...] = (10, "auto")


def request(name: str, cubes_per_cell: int | str) -> str:
    return json.dumps(example_request(name, cubes_per_cell))


def run(client: Client, job: str, text: str, workers: list[str] | None = None) -> dict[str, Any]:
    config = WorkerConfig(limits=RequestLimits())
    started = time.perf_counter()
    with get_task_stream(client=client) as stream:
        future = client.submit(run_job, job, 1, text, config, pure=False, workers=workers)
        out: JobOutcome = future.result(timeout=900)
    wall = time.perf_counter() - started
    if not isinstance(out, JobPlanned):
        raise RuntimeError(f"{job}: {out}")
    stats = out.result["stats"]
    seconds = stats["seconds"]
    busy: dict[str, list[float]] = {}
    for task in stream.data:
        if str(task["key"]).startswith("solve_cells"):
            spans = [s for s in task["startstops"] if s["action"] == "compute"]
            busy.setdefault(task["worker"], []).append(sum(s["stop"] - s["start"] for s in spans))
    return {
        "wall": wall,
        "chunks": " + ".join(f"{len(b)} ({sum(b):.1f} s)" for _, b in sorted(busy.items())),
        "cells": seconds.get("cells", 0.0) + seconds.get("cubes", 0.0),
        "rest": seconds["total"] - seconds.get("cells", 0.0) - seconds.get("cubes", 0.0),
        "work_units": stats["detail"].get("work_units"),
        "status": out.result["status"],
        "exchanges": out.result["exchanges"],
    }


def _spin(n: int) -> float:
    started = time.perf_counter()
    total = 0
    for i in range(n):
        total += i
    return time.perf_counter() - started


def side_by_side(client: Client, n: int = 10_000_000) -> float:
    """Speed of two CPU-bound tasks on two workers at once, relative to one alone (1 = ideal)."""
    a, b = sorted(client.nthreads())[:2]
    alone = client.submit(_spin, n, workers=[a], pure=False).result()
    both = [client.submit(_spin, n, workers=[w], pure=False) for w in (a, b)]
    return alone / max(f.result() for f in both)


def bench(n_workers: int, repeat: int) -> tuple[dict[str, list[dict[str, Any]]], float | None]:
    with (
        LocalCluster(
            n_workers=n_workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.WARNING,
        ) as cluster,
        Client(cluster) as client,
    ):
        client.wait_for_workers(n_workers, timeout=120)
        calibration = side_by_side(client) if n_workers >= 2 else None
        for address in client.nthreads():
            for mode in MODES:
                run(client, f"warm-{address}-{mode}", request("straight", mode), [address])
        rows: dict[str, list[dict[str, Any]]] = {}
        for mode in MODES:
            text = request("winding60", mode)
            rows[str(mode)] = [run(client, f"w{n_workers}-{mode}-{i}", text) for i in range(repeat)]
        return rows, calibration


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=2, help="runs per case (median shown)")
    parser.add_argument("--workers", default="1,2", help="cluster sizes, comma-separated")
    args = parser.parse_args()
    sizes = [int(n) for n in args.workers.split(",")]
    print(f"winding60 on a local Dask cluster, {os.cpu_count()} CPUs, {args.repeat} run(s) each")
    results, calibration = {}, None
    for n in sizes:
        results[n], measured = bench(n, args.repeat)
        calibration = calibration or measured
    if calibration is not None:
        print(
            f"calibration: two CPU-bound workers side by side run at {calibration:.2f}x the "
            "speed of one alone (1.00 = two free cores)"
        )
    print(
        f"{'cubes_per_cell':>14} {'workers':>7} {'wall s':>7} {'cells+cubes s':>13} "
        f"{'rest s':>7} {'speed-up':>8}  {'cell tasks per worker (busy)':<30} result"
    )
    for mode in map(str, MODES):
        base = statistics.median(r["wall"] for r in results[sizes[0]][mode])
        for n in sizes:
            runs = results[n][mode]
            wall = statistics.median(r["wall"] for r in runs)
            cells = statistics.median(r["cells"] for r in runs)
            rest = statistics.median(r["rest"] for r in runs)
            last = runs[-1]
            print(
                f"{mode:>14} {n:>7} {wall:7.2f} {cells:13.2f} {rest:7.2f} {base / wall:7.2f}x  "
                f"{last['chunks'] or 'in the job task':<30} "
                f"{last['status']}, {last['exchanges']} exchanges"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
