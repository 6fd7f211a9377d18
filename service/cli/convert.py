"""``pcg convert``: a CAD drawing (DXF) to the plan request JSON; and the drawing options that
``plan`` and ``check`` share with it (service.cad reads the drawing)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from service.cad import DEFAULT_LAYER, LENGTH_UNITS, CadOptions
from service.cli.common import EXIT_INVALID, UsageError, fail, load_request, write_output


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    c = sub.add_parser(
        "convert",
        help="read a DXF drawing's walls (and its sidecar JSON) into a plan request",
        description="Write the plan request of a DXF drawing: the LINE/LWPOLYLINE/POLYLINE "
        "entities of one layer, chained in drawing order, are the walls; the other fields come "
        "from the sidecar JSON beside the drawing (DESIGN.json) and the options below.",
    )
    c.add_argument("drawing", metavar="DESIGN.dxf")
    c.add_argument("-o", "--output", metavar="REQUEST.json", help="default: stdout")
    c.add_argument("--indent", type=int, default=1, help="JSON indentation (default 1)")
    add_drawing_arguments(c)
    c.set_defaults(func=cmd_convert)


def add_drawing_arguments(parser: argparse.ArgumentParser) -> None:
    """The options that say how to read a ``*.dxf`` request (ignored for JSON requests)."""
    group = parser.add_argument_group("DXF drawings (*.dxf)")
    group.add_argument(
        "--layer", default=DEFAULT_LAYER, help=f"the walls' layer (default {DEFAULT_LAYER})"
    )
    group.add_argument(
        "--sidecar",
        type=Path,
        metavar="FIELDS.json",
        help="the other request fields (default: DESIGN.json beside DESIGN.dxf, if it exists)",
    )
    group.add_argument("--friction", type=float, help="overrides the sidecar's friction")
    group.add_argument("--robot-radius", type=float, help="overrides the sidecar's robot_radius")
    group.add_argument("--start", type=float, nargs=3, metavar=("S1", "S2", "S3"))
    group.add_argument("--target", type=float, nargs=3, metavar=("S1", "S2", "S3"))
    group.add_argument(
        "--units",
        choices=tuple(LENGTH_UNITS),
        help="the request's length unit: convert the drawing from its $INSUNITS (default: keep "
        "the drawing's coordinates as they are)",
    )


def drawing_options(args: argparse.Namespace) -> CadOptions:
    """The CadOptions of parsed ``add_drawing_arguments`` options."""
    return CadOptions(
        layer=args.layer,
        sidecar=args.sidecar,
        friction=args.friction,
        robot_radius=args.robot_radius,
        start=None if args.start is None else tuple(args.start),
        target=None if args.target is None else tuple(args.target),
        units=args.units,
    )


def cmd_convert(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from pcg.errors import InvalidRequest
    from pcg.validate import validate
    from schemas.convert import request_to_input
    from schemas.request import PlanRequest
    from service.failures import failure_message

    if not str(args.drawing).lower().endswith(".dxf"):
        return fail(EXIT_INVALID, f"{args.drawing}: pcg convert reads DXF drawings (*.dxf)")
    try:
        document = load_request(args.drawing, None, drawing_options(args))
        # The same checks as planning's first step, so a converted request is a valid one.
        validate(request_to_input(PlanRequest.model_validate(document)))
    except UsageError as exc:
        return fail(EXIT_INVALID, str(exc))
    except (ValidationError, InvalidRequest) as exc:
        return fail(EXIT_INVALID, str(failure_message(exc)))
    text = json.dumps(document, indent=args.indent, allow_nan=False) + "\n"
    if args.output:
        write_output("-o", args.output, text)
    else:
        sys.stdout.write(text)
    return 0
