"""Long tunnels from the command line, and the service's default wall limit.

.venv/bin/python benchmarks/long_tunnels.py [--walls 600] [--as-job] [--timeout S]

Each size is a generated winding tunnel (pcg.examples.generate, the shipped examples' recipe,
seed 0) of that many walls, planned by ``pcg plan FILE -o PLAN.json`` in its own process with
the defaults, as a user runs it (no wall limit on the command line: schemas.limits), and
checked: exit 0 and a gait. ``--as-job`` plans as a service job does (``--workers 1``: the
cells in the one process, the job's budgets), the figure ``PCG_MAX_WALLS`` is set from: the
largest size whose plan found its gait well inside the job timeout (600 s). Prints one row
per size: walls, exit code, status, exchanges, seconds, the peak resident memory of the
largest process (ru_maxrss), and whether it fit in the timeout. Exit 1 if a size did not plan.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
JOB_TIMEOUT = 600.0


def tunnel_request(walls: int) -> dict[str, Any]:
    """A winding tunnel of ``walls`` walls (two per centre-line segment)."""
    sys.path.insert(0, str(ROOT / "tests"))
    import tunnels

    from pcg.examples.generate import winding_centre

    doc = tunnels.corridor(*winding_centre(walls // 2, seed=0))
    if doc is None:
        raise RuntimeError(f"the winding tunnel of {walls} walls has no start or target")
    return dict(doc)


def plan_size(walls: int, as_job: bool, timeout: float, directory: Path) -> dict[str, Any]:
    request, plan = directory / f"tunnel{walls}.json", directory / f"plan{walls}.json"
    request.write_text(json.dumps(tunnel_request(walls)))
    argv = [sys.executable, "-m", "service.cli", "plan", str(request), "-q", "-o", str(plan)]
    if as_job:
        argv += ["--workers", "1"]
    env = {k: v for k, v in os.environ.items() if not k.startswith("PCG_")}
    started = time.perf_counter()
    proc = subprocess.Popen(argv, cwd=ROOT, env=env, stderr=subprocess.PIPE, text=True)
    try:
        _, stderr = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, stderr = proc.communicate()
    seconds = time.perf_counter() - started
    # This process (one per size, see main) plans nothing itself: its children's peak is the
    # largest of the planning process and the cell workers it forked.
    peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    result = json.loads(plan.read_text()) if plan.is_file() else {}
    return {
        "walls": walls,
        "code": proc.returncode,
        "status": result.get("status", "-"),
        "exchanges": result.get("exchanges"),
        "seconds": round(seconds, 1),
        "peak_mb": round(peak_mb),
        "in_timeout": seconds < JOB_TIMEOUT,
        "stderr": stderr.strip()[-300:],
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--walls", default="600", help="comma-separated sizes (default 600)")
    parser.add_argument("--as-job", action="store_true", help="plan as a job: --workers 1")
    parser.add_argument("--timeout", type=float, default=2 * JOB_TIMEOUT)
    parser.add_argument("--one", type=int, help=argparse.SUPPRESS)  # a size, in its own process
    args = parser.parse_args()
    if args.one is not None:
        with tempfile.TemporaryDirectory() as tmp:
            print(json.dumps(plan_size(args.one, args.as_job, args.timeout, Path(tmp))))
        return 0
    sizes = [int(w) for w in args.walls.split(",")]
    print(f"load average {os.getloadavg()[0]:.1f}; {'as a job' if args.as_job else 'pcg plan'}")
    header = ("walls", "exit", "status", "exch", "seconds", "peak MB")
    print("{:>6} {:>4} {:>9} {:>6} {:>8} {:>8}  in 600 s".format(*header))
    ok = True
    for walls in sizes:
        child = [sys.executable, __file__, "--one", str(walls), "--timeout", str(args.timeout)]
        out = subprocess.run(child + (["--as-job"] if args.as_job else []), capture_output=True)
        row = json.loads(out.stdout.decode().splitlines()[-1])
        ok = ok and row["code"] == 0 and row["status"] == "found"
        print(
            f"{row['walls']:>6} {row['code']:>4} {row['status']:>9} "
            f"{row['exchanges'] or '-':>6} {row['seconds']:>8} {row['peak_mb']:>8}  "
            f"{'yes' if row['in_timeout'] else 'NO'}",
            flush=True,
        )
        if row["code"] != 0:
            print(f"       {row['stderr']}")
    print(f"load average {os.getloadavg()[0]:.1f}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
