"""``pcg check --server URL`` and ``pcg plan --server URL``: the same commands, planned by a
running ``pcg serve`` through :mod:`service.client`.

They give the local commands' :class:`~service.cli.common.Outcome`, so the lines, exit codes
and JUnit report come from the same code: a plan request the server rejects (422) is an invalid
request (exit 2, a JUnit error) with the server's field and reason.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Iterator
from datetime import datetime
from typing import TYPE_CHECKING, Any

from service.cli.common import (
    EXIT_FAILED,
    EXIT_INVALID,
    EXIT_OF_STATUS,
    Outcome,
    UsageError,
    load_request,
    write_output,
)

if TYPE_CHECKING:
    from service.cad import CadOptions
    from service.cli.progress import ProgressLine
    from service.client import PlanningClient


def add_server_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("remote planning (a running pcg serve)")
    group.add_argument(
        "--server", metavar="URL", help="plan on this service (e.g. http://host:8000) instead"
    )
    group.add_argument(
        "--token-env",
        metavar="VAR",
        help="the environment variable that holds the service's API token (never the token)",
    )
    group.add_argument(
        "--salt",
        default="",
        help="mixed into each request's Idempotency-Key (default empty: a design already "
        "planned by the server is not planned again; e.g. a CI run id plans once per run)",
    )
    group.add_argument(
        "--retry-for",
        type=float,
        default=120.0,
        metavar="S",
        help="how long each call retries an unreachable, busy or failing server (default 120)",
    )
    group.add_argument(
        "--deadline",
        type=float,
        default=3600.0,
        metavar="S",
        help="give up on jobs not finished S seconds after the command started (default 3600)",
    )


def open_client(args: argparse.Namespace) -> PlanningClient:
    """The client for ``args.server``. Raises UsageError for a missing token variable or a bad
    ``--retry-for`` or ``--deadline``."""
    from service.client import PlanningClient, token_from_env  # httpx: only for --server

    try:
        token = token_from_env(args.token_env)
    except KeyError as exc:
        raise UsageError(str(exc.args[0])) from None
    for flag, value in (("--retry-for", args.retry_for), ("--deadline", args.deadline)):
        if not 0 < value < float("inf"):
            raise UsageError(f"{flag}: must be a positive number of seconds, not {value:g}")
    return PlanningClient(args.server, token, retry_for=args.retry_for)


def retry_notes(command: str, line: ProgressLine) -> Callable[[str, str, float], None]:
    """A client's ``on_retry``: one line on stderr per retry, out of the progress line's way."""

    def on_retry(url: str, reason: str, delay: float) -> None:
        line.write(f"{command}: {url}: {reason}; retrying in {delay:.2g} s\n", sys.stderr)

    return on_retry


def check_remotely(
    client: PlanningClient,
    names: list[str],
    args: argparse.Namespace,
    cad: CadOptions | None = None,
    line: ProgressLine | None = None,
) -> Iterator[Outcome]:
    """Submit every design first (the server plans them side by side), then yield their
    outcomes in the files' order as each job finishes. ``cad`` reads ``*.dxf`` designs (the
    request sent is the JSON document, as ``pcg convert`` writes it); ``line`` shows the
    progress of the job waited for."""
    give_up = time.monotonic() + args.deadline
    submitted: list[Outcome | str] = []
    for name in names:
        try:
            document = with_certify(load_request(name, None, cad), args.certify)
        except UsageError as exc:
            submitted.append(Outcome(EXIT_INVALID, error=str(exc)))
            continue
        submitted.append(_submit(client, document, args.salt))
    for name, item in zip(names, submitted, strict=True):
        if isinstance(item, Outcome):
            yield item
            continue
        if line is not None:
            line.relabel(name)
        yield _finish(client, item, give_up, None if line is None else line.update)


def plan_remotely(
    client: PlanningClient,
    document: dict[str, Any],
    args: argparse.Namespace,
    on_progress: Callable[[str, float], None] | None = None,
) -> Outcome:
    """Plan one request on the server (``on_progress(stage, fraction)`` hears the job's
    progress); with ``--mcap`` and ``--svg``, download the job's archive and picture to those
    files."""
    from service.client import ServiceError

    give_up = time.monotonic() + args.deadline
    submitted = _submit(client, with_certify(document, args.certify), args.salt)
    if isinstance(submitted, Outcome):
        return submitted
    outcome = _finish(client, submitted, give_up, on_progress)
    if outcome.result is None:
        return outcome
    try:
        if args.mcap:
            write_output("--mcap", args.mcap, client.archive(submitted))
        if args.svg:
            write_output("--svg", args.svg, client.svg(submitted))
    except ServiceError as exc:
        return Outcome(EXIT_FAILED, error=str(exc))
    return outcome


def with_certify(document: dict[str, Any], certify: str | None) -> dict[str, Any]:
    """The document with ``--certify`` applied, as the local commands plan it."""
    return document if certify is None else {**document, "certify": certify}


def _submit(client: PlanningClient, document: dict[str, Any], salt: str) -> Outcome | str:
    """The job id, or the outcome of a request the server refused."""
    from service.client import InvalidRequestError, ServiceError

    try:
        return str(client.submit(document, salt)["id"])
    except InvalidRequestError as exc:
        return Outcome(EXIT_INVALID, error=exc.reason)
    except ServiceError as exc:
        return Outcome(EXIT_FAILED, error=str(exc))


def _finish(
    client: PlanningClient,
    job_id: str,
    give_up: float,
    on_progress: Callable[[str, float], None] | None = None,
) -> Outcome:
    """Wait for the job until the monotonic time ``give_up`` and download its plan: the
    outcome as the local planner gives it."""
    from service.client import ServiceError

    try:
        job = client.wait(job_id, max(0.0, give_up - time.monotonic()), on_progress)
        if job["status"] != "succeeded":
            error = str(job.get("error") or job["status"])
            if error.startswith("invalid request:"):
                return Outcome(EXIT_INVALID, error=error)
            return Outcome(EXIT_FAILED, error=f"planner failed: {error} (job {job_id})")
        result = client.plan(job_id)
    except ServiceError as exc:
        return Outcome(EXIT_FAILED, error=str(exc))
    code = EXIT_OF_STATUS.get(str(result.get("status")))
    if code is None:
        return Outcome(EXIT_FAILED, error=f"job {job_id}: a plan without a known status")
    return Outcome(code, result, seconds=_job_seconds(job))


def _job_seconds(job: dict[str, Any]) -> float:
    """How long the job's last attempt ran on the server."""
    try:
        started = datetime.fromisoformat(str(job["started_at"]))
        finished = datetime.fromisoformat(str(job["finished_at"]))
    except (KeyError, TypeError, ValueError):
        return 0.0
    return max(0.0, (finished - started).total_seconds())
