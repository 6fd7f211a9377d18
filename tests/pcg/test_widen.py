"""pcg.widen: one convex program widens the footpad segments of a whole gait.

Widened gaits are realised (pcg.gait) and run through the independent checker
(tests/plan_checker.py). On a hand-made path with a single free placement the optimum is known:
the whole feasible range of that placement, which contains the original. On gaits of the
automatic mode, the segments are shrunk to a fifth around their midpoints and widened again: the
program must at least recover the plan's own tolerance (the plan's segments are feasible for it).
"""

from __future__ import annotations

import functools

import numpy as np
import plan_checker as oracle
import pytest
from support import assert_checked, run, steps_to_result, tunnel_of
from test_gait import HAND, HAND_PATH, HAND_WALLS
from tunnels import CONE_CENTRE, CONE_WIDTHS, SMALL_BEND_CENTRE, SMALL_BEND_WIDTHS, R, corridor

from pcg.gait import realise
from pcg.search import BoxPath
from pcg.widen import widen_path

MIN_WIDTH = 0.01 * R


def widen(req: dict, path: BoxPath, walls, min_width: float = MIN_WIDTH) -> BoxPath:
    start, target = np.array(req["start"], float), np.array(req["target"], float)
    mu, radius = float(req["friction"]), float(req["robot_radius"])
    return widen_path(tunnel_of(req), path, walls, start, target, mu, radius, min_width)


def realised(req: dict, path: BoxPath, walls) -> dict:
    start, target = np.array(req["start"], float), np.array(req["target"], float)
    start_walls = tuple(int(w) for w in oracle.wall_of(req, start) - 1)
    target_walls = tuple(int(w) for w in oracle.wall_of(req, target) - 1)
    steps = realise(path, start, target, walls, start_walls, target_walls, tunnel_of(req))
    return steps_to_result(steps)


def placements(path: BoxPath) -> list[tuple[int, int, int]]:
    """(limb, first state, next move) of every placement that is not the limb's last."""
    k = path.lower.shape[0]
    limbs = path.limb.tolist()
    out = []
    for limb in range(3):
        moves = [i for i in range(k + 1) if limbs[i] == limb]
        out += [(limb, a, b) for a, b in zip(moves[:-1], moves[1:], strict=True)]
    return out


def segment(path: BoxPath, limb: int, nxt: int) -> tuple[float, float]:
    """A placement's segment: the limb's interval in the last state before its next move."""
    return float(path.lower[nxt - 1, limb]), float(path.upper[nxt - 1, limb])


def log_width(path: BoxPath) -> float:
    return sum(np.log(hi - lo) for lo, hi in (segment(path, l, n) for l, _, n in placements(path)))


# ----------------------------------------------------------------- a single free placement


def test_a_single_placement_gets_its_whole_feasible_range():
    # Limb 3's stay (states 0 and 1) is the only placement that is not final. It is braced by
    # limb 1 (height 20) iff its height is below 60, i.e. s < 360; wall 2 starts at s = 300.
    widened = widen(HAND, HAND_PATH, HAND_WALLS)
    lo, hi = segment(widened, 2, 2)
    assert lo <= 345 and hi >= 350  # contains the original [345, 350]
    assert lo == pytest.approx(300.0, abs=1e-6)
    assert 359.99 < hi < 360.0
    # Both states see the same segment; the other limbs keep their fixed footholds.
    np.testing.assert_array_equal(widened.lower[:, 2], [lo, lo])
    np.testing.assert_array_equal(widened.upper[:, 2], [hi, hi])
    np.testing.assert_array_equal(widened.lower[:, :2], [[280, 310], [280, 335]])
    np.testing.assert_array_equal(widened.upper[:, :2], [[280, 310], [280, 335]])
    assert_checked(HAND, realised(HAND, widened, HAND_WALLS), min_segment=MIN_WIDTH)
    # Maximal: moving either end out by R / 1000 leaves the wall or breaks the gait.
    for grown in ((lo - 1e-3 * R, hi), (lo, hi + 1e-3 * R)):
        wider = BoxPath(
            widened.lower.copy(), widened.upper.copy(), widened.point, widened.box, widened.limb
        )
        wider.lower[:, 2], wider.upper[:, 2] = grown
        assert oracle.check_plan(HAND, realised(HAND, wider, HAND_WALLS)), grown


def test_a_large_tolerance_that_fits_is_met():
    # 0.5 R = 30 is asked for; limb 3's feasible range is 60 wide.
    widened = widen(HAND, HAND_PATH, HAND_WALLS, min_width=0.5 * R)
    lo, hi = segment(widened, 2, 2)
    assert hi - lo >= 0.5 * R
    assert_checked(HAND, realised(HAND, widened, HAND_WALLS), min_segment=0.5 * R)


def test_a_path_without_free_placements_is_left_alone():
    # Limb 3's only move is its last (exactly onto its target), then limb 2 enters T.
    last_only = BoxPath(
        HAND_PATH.lower[:1],
        HAND_PATH.upper[:1],
        HAND_PATH.point[:1],
        HAND_PATH.box[:1],
        np.array([2, 1]),
    )
    assert widen(HAND, last_only, HAND_WALLS[:1]) is last_only


# ------------------------------------------------------------------ gaits of the auto mode


def path_of_steps(steps: list[dict]) -> tuple[BoxPath, list[tuple[int, int, int]]]:
    """The box path whose states are a plan's intermediate steps (segments as intervals)."""
    inner = steps[1:-1]
    k = len(inner)
    seg = np.array([s["segments"] for s in inner], float).reshape(k, 3, 2)
    limbs = np.array([s["moved_limb"] - 1 for s in steps[1:]])
    point = np.zeros((k, 3), bool)
    for limb in range(3):
        moves = np.flatnonzero(limbs == limb)
        point[: moves[0] if moves.size else k, limb] = True
    walls = [tuple(w - 1 for w in s["walls"]) for s in inner]
    return BoxPath(seg[..., 0], seg[..., 1], point, np.arange(k), limbs), walls


@functools.cache
def auto_gait(name: str):
    req = {
        "cone": corridor(CONE_CENTRE, CONE_WIDTHS),
        "bend": corridor(SMALL_BEND_CENTRE, SMALL_BEND_WIDTHS),
    }[name]
    output, result = run(req)
    assert output.status == "found"
    return req, *path_of_steps(result["steps"])


@pytest.mark.parametrize("name", ["cone", "bend"])
def test_shrunk_gaits_widen_back_to_the_plans_tolerance(name):
    req, planned, walls = auto_gait(name)
    assert_checked(req, realised(req, planned, walls))  # the reconstruction is faithful
    assert len(placements(planned)) >= 3
    mid, half = 0.5 * (planned.lower + planned.upper), 0.5 * (planned.upper - planned.lower)
    shrunk = BoxPath(mid - 0.2 * half, mid + 0.2 * half, planned.point, planned.box, planned.limb)
    widened = widen(req, shrunk, walls)
    shrunk_widths = [np.subtract(*segment(shrunk, l, n)[::-1]) for l, _, n in placements(shrunk)]
    floor = min(min(w, MIN_WIDTH) for w in shrunk_widths)
    assert_checked(req, realised(req, widened, walls), min_segment=floor * (1 - 1e-6))
    for (limb, _, nxt), width in zip(placements(shrunk), shrunk_widths, strict=True):
        lo, hi = segment(widened, limb, nxt)
        assert hi - lo >= min(width, MIN_WIDTH) * (1 - 1e-6)
        # The program does not require containment, but the shrunk segments sit at the centres
        # of the plan's optimum, which it recovers: widening here only ever grows a segment.
        s_lo, s_hi = segment(shrunk, limb, nxt)
        assert lo <= s_lo + 1e-9 and s_hi <= hi + 1e-9
    # The plan's own segments are feasible for this program, so its optimum is no worse.
    n = len(placements(planned))
    assert log_width(widened) >= log_width(planned) - 1e-3 * n
    assert log_width(widened) > log_width(shrunk) + n * np.log(4)


def _reach_rows_loop(tunnel, walls, placement, fixed, radius, n, size):
    """pcg.widen's reach rows as it built them before, one cone at a time."""
    from pcg.conic import SparseRows
    from pcg.constraints import CORNER_SIGNS

    data, rows, cols, rhs = [], [], [], []
    row = 0
    for j in range(placement.shape[0]):
        on = list(walls[j])
        for corner, signs in enumerate(CORNER_SIGNS):
            z = 2 * n + 2 * (8 * j + corner)
            for l in range(3):
                tangent = tunnel.tangent[on[l]]
                base = (tunnel.start[on[l]] - tunnel.offset[on[l]] * tangent) / radius
                end = 0 if signs[l] < 0 else 1
                p = placement[j, l]
                for axis in range(2):
                    rows += [row + 1 + axis]
                    cols += [z + axis]
                    data += [1.0]
                    if p >= 0:
                        rows += [row + 1 + axis]
                        cols += [p if end == 0 else n + p]
                        data += [-tangent[axis]]
                point = base if p >= 0 else base + tangent * fixed[j, l, end]
                rhs.append([1.0 - 1e-7, *point])
                row += 3
    return SparseRows.of((row, size), data, rows, cols), np.array(rhs, float).reshape(-1)


@pytest.mark.parametrize("seed", range(5))
def test_reach_rows_are_the_cone_by_cone_rows(seed):
    from pcg.conic import CscMatrix
    from pcg.widen import _reach_rows

    rng = np.random.default_rng(seed)
    tunnel = tunnel_of(corridor(SMALL_BEND_CENTRE, SMALL_BEND_WIDTHS))
    k, n = int(rng.integers(1, 12)), 7
    walls = [tuple(int(w) for w in rng.integers(0, tunnel.n_walls, 3)) for _ in range(k)]
    placement = np.where(rng.random((k, 3)) < 0.4, -1, rng.integers(0, n, (k, 3)))
    fixed = rng.uniform(0, 5, (k, 3, 2))
    size = 2 * n + 2 * k * 8 + n
    ours = _reach_rows(tunnel, walls, placement, fixed, R, n, size)
    theirs = _reach_rows_loop(tunnel, walls, placement, fixed, R, n, size)
    a, b = CscMatrix.from_rows(ours[0]), CscMatrix.from_rows(theirs[0])
    for x, y in ((a.data, b.data), (a.indices, b.indices), (a.indptr, b.indptr)):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(ours[1], theirs[1])
