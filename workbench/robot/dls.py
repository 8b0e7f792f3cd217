"""Damped least squares IK on SE(3) with pinocchio (:meth:`RobotModel.solve_ik_dls
<workbench.robot.kinematics.RobotModel.solve_ik_dls>`, whose docstring this follows): the solver for
arms without a closed form, and the refinement of closed-form poses the URDF's kinematics disagree with.

Units: poses 4x4 in mm, joints rad; pinocchio works in metres inside.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from workbench.frames import MM_PER_M


def dls_solve(
    robot,
    T_base_tool_targets: np.ndarray,
    q_seed: np.ndarray,
    *,
    pos_tol_mm: float,
    rot_tol_deg: float,
    stop_pos_mm: float,
    stop_rot_deg: float,
    max_iter: int,
    damping: float,
    lm_gain: float,
    max_step_rad: float,
    extrapolate: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`RobotModel.solve_ik_dls` of ``robot`` (a RobotModel) on the poses (n, 4, 4) mm: joints
    (n, nq) rad, success (n,), position (mm) and rotation (deg) errors (n,), the Jacobian's smallest
    singular values (n,) and the iterations (n,) (the IkResult's fields, which the model makes)."""
    T = np.asarray(T_base_tool_targets, dtype=float).reshape(-1, 4, 4)
    n = len(T)
    q = np.clip(np.asarray(q_seed, dtype=float).reshape(robot.nq), robot.lower, robot.upper)
    model, data, fid = robot.model, robot.data, robot.tool_id
    lo, hi = robot.lower, robot.upper
    eye6 = np.eye(6)
    stop_pos_m = stop_pos_mm / MM_PER_M
    stop_rot = np.radians(stop_rot_deg)

    Q = np.empty((n, robot.nq))
    pos_err = np.empty(n)
    rot_err = np.empty(n)
    J_best = np.zeros((n, 6, robot.nq))
    iters = np.zeros(n, dtype=int)
    sqrt = math.sqrt
    ok = np.zeros(n, dtype=bool)
    prev: list[np.ndarray] = []  # the last (up to) two successful solutions

    for i in range(n):
        Mt = T[i].copy()
        Mt[:3, 3] /= MM_PER_M
        Md = pin.SE3(Mt[:3, :3], Mt[:3, 3])
        if prev:
            q = prev[-1].copy()
            if extrapolate and len(prev) == 2:
                q = np.clip(2.0 * prev[-1] - prev[-2], lo, hi)
        best = (np.inf, q.copy(), np.inf, np.inf, None)
        stall = 0
        it = 0
        while True:
            pin.computeJointJacobians(model, data, q)
            oMf = pin.updateFramePlacement(model, data, fid)
            iMd = oMf.actInv(Md)
            t = iMd.translation
            e_pos = sqrt(float(t @ t))
            err = pin.log6(iMd).vector
            w = err[3:]
            e_rot = sqrt(float(w @ w))
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL)
            score = e_pos + e_rot  # metres + radians, both O(1) for an arm of metre size
            if score < best[0] * (1.0 - 1e-3):
                stall = 0
            else:
                stall += 1
            if score < best[0]:
                best = (score, q.copy(), e_pos, e_rot, J.copy())
            if (e_pos <= stop_pos_m and e_rot <= stop_rot) or it >= max_iter or stall >= 8:
                break
            Je = -pin.Jlog6(iMd.inverse()) @ J
            lam = damping + lm_gain * float(err @ err)
            v = -Je.T @ np.linalg.solve(Je @ Je.T + lam * eye6, err)
            vmax = float(np.abs(v).max())
            if vmax > max_step_rad:
                v *= max_step_rad / vmax
            q = np.minimum(np.maximum(q + v, lo), hi)
            it += 1
        _, qb, pe, re, Jb = best
        Q[i] = qb
        pos_err[i] = pe * MM_PER_M
        rot_err[i] = math.degrees(re)
        if Jb is not None:
            J_best[i] = Jb
        iters[i] = it
        ok[i] = pos_err[i] <= pos_tol_mm and rot_err[i] <= rot_tol_deg
        if ok[i]:
            prev = (prev + [qb])[-2:]
        q = qb

    sigma = np.linalg.svd(J_best, compute_uv=False)[:, -1] if n else np.zeros(0)  # batched
    return Q, ok, pos_err, rot_err, sigma, iters
