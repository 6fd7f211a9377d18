"""Sections 4a, 4b, 4c, 4f: the per-set work of the cells and cubes stages against the naive
paths it replaced (fresh cvxpy programs, exact emptiness checks, every limb permutation,
linprog per objective)."""

from __future__ import annotations

import itertools

from benchmarks import baselines, cases
from benchmarks.harness import maxrss_mb, median_seconds, replaced, spawn, timed
from benchmarks.report import emit, fmt, naive_results, ratio, result_table

# --------------------------------------------------------------------------------------------
# Workers (each runs in its own process)
# --------------------------------------------------------------------------------------------


def solve_sets(tunnel, sets, radius, p) -> list:
    """The cubes of every set, as pcg.cubes.solve_cubes finds them."""
    import pcg.cubes

    return [pcg.cubes.solve_cubes(tunnel, f, radius, p) for f in sets]


def work_cubeprog(spec: dict) -> dict:
    """4a: fresh cvxpy program per set vs the compiled parametrised program, same sets."""
    import numpy as np

    import pcg.cubes as cubes

    p, repeats = spec["p"], spec["repeats"]
    inp, tunnel, sets = cases.canonical_sets(spec["example"])

    def solve_all():
        return solve_sets(tunnel, sets, inp.robot_radius, p)

    compiled = cubes.cube_program
    compiled.cache_clear()
    first, res_compiled = timed(solve_all)  # includes building and compiling the program once
    compiled_s, _ = median_seconds(solve_all, repeats)
    naive_repeats = max(1, min(repeats, spec.get("naive_repeats", repeats)))
    with replaced(cubes, "cube_program", baselines.fresh_cube_program(compiled)):
        naive_s, naive_runs = median_seconds(solve_all, naive_repeats)
    res_naive = naive_runs[-1]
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
        "compiled_s": compiled_s,
        "naive_s": naive_s,
        "max_bound_difference": diff,
        "same_cube_counts": same_counts,
    }


def work_emptiness(spec: dict) -> dict:
    """4b: every (i, j, k) x 3 orientations with an exact conic program vs the project's path."""
    from pcg.cells import candidate_triples, set_bounds
    from pcg.constraints import cell_constraints
    from pcg.tunnel import build_tunnel

    inp = cases.load_input(spec["example"], 5)
    tunnel = build_tunnel(inp.walls)
    radius, mu = inp.robot_radius, inp.friction
    n = tunnel.n_walls
    warm_cell = cell_constraints(tunnel, (0, 1, 2), mu)
    baselines.exact_nonempty(tunnel, warm_cell, 0, radius)  # import and first-call costs, untimed

    def exact_all():
        found = {}
        for walls in itertools.product(range(n), repeat=3):
            cell = cell_constraints(tunnel, walls, mu)
            for o in range(3):
                found[(walls, o)] = baselines.exact_nonempty(tunnel, cell, o, radius)
        return found

    def project_path():
        canonical = []
        triples = candidate_triples(tunnel, radius)
        for triple in triples:
            cell = cell_constraints(tunnel, triple, mu)
            for o in range(3):
                if set_bounds(tunnel, cell, o, radius) is not None:
                    canonical.append((triple, o))
        return triples, canonical

    naive_s, naive = timed(exact_all)
    project_s, project_runs = median_seconds(project_path, spec["repeats"])
    triples, canonical = project_runs[-1]
    # The ordered cells' sets the canonical ones stand for (as pcg.fanout.permuted_sets
    # permutes them).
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
        "project_s": project_s,
        "project_nonempty": len(project),
        "project_nonempty_sorted": len(canonical),
        "only_project": sorted(f"{w}/o{o}" for w, o in project - naive_yes),
        "only_naive": sorted(f"{w}/o{o}" for w, o in naive_yes - project),
    }


def work_symmetry(spec: dict) -> dict:
    """4c: cube programs for every permuted set vs only the sorted triples' sets."""
    import numpy as np

    from pcg.fanout import SetSolution, permuted_sets

    p, repeats = spec["p"], spec["repeats"]
    inp, tunnel, sets = cases.canonical_sets(spec["example"])
    radius = inp.robot_radius
    sols = [
        SetSolution(
            f.cell.walls, f.orientation, f.lower, f.upper, np.empty((0, 3)), np.empty((0, 3))
        )
        for f in sets
    ]
    all_sets, _ = permuted_sets(tunnel, inp.friction, sols)
    solve_sets(tunnel, sets[:1], radius, p)  # compile once, untimed

    sorted_s, sorted_runs = median_seconds(lambda: solve_sets(tunnel, sets, radius, p), repeats)
    all_s, all_runs = median_seconds(lambda: solve_sets(tunnel, all_sets, radius, p), repeats)

    def volume(res):
        return float(sum(np.prod(hi - lo, axis=1).sum() for lo, hi in res))

    res_sorted, res_all = sorted_runs[0], all_runs[0]
    # Volume the sorted path hands out to all cells (each canonical set's cubes, once per cell).
    perm_volume = sum(volume([res_sorted[s.canonical]]) for s in all_sets)
    return {
        "p": p,
        "sorted_sets": len(sets),
        "all_sets": len(all_sets),
        "sorted_cubes": int(sum(lo.shape[0] for lo, _ in res_sorted)),
        "all_cubes": int(sum(lo.shape[0] for lo, _ in res_all)),
        "cubes_after_expand": int(sum(res_sorted[s.canonical][0].shape[0] for s in all_sets)),
        "sorted_s": sorted_s,
        "all_s": all_s,
        "volume_all": volume(res_all),
        "volume_expanded": perm_volume,
    }


def work_reach_lps(spec: dict) -> dict:
    """4f: the reach-bound LPs of every set, via linprog per objective vs one HiGHS model."""
    import numpy as np

    import pcg.cells as cells
    from pcg.constraints import cell_constraints
    from pcg.tunnel import build_tunnel

    inp = cases.load_input(spec["example"], 5)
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
        with replaced(cells, "_lp_box", lp_box):
            return timed(lambda: [cells.set_bounds(tunnel, cell, o, radius) for cell, o in work])

    run(counting)
    repeats = range(spec["repeats"])
    naive_s, naive = min((run(baselines.lp_box_linprog) for _ in repeats), key=lambda r: r[0])
    project_s, project = min((run(project_lp) for _ in repeats), key=lambda r: r[0])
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


WORKERS = {
    "cubeprog": work_cubeprog,
    "emptiness": work_emptiness,
    "symmetry": work_symmetry,
    "reach_lps": work_reach_lps,
}


# --------------------------------------------------------------------------------------------
# Sections
# --------------------------------------------------------------------------------------------


def _one_case(args, data, out, key: str, spec: dict, title: str, header: list[str], rows_and_notes):
    """Run one case, keep its result as ``data["naive"][key]`` and print its table
    (``rows_and_notes(res, args)`` when the case ran)."""
    res = naive_results(data)[key] = spawn(spec, args.timeout)
    emit(result_table(title, header, res, lambda res: rows_and_notes(res, args)), out)


def _cube_program_rows(res, args):
    """4a's rows and notes."""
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
    return rows, notes


def _emptiness_rows(res, args):
    """4b's rows and notes."""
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
    return rows, notes


def _symmetry_rows(res, args):
    """4c's rows and notes."""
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
    return rows, notes


def _reach_lp_rows(res, args):
    """4f's rows and notes (the repeats are in a note)."""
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
    return rows, notes


def section_cube_programs(args, data, out):
    spec = {
        "kind": "cubeprog",
        "example": "paper",
        "p": 5,
        "repeats": args.repeat,
        "naive_repeats": 1 if args.quick else args.repeat,
    }
    title = "4a. Cube programs: fresh build vs compiled (paper, p=5)"
    header = ["path", "total_s", "ms_per_program", "x naive"]
    _one_case(args, data, out, "cube_programs", spec, title, header, _cube_program_rows)


def section_emptiness(args, data, out):
    spec = {"kind": "emptiness", "example": "paper", "repeats": args.repeat}
    title = "4b. Cell emptiness: naive exact check vs project (paper)"
    header = ["path", "seconds", "nonempty", "sorted", "x naive"]
    _one_case(args, data, out, "cell_emptiness", spec, title, header, _emptiness_rows)


def section_symmetry(args, data, out):
    spec = {"kind": "symmetry", "example": "paper", "p": 5, "repeats": args.repeat}
    title = "4c. Symmetry: cube programs for all sets vs sorted triples (paper, p=5)"
    header = ["path", "sets", "cubes", "seconds", "volume", "x all"]
    _one_case(args, data, out, "symmetry", spec, title, header, _symmetry_rows)


def section_reach_lps(args, data, out):
    spec = {"kind": "reach_lps", "example": "winding60", "repeats": args.repeat}
    title = "4f. Reach-bound LPs: linprog vs one HiGHS model (winding60)"
    header = ["path", "seconds", "x naive"]
    _one_case(args, data, out, "reach_lps", spec, title, header, _reach_lp_rows)


SECTIONS = {
    "4a": section_cube_programs,
    "4b": section_emptiness,
    "4c": section_symmetry,
    "4f": section_reach_lps,
}
