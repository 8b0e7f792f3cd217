"""The browser's set-ups as the command line's (issues 11 and 15), in-process (no browser): a re-plan
places the part again as `workbench plan` would (the search in the robot wave), the simulation's
coverage is the union over every set-up, and "Skip what is out of reach" skips only what no set-up
reaches."""

from __future__ import annotations

import numpy as np
from ui_support import far_cell, plate_stl

from workbench.robot.placement import place_part
from workbench.robot.setups import SetUp


def _setups_key(setups) -> list[tuple]:
    return [(tuple(np.round(u.T_base_part[:3, 3], 3)), tuple(sorted(u.lines))) for u in setups]


def test_replan_places_the_part_again_as_the_command_line_does(make_app, tmp_path):
    plate = tmp_path / "plate.stl"
    plate.write_bytes(plate_stl())
    cell = far_cell()  # the cell's placement is out of reach: the search moves the part
    app = make_app(str(plate), cell=cell, default_stage=True, wait=False)
    app.controls.step.value = 8.0
    assert app.wait_idle(120)
    first = app.placement
    assert first.x_mm < 2800.0 and app.state.auto_placed is not None
    # A slider re-plan: the robot wave searches again (from the cell's placement, as the command line
    # without --placement), and its result is the command line's for the new plan.
    app.controls.width.value = 60.0
    assert app.wait_idle(180)
    assert app.plan.params.scan_width_mm == 60.0
    result, record = app.robot_result, app.state.placement_record()
    assert result is not None and result.program is app.state.placement_search.program
    assert record["mode"] == "auto" and record["setups_exported"]["lines"] == app.program.counts["lines"]
    program, cli_record, cli_setups = place_part(app.plan, cell, None)
    assert np.allclose(app.placement.T_base_part, program.T_base_part, atol=1e-6)
    assert _setups_key(result.setups) == _setups_key(cli_setups)
    assert record["setups_exported"] == cli_record["setups_exported"]
    assert app.program.counts["lines_exported"] == program.counts["lines_exported"]
    assert "Automatic placement" in app.controls.place_status.content
    # A placement the user gives is kept: a newer plan runs the robot stages there only.
    app.set_placement(x_mm=first.x_mm + 30.0)
    assert app.wait_idle(60) and app.state.auto_placed is None
    app.controls.width.value = 80.0
    assert app.wait_idle(60)
    assert app.placement.x_mm == first.x_mm + 30.0 and app.robot_result.setups == ()
    assert app.state.placement_record()["mode"] == "user"


def test_a_replan_search_is_cancelled_by_a_newer_plan(make_app, tmp_path):
    """Slider moves while the robot wave searches: each newer plan cancels the search of the last
    one; the one shown at the end is the search of the last values."""
    plate = tmp_path / "plate.stl"
    plate.write_bytes(plate_stl())
    app = make_app(str(plate), cell=far_cell(), default_stage=True, wait=False)
    app.controls.step.value = 8.0
    assert app.wait_idle(120)
    for width in (50.0, 70.0, 90.0):
        app.controls.width.value = width
    assert app.wait_idle(180)
    assert app.plan.params.scan_width_mm == 90.0
    assert app.state.placement_search.program is app.program
    assert app.robot_result.plan_generation == app.plan_generation
    assert app.program.counts["lines_exported"] == app.program.counts["lines"]



def _two_setups(app):
    """The plan shown's lines in two set-ups: the first half at the placement shown, the rest with the
    part 40 mm further along x (the robot stages on only those lines at each)."""
    from workbench.robot.cell import load_cell
    from workbench.robot.program import run_robot_stages
    from workbench.robot.setups import exported_lines

    cell = load_cell()
    keys = sorted(exported_lines(app.program))
    assert len(keys) >= 2
    T1 = app.placement.T_base_part
    T2 = T1.copy()
    T2[0, 3] += 40.0
    out = []
    for number, (T, lines) in enumerate(((T1, keys[: len(keys) // 2]), (T2, keys[len(keys) // 2:])), start=1):
        program = run_robot_stages(app.plan, cell, T_base_part=T, only_lines=frozenset(lines))
        assert exported_lines(program) == set(lines)
        out.append(SetUp(number, program, f"set-up at x {T[0, 3]:.0f}", "test"))
    return tuple(out)


def test_simulation_covers_every_set_up_together(make_app, tmp_path):
    """Simulate scan with two set-ups: the coverage is that of both set-ups' profiles together
    (sim/setups.py, as `workbench simulate`), each set-up's own coverage is listed, and the cloud
    drawn is the set-up shown's, on the part at its placement."""
    import dataclasses

    from workbench.sim.coverage import measure_coverage
    from workbench.sim.scanner import LineScanner, RayCaster, simulate_program
    from workbench.sim.setups import simulate_setups

    plate = tmp_path / "plate.stl"
    plate.write_bytes(plate_stl(length=240.0, width=120.0))
    app = make_app(str(plate))
    app.controls.step.value = 8.0
    assert app.wait_idle(120) and app.program is not None
    setups = _two_setups(app)
    with app.state.lock:  # the robot result as the automatic placement delivers one in two set-ups
        r = app.state.robot_result
        app.state.robot_result = dataclasses.replace(r, program=setups[0].program, setups=setups)
    app.display.offer_setups()
    assert app.controls.place_setup.visible
    assert app.simulate() and app.wait_idle(120)
    sim = app.sim_result
    caster, scanner = RayCaster.of(app.plan.mesh), LineScanner.from_params(app.plan.params)
    scan = simulate_program(setups[0].program, caster, scanner)
    alone = measure_coverage(app.plan, scan, setups[0].program, caster=caster)
    union, rows = simulate_setups(app.plan, setups, scan, alone, caster, scanner)
    assert sim.coverage.overall == union.overall and sim.coverage.overall > alone.overall
    assert [u["coverage"] for u in sim.setup_rows] == [u["coverage"] for u in rows]
    assert sim.profiles == sum(u["profiles"] for u in rows)
    assert "all 2 set-ups together" in app.controls.sim_info.content
    assert "all 2 set-ups together" in app.controls.summary.content
    for k, u in enumerate(setups):  # the cloud drawn is the shown set-up's, on the part where it is
        assert app.show_setup(k + 1)
        shown = app.sim_result
        assert shown is not None and shown.setup == k and shown.coverage is sim.coverage and shown.cloud is not None
        local = (np.linalg.inv(u.T_base_part) @ np.c_[shown.cloud, np.ones(len(shown.cloud))].T).T[:, :3]
        lo, hi = app.part.vertices.min(axis=0) - 2.0, app.part.vertices.max(axis=0) + 2.0
        assert np.mean(np.all((local >= lo) & (local <= hi), axis=1)) > 0.99
        assert np.array_equal(app._handles["/cloud"].points, shown.cloud)


def test_skip_what_is_out_of_reach_skips_only_what_no_set_up_reaches(make_app):
    """freeform with the part 600 mm further out: a region goes beyond the arm at set-up 1. A second
    set-up at the cell's placement running those lines reaches them: nothing is skipped; one running
    only some of them leaves the regions of the others to skip."""
    import dataclasses

    from workbench.robot.cell import load_cell
    from workbench.robot.problems import out_of_reach_facets
    from workbench.robot.program import run_robot_stages

    app = make_app("freeform")
    home = app.placement.T_base_part
    app.set_placement(x_mm=app.placement.x_mm + 600.0)
    assert app.wait_idle(120)
    first = app.program
    far = out_of_reach_facets(app.plan, first)
    assert far
    scan = (first.path_index >= 0) & (first.trigger == 1)
    unreached = sorted(set(zip(first.layer[scan & ~first.reachable].tolist(),
                               first.line[scan & ~first.reachable].tolist(), strict=True)))  # fmt: skip
    one = SetUp(1, first, "out there", "test")

    def with_second(lines) -> tuple:
        second = run_robot_stages(app.plan, load_cell(), T_base_part=home, only_lines=frozenset(lines))
        return one, SetUp(2, second, "the cell's placement", "test")

    every = with_second(unreached)
    assert out_of_reach_facets(app.plan, first, every) == ()
    layers = sorted({L for L, _ in unreached})
    if len(layers) > 1:  # a second set-up for one layer's lines only: the others' regions stay out of reach
        some = with_second([k for k in unreached if k[0] == layers[0]])
        left = out_of_reach_facets(app.plan, first, some)
        assert left and set(left) <= set(far)
    with app.state.lock:  # the browser's button reads the set-ups of the robot result shown
        app.state.robot_result = dataclasses.replace(app.state.robot_result, setups=every)
    assert not app.picker.skip_unreachable()
    assert app.notifications[-1].body == "every region is in reach of the robot"
    with app.state.lock:
        app.state.robot_result = dataclasses.replace(app.state.robot_result, setups=())
    assert app.picker.skip_unreachable() and app.wait_idle(120)
    assert set(far) <= set(app.plan.params.skip_facets)


def test_a_partial_user_placement_is_kept_with_the_command_lines_advice(make_app, tmp_path):
    """A user placement whose program leaves lines out is kept (one set-up); the robot wave then runs
    the automatic placement from it, as `workbench plan --placement` does, and plan.json gets the
    same ``advice`` and ``automatic`` records."""
    import json

    plate = tmp_path / "plate.stl"
    plate.write_bytes(plate_stl())
    cell = far_cell()
    app = make_app(str(plate), cell=cell, default_stage=True, wait=False)
    app.controls.step.value = 8.0
    assert app.wait_idle(120)
    app.set_placement(x_mm=3300.0)  # out of reach
    assert app.wait_idle(180)
    assert app.placement.x_mm == 3300.0 and app.program.counts["lines_exported"] < app.program.counts["lines"]
    assert app.robot_result.setups == ()
    record = app.state.placement_record()
    p = app.placement
    _, cli, cli_setups = place_part(app.plan, cell, f"{p.x_mm},{p.y_mm},{p.z_mm},0,0,{p.rz_deg}")
    assert record["mode"] == "user" == cli["mode"] and len(cli_setups) == 1
    for key in ("x_mm", "y_mm", "rz_deg", "setups_exported"):
        assert record["automatic"][key] == cli["automatic"][key], key
    assert record["advice"] is not None and cli["advice"] is not None
    assert record["advice"].split(": press")[0] == cli["advice"].split(": drop")[0]
    assert "Your placement is kept" in app.controls.place_status.content
    assert app.accept()
    doc = json.loads(app.export_files[0]["plan.json"])
    assert doc["placement"]["advice"] == record["advice"] and doc["placement"]["mode"] == "user"


def test_a_part_placed_on_a_riser_is_drawn_standing_on_it(make_app, tmp_path):
    """A low block whose side walls the table hides: the search lifts it onto a riser, and the cell
    view draws that riser under it (the collision model's box), on every set-up that uses one."""
    import trimesh

    from workbench.robot.riser import riser_box

    block = trimesh.creation.box(extents=(160.0, 160.0, 40.0))
    block.apply_translation((0.0, 0.0, 20.0))
    path = tmp_path / "low_block.stl"
    block.export(path)
    app = make_app(str(path), default_stage=True, wait=False)
    app.controls.step.value = 10.0
    assert app.wait_idle(300)
    result = app.robot_result
    assert result is not None and result.program is not None
    risers = [u.riser_mm for u in result.setups] or [result.program.riser_mm]
    assert max(risers) > 0.0, "the search put the low block on the table top"
    for k, riser_mm in enumerate(risers):
        if len(risers) > 1:
            assert app.show_setup(k + 1)
        handle = app.scene.handles.get("/cell/riser")
        if riser_mm <= 0.0:
            assert handle is None
            continue
        with app.state.lock:
            T = app.state.part_pose()
        T_base_riser, size = riser_box(app.cell, app.plan.part.vertices, T, riser_mm)
        assert handle is not None and np.allclose(handle.position, T_base_riser[:3, 3])
        assert np.allclose(handle.dimensions, size)
    # The user moves the part: it is theirs now, on no riser the program knows of.
    app.set_placement(x_mm=app.placement.x_mm + 20.0)
    assert app.wait_idle(120)
    assert "/cell/riser" not in app.scene.handles
