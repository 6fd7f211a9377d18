"""Sections 1-3b: the whole pipeline per example and mode, the CLI process, and scaling."""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks import cases
from benchmarks.harness import (
    COUNTS,
    ROOT,
    STAGES,
    children_maxrss_mb,
    maxrss_mb,
    median_run,
    run_plan,
    spawn,
    warm,
)
from benchmarks.report import emit, error_row, ratio, table

# Targets of the brief.
TARGET_CLI_P10 = 4.0
TARGET_CLI_AUTO = 5.0
TARGET_INPROCESS_P10 = 2.0
TARGET_SCALING = 12.0
TARGET_MEMORY_MB = 1024.0
# Exit codes of `pcg plan` that come with a plan result: found, proven no path, undecided.
PLAN_EXITS = (0, 3, 4)


# --------------------------------------------------------------------------------------------
# Workers (each runs in its own process)
# --------------------------------------------------------------------------------------------


def work_case(spec: dict) -> dict:
    """Section 1: one example and mode, ``repeats`` runs in a warm process."""
    mode = spec["mode"]
    warm(mode)
    inp = cases.load_input(spec["example"], mode, **spec.get("options", {}))
    runs = [run_plan(inp) for _ in range(spec["repeats"])]
    return {"runs": runs, "maxrss_mb": maxrss_mb(), "child_maxrss_mb": children_maxrss_mb()}


def work_series(spec: dict) -> dict:
    """3b: winding tunnels of one family (pcg.examples.generate.winding_centre, seed 0) with
    more and more walls, each planned in this warm process."""
    from pcg.cells import candidate_triples
    from pcg.tunnel import build_tunnel

    mode = spec["mode"]
    warm(mode)
    rows = []
    for segments in spec["segments"]:
        req = cases.series_request(segments, mode)
        if req is None:
            rows.append({"segments": segments, "error": "no start or target posture"})
            continue
        inp = cases.request_input(req, workers=spec["workers"])
        runs = [run_plan(inp) for _ in range(spec["repeats"])]
        best = median_run(runs)
        best["walls"] = len(req["tunnel"]["walls"])
        best["triples"] = len(candidate_triples(build_tunnel(inp.walls), inp.robot_radius))
        best["segments"] = segments
        rows.append(best)
    return {"rows": rows, "maxrss_mb": maxrss_mb()}


WORKERS = {"case": work_case, "series": work_series}


# --------------------------------------------------------------------------------------------
# Sections
# --------------------------------------------------------------------------------------------


def section_cases(args, data, out):
    rows, results = [], {}
    for example in cases.PIPELINE_EXAMPLES:
        for mode in cases.PIPELINE_MODES:
            key = f"{example}/p={mode}"
            if example == "winding60" and mode == 5 and args.quick:
                results[key] = {"skipped": "--quick"}
                rows.append([example, str(mode), "skipped (--quick)"])
                continue
            repeats = args.winding_repeat if example == "winding60" else args.repeat
            res = spawn(
                {"kind": "case", "example": example, "mode": mode, "repeats": repeats},
                args.timeout,
            )
            if not res["ok"]:
                results[key] = res
                rows.append(error_row(example, str(mode), res=res))
                continue
            m = median_run(res["runs"])
            m["maxrss_mb"] = res["maxrss_mb"]
            m["tree_pss_mb"] = res["tree_pss_mb"]
            m["peak_mb"] = max(res["maxrss_mb"], res["tree_pss_mb"])
            m["runs"] = res["runs"]
            results[key] = m
            c, s = m["counts"], m["seconds"]
            rows.append(
                [
                    example,
                    str(mode),
                    m["status"] + ("" if m["stable"] else " (unstable)"),
                    m["exchanges"],
                    *[c[k] for k in COUNTS],
                    *[s[k] for k in STAGES],
                    m["repeats"],
                    m["maxrss_mb"],
                    m["tree_pss_mb"],
                ]
            )
            print(f"  ... {key} done", file=sys.stderr, flush=True)
    header = [
        "example",
        "p",
        "status",
        "exch",
        "cells",
        "sets",
        "cubes",
        "subcubes",
        "nodes",
        "edges",
        *[f"{k}_s" for k in STAGES],
        "runs",
        "rss_MB",
        "tree_MB",
    ]
    notes = [
        "Median seconds of `runs` warm in-process runs (each case in a fresh process, warmed by an",
        "untimed plan of `straight` in the same mode). Counts from stats; in auto mode 'cubes'",
        "and 'subcubes' are grid boxes and 'nodes'/'edges' the states of the implicit search;",
        "in lazy literal mode 'subcubes' is the counted size of the full arrangement and",
        "'nodes'/'edges' the states the implicit search expanded. rss_MB = ru_maxrss of the",
        "case's process (all its runs); tree_MB = the largest proportional set size of it",
        "and its forked cell workers together, sampled every 50 ms.",
    ]
    emit(table("1. Pipeline per example and mode", header, rows, notes), out)
    data["cases"] = results


def _run_cli(cmd_base: list[str], files: dict, results: dict, tmp: str, timeout: float) -> None:
    """Each mode's request once through the CLI, timed (modes interleaved)."""
    for mode in cases.CLI_MODES:  # interleaved, to spread the machine's noise
        target = Path(tmp) / "out.json"
        cmd = [*cmd_base, "plan", str(files[mode]), "-o", str(target)]
        t0 = time.perf_counter()
        try:
            proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            results[mode]["error"] = "timed out"
            continue
        results[mode]["times"].append(time.perf_counter() - t0)
        results[mode]["codes"].append(proc.returncode)
        if proc.returncode in PLAN_EXITS and target.exists():
            plan_doc = json.loads(target.read_text(encoding="utf-8"))
            results[mode]["exchanges"] = plan_doc.get("exchanges")
            results[mode]["status"] = plan_doc.get("status")
        elif proc.returncode not in PLAN_EXITS:
            results[mode]["error"] = proc.stderr.strip()[-300:]


def section_cli(args, data, out):
    pcg = ROOT / ".venv" / "bin" / "pcg"
    cmd_base = [str(pcg)] if pcg.exists() else [sys.executable, "-m", "service.cli"]
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        files = {}
        for mode in cases.CLI_MODES:
            files[mode] = Path(tmp) / f"paper_p{mode}.json"
            doc = cases.example_request("paper", mode)
            files[mode].write_text(json.dumps(doc), encoding="utf-8")
            results[mode] = {"times": [], "codes": [], "exchanges": None, "error": None}
        for _ in range(max(1, args.cli_repeat)):
            _run_cli(cmd_base, files, results, tmp, args.timeout)
    rows = []
    inproc = data.get("cases", {}).get("paper/p=10", {})
    for mode, target in zip(cases.CLI_MODES, (TARGET_CLI_P10, TARGET_CLI_AUTO), strict=True):
        r = results[mode]
        med = statistics.median(r["times"]) if r["times"] else None
        r["median_s"] = med
        r["target_s"] = target
        r["meets_target"] = med is not None and med <= target
        rows.append(
            [
                f"pcg plan paper (p={mode})",
                r.get("status", r["error"]),
                r["exchanges"],
                med,
                min(r["times"]) if r["times"] else None,
                len(r["times"]),
                " ".join(map(str, r["codes"])),
                f"<= {target:g}",
                "ok" if r["meets_target"] else "MISSED",
            ]
        )
    in_s = inproc.get("seconds", {}).get("total") if inproc else None
    data["inprocess_paper_p10"] = {
        "median_s": in_s,
        "target_s": TARGET_INPROCESS_P10,
        "meets_target": in_s is not None and in_s <= TARGET_INPROCESS_P10,
    }
    rows.append(
        [
            "in-process plan() paper (p=10)",
            inproc.get("status"),
            inproc.get("exchanges"),
            in_s,
            None,
            inproc.get("repeats"),
            "",
            f"<= {TARGET_INPROCESS_P10:g}",
            "ok" if data["inprocess_paper_p10"]["meets_target"] else "MISSED",
        ]
    )
    header = ["what", "status", "exch", "median_s", "min_s", "runs", "exit codes", "target", ""]
    notes = [
        f"Whole process: `{' '.join(Path(c).name for c in cmd_base)} plan REQUEST.json -o "
        "OUT.json`, paper.json with",
        'cubes_per_cell set to 10 / "auto" (the CLI has no flag for it); wall clock incl.',
        "interpreter start-up and imports, runs interleaved. Exit 3 = no path, 4 = undecided.",
        "In-process row: section 1's median stats.seconds.total (warm process).",
    ]
    emit(table("2. Whole-process CLI time (paper example)", header, rows, notes), out)
    data["cli"] = {str(k): v for k, v in results.items()}


def section_scaling(args, data, out):
    found = data.get("cases", {})
    rows, res = [], {}
    for mode in cases.PIPELINE_MODES:
        w, p = found.get(f"winding60/p={mode}", {}), found.get(f"paper/p={mode}", {})
        wt = w.get("seconds", {}).get("total") if "seconds" in w else None
        pt = p.get("seconds", {}).get("total") if "seconds" in p else None
        r = ratio(wt, pt)
        target = None if mode == 5 else TARGET_SCALING
        res[str(mode)] = {"winding60_s": wt, "paper_s": pt, "ratio": r, "target": target}
        verdict = "" if target is None or r is None else ("ok" if r <= target else "MISSED")
        rows.append(
            [
                f"p={mode}",
                wt,
                pt,
                None if r is None else f"{r:.1f}x",
                "-" if target is None else f"<= {target:g}x",
                verdict,
            ]
        )
    peaks = [
        found[k]["peak_mb"] for k in found if k.startswith("winding60/") and "peak_mb" in found[k]
    ]
    peak = max(peaks) if peaks else None
    res["winding60_peak_mb"] = peak
    rows.append(
        [
            "winding60 peak memory (MB)",
            peak,
            None,
            None,
            f"< {TARGET_MEMORY_MB:g}",
            "" if peak is None else ("ok" if peak < TARGET_MEMORY_MB else "MISSED"),
        ]
    )
    header = ["mode", "winding60_s", "paper_s", "ratio", "target", ""]
    notes = [
        "winding60 is ten times the paper's tunnel length (60 walls vs 6); totals from",
        "section 1 (stats.seconds.total). Peak memory: the largest of the winding60 cases'",
        "rss_MB and tree_MB (p=5 is informational; no time target).",
    ]
    emit(table("3. Scaling winding60 / paper", header, rows, notes), out)
    data["scaling"] = res


def section_series(args, data, out):
    series_rows, series = [], {}
    for mode, workers in cases.SERIES_RUNS:
        spec = {
            "kind": "series",
            "mode": mode,
            "workers": workers,
            "segments": list(cases.SERIES_SEGMENTS),
            "repeats": args.winding_repeat,
        }
        got = spawn(spec, args.timeout)
        label = f"p={mode}, workers={workers or 'default'}"
        series[label] = got
        if not got["ok"]:
            series_rows.append(error_row(label, res=got))
            continue
        base = next((r for r in got["rows"] if "error" not in r), None)
        for r in got["rows"]:
            if "error" in r:
                series_rows.append(error_row(label, r["segments"] * 2, res=r))
                continue
            total = r["seconds"]["total"]
            series_rows.append(
                [
                    label,
                    r["walls"],
                    r["triples"],
                    r["counts"]["convex_sets"],
                    r["workers"],
                    r["status"],
                    r["exchanges"],
                    total,
                    1000 * total / r["walls"],
                    ratio(total, base["seconds"]["total"]),
                    ratio(r["walls"], base["walls"]),
                ]
            )
    data["scaling_series"] = series
    emit(
        table(
            "3b. Scaling within one family: winding tunnels of 6 to 60 walls",
            [
                "mode",
                "walls",
                "triples",
                "sets",
                "workers",
                "status",
                "exch",
                "total_s",
                "ms_per_wall",
                "x time",
                "x walls",
            ],
            series_rows,
            [
                "Corridors along pcg.examples.generate.winding_centre(k, seed=0), k = 3 ... 30",
                "segments, start and target as in tests/tunnels.corridor; one warm process per",
                "mode. x = / the 6-wall tunnel. 'sets' = convex sets (all limb permutations).",
            ],
        ),
        out,
    )


SECTIONS = {
    "1": section_cases,
    "2": section_cli,
    "3": section_scaling,
    "3b": section_series,
}
