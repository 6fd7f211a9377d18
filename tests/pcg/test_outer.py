"""Unit tests of the outer cover's pieces (pcg.outer, pcg.certify); the soundness of its bounds
and proofs against every mode and the brute-force reference is tests/pcg/test_certify.py."""

from __future__ import annotations

import numpy as np
from support import run
from tunnels import example

from pcg.outer import _pair_slack, cell_counts, cover_cells
from pcg.tunnel import build_tunnel


def test_two_feet_on_one_wall_and_a_closed_vertex_are_never_braced():
    # Walls 1 -> 2 meet at a right-angle vertex: there d = 0, which every friction inequality
    # satisfies with equality; the exact pair test must decide from the directions d can take
    # (the sector between the walls), which meet both cones only for mu > tan 45 deg = 1.
    tunnel = build_tunnel(np.array([[[0, 100], [0, 0]], [[0, 0], [100, 0]]], float))
    near_vertex = (np.array([[90.0, 100.0]]), np.array([[0.0, 10.0]]))  # both touch (0, 0)
    assert _pair_slack(tunnel, 0.5, 0, 1, *near_vertex)[0] <= 1e-12
    assert _pair_slack(tunnel, 2.0, 0, 1, *near_vertex)[0] > 1e-3
    # Away from the vertex with mu = 0.5 the pair is still not braced (d along 45 degrees).
    assert (
        _pair_slack(tunnel, 0.5, 0, 1, np.array([[50.0, 60.0]]), np.array([[40.0, 50.0]]))[0]
        <= 1e-12
    )
    # The start footholds become point cells after every wall's regular cells.
    cells = cover_cells(tunnel, cell_counts(tunnel, 25.0), np.array([10.0, 20.0, 150.0]), [0, 0, 1])
    assert cells.regular[:-3].all() and not cells.regular[-3:].any()
    assert np.all(cells.upper[:-3] - cells.lower[:-3] <= 25.0 + 1e-9)


def test_a_time_budget_stops_the_refinement_with_a_valid_bound():
    # "optimal" would refine the paper example's cover to millions of boxes; one second of
    # budget past planning must stop it, keeping the best bound proven so far.
    out, _ = run(example("paper"), certify="optimal", time_budget=1.0)
    assert out.status == "found" and not out.certificate.optimal
    assert out.stats.detail["cover_stopped"] == "time_budget"
    assert 0 < out.certificate.lower_bound < out.exchanges
