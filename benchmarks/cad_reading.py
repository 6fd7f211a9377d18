"""How long reading a DXF design takes (service.cad), drawn the ways CAD users draw it.

    .venv/bin/python benchmarks/cad_reading.py [--repeat 3]

Each drawing is written with ezdxf (tests/cad_drawings.py) and read with
service.cad.read_drawing (walls joined, ordered, curves flattened, postures checked) in this
process; the best of ``--repeat`` runs is printed, after one warm-up read (ezdxf's import).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import cad_drawings as cad  # noqa: E402

from service.cad import read_drawing  # noqa: E402


def example(name: str) -> dict:
    return json.loads((ROOT / "pcg" / "examples" / f"{name}.json").read_text())


def arcs_tunnel(bends: int) -> Callable[[Path], Path]:
    """A corridor 80 wide whose sides are ``bends`` ARCs each (every one 2 deep, into the
    rock), with its postures as points at the two ends."""

    def draw(path: Path) -> Path:
        doc = cad.new_drawing()
        for k in range(bends):
            low, high = 100.0 * k, 100.0 * (k + 1)
            for start, end in (((40, low), (40, high)), ((-40, high), (-40, low))):
                centre, radius, a0, a1 = cad.arc_of(start, end, 2.0)
                doc.modelspace().add_arc(centre, radius, a0, a1, dxfattribs={"layer": "WALLS"})
        doc.saveas(path)
        top = 100.0 * bends
        fields = {
            "friction": 0.5,
            "robot_radius": 60.0,
            "start_points": [[40, 10], [-40, 20], [40, 30]],
            "target_points": [[40, top - 30], [-40, top - 20], [40, top - 10]],
        }
        path.with_suffix(".json").write_text(json.dumps(fields))
        return path

    return draw


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    winding = example("winding60")
    cases: dict[str, Callable[[Path], Path]] = {
        "paper, 6 LINEs shuffled": lambda p: cad.draw_lines(example("paper"), p),
        "winding60, 60 LINEs shuffled": lambda p: cad.draw_lines(winding, p),
        "winding60, 2 LWPOLYLINEs": lambda p: cad.draw_polylines(winding, p),
        "winding60, a side in a block": lambda p: cad.draw_block(winding, p),
        "corridor, 2 x 20 ARCs": arcs_tunnel(20),
    }
    with tempfile.TemporaryDirectory() as folder:
        print(f"{'drawing':34} {'walls':>6} {'curves':>6} {'best s':>8}")
        for k, (name, draw) in enumerate(cases.items()):
            path = draw(Path(folder) / f"case{k}.dxf")
            if not path.with_suffix(".json").exists():
                request = winding if "winding60" in name else example("paper")
                cad.write_sidecar(path, request)
            read_drawing(path)  # warm-up: imports
            best = math.inf
            for _ in range(args.repeat):
                started = time.perf_counter()
                reading = read_drawing(path)
                best = min(best, time.perf_counter() - started)
            curves = reading.pieces.curves
            print(f"{name:34} {len(reading.walls):>6} {curves:>6} {best:>8.3f}")


if __name__ == "__main__":
    main()
