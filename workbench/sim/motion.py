"""A time-parameterised robot motion along an exported program, as a controller would run it.

Model (lengths mm, times s; the robot's clock starts at 0 with the first line):

- Every scan line of the program (its exported scan poses with the trigger on, in run order) is
  one linear move (MoveL) of the scanner TCP from a run-in point before the first scan pose to a
  run-out point after the last, starting and ending at rest. The run-in and run-out extend the
  line along its first / last segment with the end orientation, so the robot is at constant
  speed over the whole part. Along the line the pose is the programmed poses' linear
  interpolation in position and slerp in rotation, by arc length.
- Speed along the line: the programmed scan speed times the speed override (the controller's
  override scales the programmed speed; accelerations stay). The profile is rest to rest with
  the path acceleration ``accel_mm_s2`` and, when ``jerk_mm_s3`` is given, jerk-limited (an S
  curve: the acceleration ramps at the jerk limit) rather than trapezoidal.
- The trigger (TriggL in the program) switches on where the TCP passes the first scan pose and
  off at the last one; both lie in the constant-speed part when the run-in covers the speed ramp
  (the default run-in is the ramp's length plus ``run_margin_mm``).
- Between lines the robot moves in joint space from the run-out end to the next run-in start, a
  trapezoid in time (the slowest joint at its URDF velocity limit, ``ramp_s`` to reach it, as the
  robot stages' cycle time); approach, retract and detour poses are not run (the simulator only
  needs the scanner's motion and a pose log without gaps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from workbench.errors import ParameterError
from workbench.frames import make_pose, matrix_from_quat_wxyz, quat_wxyz_from_matrix
from workbench.robot.runin import (
    PATH_ACCEL_MM_S2,
    PATH_JERK_MM_S3,
    RUN_MARGIN_MM,
    SpeedRamp,
    run_in_length_mm,
)

__all__ = ["MotionSettings", "SpeedRamp", "TimedMotion", "LineMotion", "program_lines", "slerp_quat", "time_program"]


@dataclass(frozen=True)
class MotionSettings:
    """How the simulated controller runs the program (mm, s)."""

    speed_override: float = 1.0  # factor on the programmed speed, (0, 2]
    accel_mm_s2: float = PATH_ACCEL_MM_S2  # path acceleration of the scan lines (the robot stages' run-in)
    jerk_mm_s3: float | None = PATH_JERK_MM_S3  # None: trapezoidal speed profile
    run_in_mm: float | None = None  # None: the speed ramp's length + run_margin_mm
    run_margin_mm: float = RUN_MARGIN_MM
    ramp_s: float = 0.5  # joint moves between lines: time to reach the joint velocity limit

    def __post_init__(self) -> None:
        checks = [
            (math.isfinite(self.speed_override) and 0.0 < self.speed_override <= 2.0,
             f"speed override must be in (0, 2] (1 = programmed speed), got {self.speed_override:g}"),
            (math.isfinite(self.accel_mm_s2) and self.accel_mm_s2 > 0,
             f"path acceleration must be > 0 mm/s^2, got {self.accel_mm_s2:g}"),
            (self.jerk_mm_s3 is None or (math.isfinite(self.jerk_mm_s3) and self.jerk_mm_s3 > 0),
             f"jerk limit must be > 0 mm/s^3 (or None: trapezoidal), got {self.jerk_mm_s3!r}"),
            (self.run_in_mm is None or (math.isfinite(self.run_in_mm) and self.run_in_mm >= 0),
             f"run-in must be >= 0 mm, got {self.run_in_mm!r}"),
            (math.isfinite(self.run_margin_mm) and self.run_margin_mm >= 0,
             f"run-in margin must be >= 0 mm, got {self.run_margin_mm:g}"),
            (math.isfinite(self.ramp_s) and self.ramp_s >= 0, f"ramp time must be >= 0 s, got {self.ramp_s:g}"),
        ]  # fmt: skip
        for ok, message in checks:
            if not ok:
                raise ParameterError(message)


def _rest_to_rest(t: np.ndarray, ramp: SpeedRamp, length_mm: float) -> np.ndarray:
    """Distance (mm) at times t of a rest-to-rest move of ``length_mm`` (>= 2 ramp lengths)."""
    T_r, d_r, v = ramp.duration_s, ramp.distance_mm, ramp.speed
    total = 2.0 * T_r + (length_mm - 2.0 * d_r) / v
    t = np.clip(np.asarray(t, dtype=float), 0.0, total)
    return np.where(
        t < T_r, ramp.position(t),
        np.where(t <= total - T_r, d_r + v * (t - T_r), length_mm - ramp.position(total - t)),
    )  # fmt: skip


def _unit_trapezoid(u: np.ndarray, ramp_fraction: float) -> np.ndarray:
    """Fraction of a joint move done at normalised time u in [0, 1], trapezoidal speed with
    acceleration phases of ``ramp_fraction`` (<= 0.5) of the time at each end."""
    r = min(max(ramp_fraction, 1e-9), 0.5)
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    v = 1.0 / (1.0 - r)  # peak speed in units of the move per unit time
    a = v / r
    return np.where(u < r, 0.5 * a * u**2, np.where(u <= 1.0 - r, 0.5 * a * r**2 + v * (u - r), 1.0 - 0.5 * a * (1.0 - u) ** 2))


# ------------------------------------------------------------------------------------ the lines


def slerp_quat(q0: np.ndarray, q1: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Spherical interpolation of unit quaternions (n, 4) (wxyz) at weights w (n,) in [0, 1]."""
    q0 = np.asarray(q0, dtype=float)
    q1 = np.asarray(q1, dtype=float).copy()
    w = np.asarray(w, dtype=float)[:, None]
    dot = np.sum(q0 * q1, axis=1)
    q1[dot < 0] *= -1.0
    dot = np.abs(dot)[:, None]
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin = np.sin(theta)
    near = sin < 1e-9
    with np.errstate(invalid="ignore", divide="ignore"):
        a = np.where(near, 1.0 - w, np.sin((1.0 - w) * theta) / sin)
        b = np.where(near, w, np.sin(w * theta) / sin)
    out = a * q0 + b * q1
    return out / np.linalg.norm(out, axis=1, keepdims=True)


@dataclass(frozen=True, eq=False)
class LineMotion:
    """One scan line as a timed linear move. Poses in the part frame, mm; times on the robot clock.

    rows: (k,) program rows of its scan poses; arc_mm: (k,) their arc length from the first;
    positions: (k, 3), quat_wxyz: (k, 4) the programmed scanner poses; run_in_mm, run_out_mm;
    speed_mm_s: the speed over the part (programmed x override); t_start, t_on, t_off, t_end:
    leaving the run-in point, trigger on (first scan pose), trigger off (last), at rest at the end.
    """

    line_id: int
    layer: int
    line: int
    rows: np.ndarray
    arc_mm: np.ndarray
    positions: np.ndarray
    quat_wxyz: np.ndarray
    run_in_mm: float
    run_out_mm: float
    speed_mm_s: float
    ramp: SpeedRamp
    t_start: float
    t_on: float
    t_off: float
    t_end: float

    @property
    def length_mm(self) -> float:
        """Arc length from the first to the last scan pose (mm)."""
        return float(self.arc_mm[-1])

    def path_coordinate(self, t: np.ndarray) -> np.ndarray:
        """Arc length (mm) from the first scan pose at times t: negative on the run-in."""
        total = self.run_in_mm + self.length_mm + self.run_out_mm
        return _rest_to_rest(np.asarray(t, dtype=float) - self.t_start, self.ramp, total) - self.run_in_mm

    def poses_at(self, sigma: np.ndarray) -> np.ndarray:
        """Scanner poses (n, 4, 4) in the part frame at arc lengths sigma (n,) mm."""
        sigma = np.asarray(sigma, dtype=float)
        p, s = self.positions, self.arc_mm
        if len(s) == 1:
            return np.repeat(make_pose(matrix_from_quat_wxyz(self.quat_wxyz[:1]), p[:1]), len(sigma), axis=0)
        u0 = (p[1] - p[0]) / max(s[1] - s[0], 1e-12)
        u1 = (p[-1] - p[-2]) / max(s[-1] - s[-2], 1e-12)
        k = np.clip(np.searchsorted(s, sigma, side="right") - 1, 0, len(s) - 2)
        w = np.clip((sigma - s[k]) / np.maximum(s[k + 1] - s[k], 1e-12), 0.0, 1.0)
        pos = p[k] + w[:, None] * (p[k + 1] - p[k])
        before, after = sigma < 0.0, sigma > s[-1]
        pos[before] = p[0] + sigma[before, None] * u0
        pos[after] = p[-1] + (sigma[after] - s[-1])[:, None] * u1
        quat = slerp_quat(self.quat_wxyz[k], self.quat_wxyz[k + 1], w)
        return make_pose(matrix_from_quat_wxyz(quat), pos)


def program_lines(program) -> list[tuple[int, int, np.ndarray]]:
    """(layer, line, rows) of every scan line of a RobotProgram: its exported trigger-on rows,
    split where the layer or line changes or the rows stop being consecutive."""
    rows = np.flatnonzero(np.asarray(program.exported, bool) & (np.asarray(program.trigger) == 1))
    if not len(rows):
        return []
    layer, line = np.asarray(program.layer), np.asarray(program.line)
    cut = np.flatnonzero((np.diff(rows) != 1) | (np.diff(layer[rows]) != 0) | (np.diff(line[rows]) != 0)) + 1
    return [(int(layer[g[0]]), int(line[g[0]]), g) for g in np.split(rows, cut)]


@dataclass(frozen=True, eq=False)
class TimedMotion:
    """The program as a timed motion: its lines and the joint moves between them.

    ``transits``: (t0, t1, q0 (6,), q1 (6,)) per move between lines, joint space; ``line_joints``:
    (q at the run-in point, q at the run-out point) per line; duration_s: the whole run.
    """

    lines: tuple[LineMotion, ...]
    transits: tuple[tuple[float, float, np.ndarray, np.ndarray], ...]
    line_joints: tuple[tuple[np.ndarray, np.ndarray], ...]
    settings: MotionSettings
    programmed_speed_mm_s: float
    duration_s: float

    def line_at(self, t: np.ndarray) -> np.ndarray:
        """Line id (n,) running at times t (-1: between lines)."""
        t = np.asarray(t, dtype=float)
        out = np.full(len(t), -1, dtype=np.int64)
        for L in self.lines:
            out[(t >= L.t_start) & (t <= L.t_end)] = L.line_id
        return out


def time_program(program, robot, settings: MotionSettings | None = None) -> TimedMotion:
    """Time-parameterise the exported scan lines of ``program`` (RobotProgram) on ``robot``.

    The joints at the run-in and run-out points come from the robot's IK, followed from the
    program's joints at the first / last scan pose; the joint moves between lines take the
    X.
    """
    from workbench.robot.kinematics import flange_targets
    from workbench.robot.timing import move_time_s

    settings = settings or MotionSettings()
    groups = program_lines(program)
    if not groups:
        raise ParameterError("the program exports no scan line: nothing to run (see its unreachable lines)")
    v_prog = float(program.scan_speed_mm_s)
    v = v_prog * settings.speed_override
    ramp = SpeedRamp(v, settings.accel_mm_s2, settings.jerk_mm_s3)
    run = (run_in_length_mm(v, settings.accel_mm_s2, settings.jerk_mm_s3, settings.run_margin_mm)
           if settings.run_in_mm is None else float(settings.run_in_mm))
    if run + 1e-9 < ramp.distance_mm:
        raise ParameterError(
            f"run-in {run:g} mm is shorter than the {ramp.distance_mm:.1f} mm the robot needs to reach "
            f"{v:g} mm/s at {settings.accel_mm_s2:g} mm/s^2: the trigger would fire while accelerating; "
            f"give a longer run-in (or none: it is then computed)"
        )
    vmax = np.asarray(robot.velocity_limits, dtype=float)
    lines: list[LineMotion] = []
    transits = []
    joints = []
    t = 0.0
    q_prev = None
    for k, (layer, line, rows) in enumerate(groups):
        T = np.asarray(program.T_part_scanner, dtype=float)[rows]
        pos = T[:, :3, 3]
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pos, axis=0), axis=1))])
        quat = quat_wxyz_from_matrix(T[:, :3, :3])
        proto = LineMotion(k, layer, line, rows, arc, pos, quat, run, run, v, ramp, 0.0, 0.0, 0.0, 0.0)
        ends = proto.poses_at(np.array([-run, arc[-1] + run]))
        F = flange_targets(program.T_base_part, ends, program.T_flange_scanner)
        q_first, q_last = np.asarray(program.q)[rows[0]], np.asarray(program.q)[rows[-1]]
        q_in = robot.solve_ik(F[:1], q_first).q[0]
        q_out = robot.solve_ik(F[1:], q_last).q[0]
        if q_prev is not None:
            dt = max(move_time_s(q_in - q_prev, vmax, settings.ramp_s), 1e-3)
            transits.append((t, t + dt, q_prev.copy(), q_in.copy()))
            t += dt
        t_on = t + ramp.duration_s + (run - ramp.distance_mm) / v
        t_off = t_on + arc[-1] / v
        t_end = t_off + (run - ramp.distance_mm) / v + ramp.duration_s
        lines.append(LineMotion(k, layer, line, rows, arc, pos, quat, run, run, v, ramp, t, t_on, t_off, t_end))
        joints.append((q_in, q_out))
        t = t_end
        q_prev = q_out
    return TimedMotion(tuple(lines), tuple(transits), tuple(joints), settings, v_prog, t)
