"""Display time along the path (no viser): the plan's timeline (scanner only) and the robot
program's (joints interpolated, unreachable poses held). Positions in mm in the part frame,
quaternions scalar-first (w, x, y, z), times in seconds."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from workbench.frames import quat_wxyz_from_matrix, unit
from workbench.plan.path import KINDS
from workbench.plan.pipeline import Plan
from workbench.ui.draw import KIND_SCAN, TRANSIT_SPEED_MM_S, ScanLines, scan_lines, scanning_mask


@dataclass(frozen=True)
class Pose:
    """The scanner's pose at a time: position (3,) mm and wxyz (4,) in the part frame, and where on the path."""

    position: np.ndarray
    wxyz: np.ndarray
    index: int  # path index of the segment's first pose
    kind: str
    layer: int
    line: int
    run: int  # scan run index, -1 off a line


def _interpolate(timeline: Any, t: float) -> tuple[int, int, float, np.ndarray, np.ndarray]:
    """(j, k, u, position (3,), wxyz (4,)) at time ``t`` (s) along a timeline's ``times``, ``dt``,
    ``positions`` and ``quats`` (at least one row): rows j and k = j + 1, linear in u from 0 to 1."""
    n = len(timeline.positions)
    if n == 1:
        j, u = 0, 0.0
    else:
        t = float(np.clip(t, 0.0, timeline.duration_s))
        j = int(np.clip(np.searchsorted(timeline.times, t, side="right") - 1, 0, n - 2))
        u = (t - timeline.times[j]) / timeline.dt[j] if timeline.dt[j] > 0 else 0.0
        u = float(np.clip(u, 0.0, 1.0))
    k = min(j + 1, n - 1)
    position = (1 - u) * timeline.positions[j] + u * timeline.positions[k]
    qa, qb = timeline.quats[j], timeline.quats[k]
    if np.dot(qa, qb) < 0:
        qb = -qb
    return j, k, u, position, unit((1 - u) * qa + u * qb)


class Timeline:
    """Display time along the path: scan segments at the scan speed, moves at TRANSIT_SPEED_MM_S."""

    def __init__(self, plan: Plan, lines: ScanLines | None = None) -> None:
        path = plan.path
        self.positions = np.asarray(path.positions, dtype=float)
        self.quats = np.asarray(path.quat_wxyz, dtype=float)
        self.kind = np.asarray(path.kind)
        self.layer = np.asarray(path.layer)
        self.line = np.asarray(path.line)
        n = len(self.positions)
        self.lines = lines if lines is not None else scan_lines(plan)
        if n >= 2:
            length = np.linalg.norm(np.diff(self.positions, axis=0), axis=1)
            speed = np.where(scanning_mask(plan), plan.params.scan_speed_mm_s, TRANSIT_SPEED_MM_S)
            self.dt = length / speed
        else:
            self.dt = np.zeros(0)
        self.times = np.concatenate([[0.0], np.cumsum(self.dt)])
        # Which scan run each pose belongs to (-1 for none).
        self.run_of = np.full(n, -1, dtype=np.int64)
        for r, (a, b) in enumerate(zip(self.lines.run_start, self.lines.run_end, strict=True)):
            self.run_of[a : b + 1] = r

    @property
    def duration_s(self) -> float:
        """The path's display time (s)."""
        return float(self.times[-1])

    def pose_at(self, t: float) -> Pose:
        """The pose at time ``t`` (s; clipped to the path)."""
        if len(self.positions) == 0:
            return Pose(np.zeros(3), np.array([1.0, 0, 0, 0]), 0, "scan", -1, -1, -1)
        j, k, u, position, q = _interpolate(self, t)
        near = j if u < 0.5 else k
        return Pose(
            position=position,
            wxyz=q,
            index=j,
            kind=KINDS[int(self.kind[near])],
            layer=int(self.layer[near]),
            line=int(self.line[near]) if self.kind[near] == KIND_SCAN else -1,
            run=int(self.run_of[near]),
        )

    def run_segments(self, run: int) -> np.ndarray:
        """The merged scan pieces of one run (for highlighting the current line)."""
        if run < 0:
            return np.zeros((0, 2, 3))
        return self.lines.segments[self.lines.run == run]


@dataclass(frozen=True)
class RobotPose(Pose):
    """A :class:`Pose` along the robot program: also the joints to show and whether they are held."""

    q: np.ndarray | None = None  # (6,) rad; None: no reachable pose yet
    held: bool = False  # the pose is unreachable: the robot holds its last reachable joints
    row: int = 0  # program row of the segment's first pose


class RobotTimeline:
    """Time along the robot program (every row, detours included), joints interpolated.

    Segment times: between scan poses of one line, the distance at the scan speed; other moves
    between reachable poses, as the robot stage times them (trapezoidal joint move, never faster
    than the TCP chord at the transit speed), so for a fully exported program the duration is the
    program's cycle time; a move into or out of an unreachable pose, its chord at the transit speed
    (display only). Joints are interpolated linearly between reachable poses; at an unreachable pose
    the robot holds the last reachable configuration.
    """

    def __init__(self, plan: Plan, program, velocity_limits: np.ndarray, scan_lines_: ScanLines | None = None) -> None:
        from workbench.robot.blocks import MOVE_SCAN
        from workbench.robot.program import move_time_s  # numpy only; no viser

        self.program = program  # the RobotProgram animated
        T = np.asarray(program.T_part_scanner, dtype=float)
        self.positions = T[:, :3, 3].copy()
        self.quats = quat_wxyz_from_matrix(T[:, :3, :3]) if len(T) else np.zeros((0, 4))
        self.kind = np.asarray(program.kind)
        self.layer = np.asarray(program.layer)
        self.line = np.asarray(program.line)
        self.q = np.asarray(program.q, dtype=float)
        self.ok = np.asarray(program.reachable, dtype=bool)
        n = len(self.kind)
        self.lines = scan_lines_ if scan_lines_ is not None else scan_lines(plan)
        ramp_s = float(program.timing.get("ramp_s", 0.5))
        transit = float(program.transit_speed_mm_s)
        scan_speed = float(program.scan_speed_mm_s)
        vmax = np.asarray(velocity_limits, dtype=float)
        dt = np.zeros(max(n - 1, 0))
        if n >= 2:
            chord = np.linalg.norm(np.diff(self.positions, axis=0), axis=1)
            # The robot stages' own flag (as their cycle time): moves along a line, run-in/out included.
            scan = np.asarray(program.move)[1:] == MOVE_SCAN
            both = self.ok[1:] & self.ok[:-1]
            dt = np.where(scan, chord / scan_speed, chord / transit)
            for i in np.flatnonzero(~scan & both):
                dt[i] = max(move_time_s(self.q[i + 1] - self.q[i], vmax, ramp_s), dt[i])
        self.dt = dt
        self.times = np.concatenate([[0.0], np.cumsum(dt)])
        # Index of the last reachable row at or before each row (-1: none yet).
        idx = np.where(self.ok, np.arange(n), -1)
        self.last_ok = np.maximum.accumulate(idx) if n else idx
        first_ok = np.flatnonzero(self.ok)
        self.q_start = self.q[first_ok[0]] if len(first_ok) else None
        # Scan run of each row, from the plan's runs (detour rows: none).
        run_of_path = np.full(len(plan.path.kind), -1, dtype=np.int64)
        for r, (a, b) in enumerate(zip(self.lines.run_start, self.lines.run_end, strict=True)):
            run_of_path[a : b + 1] = r
        path_index = np.asarray(program.path_index)
        self.run_of = np.where(path_index >= 0, run_of_path[np.maximum(path_index, 0)], -1)

    @property
    def duration_s(self) -> float:
        """The program's display time (s)."""
        return float(self.times[-1])

    def _held_q(self, row: int) -> np.ndarray | None:
        j = int(self.last_ok[row]) if row >= 0 else -1
        if j >= 0:
            return self.q[j]
        return self.q_start  # before the first reachable pose: show where the program starts

    def pose_at(self, t: float) -> RobotPose:
        """The pose and joints at time ``t`` (s; clipped to the program)."""
        if len(self.kind) == 0:
            return RobotPose(np.zeros(3), np.array([1.0, 0, 0, 0]), 0, "scan", -1, -1, -1, None, True, 0)
        j, k, u, position, wxyz = _interpolate(self, t)
        near = j if u < 0.5 else k
        if self.ok[j] and self.ok[k]:
            q, held = (1 - u) * self.q[j] + u * self.q[k], False
        elif self.ok[near]:
            q, held = self.q[near], False
        else:
            q, held = self._held_q(near), True
        return RobotPose(
            position=position,
            wxyz=wxyz,
            index=j,
            kind=KINDS[int(self.kind[near])],
            layer=int(self.layer[near]),
            line=int(self.line[near]) if self.kind[near] == KIND_SCAN else -1,
            run=int(self.run_of[near]),
            q=None if q is None else np.asarray(q, dtype=float),
            held=held,
            row=j,
        )

    def run_segments(self, run: int) -> np.ndarray:
        """The merged scan pieces of one run (for highlighting the current line)."""
        if run < 0:
            return np.zeros((0, 2, 3))
        return self.lines.segments[self.lines.run == run]
