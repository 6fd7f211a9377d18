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
NEEDS_CASES = ("2", "3")  # they read section 1's figures


def select(only: str | None) -> list[str]:
    """The section ids to run: all, or those starting with one of the comma-separated ``only``
    ids (``3`` = 3 and 3b, ``4`` = 4a ... 4g), plus 1 when 2 or 3 is chosen."""
    if only is None:
        return list(SECTIONS)
    wanted = [w.strip() for w in only.split(",") if w.strip()]
    unknown = [w for w in wanted if not any(s.startswith(w) for s in SECTIONS)]
    if unknown or not wanted:
        raise ValueError(
            f"unknown section {', '.join(unknown) or repr(only)}; choose from {', '.join(SECTIONS)}"
        )
    chosen = {s for s in SECTIONS if any(s.startswith(w) for w in wanted)}
    if chosen & set(NEEDS_CASES):
        chosen.add("1")
    return [s for s in SECTIONS if s in chosen]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description="Benchmark of the PCG planner (see benchmarks/README.md)."
    )
    parser.add_argument("--quick", action="store_true", help="a couple of minutes")
    parser.add_argument("--repeat", type=int, default=None, help="repeats per case (default 3)")
    parser.add_argument("--timeout", type=float, default=None, help="seconds per case process")
    parser.add_argument(
        "--only",
        metavar="SECTIONS",
        help=f"comma-separated sections to run ({', '.join(SECTIONS)}; 3 = 3 and 3b, 4 = 4a-4g; "
        "2 and 3 also run 1); results.json is then left as it is",
    )
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        return worker_main(args.worker, WORKERS)
    try:
        selected = select(args.only)
    except ValueError as exc:
        parser.error(str(exc))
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
    flags = ("  --quick" if args.quick else "") + (
        f"  --only {','.join(selected)}" if args.only is not None else ""
    )
    save = write_results if args.only is None else (lambda data: None)
    out: list[str] = []
    t0 = time.perf_counter()
    emit(
        f"PCG benchmark  {data['meta']['date']}  python {data['meta']['python']}  "
        f"{data['meta']['cpus']} cpus  repeat {args.repeat} (winding60 {args.winding_repeat})"
        f"{flags}\n"
        f"load average (1, 5, 15 min) at start: {loads_text(args.load_start)}\n",
        out,
    )
    for section_id in selected:
        section = SECTIONS[section_id]
        try:
            section(args, data, out)
        except Exception as exc:  # a broken section must not lose the others
            emit(
                f"{section.__name__} FAILED: {type(exc).__name__}: {exc}\n{traceback.format_exc()}",
                out,
            )
            data.setdefault("errors", {})[section.__name__] = str(exc)
        save(data)
    data["meta"]["benchmark_seconds"] = time.perf_counter() - t0
    data["meta"]["loadavg_end"] = os.getloadavg()
    emit(f"load average (1, 5, 15 min) at end: {loads_text(data['meta']['loadavg_end'])}", out)
    data["tables"] = "\n".join(out)
    save(data)
    where = f"data in {RESULTS}" if args.only is None else "--only: results.json not written"
    print(f"benchmark took {data['meta']['benchmark_seconds']:.0f} s; {where}")
    return 0
