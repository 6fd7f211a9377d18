"""Why no gait was found: how far the reachable postures get and which walls they never touch."""

from __future__ import annotations

import numpy as np


def diagnose(
    tunnel,
    boxes,
    box_walls,
    reached,
    start,
    target,
    problem,
    stats,
    proof=None,
    undecided=None,
    start_walls=None,
    target_walls=None,
) -> dict:
    """The no-gait diagnosis; with a ``proof`` (pcg.model.Proof) it reports the proof's
    reachable region, with ``undecided`` (pcg.model.Undecided) its reason. ``start_walls`` /
    ``target_walls`` (0-based) are the postures' walls (default: ``tunnel.wall_of``)."""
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
    target_walls = sorted(set(target_walls.tolist()))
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
        hint = stats.detail.get(
            "finer_hint", "no gait at the finest grid allowed by the minimum footpad tolerance"
        )
    blocked = [w + 1 for w in target_walls if w not in touched]
    message = (
        f"reachable postures touch walls {sorted(w + 1 for w in touched)} and never walls "
        f"{never}; the closest reachable posture is {closest:.1f} from the target in "
        f"contact c-space; {hint}"
    )
    return {
        "reached_walls": sorted(w + 1 for w in touched),
        "never_reached_walls": never,
        "target_walls_not_reached": blocked,
        "closest_distance": closest,
        "closest_posture": closest_posture,
        "finer_may_help": finer,
        "message": message,
    }
