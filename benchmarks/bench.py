"""Benchmark of the PCG planner: pipeline cases, whole-process CLI times, scaling, and ratios to
the naive paths the project replaced. Run from the repository root:

    .venv/bin/python benchmarks/bench.py [--quick] [--repeat N]

Prints plain-text tables and writes the same data to benchmarks/results.json. Every case runs in
its own subprocess (``--worker SPEC``), so a failing or hanging case is reported in its row and
the run goes on; each case's peak memory is its process's ru_maxrss and the sampled
proportional set size of it with its forked workers. See README.md.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "pcg" / "examples"
RESULTS = Path(__file__).resolve().parent / "results.json"
STAGES = ("cells", "cubes", "graph", "search", "widen", "total")
COUNTS = ("cells", "convex_sets", "cubes", "subcubes", "graph_nodes", "graph_edges")
RESULT_TAG = "BENCH-RESULT:"

# Targets of the brief.
TARGET_CLI_P10 = 4.0
TARGET_CLI_AUTO = 5.0
TARGET_INPROCESS_P10 = 2.0
TARGET_SCALING = 12.0
TARGET_MEMORY_MB = 1024.0


# --------------------------------------------------------------------------------------------
# Helpers shared by the workers
# --------------------------------------------------------------------------------------------


def load_input(name: str, mode, **options):
    """The packaged example ``name`` as a PlanInput with cubes_per_cell = mode."""
    import numpy as np

    from pcg.model import PlanInput, PlanOptions

    doc = json.loads((EXAMPLES / f"{name}.json").read_text(encoding="utf-8"))
    walls = np.array([[w["start"], w["end"]] for w in doc["tunnel"]["walls"]], float)
    return PlanInput(
        walls=walls,
        friction=float(doc["friction"]),
        robot_radius=float(doc["robot_radius"]),
        start=np.array(doc["start"], float),
        target=np.array(doc["target"], float),
        cubes_per_cell=mode,
        options=PlanOptions(**options),
    )


def warm(mode) -> None:
    """Import everything and compile the cube program a mode uses (untimed), on the small
    straight example, so the timed runs measure a warm process."""
    from pcg.pipeline import plan

    plan(load_input("straight", mode))


def run_plan(inp, mapper=None) -> dict:
    from pcg.pipeline import plan

    t0 = time.perf_counter()
    out = plan(inp, mapper=mapper)
    wall = time.perf_counter() - t0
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


def maxrss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def children_maxrss_mb() -> float:
    """The largest peak of any (forked cell worker) child process so far."""
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0


def canonical_sets(name: str):
    """The non-empty sets of the sorted wall triples (what pcg.fanout solves)."""
    from pcg.cells import FeasibleSet, candidate_triples, set_bounds
    from pcg.constraints import cell_constraints
    from pcg.tunnel import build_tunnel

    inp = load_input(name, 5)
    tunnel = build_tunnel(inp.walls)
    radius, mu = inp.robot_radius, inp.friction
    sets = []
    for triple in candidate_triples(tunnel, radius):
        cell = cell_constraints(tunnel, triple, mu)
        for o in range(3):
            box = set_bounds(tunnel, cell, o, radius)
            if box is not None:
                sets.append(FeasibleSet(cell, o, -1, (0, 1, 2), box[0], box[1]))
    return inp, tunnel, sets


# --------------------------------------------------------------------------------------------
# Workers (each runs in its own process)
# --------------------------------------------------------------------------------------------


def work_case(spec: dict) -> dict:
    """Section 1: one example and mode, ``repeats`` runs in a warm process."""
    mode = spec["mode"]
    warm(mode)
    inp = load_input(spec["example"], mode, **spec.get("options", {}))
    runs = [run_plan(inp) for _ in range(spec["repeats"])]
    return {"runs": runs, "maxrss_mb": maxrss_mb(), "child_maxrss_mb": children_maxrss_mb()}


def work_cubeprog(spec: dict) -> dict:
    """4a: fresh cvxpy program per set vs the compiled parametrised program, same sets."""
    import numpy as np

    import pcg.cubes as cubes

    p, repeats = spec["p"], spec["repeats"]
    inp, tunnel, sets = canonical_sets(spec["example"])
    radius = inp.robot_radius
    compiled = cubes.cube_program

    def solve_all():
        t0 = time.perf_counter()
        res = [cubes.solve_cubes(tunnel, f, radius, p) for f in sets]
        return time.perf_counter() - t0, res

    compiled.cache_clear()
    first, res_compiled = solve_all()  # includes building and compiling the program once
    warm_times = [solve_all()[0] for _ in range(repeats)]
    naive_times = []
    try:
        cubes.cube_program = lambda q: compiled.__wrapped__(q)
        for _ in range(max(1, min(repeats, spec.get("naive_repeats", repeats)))):
            t, res_naive = solve_all()
            naive_times.append(t)
    finally:
        cubes.cube_program = compiled
    diff = 0.0
    same_counts = True
    for (a_lo, a_hi), (b_lo, b_hi) in zip(res_compiled, res_naive, strict=True):
        if a_lo.shape != b_lo.shape:
            same_counts = False
            continue
        if a_lo.size:
            diff = max(diff, float(np.max(np.abs(a_lo - b_lo))), float(np.max(np.abs(a_hi - b_hi))))
    return {
        "sets": len(sets),
        "p": p,
        "cubes": int(sum(lo.shape[0] for lo, _ in res_compiled)),
        "compiled_first_s": first,
        "compiled_s": statistics.median(warm_times),
        "naive_s": statistics.median(naive_times),
        "max_bound_difference": diff,
        "same_cube_counts": same_counts,
    }


def _naive_nonempty(tunnel, cell, orientation, radius) -> str:
    """Exact conic feasibility of one set, built fresh: 'nonempty', 'empty' or the status."""
    import cvxpy as cp

    from pcg.constraints import EQUILIBRIUM_MARGIN

    rows = cell.set_rows(orientation)
    s = cp.Variable(3)
    z = cp.Variable(2)
    cons = [
        rows[:, :3] @ s + rows[:, 3] <= -EQUILIBRIUM_MARGIN * radius,
        s >= cell.lower,
        s <= cell.upper,
    ]
    for limb, wall in enumerate(cell.walls):
        base = tunnel.start[wall] - tunnel.offset[wall] * tunnel.tangent[wall]
        point = base + s[limb] * tunnel.tangent[wall]
        cons.append(cp.norm(point - z, 2) <= radius)
    prob = cp.Problem(cp.Minimize(0), cons)
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.SolverError as exc:
        return f"error: {exc}"
    if prob.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        return "nonempty"
    if prob.status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
        return "empty"
    return str(prob.status)


def work_emptiness(spec: dict) -> dict:
    """4b: every (i, j, k) x 3 orientations with an exact conic program vs the project's path."""
    from pcg.cells import candidate_triples, set_bounds
    from pcg.constraints import cell_constraints
    from pcg.tunnel import build_tunnel

    inp = load_input(spec["example"], 5)
    tunnel = build_tunnel(inp.walls)
    radius, mu = inp.robot_radius, inp.friction
    n = tunnel.n_walls
    warm_cell = cell_constraints(tunnel, (0, 1, 2), mu)
    _naive_nonempty(tunnel, warm_cell, 0, radius)  # import and first-call costs, untimed

    t0 = time.perf_counter()
    naive = {}
    for walls in itertools.product(range(n), repeat=3):
        cell = cell_constraints(tunnel, walls, mu)
        for o in range(3):
            naive[(walls, o)] = _naive_nonempty(tunnel, cell, o, radius)
    naive_s = time.perf_counter() - t0

    project_times = []
    for _ in range(spec["repeats"]):
        t0 = time.perf_counter()
        canonical = []
        triples = candidate_triples(tunnel, radius)
        for triple in triples:
            cell = cell_constraints(tunnel, triple, mu)
            for o in range(3):
                if set_bounds(tunnel, cell, o, radius) is not None:
                    canonical.append((triple, o))
        project_times.append(time.perf_counter() - t0)
    # The ordered cells' sets the canonical ones stand for (as pcg.fanout.expand permutes them).
    project = set()
    for triple, o in canonical:
        for perm in itertools.permutations(range(3)):
            project.add((tuple(triple[perm[l]] for l in range(3)), perm.index(o)))
    naive_yes = {k for k, v in naive.items() if v == "nonempty"}
    other = {f"{k}": v for k, v in naive.items() if v not in ("nonempty", "empty")}
    canonical_naive = {(w, o) for w, o in naive_yes if list(w) == sorted(w)}
    return {
        "walls": n,
        "naive_problems": len(naive),
        "naive_s": naive_s,
        "naive_nonempty": len(naive_yes),
        "naive_nonempty_sorted": len(canonical_naive),
        "naive_unclear": other,
        "project_triples": len(triples),
        "project_s": statistics.median(project_times),
        "project_nonempty": len(project),
        "project_nonempty_sorted": len(canonical),
        "only_project": sorted(f"{w}/o{o}" for w, o in project - naive_yes),
        "only_naive": sorted(f"{w}/o{o}" for w, o in naive_yes - project),
    }


def work_symmetry(spec: dict) -> dict:
    """4c: cube programs for every permuted set vs only the sorted triples' sets."""
    import numpy as np

    from pcg.cubes import solve_cubes
    from pcg.fanout import SetSolution, expand

    p, repeats = spec["p"], spec["repeats"]
    inp, tunnel, sets = canonical_sets(spec["example"])
    radius = inp.robot_radius
    sols = [
        SetSolution(
            f.cell.walls, f.orientation, f.lower, f.upper, np.empty((0, 3)), np.empty((0, 3))
        )
        for f in sets
    ]
    all_sets, _ = expand(tunnel, inp.friction, sols)
    solve_cubes(tunnel, sets[0], radius, p)  # compile once, untimed

    def timed(group):
        t0 = time.perf_counter()
        res = [solve_cubes(tunnel, f, radius, p) for f in group]
        return time.perf_counter() - t0, res

    sorted_runs = [timed(sets) for _ in range(repeats)]
    all_runs = [timed(all_sets) for _ in range(repeats)]

    def volume(res):
        return float(sum(np.prod(hi - lo, axis=1).sum() for lo, hi in res))

    res_sorted, res_all = sorted_runs[0][1], all_runs[0][1]
    # Volume the sorted path hands out to all cells (each canonical set's cubes, once per cell).
    perm_volume = sum(volume([res_sorted[s.canonical]]) for s in all_sets)
    return {
        "p": p,
        "sorted_sets": len(sets),
        "all_sets": len(all_sets),
        "sorted_cubes": int(sum(lo.shape[0] for lo, _ in res_sorted)),
        "all_cubes": int(sum(lo.shape[0] for lo, _ in res_all)),
        "cubes_after_expand": int(sum(res_sorted[s.canonical][0].shape[0] for s in all_sets)),
        "sorted_s": statistics.median(t for t, _ in sorted_runs),
        "all_s": statistics.median(t for t, _ in all_runs),
        "volume_all": volume(res_all),
        "volume_expanded": perm_volume,
    }


def work_arrangement(spec: dict) -> dict:
    """4d: full arrangement + networkx graph vs the implicit search, same cubes."""
    from pcg.errors import ProblemTooLarge

    p = spec["p"]
    warm(p)
    out = {}
    for arrangement in spec["arrangements"]:
        inp = load_input(spec["example"], p, arrangement=arrangement)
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


def _tiny_call(p: int):
    """A small work unit for warming pool workers (imports, cube program compile)."""
    from pcg.cells import candidate_triples
    from pcg.fanout import solve_triples
    from pcg.tunnel import build_tunnel

    inp = load_input("straight", 5)
    triples = candidate_triples(build_tunnel(inp.walls), inp.robot_radius)
    return solve_triples, (inp.walls, inp.friction, inp.robot_radius, triples[:1], p)


def work_parallel(spec: dict) -> dict:
    """4e: cell work units in this process (workers = 1) vs the default (forked processes, one
    per CPU, for tunnels this large). Records the wall time of the work-unit phase (cells +
    cubes stages) and the units' own seconds summed: when the forked sum is about twice the
    serial one, the workers were fighting for one free core."""
    import pcg.parallel

    mode = spec["mode"]
    warm(mode)
    if spec.get("force"):  # below the size where the planner would fork: what forking costs
        pcg.parallel.PARALLEL_MIN_WORK = 1e-9
    serial, default = [], []
    for _ in range(spec["repeats"]):
        serial.append(run_plan(load_input(spec["example"], mode, workers=1)))
        default.append(run_plan(load_input(spec["example"], mode, workers=2)))
    serial, default = (min(runs, key=lambda r: r["seconds"]["total"]) for runs in (serial, default))
    for r in (serial, default):
        r["work_phase_s"] = r["seconds"]["cells"] + r["seconds"]["cubes"]
    return {
        "serial": serial,
        "default": default,
        "load": os.getloadavg(),
        "maxrss_mb": maxrss_mb(),
    }


def work_series(spec: dict) -> dict:
    """3b: winding tunnels of one family (pcg.examples.generate.winding_centre, seed 0) with
    more and more walls, each planned in this warm process."""
    sys.path.insert(0, str(ROOT / "tests"))
    import tunnels

    from pcg.cells import candidate_triples
    from pcg.examples.generate import winding_centre
    from pcg.tunnel import build_tunnel
    from schemas.convert import request_to_input
    from schemas.request import PlanRequest

    mode = spec["mode"]
    warm(mode)
    rows = []
    for segments in spec["segments"]:
        req = tunnels.corridor(*winding_centre(segments, seed=0), cubes_per_cell=mode)
        if req is None:
            rows.append({"segments": segments, "error": "no start or target posture"})
            continue
        inp = request_to_input(PlanRequest.model_validate(req), workers=spec["workers"])
        runs = [run_plan(inp) for _ in range(spec["repeats"])]
        best = median_run(runs)
        best["walls"] = len(req["tunnel"]["walls"])
        best["triples"] = len(candidate_triples(build_tunnel(inp.walls), inp.robot_radius))
        best["segments"] = segments
        rows.append(best)
    return {"rows": rows, "maxrss_mb": maxrss_mb()}


def _lp_box_linprog(a_ub, b_ub, lower, upper):
    """The naive reach bounds: scipy.optimize.linprog from scratch for each of six objectives."""
    import numpy as np
    from scipy.optimize import linprog

    bounds = [(lo, hi) for lo, hi in zip(lower, upper, strict=True)]
    bounds += [(None, None)] * (a_ub.shape[1] - 3)
    found = np.empty((2, 3))
    for axis in range(3):
        for side, sign in enumerate((1.0, -1.0)):
            cost = np.zeros(a_ub.shape[1])
            cost[axis] = sign
            res = linprog(cost, A_ub=a_ub, b_ub=b_ub, bounds=bounds, method="highs")
            if res.status != 0:
                return None
            found[side, axis] = res.x[axis]
    return found[0], found[1]


def work_reach_lps(spec: dict) -> dict:
    """4f: the reach-bound LPs of every set, via linprog per objective vs one HiGHS model."""
    import numpy as np

    import pcg.cells as cells
    from pcg.constraints import cell_constraints
    from pcg.tunnel import build_tunnel

    inp = load_input(spec["example"], 5)
    tunnel = build_tunnel(inp.walls)
    radius, mu = inp.robot_radius, inp.friction
    work = [
        (cell_constraints(tunnel, t, mu), o)
        for t in cells.candidate_triples(tunnel, radius)
        for o in range(3)
    ]
    calls = []
    project_lp = cells._lp_box

    def counting(*a):
        calls.append(1)
        return project_lp(*a)

    def run(lp_box):
        cells._lp_box = lp_box
        try:
            t0 = time.perf_counter()
            boxes = [cells.set_bounds(tunnel, cell, o, radius) for cell, o in work]
            return time.perf_counter() - t0, boxes
        finally:
            cells._lp_box = project_lp

    run(counting)
    naive_s, naive = min((run(_lp_box_linprog) for _ in range(spec["repeats"])), key=lambda r: r[0])
    project_s, project = min((run(project_lp) for _ in range(spec["repeats"])), key=lambda r: r[0])
    same_empty = all((a is None) == (b is None) for a, b in zip(naive, project, strict=True))
    diff = max(
        (
            float(np.max(np.abs(np.concatenate(a) - np.concatenate(b))))
            for a, b in zip(naive, project, strict=True)
            if a is not None and b is not None
        ),
        default=0.0,
    )
    return {
        "sets_examined": len(work),
        "lp_sets": len(calls),
        "nonempty": sum(b is not None for b in project),
        "naive_s": naive_s,
        "project_s": project_s,
        "same_emptiness": same_empty,
        "max_bound_difference": diff,
        "maxrss_mb": maxrss_mb(),
    }


def work_search(spec: dict) -> dict:
    """4g: the previous 3-D state search (benchmarks/naive_search.py) vs pcg.search on the same
    cubes (the literal lazy mode's search stage)."""
    import naive_search

    import pcg.pipeline as pipeline

    captured = {}
    project_search = pipeline.search_boxes

    def capture(*a, **k):
        captured["args"] = (a, k)
        return project_search(*a, **k)

    pipeline.search_boxes = capture
    try:
        pipeline.plan(load_input(spec["example"], spec["p"], workers=1))
    finally:
        pipeline.search_boxes = project_search
    a, k = captured["args"]
    project_runs, naive_runs = [], []
    for _ in range(spec["repeats"]):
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


WORKERS = {
    "case": work_case,
    "cubeprog": work_cubeprog,
    "emptiness": work_emptiness,
    "symmetry": work_symmetry,
    "arrangement": work_arrangement,
    "parallel": work_parallel,
    "reach_lps": work_reach_lps,
    "series": work_series,
    "search": work_search,
}


def worker_main(spec_text: str) -> int:
    spec = json.loads(spec_text)
    try:
        result = {"ok": True, **WORKERS[spec["kind"]](spec)}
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
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", json.dumps(spec)]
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


# --------------------------------------------------------------------------------------------
# Formatting
# --------------------------------------------------------------------------------------------


def fmt(v, digits=3) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if v != v:
            return "-"
        return f"{v:.{digits}f}"
    if isinstance(v, int):
        return f"{v:,}"
    return str(v)


def table(title: str, header: list[str], rows: list[list], notes: list[str] = ()) -> str:
    cells = [[fmt(c) for c in r] for r in rows]
    widths = [
        max([len(h), *(len(r[i]) for r in cells if i < len(r))]) for i, h in enumerate(header)
    ]
    lines = [title, "=" * len(title)]
    lines.append("  ".join(h.rjust(w) for h, w in zip(header, widths, strict=True)))
    lines.append("  ".join("-" * w for w in widths))
    for r in cells:
        if len(r) < len(header):  # an error row: the message spans the rest
            lines.append("  ".join(c.rjust(w) for c, w in zip(r, widths, strict=False)))
        else:
            lines.append("  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)))
    lines.extend(notes)
    return "\n".join(lines) + "\n"


def emit(text: str, out: list[str]) -> None:
    out.append(text)
    print(text, flush=True)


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


def data_load(args) -> str:
    return ", ".join(f"{v:.2f}" for v in args.load_start)


def ratio(a, b):
    if a is None or b is None or b <= 0:
        return None
    return a / b


# --------------------------------------------------------------------------------------------
# Sections
# --------------------------------------------------------------------------------------------


def section_cases(args, data, out):
    examples = ["straight", "paper", "bend", "winding60"]
    modes = [5, 10, "auto"]
    rows, results = [], {}
    for example in examples:
        for mode in modes:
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
                rows.append([example, str(mode), "ERROR " + res["error"]])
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


def section_cli(args, data, out):
    doc = json.loads((EXAMPLES / "paper.json").read_text(encoding="utf-8"))
    pcg = ROOT / ".venv" / "bin" / "pcg"
    cmd_base = [str(pcg)] if pcg.exists() else [sys.executable, "-m", "service.cli"]
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        files = {}
        for mode in (10, "auto"):
            doc["cubes_per_cell"] = mode
            files[mode] = Path(tmp) / f"paper_p{mode}.json"
            files[mode].write_text(json.dumps(doc), encoding="utf-8")
            results[mode] = {"times": [], "codes": [], "exchanges": None, "error": None}
        repeats = max(1, args.cli_repeat)
        for _ in range(repeats):
            for mode in (10, "auto"):  # interleaved, to spread the machine's noise
                target = Path(tmp) / "out.json"
                cmd = [*cmd_base, "plan", str(files[mode]), "-o", str(target)]
                t0 = time.perf_counter()
                try:
                    proc = subprocess.run(
                        cmd, cwd=ROOT, capture_output=True, text=True, timeout=args.timeout
                    )
                except subprocess.TimeoutExpired:
                    results[mode]["error"] = "timed out"
                    continue
                results[mode]["times"].append(time.perf_counter() - t0)
                results[mode]["codes"].append(proc.returncode)
                if proc.returncode in (0, 3) and target.exists():
                    plan_doc = json.loads(target.read_text(encoding="utf-8"))
                    results[mode]["exchanges"] = plan_doc.get("exchanges")
                    results[mode]["status"] = plan_doc.get("status")
                elif proc.returncode not in (0, 3):
                    results[mode]["error"] = proc.stderr.strip()[-300:]
    rows = []
    inproc = data["cases"].get("paper/p=10", {})
    for mode, target in ((10, TARGET_CLI_P10), ("auto", TARGET_CLI_AUTO)):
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
        "interpreter start-up and imports, runs interleaved. Exit 3 = no path found.",
        "In-process row: section 1's median stats.seconds.total (warm process).",
    ]
    emit(table("2. Whole-process CLI time (paper example)", header, rows, notes), out)
    data["cli"] = {str(k): v for k, v in results.items()}


def section_scaling(args, data, out):
    cases = data["cases"]
    rows, res = [], {}
    for mode in (5, 10, "auto"):
        w, p = cases.get(f"winding60/p={mode}", {}), cases.get(f"paper/p={mode}", {})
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
        cases[k]["peak_mb"] for k in cases if k.startswith("winding60/") and "peak_mb" in cases[k]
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
    series_rows, series = [], {}
    for mode, workers in ((10, 1), (10, 0), ("auto", 0)):
        spec = {
            "kind": "series",
            "mode": mode,
            "workers": workers,
            "segments": [3, 6, 12, 24, 30],
            "repeats": args.winding_repeat,
        }
        got = spawn(spec, args.timeout)
        label = f"p={mode}, workers={workers or 'default'}"
        series[label] = got
        if not got["ok"]:
            series_rows.append([label, "ERROR " + got["error"]])
            continue
        base = next((r for r in got["rows"] if "error" not in r), None)
        for r in got["rows"]:
            if "error" in r:
                series_rows.append([label, r["segments"] * 2, "ERROR " + r["error"]])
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


def section_naive(args, data, out):
    naive = {}
    # 4a
    res = spawn(
        {
            "kind": "cubeprog",
            "example": "paper",
            "p": 5,
            "repeats": args.repeat,
            "naive_repeats": 1 if args.quick else args.repeat,
        },
        args.timeout,
    )
    naive["cube_programs"] = res
    if res["ok"]:
        n = res["sets"]
        rows = [
            ["fresh cvxpy problem per set", res["naive_s"], 1000 * res["naive_s"] / n, 1.0],
            [
                "compiled program, re-solved",
                res["compiled_s"],
                1000 * res["compiled_s"] / n,
                ratio(res["compiled_s"], res["naive_s"]),
            ],
            [
                "  same, first pass incl. compile",
                res["compiled_first_s"],
                1000 * res["compiled_first_s"] / n,
                ratio(res["compiled_first_s"], res["naive_s"]),
            ],
        ]
        res["speedup"] = ratio(res["naive_s"], res["compiled_s"])
        notes = [
            f"{n} canonical sets of the paper example, p = {res['p']}, Clarabel, cubes "
            f"{res['cubes']:,}; naive / compiled = {res['speedup']:.1f}x.",
            f"Same cubes from both paths: counts equal = {fmt(res['same_cube_counts'])}, "
            f"largest bound difference {res['max_bound_difference']:.2e}.",
        ]
    else:
        rows, notes = [["ERROR " + res["error"]]], []
    emit(
        table(
            "4a. Cube programs: fresh build vs compiled (paper, p=5)",
            ["path", "total_s", "ms_per_program", "x naive"],
            rows,
            notes,
        ),
        out,
    )
    # 4b
    res = spawn({"kind": "emptiness", "example": "paper", "repeats": args.repeat}, args.timeout)
    naive["cell_emptiness"] = res
    if res["ok"]:
        res["speedup"] = ratio(res["naive_s"], res["project_s"])
        rows = [
            [
                f"naive: n^3 x 3 exact conic ({res['naive_problems']} programs)",
                res["naive_s"],
                res["naive_nonempty"],
                res["naive_nonempty_sorted"],
                1.0,
            ],
            [
                f"project: candidate_triples ({res['project_triples']}) + set_bounds",
                res["project_s"],
                res["project_nonempty"],
                res["project_nonempty_sorted"],
                ratio(res["project_s"], res["naive_s"]),
            ],
        ]
        notes = [
            f"naive / project = {res['speedup']:.0f}x. 'nonempty' counts sets of all",
            "ordered cells (the project's sorted-triple sets expanded over the limb",
            "permutations); 'sorted' counts sets of sorted triples only.",
            f"Only the project (LP outer approximation) finds: {res['only_project'] or 'none'}",
            f"Only the exact check finds: {res['only_naive'] or 'none'}",
            f"Unclear solver statuses: {res['naive_unclear'] or 'none'}",
        ]
    else:
        rows, notes = [["ERROR " + res["error"]]], []
    emit(
        table(
            "4b. Cell emptiness: naive exact check vs project (paper)",
            ["path", "seconds", "nonempty", "sorted", "x naive"],
            rows,
            notes,
        ),
        out,
    )
    # 4c
    res = spawn(
        {"kind": "symmetry", "example": "paper", "p": 5, "repeats": args.repeat}, args.timeout
    )
    naive["symmetry"] = res
    if res["ok"]:
        res["speedup"] = ratio(res["all_s"], res["sorted_s"])
        rows = [
            [
                "every set (all permutations)",
                res["all_sets"],
                res["all_cubes"],
                res["all_s"],
                res["volume_all"],
                1.0,
            ],
            [
                "sorted triples only (pcg.fanout)",
                res["sorted_sets"],
                res["sorted_cubes"],
                res["sorted_s"],
                res["volume_expanded"],
                ratio(res["sorted_s"], res["all_s"]),
            ],
        ]
        notes = [
            f"all / sorted = {res['speedup']:.1f}x. The sorted path's cubes, permuted into "
            f"every cell, give {res['cubes_after_expand']:,} cubes;",
            "'volume' sums cube volumes over all cells (sorted path: after permuting), so",
            "the two rows should agree up to solver tolerance and separation-axis ties.",
        ]
    else:
        rows, notes = [["ERROR " + res["error"]]], []
    emit(
        table(
            "4c. Symmetry: cube programs for all sets vs sorted triples (paper, p=5)",
            ["path", "sets", "cubes", "seconds", "volume", "x all"],
            rows,
            notes,
        ),
        out,
    )
    # 4d
    rows, arr = [], {}
    mismatches = []
    for example, p in (("straight", 3), ("straight", 5), ("straight", 10), ("bend", 3)):
        res = spawn(
            {
                "kind": "arrangement",
                "example": example,
                "p": p,
                "arrangements": ["lazy", "full"],
                "repeats": args.repeat,
            },
            args.timeout,
        )
        arr[f"{example}/p={p}"] = res
        if not res["ok"]:
            rows.append([example, p, "ERROR " + res["error"]])
            continue
        lazy = median_run(res["lazy"]["runs"])
        res["lazy_median"] = lazy
        if "too_large" in res["full"]:
            tl = res["full"]["too_large"]
            rows.append(
                [
                    example,
                    p,
                    lazy["status"],
                    lazy["exchanges"],
                    "too large",
                    lazy["counts"]["subcubes"],
                    f"{tl['what'].split()[-1]}: {tl['size']:,}",
                    lazy["seconds"]["total"],
                    None,
                    None,
                    None,
                    None,
                ]
            )
            continue
        full = median_run(res["full"]["runs"])
        res["full_median"] = full
        same = lazy["exchanges"] == full["exchanges"] and lazy["status"] == full["status"]
        if not same:
            mismatches.append(
                f"{example} p={p}: lazy {lazy['exchanges']} vs full {full['exchanges']}"
            )
        lg = (lazy["seconds"]["graph"] or 0) + (lazy["seconds"]["search"] or 0)
        fg = (full["seconds"]["graph"] or 0) + (full["seconds"]["search"] or 0)
        res["ratio_total"] = ratio(full["seconds"]["total"], lazy["seconds"]["total"])
        res["ratio_graph_search"] = ratio(fg, lg)
        rows.append(
            [
                example,
                p,
                lazy["status"],
                lazy["exchanges"],
                full["exchanges"],
                full["counts"]["subcubes"],
                f"{full['counts']['graph_edges']:,} edges",
                lazy["seconds"]["total"],
                full["seconds"]["total"],
                res["ratio_total"],
                lg,
                fg,
            ]
        )
    res = spawn({"kind": "case", "example": "paper", "mode": 5, "repeats": 1}, args.timeout)
    arr["paper/p=5"] = res
    if res["ok"]:
        r = res["runs"][0]
        rows.append(
            [
                "paper",
                5,
                r["status"],
                r["exchanges"],
                "not built",
                r["counts"]["subcubes"],
                "(counted only)",
                r["seconds"]["total"],
                None,
                None,
                None,
                None,
            ]
        )
    else:
        rows.append(["paper", 5, "ERROR " + res["error"]])
    arr["mismatches"] = mismatches
    notes = [
        "lazy = implicit search (default); full = every cube split along every crossing",
        "plane plus the networkx graph (PlanOptions(arrangement='full')). 'graph' shows the",
        "full graph's edges, or the counted size that made ProblemTooLarge refuse it.",
        "x = full_s / lazy_s; g+s = graph + search seconds (cells and cubes are shared).",
        "Exchanges lazy vs full: "
        + ("all equal" if not mismatches else "DIFFER: " + "; ".join(mismatches)),
    ]
    emit(
        table(
            "4d. Arrangement: full sub-cube graph vs implicit search",
            [
                "example",
                "p",
                "status",
                "exch_lazy",
                "exch_full",
                "subcubes",
                "graph",
                "lazy_s",
                "full_s",
                "x",
                "lazy_g+s",
                "full_g+s",
            ],
            rows,
            notes,
        ),
        out,
    )
    naive["arrangement"] = arr
    # 4e
    rows, par = [], {}
    modes = ["auto"] if args.quick else [10, "auto"]
    cases = [("winding60", mode, False, 1) for mode in modes]
    cases += [
        (name, mode, True, args.repeat) for name in ("paper", "bend") for mode in (10, "auto")
    ]
    for example, mode, force, repeats in cases:
        spec = {"kind": "parallel", "example": example, "mode": mode, "force": force}
        res = spawn({**spec, "repeats": repeats}, args.timeout)
        label = f"{example} p={mode}" + (" (forced)" if force else "")
        par[label] = res
        if not res["ok"]:
            rows.append([label, "ERROR " + res["error"]])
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
        "'(forced)' rows are below pcg.parallel.PARALLEL_MIN_WORK, where the planner would not",
        "fork by default; it was set to 1e-9 s to measure what forking would do there.",
        "work_s = cells + cubes stages (the cell work units, the part that runs in",
        "parallel; in auto mode 'cubes' also holds the grid, which does not);",
        "unit_sum = the units' own seconds summed (a forked unit_sum well above the serial",
        "one means the workers shared a core). x = / in-process.",
        f"Load average at the start of the run: {data_load(args)}.",
    ]
    if args.quick:
        notes.append("--quick: p=10 skipped.")
    emit(
        table(
            "4e. Parallel cells: in this process vs forked workers",
            [
                "case",
                "path",
                "workers",
                "status",
                "exch",
                "work_s",
                "unit_sum_s",
                "total_s",
                "x work",
                "x total",
            ],
            rows,
            notes,
        ),
        out,
    )
    # 4f
    res = spawn({"kind": "reach_lps", "example": "winding60", "repeats": args.repeat}, args.timeout)
    naive["reach_lps"] = res
    if res["ok"]:
        res["speedup"] = ratio(res["naive_s"], res["project_s"])
        rows = [
            ["scipy linprog per objective", res["naive_s"], 1.0],
            [
                "one HiGHS model, 6 objectives",
                res["project_s"],
                ratio(res["project_s"], res["naive_s"]),
            ],
        ]
        notes = [
            f"set_bounds on all {res['sets_examined']} sets of winding60's candidate triples;",
            f"{res['lp_sets']} pass the polygon tests and get the six reach-bound LPs,",
            f"{res['nonempty']} are non-empty. naive / project = {res['speedup']:.1f}x (best of",
            f"{args.repeat}). Same emptiness: {fmt(res['same_emptiness'])}; largest bound",
            f"difference {res['max_bound_difference']:.2e}.",
        ]
    else:
        rows, notes = [["ERROR " + res["error"]]], []
    emit(
        table(
            "4f. Reach-bound LPs: linprog vs one HiGHS model (winding60)",
            ["path", "seconds", "x naive"],
            rows,
            notes,
        ),
        out,
    )
    # 4g
    rows, searches = [], {}
    for name, p in (("bend", 10), ("winding60", 10)):
        res = spawn(
            {"kind": "search", "example": name, "p": p, "repeats": args.repeat}, args.timeout
        )
        searches[f"{name}/p={p}"] = res
        if not res["ok"]:
            rows.append([name, p, "ERROR " + res["error"]])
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
    naive["search"] = searches
    notes = [
        "The search stage alone on the same cubes (median of the repeats). naive = the",
        "previous search (benchmarks/naive_search.py): whole 3-D states, every limb lifted,",
        "dominance group by group; project = pcg.search: half-states, one-dimensional",
        "dominance on integer ranks. x = naive_s / project_s.",
    ]
    emit(
        table(
            "4g. Search: 3-D states vs half-states",
            [
                "example",
                "p",
                "exch_naive",
                "exch_project",
                "states_naive",
                "states_project",
                "naive_s",
                "project_s",
                "x",
            ],
            rows,
            notes,
        ),
        out,
    )
    naive["parallel"] = par
    data["naive"] = naive


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a couple of minutes")
    parser.add_argument("--repeat", type=int, default=None, help="repeats per case (default 3)")
    parser.add_argument("--timeout", type=float, default=None, help="seconds per case process")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        return worker_main(args.worker)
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
        f"load average (1, 5, 15 min) at start: {data_load(args)}\n",
        out,
    )
    for section in (section_cases, section_cli, section_scaling, section_naive):
        try:
            section(args, data, out)
        except Exception as exc:  # a broken section must not lose the others
            emit(
                f"{section.__name__} FAILED: {type(exc).__name__}: {exc}\n{traceback.format_exc()}",
                out,
            )
            data.setdefault("errors", {})[section.__name__] = str(exc)
        RESULTS.write_text(json.dumps(data, indent=1, default=str) + "\n", encoding="utf-8")
    data["meta"]["benchmark_seconds"] = time.perf_counter() - t0
    data["meta"]["loadavg_end"] = os.getloadavg()
    emit(
        f"load average (1, 5, 15 min) at end: "
        f"{', '.join(f'{v:.2f}' for v in data['meta']['loadavg_end'])}",
        out,
    )
    data["tables"] = "\n".join(out)
    RESULTS.write_text(json.dumps(data, indent=1, default=str) + "\n", encoding="utf-8")
    print(f"benchmark took {data['meta']['benchmark_seconds']:.0f} s; data in {RESULTS}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
