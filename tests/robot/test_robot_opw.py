"""Closed-form OPW solutions checked by pinocchio FK (independent implementations)."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.robot.opw import _wrap, opw_inverse, opw_solutions


@pytest.fixture(scope="module")
def cell(either_cell):
    return either_cell  # this module runs for both cells


@pytest.fixture(scope="module")
def robot(cell):
    from workbench.robot.kinematics import RobotModel

    return RobotModel.from_cell(cell)



def test_opw_solutions_reproduce_the_target_through_pinocchio(robot, rng):
    Q = rng.uniform(robot.lower, robot.upper, (150, 6))
    T = robot.fk_many(Q)
    S = opw_inverse(T, robot.opw)
    assert S.shape == (150, 8, 6)
    n_checked = 0
    for i in range(len(Q)):
        valid = S[i][np.all(np.isfinite(S[i]), axis=1)]
        assert len(valid) >= 4  # a reachable pose has at least 4 closed-form branches
        F = np.array([robot.fk(q) for q in valid])
        assert np.max(np.linalg.norm(F[:, :3, 3] - T[i, :3, 3], axis=1)) < 1e-6
        assert np.max(np.abs(F[:, :3, :3] - T[i, :3, :3])) < 1e-9  # i.e. < 1e-7 deg
        # the joint set the pose came from is one of the solutions (up to 2 pi on each joint)
        assert np.min(np.max(np.abs(_wrap(valid - Q[i])), axis=1)) < 1e-7
        n_checked += len(valid)
    assert n_checked > 600


def test_opw_solutions_inside_limits_and_unreachable(robot, cell, scanner_down):
    from workbench.robot.kinematics import flange_targets

    T = flange_targets(cell.T_base_part, scanner_down(0, 0, 240)[None], cell.T_flange_scanner)[0]
    q, branch = opw_solutions(T, robot.lower, robot.upper, robot.opw)
    assert len(q) >= 2 and len(q) == len(branch)
    assert np.all(robot.within_limits(q))
    for qq in q:
        assert np.linalg.norm(robot.fk(qq)[:3, 3] - T[:3, 3]) < 1e-6
    # wrist flip of the same arm: q4 +- pi, q5 negated
    assert len(set(branch.tolist())) == len(branch)

    far = T.copy()
    far[:3, 3] = [5000.0, 0.0, 1000.0]
    assert np.all(np.isnan(opw_inverse(far, robot.opw)))
    q_far, _ = opw_solutions(far, robot.lower, robot.upper, robot.opw)
    assert q_far.shape == (0, 6)
