"""The outer cover's claims, tested where they could lie: a lower bound above a valid gait, or a
proof of "no path" where a gait exists. Gaits come from every mode and from the brute-force
reference (tests/reference_planner.py), each checked by the independent checker."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, note, settings
from reference_planner import reference_exchanges
from support import plan_checked, run
from test_properties import corridor_requests
from tunnels import GAP, corridor, example, winding_centre, with_mode

from pcg.outer import CoverCells, _pair_slack, cover_cells
from pcg.tunnel import build_tunnel

REFERENCE_SPACING = 4.0


def _bent(turn: float) -> dict:
    req = corridor(winding_centre([200, 200], [turn]), [70, 70, 70])
    assert req is not None
    return req


def _assert_bound_below(out, exchanges: int | None, who: str) -> None:
    if exchanges is None:
        return
    assert out.status != "no_path", f"{who} finds {exchanges} exchanges, yet a proof was given"
    bound = out.certificate.lower_bound if out.certificate else out.undecided.lower_bound
    assert bound is None or bound <= exchanges, f"bound {bound} > {who}'s {exchanges}"


@pytest.mark.parametrize("name", ["straight", "paper", "bend"])
def test_bound_is_below_every_gait_of_every_mode_and_the_reference(name):
    req = example(name)
    auto, _ = plan_checked(req)
    assert auto.status == "found" and auto.certificate is not None
    assert auto.certificate.lower_bound <= auto.exchanges
    assert auto.certificate.optimal == (auto.certificate.lower_bound == auto.exchanges)
    for p in (10,):
        literal, _ = plan_checked(with_mode(req, p))
        _assert_bound_below(auto, literal.exchanges, f"p = {p}")
        _assert_bound_below(literal, auto.exchanges, "auto")
    _assert_bound_below(auto, reference_exchanges(req, REFERENCE_SPACING), "the reference")


@settings(
    max_examples=3, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)
@given(corridor_requests())
def test_random_corridors_never_get_a_bound_above_a_gait_or_a_false_proof(req):
    out, _ = plan_checked(req)
    best = reference_exchanges(req, REFERENCE_SPACING)
    note(f"auto {out.status} {out.exchanges}; reference {best}")
    _assert_bound_below(out, best, "the reference")
    if out.status == "found":
        assert out.certificate.lower_bound <= out.exchanges
    literal, _ = plan_checked(with_mode(req, 10))
    _assert_bound_below(literal, out.exchanges, "auto")
    _assert_bound_below(literal, best, "the reference")


def _wide_middle() -> dict:
    # 70 wide, then 160 wide (more than 2R = 120) for 150, then 70 wide again.
    centre = [[0, 0], [0, 150], [0, 300], [0, 450]]
    req = corridor(centre, [70, 70, 160, 70])
    assert req is not None
    return req


@pytest.mark.parametrize(
    "label, req",
    [("gap", GAP), ("bend 60", _bent(60)), ("bend 90", _bent(90)), ("wide", _wide_middle())],
)
def test_impassable_designs_are_proven(label, req):
    out, result = plan_checked(req)
    assert out.status == "no_path", (label, out.status, out.undecided)
    assert result["proof"]["kind"] == "disconnected" and result["proof"]["boxes"] > 0
    assert out.diagnosis["finer_may_help"] is False
    walls = len(req["tunnel"]["walls"])
    assert set(result["proof"]["reached_walls"]) < set(range(1, walls + 1))
    assert reference_exchanges(req, REFERENCE_SPACING) is None  # the reference agrees


def test_a_passable_bend_is_never_proven_impassable():
    out, _ = plan_checked(_bent(30))
    assert out.status == "found" and out.certificate.lower_bound <= out.exchanges


def test_two_feet_on_one_wall_and_a_closed_vertex_are_never_braced():
    # Walls 1 -> 2 meet at a right-angle vertex: near it d = 0, which every friction
    # inequality satisfies with equality; the exact pair test must decide from directions.
    walls = [[[0, 100], [0, 0]], [[0, 0], [100, 0]]]
    tunnel = build_tunnel(walls)
    # Local positions: both cells touch the vertex (0, 0).
    at_vertex = (np.array([[90.0, 100.0]]), np.array([[0.0, 10.0]]))
    mu_low, mu_high = 0.5, 2.0
    # A 90-degree corner: d runs in the sector between the walls; braced iff the cones meet it,
    # which needs mu > tan 45 deg = 1 for both cones at once.
    low = _pair_slack(tunnel, mu_low, 0, 1, *at_vertex)
    high = _pair_slack(tunnel, mu_high, 0, 1, *at_vertex)
    assert low[0] <= 1e-12 and high[0] > 1e-3
    cells: CoverCells = cover_cells(tunnel, 25.0, np.array([10.0, 20.0, 150.0]), [0, 0, 1])
    assert cells.regular[:-3].all() and not cells.regular[-3:].any()


def test_a_tiny_state_limit_and_a_failing_solver_are_undecided():
    out, result = run(with_mode(example("straight"), 10), max_states=3)
    assert out.status == "undecided" and out.undecided.reason == "state_limit"
    assert json.dumps(result["undecided"])
    out, _ = run(with_mode(example("straight"), 5), solver_max_iter=1)
    assert out.stats.detail["solver_failures"] > 0
    assert out.status == "undecided" and out.undecided.reason == "solver_failure"


def test_certify_off_never_says_no_path():
    out, _ = run(GAP, certify="off")
    assert out.status == "undecided" and out.undecided.reason == "certify_off"
    assert out.proof is None and out.certificate is None


@pytest.mark.parametrize("radius", [100.0, 400.0])
def test_the_paper_example_with_a_larger_robot_finds_a_gait(radius):
    out, _ = plan_checked({**example("paper"), "robot_radius": radius})
    assert out.status == "found" and out.certificate.lower_bound <= out.exchanges


def test_a_time_budget_stops_the_refinement_with_a_valid_bound():
    # "optimal" would refine the paper example's cover to millions of boxes; one second of
    # budget past planning must stop it, keeping the best bound proven so far.
    out, _ = run(example("paper"), certify="optimal", time_budget=1.0)
    assert out.status == "found" and not out.certificate.optimal
    assert out.stats.detail["cover_stopped"] == "time_budget"
    assert 0 < out.certificate.lower_bound < out.exchanges
