"""Sections 4d, 4e, 4g: whole plans and their search against the paths they replaced (the full
arrangement, cells solved in one process, the previous 3-D state search)."""

from __future__ import annotations

import os
import statistics
import time

from benchmarks import cases
from benchmarks.harness import maxrss_mb, median_run, replaced, run_plan, spawn, warm
from benchmarks.report import emit, error_row, loads_text, naive_results, ratio, table

# --------------------------------------------------------------------------------------------
# Workers (each runs in its own process)
# --------------------------------------------------------------------------------------------


def work_arrangement(spec: dict) -> dict:
    """4d: full arrangement + networkx graph vs the implicit search, same cubes."""
    from pcg.errors import ProblemTooLarge

    p = spec["p"]
    warm(p)
    out = {}
    for arrangement in spec["arrangements"]:
        inp = cases.load_input(spec["example"], p, arrangement=arrangement)
        runs = []
        try:
            for _ in range(spec["repeats"]):
                runs.append(run_plan(inp))
            out[arrangement] = {"runs": runs}
        except ProblemTooLarge as exc:
            out[arrangement] = {
                "too_large": {"what": exc.what, "size": exc.size, "limit": exc.limit},
                "error": str(exc),
            }
    out["maxrss_mb"] = maxrss_mb()
    return out


def work_parallel(spec: dict) -> dict:
    """4e: cell work units in this process (workers = 1) vs the default (forked processes, one
    per CPU, for tunnels this large). Records the wall time of the work-unit phase (cells +
    cubes stages) and the units' own seconds summed: when the forked sum is about twice the
    serial one, the workers were fighting for one free core."""
    import service.local_fanout

    mode = spec["mode"]
    warm(mode)
    if spec.get("force"):  # below the size where the CLI would fork: what forking costs
        service.local_fanout.PARALLEL_MIN_WORK = 1e-9
    serial, default = [], []
    for _ in range(spec["repeats"]):
        serial.append(run_plan(cases.load_input(spec["example"], mode, workers=1)))
        default.append(run_plan(cases.load_input(spec["example"], mode, workers=2)))
    serial, default = (min(runs, key=lambda r: r["seconds"]["total"]) for runs in (serial, default))
    for r in (serial, default):
        r["work_phase_s"] = r["seconds"]["cells"] + r["seconds"]["cubes"]
    return {
        "serial": serial,
        "default": default,
        "load": os.getloadavg(),
        "maxrss_mb": maxrss_mb(),
    }


def work_search(spec: dict) -> dict:
    """4g: the previous 3-D state search (benchmarks/naive_search.py) vs pcg.search on the same
    cubes (the literal lazy mode's search stage)."""
    import pcg.pipeline as pipeline
    from benchmarks import naive_search

    captured = {}
    project_search = pipeline.search_boxes

    def capture(*a, **k):
        captured["args"] = (a, k)
        return project_search(*a, **k)

    with replaced(pipeline, "search_boxes", capture):
        pipeline.plan(cases.load_input(spec["example"], spec["p"], workers=1))
    a, k = captured["args"]
    project_runs, naive_runs = [], []
    for _ in range(spec["repeats"]):  # interleaved, to spread the machine's noise
        t0 = time.perf_counter()
        found = project_search(*a, **k)
        project_runs.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        naive_exchanges, naive_states = naive_search.naive_search(*a, **k)
        naive_runs.append(time.perf_counter() - t0)
    return {
        "project_s": statistics.median(project_runs),
        "naive_s": statistics.median(naive_runs),
        "project_exchanges": None if found.path is None else len(found.path.limb),
        "naive_exchanges": naive_exchanges,
        "project_states": found.states,
        "naive_states": naive_states,
        "maxrss_mb": maxrss_mb(),
    }


WORKERS = {"arrangement": work_arrangement, "parallel": work_parallel, "search": work_search}


# --------------------------------------------------------------------------------------------
# Sections
# --------------------------------------------------------------------------------------------


def _arrangement_row(example, p, lazy, exch_full, subcubes, graph, full=None) -> list:
    """A 4d row; ``full`` is the full arrangement's median run (None when it was not built)."""
    row = [example, p, lazy["status"], lazy["exchanges"], exch_full, subcubes, graph]
    row.append(lazy["seconds"]["total"])
    if full is None:
        return [*row, None, None, None, None]
    return [*row, full["seconds"]["total"], *_full_vs_lazy(full, lazy)]


def _full_vs_lazy(full, lazy) -> tuple:
    """(full / lazy total seconds, lazy graph + search seconds, full graph + search seconds)."""
    lg = (lazy["seconds"]["graph"] or 0) + (lazy["seconds"]["search"] or 0)
    fg = (full["seconds"]["graph"] or 0) + (full["seconds"]["search"] or 0)
    return ratio(full["seconds"]["total"], lazy["seconds"]["total"]), lg, fg


def section_arrangement(args, data, out):
    rows, mismatches = [], []
    arr = naive_results(data)["arrangement"] = {}
    for example, p in cases.ARRANGEMENT_CASES:
        spec = {
            "kind": "arrangement",
            "example": example,
            "p": p,
            "arrangements": ["lazy", "full"],
            "repeats": args.repeat,
        }
        res = arr[f"{example}/p={p}"] = spawn(spec, args.timeout)
        if not res["ok"]:
            rows.append(error_row(example, p, res=res))
            continue
        lazy = res["lazy_median"] = median_run(res["lazy"]["runs"])
        if "too_large" in res["full"]:
            tl = res["full"]["too_large"]
            what = f"{tl['what'].split()[-1]}: {tl['size']:,}"
            rows.append(
                _arrangement_row(example, p, lazy, "too large", lazy["counts"]["subcubes"], what)
            )
            continue
        full = res["full_median"] = median_run(res["full"]["runs"])
        if lazy["exchanges"] != full["exchanges"] or lazy["status"] != full["status"]:
            mismatches.append(
                f"{example} p={p}: lazy {lazy['exchanges']} vs full {full['exchanges']}"
            )
        res["ratio_total"], lg, fg = _full_vs_lazy(full, lazy)
        res["ratio_graph_search"] = ratio(fg, lg)
        edges = f"{full['counts']['graph_edges']:,} edges"
        subcubes = full["counts"]["subcubes"]
        rows.append(_arrangement_row(example, p, lazy, full["exchanges"], subcubes, edges, full))
    spec = {"kind": "case", "example": "paper", "mode": 5, "repeats": 1}
    res = arr["paper/p=5"] = spawn(spec, args.timeout)
    if res["ok"]:
        r = res["runs"][0]
        rows.append(
            _arrangement_row("paper", 5, r, "not built", r["counts"]["subcubes"], "(counted only)")
        )
    else:
        rows.append(error_row("paper", 5, res=res))
    arr["mismatches"] = mismatches
    notes = [
        "lazy = implicit search (default); full = every cube split along every crossing",
        "plane plus the networkx graph (PlanOptions(arrangement='full')). 'graph' shows the",
        "full graph's edges, or the counted size that made ProblemTooLarge refuse it.",
        "x = full_s / lazy_s; g+s = graph + search seconds (cells and cubes are shared).",
        "Exchanges lazy vs full: "
        + ("all equal" if not mismatches else "DIFFER: " + "; ".join(mismatches)),
    ]
    header = ["example", "p", "status", "exch_lazy", "exch_full", "subcubes", "graph"]
    header += ["lazy_s", "full_s", "x", "lazy_g+s", "full_g+s"]
    emit(table("4d. Arrangement: full sub-cube graph vs implicit search", header, rows, notes), out)


def section_parallel(args, data, out):
    rows = []
    par = naive_results(data)["parallel"] = {}
    modes = ["auto"] if args.quick else [10, "auto"]
    runs = [("winding60", mode, False, 1) for mode in modes]
    runs += [
        (name, mode, True, args.repeat)
        for name in cases.FORCED_PARALLEL_EXAMPLES
        for mode in (10, "auto")
    ]
    for example, mode, force, repeats in runs:
        spec = {"kind": "parallel", "example": example, "mode": mode, "force": force}
        label = f"{example} p={mode}" + (" (forced)" if force else "")
        res = par[label] = spawn({**spec, "repeats": repeats}, args.timeout)
        if not res["ok"]:
            rows.append(error_row(label, res=res))
            continue
        d, q = res["serial"], res["default"]
        res["ratio_total"] = ratio(q["seconds"]["total"], d["seconds"]["total"])
        res["ratio_work_phase"] = ratio(q["work_phase_s"], d["work_phase_s"])
        for name, r in (("in this process", d), ("2 forked", q)):
            rows.append(
                [
                    label,
                    name,
                    r["workers"],
                    r["status"],
                    r["exchanges"],
                    r["work_phase_s"],
                    r["work_unit_seconds"],
                    r["seconds"]["total"],
                    ratio(r["work_phase_s"], d["work_phase_s"]),
                    ratio(r["seconds"]["total"], d["seconds"]["total"]),
                ]
            )
        if d["exchanges"] != q["exchanges"]:
            rows.append([label, "EXCHANGES DIFFER"])
    notes = [
        "One warm process per row pair: PlanOptions(workers=1) vs workers=2 (forked, pool",
        "start-up included); winding60 one run each, the others best of the repeats.",
        "'(forced)' rows are below service.local_fanout.PARALLEL_MIN_WORK, where the CLI would not",
        "fork by default; it was set to 1e-9 s to measure what forking would do there.",
        "work_s = cells + cubes stages (the cell work units, the part that runs in",
        "parallel; in auto mode 'cubes' also holds the grid, which does not);",
        "unit_sum = the units' own seconds summed (a forked unit_sum well above the serial",
        "one means the workers shared a core). x = / in-process.",
        f"Load average at the start of the run: {loads_text(args.load_start)}.",
    ]
    if args.quick:
        notes.append("--quick: p=10 skipped.")
    header = ["case", "path", "workers", "status", "exch"]
    header += ["work_s", "unit_sum_s", "total_s", "x work", "x total"]
    emit(table("4e. Parallel cells: in this process vs forked workers", header, rows, notes), out)


def section_search(args, data, out):
    rows = []
    searches = naive_results(data)["search"] = {}
    for name, p in cases.SEARCH_CASES:
        spec = {"kind": "search", "example": name, "p": p, "repeats": args.repeat}
        res = searches[f"{name}/p={p}"] = spawn(spec, args.timeout)
        if not res["ok"]:
            rows.append(error_row(name, p, res=res))
            continue
        res["speedup"] = ratio(res["naive_s"], res["project_s"])
        rows.append(
            [
                name,
                p,
                res["naive_exchanges"],
                res["project_exchanges"],
                res["naive_states"],
                res["project_states"],
                res["naive_s"],
                res["project_s"],
                res["speedup"],
            ]
        )
    notes = [
        "The search stage alone on the same cubes (median of the repeats). naive = the",
        "previous search (benchmarks/naive_search.py): whole 3-D states, every limb lifted,",
        "dominance group by group; project = pcg.search: half-states, one-dimensional",
        "dominance on integer ranks. x = naive_s / project_s.",
    ]
    header = [
        "example",
        "p",
        "exch_naive",
        "exch_project",
        "states_naive",
        "states_project",
        "naive_s",
        "project_s",
        "x",
    ]
    emit(table("4g. Search: 3-D states vs half-states", header, rows, notes), out)


SECTIONS = {"4d": section_arrangement, "4e": section_parallel, "4g": section_search}
