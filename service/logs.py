"""Log lines of the service: text, or one JSON object per line (``PCG_LOG_FORMAT=json``).

A JSON line has ``time`` (ISO 8601, UTC), ``level``, ``logger``, ``message``, ``process`` and,
on every line about a job, ``job_id``; a traceback goes in ``exception``. The job id comes from,
in this order: ``extra={"job_id": ...}`` at the call; the job being handled
(:func:`job_context`: the scheduler's events, a worker's task, a request's response that names
a job in ``Location``, see :class:`JobLogContext`); a job id in the message itself (lines such
as ``job <id> succeeded``); for uvicorn's access lines, the path ``/v1/jobs/<id>/...`` (a
margin's id in ``/v1/margins/<id>`` is no job's).

An access line (logger ``uvicorn.access``) in JSON also has ``method``, ``path`` (without the
query), ``status``, ``duration_ms`` (from the request's arrival to its response's start, timed
by :class:`JobLogContext`) and ``client`` as fields of their own.

The server and its local workers log through :func:`configure_logging`; uvicorn's loggers,
access log included, propagate to the same handler (``pcg serve`` runs uvicorn with
``log_config=None`` in JSON mode).
"""

from __future__ import annotations

import json
import logging
import re
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from datetime import UTC, datetime
from typing import Literal

from starlette.datastructures import Headers
from starlette.types import ASGIApp, Message, Receive, Scope, Send

LogFormat = Literal["text", "json"]
TEXT_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"

_JOB_ID: ContextVar[str | None] = ContextVar("pcg_job_id", default=None)
_DURATION_MS: ContextVar[float | None] = ContextVar("pcg_request_ms", default=None)
_UUID = re.compile(r"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}")
_JOB_LOCATION = re.compile(r"^/v1/jobs/([0-9a-f-]{36})$")
_JOB_PATH = re.compile(r"^/v1/jobs/([0-9a-fA-F-]{36})(?:/|$)")
ACCESS_LOGGER = "uvicorn.access"


@contextmanager
def job_context(job_id: str) -> Iterator[None]:
    """Lines logged inside the block (in this thread or task) are about ``job_id``."""
    token = _JOB_ID.set(job_id)
    try:
        yield
    finally:
        _JOB_ID.reset(token)


class JobIdFilter(logging.Filter):
    """Sets ``record.job_id`` (or None) on every record; see the module docstring."""

    def filter(self, record: logging.LogRecord) -> bool:
        access = access_fields(record)
        if access is not None:
            record.access = access
        if getattr(record, "job_id", None) is None:
            job_id = _JOB_ID.get()
            if job_id is None and access is not None:
                found = _JOB_PATH.match(str(access["path"]))
                job_id = found.group(1).lower() if found else None
            elif job_id is None:
                found = _UUID.search(record.getMessage())
                job_id = found.group(0) if found else None
            record.job_id = job_id
        return True


def access_fields(record: logging.LogRecord) -> dict[str, object] | None:
    """``method``, ``path``, ``status``, ``duration_ms`` and ``client`` of an access line
    (uvicorn logs its arguments as client, method, path with query, HTTP version, status), or
    None for any other line."""
    args = record.args
    if record.name != ACCESS_LOGGER or not isinstance(args, tuple) or len(args) != 5:
        return None
    client, method, full_path, _, status = args
    duration = _DURATION_MS.get()
    return {
        "method": str(method),
        "path": str(full_path).split("?", 1)[0],
        "status": int(str(status)),
        "duration_ms": None if duration is None else round(duration, 3),
        "client": str(client),
    }


class JsonFormatter(logging.Formatter):
    """One JSON object per line (newlines in messages and tracebacks are escaped)."""

    def format(self, record: logging.LogRecord) -> str:
        entry: dict[str, object] = {
            "time": datetime.fromtimestamp(record.created, tz=UTC).isoformat(
                timespec="milliseconds"
            ),
            "level": record.levelname,
            "logger": record.name,
            "message": record.getMessage(),
            "process": record.process,
        }
        job_id = getattr(record, "job_id", None)
        if job_id is not None:
            entry["job_id"] = job_id
        entry.update(getattr(record, "access", None) or {})
        if record.exc_info:
            entry["exception"] = self.formatException(record.exc_info)
        if record.stack_info:
            entry["stack"] = self.formatStack(record.stack_info)
        return json.dumps(entry, ensure_ascii=False, default=str)


def configure_logging(level: str, log_format: LogFormat, text_prefix: str = "") -> None:
    """Send every logger's lines (and Python warnings) to stderr in ``log_format``."""
    handler = logging.StreamHandler(sys.stderr)
    handler.addFilter(JobIdFilter())
    if log_format == "json":
        handler.setFormatter(JsonFormatter())
    else:
        handler.setFormatter(logging.Formatter(text_prefix + TEXT_FORMAT))
    root = logging.getLogger()
    for old in list(root.handlers):
        root.removeHandler(old)
    root.addHandler(handler)
    root.setLevel(level.upper())
    logging.captureWarnings(True)


class JobLogContext:
    """ASGI middleware: a response whose ``Location`` names a job (``POST /v1/jobs``) makes the
    lines logged while it is sent, uvicorn's access line among them, lines about that job; and
    the access line gets the request's duration up to its response's start (uvicorn logs it
    as that message is sent)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = time.perf_counter()

        async def send_with_job(message: Message) -> None:
            if message["type"] != "http.response.start":
                await send(message)
                return
            timing = _DURATION_MS.set(1000 * (time.perf_counter() - started))
            try:
                headers = Headers(raw=list(message.get("headers", [])))
                found = _JOB_LOCATION.match(headers.get("location", ""))
                if found:
                    with job_context(found.group(1)):
                        await send(message)
                else:
                    await send(message)
            finally:
                _DURATION_MS.reset(timing)

        await self.app(scope, receive, send_with_job)
