"""The plan picture (SVG) and the job view page, the page checked in headless Chromium."""

from __future__ import annotations

import functools
import http.server
import re
import threading
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from chromium import chromium_dom

from pcg.pipeline import plan
from schemas.convert import output_to_result, request_to_input
from schemas.examples import load_example
from schemas.request import PlanRequest
from service.archive.svg import render_plan_svg
from service.archive.view import render_view_html

SVG_NS = "{http://www.w3.org/2000/svg}"


@pytest.fixture(scope="module")
def straight() -> tuple[dict[str, Any], dict[str, Any]]:
    request = load_example("straight")
    output = plan(request_to_input(PlanRequest.model_validate(request)))
    result = output_to_result(output).model_dump(mode="json")
    assert result["status"] == "found"
    return request, result


def _texts(svg: str) -> list[str]:
    root = ET.fromstring(svg)
    return ["".join(t.itertext()).strip() for t in root.iter(f"{SVG_NS}text")]


def _ids(svg: str) -> set[str]:
    return {el.get("id", "") for el in ET.fromstring(svg).iter()}


def test_svg_numbers_walls_and_footholds_in_placement_order(straight: tuple[dict, dict]) -> None:
    request, result = straight
    svg = render_plan_svg(request, result)
    assert svg.lstrip().startswith("<?xml")
    texts = _texts(svg)  # parses: the SVG is well-formed XML
    n_walls = len(request["tunnel"]["walls"])
    for i in range(1, n_walls + 1):
        assert f"W{i}" in texts
    placements = 3 + result["exchanges"]  # footholds 1, 2, 3, then one per exchange
    numbers = sorted(int(t) for t in texts if t.isdigit() and f"foothold-{t}" in _ids(svg))
    assert numbers == list(range(1, placements + 1))
    ids = _ids(svg)
    for k in range(1, len(result["steps"])):
        assert f"posture-{k}" in ids
        assert f"move-{k}" in ids or _same_foothold(result["steps"], k)
    assert "posture-0" in ids


def _same_foothold(steps: list[dict], k: int) -> bool:
    limb = steps[k]["moved_limb"] - 1
    return steps[k]["points"][limb] == steps[k - 1]["points"][limb]


def test_svg_is_drawn_by_matplotlib_and_deterministic(straight: tuple[dict, dict]) -> None:
    request, result = straight
    first, second = render_plan_svg(request, result), render_plan_svg(request, result)
    assert first == second
    assert "Matplotlib" in first  # the generator's signature in the SVG metadata


def test_svg_without_a_path_shows_the_tunnel_and_the_postures(straight: tuple[dict, dict]) -> None:
    request, _ = straight
    svg = render_plan_svg(
        request,
        {"status": "no_path", "exchanges": None, "steps": [], "diagnosis": {"reason": "test"}},
    )
    texts = _texts(svg)
    assert {"W1", "W2", "S1", "S2", "S3", "T1", "T2", "T3"} <= set(texts)
    assert any("no path" in t for t in texts)


def test_view_html_escapes_and_embeds_the_result(straight: tuple[dict, dict]) -> None:
    _, result = straight
    tricky = {**result, "diagnosis": {"note": "</script><script>alert(1)</script>"}}
    page = render_view_html("<job & id>", tricky)
    assert "&lt;job &amp; id&gt;" in page and "<job & id>" not in page
    assert "</script><script>alert" not in page
    assert '<img id="plan-img" src="plan.svg"' in page
    assert "http://" not in page.replace("http://www.w3.org", "")  # no CDN, self-contained


def _check_dom(dom: str, result: dict, step: int) -> None:
    rows = re.findall(r'<tr data-step="(\d+)"[^>]*>', dom)
    assert rows == [str(k) for k in range(len(result["steps"]))]  # JS built the table
    current = re.findall(r'<tr data-step="(\d+)" class="current"', dom)
    assert current == [str(step)]
    assert re.search(rf'<input[^>]*id="step-slider"[^>]*value="{step}"', dom)
    assert re.search(rf'<input[^>]*id="step-slider"[^>]*max="{len(result["steps"]) - 1}"', dom)
    moved = result["steps"][step]["moved_limb"]
    assert re.search(rf"Step {step} of \d+: limb {moved} moved", dom)
    assert f'<g id="posture-{step}" class="current">' in dom


def test_view_page_runs_in_headless_chromium(straight: tuple[dict, dict], tmp_path: Path) -> None:
    request, result = straight
    page = tmp_path / "view.html"
    page.write_text(render_view_html("job-1", result, svg=render_plan_svg(request, result)))
    step = 3
    dom = chromium_dom(f"{page.as_uri()}?step={step}", tmp_path)
    _check_dom(dom, result, step)


@pytest.fixture
def served(tmp_path: Path) -> Iterator[tuple[Path, str]]:
    site = tmp_path / "site"
    site.mkdir()
    handler = functools.partial(_QuietHandler, directory=str(site))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield site, f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()
        thread.join(timeout=10)


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - the stdlib's name
        pass


def test_served_view_inlines_plan_svg(
    straight: tuple[dict, dict], tmp_path: Path, served: tuple[Path, str]
) -> None:
    """As the service serves it: the page beside the picture, which it fetches as plan.svg."""
    request, result = straight
    site, base = served
    (site / "view.html").write_text(render_view_html("job-2", result))
    (site / "plan.svg").write_text(render_plan_svg(request, result))
    step = len(result["steps"]) - 1
    dom = chromium_dom(f"{base}/view.html#step={step}", tmp_path)
    assert 'data-inlined="true"' in dom
    _check_dom(dom, result, step)
