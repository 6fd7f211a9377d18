"""The command line of ``benchmarks/bench.py``: options, the sections in order, results.json."""

from __future__ import annotations

import argparse
import os
import platform
import time
import traceback

from benchmarks import sections_cells, sections_pipeline, sections_plans
from benchmarks.harness import worker_main
from benchmarks.report import RESULTS, emit, loads_text, write_results

SECTION_MODULES = (sections_pipeline, sections_cells, sections_plans)
SECTIONS = dict(
    sorted(
        ((k, v) for m in SECTION_MODULES for k, v in m.SECTIONS.items()),
        key=lambda item: (item[0][0], item[0]),
    )
)
WORKERS = {k: v for m in SECTION_MODULES for k, v in m.WORKERS.items()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description="Benchmark of the PCG planner (see benchmarks/README.md)."
    )
    parser.add_argument("--quick", action="store_true", help="a couple of minutes")
    parser.add_argument("--repeat", type=int, default=None, help="repeats per case (default 3)")
    parser.add_argument("--timeout", type=float, default=None, help="seconds per case process")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        return worker_main(args.worker, WORKERS)
    args.load_start = os.getloadavg()
    given = args.repeat is not None
    args.repeat = max(1, args.repeat if given else (1 if args.quick else 3))
    args.winding_repeat = args.repeat if given else 1
    args.cli_repeat = args.repeat if given else (1 if args.quick else 3)
    args.timeout = args.timeout or (240.0 if args.quick else 600.0)
    data = {
        "meta": {
            "date": time.strftime("%Y-%m-%d %H:%M:%S"),
            "python": platform.python_version(),
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "quick": args.quick,
            "repeat": args.repeat,
            "winding60_repeat": args.winding_repeat,
            "loadavg_start": args.load_start,
        }
    }
    out: list[str] = []
    t0 = time.perf_counter()
    emit(
        f"PCG benchmark  {data['meta']['date']}  python {data['meta']['python']}  "
        f"{data['meta']['cpus']} cpus  repeat {args.repeat} (winding60 {args.winding_repeat})"
        f"{'  --quick' if args.quick else ''}\n"
        f"load average (1, 5, 15 min) at start: {loads_text(args.load_start)}\n",
        out,
    )
    for section in SECTIONS.values():
        try:
            section(args, data, out)
        except Exception as exc:  # a broken section must not lose the others
            emit(
                f"{section.__name__} FAILED: {type(exc).__name__}: {exc}\n{traceback.format_exc()}",
                out,
            )
            data.setdefault("errors", {})[section.__name__] = str(exc)
        write_results(data)
    data["meta"]["benchmark_seconds"] = time.perf_counter() - t0
    data["meta"]["loadavg_end"] = os.getloadavg()
    emit(f"load average (1, 5, 15 min) at end: {loads_text(data['meta']['loadavg_end'])}", out)
    data["tables"] = "\n".join(out)
    write_results(data)
    print(f"benchmark took {data['meta']['benchmark_seconds']:.0f} s; data in {RESULTS}")
    return 0
