"""Human-friendly durations ("7d", "12h", "90") and sizes ("256M", "2GiB", "1000000").

Used by the retention and disk settings and by ``pcg gc``; a bare number is seconds or bytes.
"""

from __future__ import annotations

import math
import re

_SECONDS = {"s": 1, "m": 60, "h": 3600, "d": 86400, "w": 604800}
_DURATION = re.compile(r"^\s*(\d+(?:\.\d*)?|\.\d+)\s*([smhdw]?)\s*$", re.IGNORECASE)
_BYTES = {"": 1, "k": 1024, "m": 1024**2, "g": 1024**3, "t": 1024**4}
_SIZE = re.compile(r"^\s*(\d+(?:\.\d*)?|\.\d+)\s*([kmgt]?)(i?b)?\s*$", re.IGNORECASE)


def parse_duration(value: object) -> float:
    """Seconds from a number or a string like ``"90"``, ``"15m"``, ``"12h"``, ``"7d"``, ``"2w"``.

    Raises ValueError naming the accepted forms.
    """
    if isinstance(value, int | float) and not isinstance(value, bool):
        seconds = float(value)
    else:
        match = _DURATION.match(str(value))
        if not match:
            raise ValueError(
                f"not a duration: {value!r} (seconds, or a number with s, m, h, d or w, e.g. 7d)"
            )
        seconds = float(match.group(1)) * _SECONDS[match.group(2).lower() or "s"]
    if not math.isfinite(seconds) or seconds < 0:
        raise ValueError(f"a duration must be finite and >= 0, got {value!r}")
    return seconds


def parse_size(value: object) -> int:
    """Bytes from a number or a string like ``"1000000"``, ``"256M"``, ``"2GiB"`` (powers of 1024).

    Raises ValueError naming the accepted forms.
    """
    if isinstance(value, int | float) and not isinstance(value, bool):
        size = float(value)
    else:
        match = _SIZE.match(str(value))
        if not match:
            raise ValueError(
                f"not a size: {value!r} (bytes, or a number with K, M, G or T, e.g. 256M)"
            )
        size = float(match.group(1)) * _BYTES[match.group(2).lower()]
    if not math.isfinite(size) or size < 0:
        raise ValueError(f"a size must be finite and >= 0, got {value!r}")
    return int(size)


def format_size(size: int) -> str:
    """``size`` bytes for people: ``"812 B"``, ``"3.4 MiB"``."""
    value = float(size)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024 or unit == "GiB":
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    return f"{value:.1f} GiB"
