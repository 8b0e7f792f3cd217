"""Run-in and run-out of the scan lines: how long, and the plan path with them.

A scan line is run from rest to rest. So that the TCP is at constant speed over the whole part, each
line starts a run-in before its first scan pose and ends a run-out after its last, along the line
(the first / last segment's direction, the end pose's orientation). Their length is the distance
the TCP needs to reach the scan speed from rest (:class:`SpeedRamp`, the path acceleration and jerk
below) plus a margin. The simulator's timed run (:mod:`workbench.sim.motion`) uses the same numbers,
so the program and the simulation accelerate on the same stretch.

The run poses are scan poses of their line (kind ``scan``, trigger off) in an extended plan path,
so the robot stages solve, check and repair them like every other pose of the line
(:func:`with_run_ins`); one that stays unreachable or in collision is shortened (:func:`solve_runs`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from workbench.plan.path import KINDS, ScanPath
from workbench.robot.blocks import Block, where

if TYPE_CHECKING:  # the solver imports the options, which import this module
    from workbench.robot.solver import PoseSolver, PoseTable

__all__ = [
    "PATH_ACCEL_MM_S2",
    "PATH_JERK_MM_S3",
    "RUN_IN",
    "RUN_MARGIN_MM",
    "RUN_OUT",
    "RunIns",
    "SpeedRamp",
    "run_in_length_mm",
    "solve_runs",
    "with_run_ins",
]

#: Path acceleration (mm/s^2) and jerk (mm/s^3) of a scan line's linear move: conservative for a large
#: arm carrying a scanner (robot-facts.md: about 0.5 s to full speed); the simulator's defaults too.
PATH_ACCEL_MM_S2 = 2000.0
PATH_JERK_MM_S3 = 20000.0
#: Run-in / run-out beyond the speed ramp (mm): the trigger never fires on the ramp's last sample.
RUN_MARGIN_MM = 5.0
#: ``RobotProgram.run`` values: a run-in pose (before a line's first scan pose), a run-out pose.
RUN_IN, RUN_OUT = -1, 1

_SCAN = KINDS.index("scan")


@dataclass(frozen=True)
class SpeedRamp:
    """Rest to ``speed`` (mm/s) at acceleration ``accel`` and, if given, jerk ``jerk`` (S curve).

    ``duration_s`` and ``distance_mm`` of the ramp; :meth:`position` (mm) of times in [0, duration].
    The ramp is point-symmetric (the speed at t and duration - t add up to ``speed``), so its
    length is speed x duration / 2 and braking is the same ramp reversed.
    """

    speed: float
    accel: float
    jerk: float | None = None

    @property
    def _phases(self) -> tuple[float, float, float]:
        """(jerk phase t_j, constant-acceleration phase t_a, peak acceleration)."""
        v, a, j = self.speed, self.accel, self.jerk
        if j is None:
            return 0.0, v / a, a
        if v * j >= a * a:
            return a / j, v / a - a / j, a
        t_j = math.sqrt(v / j)
        return t_j, 0.0, j * t_j

    @property
    def duration_s(self) -> float:
        """Duration of the ramp (s)."""
        t_j, t_a, _ = self._phases
        return 2.0 * t_j + t_a

    @property
    def distance_mm(self) -> float:
        """Distance the ramp covers (mm): speed x duration / 2."""
        return self.speed * self.duration_s / 2.0

    def position(self, t: np.ndarray) -> np.ndarray:
        """Distance travelled (mm) at times t (s) within the ramp (clipped to [0, duration])."""
        t_j, t_a, a_p = self._phases
        T = self.duration_s
        t = np.clip(np.asarray(t, dtype=float), 0.0, T)
        v = self.speed
        if self.jerk is None:
            return 0.5 * a_p * t**2
        j = self.jerk
        v1 = 0.5 * j * t_j**2
        s1 = j * t_j**3 / 6.0
        tau = t - t_j
        u = T - t
        return np.where(
            t <= t_j, j * t**3 / 6.0,
            np.where(t <= t_j + t_a, s1 + v1 * tau + 0.5 * a_p * tau**2, self.distance_mm - v * u + j * u**3 / 6.0),
        )  # fmt: skip


def run_in_length_mm(speed_mm_s: float, accel_mm_s2: float = PATH_ACCEL_MM_S2,
                     jerk_mm_s3: float | None = PATH_JERK_MM_S3, margin_mm: float = RUN_MARGIN_MM) -> float:  # fmt: skip
    """Run-in (= run-out) length (mm) for a line at ``speed_mm_s``: the speed ramp from rest plus the margin."""
    return SpeedRamp(float(speed_mm_s), float(accel_mm_s2), jerk_mm_s3).distance_mm + float(margin_mm)


@dataclass(frozen=True, eq=False)
class RunIns:
    """The plan path with run poses: ``path`` (P', ...) the extended ScanPath; ``origin`` (P',) the
    row of the original path (-1: a run pose); ``run`` (P',) RUN_IN / RUN_OUT / 0; ``length_mm``
    the planned run length; ``scan_of`` (P',) the row (of the extended path) of the scan pose each
    run pose extends (itself otherwise)."""

    path: ScanPath
    origin: np.ndarray
    run: np.ndarray
    scan_of: np.ndarray
    length_mm: float


def _line_starts(path: ScanPath) -> np.ndarray:
    """(L,) first path rows of the scan lines (a run of scan poses of one layer and line)."""
    scan = np.asarray(path.kind) == _SCAN
    prev = np.concatenate([[False], scan[:-1]])
    same = np.concatenate([[False], (np.diff(path.layer) == 0) & (np.diff(path.line) == 0)])
    return np.flatnonzero(scan & ~(prev & same))


def with_run_ins(path: ScanPath, length_mm: float) -> RunIns:
    """``path`` with a run-in before and a run-out after every scan line of at least two poses:
    ``length_mm`` along its first / last segment, the end pose's orientation, trigger off."""
    n = len(path.kind)
    starts = _line_starts(path)
    scan = np.asarray(path.kind) == _SCAN
    ends = np.empty_like(starts)
    for k, s in enumerate(starts):
        e = s
        while e + 1 < n and scan[e + 1] and path.layer[e + 1] == path.layer[s] and path.line[e + 1] == path.line[s]:
            e += 1
        ends[k] = e
    pos = np.asarray(path.positions, float)
    use = (ends > starts) & (length_mm > 0)
    d_in = pos[starts + 1] - pos[starts]
    d_out = pos[ends] - pos[ends - 1]
    norm_in, norm_out = np.linalg.norm(d_in, axis=1), np.linalg.norm(d_out, axis=1)
    use &= (norm_in > 1e-9) & (norm_out > 1e-9)
    rows: list[int] = []  # original row per new row, -1 for a run pose
    run: list[int] = []
    scan_of: list[int] = []
    extra: dict[int, np.ndarray] = {}
    before = {int(s): k for k, s in enumerate(starts) if use[k]}
    after = {int(e): k for k, e in enumerate(ends) if use[k]}
    for i in range(n):
        if i in before:
            k = before[i]
            extra[len(rows)] = pos[i] - length_mm * d_in[k] / norm_in[k]
            rows.append(-1), run.append(RUN_IN), scan_of.append(i)
        rows.append(i), run.append(0), scan_of.append(i)
        if i in after:
            k = after[i]
            extra[len(rows)] = pos[i] + length_mm * d_out[k] / norm_out[k]
            rows.append(-1), run.append(RUN_OUT), scan_of.append(i)
    origin = np.array(rows, dtype=np.int64)
    src = np.array(scan_of, dtype=np.int64)
    positions = pos[src].copy()
    for j, p in extra.items():
        positions[j] = p
    trigger = np.where(origin >= 0, np.asarray(path.trigger)[src], False)
    new = replace(
        path,
        kind=np.asarray(path.kind)[src].copy(),
        layer=np.asarray(path.layer)[src].copy(),
        line=np.asarray(path.line)[src].copy(),
        positions=positions,
        quat_wxyz=np.asarray(path.quat_wxyz)[src].copy(),
        trigger=trigger,
    )
    run_a = np.array(run, dtype=np.int64)
    scan_of_new = np.arange(len(run_a)) - run_a  # a run-in's scan pose follows it, a run-out's precedes it
    for a in (origin, run_a, scan_of_new):
        a.setflags(write=False)
    return RunIns(new, origin, run_a, scan_of_new, float(length_mm))


def solve_runs(solver: PoseSolver, table: PoseTable, blocks: list[Block], runs: RunIns) -> tuple[np.ndarray, list[str]]:
    """Solve every run pose from its line's solved end (after the repairs, which never see them):
    the scanner pose of the end moved along the line, IK followed out from the end's joints every
    ``linear_step_mm``, each sample collision-checked; a run is cut back to its last sample that is
    reachable, collision-free, in the end's configuration and without a joint step over
    ``max_jump_deg`` (none: the pose is never exported). Returns ((P,) the runs cut to nothing, the
    texts of what was cut)."""
    tb, opt = table, solver.opt
    no_run = np.zeros(tb.P, dtype=bool)
    texts: list[str] = []
    ramp = max(runs.length_mm - opt.run_margin_mm, 0.0)
    todo = []  # (block, line, run pose, scan pose, samples T, IK, usable samples before the checks)
    for b in blocks:
        for t, idx in enumerate(b.lines):
            for r in idx[runs.run[idx] != 0]:
                s = int(runs.scan_of[r])
                tb.flip[r], tb.delta[r] = tb.flip[s], tb.delta[s]
                T, ik, m = None, None, 0
                if tb.ok[s] and not tb.coll[s]:
                    u = tb.T_nom[r, :3, 3] - tb.T_nom[s, :3, 3]
                    u /= max(float(np.linalg.norm(u)), 1e-12)
                    n = max(1, math.ceil(runs.length_mm / opt.linear_step_mm))
                    T = np.repeat(tb.T[s][None], n, axis=0)
                    T[:, :3, 3] += (np.arange(1, n + 1) / n * runs.length_mm)[:, None] * u
                    ik = solver.ik(T, tb.q[s])
                    good = ik.ok.copy()
                    Q = np.concatenate([tb.q[s][None], np.nan_to_num(ik.q)])
                    good &= np.degrees(np.max(np.abs(np.diff(Q, axis=0)), axis=1)) <= opt.max_jump_deg
                    cfx = solver.cfx(Q)
                    if cfx is not None:
                        good &= cfx[1:] == cfx[0]
                    m = int(np.argmin(good)) if not good.all() else n  # the samples before the first bad one
                todo.append((b, t, int(r), s, T, ik, m))
    checked = [ik.q[:m] for *_, ik, m in todo if m]  # each pose's check is its own: one call for all
    hits = np.split(solver.check(np.concatenate(checked)).in_collision, np.cumsum([len(q) for q in checked])[:-1]) \
        if checked else []  # fmt: skip
    hits.reverse()
    for b, t, r, s, T, ik, m in todo:
        kept = 0.0
        if m:
            hit = hits.pop()
            m = int(np.argmax(hit)) if hit.any() else m
        if m:
            kept = float((np.arange(1, len(T) + 1) / len(T) * runs.length_mm)[m - 1])
            tb.T[r], tb.q[r], tb.sigma[r] = T[m - 1], ik.q[m - 1], ik.sigma[m - 1]
        if not kept:  # none: the pose takes its scan pose's solution and state, never exported
            tb.T[r], tb.q[r], tb.sigma[r] = tb.T[s], tb.q[s], tb.sigma[s]
            no_run[r] = True
        tb.ok[r], tb.reason[r] = (True, 0) if kept else (tb.ok[s], tb.reason[s])
        tb.coll[r], tb.pairs[r] = (False, ()) if kept else (tb.coll[s], tb.pairs[s])
        tb.jump[r] = False
        if kept < runs.length_mm - 1e-9 and tb.ok[s] and not tb.coll[s]:
            name = "run-in" if runs.run[r] < 0 else "run-out"
            note = "" if kept >= ramp else (
                f": the TCP reaches the scan speed {ramp - kept:.1f} mm into the line (profiles denser there)"
            )
            texts.append(f"{where(tb.layers, b.layer, b.number(t))}: {name} shortened from {runs.length_mm:.1f} to "
                         f"{kept:.1f} mm (the full one is unreachable, collides or changes configuration)"
                         f"{note}")  # fmt: skip
    return no_run, texts
