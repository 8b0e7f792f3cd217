"""STEP/IGES input: faces per triangle, units from the file, classification, plan.json, bad input."""

from __future__ import annotations

import builtins
import json

import numpy as np
import pytest

pytest.importorskip("OCP")
bd = pytest.importorskip("build123d")

from workbench.cad.faces import (  # noqa: E402
    BLEND,
    CYLINDER,
    FACE_TYPE_RGB,
    HOLE_WALL,
    PLANE,
    VIEW_SEED,
    FaceRules,
    classify_faces,
    face_geometry,
    face_type_colours,
)
from workbench.cad.reader import default_tolerance_mm  # noqa: E402
from workbench.cli import main  # noqa: E402
from workbench.errors import PartError  # noqa: E402
from workbench.export.outputs import program_files  # noqa: E402
from workbench.machined_step import cad_bytes, stl_bytes  # noqa: E402
from workbench.params import ScanParams  # noqa: E402
from workbench.part import load_part, part_from_bytes, refine  # noqa: E402
from workbench.plan.pipeline import plan_part  # noqa: E402

PARAMS = ScanParams(scan_width_mm=40.0, standoff_mm=120.0, depth_of_field_mm=60.0, step_mm=2.0)


@pytest.fixture(scope="module")
def block():
    """120 x 80 x 30 mm block: four 6 mm vertical rounds, one 5 mm hole 30 deep, one 20 mm bore 10 deep."""
    with bd.BuildPart() as p:
        bd.Box(120, 80, 30)
        bd.fillet(p.edges().filter_by(bd.Axis.Z), 6)
        with bd.Locations((30, 0, 15)):
            bd.Hole(5, 30)
        with bd.Locations((-30, 0, 15)):
            bd.Hole(20, 10)
    return p.part


@pytest.fixture(scope="module")
def block_step(block, tmp_path_factory):
    folder = tmp_path_factory.mktemp("cad")
    files = {"mm": folder / "block.step", "inch": folder / "block_inch.step", "iges": folder / "block.igs",
             "stl": folder / "block.stl"}  # fmt: skip
    files["mm"].write_bytes(cad_bytes(block, "step", "MM"))
    files["inch"].write_bytes(cad_bytes(block, "step", "INCH"))
    files["iges"].write_bytes(cad_bytes(block, "iges", "MM"))
    files["stl"].write_bytes(stl_bytes(block))
    return files


def test_faces_per_triangle_types_and_parameters(block_step):
    part = load_part(block_step["mm"], tolerance_mm=0.2)
    brep = part.brep
    assert brep is not None and brep.source_format == "STEP" and brep.file_unit == "millimetre"
    assert part.units == "mm" and part.report.watertight
    assert len(brep.face_id) == part.facet_count and brep.face_id.max() == brep.face_count - 1
    assert np.allclose(part.extents_mm, [120, 80, 30], atol=1e-6)
    cyl = np.flatnonzero(brep.types == CYLINDER)
    assert sorted(np.round(brep.radius[cyl], 6).tolist()) == [5.0, 6.0, 6.0, 6.0, 6.0, 20.0]
    assert np.count_nonzero(brep.types == PLANE) == 7  # the six box faces and the bore floor
    # Every triangle of a cylinder lies on it: distance to the axis = radius (chord sag <= tolerance).
    for f in cyl:
        tri = part.vertices[part.faces[brep.face_id == f]].reshape(-1, 3)
        rel = tri - brep.origin[f]
        dist = np.linalg.norm(rel - np.outer(rel @ brep.axis[f], brep.axis[f]), axis=1)
        assert np.allclose(dist, brep.radius[f], atol=1e-6)
    geo = face_geometry(part.vertices, part.faces, brep)
    hole = cyl[np.isclose(brep.radius[cyl], 5.0)][0]
    bore = cyl[np.isclose(brep.radius[cyl], 20.0)][0]
    assert geo.depth_mm[hole] == pytest.approx(30.0) and geo.depth_mm[bore] == pytest.approx(10.0)
    assert geo.concave[hole] and geo.concave[bore] and geo.span_deg[hole] > 340
    roles = classify_faces(geo, brep, FaceRules.from_params(PARAMS))
    # 5 mm hole 30 deep: visible to 2 r tan 30 = 5.8 mm -> hole wall; bore 20 mm, 10 deep: visible.
    assert roles[hole] == HOLE_WALL and roles[bore] == VIEW_SEED
    rounds = cyl[np.isclose(brep.radius[cyl], 6.0)]
    assert np.all(roles[rounds] == BLEND) and np.all(~geo.concave[rounds])
    assert np.all(geo.span_deg[rounds] < 95) and all(len(geo.neighbours[f]) >= 2 for f in rounds)


def test_inch_step_gives_the_same_plan(block_step):
    mm = load_part(block_step["mm"])
    inch = load_part(block_step["inch"])
    assert inch.brep.file_unit.lower() == "inch" and inch.units == "in"
    assert np.allclose(inch.extents_mm, mm.extents_mm, atol=1e-6)
    a, b = plan_part(mm, PARAMS), plan_part(inch, PARAMS)
    ra, rb = json.loads(program_files(a)[0]["plan.json"]), json.loads(program_files(b)[0]["plan.json"])
    for key in ("regions", "layers", "lines", "viewpoints", "poses"):
        assert ra["totals"][key] == rb["totals"][key]
    for key in ("scan_length_mm", "transit_length_mm", "path_length_mm"):
        assert ra["totals"][key] == pytest.approx(rb["totals"][key], abs=1e-3)
    assert ra["faces"]["by_role"] == rb["faces"]["by_role"]


def test_iges_reads_like_step(block_step):
    step, iges = load_part(block_step["mm"]), load_part(block_step["iges"])
    assert iges.brep.source_format == "IGES" and iges.report.watertight
    assert sorted(iges.brep.types.tolist()) == sorted(step.brep.types.tolist())
    assert np.allclose(np.sort(iges.brep.radius[iges.brep.types == CYLINDER]),
                       np.sort(step.brep.radius[step.brep.types == CYLINDER]), atol=1e-5)  # fmt: skip


def test_iges_of_loose_surfaces_is_sewn_into_a_solid(block, tmp_path):
    path = tmp_path / "surfaces.igs"
    path.write_bytes(cad_bytes(block, "iges", "INCH", iges_solids=False))
    part = load_part(path)
    assert part.report.watertight and part.brep.file_unit.upper() == "INCH" and part.units == "in"
    assert any("sewn into a closed solid" in w for w in part.report.warnings)
    assert np.allclose(part.extents_mm, [120, 80, 30], atol=1e-5)
    geo = face_geometry(part.vertices, part.faces, part.brep)
    roles = classify_faces(geo, part.brep, FaceRules.from_params(PARAMS))
    assert np.count_nonzero(roles == HOLE_WALL) == 1 and np.count_nonzero(roles == BLEND) == 4


def test_refinement_inherits_face_ids_and_plan_json_lists_faces(block_step):
    part = load_part(block_step["mm"])
    mesh = refine(part, 10.0)
    assert mesh.facet_count > part.facet_count
    assert np.array_equal(mesh.face_id, part.brep.face_id[mesh.parent])
    plan = plan_part(part, PARAMS)
    faces = json.loads(program_files(plan)[0]["plan.json"])["faces"]
    assert faces["count"] == part.brep.face_count and faces["source"]["format"] == "STEP"
    assert faces["by_type"]["cylinder"]["count"] == 6 and faces["by_type"]["plane"]["count"] == 7
    (hole,) = faces["hole_walls"]
    assert hole["radius_mm"] == pytest.approx(5.0) and hole["depth_mm"] == pytest.approx(30.0)
    assert hole["visible_depth_mm"] == pytest.approx(10 * np.tan(np.radians(30)), abs=1e-3)
    assert hole["centre_mm"] == pytest.approx([30.0, 0.0, 0.0], abs=1e-6)  # mid-depth on the hole's axis
    assert len(faces["blends"]) == 4 and {b["radius_mm"] for b in faces["blends"]} == {6.0}
    assert all(len(b["between_faces"]) >= 2 for b in faces["blends"])
    scanned = [f for f in faces["faces"] if f["regions"]]
    assert len(scanned) == faces["scanned_faces"] > 0
    colours = face_type_colours(part)
    assert colours.shape == (part.facet_count, 3) and colours.dtype == np.uint8
    assert np.array_equal(colours[part.brep.face_id == hole["face"]][0], FACE_TYPE_RGB[CYLINDER])
    refined = face_type_colours(part, plan.mesh)
    assert refined.shape == (plan.mesh.facet_count, 3)
    assert np.array_equal(refined, colours[plan.mesh.parent])


def test_stl_of_the_same_model_has_no_faces_and_the_same_key_rule(block_step):
    stl = load_part(block_step["stl"])
    assert stl.brep is None and "faces" not in json.loads(program_files(plan_part(stl, PARAMS))[0]["plan.json"])
    assert face_type_colours(stl).shape == (stl.facet_count, 3)


def test_browser_upload_bytes_and_tolerance(block_step):
    data = block_step["mm"].read_bytes()
    coarse = part_from_bytes(data, "stp", name="upload", tolerance_mm=2.0)
    fine = part_from_bytes(data, "step", name="upload", tolerance_mm=0.01)
    assert fine.facet_count > coarse.facet_count and fine.brep.tolerance_mm == 0.01
    assert default_tolerance_mm(100.0, 1.0) == 0.5 and default_tolerance_mm(100.0, 0.2) == 0.2


def test_cli_plans_a_step_and_ignores_units(block_step, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["plan", str(block_step["inch"]), "--robot", "none", "--units", "in", "--tolerance", "0.5",
                 "--width", "40", "--standoff", "120", "--depth", "60", "--step", "2", "--out", str(out)])  # fmt: skip
    text = capsys.readouterr().out
    assert code == 0 and "--units in ignored" in text
    report = json.loads((out / "plan.json").read_text())
    assert report["faces"]["source"]["file_unit"].lower() == "inch"


# ------------------------------------------------------------------------------------- bad input


def _assembly(tmp_path):
    a = bd.Box(50, 40, 30)
    a.label = "base"
    b = bd.Pos(100, 0, 0) * bd.Cylinder(10, 30)
    b.label = "pin"
    path = tmp_path / "asm.step"
    bd.export_step(bd.Compound(children=[a, b]), str(path))
    return path


def test_assembly_all_solids_or_the_one_named(tmp_path):
    path = _assembly(tmp_path)
    both = load_part(path)
    assert both.brep.solid_count == 2 and set(both.brep.solid.tolist()) == {0, 1}
    assert any("2 solids" in w and "--solid" in w for w in both.report.warnings)
    pin = load_part(path, solid="pin")
    assert pin.brep.solid_names == ("pin",) and np.allclose(pin.extents_mm, [20, 20, 30], atol=1e-6)
    assert np.allclose(pin.vertices.min(axis=0), [90, -10, -15], atol=1e-6)  # placed where the assembly puts it
    assert np.allclose(pin.brep.origin[:, :2], [100, 0], atol=1e-6)
    base = load_part(path, solid="0")
    assert np.allclose(base.extents_mm, [50, 40, 30], atol=1e-6)
    with pytest.raises(PartError, match="no solid named 'bolt'.*0:base, 1:pin"):
        load_part(path, solid="bolt")
    with pytest.raises(PartError, match="--solid 5 does not exist; the file has 2 solids"):
        load_part(path, solid=5)


def test_step_without_solids(tmp_path):
    face = bd.Face(bd.Rectangle(50, 30).wire() if hasattr(bd.Rectangle(50, 30), "wire") else bd.Rectangle(50, 30).wires()[0])
    path = tmp_path / "sheet.step"
    path.write_bytes(cad_bytes(face, "step"))
    with pytest.raises(PartError, match=r"holds no solid \(\d shells, 1 faces\): export the part as a solid"):
        load_part(path)


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda good: b"", "is empty"),
        (lambda good: b"solid nonsense\n" + good[:100], "is not a STEP file"),
        (lambda good: good.replace(b"FILE_SCHEMA", b"FILE_XXXXXX"), "names no FILE_SCHEMA"),
        (lambda good: _schema(good, b"IFC2X3"), "schema 'IFC2X3' is not one for part geometry"),
        (lambda good: good[: len(good) // 2], "corrupt|no shape"),
        (lambda good: good.replace(b"DATA;", b"DATA;\n#1 = GARBAGE(;;;\n", 1)[:900], "corrupt|no shape"),
    ],
)
def test_bad_step_files_give_clear_messages(block_step, tmp_path, make, message):
    good = block_step["mm"].read_bytes()
    path = tmp_path / "bad.step"
    path.write_bytes(make(good))
    with pytest.raises(PartError, match=message):
        load_part(path)
    assert main(["plan", str(path), "--robot", "none", "--out", str(tmp_path / "o")]) == 2


def _schema(data: bytes, schema: bytes) -> bytes:
    import re

    return re.sub(rb"FILE_SCHEMA\s*\(\s*\(\s*'[^']*'", b"FILE_SCHEMA(('" + schema + b"'", data, count=1)


def test_missing_opencascade_says_what_to_install(block_step, monkeypatch):
    real_import = builtins.__import__

    def no_ocp(name, *args, **kwargs):
        if name == "OCP" or name.startswith("OCP."):
            raise ImportError("No module named 'OCP'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ocp)
    with pytest.raises(PartError, match=r"install workbench\[cad\]"):
        load_part(block_step["mm"])
