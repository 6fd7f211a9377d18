"""What the ``pcg`` commands share: reading a request, planning it, exit codes and verdicts."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO, cast

from pydantic import ValidationError

from service.cad import CadError, CadOptions, CadReading, is_drawing, read_drawing
from service.outputs import output_file

if TYPE_CHECKING:
    from pcg.model import PlanInput, ProgressCallback

EXIT_FOUND, EXIT_FAILED, EXIT_INVALID, EXIT_NO_PATH, EXIT_UNDECIDED = 0, 1, 2, 3, 4
EXIT_OF_STATUS = {"found": EXIT_FOUND, "no_path": EXIT_NO_PATH, "undecided": EXIT_UNDECIDED}


class UsageError(Exception):
    """The request could not be read or is invalid: exit 2 with this one-line reason."""


class OutputError(Exception):
    """An output file could not be written: exit 2 with this one line (option, path, reason)."""


@contextlib.contextmanager
def output_errors(option: str, path: str | Path) -> Iterator[None]:
    """Turn an OSError of writing ``path`` (given with ``option``) into :class:`OutputError`."""
    try:
        yield
    except OSError as exc:
        raise OutputError(f"{option} {path}: cannot write: {exc.strerror or exc}") from None


@contextlib.contextmanager
def output_stream(option: str, path: str | Path) -> Iterator[BinaryIO]:
    """The stream of an output file (:func:`service.outputs.output_file`: a regular file is
    replaced atomically, so a reader, or a CI step after a kill or a full disk, sees the old
    file or the whole new one; a symlink's target likewise; a device or a FIFO is written in
    place; ``-`` is stdout); an OSError becomes :class:`OutputError`."""
    with output_errors(option, path), output_file(path) as stream:
        yield stream


def write_output(option: str, path: str | Path, content: str | bytes) -> None:
    """Write an output file (:func:`output_stream`)."""
    data = content.encode("utf-8") if isinstance(content, str) else content
    with output_stream(option, path) as stream:
        stream.write(data)


@dataclass
class Outcome:
    """What planning one request file gave: a result, or an error line and exit code."""

    code: int
    result: dict[str, Any] | None = None
    error: str = ""
    seconds: float = 0.0
    request: dict[str, Any] | None = None
    output: Any = None
    margin: str = ""
    """``pcg check --margin``: the margin probe's phrase (its verdict sets ``code``)."""


def load_request(
    path: str | None, example: str | None, cad: CadOptions | None = None
) -> dict[str, Any]:
    """The request document from a file, stdin (``-``), a packaged example or a DXF drawing
    (``*.dxf``: walls from its layer, the rest from its sidecar and ``cad``; service.cad)."""
    return load_design(path, example, cad)[0]


def load_design(
    path: str | None, example: str | None, cad: CadOptions | None = None
) -> tuple[dict[str, Any], CadReading | None]:
    """load_request's document, and for a drawing how it was read (None otherwise)."""
    from schemas.examples import load_example

    if example is not None:
        try:
            return load_example(example), None
        except KeyError as exc:
            raise UsageError(str(exc.args[0])) from None
    if path is None:
        raise UsageError("give a REQUEST.json file (or - for stdin) or --example NAME")
    if is_drawing(path):
        try:
            reading = read_drawing(Path(path), cad)
        except CadError as exc:
            raise UsageError(str(exc)) from None
        return reading.request, reading
    try:
        text = sys.stdin.read() if path == "-" else Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise UsageError(f"cannot read {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise UsageError(f"{path} is not UTF-8 text") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise UsageError(
            f"malformed JSON: {exc.msg} (line {exc.lineno}, column {exc.colno})"
        ) from None
    if not isinstance(data, dict):
        raise UsageError("the request must be a JSON object")
    return data, None


def plan_document(
    document: dict[str, Any],
    workers: int = 0,
    certify: str | None = None,
    progress: ProgressCallback | None = None,
    time_budget: float | None = None,
    budgets: dict[str, int] | None = None,
) -> Outcome:
    """Validate and plan one request document (no files written) on ``workers`` processes
    (0: one per CPU, forked only for large tunnels: service.local_fanout); ``certify``
    overrides the request's field of that name; ``progress(stage, fraction)`` is called as
    the planner's stages run; ``time_budget`` replaces the default budget's seconds and
    ``budgets`` (``--budget NAME=N``) the planner's size budgets of those names."""
    from pcg.errors import PCGError, ProblemTooLarge
    from service.failures import failure_message, is_invalid_request

    started = time.perf_counter()
    try:
        fields = document if certify is None else {**document, "certify": certify}
        problem = planner_input(fields, workers, time_budget, budgets)
        # After the checks: an invalid request need not load the fork machinery (15 ms).
        from service.local_fanout import plan_locally

        output = plan_locally(problem, progress)
    except (ValidationError, PCGError) as exc:
        message = failure_message(exc)
        if is_invalid_request(exc):
            return Outcome(EXIT_INVALID, error=str(message))
        if isinstance(exc, ProblemTooLarge) and exc.budget:
            message = f"{message}; or raise the budget with --budget {exc.budget}=N"
        return Outcome(EXIT_FAILED, error=f"planner failed: {message}")
    from schemas.convert import output_to_result

    result = output_to_result(output).model_dump(mode="json")
    code = EXIT_OF_STATUS[result["status"]]
    return Outcome(
        code, result, seconds=time.perf_counter() - started, request=document, output=output
    )


def planner_input(
    document: dict[str, Any],
    workers: int = 0,
    time_budget: float | None = None,
    budgets: dict[str, int] | None = None,
) -> PlanInput:
    """The planner's input for a request document under the planner's limits
    (schemas.limits.PLANNER_LIMITS: the service's budgets, none of its deployment limits such
    as the walls; ``time_budget`` seconds instead of the default budget, ``budgets`` for the
    PlanOptions fields of those names), checked as the service's precheck is, before any
    solver is loaded. Raises ValidationError or pcg.errors.PCGError."""
    from schemas.limits import PLANNER_LIMITS
    from schemas.request import PlanRequest

    limits = PLANNER_LIMITS
    if time_budget is not None:
        limits = dataclasses.replace(limits, time_budget=time_budget)
    # A request the schema refuses is answered before numpy and the planner load (60 ms).
    request = PlanRequest.model_validate(document)
    from pcg.validate import validate
    from schemas.convert import request_to_input

    problem = request_to_input(request, limits, workers)
    if budgets:
        problem = dataclasses.replace(
            problem, options=dataclasses.replace(problem.options, **cast("dict[str, Any]", budgets))
        )
    validate(problem)
    return problem


def verdict(result: dict[str, Any]) -> str:
    """One phrase for a result: "traversable (13 exchanges, optimal >= 12)", "NOT traversable
    (proven at cells of 3.75; ...)" or "undecided (time budget): ..."."""
    status = result["status"]
    if status == "found":
        certificate = result.get("certificate")
        n = result["exchanges"]
        if certificate is None:
            return f"traversable ({n} exchanges, no bound: certify off)"
        if certificate["optimal"]:
            return f"traversable ({n} exchanges, optimal)"
        return f"traversable ({n} exchanges, optimal >= {certificate['lower_bound']})"
    if status == "no_path":
        proof = result.get("proof") or {}
        return (
            f"NOT traversable (proven at cells of {proof.get('resolution', 0):.3g}; the start "
            f"reaches only walls {proof.get('reached_walls')})"
        )
    undecided = result.get("undecided") or {}
    reason = str(undecided.get("reason", "unknown")).replace("_", " ")
    return f"undecided ({reason}): {one_line(str(undecided.get('message', '')), 200)}"


def one_line(text: str, limit: int) -> str:
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def fail(code: int, message: str) -> int:
    sys.stderr.write(one_line(message, 2000) + "\n")
    return code


WORKERS_HELP = (
    "processes (default 0: one per CPU; 1: this process only): plan solves a large tunnel's "
    "cells on them, check plans that many designs at once"
)


TIME_BUDGET_HELP = (
    "seconds the plan may take (default: the service's budget, see Limits in docs/contract.md): "
    "out of time, it answers undecided (time_budget) or the gait found so far; local only"
)


def parse_time_budget(text: str | None, remote: bool) -> float | None:
    """The ``--time-budget`` flag's seconds (None: not given); raises UsageError naming the
    flag for a value that is not a positive, finite number, or with ``--server``."""
    if text is None:
        return None
    if remote:
        raise UsageError(
            "time_budget: --time-budget is not supported with --server (its job timeout sets "
            "the budget)"
        )
    from pcg.errors import InvalidRequest
    from schemas.limits import check_time_budget

    try:
        seconds = float(text)
        check_time_budget(seconds)
    except ValueError:
        raise UsageError(
            f"time_budget: --time-budget must be a number of seconds, got {text!r}"
        ) from None
    except InvalidRequest as exc:
        raise UsageError(f"time_budget: --time-budget {exc.reason}") from None
    return seconds


BUDGETS = ("max_subcubes", "max_graph_edges", "max_grid_boxes", "max_cover_boxes", "max_states")
"""The planner's size budgets (pcg.model.PlanOptions) that ``--budget NAME=N`` sets."""
BUDGET_HELP = (
    f"raise (or lower) a planner budget, NAME one of {', '.join(BUDGETS)} (defaults: the "
    "service's, see Limits in docs/contract.md); repeat for several; local only"
)


def parse_budgets(texts: list[str] | None, remote: bool) -> dict[str, int]:
    """The ``--budget NAME=N`` flags as PlanOptions fields; UsageError naming ``budget`` for a
    name that is not a budget, a count that is not a positive integer, or with ``--server``."""
    if not texts:
        return {}
    if remote:
        raise UsageError("budget: --budget is not supported with --server (its settings apply)")
    budgets = {}
    for text in texts:
        name, _, count = text.partition("=")
        name = name.strip()
        if name not in BUDGETS:
            raise UsageError(
                f"budget: expected NAME=N with NAME one of {', '.join(BUDGETS)}, got {text!r}"
            )
        try:
            value = int(count)
        except ValueError:
            value = 0
        if value <= 0:
            raise UsageError(f"budget: --budget {name} must be a positive integer, got {count!r}")
        budgets[name] = value
    return budgets


CERTIFY_CHOICES = ("bound", "optimal", "off")
CERTIFY_HELP = (
    "override the request's certify: a lower bound on the exchanges (bound, default), refine "
    "until it proves the gait optimal (optimal), or none (off)"
)
