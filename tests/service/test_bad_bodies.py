"""Invalid requests get a 4xx naming the field and the reason; the server keeps serving."""

from __future__ import annotations

import json

import pytest
from conftest import example, quick_request

pytestmark = pytest.mark.timeout(120)


def _post_raw(server, body: bytes, content_type: str = "application/json"):
    return server.client.post("/v1/jobs", content=body, headers={"Content-Type": content_type})


def _fields(resp) -> list[str]:
    return [item["field"] for item in resp.json()["detail"]]


def test_bad_bodies_are_rejected_with_useful_messages(server_factory):
    server = server_factory(workers=1, max_walls=64, max_body_bytes=200_000)
    good = example("straight")

    resp = _post_raw(server, b'{"tunnel": {"walls": [')
    assert resp.status_code == 422
    assert "malformed JSON" in resp.json()["detail"][0]["msg"]

    body = json.dumps({**good, "friction": float("nan")}).encode()  # Python writes NaN
    resp = _post_raw(server, body)
    assert resp.status_code == 422 and _fields(resp) == ["friction"]
    assert "finite" in resp.json()["detail"][0]["msg"]

    walls = json.loads(json.dumps(good["tunnel"]["walls"]))
    walls[1]["end"][0] = 1e999  # infinity after parsing
    resp = _post_raw(server, json.dumps({**good, "tunnel": {"walls": walls}}).encode())
    assert resp.status_code == 422 and _fields(resp) == ["tunnel.walls[1].end[0]"]

    resp = server.client.post("/v1/jobs", json={**good, "robot_radius": -60})
    assert resp.status_code == 422 and _fields(resp) == ["robot_radius"]
    assert "greater than 0" in resp.json()["detail"][0]["msg"]

    resp = server.client.post("/v1/jobs", json={**good, "colour": "red"})
    assert resp.status_code == 422 and _fields(resp) == ["colour"]

    resp = server.client.post("/v1/jobs", json={**good, "cubes_per_cell": 0})
    assert resp.status_code == 422 and _fields(resp) == ["cubes_per_cell"]

    resp = server.client.post("/v1/jobs", json={**good, "cubes_per_cell": 1000})
    assert resp.status_code == 422 and _fields(resp) == ["cubes_per_cell"]
    assert "at most 64" in resp.json()["detail"][0]["msg"]

    # An infeasible start is caught by the planner's own (cheap) input check, at POST time.
    resp = server.client.post("/v1/jobs", json={**good, "start": [250, 260, 270]})
    assert resp.status_code == 422, resp.text
    item = resp.json()["detail"][0]
    assert item["field"] == "start" and item["type"] == "infeasible_posture"
    resp = server.client.post("/v1/jobs", json={**good, "target": [30, 560, 5000]})
    assert resp.status_code == 422 and _fields(resp) == ["target[2]"]

    resp = server.client.post(
        "/v1/jobs", json={**good, "tunnel": {"walls": [{"start": [0, 0], "end": [0, 0]}] * 2}}
    )
    assert resp.status_code == 422 and _fields(resp)[0].startswith("tunnel.walls")

    many = [{"start": [0, i], "end": [0, i + 1]} for i in range(10_000)]
    resp = server.client.post("/v1/jobs", json={**good, "tunnel": {"walls": many}})
    assert resp.status_code in (413, 422), resp.text
    many = [{"start": [0, i], "end": [0, i + 1]} for i in range(1000)]
    resp = server.client.post("/v1/jobs", json={**good, "tunnel": {"walls": many}})
    assert resp.status_code == 422 and _fields(resp) == ["tunnel.walls"]
    assert "at most 64 walls" in resp.json()["detail"][0]["msg"]

    resp = _post_raw(server, b" " * 300_000 + json.dumps(good).encode())
    assert resp.status_code == 413 and "limit" in resp.json()["detail"]

    def chunks():
        for _ in range(40):
            yield b" " * 10_000

    resp = server.client.post(
        "/v1/jobs", content=chunks(), headers={"Content-Type": "application/json"}
    )
    assert resp.status_code == 413

    resp = _post_raw(server, json.dumps(good).encode(), content_type="text/plain")
    assert 400 <= resp.status_code < 500

    resp = _post_raw(server, b"[1, 2, 3]")
    assert resp.status_code == 422

    # s = 300 is the end of wall 1, (-40, 0), and the start of wall 2, (40, 0): two points.
    corner = {**good, "start": [300, 310, 330]}
    resp = server.client.post("/v1/jobs", json=corner)
    assert resp.status_code == 422 and _fields(resp) == ["start[0]"], resp.text
    assert "start_walls" in resp.json()["detail"][0]["msg"]
    resp = server.client.post("/v1/jobs", json={**corner, "start_walls": [1, 1, 2]})
    assert resp.status_code == 422 and _fields(resp) == ["start_walls[1]"], resp.text
    assert "does not hold start[1] = 310" in resp.json()["detail"][0]["msg"]
    resp = server.client.post("/v1/jobs", json={**corner, "start_walls": [1, 2, 3]})
    assert resp.status_code == 422 and _fields(resp) == ["start_walls[2]"], resp.text
    resp = server.client.post("/v1/jobs", json={**corner, "start_walls": [0, 2, 2]})
    assert resp.status_code == 422 and _fields(resp) == ["start_walls[0]"], resp.text
    resp = server.client.post("/v1/jobs", json={**good, "target": [30, 300, 580]})
    assert resp.status_code == 422 and _fields(resp) == ["target[1]"], resp.text

    # Nothing above created a job, and the server still plans.
    assert server.client.get("/v1/jobs").json()["jobs"] == []
    job = server.submit(quick_request())
    assert server.wait(job["id"], timeout=60)["status"] == "succeeded"
    assert server.client.get("/healthz").json()["status"] == "ok"
    # Naming the wall resolves the start: limb 1 at (-40, 0), the bottom of wall 1.
    job = server.submit({**corner, "start_walls": [1, 2, 2]})
    assert server.wait(job["id"], timeout=60)["status"] == "succeeded"
    first = server.client.get(f"/v1/jobs/{job['id']}/plan").json()["steps"][0]
    assert first["walls"] == [1, 2, 2] and first["points"][0] == [-40.0, 0.0]


def test_ten_thousand_walls_over_the_wall_limit(server_factory):
    server = server_factory(workers=1)  # default limits: 1 MiB body, 600 walls
    good = example("straight")
    many = [{"start": [0, i], "end": [0, i + 1]} for i in range(10_000)]
    resp = server.client.post("/v1/jobs", json={**good, "tunnel": {"walls": many}})
    assert resp.status_code == 422
    assert _fields(resp) == ["tunnel.walls"]
    assert "got 10000" in resp.json()["detail"][0]["msg"]
    assert server.client.get("/healthz").status_code == 200


def test_bearer_token_guards_everything_but_healthz(server_factory):
    server = server_factory(workers=1, api_token="s3cret")
    anonymous = server.client.__class__(base_url=server.url, timeout=10.0)
    try:
        assert anonymous.get("/healthz").status_code == 200
        for method, path in [
            ("GET", "/v1/jobs"),
            ("POST", "/v1/jobs"),
            ("GET", "/v1/workers"),
            ("GET", "/openapi.json"),
            ("GET", "/docs"),
            ("GET", "/v1/jobs/00000000-0000-4000-8000-000000000000"),
        ]:
            resp = anonymous.request(method, path, json=quick_request())
            assert resp.status_code == 401, (method, path, resp.text)
            assert resp.headers["www-authenticate"] == "Bearer"
        wrong = anonymous.get("/v1/jobs", headers={"Authorization": "Bearer nope"})
        assert wrong.status_code == 401
    finally:
        anonymous.close()
    assert server.client.get("/openapi.json").status_code == 200
    job = server.submit(quick_request())
    assert server.wait(job["id"], timeout=60)["status"] == "succeeded"
