"""Our IRB 6640 URDF against the facts table, and pinocchio FK against the closed-form FK."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from workbench.frames import quat_wxyz_from_matrix
from workbench.robot.opw import opw_forward

LIMITS_DEG = {  # joint: (lower, upper, speed deg/s) from robot-facts.md (2.55) and robots-real (2.80)
    "joint_1": (-170, 170, 100),
    "joint_2": (-65, 85, 90),
    "joint_3": (-180, 70, 90),
    "joint_4": (-300, 300, 170),
    "joint_5": (-120, 120, 120),
    "joint_6": (-360, 360, 190),
}
LIMITS_280_DEG = {**LIMITS_DEG, "joint_2": (-65, 85.11, 90), "joint_5": (-120, 120, 140)}
BOXES = {  # link: (size, centre) in m
    "base_link": ((1.007, 0.720, 0.261), (-0.123, 0, 0.131)),
    "link_1": ((1.000, 0.866, 0.820), (0.073, -0.023, -0.156)),
    "link_2": ((0.528, 0.465, 1.439), (-0.015, -0.214, 0.523)),
    "link_3": ((0.512, 0.572, 0.586), (-0.025, 0.053, 0.095)),
    "link_4": ((1.551, 0.350, 0.267), (0.500, 0, 0)),
    "link_5": ((0.302, 0.192, 0.205), (0.027, 0, 0)),
    "link_6": ((0.037, 0.200, 0.203), (-0.018, 0, 0)),
}

def _is_280(cell) -> bool:
    return cell.name.endswith("185/2.80")


@pytest.fixture(scope="module")
def robot(cell):
    from workbench.robot.kinematics import RobotModel

    return RobotModel.from_cell(cell)



def test_tool0_at_zero_joints(robot, cell):
    # x = joint_2 x + joint_5 x + joint_6 x; z = joint_1 z + joint_3 z + joint_4 z
    T = robot.fk(np.zeros(6))
    x = 320.0 + (1392.0 if _is_280(cell) else 1142.0) + 200.0
    np.testing.assert_allclose(T[:3, 3], [x, 0.0, 780.0 + 1075.0 + 200.0], atol=0.01)
    np.testing.assert_allclose(quat_wxyz_from_matrix(T[:3, :3]), [0.70711, 0.0, 0.70711, 0.0], atol=1e-4)


def test_limits_and_speeds_match_the_table(robot, cell):
    table = LIMITS_280_DEG if _is_280(cell) else LIMITS_DEG
    assert robot.joint_names == tuple(table)
    lo, hi, v = np.array(list(table.values()), dtype=float).T
    np.testing.assert_allclose(np.degrees(robot.urdf_lower), lo, atol=0.05)  # the 2.80 figures are radians rounded to 3-4 digits
    np.testing.assert_allclose(np.degrees(robot.urdf_upper), hi, atol=0.05)  # the 2.80 figures are radians rounded to 3-4 digits
    np.testing.assert_allclose(np.degrees(robot.velocity_limits), v, atol=0.05)  # the 2.80 figures are radians rounded to 3-4 digits
    # the cable-wrap limits of the cell file narrow joints 4 and 6, nothing else
    wrap = {name: np.degrees([lo_, hi_]) for name, lo_, hi_ in cell.cable_wrap}
    assert set(wrap) == {"joint_4", "joint_6"}
    for i, name in enumerate(robot.joint_names):
        expect = wrap.get(name, (lo[i], hi[i]))
        np.testing.assert_allclose(np.degrees([robot.lower[i], robot.upper[i]]), expect, atol=0.05)  # the 2.80 figures are radians rounded to 3-4 digits


def test_every_link_has_its_box_as_visual_and_collision(cell):
    if _is_280(cell):
        pytest.skip("the 2.80 cell has meshes (test_real_robot.py)")
    root = ET.parse(cell.urdf_path).getroot()
    links = {link.get("name"): link for link in root.findall("link")}
    assert set(links) == set(BOXES) | {"tool0"}
    for name, (size, centre) in BOXES.items():
        for kind in ("visual", "collision"):
            el = links[name].find(kind)
            assert el is not None, f"{name} has no {kind}"
            box = el.find("geometry/box")
            np.testing.assert_allclose([float(s) for s in box.get("size").split()], size)
            np.testing.assert_allclose([float(s) for s in el.find("origin").get("xyz").split()], centre)
    tool = next(j for j in root.findall("joint") if j.find("child").get("link") == "tool0")
    assert tool.get("type") == "fixed"
    np.testing.assert_allclose([float(s) for s in tool.find("origin").get("rpy").split()], [0, np.pi / 2, 0])


def test_fk_many_matches_fk_and_the_opw_closed_form(robot, rng):
    Q = rng.uniform(robot.lower, robot.upper, (300, 6))
    F = robot.fk_many(Q)
    F1 = np.array([robot.fk(q) for q in Q])
    np.testing.assert_allclose(F, F1, atol=1e-9)
    np.testing.assert_allclose(opw_forward(Q, robot.opw), F, atol=1e-8)


def test_frame_poses_many_and_unknown_frame(robot, cell):
    from workbench.robot.errors import RobotError

    P = robot.frame_poses_many(np.zeros((2, 6)), ["link_5", "tool0"])
    assert P.shape == (2, 2, 4, 4)
    x5 = 320.0 + (1392.0 if _is_280(cell) else 1142.0)
    np.testing.assert_allclose(P[0, 0, :3, 3], [x5, 0.0, 2055.0], atol=1e-9)
    with pytest.raises(RobotError):
        robot.fk(np.zeros(6), frame="no_such_frame")
    with pytest.raises(RobotError, match="tool frame"):
        type(robot).from_urdf(robot.urdf_path, tool_frame="flange_that_does_not_exist")
