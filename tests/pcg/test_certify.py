"""Certified answers (pcg.certify, pcg.outer) tested from outside: can a bound or a proof lie?

A "found" plan's certificate claims that no valid gait of the model (the checker's: footholds
within reach R, two braced pairs with its slack, one limb moved per exchange while the other
two stay braced) has fewer exchanges than ``lower_bound``; a "no_path" plan's proof claims that
no gait exists at all. Both are claims about every gait, so they are held against every gait
anyone can produce, each first verified by the independent checker (tests/plan_checker.py):

- every mode of the planner (auto; literal p = 5, 10, 20; the full arrangement where it fits)
  and the brute-force reference (tests/reference_planner.py, an upper bound on the optimum);
- the reversed request (a valid gait read backwards is a valid gait of the reversed request,
  so both directions have the same optimum), refined further with certify "optimal";
- a larger robot radius (a gait of radius R that the checker accepts for radius R' is a gait
  of R', so the paper example's bounds at R' are bounded by its gaits at R = 60).

Proofs are tested on tunnels impassable by construction (and the reference must agree): the
proof's region reachable from S must hold every posture the reference reaches from S. Narrow
but passable tunnels must never be proven impassable. Forced limits (states, solver
iterations, certify "off") must give "undecided" with their reason, never "no_path".
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import json

import numpy as np
import pytest
from hypothesis import given, note, settings
from plan_checker import check_plan, wall_geometry
from reference_planner import (
    _axis_grids,
    _bfs,
    _pairs0,
    _segment_distance,
    _triple_states,
    _wall_of0,
    path_to_plan,
    reference_search,
)
from support import assert_checked, output_to_result
from test_properties import PROFILE, corridor_requests
from tunnels import (
    GAP,
    SMALL_BEND_CENTRE,
    SMALL_BEND_WIDTHS,
    STRAIGHT,
    corridor,
    example,
    winding_centre,
    with_mode,
)

from pcg.errors import ProblemTooLarge
from pcg.model import PlanInput, PlanOutput
from pcg.pipeline import plan
from schemas.convert import request_to_input as convert_request
from schemas.request import PlanRequest

REASONS = {
    "time_budget",
    "box_budget",
    "state_limit",
    "solver_failure",
    "cubes",
    "tolerance",
    "certify_off",
}
# Every mode a gait can come from: (cubes_per_cell, extra request fields).
ALL_MODES = (
    ("auto", ()),
    (5, ()),
    (10, ()),
    (20, ()),
    (5, (("arrangement", "full"),)),
    (10, (("arrangement", "full"),)),
)
# Reference grid spacing per shipped example (cm); the paper example needs 3 (at 4 and 6 the
# grid misses its narrow passage and finds no gait).
EXAMPLE_SPACING = {"straight": 4.0, "paper": 3.0, "bend": 4.0}
RANDOM_SPACING = 5.0
# The reversed requests are certified further than a plan's default budget: certify
# "optimal" up to this many cover boxes (cells of R/32 on the paper example).
DEEP_COVER_BOXES = 1_200_000
LARGE_R_COVER_BOXES = 300_000


# ------------------------------------------------------------------------------------ helpers


def _key(req: dict) -> str:
    return json.dumps(req, sort_keys=True)


def request_to_input(req: dict, **options) -> PlanInput:
    """PlanInput of a contract request (schemas.convert, as the CLI and service build it), run
    in this process, with ``options`` overriding PlanOptions fields."""
    problem = convert_request(PlanRequest.model_validate(req), workers=1)
    return dataclasses.replace(problem, options=dataclasses.replace(problem.options, **options))


def plan_and_check(req: dict, **options) -> tuple[PlanOutput, dict]:
    """Plan ``req``; the checker must accept the result (a found gait, or the evidence a
    "no_path" / "undecided" plan must carry), including its certificate."""
    out = plan(request_to_input(req, **options))
    result = output_to_result(out)
    assert_checked(req, result)
    return out, result


@functools.lru_cache(maxsize=64)
def _plans_cached(key: str, modes: tuple) -> tuple[tuple[str, PlanOutput], ...]:
    req = json.loads(key)
    plans = []
    for mode, extra in modes:
        label = f"{mode}{'/' + dict(extra)['arrangement'] if extra else ''}"
        try:
            out, _ = plan_and_check(with_mode(req, mode, **dict(extra)))
        except ProblemTooLarge:
            continue  # the full arrangement does not fit this tunnel
        plans.append((label, out))
    return tuple(plans)


def plans_of(req: dict, modes=ALL_MODES) -> tuple[tuple[str, PlanOutput], ...]:
    """(label, output) of every mode that fits, each output passed by the checker."""
    return _plans_cached(_key(req), tuple(modes))


def reference_gait(req: dict, spacing: float) -> int | None:
    """The reference's fewest exchanges on its grid, its gait first passed by the checker."""
    ref = reference_search(req, spacing)
    if ref.exchanges is None:
        return None
    assert_checked(req, path_to_plan(req, ref.path, ref.walls))
    return ref.exchanges


def reversed_request(req: dict) -> dict:
    return {**req, "start": list(req["target"]), "target": list(req["start"])}


def reversed_reference_gait(req: dict, spacing: float) -> int | None:
    """The reference gait of ``req`` read backwards, passed by the checker for the reversed
    request (a reversed gait is a gait: the limbs braced around an exchange are the same)."""
    ref = reference_search(req, spacing)
    if ref.exchanges is None:
        return None
    back = reversed_request(req)
    assert_checked(back, path_to_plan(back, ref.path[::-1], ref.walls[::-1]))
    return ref.exchanges


def fewest_exchanges(plans, *others: int | None) -> int | None:
    """The fewest exchanges of the found gaits and of ``others`` (None: no gait at all)."""
    counts = [out.exchanges for _, out in plans if out.status == "found"]
    counts += [x for x in others if x is not None]
    return min(counts, default=None)


def assert_claims_hold(label: str, out: PlanOutput, best: int | None, context: str = "") -> None:
    """Everything ``out`` claims, against ``best``: the fewest exchanges of any checked gait
    (None when nobody found one)."""
    where = f"{label}: {context}"
    if out.status == "found":
        cert = out.certificate
        assert cert is not None, f"{where} a found gait without a certificate"
        assert out.proof is None and out.undecided is None
        assert 0 <= cert.lower_bound <= out.exchanges
        assert cert.optimal == (cert.lower_bound >= out.exchanges)
        assert best is not None
        assert cert.lower_bound <= best, (
            f"{where} lower bound {cert.lower_bound} (cells of {cert.resolution:.4g}) but a "
            f"checked gait has {best} exchanges"
        )
        if cert.optimal:
            assert out.exchanges <= best, f"{where} 'optimal' {out.exchanges}, a gait has {best}"
    elif out.status == "no_path":
        proof = out.proof
        assert proof is not None and proof.kind == "disconnected"
        assert out.certificate is None and out.undecided is None
        assert best is None, (
            f"{where} 'no_path' proven (cover cells of {proof.resolution:.4g}, {proof.boxes} "
            f"boxes) but a checked gait has {best} exchanges"
        )
    else:
        assert out.status == "undecided", out.status
        u = out.undecided
        assert u is not None and u.reason in REASONS and u.message
        assert out.proof is None and out.certificate is None
        if u.lower_bound is not None and best is not None:
            assert u.lower_bound <= best, (
                f"{where} undecided with lower bound {u.lower_bound} but a checked gait has "
                f"{best} exchanges"
            )


def best_bound(out: PlanOutput) -> int | None:
    if out.certificate is not None:
        return out.certificate.lower_bound
    return out.undecided.lower_bound if out.undecided is not None else None


def assert_sound(req: dict, spacing: float, modes=ALL_MODES, context: str = "") -> int | None:
    """Every mode's claims against every gait (all modes and the reference); returns the
    fewest exchanges known."""
    plans = plans_of(req, modes)
    ref = reference_gait(req, spacing)
    best = fewest_exchanges(plans, ref)
    for label, out in plans:
        assert_claims_hold(label, out, best, f"{context} (reference {ref}) ")
    return best


def deep_bound_of_reversed(req: dict, spacing: float, best: int | None) -> None:
    """The reversed request certified with certify "optimal" (literal p = 5, cover up to
    DEEP_COVER_BOXES): its bound must not exceed any forward gait, read backwards."""
    back = reversed_request(req)
    out, _ = plan_and_check(with_mode(back, 5, certify="optimal"), max_cover_boxes=DEEP_COVER_BOXES)
    reversed_best = fewest_exchanges([("reversed/5", out)], best)
    reversed_reference_gait(req, spacing)  # the checker accepts the backwards gait
    assert_claims_hold("reversed p=5 optimal", out, reversed_best)
    assert best is None or out.status != "no_path"


# --------------------------------------------------------------------------- 1. soundness


@pytest.mark.parametrize("name", sorted(EXAMPLE_SPACING))
def test_bounds_never_exceed_a_gait_on_the_examples(name):
    req = example(name)
    best = assert_sound(req, EXAMPLE_SPACING[name], context=name)
    assert best is not None, f"{name}: some mode or the reference finds a gait"
    deep_bound_of_reversed(req, EXAMPLE_SPACING[name], best)


@settings(PROFILE, max_examples=3)
@given(corridor_requests())
def test_bounds_never_exceed_a_gait_on_random_corridors(req):
    modes = (("auto", ()), (10, ()), (10, (("arrangement", "full"),)))
    best = assert_sound(req, RANDOM_SPACING, modes)
    note(f"fewest exchanges known: {best}")
    for label, out in plans_of(req, modes):
        note(f"{label}: {out.status} {out.exchanges} bound {best_bound(out)}")


# ------------------------------------------------------------------------------ 2. proofs


def reference_reachable(req: dict, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Every grid posture the reference reaches from the start: footholds (N, 3) and 0-based
    walls (N, 3). The reference's own search, run to exhaustion (an unreachable target)."""
    g = wall_geometry(req)
    start = np.asarray(req["start"], float)
    target = np.asarray(req["target"], float)
    grids, gwalls = _axis_grids(g, start, target, spacing)
    sizes = [gr.size for gr in grids]
    near = np.zeros((g.n, g.n), bool)
    for i in range(g.n):
        for j in range(g.n):
            d = _segment_distance(g.starts[i], g.ends[i], g.starts[j], g.ends[j])
            near[i, j] = d <= 2.0 * g.R * (1.0 + 1e-9)
    found = [
        _triple_states(g, grids, gwalls, (int(i), int(j), int(k)))
        for i, j, k in np.argwhere(near[:, :, None] & near[:, None, :] & near[None, :, :])
    ]
    found = [f for f in found if f is not None]
    states = np.concatenate([f[0] for f in found]).astype(np.int64)
    flags = np.concatenate([f[1] for f in found])
    ix = np.array([np.searchsorted(grids[a], start[a]) for a in range(3)])
    hit = np.flatnonzero(np.all(states == ix[None], axis=1))
    if hit.size:
        s_id = int(hit[0])
    else:
        states = np.vstack([states, ix[None]])
        flags = np.vstack([flags, _pairs0(g, start, _wall_of0(g, start))[None]])
        s_id = states.shape[0] - 1
    # A target no move reaches: indices past every grid, so it shares no fibre.
    states = np.vstack([states, np.array(sizes)[None]])
    flags = np.vstack([flags, np.zeros((1, 3), bool)])
    dist, _ = _bfs(states, flags, sizes, s_id, states.shape[0] - 1)
    reached = states[dist >= 0]
    footholds = np.stack([grids[a][reached[:, a]] for a in range(3)], axis=1)
    walls = np.stack([gwalls[a][reached[:, a]] for a in range(3)], axis=1)
    return footholds, walls


def outside_proof_region(proof, footholds: np.ndarray, walls: np.ndarray) -> np.ndarray:
    """(N,) bool: postures in no box of the proof's region reachable from S."""
    n = footholds.shape[0]
    codes = np.zeros(len(proof.lower), np.int64)
    candidates = []
    for a in range(3):
        rows = np.stack([proof.walls[:, a], proof.lower[:, a], proof.upper[:, a]], axis=1)
        intervals, box_of = np.unique(rows, axis=0, return_inverse=True)
        codes = codes * (len(intervals) + 1) + box_of.ravel()
        tol = 1e-9 * (1.0 + np.abs(footholds[:, a]))[:, None]
        holds = (
            (walls[:, a, None] == intervals[None, :, 0])
            & (intervals[None, :, 1] - tol <= footholds[:, a, None])
            & (footholds[:, a, None] <= intervals[None, :, 2] + tol)
        )
        # At most three intervals hold a foothold: two cells meeting there and a point cell.
        order = np.argsort(~holds, axis=1, kind="stable")[:, :3]
        ok = np.take_along_axis(holds, order, axis=1)
        candidates.append((len(intervals) + 1, np.where(ok, order, len(intervals))))
    known = np.unique(codes)
    (_, c0), (m1, c1), (m2, c2) = candidates
    inside = np.zeros(n, bool)
    for i, j, k in itertools.product(range(3), repeat=3):
        inside |= np.isin((c0[:, i] * m1 + c1[:, j]) * m2 + c2[:, k], known)
    return ~inside


def bend(turn: float, width: float = 70.0) -> dict:
    req = corridor(winding_centre([200, 200], [turn]), [width] * 3)
    assert req is not None
    return req


def widening() -> dict:
    """A corridor 70 wide at both ends whose straight middle section is 130 wide (more than
    2R = 120) over 150 (more than 2R): impassable. No posture touches both walls of the middle
    section, so every posture has a foot beyond one of its ends, never beyond both (150 > 2R);
    changing ends would leave the two unmoved feet inside the middle section, unbraced."""
    req = corridor(winding_centre([100, 150, 100], [0, 0]), [70, 130, 130, 70])
    assert req is not None
    return req


IMPASSABLE = {
    "gap": lambda: GAP,
    "widening": widening,
    "bend60": lambda: bend(60),
    "bend90": lambda: bend(90),
}


@pytest.mark.parametrize("name", sorted(IMPASSABLE))
def test_impassable_tunnels_are_proven_so(name):
    req = IMPASSABLE[name]()
    n_walls = len(req["tunnel"]["walls"])
    for spacing in (6.0, 4.0):
        assert reference_search(req, spacing).exchanges is None, f"{name}: the reference passes"
    start_walls = {int(w) + 1 for w in _wall_of0(wall_geometry(req), np.array(req["start"]))}
    footholds, walls = reference_reachable(req, 6.0)
    for mode in ("auto", 10):
        out, result = plan_and_check(with_mode(req, mode))
        assert out.status == "no_path", f"{name} {mode}: {out.status} {out.undecided}"
        assert_claims_hold(f"{name} {mode}", out, None)
        proof = out.proof
        assert proof.resolution > 0 and proof.boxes > 0
        reached = proof.reached_walls
        assert list(reached) == sorted(set(reached))
        assert all(1 <= w <= n_walls for w in reached) and start_walls <= set(reached)
        assert len(proof.lower) == len(proof.upper) == len(proof.walls) > 0
        assert np.all(proof.lower <= proof.upper)
        assert {int(w) + 1 for w in np.unique(proof.walls)} == set(reached)
        assert result["proof"]["kind"] == "disconnected"
        assert result["proof"]["reached_walls"] == list(reached)
        # The proof's region holds everything reachable from S: every posture the
        # reference reaches from the start lies in one of its boxes.
        outside = outside_proof_region(proof, footholds, walls)
        assert not outside.any(), (
            f"{name} {mode}: {int(outside.sum())} of {len(footholds)} postures the reference "
            f"reaches from S lie outside the proof's region, e.g. {footholds[outside][:3]} "
            f"on walls {walls[outside][:3] + 1}"
        )
        if name == "gap":
            assert set(reached) <= {1, 2}, "nothing spans the 200 gap"


PASSABLE = {
    "bend30": lambda: bend(30),
    "narrowing64": lambda: corridor(winding_centre([100, 40, 100], [0, 0]), [90, 64, 64, 90]),
    "small_bend76": lambda: corridor(SMALL_BEND_CENTRE, SMALL_BEND_WIDTHS),
}


@pytest.mark.parametrize("name", sorted(PASSABLE))
def test_narrow_but_passable_tunnels_are_never_proven_impassable(name):
    req = PASSABLE[name]()
    assert req is not None
    modes = (("auto", ()), (5, ()), (10, ()))
    best = assert_sound(req, 4.0, modes, context=name)
    assert best is not None
    plans = dict(plans_of(req, modes))
    assert plans["auto"].status == "found", f"{name}: auto {plans['auto'].status}"
    assert all(out.status != "no_path" for out in plans.values())


# ----------------------------------------------------------------- 3. the paper, larger R


@pytest.mark.slow  # 10 to 25 s each, mostly the automatic mode's grid
@pytest.mark.parametrize("radius", [100.0, 200.0, 400.0, 1000.0])
def test_the_paper_example_with_a_larger_robot(radius):
    small = example("paper")
    req = {**small, "robot_radius": radius}
    # The default cover budget refines to 1.5 cm cells here (10 s more per radius).
    out, _ = plan_and_check(req, max_cover_boxes=LARGE_R_COVER_BOXES)
    assert out.status == "found", f"R = {radius}: {out.status} {out.undecided}"
    # Every gait of the R = 60 example that the checker accepts for R is a gait of R.
    others = []
    ref = reference_search(small, EXAMPLE_SPACING["paper"])
    if ref.exchanges is not None and not check_plan(req, path_to_plan(req, ref.path, ref.walls)):
        others.append(ref.exchanges)
    for _, small_out in plans_of(small, (("auto", ()),)):
        if small_out.status == "found" and not check_plan(req, output_to_result(small_out)):
            others.append(small_out.exchanges)
    assert others, "the R = 60 gaits are gaits of a larger robot"
    assert_claims_hold(f"R = {radius}", out, min([out.exchanges, *others]))


# ---------------------------------------------------------------------- 4. forced limits

# A solver stopped after a few iterations warns of an inaccurate solution: expected here.
FORCED_FAILURES = pytest.mark.filterwarnings("ignore:Solution may be inaccurate:UserWarning")


@pytest.mark.parametrize("p", [5, 10])
def test_a_tiny_state_limit_is_undecided(p):
    req = with_mode(STRAIGHT, p)
    out, _ = plan_and_check(req, max_states=10)
    assert out.status == "undecided", out.status
    assert out.undecided.reason == "state_limit"
    assert out.stats.detail.get("search_truncated")
    best = reference_gait(STRAIGHT, EXAMPLE_SPACING["straight"])
    assert_claims_hold(f"p={p} max_states=10", out, best)


@FORCED_FAILURES
@pytest.mark.parametrize("p", [5, 10])
def test_solver_failures_are_undecided(p):
    out, _ = plan_and_check(with_mode(STRAIGHT, p), solver_max_iter=1)
    assert out.stats.detail["solver_failures"] > 0
    assert out.status == "undecided", out.status
    assert out.undecided.reason == "solver_failure"
    best = reference_gait(STRAIGHT, EXAMPLE_SPACING["straight"])
    assert_claims_hold(f"p={p} solver_max_iter=1", out, best)


@FORCED_FAILURES
def test_some_solver_failures_are_undecided_never_no_path():
    """Some (not all) cube programs fail on the bend example at 8 solver iterations; the gait
    is then lost, and the answer must say why, with a bound that holds."""
    req = example("bend")
    out, _ = plan_and_check(with_mode(req, 5), solver_max_iter=8)
    best = reference_gait(req, EXAMPLE_SPACING["bend"])
    assert_claims_hold("bend p=5 solver_max_iter=8", out, best)
    if out.status != "found":
        assert out.stats.detail["solver_failures"] > 0
        assert out.undecided.reason == "solver_failure"


@pytest.mark.parametrize(
    "req", [GAP, with_mode(example("paper"), 5)], ids=["gap (impassable)", "paper p=5 (no gait)"]
)
def test_certify_off_without_a_gait_is_undecided(req):
    out, result = plan_and_check({**req, "certify": "off"})
    assert out.status == "undecided", out.status
    assert out.undecided.reason == "certify_off" and out.undecided.lower_bound is None
    assert out.proof is None and out.certificate is None
    assert result["proof"] is None


def test_certify_off_with_a_gait_has_no_certificate():
    out, _ = plan_and_check({**with_mode(STRAIGHT, 10), "certify": "off"})
    assert out.status == "found" and out.certificate is None
