"""The ``pcg`` command: ``plan`` one request, ``check`` tunnel designs, ``serve`` the HTTP API.

One module per sub-command, each with its ``add_parser``; what they share is in ``common``.

Exit codes of ``pcg plan``: 0 a gait was found, 3 proven no path, 4 undecided (neither a gait
nor a proof within the budget), 2 invalid request (one line on stderr naming the field and the
reason), 1 the planner failed (problem too large).
``pcg check`` exits 0 only if every design is traversable (or undecided, with --undecided-ok).
``pcg convert`` writes the request of a DXF drawing (0, or 2 for a drawing it cannot read).
``pcg gc`` deletes old finished jobs of a data dir (0, or 2 for an unusable data dir).
``pcg margin`` varies friction or robot_radius (0 with the report, 2 invalid input, 1 a probe
failed).
Every output file goes through service.outputs (a regular file is replaced atomically; a symlink's
target likewise; a device or a FIFO is written in place; ``-`` is stdout); one that cannot be
written exits 2 (OutputError).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from service.cli import check, convert, gc, margin, plan, serve
from service.cli.common import EXIT_INVALID, OutputError, fail

COMMANDS = (plan, check, serve, gc, convert, margin)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pcg", description="PCG foothold planner")
    parser.add_argument("--version", action=_VersionAction)
    sub = parser.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


class _VersionAction(argparse.Action):
    """``--version``: reads the package metadata only when asked (importlib.metadata costs some
    10 ms, and every command builds this parser)."""

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs: Any) -> None:
        kwargs.setdefault("help", "show program's version number and exit")
        super().__init__(
            option_strings, argparse.SUPPRESS, nargs=0, default=argparse.SUPPRESS, **kwargs
        )

    def __call__(self, parser: argparse.ArgumentParser, *_: Any) -> None:
        sys.stdout.write(f"pcg {package_version()}\n")
        parser.exit()


def package_version() -> str:
    """The installed package's version (its metadata), or "unknown" when not installed."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("pcg-planner")
    except PackageNotFoundError:
        return "unknown"


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        code: int = args.func(args)
    except OutputError as exc:
        return fail(EXIT_INVALID, str(exc))
    return code


if __name__ == "__main__":
    sys.exit(main())
