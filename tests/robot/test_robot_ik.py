"""Damped-least-squares IK along a scan line, seeds, limits, unreachable targets, equation (3)."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.frames import make_pose, rotation_angle_deg
from workbench.robot.kinematics import flange_targets


@pytest.fixture(scope="module")
def cell(either_cell):
    return either_cell  # this module runs for both cells


@pytest.fixture(scope="module")
def robot(cell):
    from workbench.robot.kinematics import RobotModel

    return RobotModel.from_cell(cell)



@pytest.fixture(scope="module")
def line_targets(cell, scanner_down):
    """200 scanner poses 1 mm apart along part x, 240 mm above the part, tilted 20 deg about y."""
    from scipy.spatial.transform import Rotation

    tilt = Rotation.from_euler("y", 20, degrees=True).as_matrix()
    T = np.array([scanner_down(x, 30.0, 240.0) for x in np.arange(-100.0, 100.0, 1.0)])
    T[:, :3, :3] = tilt @ T[:, :3, :3]
    steps = np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1)
    np.testing.assert_allclose(steps, 1.0)
    return flange_targets(cell.T_base_part, T, cell.T_flange_scanner)


def _assert_reached(robot, res, targets):
    assert res.all_success, f"failures at {np.flatnonzero(~res.success)}"
    assert res.pos_err_mm.max() <= 0.01 and res.rot_err_deg.max() <= 0.01
    assert np.all(robot.within_limits(res.q))
    F = robot.fk_many(res.q)  # independent re-check of the reported errors
    assert np.max(np.linalg.norm(F[:, :3, 3] - targets[:, :3, 3], axis=1)) <= 0.01
    assert np.max(rotation_angle_deg(F[:, :3, :3], targets[:, :3, :3])) <= 0.01


def test_ik_line_from_every_opw_configuration(robot, line_targets):
    seeds = robot.seed_configurations(line_targets[0])
    assert len(seeds) >= 2  # at least both wrist configurations are reachable here
    results = robot.solve_ik_configurations(line_targets, seeds)
    assert len(results) == len(seeds)
    for res in results:
        _assert_reached(robot, res, line_targets)
        assert np.median(res.pos_err_mm) < 1e-4  # iterated to convergence, not just to tolerance
        assert res.iterations.max() <= 10 and res.iterations[1:].mean() <= 3  # warm start pays off
        # a scan line gives a smooth joint path: no branch switches between 1 mm steps
        assert np.max(np.abs(np.diff(res.q, axis=0))) < np.radians(2.0)
    first = np.array([r.q[0] for r in results])
    assert np.min(np.abs(first[0] - first[1:]).max(axis=1)) > 0.5  # genuinely different configurations


def test_seeds_at_once_answer_as_seed_by_seed(robot, line_targets):
    """The closed form over every seed in one call gives bit for bit what one call per seed gives;
    without singular values they are NaN, and the kept joint frames are the FK's."""
    seeds = robot.seed_configurations(line_targets[0])
    seeds = np.concatenate([seeds, np.clip(seeds[:1] + 0.3, robot.lower, robot.upper)])  # and one off-branch seed
    together = robot.solve_ik_configurations(line_targets, seeds)
    bare = robot.solve_ik_configurations(line_targets, seeds, with_sigma=False, with_joint_poses=True)
    for s, res, b in zip(seeds, together, bare, strict=True):
        one = robot.solve_ik(line_targets, s)
        for name in ("q", "success", "pos_err_mm", "rot_err_deg", "near_singular", "near_limit", "sigma_min"):
            assert getattr(res, name).tobytes() == getattr(one, name).tobytes(), name
        assert b.q.tobytes() == one.q.tobytes() and np.all(np.isnan(b.sigma_min[b.iterations == 0]))
        assert b.joint_poses.tobytes() == robot._joint_poses_many(one.q).tobytes()
        assert robot.sigma_min_many(b.q).tobytes() == one.sigma_min.tobytes()


def test_ik_line_from_nearby_seed(robot, line_targets, rng):
    seed = robot.seed_configurations(line_targets[0])[0] + rng.normal(0.0, np.radians(5.0), 6)
    res = robot.solve_ik(line_targets, seed)
    _assert_reached(robot, res, line_targets)
    res_plain = robot.solve_ik(line_targets, seed, extrapolate=False)
    _assert_reached(robot, res_plain, line_targets)


def test_ik_respects_joint_limits_from_far_seeds(robot, rng):
    Q = rng.uniform(robot.lower * 0.95, robot.upper * 0.95, (40, 6))
    T = robot.fk_many(Q)
    for q, t in zip(Q, T, strict=True):
        res = robot.solve_ik(t[None], np.clip(q + rng.normal(0, 0.8, 6), robot.lower, robot.upper))
        assert np.all(robot.within_limits(res.q))
    # a seed outside the limits is clamped first
    res = robot.solve_ik(T[:1], robot.upper + 1.0)
    assert np.all(robot.within_limits(res.q))


def test_unreachable_target_fails_without_exception(robot):
    T = robot.fk(np.zeros(6))
    T[:3, 3] = [5000.0, 0.0, 1000.0]  # 5 m away, reach is 2.55 m
    T2 = np.stack([T, robot.fk(np.array([0.1, 0.2, -0.3, 0.4, 0.5, 0.6]))])
    res = robot.solve_ik(T2, np.zeros(6))
    assert not res.success[0]
    assert res.pos_err_mm[0] > 1000.0
    assert res.success[1]  # the sequence goes on after a failure
    assert np.all(np.isfinite(res.q)) and np.all(robot.within_limits(res.q))


def test_singular_and_limit_flags(robot):
    q_wrist_singular = np.array([0.0, 0.3, 0.2, 0.5, 0.0, 0.1])
    q_normal = np.array([0.0, 0.3, 0.2, 0.5, 0.8, 0.1])
    q_at_limit = np.array([0.0, 0.3, 0.2, 0.5, np.radians(118.0), 0.1])
    res = robot.solve_ik(robot.fk_many(np.stack([q_wrist_singular, q_normal, q_at_limit])), q_normal)
    assert list(res.near_singular) == [True, False, False]
    assert list(res.near_limit) == [False, False, True]


def test_flange_targets_is_equation_3(robot, cell, scanner_down):
    T_part_scanner = np.array([scanner_down(x, 0.0, 240.0) for x in (-50.0, 0.0, 50.0)])
    T_base_flange = flange_targets(cell.T_base_part, T_part_scanner, cell.T_flange_scanner)
    res = robot.solve_ik(T_base_flange, robot.seed_configurations(T_base_flange[0])[0])
    assert res.all_success
    for q, Tps in zip(res.q, T_part_scanner, strict=True):
        # the scanner seen from the base, through the robot, equals the scanner placed on the part
        np.testing.assert_allclose(robot.fk(q) @ cell.T_flange_scanner, cell.T_base_part @ Tps, atol=1e-4)
    # a hand-made check: part at identity, scanner at the flange -> flange = scanner pose
    T = make_pose(np.eye(3), [1.0, 2.0, 3.0])
    np.testing.assert_allclose(flange_targets(np.eye(4), T[None], np.eye(4))[0], T)
