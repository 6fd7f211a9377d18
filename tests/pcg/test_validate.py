"""Input validation (pcg.validate) through the facade pcg.pipeline.plan: every invalid input
raises InvalidRequest / InfeasiblePosture naming the field and saying what is wrong."""

from __future__ import annotations

import math
import re

import numpy as np
import plan_checker as oracle
import pytest
from support import plan_checked, request_to_input
from tunnels import STRAIGHT, STRAIGHT_WALLS, request, with_mode

from pcg.errors import InfeasiblePosture, InvalidRequest
from pcg.model import PlanInput
from pcg.pipeline import plan


def problem(**changes) -> PlanInput:
    base = request_to_input(STRAIGHT)
    fields = {
        f: getattr(base, f)
        for f in (
            "walls",
            "friction",
            "robot_radius",
            "start",
            "target",
            "cubes_per_cell",
            "options",
        )
    }
    fields.update(changes)
    return PlanInput(**fields)


def rejects(exc_type, field: str, *words: str, **changes) -> InvalidRequest:
    with pytest.raises(exc_type) as info:
        plan(problem(**changes))
    err = info.value
    assert err.field == field, f"field {err.field!r}, reason {err.reason!r}"
    for word in words:
        assert word.lower() in err.reason.lower(), f"{word!r} not in {err.reason!r}"
    assert err.field in str(err) and err.reason in str(err)
    return err


WALLS = np.array([[[-40, 300], [-40, 0]], [[40, 0], [40, 300]]], float)


def test_the_base_request_is_valid():
    plan_checked(STRAIGHT)


def test_fewer_than_two_walls():
    rejects(InvalidRequest, "tunnel.walls", "at least 2 walls", "got 1", walls=WALLS[:1])


def test_malformed_wall_array():
    rejects(InvalidRequest, "tunnel.walls", "start and an end", walls=np.zeros((2, 3, 2)))


@pytest.mark.parametrize("wall, value", [(0, math.nan), (1, math.inf), (1, -math.inf)])
def test_non_finite_coordinate(wall, value):
    walls = WALLS.copy()
    walls[wall, 1, 0] = value
    rejects(InvalidRequest, f"tunnel.walls[{wall}].end[0]", "finite", walls=walls)


def test_zero_length_wall():
    walls = WALLS.copy()
    walls[1, 1] = walls[1, 0]
    rejects(InvalidRequest, "tunnel.walls[1]", "zero length", walls=walls)


@pytest.mark.parametrize("value", [0.0, -0.5])
def test_friction_not_positive(value):
    rejects(InvalidRequest, "friction", "greater than 0", f"{value}", friction=value)


@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_friction_not_finite(value):
    rejects(InvalidRequest, "friction", "finite", friction=value)


@pytest.mark.parametrize("value", [0.0, -60.0])
def test_radius_not_positive(value):
    rejects(InvalidRequest, "robot_radius", "greater than 0", robot_radius=value)


@pytest.mark.parametrize(
    "name, posture, limb, value",
    [
        ("start", [-5.0, 310, 330], 0, "-5"),
        ("start", [280, 310, 600.5], 2, "600.5"),
        ("target", [30, 601, 580], 1, "601"),
    ],
)
def test_foothold_outside_the_walls(name, posture, limb, value):
    err = rejects(
        InvalidRequest,
        f"{name}[{limb}]",
        "outside",
        value,
        "[0, 600]",
        **{name: np.array(posture, float)},
    )
    assert not isinstance(err, InfeasiblePosture)


def test_foothold_not_finite_or_wrong_count():
    rejects(InvalidRequest, "start", "finite", start=np.array([math.nan, 310, 330]))
    rejects(InvalidRequest, "target", "3 footholds", target=np.array([30.0, 560.0]))


def test_infeasible_start_names_the_unbraced_pairs():
    # Limb 1 at (-40, 75), limbs 2, 3 at (40, 10), (40, 30): dy 65 and 45 exceed mu * 80 = 40,
    # and limbs 2 and 3 share wall 2. In reach: the longest side (103.1) is a diameter.
    start = [225.0, 310.0, 330.0]
    req = dict(STRAIGHT, start=start)
    assert oracle.is_reachable(req, start) and oracle.posture_pairs(req, start).sum() == 0
    err = rejects(
        InfeasiblePosture,
        "start",
        "limbs 1 and 2",
        "limbs 1 and 3",
        "limbs 2 and 3",
        start=np.array(start),
    )
    assert "equilibrium" in err.reason
    assert re.search(r"limbs 2 and 3 are both on wall 2", err.reason), err.reason


def test_infeasible_target_with_one_braced_pair():
    # Limb 1 at (-40, 225), limbs 2, 3 at (40, 240), (40, 270): only pair (1, 2) (dy 15)
    # holds; pair (1, 3) has dy 45 > 40 and limbs 2, 3 share wall 2.
    target = [75.0, 540.0, 570.0]
    req = dict(STRAIGHT, target=target)
    assert oracle.posture_pairs(req, target).tolist() == [True, False, False]
    err = rejects(
        InfeasiblePosture, "target", "limbs 1 and 3", "limbs 2 and 3", target=np.array(target)
    )
    assert "limbs 1 and 2" not in err.reason  # the braced pair is not blamed


def test_start_out_of_reach_gives_the_radius_it_would_need():
    # Limb 1 at (-40, 100), limbs 2, 3 at (40, 40), (40, 160): circumradius
    # (6400 + 60^2) / 160 = 62.5 > R = 60.
    start = [200.0, 340.0, 460.0]
    need = float(oracle.enclosing_radius(oracle.points_of(STRAIGHT, start)))
    assert need == pytest.approx(62.5)
    err = rejects(InfeasiblePosture, "start", "reach", "62.50", "60", start=np.array(start))
    assert "radius" in err.reason


@pytest.mark.parametrize("value", [0, -3, "bogus", True, 2.5])
def test_bad_cubes_per_cell(value):
    rejects(InvalidRequest, "cubes_per_cell", "positive integer", '"auto"', cubes_per_cell=value)


def test_validation_runs_before_any_work():
    # An invalid request fails fast even with a mode that would be expensive.
    walls = np.array([[[0, 0], [0, 5000]], [[80, 5000], [80, 0]]], float)
    rejects(InvalidRequest, "friction", friction=-1.0, walls=walls, cubes_per_cell=50)


def test_two_limbs_on_one_wall_braced_by_the_third_is_valid():
    # Limbs 1 and 2 on wall 1 at (-40, 20), (-40, 10), limb 3 at (40, 30): pairs (1,3), (2,3).
    # Target: limbs 1, 2 at (-40, 30), (-40, 10), limb 3 at (40, 40).
    out, _ = plan_checked(request(STRAIGHT_WALLS, [280, 290, 330], [270, 290, 340]))
    assert out.status == "found"
    plan_checked(with_mode(request(STRAIGHT_WALLS, [280, 290, 330], [270, 290, 340]), 5))
