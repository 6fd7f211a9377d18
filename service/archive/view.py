"""The job view: one self-contained HTML page with the plan picture, a step slider and the step
table (built by plain JavaScript from the embedded result; no CDN, no external files besides the
picture itself)."""

from __future__ import annotations

import html
import json
import re
from functools import cache
from importlib import resources
from typing import Any

_TEMPLATE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>PCG plan {title}</title>
<style>
{css}
</style>
</head>
<body>
<header>
<h1>PCG plan <code>{title}</code></h1>
<p id="summary"></p>
</header>
<main>
<figure id="picture">{picture}</figure>
<section id="steps">
<div id="controls">
<button type="button" id="prev" aria-label="previous step">&#9664;</button>
<input type="range" id="step-slider" min="0" max="0" value="0" step="1" aria-label="step">
<button type="button" id="next" aria-label="next step">&#9654;</button>
<button type="button" id="play">Play</button>
<output id="step-label" for="step-slider"></output>
</div>
<div id="table-wrap">
<table id="step-table">
<thead><tr><th>step</th><th>moved</th><th class="limb1">limb 1 s (wall)</th>
<th class="limb2">limb 2 s (wall)</th><th class="limb3">limb 3 s (wall)</th>
<th title="width of the moved limb's segment">tolerance</th></tr></thead>
<tbody></tbody>
</table>
</div>
</section>
</main>
<script type="application/json" id="pcg-result">{result}</script>
<script>
{js}
</script>
</body>
</html>
"""


@cache
def _static(name: str) -> str:
    return resources.files("service.archive").joinpath("static", name).read_text(encoding="utf-8")


def _json_for_script(value: object) -> str:
    # Inside <script> only "</" could end the element early; escape <, > and & wholesale.
    text = json.dumps(value, allow_nan=False, separators=(",", ":"))
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def _inline_svg(svg: str) -> str:
    """The <svg> element of an SVG document (drops the XML declaration and DOCTYPE)."""
    match = re.search(r"<svg\b", svg)
    return svg[match.start() :] if match else ""


def render_view_html(job_id: str, result: dict[str, Any], svg: str | None = None) -> str:
    """HTML page of one job's plan.

    Parameters
    ----------
    job_id : shown in the title (escaped).
    result : the plan result JSON (contract); its steps fill the table and drive the slider.
    svg : the plan picture to inline; by default the page shows ``<img src="plan.svg">`` (the
        sibling URL ``/v1/jobs/{id}/plan.svg``) and its script inlines that picture when it can
        fetch it, so the selected step is highlighted in it.

    The selected step can be given as ``?step=k`` or ``#step=k`` in the page URL.
    """
    picture = (
        _inline_svg(svg)
        if svg is not None
        else '<img id="plan-img" src="plan.svg" alt="plan picture: tunnel, footholds, moves">'
    )
    return _TEMPLATE.format(
        title=html.escape(job_id),
        css=_static("view.css"),
        picture=picture,
        result=_json_for_script(result),
        js=_static("view.js"),
    )
