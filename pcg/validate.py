"""Input checks that the pipeline runs before any work: numbers, ranges, start and target."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .constraints import (
    EQUILIBRIUM_MARGIN,
    PAIR_LIMBS,
    cell_constraints,
    enclosing_radius,
    limb_points,
    pair_margins,
)
from .errors import InfeasiblePosture, InvalidRequest
from .model import PlanInput
from .tunnel import Tunnel, WallTriple, build_tunnel, wall_triple


def _positive(value: float, field: str) -> float:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise InvalidRequest(field, "must be a finite number")
    if value <= 0:
        raise InvalidRequest(field, f"must be greater than 0, got {value}")
    return float(value)


@dataclass(frozen=True)
class Endpoints:
    """The checked start and target postures S and T.

    start, target : (3,) float, s of each limb, clipped to [0, L].
    start_walls, target_walls : (3,) int, the 0-based wall of each limb.
    start_liftable, target_liftable : (3,) bool, the limbs that may be lifted from the posture
        (those of its limb pairs in equilibrium).
    """

    start: np.ndarray
    target: np.ndarray
    start_walls: np.ndarray
    target_walls: np.ndarray
    start_liftable: np.ndarray
    target_liftable: np.ndarray

    @property
    def start_wall_triple(self) -> WallTriple:
        return wall_triple(self.start_walls)

    @property
    def target_wall_triple(self) -> WallTriple:
        return wall_triple(self.target_walls)


def validate(problem: PlanInput) -> tuple[Tunnel, Endpoints]:
    """Check every field; return the tunnel and the checked start and target postures.

    Raises InvalidRequest (or InfeasiblePosture for start and target) naming the field at
    fault."""
    tunnel = build_tunnel(problem.walls)
    _positive(problem.friction, "friction")
    radius = _positive(problem.robot_radius, "robot_radius")
    p = problem.cubes_per_cell
    if not (p == "auto" or (isinstance(p, int) and not isinstance(p, bool) and p >= 1)):
        raise InvalidRequest("cubes_per_cell", f'must be a positive integer or "auto", got {p!r}')
    frac = problem.options.min_segment_fraction
    if not (0 < frac <= 0.5):
        raise InvalidRequest("min_segment_fraction", f"must be in (0, 0.5], got {frac}")
    start, start_walls, start_liftable = _endpoint(tunnel, problem, "start", radius)
    target, target_walls, target_liftable = _endpoint(tunnel, problem, "target", radius)
    return tunnel, Endpoints(
        start, target, start_walls, target_walls, start_liftable, target_liftable
    )


def _endpoint(
    tunnel: Tunnel, problem: PlanInput, name: str, radius: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The posture ``name`` ("start" or "target") checked: its s (3,), walls (3,) and
    liftable limbs (3,)."""
    posture = np.asarray(getattr(problem, name), dtype=float)
    if posture.shape != (3,):
        raise InvalidRequest(name, "must hold exactly 3 footholds (s of limbs 1, 2, 3)")
    if not np.all(np.isfinite(posture)):
        raise InvalidRequest(name, "footholds must be finite numbers")
    total = tunnel.total_length
    for limb, s in enumerate(posture):
        if not (-1e-9 <= s <= total + 1e-9):
            raise InvalidRequest(
                f"{name}[{limb}]",
                f"foothold s = {s:g} is outside the walls' range [0, {total:g}]",
            )
    posture = np.clip(posture, 0.0, total)
    walls = wall_triple(tunnel.wall_of(posture))
    liftable = _check_posture(tunnel, name, posture, walls, problem.friction, radius)
    return posture, np.array(walls), liftable


def _check_posture(
    tunnel: Tunnel,
    name: str,
    posture: np.ndarray,
    walls: tuple[int, int, int],
    mu: float,
    radius: float,
) -> np.ndarray:
    points = limb_points(tunnel, posture, walls)
    need = float(enclosing_radius(points))
    if need > radius:
        raise InfeasiblePosture(
            name,
            f"footholds are out of reach: they need a robot radius of "
            f"{need:.2f}, more than robot_radius {radius:g}",
        )
    cell = cell_constraints(tunnel, walls, mu)
    value = pair_margins(cell, posture[None], posture[None])[0]
    ok = value < -EQUILIBRIUM_MARGIN * radius
    if ok.sum() >= 2:
        return ok
    reasons = []
    for pair, (l, m) in enumerate(PAIR_LIMBS):
        if ok[pair]:
            continue
        if walls[l] == walls[m]:
            reasons.append(
                f"limbs {l + 1} and {m + 1} are both on wall {walls[l] + 1}, so they "
                "cannot brace each other"
            )
        else:
            reasons.append(
                f"limbs {l + 1} and {m + 1} (walls {walls[l] + 1} and {walls[m] + 1}) are "
                "not in equilibrium: the line between them leaves a friction cone"
            )
    raise InfeasiblePosture(
        name, "not a gait-feasible posture: it needs two braced limb pairs; " + "; ".join(reasons)
    )
