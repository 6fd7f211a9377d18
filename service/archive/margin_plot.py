"""A design margin as an SVG plot (matplotlib, Agg/SVG backends; no pyplot global state).

Exchanges of every found gait and the proven lower bounds against the varied parameter, over
the report's ranges shaded: traversable green, proven impassable red, undecided grey (hatched).
Impassable probes are marked on the axis: a cross for a proof of no path, a hollow square for a
refused probe (its start or target posture infeasible at that value: nothing was planned),
each with its legend entry; thresholds are dashed vertical lines. Elements carry ids:
``range-<k>`` (shading), ``exchanges``, ``lower-bound``, ``impassable`` (proven), ``refused``,
``threshold-<k>``.
"""

from __future__ import annotations

import io
from typing import Any

import matplotlib as mpl
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .svg import _LOCK

_RC: Any = {"svg.fonttype": "none", "svg.hashsalt": "pcg-margin", "font.size": 9.0}
_SHADE = {
    "traversable": {"facecolor": "#2ca02c", "alpha": 0.15, "hatch": None},
    "impassable": {"facecolor": "#d62728", "alpha": 0.15, "hatch": None},
    "undecided": {"facecolor": "#999999", "alpha": 0.18, "hatch": "//"},
}


def render_margin_svg(report: dict[str, Any]) -> str:
    """SVG text of a margin report (schemas.margin.MarginReport as JSON)."""
    probes = report["probes"]
    name = str(report["vary"]).replace("_", " ")
    low, high = report["range"]
    with _LOCK, mpl.rc_context(_RC):
        fig = Figure(figsize=(7.5, 4.0), layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        width = high - low
        for k, r in enumerate(report["ranges"]):
            shade = _SHADE[r["status"]]
            # A single-probe range still gets a visible sliver around its value.
            a, b = r["low"], r["high"]
            if b - a < 0.01 * width:
                a, b = a - 0.005 * width, b + 0.005 * width
            ax.axvspan(
                a,
                b,
                facecolor=shade["facecolor"],
                alpha=shade["alpha"],
                hatch=shade["hatch"],
                edgecolor="#888888" if shade["hatch"] else "none",
                lw=0,
                gid=f"range-{k}",
                label=r["status"] if r["status"] not in _labelled(report["ranges"][:k]) else None,
            )
        found = [p for p in probes if p["status"] == "found"]
        bounded = [p for p in probes if p["lower_bound"] is not None]
        if found:
            ax.plot(
                [p["value"] for p in found],
                [p["exchanges"] for p in found],
                "o-",
                color="#1f77b4",
                ms=4,
                lw=1.2,
                label="exchanges (gait found)",
                gid="exchanges",
            )
        if bounded:
            ax.plot(
                [p["value"] for p in bounded],
                [p["lower_bound"] for p in bounded],
                "v--",
                color="#ff7f0e",
                ms=4,
                lw=1.0,
                label="proven lower bound",
                gid="lower-bound",
            )
        impassable = [p for p in probes if p["status"] == "no_path"]
        proven = [p for p in impassable if not p.get("refused")]
        refused = [p for p in impassable if p.get("refused")]
        if proven:
            ax.plot(
                [p["value"] for p in proven],
                [0] * len(proven),
                "x",
                color="#d62728",
                ms=6,
                clip_on=False,
                label="proof of no path",
                gid="impassable",
            )
        if refused:
            ax.plot(
                [p["value"] for p in refused],
                [0] * len(refused),
                "s",
                mfc="none",
                mec="#8c564b",
                ms=6,
                clip_on=False,
                label="refused (start or target infeasible)",
                gid="refused",
            )
        for k, (a, b) in enumerate(report["thresholds"]):
            ax.axvline(0.5 * (a + b), color="#444444", ls=":", lw=0.9, gid=f"threshold-{k}")
        ax.set_xlim(low - 0.02 * width, high + 0.02 * width)
        heights = [p["exchanges"] for p in found] + [p["lower_bound"] for p in bounded]
        ax.set_ylim(0, 1.12 * max(heights, default=1) + 1)
        ax.set_xlabel(name)
        ax.set_ylabel("foothold exchanges")
        ax.set_title(str(report["message"]), fontsize=9)
        ax.grid(True, color="#eeeeee", linewidth=0.6)
        ax.set_axisbelow(True)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False, fontsize=8)
        buf = io.StringIO()
        fig.savefig(buf, format="svg", metadata={"Date": None})
    return buf.getvalue()


def _labelled(ranges: list[dict[str, Any]]) -> set[str]:
    return {str(r["status"]) for r in ranges}
