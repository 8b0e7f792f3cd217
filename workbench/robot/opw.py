"""Closed-form inverse kinematics of ortho-parallel 6R arms with a spherical wrist (OPW).

The method is the one of Brandstoetter, Angerer and Hofbaur, "An analytical solution of the
inverse kinematics problem of industrial serial manipulators with an ortho-parallel basis and a
spherical wrist" (Austrian Robotics Workshop 2014), in the parameterisation used by the
``opw_kinematics`` package (a1, a2, b, c1, c2, c3, c4, joint offsets and sign corrections).
This is an independent implementation in vectorised numpy; it serves to seed the numerical IK from
each arm configuration and as an independent check of the URDF and of pinocchio's FK.

Parameters are in metres (as published); the functions take and return poses in millimetres, as the
rest of the planning core does. Joint angles are radians.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.frames import MM_PER_M


@dataclass(frozen=True)
class OpwParameters:
    """OPW geometry (metres) plus joint offsets (rad) and sign corrections.

    Joint value = (opw angle + offset) * sign, as in ``opw_kinematics``.
    """

    a1: float
    a2: float
    b: float
    c1: float
    c2: float
    c3: float
    c4: float
    offsets: tuple[float, float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    signs: tuple[int, int, int, int, int, int] = (1, 1, 1, 1, 1, 1)


#: ABB IRB 6640-180/2.55 (robot-facts.md; the OPW tool frame equals the URDF tool0).
IRB6640_OPW = OpwParameters(
    a1=0.320,
    a2=-0.200,
    b=0.0,
    c1=0.780,
    c2=1.075,
    c3=1.142,
    c4=0.200,
    offsets=(0.0, 0.0, -np.pi / 2, 0.0, 0.0, 0.0),
    signs=(1, 1, 1, 1, 1, 1),
)

#: The order of the 8 OPW branches: (shoulder, elbow, wrist) flags. Shoulder 0 = wrist centre on
#: the side axis 1 faces ("front"), 1 = reached over the back (theta1 + pi); elbow 0/1 are the two
#: elbow solutions of each shoulder branch; wrist 0 = theta5 >= 0 branch, 1 = the flipped wrist.
OPW_BRANCHES = tuple((s, e, w) for w in (0, 1) for s in (0, 1) for e in (0, 1))


def _wrap(a: np.ndarray) -> np.ndarray:
    """Angles wrapped into [-pi, pi] (the nearest 2 pi-equivalent of 0)."""
    return a - (2.0 * np.pi) * np.rint(a / (2.0 * np.pi))


def _safe_acos(x: np.ndarray, tol: float = 1e-10) -> np.ndarray:
    """arccos that tolerates rounding just outside [-1, 1] and gives NaN for truly unreachable."""
    x = np.where(np.abs(x) <= 1.0 + tol, np.clip(x, -1.0, 1.0), np.nan)
    return np.arccos(x)


def opw_inverse(T_base_tool: np.ndarray, params: OpwParameters = IRB6640_OPW) -> np.ndarray:
    """All 8 closed-form solutions for tool pose(s) (..., 4, 4) in mm -> (..., 8, 6) rad.

    Unreachable branches are NaN. Angles are wrapped into (-pi, pi]; joint limits are not applied
    (see :func:`opw_solutions`). Branch order is :data:`OPW_BRANCHES`.
    """
    T = np.asarray(T_base_tool, dtype=float)
    lead = T.shape[:-2]
    T = T.reshape(-1, 4, 4)
    R = T[:, :3, :3]
    p = T[:, :3, 3] / MM_PER_M
    a1, a2, b, c1, c2, c3, c4 = (params.a1, params.a2, params.b, params.c1, params.c2, params.c3, params.c4)

    c = p - c4 * R[:, :, 2]  # wrist centre
    cx, cy, cz = c[:, 0], c[:, 1], c[:, 2]
    with np.errstate(invalid="ignore"):
        nx1 = np.sqrt(cx**2 + cy**2 - b**2) - a1
        tmp1 = np.arctan2(cy, cx)
        tmp2 = np.arctan2(b, nx1 + a1)
        t1_i = tmp1 - tmp2
        t1_ii = tmp1 + tmp2 - np.pi

        tmp3 = cz - c1
        s1_2 = nx1**2 + tmp3**2
        tmp4 = nx1 + 2.0 * a1
        s2_2 = tmp4**2 + tmp3**2
        kappa_2 = a2**2 + c3**2
        c2_2 = c2**2
        s1 = np.sqrt(s1_2)
        s2 = np.sqrt(s2_2)

        acos_a = _safe_acos((s1_2 + c2_2 - kappa_2) / (2.0 * s1 * c2))
        atan_a = np.arctan2(nx1, tmp3)
        t2_i = -acos_a + atan_a
        t2_ii = acos_a + atan_a
        acos_b = _safe_acos((s2_2 + c2_2 - kappa_2) / (2.0 * s2 * c2))
        atan_b = np.arctan2(nx1 + 2.0 * a1, tmp3)
        t2_iii = -acos_b - atan_b
        t2_iv = acos_b - atan_b

        psi3 = np.arctan2(a2, c3)
        k2 = 2.0 * c2 * np.sqrt(kappa_2)
        acos_c = _safe_acos((s1_2 - c2_2 - kappa_2) / k2)
        acos_d = _safe_acos((s2_2 - c2_2 - kappa_2) / k2)
        t3_i = acos_c - psi3
        t3_ii = -acos_c - psi3
        t3_iii = acos_d - psi3
        t3_iv = -acos_d - psi3

    n = len(T)
    s1v = np.empty((n, 4))
    c1v = np.empty((n, 4))
    s1v[:, 0], c1v[:, 0] = np.sin(t1_i), np.cos(t1_i)
    s1v[:, 2], c1v[:, 2] = np.sin(t1_ii), np.cos(t1_ii)
    s1v[:, 1], c1v[:, 1] = s1v[:, 0], c1v[:, 0]
    s1v[:, 3], c1v[:, 3] = s1v[:, 2], c1v[:, 2]
    t2 = np.stack([t2_i, t2_ii, t2_iii, t2_iv], axis=1)  # (n, 4)
    t3 = np.stack([t3_i, t3_ii, t3_iii, t3_iv], axis=1)
    s23, c23 = np.sin(t2 + t3), np.cos(t2 + t3)
    r = R[:, None, :, :]  # (n, 1, 3, 3)

    def e(i: int, j: int) -> np.ndarray:
        return r[..., i, j]

    x02c, x12s = e(0, 2) * c1v, e(1, 2) * s1v  # shared by theta 4 and 5
    m = (x02c + x12s) * s23 + e(2, 2) * c23
    t4 = np.arctan2(e(1, 2) * c1v - e(0, 2) * s1v, (x02c + x12s) * c23 - e(2, 2) * s23)
    t5 = np.arctan2(np.sqrt(np.clip(1.0 - m**2, 0.0, None)), m)
    t6 = np.arctan2(
        (e(0, 1) * c1v + e(1, 1) * s1v) * s23 + e(2, 1) * c23,
        -(e(0, 0) * c1v + e(1, 0) * s1v) * s23 - e(2, 0) * c23,
    )

    sol = np.empty((n, 8, 6))
    t1 = np.stack([t1_i, t1_i, t1_ii, t1_ii], axis=1)
    for half, (d4, sign5, d6) in enumerate(((0.0, 1.0, 0.0), (np.pi, -1.0, -np.pi))):
        blk = sol[:, 4 * half : 4 * half + 4]
        blk[..., 0], blk[..., 1], blk[..., 2] = t1, t2, t3
        blk[..., 3], blk[..., 4], blk[..., 5] = t4 + d4, sign5 * t5, t6 + d6
    if any(params.offsets):
        sol += np.asarray(params.offsets)
    if any(s != 1 for s in params.signs):
        sol *= np.asarray(params.signs)
    sol = _wrap(sol)
    sol[~np.all(np.isfinite(sol), axis=-1)] = np.nan  # a branch is reachable or not as a whole
    return sol.reshape(lead + (8, 6))


def opw_forward(q: np.ndarray, params: OpwParameters = IRB6640_OPW) -> np.ndarray:
    """Closed-form forward kinematics: joints (..., 6) rad -> tool pose(s) (..., 4, 4) in mm."""
    qs = np.asarray(q, dtype=float)
    lead = qs.shape[:-1]
    qs = qs.reshape(-1, 6)
    q = qs * np.asarray(params.signs) - np.asarray(params.offsets)
    a1, a2, b, c1, c2, c3, c4 = (params.a1, params.a2, params.b, params.c1, params.c2, params.c3, params.c4)
    psi3 = np.arctan2(a2, c3)
    k = np.hypot(a2, c3)
    cx1 = c2 * np.sin(q[:, 1]) + k * np.sin(q[:, 1] + q[:, 2] + psi3) + a1
    cy1 = b
    cz1 = c2 * np.cos(q[:, 1]) + k * np.cos(q[:, 1] + q[:, 2] + psi3)
    s = np.sin(q)
    co = np.cos(q)
    s1, s2, s3, s4, s5, s6 = s.T
    k1, k2, k3, k4, k5, k6 = co.T
    centre = np.stack([cx1 * k1 - cy1 * s1, cx1 * s1 + cy1 * k1, cz1 + c1], axis=1)
    z = np.zeros_like(s1)
    r_0c = np.stack(
        [
            np.stack([k1 * k2 * k3 - k1 * s2 * s3, -s1, k1 * k2 * s3 + k1 * s2 * k3], axis=-1),
            np.stack([s1 * k2 * k3 - s1 * s2 * s3, k1, s1 * k2 * s3 + s1 * s2 * k3], axis=-1),
            np.stack([-s2 * k3 - k2 * s3, z, -s2 * s3 + k2 * k3], axis=-1),
        ],
        axis=-2,
    )
    r_ce = np.stack(
        [
            np.stack([k4 * k5 * k6 - s4 * s6, -k4 * k5 * s6 - s4 * k6, k4 * s5], axis=-1),
            np.stack([s4 * k5 * k6 + k4 * s6, -s4 * k5 * s6 + k4 * k6, s4 * s5], axis=-1),
            np.stack([-s5 * k6, s5 * s6, k5], axis=-1),
        ],
        axis=-2,
    )
    R = r_0c @ r_ce
    p = centre + c4 * R[:, :, 2]
    T = np.zeros((len(q), 4, 4))
    T[:, :3, :3] = R
    T[:, :3, 3] = p * MM_PER_M
    T[:, 3, 3] = 1.0
    return T.reshape(lead + (4, 4))


def nearest_representatives(
    raw: np.ndarray, lower: np.ndarray, upper: np.ndarray, q_ref: np.ndarray, tol: float = 1e-9
) -> tuple[np.ndarray, np.ndarray]:
    """Each joint of ``raw`` (..., 6) rad moved by a multiple of 2 pi into the limits, nearest ``q_ref``.

    ``q_ref`` broadcasts against ``raw``. The cost ``|raw + 2 pi k - ref|`` is convex in k, so the
    unconstrained optimum rounded and clipped into the feasible integers is the constrained one.
    Returns ``(q (..., 6), valid (...,))``: valid when every joint has a value inside its limits
    (``tol`` rad of slack) and the branch is real (finite).
    """
    two_pi = 2.0 * np.pi
    with np.errstate(invalid="ignore"):
        turns, k_min, k_max = _turn_bounds(raw, lower, upper, tol)
        k = np.rint(np.asarray(q_ref) / two_pi - turns)
        np.clip(k, k_min, k_max, out=k)
        q = raw + two_pi * k
        np.clip(q, lower, upper, out=q)
        valid = np.all(k_min <= k_max, axis=-1)  # NaN (an unreal branch) compares False
    return q, valid


def _turn_bounds(raw: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                 tol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """(raw / 2 pi, the fewest and the most whole turns that move each joint of ``raw`` (..., 6) rad
    into the limits (``tol`` rad of slack)); NaN for an unreal branch."""
    two_pi = 2.0 * np.pi
    turns = raw / two_pi
    k_min = np.ceil((np.asarray(lower) - tol) / two_pi - turns)
    k_max = np.floor((np.asarray(upper) + tol) / two_pi - turns)
    return turns, k_min, k_max


def within_limits_some_turn(raw: np.ndarray, lower: np.ndarray, upper: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """(...,) the ``valid`` of :func:`nearest_representatives` alone (cheaper): every joint of ``raw``
    (..., 6) rad has a 2 pi-equivalent inside the limits and the branch is real."""
    with np.errstate(invalid="ignore"):
        _, k_min, k_max = _turn_bounds(raw, lower, upper, tol)
        return np.all(k_min <= k_max, axis=-1)


def opw_solve_all(
    T_base_tool: np.ndarray,
    params: OpwParameters,
    lower: np.ndarray,
    upper: np.ndarray,
    q_ref: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Every arm configuration of every tool pose at once, inside the joint limits.

    ``T_base_tool`` (n, 4, 4) mm -> ``q (n, 8, 6)`` rad (branch order :data:`OPW_BRANCHES`; joints
    whose range exceeds 2 pi take the 2 pi-equivalent nearest ``q_ref``, (6,) or (n, 6), default
    zeros) and ``valid (n, 8)``: the branch is real and inside the limits. Invalid entries are NaN.
    """
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    T = np.asarray(T_base_tool, dtype=float).reshape(-1, 4, 4)
    raw = opw_inverse(T, params)
    ref = np.zeros(6) if q_ref is None else np.asarray(q_ref, dtype=float)
    if ref.ndim == 2:
        ref = ref[:, None, :]
    q, valid = nearest_representatives(raw, lower, upper, ref)
    q[~valid] = np.nan
    return q, valid


def opw_track(
    T_base_tool: np.ndarray,
    params: OpwParameters,
    lower: np.ndarray,
    upper: np.ndarray,
    q_seed: np.ndarray,
    break_rad: float = 0.35,
    raw: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Joint path of a pose sequence (n, 4, 4) mm from the closed form, followed from ``q_seed``.

    Pose 0 takes the configuration nearest ``q_seed`` (joint-space distance); the path then stays
    on that branch, unwrapped continuously, as long as it is real, inside the limits and no joint
    steps more than ``break_rad`` between poses. At such a break the pose takes the configuration
    nearest the last solved pose again (a wrist passing through q5 = 0 continues on the flipped
    branch; otherwise the path jumps, as a warm-started numerical IK would lose the branch too).
    Vectorised per smooth run: the Python loop runs once per break, not once per pose. ``raw``:
    the :func:`opw_inverse` of the poses when the caller has it already (n, 8, 6).
    Returns ``(q (n, 6) rad, ok (n,))``; rows of poses without any solution are NaN.
    """
    Q, ok = opw_track_seeds(T_base_tool, params, lower, upper, np.asarray(q_seed, dtype=float).reshape(1, 6),
                            break_rad, raw)  # fmt: skip
    return Q[0], ok[0]


def opw_track_seeds(
    T_base_tool: np.ndarray,
    params: OpwParameters,
    lower: np.ndarray,
    upper: np.ndarray,
    seeds: np.ndarray,
    break_rad: float = 0.35,
    raw: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`opw_track` of one pose sequence (n, 4, 4) mm from each of ``seeds`` (S, 6) rad, the
    branches and their steps computed once: ``(q (S, n, 6) rad, ok (S, n))``."""
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    T = np.asarray(T_base_tool, dtype=float).reshape(-1, 4, 4)
    seeds = np.asarray(seeds, dtype=float).reshape(-1, 6)
    n, S = len(T), len(seeds)
    Q = np.full((S, n, 6), np.nan)
    ok = np.zeros((S, n), dtype=bool)
    if n == 0:
        return Q, ok
    raw = opw_inverse(T, params) if raw is None else np.asarray(raw, dtype=float).reshape(n, 8, 6)  # wrapped
    with np.errstate(invalid="ignore"):
        dstep = _wrap(np.diff(raw, axis=0))  # (n-1, 8, 6): the continuous step on each branch
        smooth = np.all(np.abs(dstep) <= break_rad, axis=-1)  # NaN -> False
    breaks = [np.flatnonzero(~smooth[:, b]) + 1 for b in range(8)]  # pose indices starting a break
    for j in range(S):
        ref = np.clip(seeds[j], lower, upper)
        i = 0
        while i < n:
            cand, valid = nearest_representatives(raw[i], lower, upper, ref)
            if not valid.any():
                i += 1
                continue
            dist = np.where(valid, np.sum((cand - ref) ** 2, axis=1), np.inf)
            b = int(np.argmin(dist))
            br = breaks[b]
            k = np.searchsorted(br, i, side="right")
            end = int(br[k]) if k < len(br) else n
            seg = cand[b] + np.concatenate([np.zeros((1, 6)), np.cumsum(dstep[i : end - 1, b], axis=0)])
            outside = np.flatnonzero(np.any((seg < lower - 1e-9) | (seg > upper + 1e-9), axis=1))
            if len(outside):
                end = i + max(int(outside[0]), 1)
                seg = seg[: end - i]
            Q[j, i:end] = np.clip(seg, lower, upper)
            ok[j, i:end] = True
            ref = Q[j, end - 1]
            i = end
    return Q, ok


def opw_solutions(
    T_base_tool: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    params: OpwParameters = IRB6640_OPW,
    q_ref: np.ndarray | None = None,
    dedupe_tol: float = 1e-6,
) -> tuple[np.ndarray, np.ndarray]:
    """The distinct OPW solutions of one tool pose (4, 4, mm) that lie inside the joint limits.

    Each joint whose range exceeds 2 pi gets the 2 pi-equivalent value nearest ``q_ref`` (default
    zeros). Returns ``(q (k, 6) rad, branch (k,) int)`` with branch indexing :data:`OPW_BRANCHES`;
    ``k`` is 0 for an unreachable pose.
    """
    q, valid = opw_solve_all(np.asarray(T_base_tool, dtype=float).reshape(1, 4, 4), params, lower, upper, q_ref)
    out: list[np.ndarray] = []
    branches: list[int] = []
    for i in np.flatnonzero(valid[0]):
        if any(np.max(np.abs(q[0, i] - o)) < dedupe_tol for o in out):
            continue
        out.append(q[0, i])
        branches.append(int(i))
    if not out:
        return np.zeros((0, 6)), np.zeros(0, dtype=int)
    return np.array(out), np.array(branches, dtype=int)


# ------------------------------------------------------------------ parameters from a URDF chain


def opw_from_chain(
    placements: list[np.ndarray], axes: list[np.ndarray], T_last_tool: np.ndarray
) -> OpwParameters | None:
    """OPW parameters of a 6R chain in the ROS-Industrial layout, or None when it is not one.

    ``placements``: the six joint placements (4, 4, metres) in their parent joint frame (URDF
    ``<origin>``); ``axes``: their unit axes; ``T_last_tool``: the tool frame in joint 6's frame.
    The layout read is the one of ROS-Industrial's ABB / KUKA / Fanuc URDFs: axes z, y, y, x, y, x
    (each possibly negated: the sign), no rotation in the placements, the lower arm vertical and
    the forearm horizontal at zero (so joint 3's offset is -90 deg), the tool's z along joint 6's x.
    The caller checks the result against its own forward kinematics (see
    :meth:`workbench.robot.kinematics.RobotModel`); a wrong reading is then simply not used.
    """
    if len(placements) != 6 or len(axes) != 6:
        return None
    want = (2, 1, 1, 0, 1, 0)
    signs = []
    for ax, k in zip(axes, want, strict=True):
        ax = np.asarray(ax, dtype=float)
        if abs(abs(ax[k]) - 1.0) > 1e-9 or np.linalg.norm(np.delete(ax, k)) > 1e-9:
            return None
        signs.append(int(np.sign(ax[k])))
    if any(not np.allclose(M[:3, :3], np.eye(3), atol=1e-9) for M in placements):
        return None
    t = [np.asarray(M, dtype=float)[:3, 3] for M in placements]
    tool = np.asarray(T_last_tool, dtype=float)
    # the lateral offset b is left to the check; the in-plane lengths are read here
    return OpwParameters(
        a1=float(t[1][0] + t[0][0]),
        a2=float(-(t[3][2] + t[4][2])),
        b=float(sum(v[1] for v in t[1:]) + tool[1, 3]),
        c1=float(t[0][2] + t[1][2]),
        c2=float(t[2][2]),
        c3=float(t[3][0] + t[4][0]),
        c4=float(t[5][0] + tool[0, 3]),
        offsets=(0.0, 0.0, -np.pi / 2, 0.0, 0.0, 0.0),
        signs=tuple(signs),  # type: ignore[arg-type]
    )
