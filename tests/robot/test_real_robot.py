"""The IRB 6640-185/2.80 cell: our URDF against ABB's joint figures, the shipped meshes (small,
convex hulls, NOTICE and licence), the balancer following joint 2, and the browser's view of it."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest
import trimesh

from workbench.robot.cell import DEFAULT_CELL_PATH

CELL_DIR = DEFAULT_CELL_PATH.parent
LINKS = ("base_link", "link_1", "link_2", "link_3", "link_4", "link_5", "link_6", "cylinder_link", "piston_link")
#: ABB's joint figures as the ROS-I model uses them (robots-real README): origin xyz (m), axis.
JOINTS = {
    "joint_1": ("base_link", "link_1", (0, 0, 0.780), (0, 0, 1)),
    "joint_2": ("link_1", "link_2", (0.320, 0, 0), (0, 1, 0)),
    "joint_3": ("link_2", "link_3", (0, 0, 1.075), (0, 1, 0)),
    "joint_4": ("link_3", "link_4", (0, 0, 0.200), (1, 0, 0)),
    "joint_5": ("link_4", "link_5", (1.392, 0, 0), (0, 1, 0)),
    "joint_6": ("link_5", "link_6", (0.200, 0, 0), (1, 0, 0)),
    "joint_cylinder": ("link_1", "cylinder_link", (-0.3647, 0, -0.1455), (0, 1, 0)),
    "joint_piston": ("link_2", "piston_link", (-0.22, 0, -0.0672), (0, 1, 0)),
}
MIMIC = {"joint_cylinder": -0.25, "joint_piston": -1.25}


@pytest.fixture(scope="module")
def urdf():
    return ET.parse(CELL_DIR / "irb6640_185_280.urdf").getroot()


def test_joints_are_the_figures(urdf):
    joints = {j.get("name"): j for j in urdf.findall("joint")}
    for name, (parent, child, xyz, axis) in JOINTS.items():
        j = joints[name]
        assert (j.find("parent").get("link"), j.find("child").get("link")) == (parent, child)
        np.testing.assert_allclose([float(v) for v in j.find("origin").get("xyz").split()], xyz)
        np.testing.assert_allclose([float(v) for v in j.find("axis").get("xyz").split()], axis)
        m = j.find("mimic")
        assert (m is not None) == (name in MIMIC)
        if m is not None:
            assert m.get("joint") == "joint_2" and float(m.get("multiplier")) == MIMIC[name]


def test_fk_reproduces_the_figures(robot):
    """tool0 at zero joints, the wrist centre at reach, and joint 2 turning the lower arm."""
    T = robot.fk(np.zeros(6))
    np.testing.assert_allclose(T[:3, 3], [320 + 1392 + 200, 0, 780 + 1075 + 200], atol=1e-9)
    np.testing.assert_allclose(T[:3, 2], [1, 0, 0], atol=1e-12)  # tool0 +Z out along base +X
    q = np.radians([0.0, 30.0, 0.0, 0.0, 0.0, 0.0])
    elbow = robot.fk(q, "link_3")[:3, 3]
    np.testing.assert_allclose(elbow, [320 + 1075 * np.sin(np.radians(30)), 0, 780 + 1075 * np.cos(np.radians(30))])


def test_balancer_follows_joint_2(robot):
    for q2 in np.radians([-60.0, 0.0, 40.0, 80.0]):
        q = np.array([0.3, q2, 0.2, 0.0, 0.0, 0.0])
        P = robot.frame_poses_many(q[None], ["link_1", "link_2", "cylinder_link", "piston_link"])[0]
        for link, parent, k in (("cylinder_link", 0, "joint_cylinder"), ("piston_link", 1, "joint_piston")):
            T_rel = np.linalg.inv(P[parent]) @ P[["link_1", "link_2", "cylinder_link", "piston_link"].index(link)]
            np.testing.assert_allclose(T_rel[:3, 3], np.array(JOINTS[k][2]) * 1000.0, atol=1e-9)
            angle = np.arctan2(T_rel[0, 2], T_rel[0, 0])  # rotation about y
            assert angle == pytest.approx(MIMIC[k] * q2, abs=1e-12)
    assert robot.nq == 6 and set(robot.mimic) == {"cylinder_link", "piston_link"}


def test_meshes_small_hulls_convex_and_credited():
    visual = sorted((CELL_DIR / "visual").glob("*.glb"))
    assert [p.stem for p in visual] == sorted(LINKS)
    assert sum(p.stat().st_size for p in visual) < 2_000_000  # browser: a few MB at most
    for link in LINKS:
        hull = trimesh.load(CELL_DIR / "collision" / f"{link}.stl", force="mesh")
        assert hull.is_convex and hull.is_watertight and hull.volume > 0
        vis = trimesh.load(CELL_DIR / "visual" / f"{link}.glb", force="mesh")
        assert len(vis.faces) < 20_000
        # the visual lies within its hull's box (both in metres, link frame)
        assert np.all(vis.bounds[0] >= hull.bounds[0] - 0.02) and np.all(vis.bounds[1] <= hull.bounds[1] + 0.02)
    notice = (CELL_DIR / "NOTICE").read_text()
    assert "77db19bdb098f50d9569d1cab03ee657627e934e" in notice and "Apache License, Version 2.0" in notice
    assert "ros-industrial/abb" in notice
    assert "Apache License" in (CELL_DIR / "LICENSE-Apache-2.0.txt").read_text()


def test_hulls_are_smaller_than_the_boxes(cell):
    """The real shapes: each link hull has less volume than the bounding box the 2.55 cell uses
    for the same link (the boxes were 1.4 to 2.6 times the links)."""
    boxes = {
        "base_link": (1.007, 0.720, 0.261),
        "link_1": (1.000, 0.866, 0.820),
        "link_2": (0.528, 0.465, 1.439),
        "link_3": (0.512, 0.572, 0.586),
        "link_5": (0.302, 0.192, 0.205),
    }
    for link, size in boxes.items():
        hull = trimesh.load(CELL_DIR / "collision" / f"{link}.stl", force="mesh")
        assert hull.volume < 0.9 * np.prod(size), link


def test_browser_model_has_the_meshes_and_six_joints(cell):
    from workbench.ui.cellscene import urdf_in_mm

    u = urdf_in_mm(cell.urdf_path)
    assert list(u.actuated_joint_names) == [f"joint_{k}" for k in range(1, 7)]
    assert len(u.scene.geometry) == len(LINKS)
    lo, hi = u.scene.bounds  # mm, the robot at zero joints
    # the flange face at x = 1912 mm, the elbow housing top at z = 780 + 1075 + 387 mm
    assert hi[0] == pytest.approx(1912.0, abs=5.0) and hi[2] == pytest.approx(2242.0, abs=5.0)


def test_cable_wrap_limits_steer_the_configuration_choice(cell, robot):
    """A flange pose the URDF would reach with joint 6 at 250 deg: the closed-form configurations
    and the IK give joint 6 at -110 deg instead (cable-wrap limit +-200 deg)."""
    q = np.radians([10.0, 20.0, -10.0, 30.0, 40.0, 250.0])
    assert robot.urdf_lower[5] < q[5] < robot.urdf_upper[5] and q[5] > robot.upper[5]
    T = robot.fk(q)
    seeds = robot.seed_configurations(T)
    assert len(seeds) and np.all(robot.within_limits(seeds))
    assert np.min(np.abs(np.degrees(seeds[:, 5]) + 110.0)) < 1e-6
    # the IK never leaves the narrowed limits: seeded at 250 deg it is clamped (and fails), from
    # the closed-form configuration it converges at -110 deg
    clamped = robot.solve_ik(T[None], q)
    assert robot.lower[5] <= clamped.q[0, 5] <= robot.upper[5]
    res = robot.solve_ik(T[None], seeds[np.argmin(np.abs(np.degrees(seeds[:, 5]) + 110.0))])
    assert res.all_success
    np.testing.assert_allclose(np.degrees(res.q[0, 5]), -110.0, atol=1e-3)


def test_only_the_balancer_linkage_is_left_unchecked():
    """The cell leaves out only pairs of the balancer linkage, and only because they touch by
    construction: with no pair allowed, at home and over the joint 2 range the only contacts
    of links (clearance 0) are between the balancer and the links it joins; every other pair clears the
    cell's clearance at home, so no pair is left out because hulls overlap at rest."""
    from workbench.robot.cell import load_cell
    from workbench.robot.collision import CollisionWorld
    from workbench.robot.kinematics import RobotModel

    cell = load_cell()
    robot = RobotModel.from_cell(cell)
    balancer = {"cylinder_link", "piston_link"}
    allowed = {frozenset(p) for p in cell.allowed_collisions}
    assert allowed and all(balancer & p for p in allowed)
    touching = CollisionWorld(robot, cell.replace(allowed_collisions=(), clearance_mm=0.0))
    Q = np.tile(np.asarray(cell.q_home, dtype=float), (12, 1))
    Q[:, 1] = np.linspace(robot.lower[1], robot.upper[1], 12)
    res = touching.check_poses(np.vstack([cell.q_home, Q]), all_pairs=True)
    contacts = {frozenset(p) for pairs in res.pairs for p in pairs if set(p) <= set(LINKS)}  # link vs link
    assert contacts == allowed  # every allowed pair is needed, and no other pair of links touches
    at_home = CollisionWorld(robot, cell.replace(allowed_collisions=()))
    home_pairs = {frozenset(p) for p in at_home.check_poses(np.asarray(cell.q_home)[None], all_pairs=True).pairs[0]}
    assert home_pairs <= allowed
    assert not CollisionWorld(robot, cell).check_poses(np.asarray(cell.q_home)[None]).in_collision[0]
