"""Closing the gap (pcg/gap.py, pcg/corridor.py): can a claim of optimality lie?

A result with ``certificate.optimal`` true claims that no gait of the model has fewer
exchanges than the one returned. The brute-force reference (tests/reference_planner.py, a
breadth-first search over a grid of the exact feasible set, its gait passed by the checker)
finds real gaits, so wherever a result says optimal its exchanges must not exceed the
reference's fewest: on random corridors and on the examples. Every plan here is passed by
the independent checker, certificate included.
"""

from __future__ import annotations

from hypothesis import given, settings
from test_certify import assert_claims_hold, plan_and_check, reference_gait
from test_properties import PROFILE, corridor_requests
from tunnels import example, with_mode

# Coarse reference grids that still find gaits (tests/pcg/test_certify.py's spacings).
EXAMPLE_SPACING = {"straight": 4.0, "bend": 4.0}
RANDOM_SPACING = 5.0


def assert_optimal_claim_holds(
    label: str, req: dict, spacing: float, modes: tuple[str, ...] = ("optimal", "bound")
) -> None:
    """Plan ``req`` with each certify mode: every optimal claim has at most the reference's
    exchanges, and every bound at most any checked gait."""
    reference = reference_gait(req, spacing)
    for certify in modes:
        out, _ = plan_and_check(with_mode(req, "auto", certify=certify))
        context = f"{out.status} {out.exchanges} {out.certificate}, reference {reference}"
        best = min((x for x in (out.exchanges, reference) if x is not None), default=None)
        assert_claims_hold(f"{label} {certify}", out, best, context)
        if out.certificate is not None and out.certificate.optimal and reference is not None:
            assert out.exchanges <= reference, (
                f"{label} {certify}: {context}: 'optimal' but the reference is shorter"
            )


def test_optimal_claims_on_the_examples_never_beat_the_reference():
    for name, spacing in EXAMPLE_SPACING.items():
        assert_optimal_claim_holds(name, example(name), spacing)


@settings(PROFILE, max_examples=3)
@given(corridor_requests())
def test_optimal_claims_on_random_corridors_never_beat_the_reference(req):
    assert_optimal_claim_holds("corridor", req, RANDOM_SPACING, ("optimal",))


def test_the_paper_example_is_proven_optimal_at_17():
    out, _ = plan_and_check(with_mode(example("paper"), "auto", certify="optimal"))
    assert out.status == "found" and out.exchanges == 17
    assert out.certificate is not None and out.certificate.optimal
    assert out.certificate.lower_bound == 17
    assert out.stats.detail["gap"]["stopped"] == "optimal"


def test_the_bend_gives_13_and_the_straight_example_stays_10():
    bend, _ = plan_and_check(with_mode(example("bend"), "auto"))
    assert bend.exchanges == 13 and bend.certificate is not None and bend.certificate.optimal
    straight, _ = plan_and_check(with_mode(example("straight"), "auto"))
    assert straight.exchanges == 10 and straight.certificate is not None
    assert straight.certificate.optimal


def test_a_gait_closer_to_its_bound_says_why_refinement_stopped():
    out, _ = plan_and_check(with_mode(example("paper"), "auto"))
    gap = out.stats.detail["gap"]
    assert gap["stopped"] in {"optimal", "box_budget", "time_budget", "no_new_boxes", "max_rounds"}
    assert out.certificate is not None
    assert out.certificate.optimal == (gap["stopped"] == "optimal")
    for round_ in gap["rounds"]:
        assert round_["corridor_boxes"] > 0 and round_["cell"] > 0
