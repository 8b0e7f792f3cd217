"""The scanner housing against the part (plan/housing.py): poses no robot can run are left out."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from workbench.export.report import plan_report
from workbench.export.summary import summary_lines
from workbench.frames import make_pose, scanner_rotation
from workbench.machined import thin_tray
from workbench.params import ScanParams
from workbench.part import part_from_arrays
from workbench.plan.alternatives import plan
from workbench.plan.housing import (
    HOUSING_REASON,
    HousingCheck,
    ScannerHousing,
    housing_check,
    line_contacts,
    shipped_housing,
)


@pytest.fixture(scope="module")
def tray():
    return part_from_arrays(*thin_tray(), name="thin_tray", source="embedded:thin_tray")


def test_housing_inside_a_wall_is_found():
    # A wall 10 mm thick in the plane x = 0, 200 x 200 mm; the scanner looks along +x at it.
    wall = trimesh.creation.box(extents=(10.0, 200.0, 200.0))
    check = HousingCheck(wall.vertices, wall.faces, shipped_housing())
    R = scanner_rotation(np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
    # Laser source 240 mm before the wall: the housing (behind the source) is free; source 40 mm
    # past the wall: the 96 mm housing reaches back through it; far above the wall: free.
    poses = make_pose(np.broadcast_to(R, (3, 3, 3)), np.array([[-245.0, 0, 0], [45.0, 0, 0], [0.0, 0, 400]]))
    assert check.contacts(poses).tolist() == [False, True, False]


def test_shipped_housing_is_the_cells():
    from workbench.robot.cell import load_cell

    cell = load_cell()
    assert np.array_equal(shipped_housing().size_mm, cell.scanner_housing.size_mm)
    assert np.array_equal(shipped_housing().T_scanner_housing, cell.scanner_housing.T_scanner_housing)
    # With the tool on the flange (bracket, cable, seen from the scanner frame) and the cell's clearance.
    assert np.allclose([v for v in shipped_housing().key if not isinstance(v, str)],
                       [v for v in cell.scanner_housing.key if not isinstance(v, str)])  # fmt: skip
    assert [t.kind for t in shipped_housing().shapes] == [t.kind for t in cell.tool_shapes] == ["box", "cylinder"]
    assert shipped_housing().clearance_mm == cell.clearance_mm == 10.0


def _poses_near_the_tray(tray, n: int = 240, seed: int = 3) -> np.ndarray:
    """(n, 4, 4) scanner poses over and beside the tray's walls, looking down and tilted, any yaw."""
    rng = np.random.default_rng(seed)
    lo, hi = tray.vertices.min(axis=0), tray.vertices.max(axis=0)
    axes = np.c_[rng.uniform(-0.6, 0.6, (n, 2)), -np.ones(n)]  # the laser, down and tilted
    yaw = np.c_[np.cos(a := rng.uniform(0, 2 * np.pi, n)), np.sin(a), np.zeros(n)]
    R = np.array([scanner_rotation(z / np.linalg.norm(z), y) for z, y in zip(axes, yaw, strict=True)])
    p = rng.uniform(lo - 60.0, hi + 60.0, (n, 3))
    p[:, 2] = rng.uniform(lo[2] + 20.0, hi[2] + 150.0, n)
    return make_pose(R, p)


def test_the_planners_tool_check_rejects_every_pose_the_robots_rejects_for_the_tool(tray):
    from workbench.robot.cell import load_cell
    from workbench.robot.collision import CollisionWorld
    from workbench.robot.kinematics import RobotModel

    cell = load_cell()
    world = CollisionWorld(RobotModel.from_cell(cell), cell, part_vertices_mm=tray.vertices, part_faces=tray.faces)
    T = _poses_near_the_tray(tray)
    robot_ok = world.tool_clear_of_part(cell.T_base_part @ T @ np.linalg.inv(cell.T_flange_scanner))
    planner_hit = housing_check(tray).contacts(T)
    assert (~robot_ok).sum() > 10 and robot_ok.sum() > 10  # both kinds among the poses
    assert planner_hit[~robot_ok].all()  # conservative: never passes a pose the robot check rejects
    housing_only = HousingCheck(tray.vertices, tray.faces, ScannerHousing(shipped_housing().size_mm,
                                                                          shipped_housing().T_scanner_housing))
    assert (~robot_ok & ~housing_only.contacts(T)).any()  # the bracket, cable and clearance matter here
    assert (planner_hit & robot_ok).mean() < 0.1  # stricter only within the pose margin


def test_a_dense_part_in_chunks_answers_as_one_bvh(tray, monkeypatch):
    import workbench.plan.housing as housing

    T = _poses_near_the_tray(tray, seed=5)
    whole = housing.HousingCheck(tray.vertices, tray.faces, shipped_housing()).contacts(T)
    monkeypatch.setattr(housing, "CHUNK_TRIANGLES", 10)
    monkeypatch.setattr(housing, "CHUNK_SIZE", 40)
    chunked = housing.HousingCheck(tray.vertices, tray.faces, shipped_housing())
    assert np.array_equal(chunked.contacts(T), whole) and whole.any() and not whole.all()
    assert 0 < chunked.chunks_built < len(chunked._chunk_faces)  # only the chunks a tool box reaches


def test_tray_lines_with_the_housing_in_the_part_are_left_out(tray):
    p = plan(tray, ScanParams(), "article")
    left = p.housing.left_out
    assert left and all(r["reason"] == HOUSING_REASON and r["contact_poses"] > 0 for r in left)
    # What is planned never puts the housing into the part.
    assert all((c == 0).all() for c in line_contacts(housing_check(tray), p.viewpoints))
    assert len(p.layers.layers) == len(p.lines) == len(p.viewpoints.lines)
    report = plan_report(p)
    assert report["housing"]["lines_left_out"] == len(left)
    assert report["totals"]["lines"] == sum(ll.count for ll in p.lines)
    assert any("scanner housing meets the part" in s for s in summary_lines(report))


def test_views_cover_never_keeps_a_line_with_housing_contact(tray):
    p = plan(tray, ScanParams(), "views")
    # The cover itself avoided them (the final check found nothing to leave out) ...
    assert p.housing.left_out == ()
    assert all((c == 0).all() for c in line_contacts(housing_check(tray), p.viewpoints))


def test_benchmark_patches_lose_no_line():
    from workbench.benchparts import BENCHMARK_PARTS

    part = part_from_arrays(*BENCHMARK_PARTS["airfoil"](), name="airfoil", source="embedded:airfoil")
    p = plan(part, ScanParams(), "article")
    assert p.housing.left_out == () and p.housing.poses_checked == p.viewpoints.count
    assert p.segmentation.region_count == 1 and len(p.lines) == 2


def test_every_line_impossible_is_a_clear_error(tray):
    from workbench.errors import PlanError
    from workbench.plan.housing import leave_out_contacts
    from workbench.plan.lines import sample_viewpoints

    p = plan(tray, ScanParams(), "article")
    huge = ScannerHousing(np.full(3, 5000.0), np.eye(4))  # a "housing" that holds the whole part
    with pytest.raises(PlanError, match="scanner housing into the part"):
        leave_out_contacts(tray, p.viewpoints, lambda lines: sample_viewpoints(lines, 1.0, 240.0), p.layers, huge)


def test_housing_numbers_round_trip_and_shipped_is_empty():
    from workbench.plan.housing import housing_numbers_for, params_housing

    shipped = shipped_housing()
    assert housing_numbers_for(shipped) == () and params_housing(ScanParams()) is shipped
    other = ScannerHousing(np.array([120.0, 40.0, 150.0]), make_pose(
        scanner_rotation(np.array([0.0, 0.3, 1.0]), np.array([1.0, 0.0, 0.0])), np.array([5.0, -2.0, -75.0])))
    numbers = housing_numbers_for(other)
    assert len(numbers) == 9
    full = shipped.as_numbers()  # with the clearance and the tool shapes
    assert len(full) == 10 + 10 * len(shipped.shapes)
    again = ScannerHousing.of_numbers(full)
    assert again.clearance_mm == shipped.clearance_mm and [t.kind for t in again.shapes] == ["box", "cylinder"]
    assert all(np.allclose(a.T_scanner_shape, b.T_scanner_shape) for a, b in zip(again.shapes, shipped.shapes, strict=True))
    assert ScanParams(scanner_housing=full).scanner_housing == full
    back = params_housing(ScanParams(scanner_housing=numbers))
    assert np.allclose(back.size_mm, other.size_mm) and np.allclose(back.T_scanner_housing, other.T_scanner_housing)
    # The parameters keep it through their dict (plan.json, the browser's request) and refuse nonsense.
    assert ScanParams(**ScanParams(scanner_housing=numbers).as_dict()).scanner_housing == numbers
    from workbench.errors import ParameterError

    for bad in ((1.0, 2.0), (0.0, 10, 10, 0, 0, 0, 0, 0, 0), ("a",) * 9):
        with pytest.raises(ParameterError, match="scanner_housing"):
            ScanParams(scanner_housing=bad)


@pytest.mark.parametrize("method", ["article", "views"])
def test_a_custom_scanner_housing_is_the_one_the_plan_keeps_off_the_part(tray, method):

    shipped = plan(tray, ScanParams(), method)
    # A scanner body far smaller than the shipped one fits where the shipped one meets the tray's walls.
    small = ScannerHousing(np.array([20.0, 10.0, 10.0]), make_pose(np.eye(3), np.array([0.0, 0.0, -5.0])))
    p = plan(tray, ScanParams(scanner_housing=small.as_numbers()), method)
    assert all((c == 0).all() for c in line_contacts(housing_check(tray, small), p.viewpoints))
    assert any((c > 0).any() for c in line_contacts(housing_check(tray), p.viewpoints))  # runs where the shipped can't
    if method == "article":  # (the views cover picks its own set from the larger candidate pool)
        assert p.viewpoints.count > shipped.viewpoints.count
        assert len(p.housing.left_out) < len(shipped.housing.left_out)
    assert plan_report(p)["params"]["scanner_housing"] == list(small.as_numbers())


def test_cli_takes_the_housing_from_the_cell_file(tmp_path):
    import argparse

    import yaml

    from workbench.cli import params_from_args
    from workbench.resources import default_cell_path

    doc = yaml.safe_load(default_cell_path().read_text())
    doc["scanner"]["housing"]["size"] = [85.0, 33.0, 400.0]  # a longer body, its centre further back
    doc["scanner"]["housing"]["T_scanner_housing"]["z"] = -200.0
    robot_dir = default_cell_path().parent
    for key in ("urdf", "meshes"):  # relative paths in the shipped file point beside it
        if isinstance(doc.get("robot", {}).get(key), str):
            doc["robot"][key] = str(robot_dir / doc["robot"][key])
    custom = tmp_path / "cell.yaml"
    custom.write_text(yaml.safe_dump(doc))
    base = dict(theta_t=30.0, width=100.0, depth=100.0, standoff=240.0, step=1.0, rate=200.0, scan_all=False,
                clearance=50.0, min_region_mm2=0.0, skip_facets=(), only_facets=(), robot="irb6640", tool_frame=None,
                trigger_lag_ms=None)
    assert params_from_args(argparse.Namespace(**base, cell=None)).scanner_housing == ()
    params = params_from_args(argparse.Namespace(**base, cell=str(custom)))
    assert params.scanner_housing[:3] == (85.0, 33.0, 400.0) and params.scanner_housing[5] == -200.0


def test_a_line_whose_cable_meets_a_post_is_offered_turned():
    from dataclasses import dataclass
    from types import SimpleNamespace

    from workbench.plan.housing import TURNED, fitting_lines

    @dataclass(frozen=True)
    class Frame:
        R_part_scanner: np.ndarray

    @dataclass(frozen=True)
    class Lines:
        frame: Frame

    # Looking straight down, scanner +x is part -x: the cable (scanner x 45..65 mm, 30..150 mm behind the
    # laser origin) is over part x -65..-45; a post there, 35..75 mm above the origin, meets it; turned
    # 180 deg about the laser the cable is over +x and the bracket stays above the post: it fits.
    post = trimesh.creation.box(extents=(8.0, 40.0, 40.0), transform=make_pose(np.eye(3), np.array([-64.0, 0, 55.0])))
    R = scanner_rotation(np.array([0.0, 0.0, -1.0]), np.array([0.0, 1.0, 0.0]))
    positions = np.c_[np.zeros(5), np.arange(5.0) - 2.0, np.zeros(5)]

    def sample(lines):
        return SimpleNamespace(lines=lines, layer=np.zeros(5, dtype=int), positions=positions,
                               line_first=[np.array([0])], line_count=[np.array([5])])  # fmt: skip

    seen = [np.array([1, 2, 3])]
    kept, turned = fitting_lines(HousingCheck(post.vertices, post.faces, shipped_housing()), Lines(Frame(R)), seen, sample)
    assert kept[0].size == 0  # as planned the cable comes within the clearance of the post
    assert len(turned) == 1 and turned[0][1][0].tolist() == [1, 2, 3]
    assert np.allclose(turned[0][0].frame.R_part_scanner, R @ TURNED)
    # The housing alone (the old check) fits either way: only the tool's shapes tell.
    alone = ScannerHousing(shipped_housing().size_mm, shipped_housing().T_scanner_housing)
    assert fitting_lines(HousingCheck(post.vertices, post.faces, alone), Lines(Frame(R)), seen, sample)[0][0].size == 3
