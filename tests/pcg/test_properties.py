"""Property checks on random corridors (pcg.examples.generate), derandomised.

Corridors: 2-4 centre segments of 80-130, turns of up to 40 degrees either way, widths 66-100
at the vertices; start and target from find_posture at the two ends. Every plan found passes
the independent checker; when the brute-force reference finds a gait, the automatic mode finds
one too (with at most 1.5 times its exchanges); a no_path answer carries a diagnosis.
"""

from __future__ import annotations

import json

import pytest
from hypothesis import HealthCheck, assume, given, note, settings
from hypothesis import strategies as st
from reference_planner import reference_exchanges
from support import moved_segment_widths, plan_checked
from tunnels import R, corridor, winding_centre, with_mode

from pcg.model import Diagnosis

REFERENCE_SPACING = 3.0
PROFILE = settings(
    derandomize=True,
    database=None,
    deadline=None,
    max_examples=20,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)


@st.composite
def corridor_requests(draw) -> dict:
    k = draw(st.integers(2, 4))
    lengths = draw(st.lists(st.integers(80, 130), min_size=k, max_size=k))
    turns = draw(st.lists(st.integers(-40, 40), min_size=k - 1, max_size=k - 1))
    widths = draw(st.lists(st.integers(66, 100), min_size=k + 1, max_size=k + 1))
    req = corridor(winding_centre(lengths, turns), widths)
    assume(req is not None)  # no gait-feasible posture at one end
    note(f"lengths={lengths} turns={turns} widths={widths}\nrequest={json.dumps(req)}")
    return req


def assert_diagnosed(out, n_walls: int) -> None:
    d = out.diagnosis
    assert isinstance(d, Diagnosis), "a no_path answer needs a diagnosis"
    reached, never = d.reached_walls, d.never_reached_walls
    assert reached, "the start's walls are always reached"
    assert sorted(reached + never) == list(range(1, n_walls + 1))
    assert isinstance(d.message, str) and d.message


@pytest.mark.slow  # about 45 s: 20 corridors, each planned and searched by the reference
@PROFILE
@given(corridor_requests())
def test_auto_mode_plans_pass_the_checker_and_match_the_reference(req):
    out, result = plan_checked(req)
    best = reference_exchanges(req, REFERENCE_SPACING)
    note(f"auto: {out.status} {out.exchanges}; reference: {best}")
    if out.status == "found":
        if out.stats.detail.get("tolerance_met"):
            assert min(moved_segment_widths(result), default=R) >= 0.01 * R * (1 - 1e-9)
    else:
        assert_diagnosed(out, len(req["tunnel"]["walls"]))
    if best is not None:
        assert out.status == "found", f"the reference finds {best} exchanges, auto no_path"
        assert out.exchanges <= 1.5 * best, f"auto {out.exchanges}, reference {best}"


@settings(PROFILE, max_examples=15)
@given(corridor_requests())
def test_literal_mode_plans_pass_the_checker(req):
    out, _ = plan_checked(with_mode(req, 5))
    if out.status == "no_path":
        assert_diagnosed(out, len(req["tunnel"]["walls"]))
