"""The plan as an SVG picture (matplotlib, Agg/SVG backends; no pyplot global state).

The tunnel with its walls numbered W1..Wn, the footholds numbered in the order they are placed
(as in the paper's Figure 7: the start footholds are 1, 2, 3 for limbs 1, 2, 3, then each new
placement gets the next number), the moved limb of each step as an arrow from its old foothold to
its new one, and the moved limb's tolerance segment along the wall.

Elements carry ids for the HTML view: ``foothold-<n>`` (label; ``foothold-<n>-dot`` the
marker), ``wall-<i>``, ``move-<k>``, ``segment-<k>`` and
``posture-<k>`` (the posture of step k: legs and reach disc, drawn fully transparent so the static
picture stays clean; the view makes the selected one visible).
"""

from __future__ import annotations

import io
import threading
from collections.abc import Sequence
from typing import Any

import matplotlib as mpl
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import FancyArrowPatch, Polygon

from pcg.constraints import enclosing_centre
from pcg.tunnel import Tunnel, build_tunnel

from .schemas import LIMB_COLORS

_RC: Any = {"svg.fonttype": "none", "svg.hashsalt": "pcg-plan", "font.size": 9.0}
# rcParams are process-global: render one picture at a time.
_LOCK = threading.Lock()
_WALL_COLOR = "#222222"


def render_plan_svg(
    request: dict[str, Any], result: dict[str, Any], title: str | None = None
) -> str:
    """SVG text of the plan ``result`` for the tunnel of ``request`` (both contract JSON).

    With status ``"no_path"`` the picture shows the tunnel and the start and target postures,
    and with a proof its reach: walls touched green, the others red, and the walls where the
    region stops (``frontier_walls``) outlined and labelled "blocked". ``title`` replaces the
    default title (``pcg margin --plan-svg`` names the probe's value).
    """
    walls = np.array([[w["start"], w["end"]] for w in request["tunnel"]["walls"]], dtype=float)
    tunnel = build_tunnel(walls)
    radius = float(request.get("robot_radius", 0.0)) or 0.1 * float(np.max(tunnel.length))
    steps = list(result.get("steps") or [])
    with _LOCK, mpl.rc_context(_RC):
        fig = Figure(figsize=_figsize(tunnel, radius), layout="constrained")
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        _draw_tunnel(ax, tunnel, radius)
        if steps:
            _draw_gait(ax, tunnel, steps, radius)
            heading = f"PCG plan: {len(steps) - 1} foothold exchanges{_bound_text(result)}"
        else:
            proof = result.get("proof")
            if proof:
                _draw_blocked(ax, tunnel, proof.get("reached_walls") or [])
            _draw_terminals(ax, tunnel, request, radius)
            heading = f"PCG plan: {_no_gait_text(result)}"
        ax.set_title(heading if title is None else title)
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, color="#eeeeee", linewidth=0.6)
        ax.set_axisbelow(True)
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        handles = [
            Line2D([], [], color=LIMB_COLORS[i], marker="o", lw=1.5, label=f"limb {i + 1}")
            for i in range(3)
        ]
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
        buf = io.StringIO()
        fig.savefig(buf, format="svg", metadata={"Date": None})
    return buf.getvalue()


def _bound_text(result: dict[str, Any]) -> str:
    certificate = result.get("certificate")
    if not certificate:
        return ""
    if certificate.get("optimal"):
        return " (proven optimal)"
    return f" (proven lower bound {certificate.get('lower_bound')})"


def _no_gait_text(result: dict[str, Any]) -> str:
    if result.get("status") == "no_path":
        proof = result.get("proof") or {}
        return f"no path (proven at cells of {float(proof.get('resolution', 0)):.3g})"
    undecided = result.get("undecided") or {}
    return f"undecided ({str(undecided.get('reason', '')).replace('_', ' ')})"


def _draw_blocked(ax: Axes, tunnel: Tunnel, reached_walls: list[int]) -> None:
    """The proof's reach: walls it touches in green, the walls past the block in red, and the
    frontier (where the region stops) outlined with a "blocked" label (gid ``blocked-<i>``)."""
    for i in range(tunnel.n_walls):
        color = "#2ca02c" if i + 1 in reached_walls else "#d62728"
        a, b = tunnel.start[i], tunnel.end[i]
        ax.plot([a[0], b[0]], [a[1], b[1]], color=color, lw=5, alpha=0.35, zorder=1)
    scale = float(np.max(tunnel.length))
    for wall in frontier_walls(tunnel, reached_walls):
        a, b, n = tunnel.start[wall - 1], tunnel.end[wall - 1], tunnel.normal[wall - 1]
        ax.plot(
            [a[0], b[0]],
            [a[1], b[1]],
            color="#d62728",
            lw=9,
            alpha=0.6,
            solid_capstyle="butt",
            gid=f"blocked-{wall}",
            zorder=1.5,
        )
        mid = 0.5 * (a + b) + 0.08 * scale * n
        ax.text(mid[0], mid[1], "blocked", color="#d62728", fontsize=8, ha="center", zorder=6)


def frontier_walls(tunnel: Tunnel, reached_walls: list[int]) -> list[int]:
    """Walls (1-based) the proof's region does not touch that share an end point with a wall
    it does: where the reachable region stops."""
    reached = {w - 1 for w in reached_walls}
    ends = np.stack([tunnel.start, tunnel.end], axis=1)  # (n, 2 ends, 2)
    tol = 1e-6 * float(np.max(tunnel.length))
    out = []
    for i in range(tunnel.n_walls):
        if i in reached:
            continue
        gaps = np.linalg.norm(ends[i][:, None, None, :] - ends[sorted(reached)][None], axis=-1)
        if reached and float(gaps.min()) <= tol:
            out.append(i + 1)
    return out


def _figsize(tunnel: Tunnel, radius: float) -> tuple[float, float]:
    pts = np.concatenate([tunnel.start, tunnel.end])
    span = np.maximum(pts.max(axis=0) - pts.min(axis=0), radius)
    w, h = span / float(max(span)) * 7.0
    return float(max(w, 3.0) + 1.8), float(max(h, 3.0) + 0.8)


def _draw_tunnel(ax: Axes, tunnel: Tunnel, radius: float) -> None:
    """Walls as thick lines with a hatched strip on the solid side and a W<i> label."""
    width = 0.08 * radius
    for i in range(tunnel.n_walls):
        a, b, n = tunnel.start[i], tunnel.end[i], tunnel.normal[i]
        strip = np.array([a, b, b - width * n, a - width * n])
        ax.add_patch(
            Polygon(
                strip, closed=True, facecolor="#dddddd", edgecolor="none", hatch="////", zorder=1
            )
        )
        ax.plot(
            [a[0], b[0]], [a[1], b[1]], color=_WALL_COLOR, lw=2.2, solid_capstyle="round", zorder=2
        )
        mid = 0.5 * (a + b) - 2.6 * width * n
        ax.text(
            mid[0],
            mid[1],
            f"W{i + 1}",
            ha="center",
            va="center",
            fontsize=9,
            fontweight="bold",
            color=_WALL_COLOR,
            gid=f"wall-{i + 1}",
            zorder=6,
            bbox={"boxstyle": "square,pad=0.2", "fc": "white", "ec": _WALL_COLOR, "lw": 0.8},
        )


def _foothold_labels(steps: Sequence[dict[str, Any]]) -> list[tuple[int, int, int, np.ndarray]]:
    """(number, step, 0-based limb, point) per placement: 1-3 at the start, then one a step."""
    first = np.asarray(steps[0]["points"], dtype=float)
    labels = [(limb + 1, 0, limb, first[limb]) for limb in range(3)]
    for k, step in enumerate(steps[1:], start=1):
        limb = step["moved_limb"]
        if limb is not None:
            labels.append(
                (len(labels) + 1, k, limb - 1, np.asarray(step["points"][limb - 1], dtype=float))
            )
    return labels


def _draw_gait(ax: Axes, tunnel: Tunnel, steps: Sequence[dict[str, Any]], radius: float) -> None:
    _draw_postures(ax, steps, radius)
    for k, step in enumerate(steps[1:], start=1):
        limb = step["moved_limb"]
        if limb is None:
            continue
        color = LIMB_COLORS[limb - 1]
        lo, hi = step["segments"][limb - 1]
        wall = step["walls"][limb - 1] - 1
        if hi > lo:
            ends = tunnel.point(np.array([lo, hi], dtype=float), np.array([wall, wall]))
            ax.plot(
                ends[:, 0],
                ends[:, 1],
                color=color,
                alpha=0.35,
                lw=7,
                solid_capstyle="butt",
                gid=f"segment-{k}",
                zorder=3,
            )
        old = np.asarray(steps[k - 1]["points"][limb - 1], dtype=float)
        new = np.asarray(step["points"][limb - 1], dtype=float)
        if np.linalg.norm(new - old) > 1e-9 * radius:
            d = new - old
            right = np.array([d[1], -d[0]])
            # arc3 bends towards the right of the move for rad > 0: bend into the free space.
            rad = 0.35 if float(right @ tunnel.normal[wall]) >= 0 else -0.35
            ax.add_patch(
                FancyArrowPatch(
                    tuple(old),
                    tuple(new),
                    arrowstyle="-|>",
                    mutation_scale=9,
                    connectionstyle=f"arc3,rad={rad}",
                    color=color,
                    lw=1.1,
                    alpha=0.85,
                    shrinkA=4,
                    shrinkB=4,
                    gid=f"move-{k}",
                    zorder=4,
                )
            )
    _draw_labels(ax, tunnel, steps, radius)


def _draw_labels(ax: Axes, tunnel: Tunnel, steps: Sequence[dict[str, Any]], radius: float) -> None:
    placed: list[np.ndarray] = []
    step_ = 0.11 * radius
    for number, k, limb, point in _foothold_labels(steps):
        wall = steps[k]["walls"][limb] - 1
        color = LIMB_COLORS[limb]
        ax.plot([point[0]], [point[1]], "o", ms=4.5, color=color, mec="white", mew=0.6, zorder=5)
        # Stack labels that would overlap along the wall's inward normal.
        pos = point + step_ * tunnel.normal[wall]
        while any(np.linalg.norm(pos - q) < 0.9 * step_ for q in placed):
            pos = pos + step_ * tunnel.normal[wall]
        placed.append(pos)
        ax.text(
            pos[0],
            pos[1],
            str(number),
            ha="center",
            va="center",
            fontsize=7.5,
            color=color,
            gid=f"foothold-{number}",
            zorder=7,
            bbox={"boxstyle": "circle,pad=0.18", "fc": "white", "ec": color, "lw": 0.8},
        )


def _draw_postures(ax: Axes, steps: Sequence[dict[str, Any]], radius: float) -> None:
    """Per step: legs from the reach disc's centre and the disc itself, transparent."""
    ang = np.linspace(0.0, 2.0 * np.pi, 49)
    for k, step in enumerate(steps):
        pts = np.asarray(step["points"], dtype=float)
        centre = enclosing_centre(pts)
        xs, ys = [], []
        for p in pts:
            xs += [centre[0], p[0], np.nan]
            ys += [centre[1], p[1], np.nan]
        xs += list(centre[0] + radius * np.cos(ang))
        ys += list(centre[1] + radius * np.sin(ang))
        ax.plot(xs, ys, color="#3b4cc0", lw=1.2, alpha=0.0, gid=f"posture-{k}", zorder=2.5)


def _draw_terminals(ax: Axes, tunnel: Tunnel, request: dict[str, Any], radius: float) -> None:
    for name, key, marker in (("S", "start", "o"), ("T", "target", "s")):
        s = np.asarray(request.get(key, []), dtype=float)
        if s.shape != (3,):
            continue
        pts = tunnel.point(s)
        walls = tunnel.wall_of(s)
        for limb in range(3):
            p = pts[limb]
            ax.plot([p[0]], [p[1]], marker, ms=5, color=LIMB_COLORS[limb], zorder=5)
            q = p + 0.12 * radius * tunnel.normal[walls[limb]]
            ax.text(
                q[0],
                q[1],
                f"{name}{limb + 1}",
                ha="center",
                va="center",
                fontsize=7.5,
                color=LIMB_COLORS[limb],
                gid=f"{key}-{limb + 1}",
                zorder=7,
            )
