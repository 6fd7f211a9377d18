"""A small synchronous client of the planning service (``pcg serve``), as ``pcg check --server``
and ``pcg plan --server`` use it.

Every call retries what a restarting or busy server answers: connection errors, 5xx, and 429/503
after their ``Retry-After`` seconds; other delays grow exponentially (0.25 s doubling up to 5 s),
all within ``retry_for`` seconds per call. A plan request is submitted with an
``Idempotency-Key`` derived from its content and a caller-given salt, so a retried POST (or a
retried CI job) gets the job it already created instead of planning again.

Errors name the URL and the reason: :class:`InvalidRequestError` for a 422 (with the server's
field errors), :class:`ServiceError` for everything else.

>>> key = idempotency_key({"friction": 0.5}, salt="run-7")
>>> key.startswith("pcg-") and len(key) == 68
True
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Callable
from typing import Any

import httpx

from schemas.jobs import JobStatus

FINISHED = frozenset(status.value for status in JobStatus if status.finished)
RETRIED_STATUS = frozenset({429, 502, 503, 504})
"""Answers that say "later": a full queue, a server starting or stopping, a proxy without it."""

FIRST_DELAY, MAX_DELAY = 0.25, 5.0
"""Exponential backoff between retries (seconds), when the server gives no Retry-After."""

FIRST_POLL, MAX_POLL = 0.1, 1.0
"""Polling interval of a job's status: fast for quick plans, then once a second."""


class ServiceError(Exception):
    """A call to the service failed: ``url`` and a one-line ``reason``."""

    def __init__(self, url: str, reason: str, status: int | None = None) -> None:
        super().__init__(f"{url}: {reason}")
        self.url, self.reason, self.status = url, reason, status


class InvalidRequestError(ServiceError):
    """The server rejected the plan request (422); ``errors`` are its ``{"field", "msg"}``."""

    def __init__(self, url: str, errors: list[dict[str, Any]]) -> None:
        self.errors = errors
        super().__init__(url, "invalid request: " + invalid_request_line(errors), 422)


def invalid_request_line(errors: list[dict[str, Any]]) -> str:
    """``robot_radius: Input should be greater than 0 (and 1 more)``: the local CLI's wording."""
    if not errors:
        return "the server gave no reason"
    first = errors[0]
    field, msg = str(first.get("field", "")), str(first.get("msg", "invalid value"))
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return (f"{field}: {msg}" if field else msg) + more


def idempotency_key(request: dict[str, Any], salt: str = "") -> str:
    """The same key for the same request content and salt: ``pcg-`` and a SHA-256 in hex."""
    canonical = json.dumps(request, sort_keys=True, separators=(",", ":"), allow_nan=False)
    digest = hashlib.sha256(f"{salt}\n{canonical}".encode()).hexdigest()
    return f"pcg-{digest}"


def token_from_env(variable: str | None) -> str | None:
    """The API token held by the environment variable ``variable`` (its name, never the token
    itself, goes on a command line); raises KeyError naming it when unset or empty."""
    if not variable:
        return None
    token = os.environ.get(variable, "")
    if not token:
        raise KeyError(f"--token-env {variable}: the environment variable {variable} is not set")
    return token


class PlanningClient:
    """Jobs of one ``pcg serve`` at ``base_url`` (e.g. ``http://127.0.0.1:8000``).

    ``retry_for`` bounds the retries of each call, ``timeout`` each HTTP exchange (seconds);
    ``on_retry(url, reason, delay)`` hears of every retry (the CLI prints it on stderr).
    """

    def __init__(
        self,
        base_url: str,
        token: str | None = None,
        retry_for: float = 120.0,
        timeout: float = 30.0,
        on_retry: Callable[[str, str, float], None] | None = None,
    ) -> None:
        self.base_url = base_url.rstrip("/")
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.retry_for = retry_for
        self.on_retry = on_retry
        self._http = httpx.Client(base_url=self.base_url, headers=headers, timeout=timeout)

    def __enter__(self) -> PlanningClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._http.close()

    # --- jobs -------------------------------------------------------------------------------

    def submit(self, request: dict[str, Any], salt: str = "") -> dict[str, Any]:
        """Submit a plan request; the job (new, or the one this request and salt created)."""
        key = idempotency_key(request, salt)
        return self._json("POST", "/v1/jobs", json=request, headers={"Idempotency-Key": key})

    def job(self, job_id: str) -> dict[str, Any]:
        return self._json("GET", f"/v1/jobs/{job_id}")

    def wait(
        self,
        job_id: str,
        deadline: float | None = None,
        on_progress: Callable[[str, float], None] | None = None,
    ) -> dict[str, Any]:
        """Poll the job until it has finished (polls 0.1 s apart, growing to 1 s) and return it;
        ``on_progress(stage, fraction)`` hears each new progress; raises ServiceError after
        ``deadline`` seconds."""
        url = f"{self.base_url}/v1/jobs/{job_id}"
        give_up = None if deadline is None else time.monotonic() + deadline
        interval, seen = FIRST_POLL, None
        while True:
            job = self.job(job_id)
            progress = job.get("progress") or {}
            current = (str(progress.get("stage", "")), float(progress.get("fraction", 0.0)))
            if on_progress is not None and current != seen:
                on_progress(*current)
            seen = current
            if job["status"] in FINISHED:
                return job
            if give_up is not None and time.monotonic() + interval > give_up:
                raise ServiceError(url, f"still {job['status']} at the deadline ({deadline:.3g} s)")
            time.sleep(interval)
            interval = min(MAX_POLL, interval * 1.5)

    def plan(self, job_id: str) -> dict[str, Any]:
        """The plan result JSON of a succeeded job."""
        return self._json("GET", f"/v1/jobs/{job_id}/plan")

    def archive(self, job_id: str) -> bytes:
        """The MCAP archive of a succeeded job."""
        return self._call("GET", f"/v1/jobs/{job_id}/archive.mcap").content

    def svg(self, job_id: str) -> str:
        """The plan's SVG picture of a succeeded job."""
        return self._call("GET", f"/v1/jobs/{job_id}/plan.svg").text

    def cancel(self, job_id: str) -> dict[str, Any]:
        """Cancel a queued or running job; the job after (ServiceError 409 if it had finished)."""
        return self._json("POST", f"/v1/jobs/{job_id}/cancel")

    # --- retries ----------------------------------------------------------------------------

    def _json(self, method: str, path: str, **kwargs: Any) -> dict[str, Any]:
        response = self._call(method, path, **kwargs)
        try:
            data = response.json()
        except ValueError:
            raise ServiceError(str(response.url), "the answer is not JSON") from None
        if not isinstance(data, dict):
            raise ServiceError(str(response.url), "the answer is not a JSON object")
        return data

    def _call(self, method: str, path: str, **kwargs: Any) -> httpx.Response:
        """One request, retried while the server is unreachable, busy or failing (5xx), until
        ``retry_for`` seconds have passed; any other 4xx raises at once."""
        url = f"{self.base_url}{path}"
        give_up = time.monotonic() + self.retry_for
        delay = FIRST_DELAY
        while True:
            try:
                response = self._http.request(method, path, **kwargs)
            except httpx.TransportError as exc:
                reason = f"cannot reach the server ({type(exc).__name__}: {exc or 'no detail'})"
                wait = delay
            else:
                if response.status_code < 400:
                    return response
                reason = f"{response.status_code} {_detail(response)}"
                if response.status_code not in RETRIED_STATUS and response.status_code < 500:
                    raise _error(url, response)
                wait = _retry_after(response) or delay
            left = give_up - time.monotonic()
            if left <= 0:
                raise ServiceError(url, f"{reason}; gave up after {self.retry_for:g} s")
            wait = min(wait, left)
            if self.on_retry is not None:
                self.on_retry(url, reason, wait)
            time.sleep(wait)
            delay = min(MAX_DELAY, delay * 2)


def _retry_after(response: httpx.Response) -> float | None:
    """The Retry-After header in seconds (the service sends integers), or None."""
    try:
        seconds = float(response.headers.get("retry-after", ""))
    except ValueError:
        return None
    return max(0.0, seconds)


def _detail(response: httpx.Response) -> str:
    """The contract's error ``detail`` as one line, or the start of the body."""
    try:
        detail = response.json().get("detail")
    except (ValueError, AttributeError):
        return " ".join(response.text.split())[:200] or response.reason_phrase
    if isinstance(detail, list):
        return invalid_request_line([d for d in detail if isinstance(d, dict)])
    return " ".join(str(detail).split())[:500]


def _error(url: str, response: httpx.Response) -> ServiceError:
    if response.status_code == 422:
        try:
            detail = response.json().get("detail")
        except (ValueError, AttributeError):
            detail = None
        if isinstance(detail, list):
            return InvalidRequestError(url, [d for d in detail if isinstance(d, dict)])
    return ServiceError(url, f"{response.status_code} {_detail(response)}", response.status_code)
