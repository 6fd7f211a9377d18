"""The CAD reader's error and how it writes a point."""

from __future__ import annotations

from collections.abc import Sequence


class CadError(ValueError):
    """The drawing cannot be turned into a request: one line saying what and where."""


def xy(point: Sequence[float]) -> str:
    """A point as a user reads it: ``(40, 120.5)``."""
    return f"({point[0]:.6g}, {point[1]:.6g})"
