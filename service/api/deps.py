"""FastAPI dependencies of the routers, as ``Annotated`` aliases.

The application's state (settings, job store, scheduler) is created by
:func:`service.api.app.create_app` and stored on ``app.state``.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, HTTPException, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from service.api.auth import DENIED, token_matches
from service.jobs.scheduler import Scheduler
from service.jobs.store import JobStore
from service.settings import Settings

_bearer = HTTPBearer(auto_error=False, description="The service's PCG_API_TOKEN.")


def get_settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


def get_store(request: Request) -> JobStore:
    store: JobStore = request.app.state.store
    return store


def get_scheduler(request: Request) -> Scheduler:
    scheduler: Scheduler = request.app.state.scheduler
    return scheduler


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[JobStore, Depends(get_store)]
SchedulerDep = Annotated[Scheduler, Depends(get_scheduler)]


def require_token(
    request: Request,
    settings: SettingsDep,
    _credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> None:
    """401 unless the request carries ``Authorization: Bearer <PCG_API_TOKEN>`` (when set).

    :class:`service.api.auth.BearerTokenGuard` has already refused such a request before its
    body was read; this dependency declares the scheme in the OpenAPI document and checks again.
    """
    token = settings.token
    if token is not None and not token_matches(request.headers.get("authorization"), token):
        raise HTTPException(status_code=401, detail=DENIED, headers={"WWW-Authenticate": "Bearer"})


JSON_MEDIA_TYPE = "application/json"


def require_json_body(request: Request) -> None:
    """415 for a body not declared as JSON (``application/json`` or ``application/*+json``,
    parameters such as ``charset`` allowed), naming the type received and the one expected.

    FastAPI would hand such a body on as bytes and answer "Input should be a valid dictionary".
    A request without a body passes, to get the 422 of a missing body.
    """
    headers = request.headers
    if headers.get("content-length", "0") == "0" and "transfer-encoding" not in headers:
        return
    received = headers.get("content-type")
    media_type = (received or "").partition(";")[0].strip().lower()
    kind, _, subtype = media_type.partition("/")
    if kind == "application" and (subtype == "json" or subtype.endswith("+json")):
        return
    what = f"Content-Type {received!r}" if received else "no Content-Type"
    raise HTTPException(
        status_code=415,
        detail=f"the body was sent with {what}; send the plan request as {JSON_MEDIA_TYPE}",
    )
