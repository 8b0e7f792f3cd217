"""Another robot through the same code: the UR10 of example-robot-data (skipped if absent)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from workbench.frames import rotation_angle_deg


def _ur10_urdf() -> Path | None:
    rel = "ur_description/urdf/ur10_robot.urdf"
    try:  # example-robot-data < 5 ships a Python loader
        import example_robot_data as erd

        base = Path(erd.getModelPath(rel))
        for cand in (base / "robots" / rel, base / rel):
            if cand.is_file():
                return cand
    except (ImportError, AttributeError, OSError, ValueError):
        pass
    try:  # newer wheels ship only the data files
        from importlib.metadata import PackageNotFoundError, files

        for f in files("example-robot-data") or ():
            if str(f).endswith(rel):
                return Path(f.locate())
    except PackageNotFoundError:
        pass
    return None


URDF = _ur10_urdf()
pytestmark = pytest.mark.skipif(URDF is None, reason="example-robot-data (UR10 URDF) is not installed")


def test_ur10_loads_and_reaches_a_pose(rng):
    from workbench.robot.kinematics import RobotModel

    ur = RobotModel.from_urdf(URDF, tool_frame="tool0")
    assert ur.nq == 6 and ur.opw is None
    q_goal = np.array([0.4, -1.2, 1.5, -1.0, -1.4, 0.3])
    T = ur.fk(q_goal)
    assert 300.0 < np.linalg.norm(T[:3, 3]) < 1300.0  # mm: a UR10 reaches 1.3 m
    res = ur.solve_ik(T[None], q_goal + rng.normal(0.0, 0.15, 6))
    assert res.all_success
    F = ur.fk(res.q[0])
    assert np.linalg.norm(F[:3, 3] - T[:3, 3]) <= 0.01
    assert rotation_angle_deg(F[:3, :3], T[:3, :3]) <= 0.01
    np.testing.assert_allclose(ur.fk_many(np.stack([q_goal, res.q[0]])), np.stack([T, F]), atol=1e-9)


def test_ur10_collision_world_from_its_meshes():
    from workbench.robot.collision import CollisionWorld
    from workbench.robot.kinematics import RobotModel

    ur = RobotModel.from_urdf(URDF, tool_frame="tool0")
    w = CollisionWorld(ur)  # no cell: robot self-collision only, link meshes as fcl BVH models
    assert w.skipped_geometry == ()
    assert {"base_link", "forearm_link", "wrist_3_link"} <= set(w.object_names)
    assert not w.check_poses(np.zeros((1, 6))).in_collision[0]
    folded = np.array([0.0, -1.57, 2.9, 0.0, 0.0, 0.0])  # elbow folded shut: forearm onto upper arm
    assert w.check_poses(folded[None]).in_collision[0]


def test_ur10_from_the_command_line(tmp_path):
    """`workbench plan --robot PATH --tool-frame tool0`: CSV with joints, no RAPID, and the reason said."""
    import json

    from workbench.cli import main
    from workbench.errors import EXIT_INCOMPLETE

    out = tmp_path / "ur10"
    code = main(["plan", "rotary", "--robot", str(URDF), "--tool-frame", "tool0",
                 "--placement", "700,0,0,0,0,0", "--out", str(out)])  # fmt: skip
    report = json.loads((out / "plan.json").read_text())
    left_out = len(report["robot"]["unreachable_lines"])
    assert code == (EXIT_INCOMPLETE if left_out else 0)  # the program leaves out scan lines
    assert report["robot"]["tool_frame"] == "tool0" and report["robot"]["urdf"].endswith("ur10_robot.urdf")
    assert not list(out.glob("*.mod"))
    header = (out / "program.csv").read_text().splitlines()[0]
    assert header.endswith("speed_mm_s,trigger,reachable,collision,occluded")
    assert main(["plan", "rotary", "--robot", str(URDF), "--tool-frame", "no_such_frame", "--out", str(out)]) == 2
