"""``pcg convert``: a CAD drawing (DXF) to the plan request JSON; and the drawing options that
``plan`` and ``check`` share with it (service.cad reads the drawing)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from service.cad import DEFAULT_LAYER, LENGTH_UNITS, CadOptions
from service.cli.common import EXIT_INVALID, fail, write_output


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    c = sub.add_parser(
        "convert",
        help="read a DXF drawing's walls (and its sidecar JSON) into a plan request",
        description="Write the plan request of a DXF drawing: the lines, polylines, arcs, "
        "splines and ellipses of one layer (blocks included), joined in any order and "
        "direction, are the walls (free space on their left, s from the lowest mouth); the "
        "other fields come from the sidecar JSON beside the drawing (DESIGN.json) and the "
        "options below. What was read is stated on stderr.",
    )
    c.add_argument("drawing", metavar="DESIGN.dxf")
    c.add_argument("-o", "--output", metavar="REQUEST.json", help="default: stdout")
    c.add_argument("--indent", type=int, default=1, help="JSON indentation (default 1)")
    c.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        help="do not state on stderr what was read (walls, units, curves, postures)",
    )
    add_drawing_arguments(c)
    c.set_defaults(func=cmd_convert)


def add_drawing_arguments(parser: argparse.ArgumentParser) -> None:
    """The options that say how to read a ``*.dxf`` request (ignored for JSON requests)."""
    group = parser.add_argument_group("DXF drawings (*.dxf)")
    group.add_argument(
        "--layer",
        help=f"the walls' layer (default: the sidecar's layer, else {DEFAULT_LAYER})",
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
    points = ("X1", "Y1", "X2", "Y2", "X3", "Y3")
    group.add_argument(
        "--start-points",
        type=float,
        nargs=6,
        metavar=points,
        help="the start posture as three drawing points (limbs 1, 2, 3), snapped to the walls",
    )
    group.add_argument("--target-points", type=float, nargs=6, metavar=points)
    group.add_argument(
        "--units",
        choices=tuple(LENGTH_UNITS),
        help="the request's length unit: convert the drawing from its $INSUNITS and the "
        "sidecar from its units (default: the sidecar's units, else the drawing's own)",
    )
    group.add_argument(
        "--chord",
        type=float,
        metavar="LENGTH",
        help="the largest distance of a flattened curve from its walls (default: 1%% of the "
        "robot radius)",
    )
    group.add_argument(
        "--mouth",
        type=float,
        nargs=2,
        action="append",
        metavar=("X", "Y"),
        help="a point on a mouth of a closed outline (twice for two mouths): that segment is "
        "left out, opening the outline into the tunnel's sides",
    )
    group.add_argument(
        "--snap",
        type=float,
        metavar="LENGTH",
        help="how far a posture point may be from its wall (default: 5%% of the robot radius)",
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
        start_points=_points(args.start_points),
        target_points=_points(args.target_points),
        units=args.units,
        chord=args.chord,
        snap=args.snap,
        mouths=None if args.mouth is None else tuple((x, y) for x, y in args.mouth),
    )


def _points(
    values: list[float] | None,
) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]] | None:
    if values is None:
        return None
    x1, y1, x2, y2, x3, y3 = values
    return (x1, y1), (x2, y2), (x3, y3)


def cmd_convert(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from pcg.errors import InvalidRequest
    from pcg.validate import validate
    from schemas.convert import request_to_input
    from schemas.request import PlanRequest
    from service.cad import CadError, read_drawing
    from service.failures import failure_message

    if not str(args.drawing).lower().endswith(".dxf"):
        return fail(EXIT_INVALID, f"{args.drawing}: pcg convert reads DXF drawings (*.dxf)")
    try:
        reading = read_drawing(Path(args.drawing), drawing_options(args))
        document = reading.request
        # The same checks as planning's first step, so a converted request is a valid one.
        validate(request_to_input(PlanRequest.model_validate(document)))
    except CadError as exc:
        return fail(EXIT_INVALID, str(exc))
    except (ValidationError, InvalidRequest) as exc:
        return fail(EXIT_INVALID, str(failure_message(exc)))
    text = json.dumps(document, indent=args.indent, allow_nan=False) + "\n"
    if args.output:
        write_output("-o", args.output, text)
    else:
        sys.stdout.write(text)
    if not args.quiet:
        sys.stderr.writelines(f"pcg convert: {line}\n" for line in reading.summary())
    return 0
