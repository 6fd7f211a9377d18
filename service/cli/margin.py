"""``pcg margin``: how far one request parameter can move before the design stops traversing.

Each probe is an ordinary plan request with ``friction`` or ``robot_radius`` replaced
(schemas.margin.probe_request), planned with the request's own limits and time budget like
``pcg plan``; probes run side by side in a process pool like ``pcg check``'s designs, and
pcg.margin.next_values decides the values of each round. A probe whose start or target posture
is infeasible at its value is answered no_path (refused: no gait can start there); an undecided
probe stays undecided. One line per probe as it finishes, then the ranges; ``-o`` writes the
report JSON (schemas.margin.MarginReport).

Exit codes: 0 the report was made (whatever it says), 2 invalid input (one line on stderr naming
the field: range, precision, levels, vary, or the base request), 1 a probe's planner failed.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from pydantic import ValidationError

from service.cli.common import (
    EXIT_FAILED,
    EXIT_FOUND,
    EXIT_INVALID,
    EXIT_NO_PATH,
    EXIT_OF_STATUS,
    Outcome,
    OutputError,
    UsageError,
    fail,
    load_request,
    one_line,
    output_errors,
    output_stream,
    plan_document,
    planner_input,
    verdict,
    write_output,
)

if TYPE_CHECKING:
    from concurrent.futures import ProcessPoolExecutor

    from schemas.margin import MarginParameter, MarginReport, MarginRequest, Probe

VARIED = ("friction", "robot_radius")


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    m = sub.add_parser(
        "margin",
        help="vary friction or robot_radius: where the design traverses, where it is proven not to",
    )
    m.add_argument("request", nargs="?", metavar="REQUEST.json", help="request file, - for stdin")
    m.add_argument("--example", metavar="NAME", help="vary a packaged example instead")
    m.add_argument("--vary", required=True, metavar="|".join(VARIED), help="the field varied")
    m.add_argument(
        "--range",
        nargs=2,
        type=float,
        metavar=("LO", "HI"),
        help="values probed (default friction 0.05 to max(1, 2 mu), radius R/2 to 1.5 R)",
    )
    m.add_argument(
        "--precision",
        type=float,
        help="split brackets until at most this wide (default 0.01 in friction, 1%% of R)",
    )
    m.add_argument("--levels", type=int, default=5, help="evenly spaced first probes (default 5)")
    m.add_argument(
        "--workers",
        type=int,
        default=0,
        help="probes planned at once (default 0: one per CPU; 1: in this process)",
    )
    m.add_argument(
        "--memory-mb",
        type=int,
        default=None,
        help="address-space limit of each probe process in a pool (default: 3/4 of the "
        "machine's memory shared by the processes; 0: none); a probe over it is undecided",
    )
    m.add_argument("-o", "--output", metavar="REPORT.json", help="write the report JSON")
    m.add_argument("--svg", metavar="PLOT.svg", help="plot exchanges and bound against the value")
    m.add_argument(
        "--plan-svg",
        metavar="BREAK.svg",
        help="draw where the design breaks: the impassable probe next to the threshold",
    )
    m.add_argument("--mcap", metavar="DIR", help="write every probe's MCAP archive into DIR")
    m.add_argument(
        "--plans", metavar="DIR", help="write every probe's plan JSON into DIR (VARY-VALUE.json)"
    )
    m.set_defaults(func=cmd_margin)


@dataclass
class ProbeRun:
    """What planning one probe gave (picklable: it comes back from a pool process)."""

    value: float
    seconds: float
    result: dict[str, Any] | None = None
    refused: str = ""
    error: str = ""
    code: int = EXIT_FOUND
    died: str = ""


def cmd_margin(args: argparse.Namespace) -> int:
    from pcg.margin import MarginContradiction

    try:
        document = load_request(args.request, args.example)
        margin = parse_margin(document, args)
    except UsageError as exc:
        return fail(EXIT_INVALID, str(exc))
    try:
        report, runs = run_margin(margin, args.workers, args.mcap, args.memory_mb)
    except MarginContradiction as exc:
        return fail(EXIT_FAILED, f"planner inconsistent: {exc}")
    except ProbeFailed as exc:
        return fail(exc.code, str(exc))
    for line in report_lines(report):
        sys.stdout.write(line + "\n")
    if args.output:
        write_output("-o", args.output, report.model_dump_json(indent=1) + "\n")
    if args.svg:
        from service.archive.margin_plot import render_margin_svg

        write_output("--svg", args.svg, render_margin_svg(report.model_dump(mode="json")))
    if args.plan_svg:
        write_break_svg(Path(args.plan_svg), document, report, runs)
    if args.plans:
        write_plans(Path(args.plans), report.vary, runs)
    return 0


def write_plans(directory: Path, vary: str, runs: dict[float, ProbeRun]) -> None:
    """Every planned probe's result as ``DIR/<vary>-<value>.json`` (refused probes have none)."""
    with output_errors("--plans", directory):
        directory.mkdir(parents=True, exist_ok=True)
    for value, run in sorted(runs.items()):
        if run.result is not None:
            text = json.dumps(run.result, allow_nan=False)
            write_output("--plans", directory / f"{vary}-{value:g}.json", text + "\n")


def parse_margin(document: dict[str, Any], args: argparse.Namespace) -> MarginRequest:
    """The MarginRequest of the command line, or UsageError naming the field: the base request
    must be valid as it stands (schema, limits and the planner's input checks)."""
    from schemas.errors import field_errors
    from schemas.margin import MarginRequest

    if args.vary not in VARIED:
        raise UsageError(
            f"vary: {args.vary!r} is not a request field that can be varied; "
            f"use {' or '.join(VARIED)}"
        )
    fields = {"request": document, "vary": args.vary, "levels": args.levels}
    if args.range is not None:
        fields["range"] = tuple(args.range)
    if args.precision is not None:
        fields["precision"] = args.precision
    try:
        margin = MarginRequest.model_validate(fields)
    except ValidationError as exc:
        errors = field_errors(exc)
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        raise UsageError(f"invalid margin: {errors[0]}{more}") from None
    problem = precheck(document)
    if problem:
        raise UsageError(f"invalid base request: {problem}")
    return margin


def precheck(document: dict[str, Any]) -> str:
    """ "" when the planner accepts ``document`` (as plan_document checks it before solving),
    else the one-line reason ("request.start: ..." style, without planning)."""
    from pcg.errors import PCGError
    from service.failures import failure_message

    try:
        planner_input(document, 1)
    except (ValidationError, PCGError) as exc:
        return str(failure_message(exc))
    return ""


class ProbeFailed(Exception):
    """A probe could not be planned (invalid for another reason than its postures, or the
    planner failed): the margin stops with this line and exit code."""

    def __init__(self, code: int, message: str) -> None:
        super().__init__(message)
        self.code = code


def run_margin(
    margin: MarginRequest, workers: int, mcap_dir: str | None, memory_mb: int | None = None
) -> tuple[MarginReport, dict[float, ProbeRun]]:
    """Probe until pcg.margin.next_values has nothing left; the report and every probe's run."""
    from pcg.margin import next_values
    from schemas.margin import (
        MONOTONE,
        build_report,
        probe_died,
        probe_from_result,
        probe_refused,
    )
    from service.local_fanout import available_cpus

    low, high = margin.resolved_range()
    precision = margin.resolved_precision()
    monotone = MONOTONE[margin.vary]
    processes = available_cpus() if workers <= 0 else workers
    document = margin.request.model_dump(mode="json", exclude_unset=True)
    if mcap_dir:
        with output_errors("--mcap", mcap_dir):
            Path(mcap_dir).mkdir(parents=True, exist_ok=True)
    runs: dict[float, ProbeRun] = {}
    probes = []
    done: dict[float, str] = {}
    with _Prober(processes, probe_memory_mb(memory_mb, processes)) as prober:
        while values := next_values(low, high, precision, done, processes, margin.levels, monotone):
            for run in prober.map(document, margin.vary, values, mcap_dir):
                if run.error:
                    raise ProbeFailed(run.code, f"{margin.vary} {run.value:g}: {run.error}")
                if run.died:
                    probe = probe_died(run.value, run.died)
                elif run.result is None:
                    probe = probe_refused(run.value, run.refused, run.seconds)
                else:
                    probe = probe_from_result(run.value, run.result, run.seconds)
                runs[run.value] = run
                probes.append(probe)
                done[run.value] = probe.status
                sys.stdout.write(probe_line(margin.vary, run) + "\n")
                sys.stdout.flush()
    return build_report(margin, probes), runs


class _Prober:
    """Plans probes in this process (one worker) or in a pool, yielding each as it finishes."""

    def __init__(self, processes: int, memory_mb: int | None = None) -> None:
        self.processes = processes
        self.memory_mb = memory_mb
        self.pool: ProcessPoolExecutor | None = None

    def __enter__(self) -> _Prober:
        if self.processes > 1:
            self._restart()
        return self

    def __exit__(self, *exc: object) -> None:
        if self.pool is not None:
            self.pool.shutdown(cancel_futures=True)

    def map(
        self, document: dict[str, Any], vary: str, values: list[float], mcap_dir: str | None
    ) -> Iterator[ProbeRun]:
        """The runs of ``values`` as they finish. A probe whose process died (e.g. killed for
        its memory) is tried once more in a fresh pool; dying twice makes it undecided
        (``died``), never a guess. A broken pool fails every probe in it, so all of them are
        retried."""
        from concurrent.futures import FIRST_COMPLETED, wait  # only with a pool (15 ms import)
        from concurrent.futures.process import BrokenProcessPool

        if self.pool is None:
            for value in values:
                yield run_probe(document, vary, value, mcap_dir)
            return
        attempts = dict.fromkeys(values, 0)
        queue = list(values)
        while queue:
            pending = {
                self.pool.submit(run_probe, document, vary, value, mcap_dir): value
                for value in queue
            }
            queue = []
            while pending:
                finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in sorted(finished, key=lambda f: pending[f]):
                    value = pending.pop(future)
                    try:
                        yield future.result()
                    except BrokenProcessPool as exc:
                        attempts[value] += 1
                        if attempts[value] < 2:
                            queue.append(value)
                        else:
                            yield ProbeRun(value, 0.0, died=f"its process died twice ({exc})")
                    except OutputError:
                        raise  # an output that cannot be written ends the command (exit 2)
                    except Exception as exc:  # e.g. MemoryError: the probe's answer is lost
                        yield ProbeRun(value, 0.0, died=f"{type(exc).__name__}: {exc}")
            if queue:
                self._restart()

    def _restart(self) -> None:
        from concurrent.futures import ProcessPoolExecutor  # only with a pool (15 ms import)

        from service.local_fanout import process_context

        if self.pool is not None:
            self.pool.shutdown(wait=False, cancel_futures=True)
        self.pool = ProcessPoolExecutor(
            self.processes,
            mp_context=process_context(),
            initializer=_limit_memory,
            initargs=(self.memory_mb,),
        )


def probe_memory_mb(requested: int | None, processes: int) -> int | None:
    """The address-space limit of each pool process in MiB: ``requested`` (0: none), by
    default 3/4 of the machine's memory shared by ``processes``. Near a threshold a probe can
    grow without bound (a cone probe at friction 0.185 reached 23 GB); the limit makes it an
    undecided probe instead of a machine-wide out-of-memory kill. None when unknown."""
    import os

    if requested is not None:
        return requested or None
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError):
        return None
    return max(256, int(0.75 * total / max(1, processes)) // (1024 * 1024))


def _limit_memory(memory_mb: int | None) -> None:
    if memory_mb is not None:
        import resource

        limit = memory_mb * 1024 * 1024
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


def run_probe(
    document: dict[str, Any],
    vary: str,
    value: float,
    mcap_dir: str | None = None,
    certify: str | None = None,
) -> ProbeRun:
    """Plan the probe at ``value`` in this process (one worker): the request's limits and
    budget (``certify`` overrides its field); a start or target infeasible at this value is
    refused (no planning)."""
    from pcg.errors import InfeasiblePosture, PCGError
    from schemas.margin import probe_request
    from service.failures import failure_message

    probe = probe_request(document, cast("MarginParameter", vary), value)
    started = time.perf_counter()
    try:
        planner_input(probe, 1)
    except InfeasiblePosture as exc:
        return ProbeRun(value, time.perf_counter() - started, refused=f"{exc.field}: {exc.reason}")
    except (ValidationError, PCGError) as exc:
        return ProbeRun(value, 0.0, error=str(failure_message(exc)), code=EXIT_INVALID)
    outcome = plan_document(probe, 1, certify)
    if outcome.result is None:
        return ProbeRun(value, outcome.seconds, error=outcome.error, code=outcome.code)
    if mcap_dir:
        from service.archive.writer import write_archive_to

        meta = {"written_by": "pcg margin", "planning_seconds": f"{outcome.seconds:.3f}"}
        path = Path(mcap_dir) / f"{vary}-{value:g}.mcap"
        with output_stream("--mcap", path) as stream:  # exits 2, from a pool's process too
            write_archive_to(stream, probe, outcome.output, outcome.result, meta)
    return ProbeRun(value, outcome.seconds, result=outcome.result, code=outcome.code)


def probe_line(vary: str, run: ProbeRun) -> str:
    """``friction 0.2: traversable (35 exchanges, optimal >= 25), 18.3 s``."""
    if run.died:
        text = f"undecided (died): {one_line(run.died, 160)}"
    elif run.refused:
        text = refused_verdict(run.refused)
    else:
        assert run.result is not None
        text = verdict(run.result)
    return f"{vary} {run.value:g}: {text}, {run.seconds:.2f} s"


def refused_verdict(refused: str) -> str:
    """The phrase of a probe whose start or target is infeasible at its value."""
    return f"NOT traversable (refused: {one_line(refused, 160)})"


def report_lines(report: MarginReport) -> list[str]:
    """The ranges, the thresholds and the report's message."""
    lines = [f"{r.status:<11} [{r.low:g}, {r.high:g}]" for r in report.ranges]
    if report.thresholds:
        brackets = ", ".join(f"[{a:g}, {b:g}]" for a, b in report.thresholds)
        lines.append(f"thresholds (within {report.precision:g}): {brackets}")
    lines.append(report.message)
    return lines


def break_probe(report: MarginReport) -> Probe | None:
    """The impassable probe that shows where the design breaks: in friction (monotone) the
    highest proven one; otherwise the one next to the first threshold (else the first one next
    to a traversable probe, else the highest); proofs are preferred to refused probes."""
    impassable = [p for p in report.probes if p.status == "no_path"]
    proven = [p for p in impassable if p.refused is None] or impassable
    if not proven:
        return None
    if report.monotone:
        return max(proven, key=lambda p: p.value)
    values = {p.value: p for p in proven}
    for a, b in report.thresholds:
        for v in (a, b):
            if v in values:
                return values[v]
    probes = report.probes
    for left, right in zip(probes, probes[1:], strict=False):
        if left.status != right.status:
            for p in (left, right):
                if p.value in values:
                    return values[p.value]
    return max(proven, key=lambda p: p.value)


def write_break_svg(
    path: Path, document: dict[str, Any], report: MarginReport, runs: dict[float, ProbeRun]
) -> None:
    """The plan picture of :func:`break_probe` (its proof's reach highlighted), or of the base
    request's tunnel with a note when no probe was impassable."""
    from schemas.margin import probe_request
    from service.archive.svg import render_plan_svg

    probe = break_probe(report)
    if probe is None:
        note = f"traversable at every {report.vary} probed"
        empty = {"status": "undecided", "steps": [], "undecided": {"reason": ""}}
        write_output("--plan-svg", path, render_plan_svg(document, empty, title=note))
        return
    run = runs[probe.value]
    request = probe_request(document, report.vary, probe.value)
    name = report.vary.replace("_", " ")
    if run.result is None:
        result: dict[str, Any] = {"status": "no_path", "steps": []}
        title = f"{name} {probe.value:g}: refused ({run.refused.split(':')[0]} infeasible)"
    else:
        result = run.result
        resolution = float((result.get("proof") or {}).get("resolution", 0.0))
        title = f"{name} {probe.value:g}: proven impassable (cells of {resolution:.3g})"
    write_output("--plan-svg", path, render_plan_svg(request, result, title=title))


def check_margin(
    outcome: Outcome, document: dict[str, Any], margin: tuple[str, float], certify: str | None
) -> Outcome:
    """``pcg check --margin FIELD=AMOUNT`` for a traversable design: plan it once more at its
    FIELD minus AMOUNT, certified (``certify`` "off" becomes "bound"); the probe's answer
    becomes the outcome's code (found: PASS, no_path or refused: FAIL, undecided: UNDECIDED)
    and its phrase the outcome's ``margin``. A value that would not be positive is an error."""
    field, amount = margin
    base = float(document[field])
    value = base - amount
    label = f"margin {field}={amount:g}"
    if value <= 0:
        error = f"{label}: the design's {field} {base:g} leaves no positive {field} to probe"
        return Outcome(EXIT_INVALID, error=error, seconds=outcome.seconds)
    run = run_probe(document, field, value, None, "bound" if certify in (None, "off") else certify)
    if run.error:
        return Outcome(run.code, error=f"{label}: {run.error}", seconds=outcome.seconds)
    if run.result is None:
        code, text = EXIT_NO_PATH, refused_verdict(run.refused)
    else:
        code, text = EXIT_OF_STATUS[run.result["status"]], verdict(run.result)
    outcome.code = code
    outcome.seconds += run.seconds
    outcome.margin = f"{label}: at {field} {value:g} {text}, {run.seconds:.2f} s"
    return outcome
