"""``pcg check``: plan tunnel designs; exit 0 only if all are traversable (JUnit XML for CI)."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path

from service.cad import CadOptions
from service.cli.common import (
    BUDGET_HELP,
    CERTIFY_CHOICES,
    CERTIFY_HELP,
    EXIT_FOUND,
    EXIT_INVALID,
    EXIT_NO_PATH,
    EXIT_UNDECIDED,
    TIME_BUDGET_HELP,
    WORKERS_HELP,
    Outcome,
    UsageError,
    fail,
    load_request,
    parse_budgets,
    parse_time_budget,
    plan_document,
    verdict,
    write_output,
)
from service.cli.convert import add_drawing_arguments, drawing_options
from service.cli.progress import QUIET_HELP, ProgressLine, progress_wanted
from service.cli.remote import add_server_arguments, check_remotely, open_client, retry_notes


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    c = sub.add_parser("check", help="plan tunnel designs; exit 0 only if all are traversable")
    c.add_argument(
        "files",
        nargs="+",
        metavar="FILE",
        help="a design (JSON request or DXF drawing), or a directory: its *.tunnel.json and *.dxf",
    )
    c.add_argument("--junit", metavar="REPORT.xml", help="write a JUnit XML report")
    c.add_argument("--workers", type=int, default=0, help=WORKERS_HELP)
    c.add_argument("--certify", choices=CERTIFY_CHOICES, help=CERTIFY_HELP)
    c.add_argument("--time-budget", metavar="SECONDS", help=TIME_BUDGET_HELP)
    c.add_argument("--budget", action="append", metavar="NAME=N", help=BUDGET_HELP)
    c.add_argument(
        "--undecided-ok",
        action="store_true",
        help="accept undecided designs (exit 0; skipped in the JUnit report)",
    )
    c.add_argument("-q", "--quiet", action="store_true", help=QUIET_HELP)
    c.add_argument("--margin", metavar="FIELD=AMOUNT", help=MARGIN_HELP)
    add_drawing_arguments(c)
    add_server_arguments(c)
    c.set_defaults(func=cmd_check)


def cmd_check(args: argparse.Namespace) -> int:
    try:
        names = design_files(args.files, args.sidecar is None)
    except UsageError as exc:
        return fail(EXIT_INVALID, str(exc))
    try:
        margin = parse_margin_flag(args.margin)
        time_budget = parse_time_budget(args.time_budget, bool(args.server))
        budgets = parse_budgets(args.budget, bool(args.server))
    except UsageError as exc:
        return fail(EXIT_INVALID, str(exc))
    if margin is not None and args.server:
        return fail(EXIT_INVALID, "margin: --margin is not supported with --server")
    processes = check_processes(args.workers, len(names))
    cad, show = drawing_options(args), progress_wanted(args.quiet)
    if args.server:
        try:
            client = open_client(args)
        except UsageError as exc:
            return fail(EXIT_INVALID, str(exc))
        with client, ProgressLine(show) as line:
            client.on_retry = retry_notes("pcg check", line)
            cases = _report(names, check_remotely(client, names, args, cad, line), line)
    elif processes > 1:
        # Designs side by side, each planned in one process; lines keep the files' order.
        from concurrent.futures import ProcessPoolExecutor  # only here: 15 ms at every start

        from service.local_fanout import process_context

        many = len(names)
        with (
            ProgressLine(show, f"{many} designs") as line,
            ProcessPoolExecutor(processes, mp_context=process_context()) as pool,
        ):
            outcomes = pool.map(
                check_one,
                names,
                [1] * many,
                [args.certify] * many,
                [cad] * many,
                [None] * many,
                [margin] * many,
                [time_budget] * many,
                [budgets] * many,
            )
            cases = _report(names, outcomes, line, count=True)
    else:
        with ProgressLine(show) as line:
            planned = (
                check_one(n, args.workers, args.certify, cad, line, margin, time_budget, budgets)
                for n in names
            )
            cases = _report(names, planned, line)
    if args.junit:
        write_output("--junit", args.junit, junit_xml(cases, args.undecided_ok))
    accepted = {EXIT_FOUND, EXIT_UNDECIDED} if args.undecided_ok else {EXIT_FOUND}
    return 0 if all(o.code in accepted and o.result is not None for _, o in cases) else 1


MARGIN_HELP = (
    "require headroom: friction=0.1 fails a design not traversable at its friction - 0.1 "
    "(robot_radius=5: at its radius - 5); one extra certified plan per traversable design"
)


def parse_margin_flag(text: str | None) -> tuple[str, float] | None:
    """``"friction=0.1"`` -> ``("friction", 0.1)``; UsageError naming ``margin`` otherwise."""
    if text is None:
        return None
    field, _, amount = text.partition("=")
    field = field.strip()
    if field not in ("friction", "robot_radius"):
        raise UsageError(f"margin: expected friction=AMOUNT or robot_radius=AMOUNT, got {text!r}")
    try:
        value = float(amount)
    except ValueError:
        raise UsageError(f"margin: {amount!r} is not a number") from None
    if not (value > 0 and value < float("inf")):
        raise UsageError(f"margin: the amount must be a positive number, got {amount!r}")
    return field, value


def design_files(arguments: Sequence[str], sidecars_stand_for_drawings: bool = True) -> list[str]:
    """The designs to check: files as given, and for a directory its ``*.tunnel.json`` and
    ``*.dxf`` files at any depth, sorted (a ``*.tunnel.json`` that is a drawing's sidecar is
    not a design of its own). A directory without designs is a UsageError: a CI job given the
    wrong one must not pass on no designs. With ``sidecars_stand_for_drawings`` (no
    ``--sidecar``), a ``*.json`` file given that is the sidecar of a drawing beside it stands
    for that drawing (a pre-commit hook passes the changed files: a changed sidecar changes
    its drawing's design), each design once."""
    names: list[str] = []
    for argument in arguments:
        directory = Path(argument)
        if not directory.is_dir():
            drawing = _drawing_of(directory) if sidecars_stand_for_drawings else None
            names.append(argument if drawing is None else str(drawing))
            continue
        drawings = {p for p in directory.rglob("*") if p.suffix.lower() == ".dxf" and p.is_file()}
        sidecars = {d.with_suffix(".json") for d in drawings}
        requests = {p for p in directory.rglob("*.tunnel.json") if p.is_file()} - sidecars
        found = sorted(drawings | requests)
        if not found:
            raise UsageError(f"{argument}: no designs (*.tunnel.json, *.dxf) in this directory")
        names.extend(str(p) for p in found)
    return list(dict.fromkeys(names))


def _drawing_of(path: Path) -> Path | None:
    """The drawing whose sidecar ``path`` is (``NAME.dxf``, any case, beside ``NAME.json``)."""
    if path.suffix != ".json" or not path.is_file():
        return None
    for suffix in (".dxf", ".DXF", ".Dxf"):
        if path.with_suffix(suffix).is_file():
            return path.with_suffix(suffix)
    return None


def check_processes(workers: int, designs: int) -> int:
    """How many designs ``pcg check`` plans at once: ``workers`` (0 = one per CPU), at most one
    per design. A single design is planned alone and fans its cells out instead."""
    from service.local_fanout import available_cpus

    wanted = available_cpus() if workers <= 0 else workers
    return max(1, min(wanted, designs)) if designs > 1 else 1


def check_one(
    name: str,
    workers: int,
    certify: str | None = None,
    cad: CadOptions | None = None,
    line: ProgressLine | None = None,
    margin: tuple[str, float] | None = None,
    time_budget: float | None = None,
    budgets: dict[str, int] | None = None,
) -> Outcome:
    """Plan one design file for ``pcg check``; the outcome without the bulky pipeline output.
    ``cad`` says how to read a ``*.dxf`` design; ``line`` shows the planner's progress;
    ``margin`` (field, amount) adds the margin probe of a traversable design;
    ``time_budget`` and ``budgets`` replace the default budgets (not the margin probe's)."""
    if line is not None:
        line.relabel(name)
    try:
        document = load_request(name, None, cad)
        progress = None if line is None else line.update
        outcome = plan_document(document, workers, certify, progress, time_budget, budgets)
    except UsageError as exc:
        return Outcome(EXIT_INVALID, error=str(exc))
    outcome.request = outcome.output = None
    if margin is not None and outcome.code == EXIT_FOUND:
        from service.cli.margin import check_margin

        outcome = check_margin(outcome, document, margin, certify)
    return outcome


def _report(
    names: list[str],
    outcomes: Iterable[Outcome],
    line: ProgressLine | None = None,
    count: bool = False,
) -> list[tuple[str, Outcome]]:
    """Print each design's line as its outcome comes (out of the progress line's way); with
    ``count``, the progress line counts the designs done."""
    cases = []
    for name, outcome in zip(names, outcomes, strict=True):
        cases.append((name, outcome))
        if line is None:
            sys.stdout.write(_check_line(name, outcome) + "\n")
            sys.stdout.flush()
        else:
            line.write(_check_line(name, outcome) + "\n")
        if line is not None and count:
            line.update(f"{len(cases)} done", len(cases) / len(names))
    return cases


def _check_line(name: str, outcome: Outcome) -> str:
    if outcome.result is None:
        return f"ERROR {name}: {outcome.error}"
    label = {EXIT_FOUND: "PASS", EXIT_NO_PATH: "FAIL", EXIT_UNDECIDED: "UNDECIDED"}[outcome.code]
    margin = f"; {outcome.margin}" if outcome.margin else ""
    return f"{label} {name}: {verdict(outcome.result)}, {outcome.seconds:.2f} s{margin}"


def junit_xml(cases: Sequence[tuple[str, Outcome]], undecided_ok: bool = False) -> bytes:
    """A JUnit XML report: one testsuite, one testcase per design file. A proven "no path" is a
    failure; an undecided design is an error (skipped with ``undecided_ok``), as is an invalid
    one."""
    import xml.etree.ElementTree as ET  # only for --junit: not loaded at every start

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
            # Unreadable or invalid (exit 2), or not planned: the planner or the service failed.
            kind = "invalid" if outcome.code == EXIT_INVALID else "failed"
            ET.SubElement(case, "error", message=outcome.error, type=kind).text = outcome.error
        elif outcome.code == EXIT_NO_PATH:
            text = verdict(outcome.result) + (f"; {outcome.margin}" if outcome.margin else "")
            node = ET.SubElement(case, "failure", message=text, type="no_path")
            evidence = {k: outcome.result.get(k) for k in ("proof", "diagnosis")}
            node.text = json.dumps(evidence, indent=1, default=str)
        elif outcome.code == EXIT_UNDECIDED:
            text = verdict(outcome.result) + (f"; {outcome.margin}" if outcome.margin else "")
            kind = "skipped" if undecided_ok else "error"
            node = ET.SubElement(case, kind, message=text, type="undecided")
            node.text = json.dumps(outcome.result.get("undecided"), indent=1, default=str)
        else:
            out = ET.SubElement(case, "system-out")
            out.text = verdict(outcome.result) + (f"; {outcome.margin}" if outcome.margin else "")
    root = ET.Element("testsuites")
    root.append(suite)
    ET.indent(root)
    report: bytes = ET.tostring(root, encoding="utf-8", xml_declaration=True)
    return report
