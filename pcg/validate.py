"""Input checks that the pipeline runs before any work: numbers, ranges, start and target.

Magnitudes. The planner's margins are fractions of the tunnel's length scale
(:func:`planning_radius`: the robot radius R, capped at the tunnel's bounding-box diagonal) and
its friction rows are normalised, so a problem scaled by any factor within the bounds below
plans the same. What float64 cannot hold exactly enough is refused, naming the field:

- coordinates: |x| <= MAX_COORDINATE (1e9, :mod:`pcg.bounds`), walls longer than 1e-9 of the
  tunnel's extent;
- robot_radius <= MAX_ROBOT_RADIUS (1e9); a larger R changes nothing once it exceeds the
  tunnel (it is capped at the diagonal);
- friction <= MAX_FRICTION (1e6): the cone quantity mu d.n - |d.t| then carries rounding of
  about 1e-16 mu |d| <= 2e-10 times the length scale, below the 1e-9 slack of the model (and a
  cone of mu = 1e6 is a half-plane to within a microradian, so larger values add nothing);
- the length scale must be at least MIN_SCALE_FRACTION (1e-6) of the tunnel's extent (its
  total wall length and largest |coordinate|): s and the points are computed with absolute
  rounding of about 1e-16 of the extent, which must stay far below the equilibrium margin
  (1e-6 of the length scale) and the reach margin (1e-9 of it);
- and at least MIN_LENGTH_SCALE (1e-3 of the length unit): the stages' equality tests of
  footholds (start = target, shared interval ends) use 1e-9 (1 + |s|), relative for |s| >= 1
  and absolute below, which at 1e-3 is 1e-6 of the scale, the equilibrium margin itself.

Walls. A start or target foothold is an s on a wall: the wall named in ``start_walls`` /
``target_walls``, which must hold s to within RANGE_SLACK, or by default the wall holding s, the
later one at a vertex (within RANGE_SLACK of it). An s at the end of one wall and the start of
the next that do not join (further apart than JOIN_FRACTION) names two points: refused unless
a wall is named.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .bounds import MAX_FRICTION, MAX_ROBOT_RADIUS, MIN_LENGTH_SCALE, MIN_SCALE_FRACTION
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

RANGE_SLACK = 1e-9  # footholds this far (times the length scale) outside [0, L] are clipped
JOIN_FRACTION = 1e-6
"""Walls whose end and start are closer than this (times the length scale) join at a vertex:
the checker's tolerance for points (tests/plan_checker.py), below which two points are one."""


def _positive(value: float, field: str, largest: float) -> float:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise InvalidRequest(field, "must be a finite number")
    if value <= 0:
        raise InvalidRequest(field, f"must be greater than 0, got {value}")
    if value > largest:
        raise InvalidRequest(field, f"must be at most {largest:g}, got {value:g}")
    return float(value)


def planning_radius(tunnel: Tunnel, robot_radius: float) -> float:
    """The robot radius the planner works with: R, capped at the tunnel's bounding-box diagonal.

    Any three points of the tunnel fit in a disc of half the diagonal, so a larger R makes no
    posture more or less feasible; the cap keeps every tolerance that is a fraction of R
    (equilibrium margins, footpad tolerances, grid sizes) at the scale of the tunnel itself.
    """
    return min(float(robot_radius), tunnel.diagonal)


def _check_scale(tunnel: Tunnel, robot_radius: float) -> float:
    """The length scale (planning_radius), refused when float64 cannot resolve it."""
    scale = planning_radius(tunnel, robot_radius)
    farthest = float(np.max(np.abs(np.concatenate([tunnel.start, tunnel.end]))))
    extent = max(tunnel.total_length, farthest)
    if scale < MIN_LENGTH_SCALE:
        small_robot = robot_radius < tunnel.diagonal
        raise InvalidRequest(
            "robot_radius" if small_robot else "tunnel.walls",
            f"{'the robot radius' if small_robot else 'the tunnel diagonal'} {scale:g} is less "
            f"than {MIN_LENGTH_SCALE:g} of the length unit, too small for the planner's "
            "tolerances: use a smaller unit",
        )
    if scale >= MIN_SCALE_FRACTION * extent:
        return scale
    if robot_radius < tunnel.diagonal:
        raise InvalidRequest(
            "robot_radius",
            f"{robot_radius:g} is too small for this tunnel: it must be at least "
            f"{MIN_SCALE_FRACTION:g} of the tunnel's extent {extent:g} (its total wall length "
            "and largest |coordinate|) for float64 geometry; move the origin closer or plan a "
            "shorter tunnel",
        )
    raise InvalidRequest(
        "tunnel.walls",
        f"the tunnel is {tunnel.diagonal:g} across but lies {farthest:g} from the origin, more "
        f"than {1 / MIN_SCALE_FRACTION:g} times its size; move the origin closer",
    )


@dataclass(frozen=True)
class Endpoints:
    """The checked start and target postures S and T.

    start, target : (3,) float, s of each limb, clipped to [0, L] and into its wall.
    start_walls, target_walls : (3,) int, the 0-based wall of each limb: the one the request's
        ``start_walls`` / ``target_walls`` names, else the wall whose interval holds s, the
        later of two walls joined at a vertex s is on (docs/contract.md, "Footholds on a
        vertex"). The feet are on these walls at S and must be on them at T.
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
    def unmoved_at_target(self) -> np.ndarray:
        """(3,) bool: the limbs whose start foothold is their target foothold, the same s on
        the same wall (a limb left there needs no exchange)."""
        same_s = np.abs(self.start - self.target) <= 1e-9 * (1 + np.abs(self.target))
        return same_s & (self.start_walls == self.target_walls)

    @property
    def start_wall_triple(self) -> WallTriple:
        return wall_triple(self.start_walls)

    @property
    def target_wall_triple(self) -> WallTriple:
        return wall_triple(self.target_walls)


def validate(problem: PlanInput) -> tuple[Tunnel, Endpoints]:
    """Check every field; return the tunnel and the checked start and target postures.

    Raises InvalidRequest (or InfeasiblePosture for start and target) naming the field at
    fault. The postures' margins are relative to :func:`planning_radius`."""
    tunnel = build_tunnel(problem.walls)
    _positive(problem.friction, "friction", MAX_FRICTION)
    radius = _check_scale(tunnel, _positive(problem.robot_radius, "robot_radius", MAX_ROBOT_RADIUS))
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
    slack = RANGE_SLACK * radius
    for limb, s in enumerate(posture):
        if not (-slack <= s <= total + slack):
            raise InvalidRequest(
                f"{name}[{limb}]",
                f"foothold s = {s:g} is outside the walls' range [0, {total:g}]",
            )
    posture = np.clip(posture, 0.0, total)
    named = getattr(problem, f"{name}_walls")
    if named is None:
        join = JOIN_FRACTION * radius
        walls = wall_triple(
            _default_wall(tunnel, name, limb, float(s), slack, join)
            for limb, s in enumerate(posture)
        )
    else:
        walls = _named_walls(tunnel, name, posture, named, slack)
    for limb, wall in enumerate(walls):  # an s within the slack of its wall's ends: onto them
        lo = tunnel.offset[wall]
        posture[limb] = np.clip(posture[limb], lo, lo + tunnel.length[wall])
    liftable = _check_posture(
        tunnel, name, posture, walls, problem.friction, radius, float(problem.robot_radius)
    )
    return posture, np.array(walls), liftable


def _default_wall(tunnel: Tunnel, name: str, limb: int, s: float, slack: float, join: float) -> int:
    """The wall of an s no wall was named for: the one wall whose interval holds it, the later
    of two walls that join at a vertex it is on (to within ``slack``). An s at the end of one
    wall and the start of the next that do not join names two different points: refused."""
    holding = tunnel.walls_holding(s, slack)
    if len(holding) < 2:
        return holding[0]
    before = holding[0]
    gap = tunnel.gap_after(before)
    if gap <= join:
        return holding[1]
    end, begin = tunnel.end[before], tunnel.start[before + 1]
    raise InvalidRequest(
        f"{name}[{limb}]",
        f"s = {s:g} is both the end of wall {before + 1} ({end[0]:g}, {end[1]:g}) and the start "
        f"of wall {before + 2} ({begin[0]:g}, {begin[1]:g}), walls {gap:g} apart: name the wall "
        f"in {name}_walls",
    )


def _named_walls(
    tunnel: Tunnel, name: str, posture: np.ndarray, named: tuple[int, ...], slack: float
) -> WallTriple:
    """The 0-based walls of ``{name}_walls`` (1-based), each checked to hold its limb's s."""
    field = f"{name}_walls"
    if len(named) != 3:
        raise InvalidRequest(field, "must hold exactly 3 wall numbers (of limbs 1, 2, 3)")
    walls = []
    for limb, number in enumerate(named):
        where = f"{field}[{limb}]"
        if isinstance(number, bool) or not isinstance(number, (int, np.integer)):
            raise InvalidRequest(where, f"must be a wall number, got {number!r}")
        if not 1 <= number <= tunnel.n_walls:
            raise InvalidRequest(
                where, f"wall {number} does not exist: the walls are 1..{tunnel.n_walls}"
            )
        wall = int(number) - 1
        lo, hi = tunnel.offset[wall], tunnel.offset[wall] + tunnel.length[wall]
        s = float(posture[limb])
        if not (lo - slack <= s <= hi + slack):
            raise InvalidRequest(
                where,
                f"wall {number} covers s in [{lo:g}, {hi:g}], which does not hold "
                f"{name}[{limb}] = {s:g}",
            )
        walls.append(wall)
    return wall_triple(walls)


def _check_posture(
    tunnel: Tunnel,
    name: str,
    posture: np.ndarray,
    walls: tuple[int, int, int],
    mu: float,
    radius: float,
    robot_radius: float,
) -> np.ndarray:
    """Liftable limbs (3,) of a posture; ``radius`` is the planning radius (the margins'
    scale), ``robot_radius`` the request's (for the message)."""
    points = limb_points(tunnel, posture, walls)
    need = float(enclosing_radius(points))
    if need > radius:
        raise InfeasiblePosture(
            name,
            f"footholds are out of reach: they need a robot radius of "
            f"{need:.2f}, more than robot_radius {robot_radius:g}",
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
