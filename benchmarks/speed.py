"""Issue 13's speed table: every row measured on the code before the speed work and on this tree.

.venv/bin/python benchmarks/speed.py [--repeat N] [--no-long] [--jobs N] [--baseline REV]

The baseline is ``git archive REV`` (default 325708b, the tree the issue measured) unpacked in a
temporary directory and run with the same venv (PYTHONPATH and working directory point at it),
so both columns come from the same run on the same, shared machine: compare their ratios.
Both trees are byte-compiled first, as an installation is (``_compile``).
Every case runs in its own process; in-process cases first plan the small ``straight`` example
untimed (imports, compiled programs), so they time a warm process; winding60 is timed in one
process and, as the command line plans it, with its cells on forked workers. The 600-wall
tunnel runs in a child process whose ``ru_maxrss`` is its peak memory; its baseline is the
issue's quoted figure (69 s, 9.4 GB) unless ``--long-baseline`` measures it (it needs about
10 GB of memory).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import socket
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_BASELINE = "325708b"
# Segments of the generated 600-wall winding tunnel (2 walls per segment), seed 0; the shipped
# example winding30 is the same recipe with 15 segments.
TUNNEL600_SEGMENTS = 300
# Every case is planned with the default options: its grid at R/6 holds about 8.6 million
# boxes, within PlanOptions.max_grid_boxes (10 million since it became a bound on memory).
POLL_INTERVAL = 0.1  # seconds between two status requests of the service benchmark
QUOTED = {  # the figures, used where the baseline is not measured
    "long_seconds": 69.0,
    "long_peak_mb": 9.4 * 1024,
}


# --- children ------------------------------------------------------------------------------


def _tunnel_request(segments: int) -> dict[str, Any]:
    """A winding tunnel of 2 * ``segments`` walls, built as the shipped examples are."""
    sys.path.insert(0, str(ROOT / "tests"))
    import tunnels

    from pcg.examples.generate import winding_centre

    doc = tunnels.corridor(*winding_centre(segments, seed=0))
    if doc is None:
        raise RuntimeError(f"winding tunnel of {segments} segments has no start or target")
    return dict(doc)


# Cases planned as the command line plans them (service.local_fanout: the cells on forked
# workers when the tunnel pays for it), beside the single-process case of the same example.
WITH_WORKERS = "+workers"


def _request(case: str) -> dict[str, Any]:
    case = case.removesuffix(WITH_WORKERS)
    if case in ("paper", "winding60", "winding30"):
        doc = json.loads((ROOT / "pcg" / "examples" / f"{case}.json").read_text())
        return {**doc, "cubes_per_cell": "auto"}
    if case == "tunnel600":
        return _tunnel_request(TUNNEL600_SEGMENTS)
    raise ValueError(case)


def _plan_once(doc: dict[str, Any], workers: bool = False) -> Any:
    import pcg
    from pcg.model import PlanOptions
    from schemas.convert import request_to_input
    from schemas.request import PlanRequest

    problem = request_to_input(PlanRequest.model_validate(doc), workers=PlanOptions().workers)
    if workers:
        from service.local_fanout import plan_locally

        return plan_locally(problem)
    return pcg.plan(problem)


def child(case: str, repeat: int) -> None:
    """In-process case: warm up, plan ``repeat`` times, print seconds, exchanges and stats."""
    warm = json.loads((ROOT / "pcg" / "examples" / "straight.json").read_text())
    _plan_once({**warm, "cubes_per_cell": "auto"})
    doc = _request(case)
    seconds, exchanges, runs = [], None, []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = _plan_once(doc, workers=case.endswith(WITH_WORKERS))
        seconds.append(time.perf_counter() - t0)
        exchanges = out.exchanges if out.status == "found" else out.status
        runs.append({**out.stats.seconds, "cover_ahead": out.stats.detail.get("cover_ahead")})
    # The stages of the median run, so that "without certify" is told of the run timed.
    stages = runs[sorted(range(repeat), key=seconds.__getitem__)[(repeat - 1) // 2]]
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    # Forked cell workers (large tunnels) have their own peak: the largest one, reported beside.
    workers_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    result = {"seconds": seconds, "exchanges": exchanges, "stages": stages}
    print(json.dumps({**result, "peak_mb": peak_mb, "worker_peak_mb": workers_mb}))


# --- parent --------------------------------------------------------------------------------


def _env(tree: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PCG_")}
    env["PYTHONPATH"] = str(tree)
    return env


def _run_child(tree: Path, case: str, repeat: int, timeout: float) -> dict[str, Any]:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", case, "--repeat", str(repeat)]
    proc = subprocess.run(
        cmd, cwd=tree, env=_env(tree), capture_output=True, text=True, timeout=timeout
    )
    if proc.returncode != 0:
        return {"error": proc.stderr.strip().splitlines()[-1:] or ["failed"]}
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    # The child's own peak, measured by the parent too (children of this process).
    return dict(result)


def _process_seconds(tree: Path, args: list[str], repeat: int, ok_codes: set[int]) -> list[float]:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, "-m", "service.cli", *args],
            cwd=tree,
            env=_env(tree),
            capture_output=True,
            text=True,
            stdin=subprocess.DEVNULL,
            timeout=600,
        )
        times.append(time.perf_counter() - t0)
        if proc.returncode not in ok_codes:
            raise RuntimeError(f"{args}: exit {proc.returncode}: {proc.stderr[-300:]}")
    return times


def _compile(tree: Path) -> None:
    """Byte-compile the tree's packages, as installing them does: a process then times what a
    user's process costs, not compiling every module from source (which it would do each time
    where PYTHONDONTWRITEBYTECODE is set, as on this machine)."""
    dirs = [str(tree / name) for name in ("pcg", "schemas", "service")]
    subprocess.run([sys.executable, "-m", "compileall", "-q", *dirs], check=True, timeout=600)


def _whole_process(tree: Path, repeat: int) -> dict[str, list[float]]:
    _compile(tree)
    out: dict[str, list[float]] = {}
    out["help"] = _process_seconds(tree, ["--help"], repeat, {0})
    bad = Path(tempfile.mkstemp(suffix=".json")[1])
    bad.write_text(json.dumps({"tunnel": {"walls": []}}))
    try:
        out["invalid"] = _process_seconds(tree, ["plan", str(bad)], repeat, {2})
    finally:
        bad.unlink()
    with tempfile.TemporaryDirectory() as tmp:
        plan_out = str(Path(tmp) / "plan.json")
        out["paper_process"] = _process_seconds(
            tree, ["plan", "--example", "paper", "-o", plan_out], repeat, {0}
        )
    return out


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _service(tree: Path, jobs: int) -> dict[str, float]:
    """Paper jobs per minute on a real ``pcg serve`` with 2 workers (from the first POST to the
    last job seen finished), and the p95 of GET /v1/jobs/{id} polled meanwhile (the oldest
    unfinished job, every POLL_INTERVAL)."""
    import httpx

    doc = json.loads((ROOT / "pcg" / "examples" / "paper.json").read_text())
    port = _free_port()
    url = f"http://127.0.0.1:{port}"
    with tempfile.TemporaryDirectory() as tmp:
        env = {**_env(tree), "PCG_WORKERS": "2"}
        cmd = [sys.executable, "-m", "service.cli", "serve", "--host", "127.0.0.1"]
        cmd += ["--port", str(port), "--data-dir", str(Path(tmp) / "data")]
        with open(Path(tmp) / "server.log", "wb") as log:
            server = subprocess.Popen(cmd, cwd=tree, env=env, stdout=log, stderr=log)
        try:
            client = httpx.Client(base_url=url, timeout=30)
            deadline = time.monotonic() + 180
            while True:
                try:
                    if client.get("/healthz").json()["workers"]["alive"] == 2:
                        break
                except (httpx.HTTPError, ValueError, KeyError):
                    pass
                if time.monotonic() > deadline or server.poll() is not None:
                    log_text = (Path(tmp) / "server.log").read_text(errors="replace")[-2000:]
                    raise RuntimeError(f"pcg serve did not become healthy:\n{log_text}")
                time.sleep(0.2)
            t0 = time.perf_counter()
            ids = [client.post("/v1/jobs", json=doc).json()["id"] for _ in range(jobs)]
            pending, status_ms = list(ids), []
            while pending:
                # About 10 status requests a second (a client polling its jobs; polling in a
                # tight loop would make the server, not the workers, the bottleneck).
                job_id = pending[0]
                s0 = time.perf_counter()
                job = client.get(f"/v1/jobs/{job_id}").json()
                status_ms.append(1000 * (time.perf_counter() - s0))
                if job["status"] in ("succeeded", "failed", "canceled"):
                    pending.pop(0)
                time.sleep(POLL_INTERVAL)
                if time.perf_counter() - t0 > 1800:
                    raise RuntimeError("the service's jobs did not finish in 30 minutes")
            elapsed = time.perf_counter() - t0
        finally:
            server.terminate()
            try:
                server.wait(60)
            except subprocess.TimeoutExpired:
                server.kill()
                server.wait(10)
    status_ms.sort()
    p95 = status_ms[min(len(status_ms) - 1, int(0.95 * len(status_ms)))]
    return {"jobs_per_minute": 60 * jobs / elapsed, "status_p95_ms": p95}


def _baseline_tree(rev: str, into: Path) -> Path:
    archive = subprocess.run(
        ["git", "archive", "--format=tar", rev], cwd=ROOT, capture_output=True, check=True
    )
    tar = into / "baseline.tar"
    tar.write_bytes(archive.stdout)
    with tarfile.open(tar) as handle:
        handle.extractall(into / "tree", filter="data")
    tar.unlink()
    return into / "tree"


def _median(values: list[float]) -> float:
    return statistics.median(values)


def _fmt_s(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f} s"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--no-long", action="store_true", help="skip the 600-wall tunnel")
    parser.add_argument("--long-baseline", action="store_true", help="measure its baseline too")
    parser.add_argument("--jobs", type=int, default=20, help="paper jobs sent to the service")
    parser.add_argument("--no-service", action="store_true")
    parser.add_argument("--baseline", default=DEFAULT_BASELINE, help="git revision of 'today'")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.child, args.repeat)
        return 0
    load = os.getloadavg()[0]
    print(f"load average at start {load:.1f} (2 cores, shared); medians of {args.repeat}")
    rows: list[tuple[str, str, str, str]] = []
    with tempfile.TemporaryDirectory() as tmp:
        old = _baseline_tree(args.baseline, Path(tmp))
        trees = {"today": old, "new": ROOT}
        proc = {name: _whole_process(tree, args.repeat) for name, tree in trees.items()}
        for key, label, target in (
            ("help", "pcg --help (process)", "<= 0.3 s"),
            ("invalid", "pcg plan, invalid request (process)", "<= 0.3 s"),
            ("paper_process", "paper, auto, whole pcg plan process", "<= 1.0 s"),
        ):
            rows.append(
                (
                    label,
                    _fmt_s(_median(proc["today"][key])),
                    _fmt_s(_median(proc["new"][key])),
                    target,
                )
            )
        inproc: dict[str, dict[str, dict[str, Any]]] = {}
        for case in ("paper", "winding60", "winding60" + WITH_WORKERS, "winding30"):
            inproc[case] = {
                name: _run_child(tree, case, args.repeat, 1800) for name, tree in trees.items()
            }
        targets = {
            "paper": "<= 0.4 s",
            "winding60": "<= 1.5 s",
            "winding60" + WITH_WORKERS: "<= 1.5 s",
            "winding30": "<= 2 s",
        }
        for case, result in inproc.items():
            cells = []
            for name in trees:
                r = result[name]
                if "error" in r:
                    cells.append(f"error {r['error']}")
                    continue
                cell = f"{_median(r['seconds']):.2f} s ({r['exchanges']} exch)"
                if r["stages"].get("cover_ahead"):  # beside the widening, in a fork
                    cell += ", certificate computed beside"
                elif "certify" in r["stages"]:  # the baseline had no certificate
                    rest = r["stages"]["total"] - r["stages"]["certify"]
                    cell += f", {rest:.2f} s without certify"
                cells.append(cell)
            label = f"{case.removesuffix(WITH_WORKERS)}, auto, in-process" + (
                ", default workers (forked cells)" if case.endswith(WITH_WORKERS) else ""
            )
            rows.append((label, cells[0], cells[1], targets[case]))
        if not args.no_long:
            new = _run_child(ROOT, "tunnel600", 1, 3600)
            if args.long_baseline:
                old_long = _run_child(old, "tunnel600", 1, 7200)
                today = (
                    f"{_median(old_long['seconds']):.1f} s, {old_long['peak_mb']:.0f} MB"
                    if "error" not in old_long
                    else f"error {old_long['error']}"
                )
            else:
                today = (
                    f"{QUOTED['long_seconds']:.0f} s, {QUOTED['long_peak_mb']:.0f} MB "
                    "(issue's figure)"
                )
            paper_new = inproc["paper"]["new"]
            if "error" in new:
                cell = f"error {new['error']}"
            else:
                ratio = ""
                if "error" not in paper_new:
                    ratio = f", {new['seconds'][0] / _median(paper_new['seconds']):.0f}x paper"
                cell = (
                    f"{new['seconds'][0]:.1f} s{ratio}, peak {new['peak_mb']:.0f} MB "
                    f"(cell workers {new['worker_peak_mb']:.0f} MB each), "
                    f"{new['exchanges']} exch"
                )
            rows.append(
                (
                    f"{2 * TUNNEL600_SEGMENTS}-wall tunnel, in-process, default options",
                    today,
                    cell,
                    "<= 120x paper, < 2048 MB",
                )
            )
        if not args.no_service:
            service = {name: _service(tree, args.jobs) for name, tree in trees.items()}
            rows.append(
                (
                    f"service: paper jobs/min, 2 workers ({args.jobs} jobs)",
                    f"{service['today']['jobs_per_minute']:.0f}",
                    f"{service['new']['jobs_per_minute']:.0f}",
                    ">= 60",
                )
            )
            rows.append(
                (
                    "service: status p95 meanwhile",
                    f"{service['today']['status_p95_ms']:.1f} ms",
                    f"{service['new']['status_p95_ms']:.1f} ms",
                    "< 20 ms",
                )
            )
        paper_new = inproc["paper"]["new"]
        if "error" not in paper_new:
            stages = paper_new["stages"]
            certify = stages.get("certify", 0.0)
            rest = stages["total"] - certify
            rows.append(
                (
                    "certificate: certify s / rest of planning (paper)",
                    "- (no certificate)",
                    f"{certify:.2f} s / {rest:.2f} s = {certify / rest:.2f}x",
                    "<= 1x",
                )
            )
    widths = [max(len(r[i]) for r in [("what", "today", "new", "target"), *rows]) for i in range(4)]
    header = ("what", f"today ({args.baseline})", "new", "target")
    widths = [max(w, len(h)) for w, h in zip(widths, header, strict=True)]
    for row in [header, *rows]:
        print(" | ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)))
    print(f"load average at end {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
