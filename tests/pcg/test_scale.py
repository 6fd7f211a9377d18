"""Scale: the planner's tolerances are relative to the tunnel's length scale, so a problem
scaled by any factor plans the same, a robot larger than the tunnel or a large friction is
accepted, and magnitudes float64 cannot resolve are refused naming the exact field (issue 12.6).
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any

import numpy as np
import pytest
from plan_checker import assert_valid_plan, check_plan
from pydantic import ValidationError
from support import output_to_result, request_to_input
from tunnels import STRAIGHT, example

from pcg.errors import InvalidRequest
from pcg.pipeline import plan
from pcg.validate import MAX_FRICTION, planning_radius, validate
from schemas.errors import field_errors
from schemas.request import PlanRequest

PAPER_EXCHANGES = 19  # the paper example's gait with certify "off" (no corridor: 17 with a bound)


def scaled(document: dict[str, Any], k: float) -> dict[str, Any]:
    """``document`` with every length (coordinates, radius, footholds) times ``k``."""
    out = copy.deepcopy(document)
    for wall in out["tunnel"]["walls"]:
        wall["start"] = [k * x for x in wall["start"]]
        wall["end"] = [k * x for x in wall["end"]]
    out["robot_radius"] *= k
    out["start"] = [k * s for s in out["start"]]
    out["target"] = [k * s for s in out["target"]]
    return out


def planned(document: dict[str, Any]) -> dict[str, Any]:
    result: dict[str, Any] = output_to_result(plan(request_to_input(document)))
    return result


def refused(document: dict[str, Any]) -> InvalidRequest:
    with pytest.raises(InvalidRequest) as info:
        validate(request_to_input(document))
    return info.value


@pytest.mark.parametrize("k", [1e-3, 1e3, 1e6])
def test_the_paper_example_plans_the_same_at_every_scale(k: float) -> None:
    document = scaled({**example("paper"), "certify": "off"}, k)
    result = planned(document)
    assert result["status"] == "found", result.get("diagnosis")
    assert result["exchanges"] == PAPER_EXCHANGES
    assert_valid_plan(document, result)


def test_a_robot_far_larger_than_the_tunnel_plans() -> None:
    """robot_radius 1e8: the equilibrium margin (a fraction of R) used to exceed the tunnel's
    width, so the valid start was rejected as 'leaves a friction cone'."""
    document = {**copy.deepcopy(STRAIGHT), "robot_radius": 1e8, "certify": "off"}
    problem = request_to_input(document)
    tunnel, _ = validate(problem)
    assert planning_radius(tunnel, 1e8) == pytest.approx(tunnel.diagonal)
    result = planned(document)
    assert result["status"] == "found"
    assert_valid_plan(document, result)
    # The checker's tolerances follow the tunnel's scale, not R: a start foothold 1 off (1e-8
    # of R, 1/300 of the tunnel) is a violation.
    moved = copy.deepcopy(result)
    moved["steps"][0]["footholds"][0] += 1.0
    assert any("step 0 footholds" in v for v in check_plan(document, moved))


@pytest.mark.parametrize("mu", [1e3, MAX_FRICTION])
def test_a_large_friction_accepts_a_valid_start(mu: float) -> None:
    _, ends = validate(request_to_input({**STRAIGHT, "friction": mu}))
    assert ends.start_liftable.sum() >= 2


def test_friction_beyond_the_bound_is_refused() -> None:
    """Friction 1e200 overflowed the cone rows' norm and rejected a valid start."""
    with pytest.raises(ValidationError) as info:
        PlanRequest.model_validate({**STRAIGHT, "friction": 1e200})
    assert [e.field for e in field_errors(info.value)] == ["friction"]
    with pytest.raises(InvalidRequest) as raised:  # pcg.plan's own callers too
        validate(dataclasses.replace(request_to_input(STRAIGHT), friction=1e200))
    assert raised.value.field == "friction" and "at most 1e+06" in raised.value.reason


def test_a_huge_coordinate_is_blamed_on_its_own_field() -> None:
    """A 1e308 coordinate on walls[0] was blamed on tunnel.walls[1] ('zero length')."""
    document = copy.deepcopy(STRAIGHT)
    document["tunnel"]["walls"][0]["start"][0] = 1e308
    with pytest.raises(ValidationError) as info:
        PlanRequest.model_validate(document)
    assert [e.field for e in field_errors(info.value)] == ["tunnel.walls[0].start[0]"]
    walls = np.array([[w["start"], w["end"]] for w in document["tunnel"]["walls"]], float)
    good = request_to_input(STRAIGHT)
    with pytest.raises(InvalidRequest) as raised:
        validate(dataclasses.replace(good, walls=walls))
    assert raised.value.field == "tunnel.walls[0].start[0]"
    assert "larger than 1e+09" in raised.value.reason


def test_a_robot_too_small_for_the_tunnels_extent_is_refused() -> None:
    # STRAIGHT 9e8 from the origin: float64 rounding there (1e-7) is more than R's margins.
    far = copy.deepcopy(STRAIGHT)
    for wall in far["tunnel"]["walls"]:
        wall["start"][0] += 9e8
        wall["end"][0] += 9e8
    err = refused(far)
    assert err.field == "robot_radius" and "too small for this tunnel" in err.reason
    # With a robot larger than the tunnel, the tunnel itself is too small for where it lies.
    err = refused({**far, "robot_radius": 1e3})
    assert err.field == "tunnel.walls" and "move the origin closer" in err.reason


def test_lengths_below_the_floor_are_refused() -> None:
    err = refused({**STRAIGHT, "robot_radius": 1e-4})
    assert err.field == "robot_radius" and "smaller unit" in err.reason
    tiny = scaled(STRAIGHT, 1e-6)
    err = refused({**tiny, "robot_radius": 1.0})
    assert err.field == "tunnel.walls" and "smaller unit" in err.reason
