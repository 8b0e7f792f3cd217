"""The robot stages' shortcuts give the answers of the long way: the joint-limit prefilter, the
travel of sampled moves, the placement's line tests on a subset of lines and in one call
(workbench/robot/opw.py, geometry.py, reach.py)."""

from __future__ import annotations

import numpy as np
import pytest


def test_within_limits_some_turn_is_the_representatives_validity(robot):
    from workbench.robot.opw import nearest_representatives, within_limits_some_turn

    rng = np.random.default_rng(5)
    raw = rng.uniform(-4.0, 4.0, (4000, 8, 6))
    raw[::7, 3] = np.nan  # unreal branches
    valid = nearest_representatives(raw, robot.lower, robot.upper, np.zeros(6))[1]
    assert 0.05 < valid.mean() < 0.95
    np.testing.assert_array_equal(within_limits_some_turn(raw, robot.lower, robot.upper), valid)


def test_corner_travel_is_the_largest_corner_step(small_plate_world, robot):
    w = small_plate_world
    rng = np.random.default_rng(2)
    paths = [rng.uniform(robot.lower * 0.5, robot.upper * 0.5, (m, 6)) for m in (2, 5, 3)]
    frames, idx, pts = w._corners
    got = w._travel_and_frames(paths)[0]
    for Q, travel in zip(paths, got, strict=True):  # every corner of every object, one at a time
        F = robot.frame_poses_many(Q, frames)
        G = F[:, idx]  # (m, corners, 4, 4): each corner's frame
        X = np.einsum("mkij,kj->mki", G[..., :3, :3], pts) + G[..., :3, 3]
        assert travel == pytest.approx(np.linalg.norm(np.diff(X, axis=0), axis=2).max(), rel=1e-12)


@pytest.fixture(scope="module")
def channel():
    """The U-channel of the machined suite (many short lines, partly reachable) and its line samples."""
    from workbench.catalog import embedded_part
    from workbench.plan.pipeline import plan_part
    from workbench.robot.reach import line_samples

    plan = plan_part(embedded_part("u_channel"))
    return plan, line_samples(plan, 3)


def test_free_lines_on_some_lines_and_in_one_call_match_the_full_test(channel, cell, robot, monkeypatch):
    import workbench.robot.reach as reach
    from workbench.robot.collision import CollisionWorld

    plan, smp = channel
    world = CollisionWorld(robot, cell, part_vertices_mm=plan.mesh.vertices, part_faces=plan.mesh.faces)
    start = np.asarray(cell.T_base_part, dtype=float)
    L = smp.n_lines
    assert L >= 4
    only = np.arange(L) % 2 == 0
    seen = set()
    for x, y, rz in ((1600.0, 0.0, 0.0), (2500.0, 300.0, 90.0), (2650.0, -200.0, 45.0), (1200.0, 900.0, 0.0)):
        T = reach.placement_pose(start, x, y, rz)
        monkeypatch.setattr(reach, "ONE_CALL_CONFIGURATIONS", 0)  # configuration by configuration
        full = reach.free_lines(T, smp, cell, robot, world)[0]
        monkeypatch.setattr(reach, "ONE_CALL_CONFIGURATIONS", 10_000)  # every configuration in one call
        np.testing.assert_array_equal(reach.free_lines(T, smp, cell, robot, world)[0], full)
        some, frac = reach.free_lines(T, smp, cell, robot, world, only=only)
        np.testing.assert_array_equal(some, full & only)
        assert frac == pytest.approx(float((smp.area * some).sum() / smp.area.sum()))
        seen.add(int(full.sum()))
    assert len(seen) > 1 and max(seen) > 0 and min(seen) < L  # placements that run more and fewer lines


def test_a_line_tested_wherever_in_reach_and_free_nowhere_is_settled():
    from workbench.robot.line_reach import LineReach, note_free

    keys = [(1600.0, 0.0, 0.0, 0.0), (1800.0, 200.0, 90.0, 0.0), (2000.0, 0.0, 0.0, 150.0)]
    reach = np.array([[True, True, True], [True, False, True], [False, False, True]])  # (C, L)
    lr = LineReach(reach=reach, reach_any=reach.any(axis=0), tool_blocked=np.zeros(3, dtype=bool),
                   free_at=[None] * 3, tried=np.zeros(3, dtype=int), keys=keys, arm_any=np.ones(3, dtype=bool))  # fmt: skip
    note_free(lr, keys[0], np.zeros(3, dtype=bool))  # every line tested at placement 0: none free
    np.testing.assert_array_equal(lr.settled_nowhere, [False, True, False])  # line 1: in reach only there
    note_free(lr, keys[1], np.array([False, False, True]))  # line 2 free at placement 1
    np.testing.assert_array_equal(lr.settled_nowhere, [True, True, False])
    note_free(lr, keys[2], np.zeros(3, dtype=bool), np.zeros(3, dtype=bool))  # a run: nothing tested
    np.testing.assert_array_equal(lr.settled_nowhere, [True, True, False])
