"""What every planning mode works from, once the cells are solved (one object, not six)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .cells import FeasibleSet
from .model import ProgressCallback, Stats
from .tunnel import Tunnel
from .validate import Endpoints


@dataclass(frozen=True)
class Planning:
    """The tunnel, its non-empty gait-feasible sets with each set's cubes as (lower, upper)
    (k, 3) arrays, the validated start and target, the stats the modes fill in, and the
    progress callback."""

    tunnel: Tunnel
    sets: list[FeasibleSet]
    set_cubes: list[tuple[np.ndarray, np.ndarray]]
    ends: Endpoints
    stats: Stats
    report: ProgressCallback
