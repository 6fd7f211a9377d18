"""Design margins: which values of one request parameter traverse, by bisection on certified
answers.

Every probe is an ordinary plan at one value of the varied parameter, answered ``"found"`` (a
gait), ``"no_path"`` (a proof) or ``"undecided"``. This module only decides which values to
probe next and summarises the answers; it plans nothing and works on floats and status strings,
so the CLI and the HTTP service drive it alike.

Monotonicity is not assumed unless the caller says so (``monotone=True``): the first round
probes ``levels`` evenly spaced values, then every interval between neighbouring probes whose
answers differ is split until it is at most ``precision`` wide. A change of answer between two
neighbouring probes with the *same* answer is not looked for, so ``levels`` sets how fine a
non-monotone feature must be to be seen.

With ``monotone=True`` the answers are assumed to be monotone increasing in the value, as
feasibility is in friction: a friction cone of a larger coefficient contains the smaller one, so
every posture (and every gait) feasible at mu is feasible at every mu' > mu, and a proof that no
gait exists at mu holds for every mu' < mu. An undecided probe above a gait then counts as
found, below a proof as no_path, and a proof above a gait is a contradiction
(:class:`MarginContradiction`): a bug, never a design property.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

STATUSES = ("found", "no_path", "undecided")
RANGE_OF_STATUS = {"found": "traversable", "no_path": "impassable", "undecided": "undecided"}

Range = tuple[float, float, str]
"""(low, high, status) with status "traversable", "impassable" or "undecided"."""

Threshold = tuple[float, float]
"""(a, b): neighbouring probes at most ``precision`` apart whose answers differ."""


class MarginContradiction(ValueError):
    """A proof at one value and a gait at a larger one although answers are monotone."""

    def __init__(self, proof_at: float, gait_at: float) -> None:
        super().__init__(
            f"a proof of no path at {proof_at:g} and a gait at {gait_at:g} < {proof_at:g} "
            "contradict monotonicity"
        )
        self.proof_at = proof_at
        self.gait_at = gait_at


def grid_value(low: float, high: float, precision: float, value: float) -> float:
    """``value`` rounded to the grid low + k * precision / 4 (clipped to [low, high]), so the
    same inputs give the same probes on every run."""
    step = precision / 4.0
    snapped = low + round((value - low) / step) * step
    return _clean(min(max(snapped, low), high))


def first_values(low: float, high: float, precision: float, levels: int = 5) -> list[float]:
    """The ``levels`` (at least 2) evenly spaced values from ``low`` to ``high``, on the grid."""
    n = max(2, levels)
    values = {grid_value(low, high, precision, low + (high - low) * i / (n - 1)) for i in range(n)}
    values |= {_clean(low), _clean(high)}
    return sorted(values)


def next_values(
    low: float,
    high: float,
    precision: float,
    done: Mapping[float, str],
    parallel: int = 1,
    levels: int = 5,
    monotone: bool = False,
) -> list[float]:
    """The values to probe next, given the answers so far; [] when finished.

    Parameters
    ----------
    low, high : float
        The range probed, ``low < high``.
    precision : float
        A bracket of differing answers is split until it is at most this wide (> 0).
    done : mapping of float to str
        Value -> ``"found"``, ``"no_path"`` or ``"undecided"`` for every probe answered.
    parallel : int
        How many values to return at most after the first round (the ``levels`` values are
        returned together); spread over the open brackets, widest first, each split into equal
        parts (bisection with 1 value, k-section with k).
    levels : int
        The evenly spaced values of the first round, both ends included.
    monotone : bool
        Use monotonicity in the value (see the module docstring).

    Returns
    -------
    list of float
        Sorted values not yet in ``done``, on the grid of ``precision / 4``.

    Examples
    --------
    >>> next_values(0.0, 1.0, 0.1, {}, levels=3)
    [0.0, 0.5, 1.0]
    >>> next_values(0.0, 1.0, 0.1, {0.0: "no_path", 0.5: "found", 1.0: "found"})
    [0.25]
    """
    _check(low, high, precision)
    known = {_clean(v) for v in done}
    first = [v for v in first_values(low, high, precision, levels) if v not in known]
    if first:
        return first
    brackets = open_brackets(low, high, precision, done, monotone)
    if not brackets:
        return []
    budget = max(1, parallel)
    # Widest first (ties: lower first); each bracket gets at least one value while the budget
    # lasts, the rest go round-robin so wide brackets are cut into more parts.
    order = sorted(brackets, key=lambda ab: (-(ab[1] - ab[0]), ab[0]))[:budget]
    parts = dict.fromkeys(order, 0)
    left = budget
    while left > 0:
        grew = False
        for a, b in order:
            if left > 0 and _fits(a, b, precision, parts[(a, b)] + 1):
                parts[(a, b)] += 1
                left -= 1
                grew = True
        if not grew:
            break
    values: set[float] = set()
    for (a, b), k in parts.items():
        for i in range(1, k + 1):
            v = grid_value(low, high, precision, a + (b - a) * i / (k + 1))
            if a < v < b and v not in known:
                values.add(v)
    return sorted(values)


def open_brackets(
    low: float,
    high: float,
    precision: float,
    done: Mapping[float, str],
    monotone: bool = False,
) -> list[tuple[float, float]]:
    """Neighbouring probes with differing answers more than ``precision`` apart (that still
    leave a grid value between them)."""
    _check(low, high, precision)
    answers = effective_statuses(done, monotone)
    values = sorted(answers)
    out = []
    for a, b in zip(values, values[1:], strict=False):
        if answers[a] != answers[b] and b - a > precision * (1 + 1e-9):
            mid = grid_value(low, high, precision, 0.5 * (a + b))
            if a < mid < b:
                out.append((a, b))
    return out


def effective_statuses(done: Mapping[float, str], monotone: bool = False) -> dict[float, str]:
    """The answers keyed by cleaned value; with ``monotone`` an undecided probe above a gait
    counts as found and one below a proof as no_path (raises MarginContradiction when a proof
    lies above a gait)."""
    answers = {}
    for value, status in done.items():
        if status not in STATUSES:
            raise ValueError(f"unknown status {status!r} at {value:g}")
        answers[_clean(value)] = status
    if not monotone:
        return answers
    gaits = [v for v, s in answers.items() if s == "found"]
    proofs = [v for v, s in answers.items() if s == "no_path"]
    lowest_gait = min(gaits, default=math.inf)
    highest_proof = max(proofs, default=-math.inf)
    if highest_proof > lowest_gait:
        raise MarginContradiction(highest_proof, lowest_gait)
    for v, s in answers.items():
        if s == "undecided" and v > lowest_gait:
            answers[v] = "found"
        elif s == "undecided" and v < highest_proof:
            answers[v] = "no_path"
    return answers


def summarize(
    low: float,
    high: float,
    precision: float,
    done: Mapping[float, str],
    monotone: bool = False,
) -> tuple[list[Range], list[Threshold]]:
    """The ranges covering [low, high] in order, and the thresholds.

    A run of neighbouring probes with the same answer is one range from its first to its last
    probe (a single value for a run of one probe). The gap between two runs with different
    answers is an ``"undecided"`` range: no probe inside it answered (a threshold when it is at
    most ``precision`` wide). The parts below the lowest and above the highest probe take that
    probe's answer.
    With ``monotone`` the answers are first completed as :func:`effective_statuses` says.

    Returns
    -------
    ranges : list of (low, high, status)
        ``status`` is ``"traversable"``, ``"impassable"`` or ``"undecided"``; neighbouring
        ranges share their end points.
    thresholds : list of (a, b)
        Every pair of neighbouring probes at most ``precision`` apart with different answers.
    """
    _check(low, high, precision)
    answers = effective_statuses(done, monotone)
    values = sorted(answers)
    if not values:
        return [(_clean(low), _clean(high), "undecided")], []
    ranges: list[Range] = []
    thresholds: list[Threshold] = []
    run_start = _clean(low)
    for a, b in zip(values, values[1:], strict=False):
        if answers[a] == answers[b]:
            continue
        _append(ranges, run_start, a, RANGE_OF_STATUS[answers[a]])
        _append(ranges, a, b, "undecided")
        if b - a <= precision * (1 + 1e-9):
            thresholds.append((a, b))
        run_start = b
    _append(ranges, run_start, _clean(high), RANGE_OF_STATUS[answers[values[-1]]])
    return ranges, thresholds


def _append(ranges: list[Range], a: float, b: float, status: str) -> None:
    if b < a or (b == a and ranges and ranges[-1][1] == a and status == "undecided"):
        return
    if ranges and ranges[-1][2] == status and ranges[-1][1] == a:
        ranges[-1] = (ranges[-1][0], b, status)
    else:
        ranges.append((a, b, status))


def _fits(a: float, b: float, precision: float, k: int) -> bool:
    # k values cut [a, b] into k + 1 parts; parts narrower than half the precision waste probes.
    return k == 1 or (b - a) / (k + 1) >= 0.5 * precision


def _check(low: float, high: float, precision: float) -> None:
    if not (math.isfinite(low) and math.isfinite(high) and low < high):
        raise ValueError(f"range: need low < high, got [{low:g}, {high:g}]")
    if not (math.isfinite(precision) and precision > 0):
        raise ValueError(f"precision: must be positive, got {precision:g}")


def _clean(value: float) -> float:
    # Grid arithmetic leaves float noise (0.30000000000000004): keys must compare equal.
    return round(float(value), 10)
