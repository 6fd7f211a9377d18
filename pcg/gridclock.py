"""The automatic mode's share of a plan's time budget: whether the next grid level may start.

The grid is refined level by level (pcg.auto), and the budget is kept first by not starting a
level that would likely run past it. The rule:

- a level within a refinement is estimated at ``LEVEL_GROWTH`` times the previous level's
  seconds (every level halves every cell: about 8x the boxes, and the time grows with them);
- the first level of a later refinement (phase B, a finer-tolerance retry) is estimated at the
  seconds of the plan's first level (all start from cells of R/6: grids of about that size);
- the plan's very first level has nothing to go by: it starts whenever any time is left;
- a level starts only while the time left exceeds its estimate plus any ``reserve`` (the time
  kept to build phase A's level again, should phase B end without a better gait).

A level that may not start stops the refinement with the best attempt so far, and the clock
remembers it (``stopped``), for ``stats.detail.grid_stopped``. An estimate can be wrong (the
plan's first level has none at all), so a level also checks the clock as it goes (``check``,
between its chunks of work) and is abandoned, as if it had not started, once the deadline has
passed: a plan then ends within about a chunk's time of its budget, not a level's.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

LEVEL_GROWTH = 8.0


class LevelOutOfTime(Exception):
    """The plan's deadline passed while a grid level was being built or searched."""


@dataclass
class GridClock:
    """``deadline``: the time.perf_counter() value the plan must end by (None: no limit);
    ``first_level_seconds``: what the plan's first grid level took (None: none ran yet);
    ``stopped``: a level or a retry was not started for lack of time."""

    deadline: float | None = None
    first_level_seconds: float | None = None
    stopped: bool = False

    @classmethod
    def for_budget(cls, budget: float | None, t_start: float) -> GridClock:
        """The clock of a plan started at ``t_start`` (perf_counter) with ``budget`` seconds."""
        return cls(None if budget is None else t_start + budget)

    def left(self) -> float:
        """Seconds left before the deadline (infinite without one)."""
        if self.deadline is None:
            return math.inf
        return self.deadline - time.perf_counter()

    def first_level_estimate(self) -> float:
        """The estimate of a refinement's first level."""
        return self.first_level_seconds or 0.0

    def next_level_estimate(self, previous_seconds: float) -> float:
        """The estimate of the level after one that took ``previous_seconds``."""
        return LEVEL_GROWTH * previous_seconds

    def allows(self, estimate: float, reserve: float = 0.0) -> bool:
        """Whether a level estimated at ``estimate`` seconds may start, keeping ``reserve``
        seconds; a refusal is remembered in ``stopped``."""
        if self.deadline is None:
            return True
        if self.left() > estimate + reserve:
            return True
        self.stopped = True
        return False

    def check(self) -> None:
        """Raise LevelOutOfTime once the deadline has passed (remembered in ``stopped``)."""
        if self.deadline is not None and time.perf_counter() > self.deadline:
            self.stopped = True
            raise LevelOutOfTime

    def level_done(self, seconds: float) -> None:
        """Record a finished level's ``seconds`` (the first one sizes later refinements)."""
        if self.first_level_seconds is None:
            self.first_level_seconds = seconds
