"""CAD import: ``pcg convert``, ``pcg plan`` and ``pcg check`` on DXF drawings written here with
ezdxf (service.cad reads them): the paper example's round trip, and every bad drawing's error."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import ezdxf
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from plan_checker import assert_valid_plan  # noqa: E402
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
    assert run(capsys, "convert", dxf, "-o", out) == (0, "", "")
    assert json.loads(out.read_text()) == paper  # walls exactly, in the same order
    # The drawing plans exactly as the JSON does (certify off: the same search, half the time).
    request = tmp_path / "paper.request.json"
    request.write_text(json.dumps(paper))
    plans = []
    for source in (dxf, request):
        code, text, _ = run(capsys, "plan", source, "--certify", "off", "--workers", "1")
        assert code == 0
        plans.append(json.loads(text))
    assert plans[0]["exchanges"] == plans[1]["exchanges"] == 19
    assert plans[0]["steps"] == plans[1]["steps"]
    assert_valid_plan(paper, plans[0])


def test_lines_with_flags_and_check(tmp_path, capsys):
    # The straight tunnel drawn as LINEs; wall 2 in two pieces that chain into one side.
    dxf = draw_lines(
        tmp_path / "straight.dxf",
        [((-40, 300), (-40, 0)), ((40, 0), (40, 120)), ((40, 120), (40, 300))],
    )
    flags = ["--friction", "0.5", "--robot-radius", "60", "--start", "280", "310", "330"]
    flags += ["--target", "30", "560", "580"]
    code, out, _ = run(capsys, "convert", dxf, *flags)
    assert code == 0
    request = json.loads(out)
    assert [w["start"] for w in request["tunnel"]["walls"]] == [[-40, 300], [40, 0], [40, 120]]
    assert {k: request[k] for k in ("friction", "robot_radius", "start", "target")} == {
        k: STRAIGHT[k] for k in ("friction", "robot_radius", "start", "target")
    }
    code, out, _ = run(capsys, "check", dxf, "--workers", "1", "--certify", "off", *flags)
    assert code == 0 and out.startswith(f"PASS {dxf}: traversable (")


def test_layer_option_sidecar_option_and_old_polyline(tmp_path, capsys):
    doc, msp = drawing()
    for chain in sides(STRAIGHT["tunnel"]["walls"]):
        msp.add_polyline2d(chain, dxfattribs={"layer": "Tunnel"})
    doc.saveas(tmp_path / "d.dxf")
    fields = tmp_path / "fields.json"
    fields.write_text(json.dumps({k: STRAIGHT[k] for k in FIELDS}))
    code, out, _ = run(
        capsys, "convert", tmp_path / "d.dxf", "--layer", "TUNNEL", "--sidecar", fields
    )
    assert code == 0 and json.loads(out)["tunnel"] == STRAIGHT["tunnel"]


def test_units_convert_or_refuse(tmp_path, capsys):
    request = {**STRAIGHT, "robot_radius": 600.0, "start": [2800, 3100, 3300]}
    request["target"] = [300, 5600, 5800]
    dxf = sidecar(draw_polylines(tmp_path / "cm.dxf", STRAIGHT, insunits=5), request)
    code, out, _ = run(capsys, "convert", dxf, "--units", "mm")
    assert code == 0
    assert json.loads(out)["tunnel"]["walls"][0] == {"start": [-400, 3000], "end": [-400, 0]}
    unitless = sidecar(draw_polylines(tmp_path / "none.dxf", STRAIGHT, insunits=0), STRAIGHT)
    err = invalid(capsys, "convert", unitless, "--units", "mm")
    assert err.startswith("units: the drawing has no unit ($INSUNITS 0, unitless)")


def test_no_entities_on_the_layer_lists_the_layers(tmp_path, capsys):
    dxf = sidecar(draw_polylines(tmp_path / "d.dxf", STRAIGHT, layer="OUTLINE"), STRAIGHT)
    err = invalid(capsys, "plan", dxf)
    assert err == (
        "no entities on layer WALLS; the drawing's layers with entities: OUTLINE (2 entities) "
        "(choose one with --layer)"
    )


def test_pieces_that_do_not_meet(tmp_path, capsys):
    # The second side's two LINEs miss each other by 0.5: three chains.
    segments = [((-40, 300), (-40, 0)), ((40, 0), (40, 120)), ((40.5, 120), (40, 300))]
    dxf = sidecar(draw_lines(tmp_path / "d.dxf", segments), STRAIGHT)
    err = invalid(capsys, "convert", dxf)
    assert (
        "layer WALLS holds 3 chains, but a tunnel is drawn as its two sides: LINE (handle " in err
    )
    assert "ends at (40, 120) and LINE (handle " in err
    assert "starts at (40.5, 120), a gap of 0.5; make them meet" in err
    # A LINE drawn backwards is named as such.
    segments[2] = ((40, 300), (40, 120))
    dxf = sidecar(draw_lines(tmp_path / "back.dxf", segments), STRAIGHT)
    err = invalid(capsys, "convert", dxf)
    assert "ends at (40, 120) and LINE (handle " in err
    assert "ends there too (it starts at (40, 300)): is it drawn backwards? " in err


@pytest.mark.parametrize("kind", ["ARC", "CIRCLE", "SPLINE", "INSERT", "BULGE"])
def test_curves_and_blocks_are_refused_with_where(tmp_path, capsys, kind):
    doc, msp = drawing()
    walls = {"layer": "WALLS"}
    msp.add_line((-40, 300), (-40, 0), dxfattribs=walls)
    if kind == "ARC":
        entity = msp.add_arc((40, 150), 150, -90, 90, dxfattribs=walls)
    elif kind == "CIRCLE":
        entity = msp.add_circle((40, 150), 10, dxfattribs=walls)
    elif kind == "SPLINE":
        entity = msp.add_spline([(40, 150), (50, 200), (40, 300)], dxfattribs=walls)
    elif kind == "INSERT":
        doc.blocks.new("SIDE").add_line((0, 0), (0, 300))
        entity = msp.add_blockref("SIDE", (40, 150), dxfattribs=walls)
    else:
        entity = msp.add_lwpolyline([(40, 150, 0.5), (40, 300)], "xyb", dxfattribs=walls)
    doc.saveas(tmp_path / "d.dxf")
    err = invalid(capsys, "convert", sidecar(tmp_path / "d.dxf", STRAIGHT))
    if kind == "BULGE":
        assert err.startswith(f"LWPOLYLINE (handle {entity.dxf.handle}) at (40, 150): an arc ")
        assert "(bulge 0.5) starts at vertex 1 (40, 150); arcs are not supported" in err
    else:
        assert err.startswith(f"{kind} (handle {entity.dxf.handle}) at (40, 150): {kind} is not ")
        assert "supported on the walls' layer (only LINE, LWPOLYLINE and POLYLINE;" in err


def test_missing_fields_and_unreadable_files(tmp_path, capsys):
    dxf = draw_polylines(tmp_path / "d.dxf", STRAIGHT)
    err = invalid(capsys, "convert", dxf, "--friction", "0.5")
    assert err == f"robot_radius: missing: give it in {tmp_path / 'd.json'} or with --robot-radius"
    (tmp_path / "bad.dxf").write_text("not a drawing\n")
    assert "bad.dxf is not a readable DXF drawing" in invalid(capsys, "plan", tmp_path / "bad.dxf")
    assert invalid(capsys, "plan", tmp_path / "none.dxf").startswith("cannot read ")
    (tmp_path / "d.json").write_text("[1]")
    assert invalid(capsys, "convert", dxf).endswith("d.json must be a JSON object")
    (tmp_path / "d.json").write_text(
        json.dumps({**{k: STRAIGHT[k] for k in FIELDS}, "friction": -1})
    )
    assert invalid(capsys, "convert", dxf).startswith("invalid request: friction: ")
    assert invalid(capsys, "convert", tmp_path / "d.json") == (
        f"{tmp_path / 'd.json'}: pcg convert reads DXF drawings (*.dxf)"
    )
