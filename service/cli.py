"""The ``pcg`` command: ``plan`` one request, ``check`` tunnel designs, ``serve`` the HTTP API.

Exit codes of ``pcg plan``: 0 a gait was found, 3 proven no path, 4 undecided (neither a gait
nor a proof within the budget), 2 invalid request (one line on stderr naming the field and the
reason), 1 the planner failed (problem too large).
``pcg check`` exits 0 only if every design is traversable (or undecided, with --undecided-ok).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import ValidationError

EXIT_FOUND, EXIT_FAILED, EXIT_INVALID, EXIT_NO_PATH, EXIT_UNDECIDED = 0, 1, 2, 3, 4
EXIT_OF_STATUS = {"found": EXIT_FOUND, "no_path": EXIT_NO_PATH, "undecided": EXIT_UNDECIDED}

log = logging.getLogger("pcg")


class UsageError(Exception):
    """The request could not be read or is invalid: exit 2 with this one-line reason."""


@dataclass
class Outcome:
    """What planning one request file gave: a result, or an error line and exit code."""

    code: int
    result: dict[str, Any] | None = None
    error: str = ""
    seconds: float = 0.0
    request: dict[str, Any] | None = None
    output: Any = None


def load_request(path: str | None, example: str | None) -> dict[str, Any]:
    """The request document from a file, stdin (``-``) or a packaged example."""
    from schemas.examples import load_example

    if example is not None:
        try:
            return load_example(example)
        except KeyError as exc:
            raise UsageError(str(exc.args[0])) from None
    if path is None:
        raise UsageError("give a REQUEST.json file (or - for stdin) or --example NAME")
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
    return data


def plan_document(
    document: dict[str, Any], workers: int = 0, certify: str | None = None
) -> Outcome:
    """Validate and plan one request document (no files written) on ``workers`` processes
    (0: one per CPU, forked only for large tunnels: service.local_fanout); ``certify``
    overrides the request's field of that name."""
    from pcg.errors import PCGError
    from schemas.convert import output_to_result, request_to_input
    from schemas.request import PlanRequest
    from service.failures import failure_message, is_invalid_request
    from service.local_fanout import plan_locally

    started = time.perf_counter()
    try:
        fields = document if certify is None else {**document, "certify": certify}
        problem = request_to_input(PlanRequest.model_validate(fields), workers=workers)
        output = plan_locally(problem)
    except (ValidationError, PCGError) as exc:
        message = failure_message(exc)
        if is_invalid_request(exc):
            return Outcome(EXIT_INVALID, error=str(message))
        return Outcome(EXIT_FAILED, error=f"planner failed: {message}")
    result = output_to_result(output).model_dump(mode="json")
    code = EXIT_OF_STATUS[result["status"]]
    return Outcome(
        code, result, seconds=time.perf_counter() - started, request=document, output=output
    )


def cmd_plan(args: argparse.Namespace) -> int:
    try:
        document = load_request(args.request, args.example)
    except UsageError as exc:
        return _fail(EXIT_INVALID, str(exc))
    outcome = plan_document(document, args.workers, args.certify)
    if outcome.result is None:
        return _fail(outcome.code, outcome.error)
    if outcome.code != EXIT_FOUND:
        sys.stderr.write(f"pcg plan: {_verdict(outcome.result)}\n")
    text = json.dumps(outcome.result, indent=args.indent, allow_nan=False)
    if args.output:
        Path(args.output).write_text(text + "\n", encoding="utf-8")
    else:
        sys.stdout.write(text + "\n")
    if args.mcap:
        from service.archive.writer import write_archive

        meta = {"written_by": "pcg plan", "planning_seconds": f"{outcome.seconds:.3f}"}
        write_archive(Path(args.mcap), document, outcome.output, outcome.result, meta)
    if args.svg:
        from service.archive.svg import render_plan_svg

        Path(args.svg).write_text(render_plan_svg(document, outcome.result), encoding="utf-8")
    return outcome.code


def cmd_check(args: argparse.Namespace) -> int:
    names = list(args.files)
    processes = check_processes(args.workers, len(names))
    if processes > 1:
        # Designs side by side, each planned in one process; lines keep the files' order.
        from service.local_fanout import process_context

        with ProcessPoolExecutor(processes, mp_context=process_context()) as pool:
            outcomes = pool.map(check_one, names, [1] * len(names), [args.certify] * len(names))
            cases = _report(names, outcomes)
    else:
        cases = _report(names, (check_one(name, args.workers, args.certify) for name in names))
    if args.junit:
        Path(args.junit).write_bytes(junit_xml(cases, args.undecided_ok))
    accepted = {EXIT_FOUND, EXIT_UNDECIDED} if args.undecided_ok else {EXIT_FOUND}
    return 0 if all(o.code in accepted and o.result is not None for _, o in cases) else 1


def check_processes(workers: int, designs: int) -> int:
    """How many designs ``pcg check`` plans at once: ``workers`` (0 = one per CPU), at most one
    per design. A single design is planned alone and fans its cells out instead."""
    from service.local_fanout import available_cpus

    wanted = available_cpus() if workers <= 0 else workers
    return max(1, min(wanted, designs)) if designs > 1 else 1


def check_one(name: str, workers: int, certify: str | None = None) -> Outcome:
    """Plan one design file for ``pcg check``; the outcome without the bulky pipeline output."""
    try:
        outcome = plan_document(load_request(name, None), workers, certify)
    except UsageError as exc:
        return Outcome(EXIT_INVALID, error=str(exc))
    outcome.request = outcome.output = None
    return outcome


def _report(names: list[str], outcomes: Iterable[Outcome]) -> list[tuple[str, Outcome]]:
    cases = []
    for name, outcome in zip(names, outcomes, strict=True):
        cases.append((name, outcome))
        sys.stdout.write(_check_line(name, outcome) + "\n")
        sys.stdout.flush()
    return cases


def _check_line(name: str, outcome: Outcome) -> str:
    if outcome.result is None:
        return f"ERROR {name}: {outcome.error}"
    label = {EXIT_FOUND: "PASS", EXIT_NO_PATH: "FAIL", EXIT_UNDECIDED: "UNDECIDED"}[outcome.code]
    return f"{label} {name}: {_verdict(outcome.result)}, {outcome.seconds:.2f} s"


def _verdict(result: dict[str, Any]) -> str:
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
    return f"undecided ({reason}): {_one_line(str(undecided.get('message', '')), 200)}"


def _one_line(text: str, limit: int) -> str:
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def junit_xml(cases: Sequence[tuple[str, Outcome]], undecided_ok: bool = False) -> bytes:
    """A JUnit XML report: one testsuite, one testcase per design file. A proven "no path" is a
    failure; an undecided design is an error (skipped with ``undecided_ok``), as is an invalid
    one."""
    failures = sum(1 for _, o in cases if o.result is not None and o.code == EXIT_NO_PATH)
    undecided = sum(1 for _, o in cases if o.result is not None and o.code == EXIT_UNDECIDED)
    errors = sum(1 for _, o in cases if o.result is None) + (0 if undecided_ok else undecided)
    suite = ET.Element(
        "testsuite",
        name="pcg check",
        tests=str(len(cases)),
        failures=str(failures),
        errors=str(errors),
        skipped=str(undecided if undecided_ok else 0),
        time=f"{sum(o.seconds for _, o in cases):.3f}",
    )
    for name, outcome in cases:
        case = ET.SubElement(
            suite, "testcase", classname="pcg.check", name=name, time=f"{outcome.seconds:.3f}"
        )
        if outcome.result is None:
            ET.SubElement(case, "error", message=outcome.error, type="invalid").text = outcome.error
        elif outcome.code == EXIT_NO_PATH:
            verdict = _verdict(outcome.result)
            node = ET.SubElement(case, "failure", message=verdict, type="no_path")
            evidence = {k: outcome.result.get(k) for k in ("proof", "diagnosis")}
            node.text = json.dumps(evidence, indent=1, default=str)
        elif outcome.code == EXIT_UNDECIDED:
            verdict = _verdict(outcome.result)
            kind = "skipped" if undecided_ok else "error"
            node = ET.SubElement(case, kind, message=verdict, type="undecided")
            node.text = json.dumps(outcome.result.get("undecided"), indent=1, default=str)
        else:
            out = ET.SubElement(case, "system-out")
            out.text = _verdict(outcome.result)
    root = ET.Element("testsuites")
    root.append(suite)
    ET.indent(root)
    text: bytes = ET.tostring(root, encoding="utf-8", xml_declaration=True)
    return text


def cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn

    from service.api.app import create_app
    from service.settings import Settings

    overrides = {
        k: v
        for k, v in {
            "host": args.host,
            "port": args.port,
            "data_dir": args.data_dir,
            "workers": args.workers,
            "executor": args.executor,
            "job_timeout": args.job_timeout,
            "max_queue": args.max_queue,
            "log_level": args.log_level,
        }.items()
        if v is not None
    }
    try:
        settings = Settings(**overrides)
    except ValidationError as exc:
        return _fail(
            EXIT_INVALID, f"invalid setting: {exc.errors()[0]['loc'][0]}: {exc.errors()[0]['msg']}"
        )
    logging.basicConfig(
        level=settings.log_level.upper(), format="%(asctime)s %(levelname)s %(name)s: %(message)s"
    )
    uvicorn.run(
        create_app(settings),
        host=settings.host,
        port=settings.port,
        log_level=settings.log_level.lower(),
        timeout_graceful_shutdown=int(settings.shutdown_timeout),
    )
    return 0


def _fail(code: int, message: str) -> int:
    sys.stderr.write(_one_line(message, 2000) + "\n")
    return code


WORKERS_HELP = (
    "processes (default 0: one per CPU; 1: this process only): plan solves a large tunnel's "
    "cells on them, check plans that many designs at once"
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pcg", description="PCG foothold planner")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("plan", help="plan one request; the plan JSON goes to stdout or -o")
    p.add_argument("request", nargs="?", metavar="REQUEST.json", help="request file, - for stdin")
    p.add_argument("--example", metavar="NAME", help="plan a packaged example instead")
    p.add_argument("-o", "--output", metavar="PLAN.json")
    p.add_argument("--mcap", metavar="PLAN.mcap", help="also write the MCAP archive")
    p.add_argument("--svg", metavar="PLAN.svg", help="also draw the plan")
    p.add_argument("--indent", type=int, default=None, help="pretty-print the JSON")
    p.add_argument("--workers", type=int, default=0, help=WORKERS_HELP)
    p.add_argument("--certify", choices=CERTIFY_CHOICES, help=CERTIFY_HELP)
    p.set_defaults(func=cmd_plan)

    c = sub.add_parser("check", help="plan tunnel designs; exit 0 only if all are traversable")
    c.add_argument("files", nargs="+", metavar="FILE")
    c.add_argument("--junit", metavar="REPORT.xml", help="write a JUnit XML report")
    c.add_argument("--workers", type=int, default=0, help=WORKERS_HELP)
    c.add_argument("--certify", choices=CERTIFY_CHOICES, help=CERTIFY_HELP)
    c.add_argument(
        "--undecided-ok",
        action="store_true",
        help="accept undecided designs (exit 0; skipped in the JUnit report)",
    )
    c.set_defaults(func=cmd_check)

    s = sub.add_parser("serve", help="run the HTTP service (settings also from PCG_* variables)")
    s.add_argument("--host")
    s.add_argument("--port", type=int)
    s.add_argument("--data-dir", type=Path)
    s.add_argument("--workers", type=int, help="processes of the local pool")
    s.add_argument(
        "--executor",
        metavar="local|tcp://HOST:8786",
        help="where jobs run: the local process pool (default) or a Dask scheduler address",
    )
    s.add_argument("--job-timeout", type=float, metavar="S")
    s.add_argument("--max-queue", type=int)
    s.add_argument("--log-level")
    s.set_defaults(func=cmd_serve)
    return parser


CERTIFY_CHOICES = ("bound", "optimal", "off")
CERTIFY_HELP = (
    "override the request's certify: a lower bound on the exchanges (bound, default), refine "
    "until it proves the gait optimal (optimal), or none (off)"
)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    code: int = args.func(args)
    return code


if __name__ == "__main__":
    sys.exit(main())
