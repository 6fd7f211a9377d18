"""Issue 23's table: the gait, its bound, ``optimal`` and the time per example, before and after.

    .venv/bin/python benchmarks/optimal.py [--cases paper,bend,...] [--modes bound,optimal]
                                           [--baseline REV] [--repeat N]

The baseline is ``git archive REV`` (default 988c7c5, the tree before the corridor) unpacked in a
temporary directory and run with the same venv, so both columns come from the same run on the
same, shared machine: compare their ratios. Every (tree, case, mode) runs in its own process,
which first plans the small ``straight`` example untimed (imports, compiled programs), then
plans the case in-process ``--repeat`` times (the median time is printed). Columns: the gait's
exchanges, the lower bound, optimal, seconds; and the gap's stop reason after.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_BASELINE = "988c7c5"
CASES = ("straight", "paper", "bend", "winding60")


def child(case: str, certify: str, repeat: int) -> None:
    """Plan ``case`` with ``certify`` in this process; print one JSON line."""
    sys.path[:0] = [os.getcwd()]
    from pcg.model import PlanOptions
    from pcg.pipeline import plan
    from schemas.convert import request_to_input
    from schemas.request import PlanRequest

    def problem(name: str, mode: str) -> Any:
        path = Path(os.getcwd()) / "pcg" / "examples" / f"{name}.json"
        doc = {**json.loads(path.read_text()), "cubes_per_cell": "auto", "certify": mode}
        return request_to_input(PlanRequest.model_validate(doc), workers=PlanOptions().workers)

    plan(problem("straight", "bound"))
    seconds, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = plan(problem(case, certify))
        seconds.append(time.perf_counter() - t0)
    assert out is not None
    cert = out.certificate
    gap = out.stats.detail.get("gap")
    print(
        json.dumps(
            {
                "exchanges": out.exchanges,
                "bound": cert.lower_bound if cert is not None else None,
                "optimal": cert.optimal if cert is not None else None,
                "seconds": statistics.median(seconds),
                "stopped": gap.get("stopped") if isinstance(gap, dict) else None,
            }
        )
    )


def _run(tree: Path, case: str, certify: str, repeat: int) -> dict[str, Any]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PCG_")}
    env["PYTHONPATH"] = str(tree)
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", case, certify, str(repeat)]
    proc = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True, timeout=3600)
    if proc.returncode != 0:
        return {"error": (proc.stderr.strip().splitlines() or ["failed"])[-1]}
    return dict(json.loads(proc.stdout.strip().splitlines()[-1]))


def _baseline_tree(rev: str, into: Path) -> Path:
    archive = into / "base.tar"
    with open(archive, "wb") as f:
        subprocess.run(["git", "archive", rev], cwd=ROOT, stdout=f, check=True)
    with tarfile.open(archive) as tar:
        tar.extractall(into / "tree", filter="data")
    return into / "tree"


def _cell(r: dict[str, Any]) -> str:
    if "error" in r:
        return f"{'error':>27}"
    star = "*" if r["optimal"] else " "
    return f"{r['exchanges']!s:>5} {r['bound']!s:>5}{star} {r['seconds']:8.2f}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default=",".join(CASES))
    parser.add_argument("--modes", default="bound,optimal")
    parser.add_argument("--baseline", default=DEFAULT_BASELINE)
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--child", nargs=3, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        child(args.child[0], args.child[1], int(args.child[2]))
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        base = _baseline_tree(args.baseline, Path(tmp))
        print(f"before: {args.baseline}; after: this tree. gait, bound (* optimal), seconds")
        header = f"{'case':10} {'certify':8} {'before':>20}   {'after':>20}   ratio  stopped"
        print(header)
        print("-" * len(header))
        for case in args.cases.split(","):
            for mode in args.modes.split(","):
                before = _run(base, case, mode, args.repeat)
                after = _run(ROOT, case, mode, args.repeat)
                ratio = (
                    after["seconds"] / before["seconds"]
                    if "seconds" in after and "seconds" in before
                    else float("nan")
                )
                print(
                    f"{case:10} {mode:8} {_cell(before)}   {_cell(after)}   {ratio:5.2f}  "
                    f"{after.get('stopped')}",
                    flush=True,
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
