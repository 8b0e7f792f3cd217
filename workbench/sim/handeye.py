"""Hand-eye calibration (the article's eqs. 8-13): T_flange_scanner from scans of fixed points.

Data: every row of TABLE.csv is one scan of a fixed point: the flange pose in the robot base frame
as the controller reports it (quaternion ``q1..q4`` with q1 = w, position ``x_mm, y_mm, z_mm``)
and the point as the scanner saw it, ``(xs_mm, 0, zs_mm)`` in the scanner frame (a line scanner
measures in its laser plane, y_s = 0).

Model: for scan i of point j, ``R_i (x_i n + z_i a + t) + t_i = p_j`` where (R_i, t_i) is the flange
pose and n, a, t the hand-eye's X axis, Z axis and origin in the flange frame (y_s = 0 removes
the Y axis o from the equation).

1. Linear solution (eq. 12): subtracting the equations of the scans of one point removes p_j and
   leaves equations linear in the 9 unknowns (n, a, t). We subtract each point's mean equation
   (the least-squares equivalent of all the differences) and solve by least squares. The system
   must have full rank 9; it does not when the flange orientations do not vary enough (e.g. all
   rotations about one axis, or pure translations): a clear error says so.
2. Unit-orthogonality (eq. 13): n and a from least squares are neither unit nor orthogonal with
   noisy data; the nearest orthonormal pair (polar decomposition of [n a]) closes them, o = a x n,
   and t is solved again with the rotation fixed.
3. Refinement (maximum likelihood under a noise model): scipy.optimize.least_squares over the
   6-dof hand-eye (a rotation vector about the linear solution, and t) plus the unknown points p_j,
   minimising the 3-D residuals ``r_i = R_i (R_X s_i + t_X) + t_i - p_j`` whitened by their
   covariance ``S_i = sigma_robot^2 I + sigma_scanner^2 M_i diag(1, 0, 1) M_i^T`` (M_i = R_i R_X, the
   scanner's axes in the base frame): the robot's position error is isotropic in the base frame,
   the scanner's lies in its laser plane only. The linear solution ignores both the constraint
   that n and a are orthonormal and this structure: with scanner noise the point is known far better
   across the laser plane than in it, which only the weighted fit uses. Over 40-60 seeds the
   refinement lowers the median error at the standoff by about 45 % when the scanner's noise
   dominates, by 2-10 % when the robot's does (the bench's setting), and the 95th percentile of the
   translation by about 40 % with few, little-tilted scans (tests/sim/test_sim_handeye.py holds it
   to that).

Input checks (WorkbenchError, exit 2): at least 3 points, each scanned at least twice; points not
all on one line (3 points) or in one plane (4 or more: the article uses 5 points not in one plane;
``allow_coplanar`` lifts this; the difference equations themselves do not need it, their rank
test above is the real degeneracy check).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from workbench.errors import WorkbenchError
from workbench.frames import (
    invert_pose,
    make_pose,
    matrix_from_quat_wxyz,
    quat_wxyz_from_matrix,
    rotation_angle_deg,
)
from workbench.sim.table import read_named_rows

COLUMNS = ("point", "q1", "q2", "q3", "q4", "x_mm", "y_mm", "z_mm", "xs_mm", "zs_mm")

#: Relative condition (after column scaling) above which the linear system counts as rank-deficient.
MAX_CONDITION = 1e8

#: Default noise model of the refinement (1 sigma, mm): the robot's flange position and the scanner's
#: x_s, z_s (the scanCONTROL 2600's 12 um depth resolution).
ROBOT_NOISE_MM = 0.05
SCANNER_NOISE_MM = 0.012


class CalibrationError(WorkbenchError):
    """The calibration table cannot give a hand-eye transform."""


@dataclass(frozen=True, eq=False)
class HandEyeScans:
    """n scans: point names (n,), flange rotations (n, 3, 3) and positions (n, 3) in the base
    frame (mm), scanner readings xs, zs (n,) mm."""

    point: tuple[str, ...]
    R_base_flange: np.ndarray
    t_base_flange: np.ndarray
    xs_mm: np.ndarray
    zs_mm: np.ndarray

    def __len__(self) -> int:
        return len(self.point)

    def groups(self) -> dict[str, np.ndarray]:
        """{point name: indices (k,) of its scans}."""
        names: dict[str, list[int]] = {}
        for i, name in enumerate(self.point):
            names.setdefault(name, []).append(i)
        return {k: np.array(v) for k, v in names.items()}


def read_table(path: str | Path) -> HandEyeScans:
    """Read TABLE.csv (columns ``point,q1,q2,q3,q4,x_mm,y_mm,z_mm,xs_mm,zs_mm``)."""
    rows = read_named_rows(
        path, COLUMNS, CalibrationError, "calibration table",
        f"the header must be {','.join(COLUMNS)} (flange quaternion q1 = w, flange position in mm, the point as "
        "the scanner saw it in mm)",
    )  # fmt: skip
    names, values = [], []
    for k, name, vals in rows:
        if np.linalg.norm(vals[:4]) < 1e-9:
            raise CalibrationError(f"{path} line {k}: the quaternion q1..q4 has zero length")
        names.append(name)
        values.append(vals)
    if not values:
        raise CalibrationError(f"calibration table {path} has no scans (only a header)")
    v = np.asarray(values)
    return HandEyeScans(
        point=tuple(names),
        R_base_flange=matrix_from_quat_wxyz(v[:, :4]),
        t_base_flange=v[:, 4:7],
        xs_mm=v[:, 7],
        zs_mm=v[:, 8],
    )


def write_table(path: str | Path, scans: HandEyeScans) -> Path:
    """Write scans as TABLE.csv (the inverse of :func:`read_table`)."""
    path = Path(path)
    q = quat_wxyz_from_matrix(scans.R_base_flange)
    lines = [",".join(COLUMNS)]
    for i in range(len(scans)):
        t = scans.t_base_flange[i]
        lines.append(
            f"{scans.point[i]},{q[i, 0]:.12f},{q[i, 1]:.12f},{q[i, 2]:.12f},{q[i, 3]:.12f},"
            f"{t[0]:.6f},{t[1]:.6f},{t[2]:.6f},{scans.xs_mm[i]:.6f},{scans.zs_mm[i]:.6f}"
        )
    path.write_text("\n".join(lines) + "\n")
    return path


@dataclass(frozen=True, eq=False)
class HandEyeResult:
    """T_flange_scanner (4x4 mm), the fitted points (base frame), residuals per scan (mm)."""

    T_flange_scanner: np.ndarray
    T_linear: np.ndarray
    points_base: dict[str, np.ndarray]
    residuals_mm: np.ndarray
    linear_residuals_mm: np.ndarray
    orthogonality: dict
    condition: float
    refined: bool
    point_names: tuple[str, ...]
    optimizer: dict

    def as_dict(self) -> dict:
        """RESULT.json: the transform, its cell-file pose and the residuals (mm)."""
        from scipy.spatial.transform import Rotation

        T = self.T_flange_scanner
        rx, ry, rz = Rotation.from_matrix(T[:3, :3]).as_euler("xyz", degrees=True)
        r = self.residuals_mm
        per_point = {}
        for name in dict.fromkeys(self.point_names):
            sel = np.array([n == name for n in self.point_names])
            per_point[name] = {"scans": int(sel.sum()), "rms_mm": round(float(np.sqrt(np.mean(r[sel] ** 2))), 6),
                               "position_mm": np.round(self.points_base[name], 6).tolist()}  # fmt: skip
        return {
            "T_flange_scanner": np.round(T, 9).tolist(),
            "units": "mm",
            "cell_yaml": {  # scanner.T_flange_scanner in the cell file (mm, fixed-axis x-y-z degrees)
                "x": round(float(T[0, 3]), 6), "y": round(float(T[1, 3]), 6), "z": round(float(T[2, 3]), 6),
                "rx": round(float(rx), 6), "ry": round(float(ry), 6), "rz": round(float(rz), 6),
            },  # fmt: skip
            "residuals": {
                "per_scan_mm": [round(float(v), 6) for v in r],
                "rms_mm": round(float(np.sqrt(np.mean(r**2))), 6),
                "max_mm": round(float(r.max()), 6),
                "per_point": per_point,
            },
            "linear": {
                "T_flange_scanner": np.round(self.T_linear, 9).tolist(),
                "rms_mm": round(float(np.sqrt(np.mean(self.linear_residuals_mm**2))), 6),
                "before_orthogonalisation": self.orthogonality,
                "condition": float(f"{self.condition:.4g}"),
            },
            "refined": self.refined,
            "optimizer": self.optimizer,
            "scans": len(self.point_names),
            "points": len(per_point),
        }


def _check_groups(scans: HandEyeScans) -> dict[str, np.ndarray]:
    groups = scans.groups()
    if len(groups) < 3:
        raise CalibrationError(
            f"too few points: the table holds {len(groups)} distinct point(s) ({', '.join(groups) or 'none'}); "
            "scan at least 3 fixed points (the article uses 5, not in one plane, each 3 times)"
        )
    thin = [k for k, v in groups.items() if len(v) < 2]
    if thin:
        raise CalibrationError(
            f"point(s) {', '.join(thin)} scanned only once: every point needs at least 2 scans from different "
            "robot poses (the article uses 3)"
        )
    return groups


def _predict(R: np.ndarray, t: np.ndarray, scans: HandEyeScans) -> np.ndarray:
    """Base-frame positions (n, 3) of every scanned point through hand-eye (R, t)."""
    s = np.stack([scans.xs_mm, np.zeros(len(scans)), scans.zs_mm], axis=1)
    p_flange = s @ R.T + t
    return np.einsum("nij,nj->ni", scans.R_base_flange, p_flange) + scans.t_base_flange


def _centred(M: np.ndarray, index: np.ndarray, n_groups: int) -> np.ndarray:
    """Rows of M (n, ...) minus the mean of their group."""
    flat = M.reshape(len(M), -1)
    sums = np.zeros((n_groups, flat.shape[1]))
    np.add.at(sums, index, flat)
    counts = np.bincount(index, minlength=n_groups)[:, None]
    return (flat - (sums / counts)[index]).reshape(M.shape)


def linear_hand_eye(scans: HandEyeScans, index: np.ndarray, n_groups: int) -> tuple[np.ndarray, dict, float]:
    """Eqs. (12)-(13): (T_flange_scanner (4, 4), diagnostics of n and a before closing, condition)."""
    R = scans.R_base_flange
    x, z = scans.xs_mm, scans.zs_mm
    A = np.concatenate([x[:, None, None] * R, z[:, None, None] * R, R], axis=2)  # (n, 3, 9)
    b = -scans.t_base_flange  # A u + t_i = p_j
    Ac = _centred(A, index, n_groups).reshape(-1, 9)
    bc = _centred(b, index, n_groups).reshape(-1)
    scale = np.linalg.norm(Ac, axis=0)
    if np.any(scale < 1e-12):
        raise CalibrationError(
            "degenerate robot poses: the scans of each point do not differ in flange orientation, so the "
            "hand-eye cannot be solved; scan every point from poses rotated about at least two different axes"
        )
    sv = np.linalg.svd(Ac / scale, compute_uv=False)
    condition = float(sv[0] / sv[-1]) if sv[-1] > 0 else np.inf
    if len(sv) < 9 or not np.isfinite(condition) or condition > MAX_CONDITION:
        raise CalibrationError(
            f"degenerate robot poses: the difference equations have rank < 9 (condition {condition:.3g}); the flange "
            "orientations vary too little or only about one axis. Scan each point from poses tilted about at "
            "least two different axes (e.g. +-20 deg about the flange's x and y)"
        )
    u = np.linalg.lstsq(Ac / scale, bc, rcond=None)[0] / scale
    n, a, t = u[:3], u[3:6], u[6:]
    diag = {"norm_n": round(float(np.linalg.norm(n)), 9), "norm_a": round(float(np.linalg.norm(a)), 9),
            "angle_n_a_deg": round(float(np.degrees(np.arccos(np.clip(
                n @ a / max(np.linalg.norm(n) * np.linalg.norm(a), 1e-300), -1, 1)))), 6)}  # fmt: skip
    # Eq. (13): the nearest orthonormal pair, then o = a x n (a right-handed X, Y, Z).
    U, _, Vt = np.linalg.svd(np.column_stack([n, a]), full_matrices=False)
    Q = U @ Vt
    n, a = Q[:, 0], Q[:, 1]
    Rx = np.column_stack([n, np.cross(a, n), a])
    # t again with the rotation fixed.
    s = np.stack([x, np.zeros_like(x), z], axis=1) @ Rx.T
    rhs = -(np.einsum("nij,nj->ni", R, s) + scans.t_base_flange)
    Rc = _centred(R, index, n_groups).reshape(-1, 3)
    t = np.linalg.lstsq(Rc, _centred(rhs, index, n_groups).reshape(-1), rcond=None)[0]
    return make_pose(Rx, t), diag, condition


def _whitening(R_base_scanner: np.ndarray, robot_noise_mm: float, scanner_noise_mm: float) -> np.ndarray:
    """S_i^(-1/2) (n, 3, 3) of every scan's 3-D residual covariance (see the module docstring).

    With no robot noise S_i is singular (nothing is uncertain across the laser plane): its
    eigenvalues are floored at 1e-6 of the largest, a very stiff but finite weight.
    """
    in_plane = np.einsum("nij,j,nkj->nik", R_base_scanner, np.array([1.0, 0.0, 1.0]), R_base_scanner)
    S = robot_noise_mm**2 * np.eye(3) + scanner_noise_mm**2 * in_plane
    w, V = np.linalg.eigh(S)
    w = np.maximum(w, 1e-6 * w.max(axis=1, keepdims=True))
    return np.einsum("nij,nj,nkj->nik", V, 1.0 / np.sqrt(w), V)


def _check_points(points: np.ndarray, names: list[str]) -> None:
    centred = points - points.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    extent = float(np.ptp(points, axis=0).max())
    tol = max(0.5, 0.01 * extent)
    line_rms = float(np.sqrt(np.sum(sv[1:] ** 2) / len(points)))
    if line_rms < tol:
        raise CalibrationError(
            f"the points {', '.join(names)} all lie on one line (RMS {line_rms:.3g} mm off it): use points spread "
            "in space, at least 3 not on a line (the article uses 5 not in one plane)"
        )
    if len(points) >= 4:
        plane_rms = float(sv[2] / np.sqrt(len(points)))
        if plane_rms < tol:
            raise CalibrationError(
                f"the points {', '.join(names)} all lie in one plane (RMS {plane_rms:.3g} mm off it): the article's "
                "calibration uses points not in one plane; raise or lower one of them by a few centimetres "
                "(or pass --allow-coplanar to accept)"
            )


def calibrate(
    scans: HandEyeScans, refine: bool = True, allow_coplanar: bool = False,
    robot_noise_mm: float = ROBOT_NOISE_MM, scanner_noise_mm: float = SCANNER_NOISE_MM,
) -> HandEyeResult:  # fmt: skip
    """Hand-eye calibration from scans of fixed points (see the module docstring).

    ``robot_noise_mm`` and ``scanner_noise_mm`` (1 sigma) are the noise model the refinement weighs
    the residuals by; only their ratio matters, and at least one must be positive.
    """
    if not (robot_noise_mm >= 0 and scanner_noise_mm >= 0 and robot_noise_mm + scanner_noise_mm > 0):
        raise CalibrationError(
            f"noise model robot {robot_noise_mm} mm, scanner {scanner_noise_mm} mm: both must be >= 0 and one > 0"
        )
    from scipy.optimize import least_squares
    from scipy.spatial.transform import Rotation

    groups = _check_groups(scans)
    names = list(groups)
    index = np.empty(len(scans), dtype=np.int64)
    for k, rows in enumerate(groups.values()):
        index[rows] = k
    J = len(names)
    T_lin, diag, condition = linear_hand_eye(scans, index, J)
    pred = _predict(T_lin[:3, :3], T_lin[:3, 3], scans)
    p0 = np.array([pred[index == k].mean(axis=0) for k in range(J)])
    lin_res = np.linalg.norm(pred - p0[index], axis=1)
    if not allow_coplanar:
        _check_points(p0, names)
    T = T_lin
    points = p0
    info: dict = {"method": "linear only"}
    if refine:
        R0 = T_lin[:3, :3]
        s = np.stack([scans.xs_mm, np.zeros(len(scans)), scans.zs_mm], axis=1)
        W = _whitening(scans.R_base_flange @ R0, robot_noise_mm, scanner_noise_mm)

        def residual(v: np.ndarray) -> np.ndarray:
            R = Rotation.from_rotvec(v[:3]).as_matrix() @ R0
            p_f = s @ R.T + v[3:6]
            p = np.einsum("nij,nj->ni", scans.R_base_flange, p_f) + scans.t_base_flange
            return np.einsum("nij,nj->ni", W, p - v[6:].reshape(J, 3)[index]).ravel()

        v0 = np.concatenate([np.zeros(3), T_lin[:3, 3], p0.ravel()])
        sol = least_squares(residual, v0, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000)
        R = Rotation.from_rotvec(sol.x[:3]).as_matrix() @ R0
        T = make_pose(R, sol.x[3:6])
        points = sol.x[6:].reshape(J, 3)
        info = {"method": "scipy.optimize.least_squares (Levenberg-Marquardt), residuals whitened by the noise model",
                "noise_model_mm": {"robot": robot_noise_mm, "scanner": scanner_noise_mm},
                "evaluations": int(sol.nfev), "status": int(sol.status), "message": str(sol.message)}  # fmt: skip
    res = np.linalg.norm(_predict(T[:3, :3], T[:3, 3], scans) - points[index], axis=1)
    return HandEyeResult(
        T_flange_scanner=T,
        T_linear=T_lin,
        points_base={name: points[k] for k, name in enumerate(names)},
        residuals_mm=res,
        linear_residuals_mm=lin_res,
        orthogonality=diag,
        condition=condition,
        refined=refine,
        point_names=tuple(scans.point),
        optimizer=info,
    )


def calibrate_file(
    table: str | Path, out: str | Path | None = None, allow_coplanar: bool = False,
    robot_noise_mm: float = ROBOT_NOISE_MM, scanner_noise_mm: float = SCANNER_NOISE_MM,
) -> HandEyeResult:  # fmt: skip
    """Read TABLE.csv, calibrate, and write RESULT.json when ``out`` is given."""
    result = calibrate(read_table(table), allow_coplanar=allow_coplanar, robot_noise_mm=robot_noise_mm,
                       scanner_noise_mm=scanner_noise_mm)  # fmt: skip
    if out is not None:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(json.dumps(result.as_dict(), indent=1) + "\n")
    return result


# ------------------------------------------------------------------------------- synthetic data


def synthetic_scans(
    T_flange_scanner: np.ndarray, points_base: np.ndarray, scans_per_point: int = 3,
    rng: np.random.Generator | None = None, robot_noise_mm: float = 0.0, scanner_noise_mm: float = 0.0,
    tilt_deg: float = 25.0, standoff_mm: float = 240.0, half_width_mm: float = 40.0,
) -> HandEyeScans:  # fmt: skip
    """Scans of known points from random robot poses, as a calibration would record them.

    Each scan looks at its point from a random direction within ``tilt_deg`` of straight down, turned
    randomly about the laser axis, seeing it at a random (x_s, z_s) within +-half_width and
    standoff +-40 mm. Noise: Gaussian, per axis, on the flange position (robot) and on x_s and z_s
    (scanner).
    """
    from scipy.spatial.transform import Rotation

    rng = rng or np.random.default_rng(0)
    down = np.diag([1.0, -1.0, -1.0])  # scanner Z along base -Z
    T_scanner_flange = invert_pose(np.asarray(T_flange_scanner, dtype=float))
    names, Rs, ts, xs, zs = [], [], [], [], []
    for j, p in enumerate(np.asarray(points_base, dtype=float)):
        for _ in range(scans_per_point):
            axis = rng.normal(size=3)
            axis[2] = 0.0
            axis /= np.linalg.norm(axis)
            tilt = Rotation.from_rotvec(axis * np.radians(rng.uniform(0.3, 1.0) * tilt_deg)).as_matrix()
            spin = Rotation.from_rotvec([0.0, 0.0, rng.uniform(-np.pi, np.pi)]).as_matrix()
            R_s = tilt @ down @ spin
            x_s = rng.uniform(-half_width_mm, half_width_mm)
            z_s = standoff_mm + rng.uniform(-40.0, 40.0)
            o = p - R_s @ np.array([x_s, 0.0, z_s])
            T_bf = make_pose(R_s, o) @ T_scanner_flange
            names.append(f"P{j + 1}")
            Rs.append(T_bf[:3, :3])
            ts.append(T_bf[:3, 3] + rng.normal(0.0, robot_noise_mm, 3))
            xs.append(x_s + rng.normal(0.0, scanner_noise_mm))
            zs.append(z_s + rng.normal(0.0, scanner_noise_mm))
    return HandEyeScans(point=tuple(names), R_base_flange=np.array(Rs), t_base_flange=np.array(ts),
                        xs_mm=np.array(xs), zs_mm=np.array(zs))  # fmt: skip


def hand_eye_error(T_est: np.ndarray, T_true: np.ndarray, standoff_mm: float = 240.0) -> dict:
    """Translation error (mm), rotation error (deg), and the error at the reference point (0, 0, H)."""
    p = np.array([0.0, 0.0, standoff_mm, 1.0])
    return {
        "translation_mm": float(np.linalg.norm(T_est[:3, 3] - T_true[:3, 3])),
        "rotation_deg": float(rotation_angle_deg(T_est[:3, :3], T_true[:3, :3])),
        "at_standoff_mm": float(np.linalg.norm((T_est @ p - T_true @ p)[:3])),
    }
