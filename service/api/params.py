"""Request parameters the jobs and margins routers share: the ``Idempotency-Key`` header, the
list pages' ``limit`` and ``cursor``, and the errors they answer with (the contract's 422 and
429 bodies, the same for both resources)."""

from __future__ import annotations

import base64
import binascii
import uuid
from collections.abc import Callable
from typing import Annotated, Protocol, TypeVar

from fastapi import Header, HTTPException, Path, Query
from fastapi.exceptions import RequestValidationError

from service.settings import Settings

IdempotencyKey = Annotated[
    str | None,
    Header(
        alias="Idempotency-Key",
        min_length=1,
        max_length=200,
        pattern=r"^[\x21-\x7e]+$",
        description="Retrying a POST with the same key returns the same job (or margin run).",
    ),
]
PageLimit = Annotated[int | None, Query(ge=1, le=1000, description="Page size.")]
PageCursor = Annotated[
    str | None, Query(max_length=64, description="next_cursor of the previous page.")
]

ResourceId = Annotated[
    str,
    Path(description="The job's (or margin's) id, a UUID; any other text is an unknown id: 404."),
]
"""A job or margin id in a path: text, not a UUID type, so that a malformed id is a 404 (no such
job, as the contract says) rather than a 422."""


def canonical_id(text: str) -> str | None:
    """The stored form of an id given in a path (a UUID in any of its spellings), or None when
    the text is no UUID, so no job or margin has it."""
    try:
        return str(uuid.UUID(text))
    except ValueError:
        return None


def not_found(kind: str, text: str) -> HTTPException:
    """The 404 of an unknown job or margin id (quoted at most 100 characters of it)."""
    return HTTPException(status_code=404, detail=f"no {kind} with id {text[:100]}")


SQLITE_MAX_INTEGER = 2**63 - 1


# A cursor names the list it pages ("seq", the jobs' list, as it always did), so that one
# list's cursor is refused by the other instead of paging it from an unrelated position.
JOBS_CURSOR, MARGINS_CURSOR = "seq", "margin"


def encode_cursor(seq: int, kind: str = JOBS_CURSOR) -> str:
    return base64.urlsafe_b64encode(f"{kind}:{seq}".encode()).decode().rstrip("=")


def decode_cursor(cursor: str, kind: str = JOBS_CURSOR) -> int:
    try:
        text = base64.urlsafe_b64decode(cursor + "=" * (-len(cursor) % 4)).decode()
        found, _, value = text.partition(":")
        if found != kind or not (value.isascii() and value.isdigit()):
            raise ValueError(text)
        seq = int(value)
        if seq > SQLITE_MAX_INTEGER:  # SQLite would raise OverflowError: a 500
            raise ValueError(text)
        return seq
    except (ValueError, binascii.Error, UnicodeDecodeError):
        raise RequestValidationError(
            [field_error(("query", "cursor"), "not a cursor returned by this service")]
        ) from None


class _Paged(Protocol):
    @property
    def seq(self) -> int: ...


Record = TypeVar("Record", bound=_Paged)


def list_page(
    fetch: Callable[[int, int | None], list[Record]], size: int, cursor: str | None, kind: str
) -> tuple[list[Record], str | None]:
    """One page of a list newest first: ``fetch(limit, before_seq)`` asked for one record more
    than ``size`` (whether there is a next page), and that page's ``next_cursor`` of ``kind``."""
    before = decode_cursor(cursor, kind) if cursor is not None else None
    records = fetch(size + 1, before)
    more = len(records) > size
    records = records[:size]
    return records, encode_cursor(records[-1].seq, kind) if more and records else None


def field_error(loc: tuple[str, ...], msg: str) -> dict[str, object]:
    """One entry of a 422's ``detail``."""
    return {"loc": loc, "msg": msg, "type": "value_error"}


def key_reused() -> RequestValidationError:
    return RequestValidationError(
        [field_error(("header", "Idempotency-Key"), "was already used for a different request")]
    )


def queue_full(settings: Settings) -> HTTPException:
    return HTTPException(
        status_code=429,
        detail=f"the queue is full ({settings.max_queue} jobs waiting); retry later",
        headers={"Retry-After": str(settings.retry_after)},
    )
