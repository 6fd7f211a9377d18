"""Design margins: the request, probes and report of ``pcg margin`` and ``POST /v1/margins``.

A margin varies one field of a plan request (``friction`` or ``robot_radius``) over a range and
reports where the design is traversable (a gait was found), proven impassable (a proof of no
path) or undecided. Each probe is an ordinary plan request (:func:`probe_request`); which values
are probed is decided by :mod:`pcg.margin`, and the report is built in one place
(:func:`build_report`).
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator
from pydantic_core import PydanticCustomError

from pcg.margin import effective_statuses, summarize
from schemas.request import Finite, PlanRequest

MarginParameter = Literal["friction", "robot_radius"]
"""The request field varied (the plan request's own field names)."""

ProbeStatus = Literal["found", "no_path", "undecided"]

MONOTONE: dict[str, bool] = {"friction": True, "robot_radius": False}
"""Whether answers may be taken as monotone in the parameter: in friction yes (a larger friction
cone contains the smaller one, so a gait at mu is valid at every larger mu and a proof at mu
holds at every smaller one); in the radius no (the footpad tolerance asked for scales with it)."""

_STRICT = ConfigDict(extra="forbid", allow_inf_nan=False)


def default_range(request: PlanRequest, vary: MarginParameter) -> tuple[float, float]:
    """The range probed when none is given: friction from 0.05 to max(1, 2 x the request's);
    the radius from half to 1.5 x the request's."""
    if vary == "friction":
        return 0.05, max(1.0, 2.0 * request.friction)
    return 0.5 * request.robot_radius, 1.5 * request.robot_radius


def default_precision(request: PlanRequest, vary: MarginParameter) -> float:
    """The precision when none is given: 0.01 in friction, 1% of the request's radius."""
    return 0.01 if vary == "friction" else 0.01 * request.robot_radius


class MarginRequest(BaseModel):
    """Vary one field of a plan request and find where the design stops being traversable."""

    model_config = _STRICT

    request: PlanRequest = Field(description="The base plan request.")
    vary: MarginParameter = Field(description="The request field varied.")
    range: tuple[Finite, Finite] | None = Field(
        default=None,
        description="[low, high] probed, 0 < low < high; null: friction [0.05, max(1, 2 mu)], "
        "robot_radius [R / 2, 1.5 R].",
    )
    precision: Finite | None = Field(
        default=None,
        description="Brackets of differing answers are split until at most this wide; null: "
        "0.01 in friction, 1% of the radius.",
    )
    levels: int = Field(
        default=5,
        ge=2,
        le=50,
        description="Evenly spaced values (both ends included) probed first; each reports its "
        "exchanges and lower bound.",
    )

    @field_validator("range")
    @classmethod
    def _check_range(cls, value: tuple[float, float] | None) -> tuple[float, float] | None:
        if value is None:
            return None
        low, high = value
        if low <= 0:
            raise PydanticCustomError(
                "margin_range", "values must be positive, got [{low}, {high}]", _ends(low, high)
            )
        if high <= low:
            raise PydanticCustomError(
                "margin_range",
                "low must be below high (an empty or reversed range), got [{low}, {high}]",
                _ends(low, high),
            )
        return value

    @field_validator("precision")
    @classmethod
    def _check_precision(cls, value: float | None, info: ValidationInfo) -> float | None:
        if value is None:
            return None
        if value <= 0:
            raise PydanticCustomError(
                "margin_precision", "must be positive, got {value}", {"value": f"{value:g}"}
            )
        request, vary = info.data.get("request"), info.data.get("vary")
        given = info.data.get("range")
        if given is not None:
            width = given[1] - given[0]
        elif request is not None and vary is not None:
            low, high = default_range(request, vary)
            width = high - low
        else:
            return value  # the request or vary is invalid: reported on its own
        if value > width:
            raise PydanticCustomError(
                "margin_precision",
                "{value} is more than the range's width {width}",
                {"value": f"{value:g}", "width": f"{width:g}"},
            )
        return value

    def resolved_range(self) -> tuple[float, float]:
        """The range given, or the default one."""
        if self.range is not None:
            return float(self.range[0]), float(self.range[1])
        return default_range(self.request, self.vary)

    def resolved_precision(self) -> float:
        """The precision given, or the default one."""
        if self.precision is not None:
            return float(self.precision)
        return default_precision(self.request, self.vary)


class Probe(BaseModel):
    """One plan at one value of the varied parameter, and its certified answer."""

    model_config = _STRICT

    value: float
    status: ProbeStatus
    exchanges: int | None = Field(description="The gait's exchanges (found).")
    lower_bound: int | None = Field(
        description="Proven lower bound on the exchanges (found, or undecided with a bound)."
    )
    optimal: bool | None = Field(description="The gait meets its bound (found).")
    blocked_walls: list[int] | None = Field(
        description="no_path: the walls the proof's reachable region never touches (the design "
        "is blocked where the region ends)."
    )
    reached_walls: list[int] | None = Field(
        description="no_path: the walls the proof's reachable region touches."
    )
    undecided_reason: str | None = Field(description="undecided: the budget that ran out.")
    seconds: float = Field(ge=0, description="Wall-clock seconds of the probe's plan.")
    job_id: str | None = Field(default=None, description="The probe's plan job (HTTP service).")
    refused: str | None = Field(
        default=None,
        description="no_path because the probe's request was refused: the start or target "
        "posture is not feasible at this value (the planner's reason).",
    )


class MarginRange(BaseModel):
    """A stretch of the varied parameter with one answer (undecided: none probed inside, or
    the probes there were undecided)."""

    model_config = _STRICT

    low: float
    high: float
    status: Literal["traversable", "impassable", "undecided"]


class MarginReport(BaseModel):
    """Where the design traverses, where it is proven not to, and the brackets between."""

    model_config = _STRICT

    vary: MarginParameter
    range: tuple[float, float]
    precision: float
    probes: list[Probe] = Field(description="Every probe, sorted by value.")
    ranges: list[MarginRange] = Field(description="Covering the range, in order.")
    thresholds: list[tuple[float, float]] = Field(
        description="Every bracket [a, b], b - a <= precision, of neighbouring probes whose "
        "answers differ."
    )
    monotone: bool = Field(
        default=False,
        description="Answers were completed by monotonicity (friction): an undecided probe "
        "above a gait counts as traversable, below a proof as impassable.",
    )
    message: str = Field(description="One sentence for the designer.")


def _ends(low: float, high: float) -> dict[str, str]:
    return {"low": f"{low:g}", "high": f"{high:g}"}


def probe_request(request: dict[str, Any], vary: MarginParameter, value: float) -> dict[str, Any]:
    """The base request document with ``vary`` set to ``value``: an ordinary plan request."""
    return {**request, vary: float(value)}


def probe_from_result(
    value: float, result: dict[str, Any], seconds: float, job_id: str | None = None
) -> Probe:
    """The probe of a plan result document (schemas/result.py's JSON)."""
    status = result["status"]
    certificate = result.get("certificate") or {}
    proof = result.get("proof") or {}
    diagnosis = result.get("diagnosis") or {}
    undecided = result.get("undecided") or {}
    reached = proof.get("reached_walls") if status == "no_path" else None
    blocked = None
    if status == "no_path":
        blocked = [int(w) for w in diagnosis.get("never_reached_walls") or []]
    lower_bound = certificate.get("lower_bound") if status == "found" else None
    if status == "undecided":
        lower_bound = undecided.get("lower_bound")
    return Probe(
        value=float(value),
        status=status,
        exchanges=result.get("exchanges") if status == "found" else None,
        lower_bound=lower_bound,
        optimal=certificate.get("optimal") if status == "found" and certificate else None,
        blocked_walls=blocked,
        reached_walls=[int(w) for w in reached] if reached is not None else None,
        undecided_reason=str(undecided.get("reason")) if status == "undecided" else None,
        seconds=float(seconds),
        job_id=job_id,
    )


def probe_refused(value: float, reason: str, seconds: float, job_id: str | None = None) -> Probe:
    """The probe of a request the planner refused at this value because its start or target
    posture is infeasible there (pcg.errors.InfeasiblePosture): no gait can exist, so the
    answer is no_path, with the reason in ``refused``."""
    return Probe(
        value=float(value),
        status="no_path",
        exchanges=None,
        lower_bound=None,
        optimal=None,
        blocked_walls=None,
        reached_walls=None,
        undecided_reason=None,
        seconds=float(seconds),
        job_id=job_id,
        refused=reason,
    )


def probe_undecided(
    value: float, reason: str | None, seconds: float, job_id: str | None = None
) -> Probe:
    """The probe of a value that got no certified answer (its job failed or was canceled, its
    process died): undecided, with ``reason``."""
    return Probe(
        value=float(value),
        status="undecided",
        exchanges=None,
        lower_bound=None,
        optimal=None,
        blocked_walls=None,
        reached_walls=None,
        undecided_reason=reason,
        seconds=float(seconds),
        job_id=job_id,
    )


def probe_died(value: float, reason: str, job_id: str | None = None) -> Probe:
    """The probe of a plan whose process died (twice): undecided, reason ``died``."""
    return probe_undecided(value, f"died: {reason}", 0.0, job_id)


def build_report(margin: MarginRequest, probes: list[Probe]) -> MarginReport:
    """The report of ``probes`` (any order) for ``margin``: ranges, thresholds and message."""
    low, high = margin.resolved_range()
    precision = margin.resolved_precision()
    monotone = MONOTONE[margin.vary]
    ordered = sorted(probes, key=lambda p: p.value)
    done = {p.value: p.status for p in ordered}
    ranges, thresholds = summarize(low, high, precision, done, monotone)
    answers = effective_statuses(done, monotone)
    undecided = [v for v, status in answers.items() if status == "undecided"]
    return MarginReport(
        vary=margin.vary,
        range=(low, high),
        precision=precision,
        probes=ordered,
        ranges=[MarginRange(low=a, high=b, status=s) for a, b, s in ranges],  # type: ignore[arg-type]
        thresholds=thresholds,
        monotone=monotone,
        message=margin_message(margin.vary, ranges, thresholds, undecided),
    )


def margin_message(
    vary: str,
    ranges: list[tuple[float, float, str]],
    thresholds: list[tuple[float, float]],
    undecided: list[float] | None = None,
) -> str:
    """One sentence: "traversable for friction >= 0.18 (proven impassable <= 0.17)", or the
    decided ranges listed when the answer changes more than once; then "; undecided at V, ..."
    for the ``undecided`` probe values (those monotonicity did not decide)."""
    name = vary.replace("_", " ")
    decided = [r for r in ranges if r[2] != "undecided"]
    kinds = [r[2] for r in decided]
    if not decided:
        text = f"undecided over the whole {name} range"
    elif all(k == "traversable" for k in kinds):
        text = f"traversable for every {name} probed in [{decided[0][0]:g}, {decided[-1][1]:g}]"
    elif all(k == "impassable" for k in kinds):
        text = (
            f"proven impassable for every {name} probed in [{decided[0][0]:g}, {decided[-1][1]:g}]"
        )
    elif kinds == ["impassable", "traversable"]:
        text = (
            f"traversable for {name} >= {decided[1][0]:g} (proven impassable <= {decided[0][1]:g})"
        )
    elif kinds == ["traversable", "impassable"]:
        text = (
            f"traversable for {name} <= {decided[0][1]:g} (proven impassable >= {decided[1][0]:g})"
        )
    else:
        text = f"{name}: " + ", ".join(f"{s} [{a:g}, {b:g}]" for a, b, s in decided)
    if undecided and decided:
        text += "; undecided at " + ", ".join(f"{v:g}" for v in sorted(undecided))
    return text
