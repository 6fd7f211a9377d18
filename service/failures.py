"""What went wrong planning a request, in one line a user can act on (CLI and job errors alike)."""

from __future__ import annotations

from pydantic import ValidationError

from pcg.errors import InvalidRequest, PCGError, ProblemTooLarge, SolverFailure
from schemas.errors import field_errors


def is_invalid_request(exc: BaseException) -> bool:
    """True for the request's own fault (schema or planner input checks), False otherwise."""
    return isinstance(exc, ValidationError | InvalidRequest)


def failure_message(exc: BaseException) -> str | None:
    """The message for a planning error, or None for any other exception (a bug, or the
    machine's fault such as MemoryError: the caller decides how to report it).

    An invalid request names its first field and how many more there are, for example
    ``invalid request: robot_radius: Input should be greater than 0 (and 1 more)``.
    """
    if isinstance(exc, ValidationError):
        errors = field_errors(exc)
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        return f"invalid request: {errors[0]}{more}"
    if isinstance(exc, InvalidRequest):
        return f"invalid request: {exc.field}: {exc.reason}"
    if isinstance(exc, ProblemTooLarge):
        return f"problem too large: {exc}"
    if isinstance(exc, SolverFailure):
        return f"solver failure: {exc}"
    if isinstance(exc, PCGError):
        return f"{type(exc).__name__}: {exc}"
    return None
