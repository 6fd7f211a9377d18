"""Step 4 (pcg.search): the implicit search over cubes against the paper's full sub-cube graph
and the brute-force optimum.

On tunnels small enough for the full arrangement, PlanOptions(arrangement="lazy") and
arrangement="full" must give the same number of exchanges (or both no_path). Start and target
postures come from the examples' generators and from centres of the tunnel's own cubes (so that
gaits exist even for small p). A gait in cubes is a real gait (the checker accepts it), so it
never takes fewer exchanges than the brute-force reference (tests/reference_planner.py) on a
grid of the exact feasible set, and a gait exists only where the reference finds one. At
SWEEP_SPACING the reference gives the same counts as at spacing 3 on all these requests.
"""

from __future__ import annotations

import functools
import json

import numpy as np
import pytest
from reference_planner import reference_exchanges
from support import plan_checked
from tunnels import (
    CONE_CENTRE,
    CONE_WIDTHS,
    NARROW_CENTRE,
    NARROW_WIDTHS,
    STRAIGHT,
    STRAIGHT_WALLS,
    R,
    corridor,
    request,
    with_mode,
)

PS = (2, 3, 4, 5)
SWEEP_SPACING = 5.0


@functools.cache
def natural(name: str) -> dict:
    if name == "straight":
        return STRAIGHT
    centre, widths = {"cone": (CONE_CENTRE, CONE_WIDTHS), "narrow": (NARROW_CENTRE, NARROW_WIDTHS)}[
        name
    ]
    req = corridor(centre, widths)
    assert req is not None
    return req


def exchanges_both(req: dict) -> dict[str, int | None]:
    """Exchanges of the lazy and the full search; both plans go through the checker."""
    out = {}
    for arrangement in ("lazy", "full"):
        output, _ = plan_checked(with_mode(req, req["cubes_per_cell"], arrangement=arrangement))
        out[arrangement] = output.exchanges
    return out


def no_shorter_than_the_reference(req: dict, exchanges: int | None) -> bool:
    """A found gait takes at least the reference's exchanges (and then the reference has one)."""
    if exchanges is None:
        return True
    best = reference_exchanges(with_mode(req, "auto"), SWEEP_SPACING)
    return best is not None and exchanges >= best


@pytest.mark.parametrize("p", PS)
@pytest.mark.parametrize("name", ["straight", "cone", "narrow"])
def test_lazy_matches_full_on_the_generated_postures(name, p):
    req = with_mode(natural(name), p)
    got = exchanges_both(req)
    assert got["lazy"] == got["full"], got
    assert no_shorter_than_the_reference(req, got["lazy"]), got


@functools.cache
def centre_pairs(name: str, p: int, count: int = 8) -> list[dict]:
    """Requests between centres of two of the tunnel's p-cubes (rounded to 0.01) that differ
    in every foothold by more than 1, in different sets; deterministic."""
    base = with_mode(natural(name), p)
    cubes = plan_checked(base)[0].cubes
    wide = np.flatnonzero(np.min(cubes.upper - cubes.lower, axis=1) > 2.0)
    centres = np.round(0.5 * (cubes.lower + cubes.upper), 2)
    rng = np.random.default_rng(100 * p + len(name))
    pairs = []
    for _ in range(400):
        i, j = rng.choice(wide, size=2, replace=False)
        if cubes.set_index[i] == cubes.set_index[j]:
            continue
        if np.min(np.abs(centres[i] - centres[j])) <= 1.0:
            continue
        pairs.append(dict(base, start=centres[i].tolist(), target=centres[j].tolist()))
        if len(pairs) == count:
            break
    return pairs


@pytest.mark.parametrize("p", PS)
@pytest.mark.parametrize("name", ["straight", "cone", "narrow"])
def test_lazy_matches_full_between_cube_centres(name, p):
    mismatches = []
    for req in centre_pairs(name, p):
        got = exchanges_both(req)
        if got["lazy"] != got["full"] or not no_shorter_than_the_reference(req, got["lazy"]):
            mismatches.append(f"{got}: {json.dumps(req)}")
    assert not mismatches, "lazy != full, or shorter than the reference:\n" + "\n".join(mismatches)


def test_centre_pairs_do_find_gaits():
    # The sweep above is not vacuous: many of its requests have gaits.
    found = sum(
        plan_checked(req)[0].status == "found"
        for name in ("cone", "narrow")
        for req in centre_pairs(name, 5)
    )
    assert found >= 8


# ------------------------------------------------- small cases against the brute-force optimum
#
# tests/reference_planner.py searches a grid of the exact feasible set; at the spacings used here
# its count does not change between spacing 5 and 2, so it is taken as the optimum. A gait in
# cubes is a real gait (the checker accepts it), so it can never take fewer exchanges than the
# optimum; the literal searches may take more, since the cubes cover only part of each set.


def optimum(req: dict) -> int | None:
    """The reference count, asserted stable between grid spacings 5 and 2."""
    req = with_mode(req, "auto")  # the reference ignores the mode: one cache entry for all p
    coarse, fine = reference_exchanges(req, 5.0), reference_exchanges(req, 2.0)
    assert coarse == fine, (coarse, fine)
    return fine


@pytest.mark.parametrize("p", [2, 5, 10])
def test_a_one_limb_move_takes_one_exchange_in_both_searches(p):
    # Only limb 3 moves, from height 30 to 40 on wall 2, while limbs 1 and 2 stay braced. Both
    # searches move limb 3 straight from S to T: one exchange, the optimum (S and T differ).
    req = with_mode(request(STRAIGHT_WALLS, [280, 310, 330], [280, 310, 340]), p)
    assert optimum(req) == 1
    assert exchanges_both(req) == {"lazy": 1, "full": 1}
    assert plan_checked(with_mode(req, "auto"))[0].exchanges == 1


@pytest.mark.parametrize("p", [5, 10])
def test_two_limb_moves_take_longer_in_cubes_than_the_optimum(p):
    # Limbs 2 and 3 each move up 20 on wall 2 (optimum: 2 exchanges). The searches agree with
    # each other, and their gait is longer than the optimum (5 exchanges when this was
    # written): a limb can only be placed where the p cubes of a set reach. The automatic
    # mode (grid boxes, long strides) finds the optimum.
    req = with_mode(request(STRAIGHT_WALLS, [280, 310, 330], [280, 330, 350]), p)
    best = optimum(req)
    assert best == 2
    got = exchanges_both(req)
    assert got["lazy"] == got["full"] and got["lazy"] > best, got
    assert plan_checked(with_mode(req, "auto"))[0].exchanges == best


def test_neither_search_connects_through_slivers():
    # Cone corridor, p = 5: cubes of different sets overlap by about 1e-8 on limb 2's axis
    # (asserted below), less than the 1e-9 R = 6e-8 that both searches require of a shared
    # projection. The full arrangement drops such slivers as the lazy search does, so they
    # agree, and no footpad segment of the full search's gait is narrower than 1e-9 R.
    req = request(
        corridor(CONE_CENTRE, CONE_WIDTHS)["tunnel"]["walls"],
        [155.62588330429043, 38.761894030029836, 162.28133857794637],
        [65.77130269494037, 61.00353411631396, 139.95072355297685],
        5,
    )
    cubes = plan_checked(req)[0].cubes
    lo, hi = cubes.lower[:, 1], cubes.upper[:, 1]
    overlap = np.minimum(hi[:, None], hi[None]) - np.maximum(lo[:, None], lo[None])
    other_set = cubes.set_index[:, None] != cubes.set_index[None]
    assert np.any((overlap > 0) & (overlap < 1e-9 * R) & other_set)
    got = exchanges_both(req)
    assert got["lazy"] == got["full"], got
    assert got["lazy"] >= optimum(req)
    full, result = plan_checked(with_mode(req, 5, arrangement="full"))
    widths = [hi - lo for step in result["steps"][1:-1] for lo, hi in step["segments"] if hi > lo]
    assert min(widths) >= 1e-9 * R


def test_lazy_search_reports_its_states():
    # Limb 1 moves down 10; it can only be lifted once limbs 2 and 3 brace each other, which
    # on one wall they never do: limb 2 or 3 has to cross to wall 1 and back (optimum 3).
    req = with_mode(request(STRAIGHT_WALLS, [280, 310, 330], [270, 310, 330]), 5)
    out, _ = plan_checked(req)
    assert out.status == "found" and out.exchanges == optimum(req) == 3
    graph = out.graph
    assert graph.implicit
    assert out.stats.graph_nodes == len(graph.nodes) > 0
    # Every edge joins a parent state to a child state with a valid limb.
    assert graph.edges.shape[1] == 2 and np.all((graph.edge_limb >= 0) & (graph.edge_limb < 3))
