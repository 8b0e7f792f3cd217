"""Frames, poses and units: the one place for the project's conventions.

- Lengths are millimetres in the planning core and in every export. Metres only at the
  robot boundary (URDF, pinocchio): convert with ``MM_PER_M``.
- A pose is a 4x4 homogeneous matrix ``T_a_b`` with ``p_a = T_a_b @ p_b`` (frame b seen from a).
- Quaternions are scalar-first ``(w, x, y, z)``. SciPy is scalar-last: convert only here.
- Scanner frame: +Z along the laser towards the part, +X along the laser line, +Y the motion.
- Angles are degrees at the user interface and in exports, radians inside.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

MM_PER_M = 1000.0

#: Millimetres per unit of length, for the ``--units`` option.
UNIT_TO_MM: dict[str, float] = {"mm": 1.0, "m": 1000.0, "in": 25.4}


def unit_scale_mm(units: str) -> float:
    """Millimetres per one ``units`` (``mm``, ``m`` or ``in``); ValueError for anything else."""
    try:
        return UNIT_TO_MM[units]
    except KeyError:
        raise ValueError(f"unknown length unit {units!r}: use one of {', '.join(UNIT_TO_MM)}") from None


def unit(v: np.ndarray, axis: int = -1) -> np.ndarray:
    """Vectors scaled to unit length along ``axis``; zero vectors stay zero."""
    v = np.asarray(v, dtype=float)
    n = np.linalg.norm(v, axis=axis, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > 0)


def make_pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """4x4 pose(s) from rotation(s) (..., 3, 3) and translation(s) (..., 3)."""
    R = np.asarray(R, dtype=float)
    t = np.asarray(t, dtype=float)
    T = np.zeros(R.shape[:-2] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def invert_pose(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid pose(s) (..., 4, 4), using R^T rather than a general inverse."""
    T = np.asarray(T, dtype=float)
    R_inv = np.swapaxes(T[..., :3, :3], -1, -2)
    return make_pose(R_inv, -np.einsum("...ij,...j->...i", R_inv, T[..., :3, 3]))


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points (n, 3) in frame b mapped by ``T_a_b`` (4, 4) into frame a."""
    points = np.asarray(points, dtype=float)
    return points @ T[:3, :3].T + T[:3, 3]


def quat_wxyz_from_matrix(R: np.ndarray) -> np.ndarray:
    """Scalar-first unit quaternion(s) (..., 4) from rotation matrices (..., 3, 3), with w >= 0."""
    R = np.asarray(R, dtype=float)
    q_xyzw = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat()
    q = np.concatenate([q_xyzw[:, 3:], q_xyzw[:, :3]], axis=1)
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    return q.reshape(R.shape[:-2] + (4,))


def matrix_from_quat_wxyz(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) from scalar-first quaternion(s) (..., 4); normalises them."""
    q = np.asarray(q, dtype=float)
    flat = q.reshape(-1, 4)
    if np.any(np.linalg.norm(flat, axis=1) < 1e-12):
        raise ValueError("a quaternion of zero length has no rotation")
    R = Rotation.from_quat(flat[:, [1, 2, 3, 0]]).as_matrix()
    return R.reshape(q.shape[:-1] + (3, 3))


def pose_from_xyz_rpy_deg(xyz_mm: np.ndarray, rpy_deg: np.ndarray) -> np.ndarray:
    """Pose from a position (mm) and fixed-axis roll, pitch, yaw about x, y, z (degrees)."""
    R = Rotation.from_euler("xyz", np.asarray(rpy_deg, dtype=float), degrees=True).as_matrix()
    return make_pose(R, np.asarray(xyz_mm, dtype=float))


def rotation_angle_deg(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Angle (degrees) of the relative rotation between R_a and R_b (..., 3, 3)."""
    R_rel = np.einsum("...ji,...jk->...ik", np.asarray(R_a, float), np.asarray(R_b, float))
    cos = (np.trace(R_rel, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def angle_between_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (degrees) between unit vectors a and b (..., 3), robust near 0 and 180.

    A zero vector is no direction: 180 deg from everything, so it is never within a threshold.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    # np.cross, np.linalg.norm and np.sum written out: the same operations in the same order (the same
    # bits), without their generic per-call work (this runs per facet in the region division)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    c0, c1, c2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    cross = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
    dot = a0 * b0 + a1 * b1 + a2 * b2
    none = (cross == 0) & (dot == 0)  # only when a or b is zero (any two unit vectors have one > 0)
    return np.where(none, 180.0, np.degrees(np.arctan2(cross, dot)))


def scanner_rotation(z_axis: np.ndarray, y_axis: np.ndarray) -> np.ndarray:
    """Right-handed scanner rotation (3, 3) with columns X, Y, Z from the laser axis and motion.

    ``y_axis`` is made orthogonal to ``z_axis``; X = Y x Z so that X x Y = Z.
    """
    z = _unit3(np.asarray(z_axis, dtype=float))
    y = np.asarray(y_axis, dtype=float)
    y = _unit3(y - np.dot(y, z) * z)
    (y0, y1, y2), (z0, z1, z2) = y.tolist(), z.tolist()
    x = np.array([y1 * z2 - y2 * z1, y2 * z0 - y0 * z2, y0 * z1 - y1 * z0])  # np.cross(y, z), written out
    return np.column_stack([x, y, z])


def _unit3(v: np.ndarray) -> np.ndarray:
    """``unit`` of one 3-vector, written out: the same operations in the same order (the same bits)."""
    v0, v1, v2 = v.tolist()
    n = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    return np.array([v0 / n, v1 / n, v2 / n]) if n > 0 else np.zeros(3)


def row_keys(values: np.ndarray) -> np.ndarray:
    """(n,) the rows of a float array (n, k) as byte strings: equal keys for rows equal bit for bit."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    return values.view(np.dtype((np.void, 8 * values.shape[1]))).ravel()


def distinct_rows(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(distinct rows (u, k), class (n,) of each row) of a float array (n, k), rows compared bit for bit
    (so -0.0 and 0.0 differ and every class's rows are interchangeable in any computation)."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    if len(values) == 0 or values.shape[1] == 0:
        _, first, classes = np.unique(row_keys(values), return_index=True, return_inverse=True)
        distinct, classes = values[first], classes.reshape(-1).astype(np.int64)
    else:
        # Classes numbered in the byte order of the rows (``np.unique`` of ``row_keys``): each value's
        # bytes as a big-endian integer, sorted column by column (stable, so a class's first row leads).
        words = values.view(np.uint64).byteswap()
        order = np.lexsort(words.T[::-1])
        ordered = words[order]
        new = np.ones(len(order), dtype=bool)
        new[1:] = np.any(ordered[1:] != ordered[:-1], axis=1)
        classes = np.empty(len(order), dtype=np.int64)
        classes[order] = np.cumsum(new) - 1
        distinct = values[order[new]]
    distinct.setflags(write=False)
    classes.setflags(write=False)
    return distinct, classes


def distinct_ints(values: np.ndarray) -> np.ndarray:
    """The sorted distinct values of an integer array (``np.unique`` of it, by a sort: numpy 2's
    hashing ``unique`` takes ten times as long on the planner's few thousand sample indices)."""
    v = np.asarray(values).reshape(-1)
    if len(v) < 2 or bool(np.all(v[1:] > v[:-1])):  # (sorted and distinct already, as indices often are)
        return v.copy()
    s = np.sort(v)
    return s[np.concatenate([[True], s[1:] != s[:-1]])]


def row_norms(v: np.ndarray) -> np.ndarray:
    """(n,) ``np.linalg.norm(v, axis=1)`` of vectors v (n, 3), the same bits, elementwise (a
    quarter of its time: numpy's reduction over so short an axis is slow)."""
    x, y, z = v[:, 0], v[:, 1], v[:, 2]
    return np.sqrt(x * x + y * y + z * z)
