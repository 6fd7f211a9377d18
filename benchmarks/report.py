"""Output: plain-text tables (printed and kept for results.json) and results.json itself."""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results.json"


def fmt(v, digits=3) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if v != v:
            return "-"
        return f"{v:.{digits}f}"
    if isinstance(v, int):
        return f"{v:,}"
    return str(v)


def table(title: str, header: list[str], rows: list[list], notes: Sequence[str] = ()) -> str:
    cells = [[fmt(c) for c in r] for r in rows]
    widths = [
        max([len(h), *(len(r[i]) for r in cells if i < len(r))]) for i, h in enumerate(header)
    ]
    lines = [title, "=" * len(title)]
    lines.append("  ".join(h.rjust(w) for h, w in zip(header, widths, strict=True)))
    lines.append("  ".join("-" * w for w in widths))
    for r in cells:
        if len(r) < len(header):  # an error row: the message spans the rest
            lines.append("  ".join(c.rjust(w) for c, w in zip(r, widths, strict=False)))
        else:
            lines.append("  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)))
    lines.extend(notes)
    return "\n".join(lines) + "\n"


def error_row(*labels, res: dict) -> list:
    """A row of ``labels`` followed by the failed case's error (it spans the other columns)."""
    return [*labels, "ERROR " + res["error"]]


def result_table(
    title: str,
    header: list[str],
    res: dict,
    rows_and_notes: Callable[[dict], tuple[list[list], list[str]]],
) -> str:
    """The table of one case: ``rows_and_notes(res)`` when it ran, else its error row."""
    rows, notes = rows_and_notes(res) if res["ok"] else ([error_row(res=res)], [])
    return table(title, header, rows, notes)


def naive_results(data: dict) -> dict:
    """Where section 4 keeps its cases in results.json: ``data["naive"]``."""
    return data.setdefault("naive", {})


def emit(text: str, out: list[str]) -> None:
    out.append(text)
    print(text, flush=True)


def loads_text(load) -> str:
    """A load average triple as printed: ``1.10, 1.36, 1.24``."""
    return ", ".join(f"{v:.2f}" for v in load)


def ratio(a, b):
    if a is None or b is None or b <= 0:
        return None
    return a / b


def write_results(data: dict, path: Path = RESULTS) -> None:
    path.write_text(json.dumps(data, indent=1, default=str) + "\n", encoding="utf-8")
