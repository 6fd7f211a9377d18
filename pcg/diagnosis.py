"""Why no gait was found: how far the reachable postures get and which walls they never touch."""

from __future__ import annotations

import numpy as np

from .model import Boxes, Diagnosis, PlanInput, Proof, Stats, Undecided
from .tunnel import Tunnel


def diagnose(
    tunnel: Tunnel,
    boxes: Boxes,
    box_walls: np.ndarray,
    reached: np.ndarray | list[int],
    start: np.ndarray,
    target: np.ndarray,
    problem: PlanInput,
    stats: Stats,
    proof: Proof | None = None,
    undecided: Undecided | None = None,
    start_walls: np.ndarray | None = None,
    target_walls: np.ndarray | None = None,
) -> Diagnosis:
    """The no-gait diagnosis from the searched ``boxes`` (their 0-based walls ``box_walls``
    (M, 3)) and the indices of those ``reached``; with a ``proof`` it reports the proof's
    reachable region, with ``undecided`` its reason. ``start_walls`` / ``target_walls``
    (0-based) are the postures' walls (default: ``tunnel.wall_of``)."""
    start_walls = tunnel.wall_of(start) if start_walls is None else np.asarray(start_walls)
    target_walls = tunnel.wall_of(target) if target_walls is None else np.asarray(target_walls)
    reached = np.asarray(reached, dtype=int)
    if proof is not None:  # the proof's region is what a gait could reach at all
        touched = {w - 1 for w in proof.reached_walls}
    elif reached.size:
        touched = set(np.unique(np.asarray(box_walls)[reached]).tolist())
    else:
        touched = set()
    touched |= set(start_walls.tolist())
    never = [w + 1 for w in range(tunnel.n_walls) if w not in touched]
    target_wall_set = sorted(set(target_walls.tolist()))
    if reached.size:
        centres = 0.5 * (boxes.lower[reached] + boxes.upper[reached])
        gap = np.abs(centres - target[None]).max(axis=1)
        nearest = int(np.argmin(gap))
        closest = float(gap[nearest])
        closest_posture = centres[nearest].tolist()
    else:
        closest = float(np.abs(start - target).max())
        closest_posture = start.tolist()
    literal = problem.cubes_per_cell != "auto"
    finer = literal or bool(stats.detail.get("finer_may_help", False))
    if proof is not None:
        finer = False
        hint = (
            f"no gait exists: the outer cover with cells of {proof.resolution:.3g} disconnects "
            "start and target (a proof)"
        )
    elif undecided is not None:
        finer = True
        hint = f"undecided ({undecided.reason}): {undecided.message}"
    elif literal:
        hint = (
            'the paper\'s cubes may have lost connectivity; try cubes_per_cell "auto" or a larger p'
        )
    else:
        hint = "no gait at the finest grid allowed by the minimum footpad tolerance"
    blocked = [w + 1 for w in target_wall_set if w not in touched]
    message = (
        f"reachable postures touch walls {sorted(w + 1 for w in touched)} and never walls "
        f"{never}; the closest reachable posture is {closest:.1f} from the target in "
        f"contact c-space; {hint}"
    )
    return Diagnosis(
        sorted(w + 1 for w in touched), never, blocked, closest, closest_posture, finer, message
    )
