"""Realise a box path as a 3-2-3 gait with contact-independent wall segments.

A limb keeps its foothold until it moves. While it stays, the search only ever cut its interval
down, so the interval of the last state before it moves again is valid for its whole stay: that
is its segment. A limb not yet moved keeps the start foothold (a point segment), and a limb
whose last move is behind it is placed exactly at its target foothold (a point segment, inside
its interval by construction of the search). Every limb keeps its wall while it stays: a foot
on a vertex shared by two walls is on the one wall its box names, and the target's feet are on
the target's walls (the searches enter T only from boxes on them).
"""

from __future__ import annotations

import numpy as np

from .model import Step
from .search import BoxPath
from .tunnel import Tunnel, wall_triple


def realise(
    path: BoxPath,
    start: np.ndarray,
    target: np.ndarray,
    state_walls: list[tuple[int, int, int]],
    start_walls: tuple[int, int, int],
    target_walls: tuple[int, int, int],
    tunnel: Tunnel,
) -> list[Step]:
    """Steps from S through every state of ``path`` to T.

    state_walls[i] gives the 0-based wall of each limb in state i.
    """
    k = path.lower.shape[0]
    limbs = path.limb  # limbs[i] enters state i; limbs[k] enters T
    segments = np.zeros((k + 2, 3, 2))
    segments[0] = np.stack([start, start], axis=1)
    segments[k + 1] = np.stack([target, target], axis=1)
    last_move = {
        limb: max(i for i in range(k + 1) if limbs[i] == limb) for limb in range(3) if limb in limbs
    }
    for limb in range(3):
        current = (start[limb], start[limb])
        for i in range(k):
            if limbs[i] == limb:
                if last_move[limb] == i:
                    current = (target[limb], target[limb])
                else:
                    # Stay lasts until the next move of this limb; take the last state's interval.
                    nxt = next(j for j in range(i + 1, k + 1) if limbs[j] == limb)
                    current = (path.lower[nxt - 1, limb], path.upper[nxt - 1, limb])
            segments[i + 1, limb] = current
    walls_seq = [start_walls] + list(state_walls) + [target_walls]
    steps = [make_step(tunnel, segments[0], walls_seq[0], None)]
    for i in range(1, k + 2):
        if walls_seq[i] == walls_seq[i - 1] and np.array_equal(segments[i], segments[i - 1]):
            # A limb lifted and put back on the very foothold it left (its start, which is
            # also its target, on the same wall): no exchange, and the step is dropped.
            continue
        steps.append(make_step(tunnel, segments[i], walls_seq[i], int(limbs[i - 1])))
    return steps


def make_step(
    tunnel: Tunnel, segments: np.ndarray, walls: tuple[int, int, int], moved: int | None
) -> Step:
    """A posture with footholds at the segments' midpoints; walls and moved limb 0-based."""
    footholds = segments.mean(axis=1)
    w = list(walls)
    points = tunnel.start[w] + (footholds - tunnel.offset[w])[:, None] * tunnel.tangent[w]
    return Step(
        footholds=footholds,
        points=points,
        walls=wall_triple(int(x) + 1 for x in walls),
        moved_limb=None if moved is None else moved + 1,
        segments=segments.copy(),
    )
