"""pcg.margin: which values to probe next and the summary, on made-up answers (no planning);
schemas.margin: the request's checks and the report."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from pcg.margin import MarginContradiction, effective_statuses, next_values, summarize
from schemas.margin import MarginRequest, build_report, probe_from_result, probe_request
from tests.tunnels import STRAIGHT


def drive(answer, low, high, precision, parallel=1, levels=5, monotone=False):
    """Run next_values to the end against ``answer(value) -> status``; (done, rounds)."""
    done: dict[float, str] = {}
    rounds = 0
    while values := next_values(low, high, precision, done, parallel, levels, monotone):
        assert all(v not in done for v in values)
        assert all(low <= v <= high for v in values)
        rounds += 1
        assert rounds < 100
        for v in values:
            done[v] = answer(v)
    return done, rounds


def step_at(threshold):
    return lambda v: "found" if v > threshold else "no_path"


def test_first_round_is_the_levels_with_both_ends():
    assert next_values(0.2, 1.0, 0.01, {}, levels=5) == [0.2, 0.4, 0.6, 0.8, 1.0]
    # The first round ignores ``parallel``; values already answered are not repeated.
    assert next_values(0.2, 1.0, 0.01, {0.2: "found"}, parallel=1, levels=3) == [0.6, 1.0]


@pytest.mark.parametrize("parallel", [1, 2, 3, 5])
def test_bisection_brackets_a_step_within_the_precision(parallel):
    done, rounds = drive(step_at(0.176), 0.05, 1.0, 0.01, parallel)
    ranges, thresholds = summarize(0.05, 1.0, 0.01, done)
    assert len(thresholds) == 1
    a, b = thresholds[0]
    assert a <= 0.176 < b and b - a <= 0.01 + 1e-9
    assert (done[a], done[b]) == ("no_path", "found")
    assert [r[2] for r in ranges] == ["impassable", "undecided", "traversable"]
    assert ranges[0][0] == 0.05 and ranges[-1][1] == 1.0
    assert ranges[0][1] == a and ranges[-1][0] == b
    # More values per round: fewer rounds.
    if parallel == 1:
        assert rounds == 1 + 5  # levels, then log2(0.2375 / 0.01) bisections
    else:
        assert rounds <= 4


def test_every_bracket_is_split_without_assuming_monotonicity():
    # Traversable only in (0.3, 0.6): two thresholds, both bracketed.
    def window(v):
        return "found" if 0.3 < v < 0.6 else "no_path"

    done, _ = drive(window, 0.0, 1.0, 0.02, parallel=2, levels=6)
    ranges, thresholds = summarize(0.0, 1.0, 0.02, done)
    assert len(thresholds) == 2
    (a1, b1), (a2, b2) = thresholds
    assert a1 <= 0.3 < b1 and a2 < 0.6 <= b2
    assert [r[2] for r in ranges] == [
        "impassable",
        "undecided",
        "traversable",
        "undecided",
        "impassable",
    ]


def test_undecided_probes_are_bracketed_too_and_never_guessed():
    def answer(v):
        if v < 0.4:
            return "no_path"
        return "undecided" if v < 0.5 else "found"

    done, _ = drive(answer, 0.0, 1.0, 0.05, parallel=1, levels=5)
    ranges, thresholds = summarize(0.0, 1.0, 0.05, done)
    assert len(thresholds) == 2
    assert {(done[a], done[b]) for a, b in thresholds} == {
        ("no_path", "undecided"),
        ("undecided", "found"),
    }
    assert [r[2] for r in ranges] == ["impassable", "undecided", "traversable"]


def test_monotone_completes_undecided_probes_and_rejects_contradictions():
    done = {0.1: "no_path", 0.2: "undecided", 0.3: "found", 0.5: "undecided"}
    assert effective_statuses(done) == done
    assert effective_statuses(done, monotone=True) == {
        0.1: "no_path",
        0.2: "undecided",
        0.3: "found",
        0.5: "found",
    }
    assert effective_statuses({0.1: "undecided", 0.2: "no_path"}, monotone=True)[0.1] == ("no_path")
    with pytest.raises(MarginContradiction, match="proof of no path at 0.4"):
        effective_statuses({0.2: "found", 0.4: "no_path"}, monotone=True)


def test_values_are_on_the_grid_so_reruns_agree():
    first, _ = drive(step_at(0.333), 0.1, 0.9, 0.01, parallel=3)
    again, _ = drive(step_at(0.333), 0.1, 0.9, 0.01, parallel=3)
    assert first == again
    for v in first:
        k = (v - 0.1) / 0.0025
        assert abs(k - round(k)) < 1e-6


def test_no_change_means_one_range_and_no_threshold():
    done, rounds = drive(lambda v: "found", 0.2, 1.0, 0.01)
    assert rounds == 1
    assert summarize(0.2, 1.0, 0.01, done) == ([(0.2, 1.0, "traversable")], [])


def test_bad_range_and_precision_raise():
    with pytest.raises(ValueError, match="range"):
        next_values(1.0, 0.2, 0.01, {})
    with pytest.raises(ValueError, match="precision"):
        summarize(0.2, 1.0, 0.0, {})


def margin(**fields):
    return MarginRequest.model_validate({"request": STRAIGHT, "vary": "friction", **fields})


@pytest.mark.parametrize(
    ("fields", "field", "reason"),
    [
        ({"range": [0.8, 0.2]}, "range", "low must be below high"),
        ({"range": [0.5, 0.5]}, "range", "low must be below high"),
        ({"range": [0.0, 0.5]}, "range", "must be positive"),
        ({"precision": 0}, "precision", "must be positive"),
        ({"range": [0.2, 0.3], "precision": 0.2}, "precision", "more than the range's width"),
        ({"vary": "radius"}, "vary", "friction"),
    ],
)
def test_margin_request_names_the_field(fields, field, reason):
    with pytest.raises(ValidationError) as info:
        margin(**fields)
    (error,) = info.value.errors()
    assert error["loc"] == (field,)
    assert reason in error["msg"]


def test_defaults_derive_from_the_base_request():
    m = margin()
    assert m.resolved_range() == (0.05, 1.0) and m.resolved_precision() == 0.01
    r = MarginRequest.model_validate({"request": STRAIGHT, "vary": "robot_radius"})
    assert r.resolved_range() == (30.0, 90.0) and r.resolved_precision() == pytest.approx(0.6)


def test_report_from_probe_results():
    m = margin(range=[0.1, 0.5], precision=0.05)
    assert probe_request(STRAIGHT, "friction", 0.3)["friction"] == 0.3
    found = {
        "status": "found",
        "exchanges": 7,
        "certificate": {"lower_bound": 5, "optimal": False, "resolution": 3.0},
    }
    proof = {
        "status": "no_path",
        "exchanges": None,
        "proof": {"kind": "disconnected", "resolution": 3.0, "boxes": 9, "reached_walls": [1]},
        "diagnosis": {"never_reached_walls": [2]},
    }
    probes = [probe_from_result(v, found, 0.1) for v in (0.3, 0.5)]
    probes += [probe_from_result(v, proof, 0.2) for v in (0.1, 0.2, 0.25)]
    report = build_report(m, probes)
    assert [p.value for p in report.probes] == [0.1, 0.2, 0.25, 0.3, 0.5]
    assert report.probes[0].blocked_walls == [2] and report.probes[0].reached_walls == [1]
    assert report.probes[-1].lower_bound == 5 and report.probes[-1].exchanges == 7
    assert report.thresholds == [(0.25, 0.3)]
    assert report.message == "traversable for friction >= 0.3 (proven impassable <= 0.25)"
