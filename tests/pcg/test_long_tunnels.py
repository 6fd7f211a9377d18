"""What keeps a long tunnel's plan within memory, on small tunnels: phase A's level is dropped
while phase B runs and built again only when it is chosen after all (the output must be the
same as if it had been kept); the search and output arrays use small integer dtypes."""

from __future__ import annotations

import numpy as np
import pytest
from plan_checker import assert_valid_plan
from support import output_to_result, planning_before_auto, request_to_input
from tunnels import STRAIGHT

from pcg import auto
from pcg.pipeline import plan

# The straight tunnel with footpad tolerances of R/2: phase A (floor R/20) finds a gait whose
# widened segments fall short of R/2, phase B (cells of R/2) finds none, so phase A's level is
# the one chosen and is built again.
HALF_R = 0.5


def _request(certify: str = "off") -> dict:
    return {**STRAIGHT, "min_segment_fraction": HALF_R, "certify": certify}


@pytest.fixture(scope="module")
def rebuilt_and_kept():
    """plan_auto's output when phase B failed and phase A's level was built again, and phase
    A's output kept in memory all along (a persisting run has phase A alone)."""
    problem, planning = planning_before_auto(request_to_input(_request()))
    rebuilt = auto.plan_auto(planning, problem)
    levels = planning.stats.detail["grid_levels"]
    rebuilt_flag = planning.stats.detail.get("grid_level_rebuilt")
    problem, planning = planning_before_auto(request_to_input(_request()))
    kept = auto.plan_auto(planning, problem, persist=True)
    return rebuilt, kept, levels, rebuilt_flag, planning.stats.detail["grid_levels"]


def test_phase_a_is_chosen_and_rebuilt(rebuilt_and_kept):
    _, _, levels, flag, kept_levels = rebuilt_and_kept
    assert flag is True
    # Phase B enumerated and found nothing; the rebuild is no new level.
    assert [h["floor"] for h in levels][-1] > [h["floor"] for h in levels][0]
    assert levels[-1]["exchanges"] is None
    assert levels[: len(kept_levels)] == kept_levels


def test_rebuilt_output_is_identical_to_the_kept_one(rebuilt_and_kept):
    rebuilt, kept, _, _, _ = rebuilt_and_kept
    assert rebuilt.path is not None and kept.path is not None
    for name in ("lower", "upper", "point", "box", "limb"):
        np.testing.assert_array_equal(getattr(rebuilt.path, name), getattr(kept.path, name))
    for name in ("lower", "upper", "set_index", "orientation", "liftable", "walls"):
        np.testing.assert_array_equal(getattr(rebuilt.boxes, name), getattr(kept.boxes, name))
    assert rebuilt.graph is not None and kept.graph is not None
    np.testing.assert_array_equal(rebuilt.graph.edges, kept.graph.edges)
    np.testing.assert_array_equal(rebuilt.graph.edge_limb, kept.graph.edge_limb)
    np.testing.assert_array_equal(rebuilt.graph.nodes.set_index, kept.graph.nodes.set_index)
    np.testing.assert_array_equal(rebuilt.reached, kept.reached)
    np.testing.assert_array_equal(rebuilt.box_walls, kept.box_walls)
    assert rebuilt.used_sets == kept.used_sets
    assert len(rebuilt.boxes) > 100_000  # a real level, not an empty one


def test_the_plan_with_a_rebuilt_level_is_valid():
    document = _request(certify="bound")
    out = plan(request_to_input(document))
    assert out.stats.detail.get("grid_level_rebuilt") is True
    result = output_to_result(out)
    assert result["status"] == "found"
    assert_valid_plan(document, result)


def test_search_and_output_arrays_are_small_and_match_the_search(rebuilt_and_kept):
    kept = rebuilt_and_kept[1]
    graph = kept.graph
    assert graph.edges.dtype == np.int32 and graph.edge_limb.dtype == np.int8
    assert kept.boxes.orientation.dtype == np.int8 and kept.reached.dtype == np.int32
    # The graph is the search tree: every reached box but the start has one edge into it.
    assert graph.edges.shape[0] == kept.reached.size - 1
    assert set(graph.edges[:, 1].tolist()) < set(kept.reached.tolist())
    # Orientation -1 where all three limbs lift, else the one that does not.
    lift = kept.boxes.liftable
    expected = np.where(lift.all(axis=1), -1, np.argmin(lift, axis=1))
    np.testing.assert_array_equal(kept.boxes.orientation, expected)
