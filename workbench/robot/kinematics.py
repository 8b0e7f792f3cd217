"""Robot kinematics at the robot boundary: pinocchio FK / Jacobians, DLS IK, OPW seeds, confdata.

Units: the API takes and returns millimetres (poses 4x4 ``T_base_tool`` in mm) and radians; the
pinocchio model inside is in metres (URDF) and converts at this boundary.

Contents
- :class:`RobotModel`: a serial revolute arm from a URDF (``from_urdf``), ``fk``, batched
  ``fk_many`` / ``frame_poses_many`` / ``sigma_min_many`` (vectorised numpy over the joint chain),
  joint and velocity limits, ``solve_ik`` and ``solve_ik_configurations`` (the same from several
  arm configurations of the first pose). ``solve_ik`` is closed-form (OPW, vectorised, checked by
  the URDF's forward kinematics, refined by damped least squares where the check fails) when the
  arm is ortho-parallel with a spherical wrist, else damped least squares on SE(3), warm-started
  along the sequence. ``solve_all`` gives every configuration of many poses at once.
- :func:`flange_targets`: equation (3) of the seed article, scanner poses -> flange poses.
- The closed-form OPW solver (re-exported from :mod:`workbench.robot.opw`).
- :func:`confdata`: ABB's robot configuration data (cf1, cf4, cf6, cfx).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from workbench.frames import MM_PER_M, invert_pose
from workbench.robot.confdata import confdata
from workbench.robot.errors import RobotError
from workbench.robot.mimic import MimicLink, strip_mimic
from workbench.robot.opw import (
    IRB6640_OPW,
    OPW_BRANCHES,
    OpwParameters,
    opw_forward,
    opw_from_chain,
    opw_inverse,
    opw_solutions,
    opw_solve_all,
    opw_track_seeds,
)

__all__ = [
    "IRB6640_OPW",
    "OPW_BRANCHES",
    "IkResult",
    "OpwParameters",
    "RobotModel",
    "confdata",
    "flange_targets",
    "opw_forward",
    "opw_inverse",
    "opw_solutions",
    "opw_solve_all",
]

def _axis_rotations(axis: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Rotations (n, 3, 3) about a unit axis by angles theta (n,) rad (Rodrigues)."""
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    c, s = np.cos(theta), np.sin(theta)
    return np.eye(3)[None] + s[:, None, None] * K[None] + (1.0 - c)[:, None, None] * (K @ K)[None]


_AXES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0)}


def flange_targets(
    T_base_part: np.ndarray, T_part_scanner: np.ndarray, T_flange_scanner: np.ndarray
) -> np.ndarray:
    """Equation (3) of the seed article: the flange poses that put the scanner at the given poses.

    ``T_base_flange = T_base_part @ T_part_scanner @ inv(T_flange_scanner)`` for every scanner
    pose ``T_part_scanner`` (n, 4, 4) in the part frame; all in mm. Returns (n, 4, 4) mm.
    This is the only place where the hand-eye transform is undone.
    """
    T_base_part = np.asarray(T_base_part, dtype=float)
    T_part_scanner = np.asarray(T_part_scanner, dtype=float)
    T_scanner_flange = invert_pose(np.asarray(T_flange_scanner, dtype=float))
    return T_base_part @ T_part_scanner @ T_scanner_flange


@dataclass(frozen=True, eq=False)
class IkResult:
    """Joint solutions of a sequence of tool poses.

    Attributes:
        q: (n, nq) joint angles, rad (the best iterate when a pose failed).
        success: (n,) position error <= pos_tol_mm and orientation error <= rot_tol_deg.
        pos_err_mm: (n,) distance between reached and target tool origin, mm.
        rot_err_deg: (n,) angle of the rotation between reached and target tool frame, deg.
        near_singular: (n,) smallest singular value of the 6 x nq tool Jacobian (linear rows in
            m/rad, angular rows in rad/rad) below ``singular_sigma`` (default 0.02; for the IRB 6640
            that is |q5| < ~2.1 deg at the wrist or ~2.7 deg from the stretched-elbow singularity).
        near_limit: (n,) some joint within ``limit_margin_deg`` of a limit.
        sigma_min: (n,) that smallest singular value.
        iterations: (n,) solver iterations spent on each pose.
        joint_poses: (n, njoints, 4, 4) the joint frames (m) at ``q`` when the solver has them (the
            closed form on a chain arm; for :meth:`RobotModel.frame_poses_many`), else None.
    """

    q: np.ndarray
    success: np.ndarray
    pos_err_mm: np.ndarray
    rot_err_deg: np.ndarray
    near_singular: np.ndarray
    near_limit: np.ndarray
    sigma_min: np.ndarray
    iterations: np.ndarray
    joint_poses: np.ndarray | None = None

    @property
    def all_success(self) -> bool:
        """True when every pose was solved."""
        return bool(np.all(self.success))

    def __len__(self) -> int:
        return len(self.success)


class RobotModel:
    """A serial arm of revolute joints from a URDF, with its tool (flange) frame.

    Poses in and out are 4x4 in millimetres; joints in radians. Not thread-safe (one pinocchio
    ``Data`` per instance).
    """

    def __init__(
        self,
        model: pin.Model,
        tool_frame: str,
        urdf_path: Path | None = None,
        opw: OpwParameters | None = None,
        mimic: tuple[MimicLink, ...] = (),
        cable_wrap: tuple[tuple[str, float, float], ...] = (),
    ) -> None:
        if not model.existFrame(tool_frame):
            names = ", ".join(f.name for f in model.frames if f.type == pin.FrameType.BODY)
            raise RobotError(f"tool frame {tool_frame!r} is not in the robot model; its links are: {names}")
        if model.nq != model.nv or any(j.nq != 1 for j in model.joints[1:]):
            raise RobotError(
                "only arms of 1-dof joints (revolute or prismatic with limits) are supported; "
                "this model has continuous or multi-dof joints"
            )
        self.model = model
        self.data = model.createData()
        self.tool_frame = tool_frame
        self.tool_id = model.getFrameId(tool_frame)
        self.urdf_path = urdf_path
        self.opw = opw
        self.mimic = {m.link: m for m in mimic}
        self.nq = model.nq
        self.joint_names: tuple[str, ...] = tuple(model.names[1:])
        self.urdf_lower = np.array(model.lowerPositionLimit, dtype=float)
        self.urdf_upper = np.array(model.upperPositionLimit, dtype=float)
        self.lower, self.upper = self.urdf_lower.copy(), self.urdf_upper.copy()
        self.cable_wrap = tuple(cable_wrap)
        for name, lo, hi in self.cable_wrap:
            if name not in self.joint_names:
                raise RobotError(f"cable-wrap limits for {name!r}, which is not a joint of the robot model")
            i = self.joint_names.index(name)
            self.lower[i], self.upper[i] = max(self.lower[i], lo), min(self.upper[i], hi)
        self.velocity_limits = np.array(model.velocityLimit, dtype=float)
        for a in (self.lower, self.upper, self.urdf_lower, self.urdf_upper, self.velocity_limits):
            a.setflags(write=False)
        if not np.all(np.isfinite(self.lower) & np.isfinite(self.upper)) or np.any(self.lower > self.upper):
            raise RobotError("every joint needs finite lower <= upper position limits in the URDF")
        self._placements: dict[str, tuple[int, np.ndarray]] = {}
        self._chain = self._build_chain()
        self._principal: list | None = None  # _joint_poses_many: (k, sign) of each principal joint axis
        self.closed_form = self._closed_form_parameters(opw)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_urdf(
        cls,
        urdf_path: str | Path,
        tool_frame: str = "tool0",
        opw: OpwParameters | None = None,
        cable_wrap: tuple[tuple[str, float, float], ...] = (),
    ) -> RobotModel:
        """Load a URDF (no meshes needed). ``opw`` optionally enables closed-form seeds.

        Mimic joints (e.g. a balancer following joint 2) are not joints of the model: their links
        are moved from the joint they follow (:class:`MimicLink`). ``cable_wrap`` (joint name,
        lower, upper rad) narrows those joints' limits (``lower`` / ``upper``; the URDF's stay in
        ``urdf_lower`` / ``urdf_upper``): the IK, the OPW seeds and every limit check keep to them."""
        import xml.etree.ElementTree as ET

        path = Path(urdf_path)
        if not path.is_file():
            raise RobotError(f"URDF file {path} does not exist")
        try:
            text, mimics = strip_mimic(path.read_text(encoding="utf-8"))
            model = pin.buildModelFromXML(text)
        except (RuntimeError, ValueError, OSError, ET.ParseError, AttributeError) as exc:
            raise RobotError(f"URDF file {path} cannot be read by pinocchio: {exc}") from None
        names = list(model.names[1:])
        links = []
        for link, joint, mult, off, axis in mimics:
            if joint not in names:
                raise RobotError(f"URDF file {path}: link {link} mimics joint {joint!r}, which is not a joint")
            links.append(MimicLink(link, names.index(joint), mult, off, axis))
        return cls(model, tool_frame, urdf_path=path, opw=opw, mimic=tuple(links), cable_wrap=cable_wrap)

    @classmethod
    def from_cell(cls, cell) -> RobotModel:
        """The robot of a :class:`~workbench.robot.cell.Cell`: its URDF, tool frame and, when the
        cell file gives them, OPW parameters for closed-form seeds and cable-wrap limits."""
        return cls.from_urdf(
            cell.urdf_path, cell.tool_frame, opw=getattr(cell, "opw", None), cable_wrap=getattr(cell, "cable_wrap", ())
        )

    def _build_chain(self) -> list[tuple[int, np.ndarray, np.ndarray | None]] | None:
        """(parent, placement 4x4 in m, unit axis) per joint for the vectorised FK, or None."""
        chain = []
        for i in range(1, self.model.njoints):
            j = self.model.joints[i]
            name = j.shortname()
            if name in _AXES:
                axis = np.array(_AXES[name])
            elif name == "JointModelRevoluteUnaligned":
                axis = np.array(j.extract().axis, dtype=float).reshape(3)
            else:
                return None
            chain.append((int(self.model.parents[i]), self.model.jointPlacements[i].homogeneous.copy(), axis))
        return chain

    def _closed_form_parameters(self, opw: OpwParameters | None) -> OpwParameters | None:
        """OPW parameters that reproduce this URDF's tool pose (the cell's, else read from the
        chain), checked on 64 random joint vectors to 1e-6 mm / 1e-9; None: no closed form."""
        if self.nq != 6 or self._chain is None:
            return None
        tool = self.model.frames[self.tool_id]
        candidates = [opw] if opw is not None else []
        if int(tool.parentJoint) == 6 and all(p == i for i, (p, _, _) in enumerate(self._chain)):
            read = opw_from_chain([c[1] for c in self._chain], [c[2] for c in self._chain],
                                  tool.placement.homogeneous)  # fmt: skip
            if read is not None:
                candidates.append(read)
        Q = np.random.default_rng(6).uniform(self.lower, self.upper, (64, 6))
        F = self.fk_many(Q)
        for params in candidates:
            G = opw_forward(Q, params)
            if np.abs(G[:, :3, 3] - F[:, :3, 3]).max() < 1e-6 and np.abs(G[:, :3, :3] - F[:, :3, :3]).max() < 1e-9:
                return params
        return None

    # ------------------------------------------------------------------ forward kinematics
    def _frame_id(self, frame: str) -> int:
        if not self.model.existFrame(frame):
            raise RobotError(f"frame {frame!r} is not in the robot model")
        return self.model.getFrameId(frame)

    def _frame_placement(self, frame: str) -> tuple[int, np.ndarray]:
        """(parent joint index, placement 4x4 in m in that joint's frame) of a frame, looked up once."""
        cache = self._placements
        if frame not in cache:
            f = self.model.frames[self._frame_id(frame)]
            cache[frame] = (int(f.parentJoint), f.placement.homogeneous.copy())
        return cache[frame]

    def fk(self, q: np.ndarray, frame: str | None = None) -> np.ndarray:
        """Pose of the tool frame (or ``frame``) in the base frame, 4x4 in mm."""
        q = np.asarray(q, dtype=float).reshape(self.nq)
        if frame in self.mimic:
            return self.frame_poses_many(q[None], (frame,))[0, 0]
        fid = self.tool_id if frame is None else self._frame_id(frame)
        pin.forwardKinematics(self.model, self.data, q)
        T = pin.updateFramePlacement(self.model, self.data, fid).homogeneous.copy()
        T[:3, 3] *= MM_PER_M
        return T

    def _joint_poses_many(self, Q: np.ndarray) -> np.ndarray:
        """Joint frames (n, njoints, 4, 4) in metres (index 0 = universe)."""
        n = len(Q)
        out = np.empty((n, self.model.njoints, 4, 4))
        out[:, 0] = np.eye(4)
        if self._chain is None:
            for k, q in enumerate(Q):
                pin.forwardKinematics(self.model, self.data, q)
                for i in range(1, self.model.njoints):
                    out[k, i] = self.data.oMi[i].homogeneous
            return out
        if self._principal is None:  # per joint (k, sign) of a principal axis, else None: worked out once
            self._principal = []
            for _, _, axis in self._chain:
                k = int(np.argmax(np.abs(axis)))
                self._principal.append((k, np.sign(axis[k])) if abs(abs(axis[k]) - 1.0) < 1e-12 else None)
        for i, ((parent, M, axis), principal) in enumerate(zip(self._chain, self._principal, strict=True), start=1):
            th = Q[:, i - 1]
            c, s = np.cos(th), np.sin(th)
            if principal is not None:  # a principal axis: turn two columns of parent @ M
                k, sign = principal
                A = out[:, i]
                np.matmul(out[:, parent], M, out=A)
                j1, j2 = (k + 1) % 3, (k + 2) % 3
                s = s * sign
                a, b = A[:, :3, j1].copy(), A[:, :3, j2]
                A[:, :3, j1] = c[:, None] * a + s[:, None] * b
                A[:, :3, j2] = c[:, None] * b - s[:, None] * a
                continue
            K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
            R = np.eye(3)[None] + s[:, None, None] * K[None] + (1.0 - c)[:, None, None] * (K @ K)[None]
            local = np.empty((n, 4, 4))
            local[:, :3, :3] = M[:3, :3] @ R
            local[:, :3, 3] = M[:3, 3]
            local[:, 3] = (0.0, 0.0, 0.0, 1.0)
            out[:, i] = out[:, parent] @ local
        return out

    def frame_poses_many(self, Q: np.ndarray, frames: list[str] | tuple[str, ...],
                         joint_poses: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
        """Poses of several frames for many joint vectors: (n, len(frames), 4, 4) in mm.
        ``joint_poses``: the joint frames at Q when the caller has them (:attr:`IkResult.joint_poses`)."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        if Q.ndim != 2 or Q.shape[1] != self.nq:
            raise RobotError(f"joint vectors must have shape (n, {self.nq}), got {Q.shape}")
        oMi = self._joint_poses_many(Q) if joint_poses is None else joint_poses
        out = np.empty((len(Q), len(frames), 4, 4))
        for k, name in enumerate(frames):
            parent, placement = self._frame_placement(name)
            out[:, k] = oMi[:, parent] @ placement
            m = self.mimic.get(name)
            if m is not None:
                R = _axis_rotations(np.asarray(m.axis), m.multiplier * Q[:, m.source] + m.offset)
                out[:, k, :3, :3] = out[:, k, :3, :3] @ R
        out[..., :3, 3] *= MM_PER_M
        return out

    def fk_many(self, Q: np.ndarray) -> np.ndarray:
        """Tool poses for joint vectors (n, nq): (n, 4, 4) in mm (vectorised over n)."""
        return self.frame_poses_many(Q, (self.tool_frame,))[:, 0]

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Tool Jacobian (6, nq) in the tool's LOCAL frame; linear rows in m/rad."""
        pin.computeJointJacobians(self.model, self.data, np.asarray(q, dtype=float))
        return pin.getFrameJacobian(self.model, self.data, self.tool_id, pin.LOCAL).copy()

    # ------------------------------------------------------------------ limits
    def within_limits(self, Q: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """(n,) every joint inside its position limits (``tol`` rad of slack)."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        return np.all((Q >= self.lower - tol) & (Q <= self.upper + tol), axis=1)

    def near_limit(self, Q: np.ndarray, margin_deg: float = 5.0) -> np.ndarray:
        """(n,) some joint within ``margin_deg`` of a position limit."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        m = np.radians(margin_deg)
        return np.any((Q < self.lower + m) | (Q > self.upper - m), axis=1)

    def sigma_min_many(self, Q: np.ndarray) -> np.ndarray:
        """Smallest singular value (n,) of the 6 x nq tool Jacobian at each joint vector (n, nq)."""
        return self._tool_and_sigma(np.atleast_2d(np.asarray(Q, dtype=float)))[1]

    def _tool_and_sigma(self, Q: np.ndarray, sigma: bool = True,
                        joint_poses: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """Tool poses (n, 4, 4) mm and the Jacobian's smallest singular values (n,) in one pass.

        Vectorised from the joint frames: column i is ``(z_i x (p - o_i), z_i)`` in the base frame
        (m/rad, rad/rad); rotating both halves into the tool frame (pinocchio's LOCAL Jacobian) is
        orthogonal, so the singular values are the same; sigma_min = sqrt(smallest eigenvalue of
        J^T J) (eigvalsh of the 6 x 6 Gram matrices is faster than a batched SVD). ``sigma=False``:
        the tool poses only (the singular values NaN); ``joint_poses``: :meth:`_joint_poses_many` of Q.
        """
        if self._chain is None or not len(Q):
            sig = np.array([np.linalg.svd(self.jacobian(q), compute_uv=False)[-1] for q in Q])
            return self.fk_many(Q) if len(Q) else np.zeros((0, 4, 4)), sig
        oMi = self._joint_poses_many(Q) if joint_poses is None else joint_poses
        parent, placement = self._frame_placement(self.tool_frame)
        F = oMi[:, parent] @ placement
        if not sigma:
            F[:, :3, 3] *= MM_PER_M
            return F, np.full(len(Q), np.nan)
        p = F[:, :3, 3]
        J = np.empty((len(Q), 6, self.nq))
        z = J[:, 3:]  # (n, 3, nq): the joint axes in the base frame
        for i, (_, _, axis) in enumerate(self._chain, start=1):
            z[:, :, i - 1] = oMi[:, i, :3, :3] @ axis
        r = p[:, :, None] - np.swapaxes(oMi[:, 1:, :3, 3], 1, 2)  # (n, 3, nq): tool origin from each joint
        # z x r, all columns at once (the products and differences of np.cross, in its order)
        J[:, 0] = z[:, 1] * r[:, 2] - z[:, 2] * r[:, 1]
        J[:, 1] = z[:, 2] * r[:, 0] - z[:, 0] * r[:, 2]
        J[:, 2] = z[:, 0] * r[:, 1] - z[:, 1] * r[:, 0]
        gram = np.swapaxes(J, 1, 2) @ J
        sigma = np.sqrt(np.clip(np.linalg.eigvalsh(gram)[:, 0], 0.0, None))
        F[:, :3, 3] *= MM_PER_M
        return F, sigma

    # ------------------------------------------------------------------ inverse kinematics
    def solve_all(
        self, T_base_tool: np.ndarray, q_ref: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Every arm configuration of many tool poses at once (closed form, vectorised).

        ``T_base_tool`` (n, 4, 4) mm -> ``q (n, 8, 6)`` rad, ``valid (n, 8)`` (real and inside the
        joint limits; NaN where not); joints of range > 2 pi nearest ``q_ref`` (6,) or (n, 6).
        Needs the closed form (:attr:`closed_form`; RobotError otherwise).
        """
        if self.closed_form is None:
            raise RobotError(
                "this robot has no closed-form IK (not an ortho-parallel arm with a spherical wrist in the "
                "ROS-Industrial layout, and no matching OPW parameters in the cell): use solve_ik"
            )
        return opw_solve_all(T_base_tool, self.closed_form, self.lower, self.upper, q_ref)

    def pose_errors(
        self, Q: np.ndarray, T_target: np.ndarray, F: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(position error mm, rotation error deg), each (n,), of the tool at ``Q`` (or at the tool
        poses ``F`` (n, 4, 4) mm already computed from it) against the targets."""
        F = self.fk_many(Q) if F is None else F
        T_target = np.asarray(T_target, dtype=float).reshape(-1, 4, 4)
        pos = np.linalg.norm(F[:, :3, 3] - T_target[:, :3, 3], axis=1)
        Rd = np.swapaxes(F[:, :3, :3], 1, 2) @ T_target[:, :3, :3]
        skew = np.stack([Rd[:, 2, 1] - Rd[:, 1, 2], Rd[:, 0, 2] - Rd[:, 2, 0], Rd[:, 1, 0] - Rd[:, 0, 1]], axis=1)
        cos = (np.trace(Rd, axis1=1, axis2=2) - 1.0) / 2.0
        rot = np.degrees(np.arctan2(0.5 * np.linalg.norm(skew, axis=1), cos))
        return pos, rot

    def solve_ik(
        self,
        T_base_tool_targets: np.ndarray,
        q_seed: np.ndarray,
        *,
        method: str = "auto",
        pos_tol_mm: float = 0.01,
        rot_tol_deg: float = 0.01,
        singular_sigma: float = 0.02,
        limit_margin_deg: float = 5.0,
        solutions: np.ndarray | None = None,
        **dls_options,
    ) -> IkResult:
        """Joint solutions of a sequence of tool poses (n, 4, 4) mm, followed from ``q_seed``.

        ``method``: "closed" (OPW closed form followed along the sequence, :func:`opw_track`, each
        solution checked by the URDF's forward kinematics and refined by damped least squares
        where the check fails), "dls" (:meth:`solve_ik_dls`, whose options ``dls_options`` are) or
        "auto" (closed form when the arm has one); ``solutions``: the closed form's raw branches
        (n, 8, 6) (:func:`opw_inverse` with :attr:`closed_form`) when the caller has them. A failed pose returns the last solved joints
        (or the seed) with their errors and ``success = False``; it never raises.
        """
        if method == "auto":
            method = "closed" if self.closed_form is not None else "dls"
        if method == "dls" or self.closed_form is None:
            if method == "closed":
                raise RobotError("this robot has no closed-form IK: use method='dls' or 'auto'")
            return self.solve_ik_dls(
                T_base_tool_targets, q_seed, pos_tol_mm=pos_tol_mm, rot_tol_deg=rot_tol_deg,
                singular_sigma=singular_sigma, limit_margin_deg=limit_margin_deg, **dls_options,
            )  # fmt: skip
        if method != "closed":
            raise RobotError(f"unknown IK method {method!r}: use 'auto', 'closed' or 'dls'")
        return self._solve_closed(
            T_base_tool_targets, np.asarray(q_seed, dtype=float).reshape(1, self.nq), pos_tol_mm, rot_tol_deg,
            singular_sigma, limit_margin_deg, solutions,
        )[0]  # fmt: skip

    def _solve_closed(self, T_base_tool_targets: np.ndarray, seeds: np.ndarray, pos_tol_mm: float, rot_tol_deg: float,
                      singular_sigma: float, limit_margin_deg: float, solutions: np.ndarray | None,
                      with_sigma: bool = True, with_joint_poses: bool = False) -> list[IkResult]:  # fmt: skip
        """:meth:`solve_ik` by the closed form of one pose sequence (n, 4, 4) mm from each of ``seeds``
        (S, nq) rad, vectorised over the seeds: one result per seed. ``with_sigma=False``: the
        Jacobian's singular values only where damped least squares refined a pose (NaN elsewhere,
        for :meth:`sigma_min_many` when needed; ``near_singular`` False there); ``with_joint_poses``:
        keep the joint frames in the results (:attr:`IkResult.joint_poses`)."""
        T = np.asarray(T_base_tool_targets, dtype=float).reshape(-1, 4, 4)
        n = len(T)
        seeds = np.clip(np.asarray(seeds, dtype=float).reshape(-1, self.nq), self.lower, self.upper)
        S = len(seeds)
        QS, solvedS = opw_track_seeds(T, self.closed_form, self.lower, self.upper, seeds, raw=solutions)
        for j in range(S):  # failed poses keep the last solved joints (the seed before any)
            Q, solved = QS[j], solvedS[j]
            if not solved.all():
                last = np.maximum.accumulate(np.where(solved, np.arange(n), -1))
                Q[~solved] = np.where((last >= 0)[:, None], Q[np.maximum(last, 0)], seeds[j])[~solved]
        Qall = QS.reshape(S * n, self.nq)
        jp_all = self._joint_poses_many(Qall) if self._chain is not None and n else None  # kept for the caller
        F, sigma_all = self._tool_and_sigma(Qall, with_sigma, jp_all)
        T_all = np.broadcast_to(T, (S, n, 4, 4)).reshape(S * n, 4, 4)
        pos_all, rot_all = self.pose_errors(Qall, T_all, F) if n else (np.zeros(0), np.zeros(0))
        near_all = self.near_limit(Qall, limit_margin_deg)
        out = []
        for j in range(S):
            rows = slice(j * n, (j + 1) * n)
            Q, solved = QS[j], solvedS[j]
            pos, rot, sigma = pos_all[rows], rot_all[rows], sigma_all[rows]  # views: the seeds' rows are apart
            iters = np.zeros(n, dtype=int)
            ok = solved & (pos <= pos_tol_mm) & (rot <= rot_tol_deg)
            off = np.flatnonzero(solved & ~ok)
            near = near_all[rows]
            jp = None if jp_all is None or not with_joint_poses else jp_all[rows]
            if len(off):  # the closed form missed the URDF's pose: damped least squares from there
                for i in off:
                    r = self.solve_ik_dls(T[i : i + 1], Q[i], pos_tol_mm=pos_tol_mm, rot_tol_deg=rot_tol_deg)
                    Q[i], pos[i], rot[i], ok[i], iters[i] = r.q[0], r.pos_err_mm[0], r.rot_err_deg[0], r.success[0], r.iterations[0]
                    sigma[i] = r.sigma_min[0]
                near = self.near_limit(Q, limit_margin_deg)
                if jp is not None:
                    jp[off] = self._joint_poses_many(Q[off])
            out.append(IkResult(
                q=Q, success=ok, pos_err_mm=pos, rot_err_deg=rot, near_singular=sigma < singular_sigma,
                near_limit=near, sigma_min=sigma, iterations=iters, joint_poses=jp,
            ))  # fmt: skip
        return out

    def solve_ik_dls(
        self,
        T_base_tool_targets: np.ndarray,
        q_seed: np.ndarray,
        *,
        pos_tol_mm: float = 0.01,
        rot_tol_deg: float = 0.01,
        stop_pos_mm: float = 1e-6,
        stop_rot_deg: float = 1e-6,
        max_iter: int = 100,
        damping: float = 1e-10,
        lm_gain: float = 1e-3,
        max_step_rad: float = 0.5,
        extrapolate: bool = True,
        singular_sigma: float = 0.02,
        limit_margin_deg: float = 5.0,
    ) -> IkResult:
        """Joint solutions of a sequence of tool poses (n, 4, 4) mm, warm-started along it.

        Each pose is solved by damped least squares on SE(3) (pinocchio's IK example style): the
        error is ``log6(T_cur^-1 T_target)`` in the tool frame, its Jacobian
        ``-Jlog6(T_target^-1 T_cur) @ J_local``, the step ``v = -J^T (J J^T + lambda I)^-1 e`` with
        ``lambda = damping + lm_gain * |e|^2`` (Levenberg-Marquardt-like: Newton near the solution,
        damped far away), each joint step at most ``max_step_rad``, the joints clamped into their
        limits after every step. It iterates until ``stop_pos_mm`` / ``stop_rot_deg`` (far below the
        success tolerances), ``max_iter`` or stagnation. Pose 0 starts from ``q_seed``; pose i from
        the last successful solution, linearly extrapolated from the two before it when
        ``extrapolate``. A failed pose returns its best iterate and ``success = False``; it never
        raises for an unreachable pose.
        """
        from workbench.robot.dls import dls_solve

        Q, ok, pos, rot, sigma, iters = dls_solve(
            self, T_base_tool_targets, q_seed, pos_tol_mm=pos_tol_mm, rot_tol_deg=rot_tol_deg, stop_pos_mm=stop_pos_mm,
            stop_rot_deg=stop_rot_deg, max_iter=max_iter, damping=damping, lm_gain=lm_gain, max_step_rad=max_step_rad,
            extrapolate=extrapolate,
        )  # fmt: skip
        return IkResult(q=Q, success=ok, pos_err_mm=pos, rot_err_deg=rot, near_singular=sigma < singular_sigma,
                        near_limit=self.near_limit(Q, limit_margin_deg), sigma_min=sigma, iterations=iters)  # fmt: skip

    def seed_configurations(self, T_base_tool: np.ndarray, q_ref: np.ndarray | None = None) -> np.ndarray:
        """Closed-form (OPW) joint solutions of one tool pose inside the limits: (k, nq), k <= 8.

        Needs ``opw`` parameters (RobotError otherwise); wrist joints of range > 2 pi take the
        value nearest ``q_ref`` (default zeros).
        """
        params = self.closed_form if self.closed_form is not None else self.opw
        if params is None:
            raise RobotError(
                "this robot model has no OPW parameters: pass opw=... to from_urdf for closed-form seeds"
            )
        q, _ = opw_solutions(T_base_tool, self.lower, self.upper, params, q_ref=q_ref)
        return q

    def solve_ik_configurations(
        self,
        T_base_tool_targets: np.ndarray,
        seeds: np.ndarray | None = None,
        **kwargs,
    ) -> list[IkResult]:
        """:meth:`solve_ik` of the whole sequence once per seed of the first pose.

        ``seeds`` (k, nq) default to the OPW solutions of the first pose (every arm configuration:
        front/back, elbow up/down, wrist flip, inside the joint limits). Returns one result per
        seed, in the seeds' order; empty when the first pose has no closed-form solution. By the
        closed form (``method`` "auto" or "closed" on an arm that has one) all seeds are solved in
        one vectorised pass, with the same answers as one :meth:`solve_ik` per seed; there
        ``with_sigma=False`` leaves the singular values to the caller and ``with_joint_poses=True``
        keeps the joint frames (see :meth:`_solve_closed`).
        """
        T = np.asarray(T_base_tool_targets, dtype=float).reshape(-1, 4, 4)
        if seeds is None:
            seeds = self.seed_configurations(T[0])
        seeds = np.atleast_2d(np.asarray(seeds, dtype=float))
        with_sigma, with_joint_poses = kwargs.pop("with_sigma", True), kwargs.pop("with_joint_poses", False)
        closed_keys = {"method", "pos_tol_mm", "rot_tol_deg", "singular_sigma", "limit_margin_deg", "solutions"}
        if self.closed_form is None or kwargs.get("method", "auto") not in ("auto", "closed") or set(kwargs) - closed_keys:
            return [self.solve_ik(T, s, **kwargs) for s in seeds]
        if not len(seeds):
            return []
        opt = {"pos_tol_mm": 0.01, "rot_tol_deg": 0.01, "singular_sigma": 0.02, "limit_margin_deg": 5.0,
               "solutions": None} | {k: v for k, v in kwargs.items() if k != "method"}  # solve_ik's defaults
        return self._solve_closed(T, seeds, opt["pos_tol_mm"], opt["rot_tol_deg"], opt["singular_sigma"],
                                  opt["limit_margin_deg"], opt["solutions"], with_sigma, with_joint_poses)  # fmt: skip
