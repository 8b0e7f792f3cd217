"""Robot stages of a plan: reachability, collisions and path repairs, CSV, report, timing."""

from __future__ import annotations

import csv
import dataclasses
import io

import numpy as np
import pytest

from workbench.bench.robot import bench_robot
from workbench.errors import WorkbenchError
from workbench.export.csv import ROBOT_CSV_COLUMNS, robot_csv
from workbench.export.report import rapid_supported, robot_report
from workbench.frames import make_pose, matrix_from_quat_wxyz, rotation_angle_deg
from workbench.plan.path import KINDS
from workbench.robot.cell import cell_for_urdf, placement_from_string
from workbench.robot.program import MOVE_SCAN, move_time_s, run_robot_stages

SCAN = KINDS.index("scan")


def _rows(text: str) -> list[dict]:
    return list(csv.DictReader(io.StringIO(text)))


# ----------------------------------------------------------------------------- acceptance


@pytest.mark.parametrize("name", ["airfoil", "rotary", "freeform"])
def test_benchmark_part_every_scan_pose_reached_without_collision(name, bench_programs, bench_robot_plans):
    prog, plan = bench_programs[name], bench_robot_plans[name]
    scan = (prog.kind == SCAN) & (prog.run == 0)
    assert scan.sum() == (plan.path.kind == SCAN).sum() > 0
    # every line has a run-in and a run-out (scan speed ramp + margin), reached and exported, trigger off
    assert (prog.run == -1).sum() == (prog.run == 1).sum() == prog.counts["lines"]
    assert prog.run_in_mm == pytest.approx(25.0) and prog.counts["run_ins_shortened"] == 0
    assert prog.reachable.all() and not prog.in_collision.any() and not prog.motion_collision.any()
    assert prog.exported.all() and not prog.jump.any()
    assert prog.unreachable == () and prog.unreachable_lines == ()
    assert prog.counts["lines_exported"] == prog.counts["lines"] == sum(ll.count for ll in plan.lines)
    assert prog.trigger[scan].all() and not prog.trigger[~scan].any()
    np.testing.assert_allclose(prog.speed_mm_s[prog.kind == SCAN], plan.params.scan_speed_mm_s)
    runs = np.flatnonzero(prog.run != 0)
    ends = np.where(prog.run[runs] < 0, runs + 1, runs - 1)  # the scan pose each run extends
    lengths = np.linalg.norm(prog.T_part_scanner[runs, :3, 3] - prog.T_part_scanner[ends, :3, 3], axis=1)
    np.testing.assert_allclose(lengths, prog.run_in_mm, atol=1e-6)
    # timing: the scan time is the core's plus the run-ins and run-outs, the cycle is scan + transit
    t = prog.timing
    assert t["scan_s"] == pytest.approx(plan.scan_time_s + lengths.sum() / plan.params.scan_speed_mm_s, rel=1e-6)
    assert t["transit_s"] > 0.0 and t["cycle_s"] >= t["scan_s"]
    assert t["cycle_s"] == pytest.approx(t["scan_s"] + t["transit_s"], abs=2e-3)
    assert "velocity / 0.5 s" in t["acceleration_assumption"]


@pytest.mark.parametrize("name", ["airfoil", "rotary", "freeform"])
def test_csv_joints_reproduce_the_csv_poses(name, bench_programs, bench_robot_plans, robot, cell):
    """FK(URDF) @ T_flange_scanner == T_base_part @ (CSV pose) for every row with joints; limits;
    confdata of the joints; continuity along the lines."""
    from workbench.export.csv import CSV_COLUMNS, program_csv
    from workbench.export.rapid_check import confdata_from_joints

    prog, plan = bench_programs[name], bench_robot_plans[name]
    text = robot_csv(plan, prog)
    header = text.splitlines()[0].split(",")
    assert tuple(header) == ROBOT_CSV_COLUMNS and tuple(header[: len(CSV_COLUMNS)]) == CSV_COLUMNS
    rows = _rows(text)
    assert len(rows) == len(prog)
    assert [r["kind"] for r in rows].count("run-in") == (prog.run < 0).sum() > 0
    assert all(r["trigger"] == "0" for r in rows if r["kind"] in ("run-in", "run-out"))
    all_rows, rows = rows, [r for r in rows if r["kind"] not in ("run-in", "run-out")]
    core = _rows(program_csv(plan))
    # no standoff changes here: the same rows as the core's CSV, positions equal, quaternions equal up
    # to sign, or turned 180 deg about the laser axis on a reversed layer
    assert len(core) == len(rows) and not prog.standoff_delta_mm.any()
    for a, b, flipped in zip(core, rows, prog.flipped[prog.run == 0], strict=True):
        assert [a[k] for k in CSV_COLUMNS[1:8]] == [b[k] for k in CSV_COLUMNS[1:8]]
        qa = np.array([float(a[k]) for k in ("qw", "qx", "qy", "qz")])
        qb = np.array([float(b[k]) for k in ("qw", "qx", "qy", "qz")])
        if flipped:  # qa * (0, 0, 0, 1): 180 deg about the scanner's z
            w, x, y, z = qa
            qa = np.array([-z, y, -x, w])
        assert abs(abs(qa @ qb) - 1.0) < 1e-7

    rows = all_rows
    with_joints = [r for r in rows if r["j1_deg"] != ""]
    assert len(with_joints) == len(rows)
    Q = np.radians([[float(r[f"j{j}_deg"]) for j in range(1, 7)] for r in with_joints])
    P = np.array([[float(r[k]) for k in ("x_mm", "y_mm", "z_mm")] for r in with_joints])
    q = np.array([[float(r[k]) for k in ("qw", "qx", "qy", "qz")] for r in with_joints])
    T_want = cell.T_base_part @ make_pose(matrix_from_quat_wxyz(q), P)
    T_got = robot.fk_many(Q) @ cell.T_flange_scanner
    assert np.max(np.linalg.norm(T_got[:, :3, 3] - T_want[:, :3, 3], axis=1)) <= 0.01
    assert np.max(rotation_angle_deg(T_got[:, :3, :3], T_want[:, :3, :3])) <= 0.01
    assert np.all(robot.within_limits(Q, tol=0.0))
    cf = [tuple(int(r[k]) for k in ("cf1", "cf4", "cf6", "cfx")) for r in with_joints]
    assert cf == [confdata_from_joints(qq, robot.opw) for qq in Q]
    assert all(r["reachable"] == "1" and r["collision"] == "0" for r in rows)
    # hemisphere continuity of the quaternions (rapid.md)
    assert np.all(np.sum(q[1:] * q[:-1], axis=1) >= 0.0)
    # continuity: neighbouring poses of a line, no jump above 10 deg, no configuration change
    key = [(r["region"], r["layer"], r["line"], r["kind"] in ("scan", "run-in", "run-out")) for r in with_joints]
    same = np.array([a == b and a[3] for a, b in zip(key[:-1], key[1:], strict=True)])
    steps = np.degrees(np.max(np.abs(np.diff(Q, axis=0)), axis=1))
    assert same.any() and steps[same].max() <= 10.0
    assert all(cf[i][3] == cf[i + 1][3] for i in np.flatnonzero(same))  # cfx; cf4/cf6 quadrants may turn


def test_report_shape(bench_programs):
    rep = robot_report(bench_programs["rotary"])
    assert set(rep) == {"frames", "robot", "timing"}
    assert np.array(rep["frames"]["T_base_part"]).shape == (4, 4)
    np.testing.assert_allclose(rep["frames"]["T_flange_scanner"], bench_programs["rotary"].T_flange_scanner)
    r = rep["robot"]
    for k in ("name", "urdf", "tool_frame", "reachable_fraction", "unreachable", "colliding", "updates",
              "unreachable_lines"):  # fmt: skip
        assert k in r
    assert r["reachable_fraction"] == 1.0 and r["unreachable"] == 0 and r["colliding"] == 0
    assert r["urdf"].endswith(".urdf") and r["tool_frame"] == "tool0" and r["rapid"] is True
    assert set(rep["timing"]) == {"scan_s", "transit_s", "cycle_s", "breakdown_s", "acceleration_assumption"}
    parts = rep["timing"]["breakdown_s"]
    assert list(parts) == ["scan", "moves between lines", "line ends", "from home"]
    assert parts["scan"] == pytest.approx(rep["timing"]["scan_s"], abs=0.002)
    assert parts["moves between lines"] + parts["line ends"] == pytest.approx(rep["timing"]["transit_s"], abs=0.003)
    assert parts["from home"] > 0
    import json

    json.dumps(rep)  # plain JSON types only


# ----------------------------------------------------------------------------- failures, repairs


def test_out_of_reach_placement_is_reported_not_raised(bench_robot_plans, cell, robot):
    plan = bench_robot_plans["rotary"]
    prog = run_robot_stages(plan, cell, robot, T_base_part=placement_from_string("5000,0,0,0,0,0"))
    assert prog.reachable_fraction == 0.0 and not prog.exported.any()
    assert len(prog.unreachable_lines) == sum(ll.count for ll in plan.lines)
    assert all("out of reach" in r["reason"] for r in prog.unreachable_lines)
    assert all(np.isnan(prog.q).ravel())
    rows = _rows(robot_csv(plan, prog))
    assert all(r["j1_deg"] == "" and r["cfx"] == "" and r["reachable"] == "0" for r in rows)
    assert prog.timing["cycle_s"] == 0.0
    rep = robot_report(prog)
    assert rep["robot"]["unreachable"] == len(prog) and rep["robot"]["reachable_fraction"] == 0.0


def test_part_sunk_into_the_table_is_refused(bench_robot_plans, cell, robot):
    from workbench.robot.errors import CellError

    plan = bench_robot_plans["rotary"]
    with pytest.raises(CellError, match=r"intersects the table \(its lowest point is at z = .* the table top at z = 590.0 mm\)"):
        run_robot_stages(plan, cell, robot, T_base_part=placement_from_string("1600,0,300,0,0,0"))


def test_table_in_the_way_is_reported_and_never_exported(bench_robot_plans, box_cell, robot):
    """A tall block beside the part (not touching it) blocks some lines: they are left out and
    reported, nothing colliding is exported."""
    plan = bench_robot_plans["rotary"]
    hi = plan.mesh.vertices.max(axis=0)
    cell = box_cell([0.0, hi[1] + 60.0, 150.0], [2000.0, 80.0, 600.0])
    prog = run_robot_stages(plan, cell, robot)
    assert prog.counts["colliding_poses"] > 0
    assert any("table" in r["reason"] for r in prog.unreachable_lines)
    assert not (prog.exported & (prog.in_collision | prog.motion_collision)).any()
    assert prog.counts["lines_exported"] + len(prog.unreachable_lines) == prog.counts["lines"]
    rows = _rows(robot_csv(plan, prog))
    flagged = [r for r in rows if r["collision"] == "1"]
    assert len(flagged) == prog.counts["colliding"]


def _check_depth_window(plan, prog):
    """Every scan pose: the layer's occupied heights inside [H + d - h/2, H + d + h/2] from it."""
    h, H = plan.params.depth_of_field_mm, plan.params.standoff_mm
    for i in np.flatnonzero(prog.kind == SCAN):
        L = plan.layers.layers[int(prog.layer[i])]
        lo, hi = L.occupied_mm
        height = float(prog.T_part_scanner[i, :3, 3] @ L.axis)  # scanner height along the axis
        assert H - h / 2 - 1e-6 <= height - hi and height - lo <= H + h / 2 + 1e-6


def test_wall_beside_the_line_reverses_the_scanner(plate, box_cell, robot):
    """A wall on the flange side (the flange sits 60 mm off the laser axis) is cleared by turning
    the scanner 180 deg about its laser axis: same viewpoints, the flange on the other side."""
    plan = plate(60.0)
    R = plan.frames[0].R_part_scanner
    assert np.allclose(np.abs(R[:, 0]), [0, 1, 0])  # scanner X across the line = part y
    side = -np.sign(R[1, 0])  # the flange is at scanner -X (T_flange_scanner x = +60)
    # 30 mm thick, up to 430 mm above the plate: the flange (390 mm up) hits it, the forearm not
    cell = box_cell([0.0, side * 135.0, 212.5], [500.0, 30.0, 435.0])
    prog = run_robot_stages(plan, cell, robot)
    assert prog.exported.all() and not prog.in_collision.any()
    assert prog.flipped[prog.kind == SCAN].all()
    assert any("reversed" in u and "table" in u for u in prog.updates)
    # the viewpoints are the plan's; the orientation is turned by 180 deg about the laser (Z)
    own = prog.run == 0  # the plan's poses (the run-ins and run-outs extend the lines)
    np.testing.assert_allclose(prog.T_part_scanner[own, :3, 3], plan.path.positions, atol=1e-9)
    R0 = matrix_from_quat_wxyz(plan.path.quat_wxyz)
    np.testing.assert_allclose(prog.T_part_scanner[:, :3, :3][own], R0 @ np.diag([-1.0, -1.0, 1.0]), atol=1e-12)
    assert rapid_supported(prog)[0]


def test_overhang_over_the_housing_raises_the_standoff_within_the_depth_of_field(plate, box_cell, robot):
    plan = plate(60.0)
    R = plan.frames[0].R_part_scanner
    y = 45.0 * np.sign(R[1, 0])  # overlaps the housing (85 mm along scanner X) by 12.5 mm
    cell = box_cell([0.0, y, 225.0], [500.0, 30.0, 50.0])  # 200 .. 250 mm above the plate
    prog = run_robot_stages(plan, cell, robot)
    assert prog.exported.all() and not prog.in_collision.any()
    scan = (prog.kind == SCAN) & (prog.run == 0)
    d = prog.standoff_delta_mm[scan]
    assert np.all(d > 10.0) and np.all(d <= 50.0) and np.ptp(d) == 0.0
    assert any("standoff +" in u for u in prog.updates)
    _check_depth_window(plan, prog)
    # moved back along the laser axis (the layer normal), nothing else
    shift = prog.T_part_scanner[scan, :3, 3] - plan.path.positions[prog.path_index[scan]]
    np.testing.assert_allclose(shift, d[:, None] * plan.layers.layers[0].axis[None], atol=1e-9)


def test_post_in_the_line_to_line_link_gets_a_detour(plate, box_cell, robot):
    plan = plate(200.0)
    assert plan.lines[0].count == 2
    scan = plan.path.kind == SCAN
    line0 = plan.path.positions[scan][plan.path.line[scan] == 0]
    from workbench.robot.runin import run_in_length_mm

    run = run_in_length_mm(plan.params.scan_speed_mm_s)  # the link runs from its run-out to the next run-in
    end = line0[-1] + run * (line0[-1] - line0[-2]) / np.linalg.norm(line0[-1] - line0[-2])
    # between the lines, at housing height; no clearance, else the lines' own poses come too close
    cell = box_cell([end[0], 0.0, 245.0], [10.0, 10.0, 30.0]).replace(clearance_mm=0.0)
    prog = run_robot_stages(plan, cell, robot)
    assert prog.counts["detours"] == 1 and len(prog) == len(plan.path.kind) + 2 + 2 * plan.lines[0].count
    assert prog.exported.all() and not (prog.in_collision | prog.motion_collision).any()
    new = np.flatnonzero((prog.path_index < 0) & (prog.run == 0))
    assert list(prog.kind[new]) == [KINDS.index("transit")] * 2 and np.all(prog.T_part_scanner[new, 2, 3] > end[2])
    assert any("detour" in u for u in prog.updates)
    rows = _rows(robot_csv(plan, prog))
    assert [r["kind"] for r in rows[new[0] - 1 : new[1] + 2]] == ["run-out", "transit", "transit", "run-in"]
    assert [int(r["seq"]) for r in rows] == list(range(len(rows)))


def test_tiny_standoff_collisions_are_flagged_never_exported(robot, cell):
    from workbench.catalog import resolve_part
    from workbench.params import ScanParams
    from workbench.plan.housing import shipped_housing
    from workbench.plan.pipeline import plan_part

    tiny = ScanParams(standoff_mm=30.0, depth_of_field_mm=20.0, step_mm=4.0)
    # The planner's tool check (housing, bracket, cable, clearance) leaves those lines out itself ...
    assert plan_part(resolve_part("freeform"), tiny).housing.as_dict()["lines_left_out"] > 0
    # ... so the robot's own flags are tested with a planner that knows only the housing box.
    box_only = dataclasses.replace(tiny, scanner_housing=shipped_housing().as_numbers()[:9])
    plan = plan_part(resolve_part("freeform"), box_only)
    prog = run_robot_stages(plan, cell, robot)
    assert prog.counts["colliding_poses"] > 0
    assert any("scanner-part" in r["reason"] or "part" in r["reason"] for r in prog.unreachable_lines)
    assert not (prog.exported & (prog.in_collision | prog.motion_collision)).any()
    bad = {(r["region"], r["layer"], r["line"]) for r in prog.unreachable_lines}
    layers = plan.layers.layers
    for i in np.flatnonzero(prog.kind == SCAN):
        L = layers[int(prog.layer[i])]
        assert prog.exported[i] == ((L.region, L.index, int(prog.line[i])) not in bad)


# ----------------------------------------------------------------------------- pieces


def test_placement_from_string():
    T = placement_from_string(" 1600, 0 ,600,0,0,90")
    np.testing.assert_allclose(T[:3, 3], [1600, 0, 600])
    np.testing.assert_allclose(T[:3, 0], [0, 1, 0], atol=1e-12)
    for bad in ("1,2,3", "1,2,3,4,5,6,7", "a,0,0,0,0,0", "0,0,0,0,0,inf", "", "1;2;3;4;5;6"):
        with pytest.raises(WorkbenchError, match="placement"):
            placement_from_string(bad)


def test_trapezoid_move_time():
    v = np.array([1.0, 2.0])
    assert move_time_s(np.zeros(2), v) == 0.0
    # long move: cruise at v, ramps of 0.5 s: t = d / v + 0.5
    assert move_time_s(np.array([2.0, 0.0]), v, 0.5) == pytest.approx(2.5)
    # short move: a triangle, t = 2 sqrt(d / a), a = v / 0.5
    assert move_time_s(np.array([0.1, 0.0]), v, 0.5) == pytest.approx(2.0 * np.sqrt(0.1 / 2.0))
    # the slowest joint sets the time
    assert move_time_s(np.array([1.0, 1.0]), v, 0.5) == pytest.approx(1.5)
    assert move_time_s(np.array([-2.0, 0.0]), v, 0.0) == pytest.approx(2.0)


def test_scan_moves_follow_the_lines(bench_programs):
    prog = bench_programs["airfoil"]
    s = np.flatnonzero(prog.move == MOVE_SCAN)
    assert np.all(prog.kind[s] == SCAN) and np.all(prog.kind[s - 1] == SCAN)
    assert np.all(prog.line[s] == prog.line[s - 1])
    # every line start is reached by a linear or joint move, never along a line
    starts = np.flatnonzero((prog.kind == SCAN) & (prog.move != MOVE_SCAN))
    assert len(starts) == prog.counts["lines"]


def test_bench_robot_numbers(bench_robot_plans, cell, robot):
    out = bench_robot(bench_robot_plans["rotary"], cell, robot)
    assert out["ik_poses_per_s"] > 1000.0 and out["collision_checks_per_s"] > 1000.0
    assert out["robot_stage_s"] > 0.0 and out["reachable_fraction"] == 1.0 and out["ik_success_fraction"] == 1.0


def test_ur10_runs_csv_only(plate, ur10_urdf):
    ur_cell = cell_for_urdf(ur10_urdf, "tool0")
    ur_cell = ur_cell.replace(T_base_table=make_pose(np.eye(3), [0.0, 0.0, -2000.0]))  # table out of the way
    assert ur_cell.opw is None and ur_cell.name == "ur10"
    plan = plate(60.0, step=4.0)
    prog = run_robot_stages(plan, ur_cell, T_base_part=placement_from_string("700,0,0,0,0,0"))
    assert prog.reachable.all() and prog.exported.all()
    assert prog.run_in_mm == pytest.approx(205.0)  # 800 mm/s: 200 mm to reach it at 2 m/s^2, jerk-limited, + 5
    assert not rapid_supported(prog)[0] and "ABB" in rapid_supported(prog)[1]
    rows = _rows(robot_csv(plan, prog))
    assert all(r["j1_deg"] != "" and r["cf1"] == "" for r in rows)
    with pytest.raises(WorkbenchError):
        cell_for_urdf("/nonexistent/robot.urdf")


def test_transit_poses_follow_a_standoff_update(box_cell, robot):
    """Two plates 300 mm apart in height: the path rises and descends between them. A larger
    standoff on the lower plate's line moves its approach; the descent above it follows in x, y and
    keeps the safe height; the rise above the upper plate's retract stays."""
    from workbench.params import ScanParams
    from workbench.part import part_from_arrays
    from workbench.plan.path import build_path
    from workbench.plan.pipeline import plan_part

    def plate(x0, x1, z, n=6):
        x, y = np.linspace(x0, x1, n + 1), np.linspace(-30.0, 30.0, n + 1)
        xx, yy = np.meshgrid(x, y, indexing="ij")
        v = np.stack([xx, yy, np.full_like(xx, z)], -1).reshape(-1, 3)
        i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        a = (i * (n + 1) + j).ravel()
        return v, np.concatenate([np.stack([a, a + n + 1, a + n + 2], 1), np.stack([a, a + n + 2, a + 1], 1)])

    (va, fa), (vb, fb) = plate(-250.0, -50.0, 0.0), plate(50.0, 250.0, 300.0)
    part = part_from_arrays(np.vstack([va, vb]), np.vstack([fa, fb + len(va)]), name="steps")
    plan = plan_part(part, ScanParams(step_mm=2.0))
    # the straight move between the plates is free: lay the path as without a part, via the safe height
    safe_z = float(part.vertices[:, 2].max()) + plan.params.clearance_mm
    plan = dataclasses.replace(plan, path=build_path(plan.viewpoints, plan.params.clearance_mm, safe_z))
    transit = np.flatnonzero(plan.path.kind == KINDS.index("transit"))
    assert len(transit) == 2
    low = next(k for k, L in enumerate(plan.layers.layers) if L.window_mm[1] < 100.0)
    y = 45.0 * np.sign(plan.frames[low].R_part_scanner[1, 0])
    prog = run_robot_stages(plan, box_cell([-150.0, y, 225.0], [260.0, 30.0, 50.0]), robot)
    assert prog.exported.all() and not (prog.in_collision | prog.motion_collision).any()
    assert any("standoff +" in u for u in prog.updates)
    rise_p, descend_p = transit  # plan rows; the program's rows (run-ins and run-outs come between)
    rise, descend = (int(np.flatnonzero(prog.path_index == i)[0]) for i in transit)
    approach = int(np.flatnonzero((prog.kind == KINDS.index("approach")) & (prog.layer == low))[0])
    d = prog.standoff_delta_mm[approach]
    assert d > 10.0 and prog.standoff_delta_mm[descend] == d and prog.standoff_delta_mm[rise] == 0.0
    np.testing.assert_allclose(prog.T_part_scanner[rise], make_pose(
        matrix_from_quat_wxyz(plan.path.quat_wxyz[rise_p]), plan.path.positions[rise_p]), atol=1e-9)
    want = prog.T_part_scanner[approach, :3, 3].copy()
    want[2] = max(want[2], plan.path.positions[descend_p, 2])
    np.testing.assert_allclose(prog.T_part_scanner[descend, :3, 3], want, atol=1e-9)
    assert prog.reachable[[rise, descend]].all()


def test_cancelled_callback_stops_the_stages(bench_robot_plans, cell, robot):
    from workbench.robot.errors import RobotCancelled

    plan = bench_robot_plans["rotary"]
    calls = []

    def cancel_after_two() -> bool:
        calls.append(1)
        return len(calls) > 2

    with pytest.raises(RobotCancelled):
        run_robot_stages(plan, cell, robot, cancelled=cancel_after_two)
    assert len(calls) == 3  # polled as it went, stopped at the first True
    # Never cancelled: the same program as without the callback.
    a = run_robot_stages(plan, cell, robot, cancelled=lambda: False)
    b = run_robot_stages(plan, cell, robot)
    np.testing.assert_array_equal(a.q, b.q)
