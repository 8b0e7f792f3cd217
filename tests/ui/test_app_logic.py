"""The workbench app in-process (no browser): re-planning, coalescing, the robot wave, placement,
uploads, export, sessions.

Setting ``handle.value`` in-process runs the handle's callbacks synchronously (with no client), so
these tests drive the real callbacks; ``wait_idle`` waits for both waves (geometry and robot).
"""

from __future__ import annotations

import io
import json
import subprocess
import sys
import threading
import time
import zipfile
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from ui_support import PARTS, block_step, far_cell, plate_stl

from workbench.export.csv import ROBOT_CSV_COLUMNS
from workbench.export.outputs import program_files
from workbench.params import ScanParams
from workbench.robot.cell import load_cell
from workbench.robot.kinematics import RobotModel
from workbench.robot.program import run_robot_stages
from workbench.ui import draw
from workbench.ui.cellscene import Placement, joint_order, urdf_in_mm
from workbench.ui.controls import SLIDERS
from workbench.ui.session import SessionError, session_from_json
from workbench.ui.timeline import Timeline
from workbench.ui.worker import LatestWorker

ROTARY_STL = PARTS / "rotary.stl"


def params_of(app) -> dict:
    p = app.plan.params
    return {f: getattr(p, f) for f in app.current_values()}


# ------------------------------------------------------------------------------------------ planning


def test_default_plan_and_summary(app):
    assert app.plan is not None
    assert app.plan.part.name == "airfoil"
    assert app.plan.params == ScanParams()
    summary = app.controls.summary.content
    for word in ("regions", "layers", "lines", "viewpoints", "scan length", "path length", "scan time",
                 "reached", "collisions", "cycle time", "path updates"):
        assert word in summary
    assert "planned in" in app.status_text and "cached" in app.status_text
    assert "region 0" in app.controls.legend.content
    # Every panel parameter is a slider with the stated range.
    ranges = {s.control: (s.lo, s.hi) for s in SLIDERS.values()}
    assert ranges == {"theta_t": (5, 85), "width": (10, 300), "depth": (10, 400), "standoff": (50, 1000),
                      "step": (0.1, 20), "min_area": (0, 20_000)}
    for name, (lo, hi) in ranges.items():
        h = getattr(app.controls, name)
        assert (h.min, h.max) == (lo, hi)


def test_slider_replans_and_reuses_cache(make_app):
    app = make_app(robot=False, method="article")  # the geometry wave only; the article's stages
    app.controls.theta_t.value = 40.0
    assert app.wait_idle(30)
    assert app.plan.params.theta_t_deg == 40.0
    assert "theta_T 40 deg" in app.controls.summary.content
    assert "refine" in app.plan.cached  # theta_T does not re-refine
    app.controls.step.value = 2.0
    assert app.wait_idle(30)
    assert app.plan.params.step_mm == 2.0
    assert {"refine", "segment", "layers", "rectangles", "lines"} <= set(app.plan.cached)
    app.controls.rate.value = 400.0
    assert app.wait_idle(30)
    assert app.plan.params.rate_hz == 400.0
    assert "at 800 mm/s" in app.controls.summary.content


def test_fifty_rapid_changes_end_with_the_last_values(app):
    published_before = len(app.latencies_ms)
    rng = np.random.default_rng(1)
    c = app.controls
    for k in range(50):
        name = ("theta_t", "width", "depth", "standoff", "step")[k % 5]
        lo, hi = {"theta_t": (20, 60), "width": (60, 200), "depth": (60, 200), "standoff": (200, 600),
                  "step": (0.5, 5)}[name]
        getattr(c, name).value = float(np.round(rng.uniform(lo, hi), 1))
    assert app.wait_idle(60)
    assert params_of(app) == app.current_values()
    assert app.plan_generation == app.waves.plan_worker.generation
    published = len(app.latencies_ms) - published_before
    assert 1 <= published < 50, "rapid changes should coalesce"
    assert "planned in" in app.status_text


def test_concurrent_callbacks_latest_wins(app):
    """Callbacks run concurrently in viser's thread pool; the plan must match the final controls."""
    c = app.controls

    def wiggle(name: str, values: list[float]) -> None:
        for v in values:
            getattr(c, name).value = v

    with ThreadPoolExecutor(4) as pool:
        futures = [
            pool.submit(wiggle, "theta_t", [float(v) for v in range(20, 50)]),
            pool.submit(wiggle, "step", [round(0.5 + 0.1 * k, 1) for k in range(30)]),
            pool.submit(wiggle, "standoff", [float(v) for v in range(200, 500, 10)]),
            pool.submit(wiggle, "depth", [float(v) for v in range(60, 150, 3)]),
        ]
        for f in futures:
            f.result()
    assert app.wait_idle(60)
    assert params_of(app) == app.current_values()


def test_latest_worker_never_publishes_stale_results():
    shown: list[int] = []
    lock = threading.Lock()

    def job(gen: int, request: float) -> None:
        time.sleep(request)
        with lock:
            if not shown or gen > shown[-1]:
                shown.append(gen)

    worker = LatestWorker("test", job)
    try:
        gens = [worker.submit(0.002 * (k % 3)) for k in range(40)]
        assert worker.wait_idle(10)
        assert shown == sorted(shown)
        assert shown[-1] == gens[-1]
        assert len(shown) < 40
        assert worker.is_stale(gens[-2]) and not worker.is_stale(gens[-1])
    finally:
        worker.stop()


def test_unplannable_parameters_keep_the_last_good_plan(app):
    app.controls.step.value = 20.0  # coarse: a quick plan and robot wave
    assert app.wait_idle(30)
    good = app.plan
    assert good.params.step_mm == 20.0
    app.controls.width.value = 10.0  # step > width: ScanParams refuses
    assert app.wait_idle(30)
    assert app.plan is good
    assert "cannot plan" in app.status_text and "scan step 20 mm is larger than the scan width" in app.status_text
    assert "scan step" in app.last_error
    assert "cannot accept" in app.controls.accept_info.content and app.controls.accept.disabled
    assert not app.accept()  # the plan shown is not the plan of the controls
    assert "scan step 20 mm" in app.notifications[-1].body
    app.controls.width.value = 40.0
    assert app.wait_idle(30)
    assert app.plan.params.step_mm == 20.0 and app.plan.params.scan_width_mm == 40.0
    assert "planned in" in app.status_text


def test_depth_of_field_against_standoff_is_refused(app):
    app.controls.depth.value = 250.0
    assert app.wait_idle(30)
    good = app.plan
    app.controls.standoff.value = 100.0  # h >= 2H
    assert app.wait_idle(30)
    assert "cannot plan" in app.status_text and "twice the best distance" in app.status_text
    assert app.plan is good and app.plan.params.standoff_mm == 240.0


# ------------------------------------------------------------------------------------------ parts


def test_benchmark_dropdown_switches_part(app):
    app.controls.part.value = "rotary"
    assert app.wait_idle(30)
    assert app.plan.part.name == "rotary" and app.part_ref.kind == "benchmark"
    assert "rotary" in app.controls.part_info.content


def test_good_upload_replans(app):
    assert app.load_upload("rotary.stl", ROTARY_STL.read_bytes())
    assert app.wait_idle(30)
    assert app.plan.part.name == "rotary"
    assert app.part_ref.kind == "upload" and app.part_ref.sha1
    assert app.controls.part.value == "upload: rotary.stl"
    assert app.notifications[-1].title == "Part loaded"
    # Back to a benchmark and to the upload again through the dropdown.
    app.controls.part.value = "freeform"
    assert app.wait_idle(30) and app.plan.part.name == "freeform"
    app.controls.part.value = "upload: rotary.stl"
    assert app.wait_idle(30) and app.plan.part.name == "rotary"


def test_step_upload_plans_with_faces_and_colours_by_face_type(app):
    from workbench.cad.faces import face_type_colours
    from workbench.ui.controls import FACE_TYPE_CHOICE

    data = block_step("INCH")
    assert FACE_TYPE_CHOICE not in app.controls.colour_mode.options  # the airfoil is a mesh: no faces
    assert app.load_upload("block.step", data)
    assert app.wait_idle(60)
    part = app.plan.part
    assert part.name == "block" and part.brep is not None and part.units == "in"
    assert np.allclose(part.extents_mm, [120, 80, 30], atol=1e-6)
    assert app.plan.mesh.face_id is not None and face_type_colours(part).shape == (part.facet_count, 3)
    info = app.controls.part_info.content
    assert "(upload, in)" in info and "STEP: unit inch from the file" in info and "B-rep faces (" in info
    # Colour by face type: the part's triangles by their face's type, the hole wall and the blends marked.
    assert FACE_TYPE_CHOICE in app.controls.colour_mode.options
    app.controls.colour_mode.value = FACE_TYPE_CHOICE
    assert app.controls.colour_by() == "face"
    sent = app.scene.sent_mesh
    assert len(sent.triangles) == part.facet_count
    faces = np.asarray(part.brep.face_id)
    hole = np.all(sent.colours == draw.HOLE_WALL_COLOUR, axis=1)
    blend = np.all(sent.colours == draw.BLEND_COLOUR, axis=1)
    assert hole.any() and blend.any() and len(np.unique(faces[hole])) == 1 and len(np.unique(faces[blend])) == 4
    plain = ~(hole | blend)
    assert np.array_equal(sent.colours[plain], face_type_colours(part)[plain])
    legend = app.controls.legend.content
    assert "Colours by B-rep face type" in legend and "plane (6 faces)" in legend
    assert "hole wall: too deep to see to its bottom (1 cylinder face)" in legend
    assert "blend: fillet, round or chamfer (4 cylinder faces)" in legend and "not scanned" not in legend
    session = app.save_session()
    assert json.loads(session)["colour_by"] == "face"
    # A mesh part has no faces: the mode is not offered and the part is coloured by region.
    app.controls.part.value = "rotary"
    assert app.wait_idle(30) and app.plan.part.name == "rotary"
    assert FACE_TYPE_CHOICE not in app.controls.colour_mode.options and app.controls.colour_by() == "region"
    assert "Colours by region" in app.controls.legend.content
    # The session brings the STEP part back, coloured by face type.
    assert app.load_session(session) and app.wait_idle(60)
    assert app.plan.part.brep is not None and app.controls.colour_mode.value == FACE_TYPE_CHOICE
    assert "Colours by B-rep face type" in app.controls.legend.content


@pytest.mark.parametrize(
    "name, content, why",
    [
        ("bad.stl", b"this is a text file, not a mesh\n", "holds no facets"),
        ("empty.stl", b"", "empty"),
        ("broken.stl", ROTARY_STL.read_bytes()[:1000], "holds no facets"),
        ("part.step", b"ISO-10303-21;", "names no FILE_SCHEMA"),  # STEP goes to the CAD reader
        ("part.dxf", b"0\nSECTION\n", "unsupported file type"),
    ],
)
def test_bad_upload_notifies_and_keeps_the_plan(app, name, content, why):
    plan, part = app.plan, app.part
    assert not app.load_upload(name, content)
    assert app.wait_idle(30)
    note = app.notifications[-1]
    assert note.error and note.title == "Upload refused" and why in note.body
    assert app.plan is plan and app.part is part


def test_upload_size_limit(make_app):
    app = make_app(max_upload_mb=0.05)  # rotary.stl is 120 kB
    plan = app.plan
    assert not app.load_upload("rotary.stl", ROTARY_STL.read_bytes())
    note = app.notifications[-1]
    assert note.title == "Upload refused" and "the limit is 0.05 MB" in note.body
    assert app.plan is plan
    assert "max 0.05 MB" in app.controls.upload.label


def test_units_apply_to_uploads(make_app):
    app = make_app(robot=False)  # a 12.7 m part is far out of reach: the robot stages would only be slow
    assert app.load_upload("rotary.stl", ROTARY_STL.read_bytes())
    assert app.wait_idle(30)
    extent_mm = float(app.plan.part.extents_mm.max())
    app.controls.units.value = "in"
    assert app.wait_idle(120)
    assert app.part.units == "in"
    assert float(app.part.extents_mm.max()) == pytest.approx(25.4 * extent_mm, rel=1e-6)
    # 12.7 m across: planned in inches, or (if refining to the scan width is refused) the mm plan stays.
    if app.plan.part.units == "mm":
        assert "cannot plan" in app.status_text
    else:
        assert app.plan.part.units == "in" and float(app.plan.part.extents_mm.max()) == pytest.approx(25.4 * extent_mm)
    app.controls.units.value = "mm"
    assert app.wait_idle(60)
    assert app.plan.part.units == "mm" and "planned in" in app.status_text


# ------------------------------------------------------------------------------------------ export


def test_accept_and_export_gating(app):
    assert app.export("csv") is None
    assert app.notifications[-1].title == "Nothing to export"
    c = app.controls
    assert c.export_csv.disabled and c.export_json.disabled and c.export_mod.disabled and c.export_zip.disabled
    assert not c.accept.disabled  # the robot wave has finished

    c.accept.value = True  # a click
    assert app.accepted_plan is app.plan and app.accepted_program is app.program
    files, notes = program_files(app.plan, app.program, placement=app.state.placement_record())
    assert app.export_files == (files, notes) and notes == []
    assert not c.export_csv.disabled and not c.export_json.disabled and not c.export_mod.disabled
    c.export_csv.value = True
    name, data = app.downloads[-1]
    assert name == "program.csv" and data.decode() == files["program.csv"]
    assert data.decode().splitlines()[0] == ",".join(ROBOT_CSV_COLUMNS)
    c.export_json.value = True
    name, data = app.downloads[-1]
    assert name == "plan.json" and data.decode() == files["plan.json"]
    assert json.loads(data)["robot"]["reachable_fraction"] == 1.0
    c.export_mod.value = True
    name, data = app.downloads[-1]  # the program module and its data module (tool, work object)
    assert name == "program_mod.zip"
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        mods = {n: z.read(n).decode() for n in z.namelist()}
    assert mods == {k: v for k, v in files.items() if k.endswith(".mod")} and set(mods) == {"program.mod", "program_data.mod", "program_log.mod"}
    c.export_zip.value = True
    name, data = app.downloads[-1]
    assert name == "airfoil_program.zip"
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        assert {n: z.read(n).decode() for n in z.namelist()} == files

    c.theta_t.value = 45.0  # any new plan clears the acceptance
    assert app.wait_idle(30)
    assert app.accepted_plan is None and app.accepted_program is None
    assert c.export_csv.disabled and c.export_json.disabled and c.export_mod.disabled
    assert app.export("json") is None
    assert app.accept()
    app.set_placement(y_mm=50.0)  # so does a new placement
    assert app.accepted_plan is None and c.export_csv.disabled
    assert app.wait_idle(30) and app.accept()


def test_accept_waits_for_the_robot_wave(make_app):
    gate = threading.Event()
    cell = load_cell()

    def slow_robot(plan, T_base_part, cancelled):
        gate.wait(30)
        return run_robot_stages(plan, cell, T_base_part=T_base_part)

    app = make_app(robot_stage=slow_robot, wait=False)
    assert app.waves.plan_worker.wait_idle(30) and app.plan is not None
    deadline = time.monotonic() + 10
    while app.controls.accept.disabled is False and time.monotonic() < deadline:
        time.sleep(0.02)
    assert app.controls.accept.disabled
    assert "robot stages running" in app.controls.accept_info.content
    assert "robot stages running" in app.controls.summary.content and "robot stages running" in app.status_text
    assert not app.accept()
    assert "still running" in app.notifications[-1].body
    gate.set()
    assert app.wait_idle(30)
    assert not app.controls.accept.disabled and app.accept()


def test_exported_files_equal_the_cli_outputs_for_the_same_inputs(make_app, tmp_path):
    """Same part, parameters and placement: the browser's downloads are the CLI's files (plan.json up
    to the planning times, which are measured)."""
    from workbench.cli import main

    app = make_app("rotary")
    app.controls.theta_t.value = 35.0
    app.set_placement(x_mm=1500.0, y_mm=100.0, z_mm=600.0, rz_deg=20.0)
    assert app.wait_idle(30) and app.accept()
    got = {}
    for what in ("csv", "json"):
        data = app.export(what)
        got[app.downloads[-1][0]] = data.decode()
    with zipfile.ZipFile(io.BytesIO(app.export("mod"))) as z:
        got.update({n: z.read(n).decode() for n in z.namelist()})
    assert set(got) == {"program.mod", "program_data.mod", "program_log.mod", "program.csv", "plan.json"}
    # The same program objects give the same files...
    files, _ = program_files(app.accepted_plan, app.accepted_program, placement=app.state.placement_record())
    assert all(got[k] == files[k] for k in got)
    assert json.loads(got["plan.json"])["placement"]["mode"] == "user"
    # ... and so does a fresh run of the CLI.
    placement = app.placement
    T = placement.T_base_part
    assert np.allclose(T[:3, 3], [1500.0, 100.0, 600.0])
    out = tmp_path / "cli"
    code = main(["plan", "rotary", "--theta", "35", "--out", str(out),
                 "--placement", f"{placement.x_mm},{placement.y_mm},{placement.z_mm},0,0,{placement.rz_deg}"])
    assert code == 0
    assert (out / "program.csv").read_text() == got["program.csv"]
    assert (out / "program.mod").read_text() == got["program.mod"]
    assert (out / "program_data.mod").read_text() == got["program_data.mod"]
    cli_json, ui_json = json.loads((out / "plan.json").read_text()), json.loads(got["plan.json"])
    cli_json.pop("timings_ms"), ui_json.pop("timings_ms")
    assert cli_json == ui_json


# ------------------------------------------------------------------------------------------ sessions


def test_session_round_trip(make_app):
    a = make_app()
    assert a.load_upload("rotary.stl", ROTARY_STL.read_bytes())
    a.controls.theta_t.value = 35.0
    a.controls.step.value = 2.5
    a.controls.rate.value = 300.0
    a.controls.colour_mode.value = "depth layer"
    assert a.wait_idle(30)
    data = a.save_session()
    assert a.downloads[-1][0] == "workbench-session.json"
    doc = json.loads(data)
    assert doc["part"]["kind"] == "upload" and doc["part"]["name"] == "rotary.stl" and len(doc["part"]["sha1"]) == 40
    assert doc["params"]["theta_t_deg"] == 35.0 and doc["units"] == "mm"
    assert doc["placement"] == {"x_mm": 1600.0, "y_mm": 0.0, "z_mm": 600.0, "rz_deg": 0.0}
    a.set_placement(x_mm=1700.0, rz_deg=15.0)
    data = a.save_session()
    assert json.loads(data)["placement"] == {"x_mm": 1700.0, "y_mm": 0.0, "z_mm": 600.0, "rz_deg": 15.0}

    # Back in the same server after other changes: everything restored.
    a.controls.part.value = "airfoil"
    a.controls.theta_t.value = 60.0
    a.set_placement(x_mm=1600.0, rz_deg=0.0)
    assert a.wait_idle(30)
    assert a.load_session(data)
    assert a.wait_idle(30)
    assert a.plan.part.name == "rotary"
    assert a.placement.values() == {"x_mm": 1700.0, "y_mm": 0.0, "z_mm": 600.0, "rz_deg": 15.0}
    assert a.controls.place_x.value == 1700.0 and a.controls.place_rz.value == 15.0
    assert a.robot_result.placement == a.placement and a.program.T_base_part[0, 3] == 1700.0
    assert params_of(a) == {"theta_t_deg": 35.0, "scan_width_mm": 100.0, "depth_of_field_mm": 100.0,
                            "standoff_mm": 240.0, "step_mm": 2.5, "rate_hz": 300.0, "min_region_mm2": 0.0,
                            "skip_facets": (), "only_facets": (), "scanner_housing": ()}
    assert a.controls.colour_mode.value == "depth layer"

    # A fresh server never saw that upload: the session embeds it (compressed), so it loads there too.
    assert "embedded" in json.loads(data)["part"]
    b = make_app()
    assert b.load_session(data) and b.wait_idle(30)
    assert b.plan.params.step_mm == 2.5 and b.plan.part.name == "rotary"
    assert b.plan.part.key == a.plan.part.key and b.part_ref.kind == "upload"
    # Without the embedded part (an older session), a clear notification and nothing changes.
    doc = json.loads(data)
    del doc["part"]["embedded"]
    c = make_app()
    plan = c.plan
    assert not c.load_session(json.dumps(doc))
    note = c.notifications[-1]
    assert note.title == "Session not loaded" and "upload the same file again" in note.body
    assert c.plan is plan and c.controls.theta_t.value == 30.0
    # A damaged embedded part is refused with its reason.
    doc["part"]["embedded"] = {"encoding": "zlib+base64", "data": "bm90IHpsaWI="}
    assert not c.load_session(json.dumps(doc))
    assert "damaged" in c.notifications[-1].body


def test_benchmark_session_and_bad_session_files(app):
    app.controls.part.value = "freeform"
    app.controls.depth.value = 150.0
    assert app.wait_idle(30)
    data = app.save_session()
    app.controls.part.value = "airfoil"
    assert app.wait_idle(30)
    assert app.load_session(data) and app.wait_idle(30)
    assert app.plan.part.name == "freeform" and app.plan.params.depth_of_field_mm == 150.0

    plan = app.plan
    doc = json.loads(data)
    doc["params"]["theta_t_deg"] = 3.0
    for bad, why in [
        (b"{not json", "not valid JSON"),
        (b'{"a": 1}', "not a workbench session"),
        (json.dumps(doc).encode(), "outside the slider range"),
        (json.dumps({**json.loads(data), "placement": {"x_mm": 1.0}}).encode(), "placement y_mm must be a finite number"),
        (json.dumps({**json.loads(data), "placement": {"x_mm": 9e9, "y_mm": 0, "z_mm": 0, "rz_deg": 0}}).encode(),
         "outside the range"),
        (b"\xff\xfe\x00", "not text"),
    ]:
        assert not app.load_session(bad)
        assert app.notifications[-1].title == "Session not loaded" and why in app.notifications[-1].body
    assert app.plan is plan
    with pytest.raises(SessionError):
        session_from_json(b"[]")


# ------------------------------------------------------------------------------------------ display


def test_colour_toggle_and_visibility(app):
    app.controls.part.value = "rotary"
    assert app.wait_idle(30)
    app.controls.colour_mode.value = "depth layer"
    assert "Colours by layer" in app.controls.legend.content
    assert "region 1" in app.controls.legend.content  # rotary: 2 regions, one layer each
    app.controls.show_viewpoints.value = False
    assert app.scene.handles["/part/viewpoints"].visible is False
    app.controls.theta_t.value = 50.0  # new nodes keep the flags
    assert app.wait_idle(30)
    assert app.scene.handles["/part/viewpoints"].visible is False
    app.controls.show_robot.value = False
    assert app.scene.robot_root.visible is False
    app.controls.show_cell.value = False
    assert app.scene.handles["/cell/table"].visible is False
    app.controls.colour_mode.value = "region"
    assert "Colours by region" in app.controls.legend.content


def test_scene_is_batched(app):
    names = set(app.scene.handles)
    assert {"/part/mesh", "/part/axes", "/part/axis_tips", "/part/rectangles", "/part/lines",
            "/part/direction_marks", "/part/viewpoints", "/part/moves", "/scanner/fan", "/cell/table",
            "/part/current_region"} <= names
    assert len(names) <= 16  # one node per kind, never one per line
    lines = draw.scan_lines(app.plan)
    assert len(lines.segments) == sum(ll.count for ll in app.plan.lines)  # straight lines merge to one piece
    assert len(lines.run_start) == len(lines.segments)


def test_animation_follows_the_ik_solution(app):
    tl = app.animator.robot_timeline
    prog = app.program
    assert tl is not None and app.animator.active_timeline() is tl
    # The robot's timeline is the program's cycle time (every pose exported here).
    assert tl.duration_s == pytest.approx(prog.timing["cycle_s"], abs=2e-3)
    assert tl.duration_s > app.plan.scan_time_s
    assert app.controls.time.max >= tl.duration_s
    robot = RobotModel.from_cell(app.cell)
    for t in (0.0, 10.0, 0.5 * tl.duration_s):
        app.controls.time.value = t
        pose = tl.pose_at(t)
        assert not pose.held
        np.testing.assert_allclose(app.scene.shown_q, pose.q)
        # The scanner hangs at the flange: FK of the shown joints, then the hand-eye transform.
        T = robot.fk(pose.q) @ app.cell.T_flange_scanner
        np.testing.assert_allclose(app.scene.scanner.position, T[:3, 3], atol=1e-6)
        assert app.animator.highlight_run == pose.run
    # At a pose's time the joints are that pose's IK solution, and the scanner is on the plan's pose.
    i = len(prog) // 3
    app.controls.time.value = float(tl.times[i])
    pose = tl.pose_at(float(tl.times[i]))
    np.testing.assert_allclose(pose.q, prog.q[i], atol=1e-6)
    T_world = app.placement.T_base_part @ prog.T_part_scanner[i]
    np.testing.assert_allclose(app.scene.scanner.position, T_world[:3, 3], atol=0.05)  # IK tolerance
    assert "layer" in app.controls.pose_info.content and "unreachable" not in app.controls.pose_info.content
    app.controls.speed.value = 10.0
    app.controls.play.value = True
    time.sleep(0.5)
    app.controls.play.value = False
    assert app.controls.time.value > float(tl.times[i]) + 0.5


def test_urdf_drawn_in_mm_with_the_model_joint_order():
    cell = load_cell()
    robot = RobotModel.from_cell(cell)
    urdf = urdf_in_mm(cell.urdf_path)
    order = joint_order(urdf.actuated_joint_names, robot.joint_names)
    q = np.array([0.3, -0.2, 0.4, 1.0, -0.5, 0.7])
    urdf.update_cfg(q[order])
    np.testing.assert_allclose(urdf.get_transform(cell.tool_frame, "base_link"), robot.fk(q), atol=1e-6)
    assert float(np.max(urdf.scene.bounds[1] - urdf.scene.bounds[0])) > 1000.0  # millimetres
    with pytest.raises(ValueError):
        joint_order(("a", "b"), ("a", "c"))


def test_placement_round_trip():
    T = load_cell().T_base_part
    p = Placement.from_pose(T)
    np.testing.assert_allclose(p.T_base_part, T, atol=1e-12)
    q = p.with_values({"x_mm": 1000.0, "y_mm": -200.0, "z_mm": 500.0, "rz_deg": 90.0})
    np.testing.assert_allclose(q.T_base_part[:3, 3], [1000.0, -200.0, 500.0])
    np.testing.assert_allclose(q.T_base_part[:3, 0], [0.0, 1.0, 0.0], atol=1e-12)
    assert Placement.from_pose(q.T_base_part).values() == pytest.approx(q.values())


def test_timeline_follows_the_path(app):
    plan = app.plan
    tl = Timeline(plan)
    path = plan.path
    # At each pose's time the scanner is at that pose.
    for i in (0, 1, len(path.positions) // 2, len(path.positions) - 1):
        p = tl.pose_at(float(tl.times[i]))
        np.testing.assert_allclose(p.position, path.positions[i], atol=1e-9)
    # Scan time is the scan length at the scan speed.
    scanning = draw.scanning_mask(plan)
    assert float(tl.dt[scanning].sum()) == pytest.approx(plan.scan_time_s, rel=1e-9)


def test_laser_fan_geometry():
    segs, _ = draw.laser_fan(100.0, 240.0, 100.0)
    line_at_h = segs[2]
    np.testing.assert_allclose(line_at_h[:, 2], 240.0)
    assert float(np.linalg.norm(line_at_h[1] - line_at_h[0])) == pytest.approx(100.0)  # w wide at H
    # The two fan edges run from the scanner origin to the line ends at H.
    np.testing.assert_allclose(segs[0], [[0, 0, 0], line_at_h[0]])
    np.testing.assert_allclose(segs[1], [[0, 0, 0], line_at_h[1]])
    # The window: near and far lines at H -/+ h/2, on the fan.
    np.testing.assert_allclose(segs[3][:, 2], 190.0)
    np.testing.assert_allclose(segs[4][:, 2], 290.0)
    assert float(np.linalg.norm(segs[4][1] - segs[4][0])) == pytest.approx(100.0 * 290.0 / 240.0)


# ------------------------------------------------------------------------------------------ robot wave


def test_robot_wave_completes_with_reachability_and_cycle_time(app):
    prog, result = app.program, app.robot_result
    assert prog is not None and result.error is None
    assert prog.reachable_fraction == 1.0 and len(prog) == len(app.plan.path.kind) + 2 * prog.counts["lines"]  # run-in/out
    summary = app.controls.summary.content
    assert "| reached | 100.0% of" in summary and "(0 unreachable)" in summary
    assert f"| cycle time | {prog.timing['cycle_s']:.1f} s (scan {prog.timing['scan_s']:.1f} s" in summary
    assert "| collisions | 0 poses, 0 moves |" in summary and "| path updates | 0 |" in summary
    assert "robot stages" in app.status_text and "running" not in app.status_text
    assert "ABB IRB 6640" in app.controls.robot_info.content
    assert "/part/problems" not in app.scene.handles  # nothing to draw in red
    assert not app.controls.progress.visible


def test_placement_change_reruns_only_the_robot_stages(app):
    plan, gen, program = app.plan, app.plan_generation, app.program
    published = len(app.latencies_ms)
    app.controls.place_x.value = 1500.0
    app.controls.place_rz.value = 30.0
    assert app.wait_idle(30)
    assert app.plan is plan and app.plan_generation == gen and len(app.latencies_ms) == published  # no re-plan
    assert app.program is not program and app.robot_result.placement == app.placement
    T = app.placement.T_base_part
    np.testing.assert_allclose(app.program.T_base_part, T)
    np.testing.assert_allclose(T[:3, 3], [1500.0, 0.0, 600.0])
    np.testing.assert_allclose(app.scene.part_node.position, T[:3, 3])  # the part node moved
    np.testing.assert_allclose(app.scene.part_node.wxyz, [np.cos(np.radians(15)), 0, 0, np.sin(np.radians(15))], atol=1e-9)
    assert "x 1500, y 0, z 600 mm, rotated 30 deg" in app.controls.placement_info.content
    app.controls.place_reset.value = True  # back to the cell's placement
    assert app.wait_idle(30)
    assert app.placement == app.default_placement and app.plan is plan


def test_out_of_reach_placement_shows_the_problem_and_exports_without_rapid(app):
    app.controls.place_x.value = 5000.0
    assert app.wait_idle(30)
    prog = app.program
    assert prog.reachable_fraction == 0.0
    summary = app.controls.summary.content
    assert "| reached | 0.0% of" in summary and "out of the robot's reach at this placement" in summary
    assert "**Problems**" in summary and "unreachable (out of reach)" in summary
    assert "/part/problems" in app.scene.handles  # the poses in red (one node)
    # The animation says so; the robot holds (no reachable pose at all: it stays where it was).
    app.controls.time.value = 5.0
    assert "unreachable" in app.controls.pose_info.content
    assert app.animator.housing_red
    # Export still works, without a RAPID module, and says why.
    assert app.accept()
    files, notes = app.export_files
    assert set(files) == {"plan.json", "program.csv"} and notes == program_files(app.plan, prog)[1]
    assert "RAPID not written" in notes[0] and "RAPID not written" in app.controls.accept_info.content
    assert app.controls.export_mod.disabled and not app.controls.export_csv.disabled
    assert app.export("mod") is None and app.notifications[-1].title == "No RAPID program"
    assert app.export("csv").decode() == files["program.csv"]
    rows = files["program.csv"].splitlines()
    assert rows[0] == ",".join(ROBOT_CSV_COLUMNS) and len(rows) == len(prog) + 1


def test_partly_reachable_placement_holds_the_last_reachable_configuration(app):
    app.controls.step.value = 5.0  # fewer poses: the robot stages' repairs of a partly reachable path are slow
    app.controls.place_x.value = 2600.0  # the far lines leave the 2.80 m reach
    assert app.wait_idle(120)
    prog, tl = app.program, app.animator.robot_timeline
    assert 0.0 < prog.reachable_fraction < 1.0
    bad = np.flatnonzero(~prog.reachable)
    i = int(bad[len(bad) // 2])
    app.controls.time.value = float(tl.times[i])
    pose = tl.pose_at(float(tl.times[i]))
    assert pose.held
    last = int(np.flatnonzero(prog.reachable[: i + 1])[-1]) if prog.reachable[: i + 1].any() else None
    if last is not None:
        np.testing.assert_allclose(app.scene.shown_q, prog.q[last])
    assert "robot holds its last reachable configuration" in app.controls.pose_info.content
    marks = draw.problem_marks(prog)
    assert len(marks) >= 3 * len(bad)  # a cross per problem pose (and links along lines)
    # The lines another set-up runs are no problem of this one: their poses are not marked.
    scan_bad = bad[(prog.kind[bad] == 1) & (prog.line[bad] >= 0)]
    key = (int(prog.layer[scan_bad[0]]), int(prog.line[scan_bad[0]]))
    on_line = int(np.sum((prog.layer[bad] == key[0]) & (prog.line[bad] == key[1])))
    less = draw.problem_marks(prog, elsewhere=frozenset({key}))
    assert len(marks) - len(less) >= 3 * on_line  # its crosses, links, and its layer's moves
    others = np.flatnonzero((prog.layer[bad] != key[0]) & ~prog.reachable[bad])
    assert len(less) >= 3 * len(others)  # every other problem pose keeps its cross


def test_robot_wave_follows_and_is_superseded(make_app):
    runs: list[tuple[float, float]] = []
    cell = load_cell()

    def recording_robot(plan, T_base_part, cancelled):
        time.sleep(0.05)
        runs.append((plan.params.theta_t_deg, float(T_base_part[0, 3])))
        return run_robot_stages(plan, cell, T_base_part=T_base_part)

    app = make_app("rotary", robot_stage=recording_robot)
    assert runs == [(30.0, 1600.0)]
    for v in range(31, 41):
        app.controls.theta_t.value = float(v)
    for x in (1500.0, 1510.0, 1520.0):
        app.controls.place_x.value = x
    assert app.wait_idle(60)
    assert runs[-1] == (40.0, 1520.0)
    assert len(runs) < 1 + 10 + 3  # superseded waves are skipped
    assert app.program.T_base_part[0, 3] == 1520.0 and app.robot_result.plan_generation == app.plan_generation
    assert app.accept()


def test_robot_stage_failure_is_reported_and_export_keeps_the_core_files(make_app):
    from workbench.robot.errors import RobotError

    def failing(plan, T_base_part, cancelled):
        raise RobotError("no robot today")

    app = make_app("rotary", robot_stage=failing)
    assert "robot stages failed: no robot today" in app.controls.summary.content
    assert app.accept()
    files, notes = app.export_files
    assert set(files) == {"plan.json", "program.csv"} and "no robot today" in notes[0]
    assert app.errors == []


def test_geometry_only_app(make_app):
    app = make_app("rotary", robot=False)
    assert app.program is None and "robot stages off" in app.controls.summary.content
    assert app.scene.urdf_vis is None
    assert app.accept()
    assert app.export_files == program_files(app.plan, None)


# ------------------------------------------------------------------------------------------ misc


def test_planning_core_does_not_import_viser():
    code = (
        "import sys, workbench.plan.pipeline, workbench.export.report, workbench.ui, workbench.ui.draw, "
        "workbench.ui.worker, workbench.ui.session, workbench.ui.cellscene, workbench.ui.state, workbench.ui.waves, "
        "workbench.ui.library, workbench.ui.panels, workbench.ui.timeline; "
        "assert 'viser' not in sys.modules, 'viser imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_measure_replan_latency_reports_medians():
    from workbench.bench.browser import measure_replan_latency

    r = measure_replan_latency("rotary", n=3)
    assert r["n"] == 3 and r["errors"] == []
    assert 0 < r["median_ms"] < 5000
    assert r["median_plan_ms"] >= 0
    assert r["median_robot_wave_ms"] > 0
    if r["median_wire_bytes"] is not None:
        assert r["median_wire_bytes"] > 1000
        assert r["median_wire_bytes_with_robot"] > r["median_wire_bytes"]


def test_measure_replan_latency_plans_with_the_method_given():
    from workbench.bench.browser import measure_replan_latency

    r = measure_replan_latency("rotary", n=2, slider="step", robot=False, method="views")
    assert r["method"] == "views" and r["n"] == 2 and r["errors"] == []
    assert 0 < r["median_ms"] < 10000 and r["median_plan_ms"] > 0


def test_serve_prints_the_real_url(capsys):
    from ui_support import free_port

    from workbench.ui.app import serve

    port = free_port()
    app = serve(None, port=port, block=False)
    try:
        out = capsys.readouterr().out
        assert f"http://127.0.0.1:{app.port}" in out and app.part.name == "airfoil"
        assert app.wait_idle(30)
    finally:
        app.stop()


# ------------------------------------------------------------------------------------------ simulation


def test_simulated_coverage_view_and_cloud(make_app):
    from workbench.sim.coverage import REASONS, measure_coverage
    from workbench.sim.scanner import simulate_program

    app = make_app("rotary")
    c = app.controls
    c.step.value = 4.0  # fewer profiles: a quicker simulation
    assert app.wait_idle(60)
    assert app.coverage is None and "/cloud" not in app.scene.handles
    assert "| coverage | not simulated" in c.summary.content
    c.simulate.value = True  # a click: runs off the callback thread
    assert app.wait_idle(120)
    cov, result = app.coverage, app.sim_result
    assert cov is not None and result.error is None, result
    # The % is that of the simulator and coverage modules on the same plan and program.
    scan = simulate_program(app.program, app.plan.mesh, params=app.plan.params)
    expected = measure_coverage(app.plan, scan, app.program)
    assert cov.overall == pytest.approx(expected.overall, abs=1e-12)
    assert 0.5 < cov.overall <= 1.0
    assert f"| coverage | {100 * expected.overall:.1f}% of the scannable area" in c.summary.content
    assert f"Coverage {100 * expected.overall:.1f}%" in c.sim_info.content
    # The part is coloured by coverage (measured green, unmeasured by reason, excluded grey).
    assert "Colours by coverage" in c.legend.content
    code = draw.coverage_facet_codes(cov)
    table = np.array([draw.COVERAGE_COLOURS[r] for r in REASONS] + [draw.EXCLUDED_GREY], dtype=np.uint8)
    np.testing.assert_array_equal(app.scene.sent_mesh.colours, table[np.where(code >= 0, code, len(REASONS))])
    assert (code == 0).sum() > 0.5 * (code >= 0).sum()
    # The cloud: base-frame points (on the part at its placement), at most 200k.
    cloud = app.scene.handles["/cloud"]
    assert 0 < len(cloud.points) <= draw.DISPLAY_CLOUD_LIMIT and result.cloud_points >= len(cloud.points)
    part_pts = scan.points_part()
    T = app.placement.T_base_part
    expected_base = part_pts @ T[:3, :3].T + T[:3, 3]
    np.testing.assert_allclose(cloud.points[:50], expected_base[:: result.cloud_stride][:50], atol=0.1)  # IK tolerance
    c.show_cloud.value = False
    assert cloud.visible is False
    c.show_coverage.value = False  # back to region colours, the coverage stays in the summary
    assert "Colours by region" in c.legend.content and "| coverage |" in c.summary.content
    c.show_coverage.value = True
    assert "Colours by coverage" in c.legend.content

    # A new plan clears the stale view.
    c.theta_t.value = 35.0
    assert app.wait_idle(60)
    assert app.coverage is None and "/cloud" not in app.scene.handles
    assert "Colours by region" in c.legend.content and "| coverage | not simulated" in c.summary.content
    assert "not simulated" in c.sim_info.content
    # So does a new placement.
    assert app.simulate() and app.wait_idle(120) and app.coverage is not None
    app.set_placement(y_mm=40.0)
    assert app.coverage is None and "/cloud" not in app.scene.handles and "Colours by region" in c.legend.content
    assert app.wait_idle(60)


def test_simulation_needs_a_robot_program_and_is_superseded(make_app):
    app = make_app("rotary", robot=False)
    assert not app.simulate()
    assert app.notifications[-1].title == "Not simulated" and "robot stages are off" in app.notifications[-1].body
    app2 = make_app("rotary")
    app2.controls.step.value = 4.0
    assert app2.wait_idle(60) and app2.simulate()
    app2.controls.theta_t.value = 36.0  # while it runs: its result must not be shown for the new plan
    assert app2.wait_idle(120)
    assert app2.plan.params.theta_t_deg == 36.0 and app2.coverage is None and "/cloud" not in app2._handles


def test_method_dropdown_replans_with_the_chosen_planner(make_app):
    from workbench.plan.alternatives import METHODS, plan

    app = make_app("rotary", robot=False)
    assert tuple(app.controls.method.options) == METHODS and app.plan.method == "views"  # the default planner
    views = app.plan
    app.controls.method.value = "box"
    assert app.wait_idle(60)
    assert app.plan.method == "box" and "| method | box |" in app.controls.summary.content
    expected = plan(app.part, app.plan.params, "box")
    assert app.plan.path.path_length_mm == pytest.approx(expected.path.path_length_mm)
    doc = json.loads(app.save_session())
    assert doc["method"] == "box"
    app.controls.method.value = "views"
    assert app.wait_idle(60)
    assert app.plan.method == "views" and app.plan.segmentation is views.segmentation  # the cache again
    app.controls.method.value = "article"
    assert app.wait_idle(60)
    assert app.plan.method == "article" and "| method | article |" in app.controls.summary.content
    assert app.load_session(json.dumps(doc)) and app.wait_idle(60)
    assert app.controls.method.value == "box" and app.plan.method == "box"
    doc["method"] = "magic"
    assert not app.load_session(json.dumps(doc)) and "unknown planning method" in app.notifications[-1].body


def test_a_custom_cell_scanner_housing_reaches_the_planner(make_app):
    cell = load_cell()
    cell = cell.replace(scanner_housing_size_mm=np.array([20.0, 10.0, 10.0]))
    app = make_app(cell=cell, robot=False)
    housing = app.plan.params.scanner_housing
    assert housing[:3] == (20.0, 10.0, 10.0) and app.plan.housing is not None
    assert make_app(robot=False).plan.params.scanner_housing == ()  # the shipped scanner: no entry


# ------------------------------------------------------------------------------------ automatic placement


def test_upload_places_the_part_automatically_and_the_button_searches(make_app, tmp_path):
    plate = tmp_path / "plate.stl"
    plate.write_bytes(plate_stl())
    app = make_app(str(plate), cell=far_cell(), default_stage=True, wait=False)
    app.controls.step.value = 8.0
    assert app.wait_idle(120)
    assert app.placement.x_mm < 2800.0  # the first part is placed automatically too
    app.set_placement(x_mm=3300.0)  # a user placement is respected (the search only advises) ...
    assert app.wait_idle(180) and app.placement.x_mm == 3300.0 and app.program.counts["lines_exported"] == 0
    assert app.load_upload("narrow_plate.stl", plate_stl(width=100.0))  # ... until a new part comes
    assert app.wait_idle(120)
    placement = app.placement
    assert placement.x_mm < 3300.0 and placement.z_mm == 600.0  # moved within reach, height kept
    prog = app.program
    assert prog is not None and np.allclose(prog.T_base_part, placement.T_base_part)
    assert prog.counts["lines_exported"] == prog.counts["lines"] > 0
    assert f"| lines exported | {prog.counts['lines']} of {prog.counts['lines']} |" in app.controls.summary.content
    assert app.controls.place_x.value == pytest.approx(placement.x_mm)
    assert "/cell/reach_map" in app._handles and not app.controls.place_progress.visible
    assert "Automatic placement" in app.controls.place_status.content
    assert app.accept()
    doc = json.loads(app.export_files[0]["plan.json"])
    assert doc["placement"]["mode"] == "auto"
    assert np.allclose(doc["frames"]["T_base_part"], placement.T_base_part, atol=1e-6)
    app.set_placement(x_mm=3300.0)
    assert app.wait_idle(180) and app.program.counts["lines_exported"] == 0
    assert app.display.place_automatically()  # the button
    assert app.wait_idle(120) and app.placement.x_mm < 3300.0
    assert app.program.counts["lines_exported"] == app.program.counts["lines"]


def test_automatic_placement_in_set_ups_the_selector_and_the_export(make_app):
    """A machined part one placement cannot scan whole (pocket_block, views method): the automatic
    placement runs the command line's set-ups; the summary and the Placement folder say so in the
    command line's words; the selector shows each set-up (the part moved, its program animated);
    the accepted files are program_files with the set-ups; a user placement is one set-up."""
    from workbench.export.summary import setups_lines
    from workbench.robot.setups import union_counts

    app = make_app("rotary", default_stage=True, wait=False)
    with app._quiet():
        app.controls.method.value = "views"
    assert app.select_benchmark("pocket_block")
    assert app.wait_idle(300)
    result, c = app.robot_result, app.controls
    assert app.plan.part.name == "pocket_block" and app.plan.method == "views" and result.program is not None
    setups = result.setups
    assert len(setups) >= 2 and setups[0].program is result.program
    assert np.allclose(setups[0].T_base_part, app.placement.T_base_part)
    union = union_counts(setups)
    record = app.state.placement_record()
    lines = setups_lines(record)
    runnable = union["lines"] - len(record["lines"].get("no_placement", ()))
    exported = "all" if union["lines_exported"] == runnable else f"{union['lines_exported']} of"
    assert lines[0].startswith(f"{exported} {runnable} runnable scan lines exported in {len(setups)} set-ups")
    assert lines[0] in c.summary.content and lines[0] in c.placement_info.content
    for u in setups:
        assert f"set-up {u.number}: {u.label}, {len(u.lines)} scan lines" in c.summary.content
    # the selector: set-up 1 by default; set-up 2 moves the part and animates its program
    assert c.place_setup.visible and len(c.place_setup.options) == len(setups)
    assert c.place_setup.value == c.place_setup.options[0]
    assert np.allclose(app.scene.part_node.position, setups[0].T_base_part[:3, 3])
    c.place_setup.value = c.place_setup.options[1]
    assert np.allclose(app.scene.part_node.position, setups[1].T_base_part[:3, 3])
    assert not np.allclose(setups[1].T_base_part, setups[0].T_base_part)
    assert app.animator.robot_timeline.program is setups[1].program
    assert c.place_setup.value.startswith(f"set-up 2: {setups[1].label} ({len(setups[1].lines)} line")
    n = setups[1].program.counts  # the lines set-up 2 was given (the ones set-up 1 leaves out), its exported ones
    assert f"| lines exported | {n['lines_exported']} of {n['lines']} (set-up 2 of {len(setups)}) |" in c.summary.content
    assert f"**set-up 2: {setups[1].label}," in c.summary.content  # the set-up shown, in bold
    assert app.placement.values() == Placement.from_pose(setups[0].T_base_part).values()  # the placement stays
    # the accepted files are the command line's: one RAPID program over every set-up
    assert app.accept()
    files, _ = app.export_files
    expected, _ = program_files(app.plan, result.program, placement=record, setups=setups)
    assert files == expected
    doc = json.loads(files["plan.json"])
    assert len(doc["placement"]["setups"]) == len(setups)
    assert [r["work_object"] for r in doc["placement"]["setups"]][:2] == ["wobjPart", "wobjSetup2"]
    assert app.show_setup(1)
    assert np.allclose(app.scene.part_node.position, setups[0].T_base_part[:3, 3])
    assert app.animator.robot_timeline.program is result.program and app.accepted_program is result.program
    assert not app.show_setup(len(setups) + 1)
    # the simulation runs every set-up (their coverage together, as workbench simulate); the cloud
    # drawn is the set-up shown's, on the part at that placement
    last = setups[-1]
    assert app.show_setup(last.number) and app.simulate() and app.wait_idle(120)
    sim = app.sim_result
    assert sim.setup == last.number - 1 and sim.coverage is not None and sim.cloud is not None
    assert len(sim.setup_rows) == len(setups) and sim.coverage.overall >= max(u["coverage"] for u in sim.setup_rows)
    local = (np.linalg.inv(last.T_base_part) @ np.c_[sim.cloud, np.ones(len(sim.cloud))].T).T[:, :3]
    lo, hi = app.part.vertices.min(axis=0) - 2.0, app.part.vertices.max(axis=0) + 2.0
    assert np.mean(np.all((local >= lo) & (local <= hi), axis=1)) > 0.99
    assert app.show_setup(1) and app.sim_result.setup == 0 and app.sim_result.coverage is sim.coverage
    # a newer plan places the part again, as workbench plan would for it: set-ups for its lines
    c.step.value = 2.0
    assert app.wait_idle(300)
    again, record = app.robot_result, app.state.placement_record()
    assert app.plan.params.step_mm == 2.0 and again.program is app.state.placement_search.program
    assert len(again.setups) >= 2 and np.allclose(again.setups[0].T_base_part, app.placement.T_base_part)
    assert all(not (a.lines & b.lines) for i, a in enumerate(again.setups) for b in again.setups[i + 1:])
    assert record["mode"] == "auto" and len(record["setups"]) == len(again.setups)
    assert setups_lines(record)[0] in c.summary.content and c.place_setup.visible
    assert app.accept()
    files, _ = app.export_files
    assert files == program_files(app.plan, again.program, placement=record, setups=again.setups)[0]
    # a user placement is one set-up, as on the command line
    app.set_placement(x_mm=app.placement.x_mm + 20.0)  # (a partial program: the search advises, the part stays)
    assert app.wait_idle(300)
    assert app.robot_result.setups == () and not c.place_setup.visible
    assert "runnable scan lines exported in" not in c.summary.content
    assert app.accept() and "setups" not in json.loads(app.export_files[0]["plan.json"])
