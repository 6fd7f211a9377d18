"""The planner's bounds on the numbers of a request, in a module of their own (no numpy): the
request schema states them, and a request it refuses is answered before the planner loads.
Why each bound is what it is: :mod:`pcg.validate` (magnitudes) and :mod:`pcg.tunnel`."""

from __future__ import annotations

MAX_COORDINATE = 1e9
"""Largest |x| or |y| of a wall end point, in the request's length unit. Past it, float64
differences of coordinates lose the digits the tolerances need (they are relative to the
tunnel's length scale, see :mod:`pcg.validate`), and squared lengths of 1e18 are still far from
overflow; a tunnel that needs larger numbers needs a larger unit."""

MAX_ROBOT_RADIUS = 1e9
MAX_FRICTION = 1e6
MIN_SCALE_FRACTION = 1e-6
MIN_LENGTH_SCALE = 1e-3
