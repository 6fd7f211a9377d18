"""The paper tunnel drawn as CAD users draw it (tests/cad_drawings.py writes the drawings with
ezdxf): LINEs in any order and direction, one polyline per side, a side inside a block, in mm
with a sidecar in cm, a shallow arc. Each reads as the same tunnel, and the straight-walled
ones plan the same exchanges as the JSON request (certify off, one process, to keep it quick).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import cad_drawings as cad  # noqa: E402
from plan_checker import assert_valid_plan  # noqa: E402
from tunnels import EXAMPLES_DIR, example  # noqa: E402

from service.cli import main  # noqa: E402

PAPER = example("paper")
FAST = ("--certify", "off", "--workers", "1")


def run(capsys, *argv: object) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def invalid(capsys, *argv: object) -> str:
    """The one stderr line of a command that must exit 2."""
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == "" and err.count("\n") == 1, (code, err)
    return err.strip()


def coordinates(request: dict) -> list[float]:
    return [c for w in request["tunnel"]["walls"] for p in (w["start"], w["end"]) for c in p]


def assert_same_request(read: dict, expected: dict, tolerance: float = 1e-9) -> None:
    """The same walls in the same order and the same postures, within ``tolerance``."""
    got, want = coordinates(read), coordinates(expected)
    assert len(got) == len(want)
    assert max(abs(a - b) for a, b in zip(got, want, strict=True)) <= tolerance
    for name in ("start", "target"):
        assert read[name] == pytest.approx(expected[name], abs=tolerance)
    assert read["robot_radius"] == pytest.approx(expected["robot_radius"], rel=1e-12)


@pytest.fixture(scope="module")
def json_plan(tmp_path_factory) -> dict:
    request = tmp_path_factory.mktemp("json") / "paper.json"
    request.write_text(json.dumps(PAPER))
    code = main(["plan", str(request), "-o", str(request.with_suffix(".plan")), *FAST])
    assert code == 0
    return json.loads(request.with_suffix(".plan").read_text())


STRAIGHT_DRAWINGS = {
    "lines": (cad.draw_lines, {}),
    "polylines": (cad.draw_polylines, {"points": True}),
    "block": (cad.draw_block, {}),
    "mm": (cad.draw_scaled, {"units": "cm"}),
}


@pytest.mark.parametrize("name", STRAIGHT_DRAWINGS)
def test_a_drawing_reads_and_plans_as_the_json_request(tmp_path, capsys, json_plan, name):
    draw, sidecar = STRAIGHT_DRAWINGS[name]
    dxf = draw(PAPER, tmp_path / f"{name}.dxf")
    cad.write_sidecar(dxf, PAPER, **sidecar)
    code, out, err = run(capsys, "convert", dxf)
    assert code == 0, err
    assert_same_request(json.loads(out), PAPER)
    assert "pcg convert: layer WALLS: 6 walls in 2 side(s)\n" in err
    code, text, _ = run(capsys, "plan", dxf, *FAST)
    assert code == 0
    plan = json.loads(text)
    assert plan["exchanges"] == json_plan["exchanges"]
    assert [s["walls"] for s in plan["steps"]] == [s["walls"] for s in json_plan["steps"]]
    assert_valid_plan(json.loads(out), plan)


def test_the_sides_reversed_renumbered_or_shuffled_read_the_same(tmp_path, capsys):
    reads = []
    for seed in range(4):
        dxf = cad.draw_lines(PAPER, tmp_path / f"lines{seed}.dxf", seed=seed)
        cad.write_sidecar(dxf, PAPER)
        code, out, _ = run(capsys, "convert", dxf, "-q")
        assert code == 0
        reads.append(json.loads(out))
    assert all(r == PAPER for r in reads)  # exactly: the same floats whatever the order


@pytest.mark.parametrize(
    "name", sorted({p.stem for p in EXAMPLES_DIR.glob("*.json")} - {"straight"})
)
def test_a_packaged_example_drawn_shuffled_reads_as_itself(tmp_path, capsys, name):
    # Each example's wall 1 leaves its lowest mouth on the right: the order read from geometry.
    request = example(name)
    dxf = cad.draw_lines(request, tmp_path / f"{name}.dxf")
    cad.write_sidecar(dxf, request)
    code, out, _ = run(capsys, "convert", dxf, "-q")
    assert code == 0 and json.loads(out) == request


def test_the_straight_example_reads_with_its_right_side_first(tmp_path, capsys):
    # Its JSON numbers the left side first (walking down); the drawing is numbered from the
    # lowest mouth, the right side walking up, so the same footholds have other s values.
    request = example("straight")
    dxf = cad.draw_lines(request, tmp_path / "straight.dxf")
    cad.write_sidecar(dxf, request, points=True)
    code, out, err = run(capsys, "convert", dxf)
    assert code == 0, err
    read = json.loads(out)
    assert read["tunnel"]["walls"] == [
        {"start": [40, 0], "end": [40, 300]},
        {"start": [-40, 300], "end": [-40, 0]},
    ]
    assert read["start"] == [580, 10, 30] and read["target"] == [330, 260, 280]


def sagitta(radius: float, a: list[float], b: list[float]) -> float:
    half = math.dist(a, b) / 2
    return radius - math.sqrt(radius * radius - half * half)


@pytest.mark.parametrize("chord", [None, 0.1])
def test_a_shallow_arc_is_flattened_within_the_chord_error(tmp_path, capsys, chord):
    dxf = cad.draw_with_arc(PAPER, tmp_path / "arc.dxf", wall=1, sagitta=2.0)
    cad.write_sidecar(dxf, PAPER, points=True)
    options = [] if chord is None else ["--chord", chord]
    bound = 0.01 * PAPER["robot_radius"] if chord is None else chord
    code, out, err = run(capsys, "convert", dxf, *options)
    assert code == 0, err
    read = json.loads(out)
    walls, straight = read["tunnel"]["walls"], PAPER["tunnel"]["walls"]
    arc = walls[1 : len(walls) - 4]
    # The straight walls as drawn; the arc's ends meet theirs (within the DXF's rounding).
    kept = {"tunnel": {"walls": walls[:1] + walls[-4:]}}
    assert coordinates(kept) == pytest.approx(
        coordinates({"tunnel": {"walls": straight[:1] + straight[2:]}}), abs=1e-9
    )
    assert arc[0]["start"] == walls[0]["end"] and arc[-1]["end"] == walls[-4]["start"]
    assert arc[0]["start"] == pytest.approx(straight[1]["start"], abs=1e-9)
    assert arc[-1]["end"] == pytest.approx(straight[1]["end"], abs=1e-9)
    centre, radius, _, _ = cad.arc_of(straight[1]["start"], straight[1]["end"], 2.0)
    errors = [sagitta(radius, w["start"], w["end"]) for w in arc]
    assert len(arc) >= 2 and max(errors) <= bound
    for wall in arc:  # the chords' ends are on the arc, in order
        for end in (wall["start"], wall["end"]):
            assert math.dist(end, centre) == pytest.approx(radius, rel=1e-12)
    stated = f"curves: 1 flattened with a chord error of at most {bound:.4g} cm (--chord; largest "
    line = next(x for x in err.splitlines() if stated in x)
    measured = float(line.split("largest measured ")[1].split(" ")[0])
    assert 0.9 * max(errors) <= measured <= bound
    # The footholds, given as drawing points, land where the JSON request puts them.
    assert read["start"][1:] == pytest.approx(PAPER["start"][1:], abs=1e-9)
    archive = tmp_path / "arc.mcap"
    mcap = ["--mcap", archive] if chord is None else []  # once: writing it takes a while
    code, text, _ = run(capsys, "plan", dxf, *options, *FAST, *mcap)
    assert code == 0
    assert_valid_plan(read, json.loads(text))
    if mcap:  # the archive records how the drawing was read: convert's lines
        from mcap.reader import make_reader

        with archive.open("rb") as stream:
            (record,) = [m for m in make_reader(stream).iter_metadata() if m.name == "pcg"]
        lines = record.metadata["cad_reading"].splitlines()
        assert lines == [x.removeprefix("pcg convert: ") for x in err.splitlines()]


def test_a_sidecar_in_cm_with_a_drawing_in_mm(tmp_path, capsys):
    dxf = cad.draw_scaled(PAPER, tmp_path / "mm.dxf")  # $INSUNITS 4, coordinates x 10
    cad.write_sidecar(dxf, PAPER, units="cm")
    code, out, err = run(capsys, "convert", dxf)
    assert code == 0
    assert_same_request(json.loads(out), PAPER)
    assert (
        "pcg convert: units: the drawing is in mm ($INSUNITS 4), the request in cm (the "
        "sidecar's units): the drawing's coordinates x 0.1\n" in err
    )
    # --units mm: the request in mm, the sidecar's cm lengths converted too.
    code, out, err = run(capsys, "convert", dxf, "--units", "mm")
    assert code == 0
    in_mm = json.loads(out)
    assert coordinates(in_mm) == pytest.approx([10 * c for c in coordinates(PAPER)], abs=1e-9)
    assert in_mm["robot_radius"] == pytest.approx(600) and in_mm["start"][0] == pytest.approx(
        6855.9
    )
    assert "the sidecar's cm lengths x 10" in err
    # Without units in the sidecar its 60 is taken in mm: the posture error says so.
    cad.write_sidecar(dxf, PAPER)
    err = invalid(capsys, "convert", dxf)
    assert err.startswith("invalid request: start")
    assert (
        "(units: the drawing's, mm ($INSUNITS 4): coordinates as drawn; the sidecar gives " in err
    )
    assert "start's footholds are on wall 1 = LWPOLYLINE handle " in err
    # A unitless drawing cannot be converted to the sidecar's cm: both are named.
    unitless = cad.draw_scaled(PAPER, tmp_path / "none.dxf", insunits=0)
    cad.write_sidecar(unitless, PAPER, units="cm")
    assert invalid(capsys, "convert", unitless) == (
        "units: the drawing has no unit ($INSUNITS 0, unitless), so it cannot be converted to "
        "cm (the sidecar's units): set $INSUNITS in the drawing or leave out the sidecar's units"
    )
    cad.write_sidecar(unitless, PAPER, units="furlong")
    assert invalid(capsys, "convert", unitless).startswith("units: unknown unit 'furlong' (")


def test_posture_points_snap_within_the_tolerance_or_are_refused(tmp_path, capsys):
    dxf = cad.draw_lines(PAPER, tmp_path / "lines.dxf")
    cad.write_sidecar(dxf, PAPER, points=True)
    (a, b, c) = cad.posture_points(PAPER, "start")
    # 2 cm off wall 1 into the free space (its inward normal): within 5% of the radius.
    wall = PAPER["tunnel"]["walls"][0]
    dx, dy = (wall["end"][0] - wall["start"][0]), (wall["end"][1] - wall["start"][1])
    n = (-dy / math.hypot(dx, dy), dx / math.hypot(dx, dy))
    near = [b[0] + 2 * n[0], b[1] + 2 * n[1]]
    code, out, err = run(capsys, "convert", dxf, "--start-points", *a, *near, *c)
    assert code == 0, err
    assert json.loads(out)["start"] == pytest.approx(PAPER["start"], abs=1e-9)
    assert "limb 2 (" in err and "-> wall 1, s = 1 (2 off)" in err
    far = [b[0] + 10 * n[0], b[1] + 10 * n[1]]
    err = invalid(capsys, "convert", dxf, "--start-points", *a, *far, *c)
    assert err.startswith(f"start_points[1]: the point ({far[0]:.6g}, {far[1]:.6g}) is 10 cm ")
    assert "from the nearest wall (wall 1 = LINE handle " in err
    assert err.endswith("more than the snap tolerance 3 cm (--snap, or the sidecar's snap)")
    code, _, _ = run(capsys, "convert", dxf, "-q", "--snap", 11, "--start-points", *a, *far, *c)
    assert code == 0
    cad.write_sidecar(dxf, PAPER, points=True, start=PAPER["start"])
    assert invalid(capsys, "convert", dxf) == (
        "start: the sidecar gives both start and start_points; keep one of them"
    )
    cad.write_sidecar(dxf, PAPER, points=True, target_points=[[0, 0]])
    assert invalid(capsys, "convert", dxf).startswith(
        "target_points: must be three drawing points [[x, y], [x, y], [x, y]] (limbs 1, 2, 3)"
    )


def distance_to_walls(point, walls: list[dict]) -> float:
    def to_wall(wall: dict) -> float:
        (ax, ay), (bx, by) = wall["start"], wall["end"]
        dx, dy = bx - ax, by - ay
        t = max(0.0, min(1.0, ((point[0] - ax) * dx + (point[1] - ay) * dy) / (dx * dx + dy * dy)))
        return math.hypot(point[0] - ax - t * dx, point[1] - ay - t * dy)

    return min(to_wall(w) for w in walls)


@pytest.mark.parametrize("chord", [0.5, 0.05])
def test_a_spline_a_bulge_and_an_ellipse_stay_within_the_chord_error(tmp_path, capsys, chord):
    # A straight-ish tunnel 80 wide: its right side a SPLINE through fit points, its left side
    # an LWPOLYLINE with an arc segment (bulge) followed by half an ELLIPSE, all bulging into
    # the rock. Every point of each curve (sampled 2000 times by ezdxf's own evaluation, not
    # by the reader's flattening) is within the chord error of the walls read.
    doc = cad.new_drawing()
    msp, walls = doc.modelspace(), {"layer": "WALLS"}
    spline = msp.add_spline_control_frame(
        [(40, 0), (46, 100), (44, 200), (40, 300)], dxfattribs=walls
    )
    bulge = math.tan(math.radians(20) / 4)  # a 20 degree arc, turning left into the rock
    msp.add_lwpolyline([(-40, 300, bulge), (-40, 150, 0)], "xyb", dxfattribs=walls)
    ellipse = msp.add_ellipse(
        (-40, 75),
        major_axis=(0, 75),
        ratio=0.1,
        start_param=0,
        end_param=math.pi,
        dxfattribs=walls,
    )
    dxf = tmp_path / "curves.dxf"
    doc.saveas(dxf)
    flags = ["--friction", "0.5", "--robot-radius", "60", "--chord", chord]
    flags += ["--start-points", 40, 10, -45, 20, 40, 30]  # near the curves: snapped
    flags += ["--target-points", 40, 260, -44, 270, 40, 280]
    code, out, err = run(capsys, "convert", dxf, *flags)
    assert code == 0, err
    read = json.loads(out)["tunnel"]["walls"]
    samples = list(spline.construction_tool().approximate(2000))
    samples += list(ellipse.vertices(ellipse.params(2000)))
    chord_length = 150.0
    radius = chord_length / 2 / math.sin(math.radians(10))
    # A positive bulge turns left (counter-clockwise): heading down, the centre is at +x.
    centre_x = -40 + math.sqrt(radius**2 - (chord_length / 2) ** 2)
    for k in range(2001):
        angle = math.radians(-10 + 20 * k / 2000)
        samples.append((centre_x - radius * math.cos(angle), 225 + radius * math.sin(angle)))
    assert max(distance_to_walls(p, read) for p in samples) <= chord * (1 + 1e-9)
    assert "curves: 3 flattened with a chord error of at most " in err
    # The walls run with the free space on their left: the right side up, the left side down.
    assert read[0]["start"] == [40, 0] and read[-1]["end"] == [-40, 0]


def test_a_closed_outline_opens_at_its_mouths(tmp_path, capsys):
    # The paper tunnel as one closed LWPOLYLINE, clockwise, its mouths drawn too.
    first, second = cad.sides_of(PAPER)
    doc = cad.new_drawing()
    outline = (first + second)[::-1]
    doc.modelspace().add_lwpolyline(outline, close=True, dxfattribs={"layer": "WALLS"})
    dxf = tmp_path / "outline.dxf"
    doc.saveas(dxf)
    bottom = [(a + b) / 2 for a, b in zip(second[-1], first[0], strict=True)]
    top = [(a + b) / 2 for a, b in zip(first[-1], second[0], strict=True)]
    cad.write_sidecar(dxf, PAPER, mouths=[top, bottom])
    code, out, err = run(capsys, "convert", dxf)
    assert code == 0, err
    assert json.loads(out) == PAPER
    assert "layer WALLS: 6 walls in 2 side(s)" in err
    # With --mouth (within the snap tolerance of the segment), or one mouth: a dead end.
    near = [bottom[0], bottom[1] + 1]
    code, out, _ = run(capsys, "convert", dxf, "-q", "--mouth", *top, "--mouth", *near)
    assert code == 0 and json.loads(out) == PAPER
    cad.write_sidecar(dxf, PAPER, points=True)
    code, out, err = run(capsys, "convert", dxf, "--mouth", *bottom)
    assert code == 0, err
    dead_end = json.loads(out)["tunnel"]["walls"]  # the top mouth is wall 4 now
    assert dead_end[:3] + dead_end[4:] == PAPER["tunnel"]["walls"]
    assert dead_end[3] == {"start": PAPER["tunnel"]["walls"][2]["end"], "end": list(second[0])}
    far = [bottom[0], bottom[1] - 10]
    err = invalid(capsys, "convert", dxf, "--mouth", *top, "--mouth", *far)
    assert err.startswith(f"mouths[1]: the point ({far[0]:.6g}, {far[1]:.6g}) is 10 cm from ")
    assert err.endswith(", more than the snap tolerance 3 cm")
    # Without mouths the outline is a closed room: every segment a wall, from the lowest
    # vertex (the least y, then the least x) counter-clockwise.
    code, out, err = run(capsys, "convert", dxf)
    assert code == 0, err
    room = json.loads(out)
    assert room["tunnel"]["walls"][0] == {"start": [-55.0, 0.0], "end": [55.0, 0.0]}
    assert room["tunnel"]["walls"][1:4] == PAPER["tunnel"]["walls"][:3]
    assert "layer WALLS: 8 walls in a closed outline" in err
    assert room["start"][1:] == pytest.approx([111.0, 131.0])  # 110 more: the bottom wall
    # Mouths of a drawing with two sides are refused.
    lines = cad.draw_lines(PAPER, tmp_path / "lines.dxf")
    cad.write_sidecar(lines, PAPER, mouths=[top])
    assert invalid(capsys, "convert", lines).startswith(
        "mouths: the walls on layer WALLS are not one closed outline"
    )
