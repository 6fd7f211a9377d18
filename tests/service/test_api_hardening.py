"""The HTTP API against a hostile user (issue 12): query values that overflow, HEAD on every GET
endpoint and truthful ``Allow`` headers, the token checked before the body is read, 415 for a
body that is not declared JSON, and the docs page rendered with no network beyond 127.0.0.1.

Two servers for the whole module (one open, one with a token), one worker each.
"""

from __future__ import annotations

import base64
import json
import os
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from chromium import chromium_dom
from conftest import Server, quick_request

pytestmark = pytest.mark.timeout(120)

TOKEN = "s3cret-token"
SQLITE_MAX_INTEGER = 2**63 - 1
_json = {"Content-Type": "application/json"}


def _start(root: Path, **settings: Any) -> Server:
    """Ready once it answers: its worker starts meanwhile (``job_id`` waits for a plan)."""
    server = Server(root / "data", root / "server.log", workers=1, **settings)
    return server.start(ready=lambda health: True)


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    srv = _start(tmp_path_factory.mktemp("open"))
    try:
        yield srv
    finally:
        srv.stop()
        srv.client.close()


@pytest.fixture(scope="module")
def secured(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    srv = _start(tmp_path_factory.mktemp("secured"), api_token=TOKEN)
    try:
        yield srv
    finally:
        srv.stop()
        srv.client.close()


@pytest.fixture(scope="module")
def job_id(server: Server) -> str:
    """A succeeded job, so that every GET endpoint of a job has something to answer."""
    job = server.submit(quick_request())
    assert server.wait(job["id"], timeout=60)["status"] == "succeeded"
    return str(job["id"])


def _cursor(text: str) -> str:
    return base64.urlsafe_b64encode(text.encode()).decode().rstrip("=")


def _fields(resp: httpx.Response) -> list[str]:
    return [item["field"] for item in resp.json()["detail"]]


# --- 1. query and path values ------------------------------------------------------------------


@pytest.mark.parametrize(
    "params, field",
    [
        ({"cursor": _cursor("seq:99999999999999999999999")}, "cursor"),  # the reported 500
        ({"cursor": _cursor(f"seq:{SQLITE_MAX_INTEGER + 1}")}, "cursor"),
        ({"cursor": _cursor("seq:-1")}, "cursor"),
        ({"cursor": _cursor("seq:\u00b2")}, "cursor"),  # a Unicode digit
        ({"cursor": "%%%"}, "cursor"),
        ({"cursor": "x" * 65}, "cursor"),
        ({"limit": str(10**30)}, "limit"),
        ({"limit": "-1"}, "limit"),
        ({"limit": "1e3"}, "limit"),
        ({"status": "lost"}, "status"),
    ],
)
def test_hostile_list_parameters_get_422_naming_them(
    server: Server, params: dict[str, str], field: str
) -> None:
    resp = server.client.get("/v1/jobs", params=params)
    assert resp.status_code == 422, resp.text
    assert _fields(resp) == [field]


def test_the_largest_cursor_is_served(server: Server) -> None:
    resp = server.client.get("/v1/jobs", params={"cursor": _cursor(f"seq:{SQLITE_MAX_INTEGER}")})
    assert resp.status_code == 200, resp.text


@pytest.mark.parametrize(
    "path", ["/v1/jobs/1", "/v1/jobs/" + "9" * 500, "/v1/jobs/..%2F..%2Fetc/plan", "/v1/jobs/%00"]
)
def test_hostile_job_ids_get_4xx(server: Server, path: str) -> None:
    resp = server.client.get(path)
    assert resp.status_code in (404, 422), resp.text
    if resp.status_code == 422:
        assert _fields(resp) == ["job_id"]


# --- 2. HEAD and Allow ----------------------------------------------------------------------------


UNKNOWN_ID = "00000000-0000-4000-8000-000000000000"
# Bodies that change from one request to the next (free disk space): length not compared.
VOLATILE = {"/metrics"}


def _fill(template: str, job_id: str) -> str:
    """A path of the OpenAPI document with the job's id, and an unknown id for other ids."""
    return re.sub(r"\{[^}]+\}", UNKNOWN_ID, template.replace("{job_id}", job_id))


def _get_paths(server: Server, job_id: str) -> list[str]:
    """Every GET path of the OpenAPI document (ids filled in), plus the docs and their assets."""
    document = server.client.get("/openapi.json").json()
    paths = [_fill(p, job_id) for p, ops in document["paths"].items() if "get" in ops]
    assets = re.findall(r"""(?:src|href)=["']?(/[^"' >]+)""", server.client.get("/docs").text)
    return [*paths, "/openapi.json", "/docs", *assets]


def test_head_answers_as_get_without_a_body_on_every_get_endpoint(
    server: Server, job_id: str
) -> None:
    paths = _get_paths(server, job_id)
    assert len(paths) >= 10, paths
    for path in [*paths, f"/v1/jobs/{UNKNOWN_ID}"]:
        get = server.client.get(path)
        head = server.client.head(path)
        assert head.status_code == get.status_code, (path, head.status_code, get.status_code)
        assert head.content == b"", path
        assert head.headers.get("content-type") == get.headers.get("content-type"), path
        if path not in VOLATILE:
            assert head.headers.get("content-length") == str(len(get.content)), path
    health = server.client.head("/healthz")
    assert health.status_code == 200 and "allow" not in health.headers


def _atime_before_mtime(path: Path) -> float:
    """``path``'s access time, first set before its mtime (so that, under ``relatime``, the
    next read of the file moves it); its mtime (the ETag's) is kept."""
    st = path.stat()
    os.utime(path, ns=(st.st_mtime_ns - 100 * 10**9, st.st_mtime_ns))
    return path.stat().st_atime


def test_head_of_the_archive_sends_gets_headers_without_opening_the_file(
    server: Server, job_id: str
) -> None:
    url = f"/v1/jobs/{job_id}/archive.mcap"
    (archive,) = server.data_dir.rglob(f"{job_id}/archive.mcap")
    before = _atime_before_mtime(archive)
    get = server.client.get(url)
    assert get.status_code == 200 and len(get.content) == archive.stat().st_size > 0
    if archive.stat().st_atime == before:
        pytest.skip("this filesystem does not record reads in atime (noatime)")
    before = _atime_before_mtime(archive)
    head = server.client.head(url)
    assert head.status_code == 200 and head.content == b""
    # The client has the headers before the server is done with its response: the next
    # request on the same keep-alive connection is served only once that response is complete.
    assert server.client.get("/healthz").status_code == 200
    assert archive.stat().st_atime == before, "HEAD read the archive"
    assert {k: v for k, v in head.headers.items() if k != "date"} == {
        k: v for k, v in get.headers.items() if k != "date"
    }
    assert head.headers["content-length"] == str(archive.stat().st_size)
    # A Range is ignored on HEAD (RFC 9110 14.2: defined for GET only): the same whole-file
    # headers, and the file still not read; GET answers the range.
    before = _atime_before_mtime(archive)
    ranged = server.client.head(url, headers={"Range": "bytes=0-99"})
    assert ranged.status_code == 200 and ranged.content == b""
    assert ranged.headers["content-length"] == str(archive.stat().st_size)
    assert server.client.get("/healthz").status_code == 200
    assert archive.stat().st_atime == before, "HEAD with a Range read the archive"
    part = server.client.get(url, headers={"Range": "bytes=0-99"})
    assert part.status_code == 206 and len(part.content) == 100


def test_allow_lists_exactly_the_methods_that_work(server: Server, job_id: str) -> None:
    document = server.client.get("/openapi.json").json()
    paths = {_fill(p, job_id): {m.upper() for m in ops} for p, ops in document["paths"].items()}
    paths |= {"/docs": {"GET"}, "/openapi.json": {"GET"}}
    for path, declared in paths.items():
        resp = server.client.request("PATCH", path)
        assert resp.status_code == 405, (path, resp.text)
        allowed = {m.strip() for m in resp.headers["allow"].split(",")}
        assert allowed == declared | ({"HEAD"} if "GET" in declared else set()), path
        for method in allowed:
            kwargs: dict[str, Any] = {"json": {}} if method == "POST" else {}
            answer = server.client.request(method, path, **kwargs)
            assert answer.status_code != 405, (method, path)
    cancel = server.client.head(f"/v1/jobs/{job_id}/cancel")  # POST only: HEAD is not allowed
    assert cancel.status_code == 405 and cancel.headers["allow"] == "POST"


# --- 7. authentication first; 415 ----------------------------------------------------------------


def test_the_token_is_checked_before_the_body_or_the_query(secured: Server) -> None:
    anonymous = httpx.Client(base_url=secured.url, timeout=10.0)
    try:
        attempts: list[tuple[str, str, dict[str, Any]]] = [
            ("POST", "/v1/jobs", {"content": b'{"tunnel": ', "headers": _json}),
            ("POST", "/v1/jobs", {"content": b"walls", "headers": {"Content-Type": "text/plain"}}),
            ("POST", "/v1/jobs", {"content": b"\xff\xfe", "headers": _json}),
            ("GET", "/v1/jobs", {"params": {"cursor": _cursor("seq:99999999999999999999999")}}),
            ("GET", "/v1/jobs", {"params": {"limit": "many"}}),
            ("GET", "/v1/jobs/not-a-uuid", {}),
            ("POST", "/v1/jobs/not-a-uuid/cancel", {}),
            ("HEAD", "/v1/workers", {}),
            ("GET", "/openapi.json", {}),
            ("GET", "/docs", {}),
            ("PATCH", "/v1/jobs", {}),
        ]
        for method, path, kwargs in attempts:
            resp = anonymous.request(method, path, **kwargs)
            assert resp.status_code == 401, (method, path, resp.status_code, resp.text)
            assert resp.headers["www-authenticate"] == "Bearer"
            if method != "HEAD":
                assert resp.json() == {"detail": "missing or invalid bearer token"}
        assert anonymous.head("/healthz").status_code == 200
    finally:
        anonymous.close()
    # With the token the same malformed body is a 422 naming the body.
    resp = secured.client.post("/v1/jobs", content=b'{"tunnel": ', headers=_json)
    assert resp.status_code == 422 and _fields(resp) == ["body"]


@pytest.mark.parametrize(
    "content_type, named",
    [
        ("text/plain", "'text/plain'"),
        ("application/x-www-form-urlencoded", "'application/x-www-form-urlencoded'"),  # curl -d
        ("application/xml; charset=utf-8", "'application/xml; charset=utf-8'"),
        (None, "no Content-Type"),
    ],
)
def test_a_body_not_declared_json_gets_415(
    server: Server, content_type: str | None, named: str
) -> None:
    body = json.dumps(quick_request()).encode()
    headers = {"Content-Type": content_type} if content_type else {}
    resp = server.client.post("/v1/jobs", content=body, headers=headers)  # raw bytes: no type
    assert resp.status_code == 415, resp.text
    detail = resp.json()["detail"]
    assert named in detail and "application/json" in detail, detail


def test_json_with_a_charset_is_accepted(server: Server) -> None:
    resp = server.client.post(
        "/v1/jobs",
        content=json.dumps(quick_request()).encode(),
        headers={"Content-Type": "application/json; charset=utf-8"},
    )
    assert resp.status_code == 202, resp.text


# --- 8. the docs page works offline --------------------------------------------------------------


def test_docs_page_renders_the_operations_offline(server: Server, tmp_path: Path) -> None:
    page = server.client.get("/docs")
    assert page.status_code == 200
    assert not re.search(r"https?://", page.text), "the docs page loads something off this host"
    dom = chromium_dom(f"{server.url}/docs", tmp_path, budget_ms=8000)
    operations = set(re.findall(r'class="opblock-summary-path"[^>]*data-path="([^"]+)"', dom))
    assert {"/v1/jobs", "/v1/jobs/{job_id}", "/healthz"} <= operations, dom[-3000:]
