"""CAD import: ``pcg convert``, ``pcg plan`` and ``pcg check`` on DXF drawings written here with
ezdxf (service.cad reads them): the paper example's round trip, flags, the sidecar's layer,
and every bad drawing's error (tests/test_cad_as_drawn.py has the drawings as users draw
them)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import ezdxf

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from tunnels import STRAIGHT, example  # noqa: E402

from service.cli import main  # noqa: E402

FIELDS = ("friction", "robot_radius", "start", "target", "cubes_per_cell")


def sides(walls: list[dict]) -> list[list[list[float]]]:
    """The request's walls as chains of points: a new chain where a wall does not start at the
    previous one's end (the two sides of a tunnel)."""
    chains: list[list[list[float]]] = []
    for k, wall in enumerate(walls):
        if k == 0 or wall["start"] != walls[k - 1]["end"]:
            chains.append([wall["start"]])
        chains[-1].append(wall["end"])
    return chains


def drawing(insunits: int = 5) -> tuple[ezdxf.document.Drawing, object]:
    doc = ezdxf.new()
    doc.header["$INSUNITS"] = insunits
    return doc, doc.modelspace()


def draw_polylines(path: Path, request: dict, layer: str = "WALLS", insunits: int = 5) -> Path:
    doc, msp = drawing(insunits)
    for chain in sides(request["tunnel"]["walls"]):
        msp.add_lwpolyline(chain, dxfattribs={"layer": layer})
    doc.saveas(path)
    return path


def draw_lines(path: Path, segments: list[tuple[tuple, tuple]], layer: str = "WALLS") -> Path:
    doc, msp = drawing()
    for a, b in segments:
        msp.add_line(a, b, dxfattribs={"layer": layer})
    doc.saveas(path)
    return path


def sidecar(path: Path, request: dict) -> Path:
    path.with_suffix(".json").write_text(json.dumps({k: request[k] for k in FIELDS}))
    return path


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def invalid(capsys, *argv: str) -> str:
    """The one stderr line of a command that must exit 2."""
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == "" and err.count("\n") == 1, (code, err)
    return err.strip()


def test_paper_round_trip(tmp_path, capsys):
    paper = example("paper")
    dxf = sidecar(draw_polylines(tmp_path / "paper.dxf", paper), paper)
    out = tmp_path / "converted.json"
    code, text, err = run(capsys, "convert", dxf, "-o", out)
    assert (code, text) == (0, "")
    assert json.loads(out.read_text()) == paper  # walls exactly, in the same order
    lines = err.splitlines()
    assert lines[:3] == [
        "pcg convert: layer WALLS: 6 walls in 2 side(s)",
        "pcg convert: units: the drawing's, cm ($INSUNITS 5): coordinates as drawn; the "
        "sidecar gives no units",
        "pcg convert: curves: none, the walls are straight as drawn",
    ]
    assert lines[3].startswith("pcg convert: wall 1 = LWPOLYLINE handle ")
    assert lines[3].endswith(" segment 1: (55, 0) -> (31.655, 116.725), s 0 to 119.037")
    assert len(lines) == 9 and lines[8].endswith(
        ": (-37.057, 89.713) -> (-55, 0), s 614.593 to 706.082"
    )
    assert run(capsys, "convert", dxf, "-o", out, "--quiet") == (0, "", "")


def test_lines_with_point_flags_and_check(tmp_path, capsys):
    # The straight tunnel drawn as LINEs, its right side in two pieces that join; the
    # postures as drawing points (STRAIGHT's footholds), snapped to the walls as read.
    dxf = draw_lines(
        tmp_path / "straight.dxf",
        [((-40, 300), (-40, 0)), ((40, 120), (40, 300)), ((40, 120), (40, 0))],
    )
    flags = ["--friction", "0.5", "--robot-radius", "60"]
    flags += ["--start-points", "-40", "20", "40", "10", "40", "30"]
    flags += ["--target-points", "-40", "270", "40", "260", "40", "280"]
    code, out, _ = run(capsys, "convert", dxf, *flags)
    assert code == 0
    request = json.loads(out)
    assert [(w["start"], w["end"]) for w in request["tunnel"]["walls"]] == [
        ([40, 0], [40, 120]),
        ([40, 120], [40, 300]),
        ([-40, 300], [-40, 0]),
    ]
    assert (request["start"], request["target"]) == ([580, 10, 30], [330, 260, 280])
    code, out, _ = run(capsys, "check", dxf, "--workers", "1", "--certify", "off", *flags)
    assert code == 0 and out.startswith(f"PASS {dxf}: traversable (")
    # s values given as flags are taken as they are (in the order read).
    code, out, _ = run(
        capsys,
        "convert",
        dxf,
        *flags[:4],
        "--start",
        "580",
        "10",
        "30",
        "--target",
        "330",
        "260",
        "280",
        "-q",
    )
    assert code == 0 and json.loads(out) == request


def test_layer_from_the_option_or_the_sidecar_and_old_polyline(tmp_path, capsys):
    doc, msp = drawing()
    for chain in sides(STRAIGHT["tunnel"]["walls"]):
        msp.add_polyline2d(chain, dxfattribs={"layer": "Tunnel"})
    msp.add_line((0, 0), (1, 1), dxfattribs={"layer": "NOTES"})
    doc.saveas(tmp_path / "d.dxf")
    fields = tmp_path / "fields.json"
    fields.write_text(json.dumps({k: STRAIGHT[k] for k in FIELDS}))
    right_first = {"walls": STRAIGHT["tunnel"]["walls"][::-1]}
    code, out, _ = run(
        capsys, "convert", tmp_path / "d.dxf", "--layer", "TUNNEL", "--sidecar", fields, "-q"
    )
    assert code == 0 and json.loads(out)["tunnel"] == right_first
    # The layer in the sidecar (a pre-commit hook cannot give --layer per drawing).
    fields.write_text(json.dumps({**{k: STRAIGHT[k] for k in FIELDS}, "layer": "tunnel"}))
    code, out, _ = run(capsys, "convert", tmp_path / "d.dxf", "--sidecar", fields, "-q")
    assert code == 0 and json.loads(out)["tunnel"] == right_first
    err = invalid(capsys, "convert", tmp_path / "d.dxf", "--sidecar", fields, "--layer", "notes")
    # The option overrides the sidecar: one LINE on NOTES is not a tunnel.
    assert err == (
        "invalid request: tunnel.walls: List should have at least 2 items after validation, not 1"
    )


def test_units_convert_or_refuse(tmp_path, capsys):
    request = {**STRAIGHT, "robot_radius": 600.0, "start": [2800, 3100, 3300]}
    request["target"] = [300, 5600, 5800]
    dxf = sidecar(draw_polylines(tmp_path / "cm.dxf", STRAIGHT, insunits=5), request)
    code, out, _ = run(capsys, "convert", dxf, "--units", "mm")
    assert code == 0
    assert json.loads(out)["tunnel"]["walls"][0] == {"start": [400, 0], "end": [400, 3000]}
    unitless = sidecar(draw_polylines(tmp_path / "none.dxf", STRAIGHT, insunits=0), STRAIGHT)
    err = invalid(capsys, "convert", unitless, "--units", "mm")
    assert err == (
        "units: the drawing has no unit ($INSUNITS 0, unitless), so it cannot be converted to "
        "mm (--units): set $INSUNITS in the drawing or leave out --units"
    )


def test_no_entities_on_the_layer_lists_the_layers(tmp_path, capsys):
    dxf = sidecar(draw_polylines(tmp_path / "d.dxf", STRAIGHT, layer="OUTLINE"), STRAIGHT)
    err = invalid(capsys, "plan", dxf)
    assert err == (
        "no entities on layer WALLS; the drawing's layers with entities: OUTLINE (2 entities) "
        "(choose one with --layer)"
    )


def test_pieces_that_do_not_meet_or_branch(tmp_path, capsys):
    # The second side's two LINEs miss each other by 0.5: three pieces.
    segments = [((-40, 300), (-40, 0)), ((40, 0), (40, 120)), ((40.5, 120), (40, 300))]
    dxf = sidecar(draw_lines(tmp_path / "d.dxf", segments), STRAIGHT)
    err = invalid(capsys, "convert", dxf)
    assert err.startswith(
        "layer WALLS holds 3 separate pieces, but a tunnel is drawn as its two sides (or one "
        "closed outline)"
    )
    assert "closed outline); the closest ends of two of them: LINE handle " in err
    assert " at (40, 120) and LINE handle " in err
    assert err.endswith(
        " at (40.5, 120), a gap of 0.5: make them meet, or move a piece that is not a wall to "
        "another layer"
    )
    # A LINE drawn twice makes three ends meet.
    segments[2] = ((40, 120), (40, 300))
    dxf = sidecar(draw_lines(tmp_path / "twice.dxf", [*segments, segments[1]]), STRAIGHT)
    err = invalid(capsys, "convert", dxf)
    assert err.startswith("layer WALLS: 3 wall ends meet at (40, ")
    assert "but a tunnel's side does not branch: remove the extra piece" in err


def test_a_closed_outline_runs_counter_clockwise_from_its_lowest_vertex(tmp_path, capsys):
    doc, msp = drawing()
    # A room drawn clockwise from its top right corner, closed.
    msp.add_lwpolyline(
        [(40, 300), (40, 0), (-40, 0), (-40, 300)], close=True, dxfattribs={"layer": "WALLS"}
    )
    doc.saveas(tmp_path / "room.dxf")
    flags = ["--friction", "0.5", "--robot-radius", "60", "--start", "740", "90", "110"]
    code, out, err = run(
        capsys, "convert", tmp_path / "room.dxf", *flags, "--target", "490", "340", "360"
    )
    assert code == 0, err
    assert [w["start"] for w in json.loads(out)["tunnel"]["walls"]] == [
        [-40, 0],
        [40, 0],
        [40, 300],
        [-40, 300],
    ]
    assert "pcg convert: layer WALLS: 4 walls in a closed outline" in err


def test_annotations_are_skipped_and_other_entities_refused_with_where(tmp_path, capsys):
    doc, msp = drawing()
    walls = {"layer": "WALLS"}
    for chain in sides(STRAIGHT["tunnel"]["walls"]):
        msp.add_lwpolyline(chain, dxfattribs=walls)
    msp.add_text("wall", dxfattribs=walls).set_placement((0, 150))
    dimension = msp.add_linear_dim(base=(0, -20), p1=(-40, 0), p2=(40, 0), dxfattribs=walls)
    dimension.render()
    doc.saveas(tmp_path / "d.dxf")
    code, out, err = run(capsys, "convert", sidecar(tmp_path / "d.dxf", STRAIGHT))
    assert code == 0, err
    assert "pcg convert: skipped on layer WALLS: 1 DIMENSION, 1 TEXT (annotations)" in err
    hatch = msp.add_hatch(dxfattribs=walls)
    hatch.paths.add_polyline_path([(0, 100), (10, 100), (10, 110)])
    doc.saveas(tmp_path / "d.dxf")
    err = invalid(capsys, "convert", tmp_path / "d.dxf")
    assert err == (
        f"HATCH handle {hatch.dxf.handle} at (0, 100): HATCH is not supported on the walls' "
        f"layer (LINE, LWPOLYLINE, POLYLINE, ARC, CIRCLE, ELLIPSE, SPLINE and blocks of them "
        f"are); move it to another layer"
    )
    doc, msp = drawing()
    msp.add_text("only a note", dxfattribs=walls)
    doc.saveas(tmp_path / "notes.dxf")
    err = invalid(capsys, "convert", sidecar(tmp_path / "notes.dxf", STRAIGHT))
    assert err == "no walls on layer WALLS, only annotations (1 TEXT)"


def test_missing_fields_and_unreadable_files(tmp_path, capsys):
    dxf = draw_polylines(tmp_path / "d.dxf", STRAIGHT)
    err = invalid(capsys, "convert", dxf, "--friction", "0.5")
    assert err == f"robot_radius: missing: give it in {tmp_path / 'd.json'} or with --robot-radius"
    err = invalid(capsys, "convert", dxf, "--friction", "0.5", "--robot-radius", "60")
    assert (
        err == f"start: missing: give it in {tmp_path / 'd.json'} or with --start or --start-points"
    )
    (tmp_path / "bad.dxf").write_text("not a drawing\n")
    assert "bad.dxf is not a readable DXF drawing" in invalid(capsys, "plan", tmp_path / "bad.dxf")
    assert invalid(capsys, "plan", tmp_path / "none.dxf").startswith("cannot read ")
    (tmp_path / "d.json").write_text("[1]")
    assert invalid(capsys, "convert", dxf).endswith("d.json must be a JSON object")
    (tmp_path / "d.json").write_text(
        json.dumps({**{k: STRAIGHT[k] for k in FIELDS}, "friction": -1})
    )
    assert invalid(capsys, "convert", dxf).startswith("invalid request: friction: ")
    (tmp_path / "d.json").write_text(json.dumps({**{k: STRAIGHT[k] for k in FIELDS}, "chord": 0}))
    assert invalid(capsys, "convert", dxf) == "chord: must be a number greater than 0, got 0"
    assert invalid(capsys, "convert", tmp_path / "d.json") == (
        f"{tmp_path / 'd.json'}: pcg convert reads DXF drawings (*.dxf)"
    )


def test_a_sidecar_given_to_check_stands_for_its_drawing(tmp_path):
    from service.cli.check import design_files

    for name in ("a.tunnel.dxf", "a.tunnel.json", "b.tunnel.json", "c.json", "c.DXF"):
        (tmp_path / name).write_text("{}")
    given = [str(tmp_path / n) for n in ("a.tunnel.json", "a.tunnel.dxf", "b.tunnel.json")]
    given.append(str(tmp_path / "c.json"))
    expected = [str(tmp_path / n) for n in ("a.tunnel.dxf", "b.tunnel.json", "c.DXF")]
    assert design_files(given) == expected
    # With --sidecar the JSON beside a drawing is not its sidecar: every file as given.
    assert design_files(given, sidecars_stand_for_drawings=False) == given


def test_a_block_entity_keeps_its_own_layer_and_layer_0_takes_the_inserts(tmp_path, capsys):
    doc, msp = drawing()
    block = doc.blocks.new("MIXED")
    block.add_line((0, 0), (0, 300))  # layer 0: on WALLS where the INSERT is
    block.add_line((5, 0), (5, 300), dxfattribs={"layer": "NOTES"})  # stays on NOTES
    block.add_line((-80, 300), (-80, 0), dxfattribs={"layer": "WALLS"})  # on WALLS anywhere
    msp.add_blockref("MIXED", (40, 0), dxfattribs={"layer": "WALLS"})
    msp.add_blockref("MIXED", (1000, 0), dxfattribs={"layer": "OTHER"})  # only its WALLS line
    doc.saveas(tmp_path / "d.dxf")
    code, out, err = run(capsys, "convert", sidecar(tmp_path / "d.dxf", STRAIGHT))
    # Three walls: x = 40 and x = -40 of the first INSERT, x = 920 of the second.
    assert code == 2 and "holds 3 separate pieces" in err, err
    doc.modelspace().delete_entity(doc.modelspace().query("INSERT")[1])
    doc.saveas(tmp_path / "d.dxf")
    code, out, err = run(capsys, "convert", tmp_path / "d.dxf")
    assert code == 0, err
    assert json.loads(out)["tunnel"]["walls"] == [
        {"start": [40, 0], "end": [40, 300]},
        {"start": [-40, 300], "end": [-40, 0]},
    ]
    assert "wall 1 = LINE in block MIXED (INSERT handle " in err


def test_a_block_inside_itself_is_refused(tmp_path, capsys):
    doc, msp = drawing()
    block = doc.blocks.new("LOOP")
    block.add_line((0, 0), (0, 300))
    block.add_blockref("LOOP", (80, 0))
    insert = msp.add_blockref("LOOP", (40, 0), dxfattribs={"layer": "WALLS"})
    doc.saveas(tmp_path / "d.dxf")
    assert invalid(capsys, "convert", sidecar(tmp_path / "d.dxf", STRAIGHT)) == (
        f"INSERT in block LOOP in block LOOP (INSERT handle {insert.dxf.handle}): the block LOOP "
        f"contains itself"
    )
