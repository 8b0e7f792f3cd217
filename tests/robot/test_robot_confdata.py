"""ABB confdata (cf1, cf4, cf6, cfx) on hand-checked joint sets."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.robot.kinematics import confdata
from workbench.robot.opw import OpwParameters


@pytest.fixture(scope="module")
def cell(either_cell):
    return either_cell  # this module runs for both cells


@pytest.fixture(scope="module")
def robot(cell):
    from workbench.robot.kinematics import RobotModel

    return RobotModel.from_cell(cell)



def deg(*a):
    return np.radians(np.array(a, dtype=float))


def test_confdata_hand_checked_irb6640():
    # home: everything in front, axis 5 = 0 counts as positive
    assert confdata(deg(0, 0, 0, 0, 0, 0)) == (0, 0, 0, 0)
    # quadrants: 100 -> 1, -10 -> -1, 200 -> 2; axis 5 negative -> cfx 1
    assert confdata(deg(100, 0, 0, -10, -30, 200)) == (1, -1, 2, 1)
    assert confdata(deg(-90.5, 0, 0, 270, 10, -181)) == (-2, 3, -3, 0)
    # lower arm 60 deg back, forearm level: wrist centre radial = 0.32 - 0.931 + 0.571 - 0.173 < 0
    assert confdata(deg(-45, -60, 0, 0, 45, 0)) == (-1, 0, 0, 4)
    # elbow bent back past the singularity (q3 < -80.07 deg): wrist centre behind the lower arm
    assert confdata(deg(0, 60, -120, 0, -30, 0)) == (0, 0, 0, 3)
    # just either side of the exact elbow singularity q3 = -atan2(c3, -a2) = -80.07 deg
    assert confdata(deg(0, 30, -85, 0, 10, 0))[3] == 2
    assert confdata(deg(0, 30, -75, 0, 10, 0))[3] == 0
    # behind axis 1 and behind the lower arm, axis 5 negative
    assert confdata(deg(0, -60, -150, 0, -10, 0)) == (0, 0, 0, 7)


def test_confdata_batch_matches_single(robot, rng):
    Q = rng.uniform(robot.lower, robot.upper, (50, 6))
    cf1, cf4, cf6, cfx = confdata(Q, robot.opw)
    for i, q in enumerate(Q):
        assert confdata(q, robot.opw) == (cf1[i], cf4[i], cf6[i], cfx[i])
    assert set(np.unique(cfx)) <= set(range(8))


def test_confdata_of_all_opw_branches_are_distinct(robot, rng):
    from workbench.robot.opw import opw_inverse

    Q = rng.uniform(robot.lower, robot.upper, (100, 6))
    S = opw_inverse(robot.fk_many(Q), robot.opw)
    full = np.all(np.isfinite(S), axis=(1, 2))
    assert full.sum() > 20
    for sols in S[full]:
        # the 8 closed-form branches are exactly the 8 cfx values (away from the singularities)
        assert sorted(confdata(sols, robot.opw)[3].tolist()) == list(range(8))


def test_confdata_elbow_singularity_moves_with_the_upper_arm(cell):
    """The lower-arm flag flips at q3 = -atan2(c3, -a2): -80.07 deg for the 2.55 m arm,
    -81.82 deg for the 2.80 m one (c3 = 1.392 m, the joint figures' joint_5 x)."""
    edge = -np.degrees(np.arctan2(cell.opw.c3, -cell.opw.a2))
    assert edge == pytest.approx({1.142: -80.07, 1.392: -81.82}[round(cell.opw.c3, 3)], abs=0.01)
    assert confdata(deg(0, 30, edge - 0.2, 0, 10, 0), cell.opw)[3] == 2
    assert confdata(deg(0, 30, edge + 0.2, 0, 10, 0), cell.opw)[3] == 0


def test_confdata_irb1660_reference_values():
    """cfx of IRB 1660 joint sets listed with their controller confdata in CEAD-group's
    py-opw-kinematics tests (src/axis_configuration.rs), with that robot's OPW parameters."""
    irb1660 = OpwParameters(
        a1=0.150,
        a2=-0.110,
        b=0.0,
        c1=0.4865,
        c2=0.700,
        c3=0.678,
        c4=0.135,
        offsets=(0.0, 0.0, -np.pi / 2, 0.0, 0.0, 0.0),
    )
    cases = [
        ((-103.1, -85.03, 19.06, -70.19, -35.87, 185.01), 5),
        ((-124.68, -61.16, -20.4, 56.41, -38.79, -24.56), 5),
        ((-103.1, -85.03, 19.06, 109.81, 35.87, 5.01), 4),
        ((-127.36, -62.29, -16.83, -120.65, 35.14, 156.58), 4),
    ]
    for q, cfx in cases:
        assert confdata(deg(*q), irb1660)[3] == cfx
