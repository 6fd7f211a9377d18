"""``pcg plan``: plan one request; the plan JSON goes to stdout or ``-o``."""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
from pathlib import Path

from service.cli.common import (
    BUDGET_HELP,
    CERTIFY_CHOICES,
    CERTIFY_HELP,
    EXIT_FOUND,
    EXIT_INVALID,
    TIME_BUDGET_HELP,
    WORKERS_HELP,
    UsageError,
    fail,
    load_design,
    output_stream,
    parse_budgets,
    parse_time_budget,
    plan_document,
    verdict,
    write_output,
)
from service.cli.convert import add_drawing_arguments, drawing_options
from service.cli.progress import QUIET_HELP, ProgressLine, progress_wanted
from service.cli.remote import add_server_arguments, open_client, plan_remotely, retry_notes


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("plan", help="plan one request; the plan JSON goes to stdout or -o")
    p.add_argument(
        "request",
        nargs="?",
        metavar="REQUEST.json",
        help="request file, - for stdin, or a DXF drawing (DESIGN.dxf: see pcg convert)",
    )
    p.add_argument("--example", metavar="NAME", help=f"plan a packaged example: {_examples()}")
    p.add_argument("-o", "--output", metavar="PLAN.json")
    p.add_argument("--mcap", metavar="PLAN.mcap", help="also write the MCAP archive")
    p.add_argument("--svg", metavar="PLAN.svg", help="also draw the plan")
    p.add_argument("--indent", type=int, default=None, help="pretty-print the JSON")
    p.add_argument("--workers", type=int, default=0, help=WORKERS_HELP)
    p.add_argument("--certify", choices=CERTIFY_CHOICES, help=CERTIFY_HELP)
    p.add_argument("--time-budget", metavar="SECONDS", help=TIME_BUDGET_HELP)
    p.add_argument("--budget", action="append", metavar="NAME=N", help=BUDGET_HELP)
    p.add_argument("-q", "--quiet", action="store_true", help=QUIET_HELP)
    add_drawing_arguments(p)
    add_server_arguments(p)
    p.set_defaults(func=cmd_plan)


def cmd_plan(args: argparse.Namespace) -> int:
    try:
        time_budget = parse_time_budget(args.time_budget, bool(args.server))
        budgets = parse_budgets(args.budget, bool(args.server))
        document, reading = load_design(args.request, args.example, drawing_options(args))
    except UsageError as exc:
        return fail(EXIT_INVALID, str(exc))
    label = args.request or args.example
    if args.server:
        try:
            client = open_client(args)
        except UsageError as exc:
            return fail(EXIT_INVALID, str(exc))
        with client, ProgressLine(progress_wanted(args.quiet), label) as line:
            client.on_retry = retry_notes("pcg plan", line)
            outcome = plan_remotely(client, document, args, line.update)  # --mcap, --svg too
    else:
        with ProgressLine(progress_wanted(args.quiet), label) as line:
            outcome = plan_document(
                document, args.workers, args.certify, line.update, time_budget, budgets
            )
    if outcome.result is None:
        return fail(outcome.code, outcome.error)
    if outcome.code != EXIT_FOUND:
        sys.stderr.write(f"pcg plan: {verdict(outcome.result)}\n")
        diagnosis = (outcome.result.get("diagnosis") or {}).get("message")
        if diagnosis and sys.stderr.isatty():  # for people; scripts get the one line
            sys.stderr.write(f"pcg plan: diagnosis: {diagnosis}\n")
    text = json.dumps(outcome.result, indent=args.indent, allow_nan=False)
    if args.output:
        write_output("-o", args.output, text + "\n")
    else:
        sys.stdout.write(text + "\n")
    if args.mcap and not args.server:
        from service.archive.writer import write_archive_to

        meta = {"written_by": "pcg plan", "planning_seconds": f"{outcome.seconds:.3f}"}
        if reading is not None:  # how the drawing was read: units, chord error, walls
            meta["cad_reading"] = "\n".join(reading.summary())
        with output_stream("--mcap", args.mcap) as stream:
            write_archive_to(stream, document, outcome.output, outcome.result, meta)
    if args.svg and not args.server:
        from service.archive.svg import render_plan_svg

        write_output("--svg", args.svg, render_plan_svg(document, outcome.result))
    return outcome.code


def _examples() -> str:
    """The packaged examples' names, read from pcg/examples without importing pcg or schemas
    (numpy, pydantic): every ``pcg ... --help`` builds this help text."""
    spec = importlib.util.find_spec("pcg")
    folders = spec.submodule_search_locations if spec is not None else None
    if not folders:
        from schemas.examples import example_names

        return ", ".join(example_names())
    return ", ".join(sorted(path.stem for path in (Path(folders[0]) / "examples").glob("*.json")))
