"""The scan as a real cell records it: a profile stream on the scanner's clock, a robot pose log,
and the cloud assembled from the two, with the trigger lag estimated.

Wiring assumed (documented for the cell): the controller's trigger output (the DO that TriggL
switches at the first and the last scan pose of each line) drives the scanner's gate input; the
scanner runs in gate mode: its own clock ticks at the profile rate, and it exposes a profile at
every tick while the gate is high. It time-stamps each profile on its own clock and the gate's
rising edge too; the controller logs when it switched the DO. The assembly ties the two clocks at
that edge: ``t_profile = t_DO_on + (c_profile - c_edge)``. The signal reaches the scanner
``trigger_lag`` late (output hardware, cable, input filter, exposure midpoint), so every assembled
profile time is ``trigger_lag`` early, which moves the cloud along the motion by speed x lag: the
lag has to be calibrated (:func:`calibrate_lag`) and added back.

The robot pose log is what a background logging task (or EGM position streaming) records: every
``period_s`` (4 ms) the robot clock, the running line's id (-1 between lines), the joints and the
flange pose in the base frame from the controller's forward kinematics. The assembly interpolates
it at each profile time (linear in position, slerp in rotation) and applies the hand-eye:
``p_base = T_base_flange(t) @ T_flange_scanner @ (x_s, 0, z_s)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from workbench.errors import ParameterError
from workbench.frames import invert_pose, make_pose, matrix_from_quat_wxyz, quat_wxyz_from_matrix
from workbench.sim.assemble import Cloud
from workbench.sim.motion import MotionSettings, TimedMotion, _unit_trapezoid, slerp_quat
from workbench.sim.scanner import ScanResult, simulate_scans

#: The files the timed run writes into the plan folder (``workbench simulate --speed-override/--trigger-lag-ms``).
TIMED_FILES = ("scan_timed.ply", "pose_log.csv", "profiles_timed.npz")

# ------------------------------------------------------------------------------ profile stream


@dataclass(frozen=True)
class ProfileClock:
    """The scanner's free-running profile clock: rate (Hz), trigger lag (ms), first tick (ms)."""

    rate_hz: float
    trigger_lag_ms: float = 0.0
    phase_ms: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ParameterError(f"profile rate must be > 0 Hz, got {self.rate_hz:g}")
        if not (math.isfinite(self.trigger_lag_ms) and abs(self.trigger_lag_ms) <= 1000.0):
            raise ParameterError(f"trigger lag must be a number of ms within +-1000, got {self.trigger_lag_ms:g}")
        if not math.isfinite(self.phase_ms):
            raise ParameterError(f"clock phase must be a finite number of ms, got {self.phase_ms:g}")


@dataclass(frozen=True, eq=False)
class ProfileStream:
    """Profiles of a run: true exposure times and the assembled (trigger-tied) stamps, robot clock.

    t_exposure_s, t_stamp_s: (P,); line_id: (P,) the line each was taken on.
    """

    t_exposure_s: np.ndarray
    t_stamp_s: np.ndarray
    line_id: np.ndarray

    def __post_init__(self) -> None:
        for a in (self.t_exposure_s, self.t_stamp_s, self.line_id):
            a.setflags(write=False)


def profile_stream(motion: TimedMotion, clock: ProfileClock) -> ProfileStream:
    """The ticks of the scanner clock while its gate is high, line by line (gate mode)."""
    lag = clock.trigger_lag_ms / 1000.0
    period = 1.0 / clock.rate_hz
    phase = clock.phase_ms / 1000.0
    t_all, id_all = [], []
    for L in motion.lines:
        lo, hi = L.t_on + lag, L.t_off + lag
        k0, k1 = math.ceil((lo - phase) / period - 1e-9), math.floor((hi - phase) / period + 1e-9)
        t = phase + period * np.arange(k0, k1 + 1)
        t_all.append(t)
        id_all.append(np.full(len(t), L.line_id, dtype=np.int64))
    t = np.concatenate(t_all) if t_all else np.zeros(0)
    return ProfileStream(t, t - lag, np.concatenate(id_all) if id_all else np.zeros(0, np.int64))


def true_scanner_poses(motion: TimedMotion, stream: ProfileStream) -> np.ndarray:
    """Where the scanner really was (part frame, (P, 4, 4) mm) at each exposure."""
    out = np.empty((len(stream.t_exposure_s), 4, 4))
    for L in motion.lines:
        m = stream.line_id == L.line_id
        out[m] = L.poses_at(L.path_coordinate(stream.t_exposure_s[m]))
    return out


# ------------------------------------------------------------------------------------ pose log


@dataclass(frozen=True, eq=False)
class PoseLog:
    """The robot's pose log: t_s (m,), line_id (m,), q (m, 6) rad, and the flange pose in the base
    frame as position_mm (m, 3) and quat_wxyz (m, 4) (scalar first, one hemisphere along the log);
    unreached: samples on a line (run-in / run-out) the IK could not solve (logged at the last
    solved joints, as a controller would stop there)."""

    t_s: np.ndarray
    line_id: np.ndarray
    q: np.ndarray
    position_mm: np.ndarray
    quat_wxyz: np.ndarray
    period_s: float
    unreached: int = 0

    def __post_init__(self) -> None:
        for a in (self.t_s, self.line_id, self.q, self.position_mm, self.quat_wxyz):
            a.setflags(write=False)

    def __len__(self) -> int:
        return int(len(self.t_s))

    def T_base_flange_at(self, t: np.ndarray) -> np.ndarray:
        """Flange poses (n, 4, 4) mm at times t (n,) s: linear in position, slerp in rotation between
        the two log samples around each time (clamped to the log's span)."""
        t = np.clip(np.asarray(t, dtype=float), self.t_s[0], self.t_s[-1])
        k = np.clip(np.searchsorted(self.t_s, t, side="right") - 1, 0, len(self.t_s) - 2)
        w = (t - self.t_s[k]) / np.maximum(self.t_s[k + 1] - self.t_s[k], 1e-12)
        pos = self.position_mm[k] + w[:, None] * (self.position_mm[k + 1] - self.position_mm[k])
        quat = slerp_quat(self.quat_wxyz[k], self.quat_wxyz[k + 1], w)
        return make_pose(matrix_from_quat_wxyz(quat), pos)

    def as_arrays(self) -> dict[str, np.ndarray]:
        """The log's arrays by name (s, rad, mm)."""
        return {"t_s": self.t_s, "line_id": self.line_id, "q_rad": self.q, "position_mm": self.position_mm,
                "quat_wxyz": self.quat_wxyz}  # fmt: skip


def record_pose_log(motion: TimedMotion, program, robot, period_s: float = 0.004) -> PoseLog:
    """Sample the run every ``period_s``: on a line the joints of the scanner's pose there (IK
    followed along the line from its run-in joints), between lines the joint move; the logged
    pose is the forward kinematics of the joints, as the controller reports it."""
    from workbench.robot.kinematics import flange_targets

    if not (math.isfinite(period_s) and period_s > 0):
        raise ParameterError(f"pose log period must be > 0 s, got {period_s:g}")
    t = np.arange(0.0, motion.duration_s + 0.5 * period_s, period_s)
    line = motion.line_at(t)
    Q = np.full((len(t), 6), np.nan)
    unreached = 0
    for L, (q_in, _) in zip(motion.lines, motion.line_joints, strict=True):
        m = np.flatnonzero(line == L.line_id)
        if not len(m):
            continue
        T = L.poses_at(L.path_coordinate(t[m]))
        F = flange_targets(program.T_base_part, T, program.T_flange_scanner)
        res = robot.solve_ik(F, q_in)
        Q[m] = res.q
        unreached += int((~res.success).sum())
    for t0, t1, q0, q1 in motion.transits:
        m = np.flatnonzero((t > t0) & (t < t1) & (line < 0))
        if not len(m):
            continue
        dur = t1 - t0
        r = 0.5 if dur <= 2 * motion.settings.ramp_s else motion.settings.ramp_s / dur
        Q[m] = q0 + _unit_trapezoid((t[m] - t0) / dur, r)[:, None] * (q1 - q0)
    gaps = np.flatnonzero(~np.isfinite(Q).all(axis=1))
    for i in gaps:  # the instant between a transit and a line: the nearest sample's joints
        Q[i] = Q[i - 1] if i > 0 else Q[min(i + 1, len(Q) - 1)]
    F = robot.fk_many(Q)
    quat = quat_wxyz_from_matrix(F[:, :3, :3])
    flip = np.concatenate([[False], np.sum(quat[1:] * quat[:-1], axis=1) < 0])
    sign = np.where(np.cumsum(flip) % 2 == 1, -1.0, 1.0)
    return PoseLog(t, line, Q, F[:, :3, 3].copy(), quat * sign[:, None], float(period_s), unreached)


# ---------------------------------------------------------------------------------- assembly


def assemble_from_log(
    scan: ScanResult, t_stamp_s: np.ndarray, log: PoseLog, T_flange_scanner: np.ndarray, lag_s: float = 0.0
) -> Cloud:
    """The cloud (robot base frame, mm) of profiles stamped ``t_stamp_s`` (P,), through the pose
    log at ``t_stamp + lag_s`` and the hand-eye ``T_flange_scanner`` (4, 4) mm."""
    T = log.T_base_flange_at(np.asarray(t_stamp_s, dtype=float) + lag_s) @ np.asarray(T_flange_scanner, float)
    prof = np.nonzero(scan.valid)[0]
    return Cloud(points=scan.points_through(T), profile=prof, facet=scan.measured_facets().astype(np.int64))


@dataclass(frozen=True, eq=False)
class LagCalibration:
    """The trigger lag that best puts the cloud on the CAD: lag_ms, the mean |d| (mm, nominal
    placement, no ICP) there and at lag 0, and the objective over the coarse grid."""

    lag_ms: float
    mean_abs_mm: float
    mean_abs_at_zero_mm: float
    grid_ms: np.ndarray
    grid_mean_abs_mm: np.ndarray
    points_used: int

    def as_dict(self) -> dict:
        """The calibration as a JSON-ready dict (ms, mm)."""
        return {"lag_ms": round(self.lag_ms, 4), "mean_abs_mm": self.mean_abs_mm,
                "mean_abs_at_zero_mm": self.mean_abs_at_zero_mm, "points_used": self.points_used,
                "method": "minimise mean |d| to the CAD at the nominal placement over the lag "
                          "(1 ms grid, then golden section to 0.01 ms)"}  # fmt: skip


def calibrate_lag(
    scan: ScanResult, t_stamp_s: np.ndarray, log: PoseLog, T_flange_scanner: np.ndarray, index,
    T_base_part: np.ndarray, search_ms: tuple[float, float] = (-30.0, 30.0), max_points: int = 20_000,
    grid_points: int = 4_000, seed: int = 0,
) -> LagCalibration:  # fmt: skip
    """Estimate the trigger lag from a scan of a known part (``index``: a SurfaceIndex of its CAD in
    the part frame, placed at ``T_base_part``): the lag whose assembled cloud lies closest to it.

    The motion must cross the surface's shape (slopes or edges along the lines, or lines run both
    ways); on a flat plate scanned one way a lag only slides the cloud along the plate.
    A 1 ms grid over ``search_ms`` on ``grid_points`` of the points, then a golden-section search
    around its best on ``max_points`` of them (seeded random subsets).
    """
    prof, ray = np.nonzero(scan.valid)
    if not len(prof):
        raise ParameterError("the scan holds no measured points: nothing to calibrate the lag with")
    rng = np.random.default_rng(seed)
    pick = np.sort(rng.choice(len(prof), min(max_points, len(prof)), replace=False))
    prof, ray = prof[pick], ray[pick]
    x, z = scan.x_mm[prof, ray], scan.z_mm[prof, ray]
    T_part_base = invert_pose(np.asarray(T_base_part, dtype=float))
    H = np.asarray(T_flange_scanner, dtype=float)
    stamps = np.asarray(t_stamp_s, dtype=float)

    order = rng.permutation(len(prof))  # the grid's points: the first grid_points of a shuffle
    prof, x, z = prof[order], x[order], z[order]
    profiles = {n: np.unique(prof[:n], return_inverse=True) for n in (grid_points, None)}

    def objective(lag_ms: float, n: int | None = None) -> float:
        sl = slice(0, n)
        p = _points_at(log, stamps, profiles[n], x[sl], z[sl], H, lag_ms, T_part_base)
        return float(np.mean(np.abs(index.closest(p)[2])))

    grid = np.arange(search_ms[0], search_ms[1] + 0.5, 1.0)
    values = np.array([objective(g, grid_points) for g in grid])
    k = int(np.argmin(values))
    best = _golden_min(objective, grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)])
    return LagCalibration(best, objective(best), objective(0.0), grid, values, int(len(prof)))


def _points_at(log: PoseLog, t_stamp_s: np.ndarray, profiles: tuple[np.ndarray, np.ndarray], x: np.ndarray,
               z: np.ndarray, T_flange_scanner: np.ndarray, lag_ms: float,
               T_frame_base: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
    """(n, 3) mm: points at profile coordinates ``x``, ``z`` (n,) mm assembled from the pose log
    with the stamps moved by ``lag_ms``, in the base frame (or ``T_frame_base`` @ base). ``profiles``:
    ``np.unique(point's profile, return_inverse=True)``: one pose per profile, shared by its points."""
    u, inv = profiles
    T = log.T_base_flange_at(t_stamp_s[u] + lag_ms / 1000.0)
    if T_frame_base is not None:
        T = T_frame_base @ T
    T = (T @ T_flange_scanner)[inv]
    return T[:, :3, 3] + T[:, :3, 0] * x[:, None] + T[:, :3, 2] * z[:, None]


def _golden_min(f, a: float, b: float, tol: float = 0.01) -> float:
    """The minimiser of a unimodal f on [a, b] to ``tol`` (golden-section search)."""
    g = (math.sqrt(5.0) - 1.0) / 2.0
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = f(c), f(d)
    while b - a > tol:
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = f(d)
    return 0.5 * (a + b)


def calibrate_lag_both_ways(
    scan: ScanResult, stream: ProfileStream, log: PoseLog, T_flange_scanner: np.ndarray,
    search_ms: tuple[float, float] = (-30.0, 30.0), max_points: int = 3_000, radius_mm: float = 1.5,
    max_reference: int = 60_000, seed: int = 0,
) -> tuple[float, float]:  # fmt: skip
    """The trigger lag from the program's own lines, without the CAD: ``(lag_ms, gap_mm)``.

    Neighbouring lines run in opposite directions (the boustrophedon) over a shared strip; a lag
    moves each line's cloud forward along its own motion, so the two clouds of the strip slide
    apart over the surface's slopes and edges. For each such pair, points of one line are measured
    against the local plane of the other's nearest points (12 within ``radius_mm`` or 1.5 profile
    spacings, from two profiles at least; no plane near counts as the radius); the lag
    minimising the mean gap is the estimate (2 ms grid, then golden section to 0.01 ms). At most
    ``max_points`` points of one line and ``max_reference`` of the other per pair (seeded subsets).
    Needs lines run both ways with overlap over a surface that is not flat along the motion.
    """
    from scipy.spatial import cKDTree

    prof, ray = np.nonzero(scan.valid)
    line = stream.line_id[prof]
    H = np.asarray(T_flange_scanner, dtype=float)
    T0 = log.T_base_flange_at(stream.t_stamp_s) @ H
    same = stream.line_id[1:] == stream.line_id[:-1]
    spacing = np.linalg.norm(np.diff(T0[:, :3, 3], axis=0), axis=1)[same]
    radius = max(radius_mm, 1.5 * float(np.median(spacing))) if len(spacing) else radius_mm
    ids = np.unique(line)
    direction = {}
    for i in ids:  # the motion direction of each line, base frame
        m = np.flatnonzero(stream.line_id == i)
        d = T0[m[-1], :3, 3] - T0[m[0], :3, 3]
        direction[i] = d / max(np.linalg.norm(d), 1e-12)
    pairs = [(a, b) for a, b in zip(ids[:-1], ids[1:], strict=True) if direction[a] @ direction[b] < -0.5]
    if not pairs:
        raise ParameterError("no neighbouring lines run in opposite directions: the both-ways lag calibration "
                             "needs a line scanned back and forth (use the CAD-based calibrate_lag)")  # fmt: skip
    rng = np.random.default_rng(seed)
    x, z = scan.x_mm[prof, ray], scan.z_mm[prof, ray]

    def points(lag_ms: float, sel: np.ndarray, profiles: tuple | None = None) -> np.ndarray:
        profiles = np.unique(prof[sel], return_inverse=True) if profiles is None else profiles
        return _points_at(log, stream.t_stamp_s, profiles, x[sel], z[sel], H, lag_ms)

    chosen = []
    for a, b in pairs:  # the strip both lines cover: A's points within reach of B's (at lag 0)
        ia, ib = np.flatnonzero(line == a), np.flatnonzero(line == b)
        side = np.cross(T0[0, :3, 2], direction[a])  # across the motion, in the surface
        sa, sb = points(0.0, ia) @ side, points(0.0, ib) @ side  # invariant to the lag: it moves along
        inner = (sa > sb.min() + radius) & (sa < sb.max() - radius)
        ia, sa = ia[inner], sa[inner]
        if len(ia) < 20:
            continue
        ib = ib[(sb > sa.min() - 2 * radius) & (sb < sa.max() + 2 * radius)]
        ib = np.sort(rng.choice(ib, min(max_reference, len(ib)), replace=False))
        ia = np.sort(rng.choice(ia, min(max_points, len(ia)), replace=False))
        chosen.append((ia, ib, np.unique(prof[ia], return_inverse=True), np.unique(prof[ib], return_inverse=True)))
    if not chosen:
        raise ParameterError("the lines run both ways do not overlap: no strip to calibrate the lag on")

    def gap(lag_ms: float) -> float:
        total, count = 0.0, 0
        for ia, ib, profiles_a, profiles_b in chosen:
            pa, pb = points(lag_ms, ia, profiles_a), points(lag_ms, ib, profiles_b)
            dist, nb = cKDTree(pb).query(pa, k=12, distance_upper_bound=radius)
            d = np.full(len(pa), radius)  # no surface of the other line near: the largest gap counted
            ok = np.all(np.isfinite(dist), axis=1)
            nbc = np.where(ok[:, None], nb, 0)
            ok &= np.ptp(prof[ib][nbc], axis=1) > 0  # neighbours on two profiles at least: a plane
            if ok.any():
                nbr = pb[nb[ok]]  # (m, 12, 3)
                c = nbr.mean(axis=1)
                cov = np.einsum("mki,mkj->mij", nbr - c[:, None], nbr - c[:, None])
                normal = np.linalg.eigh(cov)[1][:, :, 0]
                d[ok] = np.minimum(np.abs(np.einsum("mi,mi->m", pa[ok] - c, normal)), radius)
            total += float(d.sum())
            count += len(d)
        return total / count

    grid = np.arange(search_ms[0], search_ms[1] + 1.0, 2.0)
    values = np.array([gap(g) for g in grid])
    k = int(np.argmin(values))
    best = _golden_min(gap, grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)])
    return best, gap(best)


# ------------------------------------------------------------------------------------ the run


@dataclass(frozen=True, eq=False)
class TimedScan:
    """A simulated run: motion, profile stream, the profiles cast at the true poses, the pose log."""

    motion: TimedMotion
    clock: ProfileClock
    stream: ProfileStream
    scan: ScanResult
    log: PoseLog


def simulate_timed(program, robot, mesh, scanner, clock: ProfileClock, settings=None, log_period_s: float = 0.004,
                   seed: int | None = 0) -> TimedScan:  # fmt: skip
    """Run ``program`` (RobotProgram) in time, stream profiles in gate mode and log the poses.

    ``mesh``: the surface scanned (part frame; a RayCaster or what it takes); ``scanner``: the
    LineScanner; ``clock``: the scanner's :class:`ProfileClock`; ``settings``:
    :class:`~workbench.sim.motion.MotionSettings` (default: programmed speed, 2 m/s^2, jerk-limited).
    """
    from workbench.sim.motion import time_program

    motion = time_program(program, robot, settings)
    stream = profile_stream(motion, clock)
    T_true = true_scanner_poses(motion, stream)
    rows = np.array([motion.lines[i].rows[0] for i in stream.line_id], dtype=np.int64)
    scan = simulate_scans(mesh, T_true, scanner, pose_index=rows, seed=seed)
    log = record_pose_log(motion, program, robot, log_period_s)
    return TimedScan(motion, clock, stream, scan, log)


def line_spacing(run: TimedScan, lag_s: float, T_flange_scanner: np.ndarray) -> list[dict]:
    """Per line: profiles and the spacing (mm) between consecutive profiles' scanner origins
    along the line, from the assembled poses (log at stamp + lag)."""
    T = run.log.T_base_flange_at(run.stream.t_stamp_s + lag_s) @ np.asarray(T_flange_scanner, float)
    out = []
    for L in run.motion.lines:
        m = np.flatnonzero(run.stream.line_id == L.line_id)
        gaps = np.linalg.norm(np.diff(T[m, :3, 3], axis=0), axis=1)
        out.append({
            "line_id": L.line_id, "layer": L.layer, "line": L.line, "profiles": int(len(m)),
            "length_mm": round(L.length_mm, 3), "speed_mm_s": round(L.speed_mm_s, 3),
            "spacing_mean_mm": float(gaps.mean()) if len(gaps) else None,
            "spacing_min_mm": float(gaps.min()) if len(gaps) else None,
            "spacing_max_mm": float(gaps.max()) if len(gaps) else None,
        })  # fmt: skip
    return out


def timed_report(plan, program, robot, caster, scanner, clock: ProfileClock, settings=None, seed: int = 0,
                 log_period_s: float = 0.004, max_points: int = 50_000) -> tuple[dict, Cloud, TimedScan]:  # fmt: skip
    """The timed simulation of ``workbench simulate --speed-override/--trigger-lag-ms``: the run, its
    cloud before and after the lag calibration against the CAD, and the spacing along each line.
    Deviations (after ICP, and at the placement without it) over ``max_points`` points of a cloud.

    Returns (simulation.json's ``timed`` section, the calibrated cloud, the run).
    """
    from workbench.sim.deviation import SurfaceIndex, compare_cloud

    run = simulate_timed(program, robot, caster, scanner, clock, settings, log_period_s, seed)
    H = np.asarray(program.T_flange_scanner, dtype=float)
    index = SurfaceIndex(plan.mesh.vertices, plan.mesh.faces, seed=seed)
    raw = assemble_from_log(run.scan, run.stream.t_stamp_s, run.log, H, 0.0)
    if not len(raw):
        raise ParameterError("the timed run measured no point: nothing to assemble")
    cal = calibrate_lag(run.scan, run.stream.t_stamp_s, run.log, H, index, program.T_base_part, max_points=10_000,
                        seed=seed)  # fmt: skip
    fixed = assemble_from_log(run.scan, run.stream.t_stamp_s, run.log, H, cal.lag_ms / 1000.0)
    try:
        lag2, gap2 = calibrate_lag_both_ways(run.scan, run.stream, run.log, H, seed=seed)
        both_ways = {"lag_ms": round(lag2, 4), "error_ms": round(lag2 - clock.trigger_lag_ms, 4), "gap_mm": gap2,
                     "method": "no CAD: neighbouring lines run both ways over a shared strip, the lag that closes "
                               "the gap between their clouds (point to local plane)"}  # fmt: skip
    except ParameterError as exc:
        both_ways = {"lag_ms": None, "reason": str(exc)}

    def deviation(cloud: Cloud) -> dict:
        icp = compare_cloud(cloud.points, plan.mesh.vertices, plan.mesh.faces, program.T_base_part, seed=seed,
                            index=index, max_points=max_points)  # fmt: skip
        nominal = compare_cloud(cloud.points, plan.mesh.vertices, plan.mesh.faces, program.T_base_part,
                                refine=False, seed=seed, index=index, max_points=max_points)  # fmt: skip
        keys = ("mean_abs_mm", "p95_abs_mm", "max_abs_mm", "mean_mm", "count")
        return {"after_icp": {k: icp.stats[k] for k in keys}, "at_placement": {k: nominal.stats[k] for k in keys}}

    lines = line_spacing(run, cal.lag_ms / 1000.0, H)
    spacings = np.array([x["spacing_mean_mm"] for x in lines if x["spacing_mean_mm"] is not None])
    m = run.motion
    st = m.settings
    report = {
        "wiring": "trigger DO (TriggL at the first / last scan pose) -> scanner gate input; gate mode on the "
                  "scanner's clock; profile times tied to the DO switching time at the gate edge",
        "speed_override": st.speed_override,
        "programmed_speed_mm_s": m.programmed_speed_mm_s,
        "speed_mm_s": m.programmed_speed_mm_s * st.speed_override,
        "accel_mm_s2": st.accel_mm_s2,
        "jerk_mm_s3": st.jerk_mm_s3,
        "profile": "jerk-limited S curve" if st.jerk_mm_s3 is not None else "trapezoidal",
        "run_in_mm": m.lines[0].run_in_mm,
        "ramp_mm": m.lines[0].ramp.distance_mm,
        "rate_hz": clock.rate_hz,
        "trigger_lag_ms": clock.trigger_lag_ms,
        "shift_uncalibrated_mm": m.programmed_speed_mm_s * st.speed_override * clock.trigger_lag_ms / 1000.0,
        "run_s": m.duration_s,
        "lines": len(m.lines),
        "profiles": int(run.scan.profiles),
        "points": int(len(fixed)),
        "pose_log": {"samples": len(run.log), "period_ms": run.log.period_s * 1000.0,
                     "unreached_samples": run.log.unreached},  # fmt: skip
        "spacing_mm": {"mean": float(spacings.mean()), "min": float(spacings.min()), "max": float(spacings.max()),
                       "expected": m.programmed_speed_mm_s * st.speed_override / clock.rate_hz},  # fmt: skip
        "per_line": lines,
        "lag_calibration": {**cal.as_dict(), "error_ms": round(cal.lag_ms - clock.trigger_lag_ms, 4)},
        "lag_both_ways": both_ways,
        "deviation_uncalibrated": deviation(raw),
        "deviation_calibrated": deviation(fixed),
    }
    return report, fixed, run


def timed_summary(t: dict) -> list[str]:
    """Text lines of a ``timed`` report for the command line."""
    sp, cal = t["spacing_mm"], t["lag_calibration"]
    un, ca = t["deviation_uncalibrated"]["after_icp"], t["deviation_calibrated"]["after_icp"]
    return [
        f"timed run: {t['lines']} lines at {t['speed_mm_s']:g} mm/s (override {t['speed_override']:g}, "
        f"{t['profile']}, run-in {t['run_in_mm']:.1f} mm), {t['profiles']} profiles at {t['rate_hz']:g} Hz, "
        f"{t['pose_log']['samples']} logged poses, {t['run_s']:.1f} s",
        f"spacing along the lines: mean {sp['mean']:.4f} mm (min {sp['min']:.4f}, max {sp['max']:.4f}; "
        f"speed / rate = {sp['expected']:.4f})",
        f"trigger lag {t['trigger_lag_ms']:g} ms (a {t['shift_uncalibrated_mm']:.3f} mm shift along the motion): "
        f"uncalibrated mean |d| {un['mean_abs_mm']:.4f} mm (95% {un['p95_abs_mm']:.4f}); calibrated lag "
        f"{cal['lag_ms']:.2f} ms (error {cal['error_ms']:+.2f}): mean |d| {ca['mean_abs_mm']:.4f} mm "
        f"(95% {ca['p95_abs_mm']:.4f})",
        "lag from lines run both ways (no CAD): "
        + (f"{t['lag_both_ways']['lag_ms']:.2f} ms (error {t['lag_both_ways']['error_ms']:+.2f})"
           if t["lag_both_ways"].get("lag_ms") is not None else t["lag_both_ways"]["reason"]),
    ] + ([f"timed run files: {', '.join(t['files'])}"] if t.get("files") else [])


def timed_options_from_args(args) -> tuple[MotionSettings, float]:
    """(MotionSettings, trigger lag ms) of ``--speed-override`` / ``--trigger-lag-ms`` (defaults 1
    and 0), checked: a bad value raises ParameterError before anything is simulated."""
    override = 1.0 if args.speed_override is None else float(args.speed_override)
    lag = 0.0 if args.trigger_lag_ms is None else float(args.trigger_lag_ms)
    ProfileClock(1.0, lag)  # checks the lag
    return MotionSettings(speed_override=override), lag


def run_timed_for_cli(plan, program, robot, caster, scanner, options: tuple, out_dir, seed: int = 0) -> dict:
    """``workbench simulate --speed-override F --trigger-lag-ms MS``: the timed run with the lag
    calibrated (``options`` from :func:`timed_options_from_args`); writes OUT/scan_timed.ply (the
    calibrated cloud), OUT/pose_log.csv (the 4 ms log) and OUT/profiles_timed.npz (profiles with
    their stamps); returns the ``timed`` report."""
    from pathlib import Path

    from workbench.sim.assemble import write_ply

    settings, lag = options
    clock = ProfileClock(plan.params.rate_hz, lag)
    report, cloud, run = timed_report(plan, program, robot, caster, scanner, clock, settings, seed=seed)
    d = Path(out_dir)
    write_ply(d / "scan_timed.ply", cloud.points)
    write_pose_log_csv(d / "pose_log.csv", run.log)
    np.savez_compressed(d / "profiles_timed.npz", t_stamp_s=run.stream.t_stamp_s, line_id=run.stream.line_id,
             x_mm=run.scan.x_mm.astype(np.float32), z_mm=run.scan.z_mm.astype(np.float32),
             status=run.scan.status)  # fmt: skip
    report["files"] = list(TIMED_FILES)
    return report


def write_pose_log_csv(path, log: PoseLog) -> None:
    """The pose log as CSV: t_s, line_id, flange x/y/z mm and quaternion w/x/y/z, joints deg."""
    head = "t_s,line_id,x_mm,y_mm,z_mm,qw,qx,qy,qz," + ",".join(f"j{i}_deg" for i in range(1, 7))
    data = np.column_stack([log.t_s, log.line_id, log.position_mm, log.quat_wxyz, np.degrees(log.q)])
    fmt = ["%.4f", "%d"] + ["%.6f"] * 3 + ["%.9f"] * 4 + ["%.6f"] * 6
    np.savetxt(path, data, fmt=fmt, delimiter=",", header=head, comments="")
