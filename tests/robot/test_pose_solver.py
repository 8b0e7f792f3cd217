"""The pose solver's shortcuts answer as the plain calls do: every seed's IK at once, the
candidates' singular values worked out when read, the IK's joint frames reused by the collision
check, the tool's obstacle test answered once a pose."""

from __future__ import annotations

import numpy as np

from workbench.robot.options import RobotOptions
from workbench.robot.solver import PoseSolver, PoseTable


def test_layer_seeds_at_once_answer_as_one_by_one(small_plate, cell, robot):
    sv = PoseSolver(small_plate, cell, robot, cell.T_base_part, RobotOptions())
    tb = PoseTable(small_plate)
    path = small_plate.path
    idx = np.flatnonzero((path.layer == path.layer[0]) & (path.line == path.line[path.line >= 0][0]))
    T = tb.variant(idx, False, 0.0)
    seeds = sv.seeds(T, sv.q_home)
    assert len(seeds) >= 2
    together = sv.ik_seeds(T, seeds)
    for seed, a in zip(seeds, together, strict=True):
        b = sv.ik(T, seed)
        assert a.ok.any()
        for name in ("q", "ok", "reason"):
            assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name
        ok = a.ok
        frames = robot.frame_poses_many(a.q[ok], sv.world._frames, a.joint_poses[ok])
        assert frames.tobytes() == robot.frame_poses_many(a.q[ok], sv.world._frames).tobytes()
        with_frames, plain = sv.check(a.q[ok], a.joint_poses[ok]), sv.check(a.q[ok])
        assert with_frames.in_collision.tolist() == plain.in_collision.tolist()
        assert with_frames.pairs == plain.pairs
        assert a.sigma.tobytes() == b.sigma.tobytes()  # worked out on this first read
        assert np.all(np.isfinite(a.sigma[ok]))
        eager = robot.solve_ik(sv.flange(T)[ok], seed, limit_margin_deg=sv.opt.limit_margin_deg)
        np.testing.assert_array_equal(a.sigma[ok], eager.sigma_min)


def test_tool_blocked_answers_each_pose_once_as_the_world_does(small_plate, cell, robot):
    sv = PoseSolver(small_plate, cell, robot, cell.T_base_part, RobotOptions())
    T = PoseTable(small_plate).T_nom.copy()
    T[::3, 2, 3] = 5.0  # every third pose 5 mm above the plate: the scanner housing in it
    first = sv.tool_blocked(T)
    again = sv.tool_blocked(T[::-1])[::-1]  # answered from the memo, in another order
    world = sv.world.tool_in_obstacles(sv.flange(T))
    assert first.any() and not first.all()
    assert first.tolist() == again.tolist() == world.tolist()
