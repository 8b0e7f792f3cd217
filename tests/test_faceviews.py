"""The ``views`` planner on B-rep faces: no face split between views without need, hole walls and
blends reported per face, and a suite part planned from STEP no worse than from its STL."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

pytest.importorskip("OCP")
bd = pytest.importorskip("build123d")

from workbench.cad.faces import PLANE, FaceRules  # noqa: E402
from workbench.export.outputs import program_files  # noqa: E402
from workbench.export.summary import summary_lines  # noqa: E402
from workbench.machined_step import cad_bytes, stl_bytes  # noqa: E402
from workbench.params import ScanParams  # noqa: E402
from workbench.part import part_from_bytes  # noqa: E402
from workbench.plan.alternatives import plan  # noqa: E402
from workbench.plan.faceviews import face_units, whole_face_labels  # noqa: E402
from workbench.plan.views import small_region_area_mm2  # noqa: E402

PARAMS = ScanParams(scan_width_mm=40.0, standoff_mm=120.0, depth_of_field_mm=60.0, step_mm=2.0)


@pytest.fixture(scope="module")
def model():
    """120 x 80 x 30 mm block: 6 mm vertical rounds, a 50 x 30 x 10 mm pocket with a 3 mm floor
    fillet, a hole of 5 mm radius, 20 mm deep."""
    with bd.BuildPart() as p:
        bd.Box(120, 80, 30)
        bd.fillet(p.edges().filter_by(bd.Axis.Z), 6)
        top = p.faces().sort_by(bd.Axis.Z)[-1]
        with bd.BuildSketch(top):
            with bd.Locations((-20, 0)):
                bd.Rectangle(50, 30)
        bd.extrude(amount=-10, mode=bd.Mode.SUBTRACT)
        floor = p.faces().filter_by(bd.Axis.Z).sort_by(bd.Axis.Z)[1]
        bd.fillet(floor.edges(), 3)
        with bd.Locations((35, 0, 15)):
            bd.Hole(5, 20)
    return p.part


@pytest.fixture(scope="module")
def step_part(model):
    return part_from_bytes(cad_bytes(model, "step", "MM"), "step", name="pocket", tolerance_mm=0.2)


@pytest.fixture(scope="module")
def views_plan(step_part):
    return plan(step_part, PARAMS, "views")


def _split_faces(mesh, label) -> dict[int, set[int]]:
    """Views labelled on each face, for the faces labelled with more than one."""
    views: dict[int, set[int]] = {}
    for f, v in zip(np.asarray(mesh.face_id)[label >= 0].tolist(), label[label >= 0].tolist(), strict=True):
        views.setdefault(f, set()).add(v)
    return {f: v for f, v in views.items() if len(v) > 1}


def _admits(mesh, face: int, axis: np.ndarray, theta_t_deg: float) -> bool:
    """Every normal of ``face`` (its refined facets) within theta_T of ``axis``."""
    n = mesh.normals[np.asarray(mesh.face_id) == face]
    return bool((n @ axis).min() >= math.cos(math.radians(theta_t_deg)) - 1e-12)


def test_no_face_is_split_between_views_unless_it_must(views_plan, step_part):
    """"Must": a face is split only when no view labelled on it has every normal of the face within
    theta_T of its axis (then no one view can take it whole)."""
    mesh, seg = views_plan.mesh, views_plan.segmentation
    split = _split_faces(mesh, seg.label)
    for f, views in split.items():
        assert not any(_admits(mesh, f, seg.axes[v], PARAMS.theta_t_deg) for v in views), f"face {f} split needlessly"
    # Planes always fit one view: none is split; the scanned planes are each in exactly one view.
    brep = step_part.brep
    assert not [f for f in split if brep.types[f] == PLANE]
    report = views_plan.completion.as_dict()["faces"]
    assert sorted(report["split_faces"]) == sorted(split) and report["must_split"] == report["split_faces"]
    assert report["whole_faces"] >= np.count_nonzero(brep.types == PLANE) - 1  # all planes but the fixture-facing bottom
    # A labelling that splits faces between two views (facet parity) is made whole wherever one
    # view admits the face, and only there.
    fid = np.asarray(mesh.face_id)
    two = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    label = (np.arange(mesh.facet_count) % 2).astype(np.int64)
    measured = np.zeros((mesh.facet_count, 2))
    measured[np.arange(mesh.facet_count), label] = mesh.areas
    whole = whole_face_labels(mesh, label, measured, two, PARAMS.theta_t_deg, brep.face_count)
    for f, views in _split_faces(mesh, whole).items():
        assert not any(_admits(mesh, f, two[v], PARAMS.theta_t_deg) for v in views)
    top = int(np.flatnonzero((brep.types == PLANE) & (brep.axis[:, 2] > 0.99))[0])
    assert set(whole[fid == top].tolist()) == {0} and len(set(label[fid == top].tolist())) == 2


def test_hole_walls_and_blends_reported_per_face(views_plan, step_part):
    files, _ = program_files(views_plan)
    doc = json.loads(files["plan.json"])
    faces = doc["faces"]
    rules = FaceRules.from_params(PARAMS)
    (hole,) = faces["hole_walls"]
    assert hole["type"] == "cylinder" and hole["radius_mm"] == pytest.approx(5.0) and hole["depth_mm"] == pytest.approx(20)
    # Below the radius the fan can see into: depth / (2 tan theta_T) > r, i.e. it is seen only partly.
    assert hole["min_visible_radius_mm"] == pytest.approx(20 / (2 * math.tan(math.radians(30))), abs=1e-3)
    assert hole["min_visible_radius_mm"] > hole["radius_mm"] and hole["visible_depth_mm"] < hole["depth_mm"]
    assert np.isnan(rules.min_visible_radius_mm(rules.max_visible_depth_mm + 1.0))
    blends = faces["blends"]
    assert blends and all(b["area_mm2"] > 0 and len(b["between_faces"]) >= 2 for b in blends)
    assert {round(b["radius_mm"], 6) for b in blends if b["type"] == "cylinder"} == {3.0, 6.0}  # floor fillet, rounds
    assert faces["faces_split_without_need"] == []
    text = "\n".join(summary_lines(doc))
    assert f"hole wall: face {hole['face']} cylinder r 5 mm, depth 20 mm" in text
    assert f"blend: face {blends[0]['face']} " in text and "of them 0 without need" in text
    # Hole walls and blends never seed a view: their units may only join one.
    units = face_units(step_part, views_plan.mesh, np.zeros(views_plan.mesh.facet_count, dtype=np.int64), PARAMS,
                       small_region_area_mm2(PARAMS))  # fmt: skip
    no_seed = {h["face"] for h in faces["hole_walls"]} | {b["face"] for b in blends}
    assert no_seed and not units.may_seed[np.isin(units.face, sorted(no_seed))].any()
    assert units.may_seed[np.isin(units.face, faces["view_seeds"])].any()


def test_stl_of_the_model_plans_as_before(model):
    """A mesh part never reaches the face code: no ``faces`` entry in the views report."""
    stl = part_from_bytes(stl_bytes(model), "stl", name="pocket_stl")
    assert stl.brep is None and "faces" not in plan(stl, PARAMS, "views").completion.as_dict()


@pytest.fixture(scope="module")
def plate_holes_step_and_stl() -> tuple[dict, dict]:
    """plate_holes with ``views`` (the planner on faces) from STEP and from its STL: the bench's
    measurement (workbench.bench.step), independent coverage and path."""
    from workbench.bench.step import bench_step

    (row,) = bench_step(("plate_holes",), methods=("views",))
    return row["step"], row["stl"]


def test_suite_part_from_step_covers_no_less_than_from_stl(plate_holes_step_and_stl):
    step, stl = plate_holes_step_and_stl
    assert step["coverage"] >= stl["coverage"]


def test_suite_part_from_step_path_no_longer_than_from_stl(plate_holes_step_and_stl):
    step, stl = plate_holes_step_and_stl
    assert step["path_length_mm"] <= stl["path_length_mm"]


def test_faces_plan_kept_only_when_no_worse(views_plan, step_part):
    """``views`` on a STEP plans with the faces and without (the triangles only: the STL's plan) and
    keeps the faces' plan only where it is no longer and measures no less; plan.json says which."""
    faces = views_plan.completion.as_dict()["faces"]
    with_faces, triangles = faces["with_faces"], faces["triangles_only"]
    kept = with_faces if faces["faces_used"] else triangles
    assert faces["faces_used"] == (with_faces["path_mm"] <= triangles["path_mm"]
                                   and with_faces["planned_area_mm2"] >= triangles["planned_area_mm2"])  # fmt: skip
    assert views_plan.path.path_length_mm == pytest.approx(kept["path_mm"], abs=0.05)
    assert views_plan.completion.planned_area_mm2 == pytest.approx(kept["planned_area_mm2"], abs=0.005)
    # The triangles alone (no B-rep: as its STL) plan as the triangles-only figures say.
    from workbench.part import part_from_arrays

    mesh_only = plan(part_from_arrays(step_part.vertices, step_part.faces, name="pocket_mesh"), PARAMS, "views")
    assert mesh_only.path.path_length_mm == pytest.approx(triangles["path_mm"], abs=0.05)
    assert views_plan.path.path_length_mm <= mesh_only.path.path_length_mm + 0.05
