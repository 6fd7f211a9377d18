"""The shipped examples (pcg/examples/*.json) against the brute-force reference planner.

The automatic mode must find a gait within 1.5 times the reference's exchanges, with every
footpad in flight given a segment at least 1% of R wide; the literal modes (p = 5, 10) may lose
the gait (docs/algorithm.md) but whatever they find must pass the checker. The reference is too slow
on the long examples (30 and 60 walls) and the cone, so those are held to the exchanges the
automatic mode found when they were shipped (issue 13: speed work must not worsen a plan) and to
their certificates' bounds.
"""

from __future__ import annotations

import math

import pytest
from reference_planner import reference_exchanges
from support import moved_segment_widths, plan_checked
from tunnels import EXAMPLE_NAMES, EXAMPLES_DIR, example, with_mode

# Reference grid spacing per example (cm): finer where it stays fast.
SPACING = {"straight": 2.0, "paper": 3.0, "bend": 3.0}
RATIO = 1.5
MIN_SEGMENT_FRACTION = 0.01
# Exchanges of the automatic mode when these were shipped: a plan may only get shorter.
RECORDED_EXCHANGES = {"winding30": 78, "winding60": 150, "cone": 35}


def test_the_examples_are_all_covered():
    assert set(SPACING) == set(EXAMPLE_NAMES)
    shipped = {path.stem for path in EXAMPLES_DIR.glob("*.json")}
    assert shipped == set(SPACING) | set(RECORDED_EXCHANGES)


@pytest.mark.parametrize("name", sorted(RECORDED_EXCHANGES))
def test_long_examples_keep_their_gaits_and_bounds(name):
    req = example(name)
    radius = float(req["robot_radius"])
    out, result = plan_checked(req, min_segment=MIN_SEGMENT_FRACTION * radius)
    assert out.status == "found"
    assert out.exchanges <= RECORDED_EXCHANGES[name]
    assert out.certificate is not None
    assert 1 <= out.certificate.lower_bound <= out.exchanges


@pytest.mark.parametrize("name", EXAMPLE_NAMES)
def test_auto_mode_is_close_to_the_reference(name):
    req = example(name)
    assert req["cubes_per_cell"] == "auto"
    radius = float(req["robot_radius"])
    best = reference_exchanges(req, SPACING[name])
    assert best is not None, "the reference finds a gait on every shipped example"
    out, result = plan_checked(req, min_segment=MIN_SEGMENT_FRACTION * radius)
    assert out.status == "found"
    assert out.exchanges <= math.floor(RATIO * best), (
        f"{name}: auto {out.exchanges} exchanges, reference {best} (spacing {SPACING[name]})"
    )
    widths = moved_segment_widths(result)
    assert widths and min(widths) >= MIN_SEGMENT_FRACTION * radius * (1 - 1e-9)


@pytest.mark.parametrize("p", [5, 10])
@pytest.mark.parametrize("name", EXAMPLE_NAMES)
def test_literal_mode_gaits_pass_the_checker(name, p):
    req = with_mode(example(name), p)
    out, result = plan_checked(req)
    if out.status == "found":
        best = reference_exchanges(example(name), SPACING[name])
        assert best is not None and out.exchanges >= 1
        assert len(result["steps"]) == out.exchanges + 1
    else:
        assert out.diagnosis.finer_may_help is True
