"""Closed-form (OPW) IK of whole pose batches against pinocchio's FK: the 2.55 cell and a 2.80 arm."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from workbench.robot.kinematics import RobotModel
from workbench.robot.opw import _wrap, opw_track

ROBOTS = Path(__file__).resolve().parents[2] / "robots"


@pytest.fixture(scope="module")
def cell_255():
    from workbench.robot.cell import load_cell

    return load_cell(ROBOTS / "abb_irb6640_180_255" / "cell.yaml")


@pytest.fixture(scope="module")
def robot_255(cell_255) -> RobotModel:
    return RobotModel.from_cell(cell_255)


@pytest.fixture(scope="module")
def robot_280(cell_255, tmp_path_factory) -> RobotModel:
    """The IRB 6640 with the 2.80 m forearm (joint_5 origin 1.392 m): the repository's 2.80 cell when
    it has one, else the 2.55 URDF with that origin, read from the URDF alone (no OPW given)."""
    cell_file = ROBOTS / "abb_irb6640_185_280" / "cell.yaml"
    if cell_file.is_file():
        from workbench.robot.cell import load_cell

        return RobotModel.from_urdf(load_cell(cell_file).urdf_path, "tool0")
    text = Path(cell_255.urdf_path).read_text()
    assert '<origin xyz="1.142 0 0"' in text
    urdf = tmp_path_factory.mktemp("irb280") / "irb6640_280.urdf"
    urdf.write_text(text.replace('<origin xyz="1.142 0 0"', '<origin xyz="1.392 0 0"'))
    return RobotModel.from_urdf(urdf, "tool0")


def _pin_fk(robot: RobotModel, q: np.ndarray) -> np.ndarray:
    """pinocchio's own FK (not the vectorised chain), tool pose in mm."""
    pin.forwardKinematics(robot.model, robot.data, q)
    T = pin.updateFramePlacement(robot.model, robot.data, robot.tool_id).homogeneous.copy()
    T[:3, 3] *= 1000.0
    return T


@pytest.mark.parametrize("which", ["255", "280"])
def test_solve_all_reproduces_random_poses_through_pinocchio(robot_255, robot_280, rng, which):
    r = robot_255 if which == "255" else robot_280
    assert r.closed_form is not None
    assert r.closed_form.c3 == pytest.approx(1.142 if which == "255" else 1.392)
    Q = rng.uniform(r.lower, r.upper, (400, 6))
    T = r.fk_many(Q)
    q, valid = r.solve_all(T)
    assert q.shape == (400, 8, 6) and valid.shape == (400, 8)
    assert valid.any(axis=1).all()  # every pose came from joints inside the limits
    assert np.isnan(q[~valid]).all() and np.isfinite(q[valid]).all()
    assert np.all(r.within_limits(q[valid]))
    # the joints the pose came from are one of the solutions (up to 2 pi)
    gap = np.where(valid, np.max(np.abs(_wrap(q - Q[:, None])), axis=-1), np.inf).min(axis=1)
    assert gap.max() < 1e-7
    # every valid solution of a sample reproduces the pose through pinocchio itself
    for i in range(0, 400, 20):
        for s in q[i][valid[i]]:
            F = _pin_fk(r, s)
            assert np.linalg.norm(F[:3, 3] - T[i, :3, 3]) < 1e-6
            assert np.abs(F[:3, :3] - T[i, :3, :3]).max() < 1e-9


def test_the_280_arm_reaches_where_the_255_cannot(robot_255, robot_280):
    T = robot_280.fk_many(np.array([[0.0, 1.2, -0.3, 0.0, 0.5, 0.0]]))
    assert robot_280.solve_all(T)[1].any()
    assert not robot_255.solve_all(T)[1].any()  # 25 cm further than the 2.55 arm's forearm


def test_cell_parameters_that_do_not_match_the_urdf_are_not_used(cell_255):
    wrong = cell_255.opw.__class__(**{**cell_255.opw.__dict__, "c3": 1.392})
    r = RobotModel.from_urdf(cell_255.urdf_path, "tool0", opw=wrong)
    assert r.closed_form is not None and r.closed_form.c3 == pytest.approx(1.142)  # read from the URDF
    assert r.opw is wrong  # confdata keeps what the cell says


def test_tracked_closed_form_equals_dls_along_a_line(robot, cell, scanner_down):
    from workbench.robot.kinematics import flange_targets

    T = np.array([scanner_down(x, 30.0, 240.0) for x in np.arange(-150.0, 150.0, 1.0)])
    F = flange_targets(cell.T_base_part, T, cell.T_flange_scanner)
    for seed in robot.seed_configurations(F[0]):
        closed = robot.solve_ik(F, seed, method="closed")
        dls = robot.solve_ik(F, seed, method="dls")
        assert closed.all_success and dls.all_success
        assert np.abs(closed.q - dls.q).max() < 1e-6
        np.testing.assert_allclose(closed.sigma_min, dls.sigma_min, atol=1e-9)
        assert np.array_equal(closed.near_singular, dls.near_singular)


def test_tracking_follows_the_wrist_through_q5_zero_and_reports_failures(robot):
    s = np.linspace(-1.0, 1.0, 200)[:, None]  # q5 from -0.3 to 0.3 rad, never exactly 0
    Q = np.array([0.2, 0.4, -0.3, 0.6, 0.0, 0.3]) + s * np.array([0.0, 0.0, 0.0, 0.0, 0.3, 0.0])
    T = robot.fk_many(Q)
    q, ok = opw_track(T, robot.closed_form, robot.lower, robot.upper, Q[0])
    assert ok.all()
    assert np.abs(q - Q).max() < 1e-6  # continuous through the singularity, not flipped
    far = T.copy()
    far[50:60, :3, 3] = [5000.0, 0.0, 1000.0]
    res = robot.solve_ik(far, Q[0])
    assert not res.success[50:60].any() and res.success[:50].all() and res.success[60:].all()
    assert np.all(np.isfinite(res.q)) and res.pos_err_mm[50:60].min() > 1000.0


def test_a_generic_arm_has_no_closed_form(ur10_urdf):
    ur = RobotModel.from_urdf(ur10_urdf, "tool0")
    assert ur.closed_form is None
    with pytest.raises(Exception, match="no closed-form IK"):
        ur.solve_all(np.eye(4)[None])


CELLS = sorted((Path(__file__).resolve().parents[2] / "robots").glob("*/cell.yaml"))


@pytest.mark.parametrize("cell_file", CELLS, ids=[p.parent.name for p in CELLS])
def test_every_cell_of_the_repository_has_a_checked_closed_form(cell_file, rng):
    from workbench.robot.cell import load_cell

    r = RobotModel.from_cell(load_cell(cell_file))
    assert r.closed_form is not None
    Q = rng.uniform(r.lower, r.upper, (200, 6))
    T = r.fk_many(Q)
    q, valid = r.solve_all(T)
    assert valid.any(axis=1).all()
    F = r.fk_many(q[valid])
    assert np.abs(F[:, :3, 3] - np.repeat(T, valid.sum(axis=1), axis=0)[:, :3, 3]).max() < 1e-6
