"""The pose solver of the robot stages: reach prefilter, IK along runs of poses, seeds from the arm
configurations, collision accounting; and the working table of every plan pose's current solution.

Lengths mm, poses 4x4 (scanner in the part frame), joints rad.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from workbench.frames import make_pose, matrix_from_quat_wxyz
from workbench.plan.pipeline import Plan
from workbench.robot.blocks import SCAN
from workbench.robot.cell import Cell
from workbench.robot.collision import CollisionWorld
from workbench.robot.errors import RobotError
from workbench.robot.kinematics import RobotModel, confdata, flange_targets, opw_inverse
from workbench.robot.options import RobotOptions
from workbench.robot.opw import within_limits_some_turn
from workbench.robot.problems import LIMITS, NOCONV, REACH, problem_text
from workbench.robot.timing import move_time_s

#: Right-multiplied on a scanner pose: 180 deg about the scanner's own Z (its laser axis).
RZ180 = np.diag([-1.0, -1.0, 1.0, 1.0])


class IkSolution:
    """IK of n poses: joints ``q`` (n, 6) rad (NaN where not ok), ``ok`` (n,), reason codes (n,)
    and the smallest Jacobian singular value ``sigma`` (n,).

    ``pending``: (robot, rows (k,), joints (k, 6) rad) whose singular values are worked out on the
    first read of ``sigma`` (into its NaN rows): most candidates are never kept, so their Jacobians
    are never needed. ``joint_poses``: (n, njoints, 4, 4) m the joint frames at ``q`` where ``ok``
    (from the IK, for the collision checks), or None."""

    def __init__(self, q: np.ndarray, ok: np.ndarray, reason: np.ndarray, sigma: np.ndarray,
                 pending: list | None = None, joint_poses: np.ndarray | None = None):  # fmt: skip
        self.q, self.ok, self.reason = q, ok, reason
        self._sigma = sigma
        self._pending = pending or []
        self.joint_poses = joint_poses

    @property
    def sigma(self) -> np.ndarray:
        """(n,) the smallest singular value of the tool Jacobian at each pose's joints."""
        while self._pending:
            robot, rows, Q = self._pending.pop(0)
            todo = np.isnan(self._sigma[rows])
            if todo.any():
                self._sigma[rows[todo]] = robot.sigma_min_many(Q[todo])
        return self._sigma


@dataclass
class Candidate:
    """One way to run plan poses ``idx`` (n,): scanner poses ``T`` (n, 4, 4), their IK, collision
    flags and pairs, joint jumps, whether turned 180 deg (``flip``) and the extra standoff (mm);
    ``seed_time`` (s) is the joint move from where the robot is to its first solved pose."""

    idx: np.ndarray
    T: np.ndarray
    ik: IkSolution
    coll: np.ndarray
    pairs: list
    jump: np.ndarray
    flip: bool
    delta: float
    seed_time: float = 0.0

    @property
    def bad(self) -> np.ndarray:
        """(n,) the pose is unreachable, in collision or jumps."""
        return ~self.ik.ok | self.coll | self.jump

    @property
    def n_bad(self) -> int:
        """Number of problem poses."""
        return int(self.bad.sum())

    def problem_text(self, max_jump_deg: float) -> str:
        """:func:`~workbench.robot.problems.problem_text` of this candidate."""
        return problem_text(self.ik.ok, self.ik.reason, self.coll, self.pairs, self.jump, max_jump_deg)


class PoseSolver:
    """IK, seeds and collision checks of scanner poses for one robot at one part placement.

    ``stats`` counts the work: IK poses and seconds, collision checks and seconds.
    """

    def __init__(self, plan: Plan, cell: Cell, robot: RobotModel, T_base_part: np.ndarray, opt: RobotOptions):
        if robot.nq != 6:
            raise RobotError(f"the robot stages need a 6-axis arm; {cell.name!r} has {robot.nq} joints")
        self.plan, self.cell, self.robot, self.opt = plan, cell, robot, opt
        self.T_base_part = np.asarray(T_base_part, dtype=float)
        self.T_flange_scanner = np.asarray(cell.T_flange_scanner, dtype=float)
        self.world = CollisionWorld(
            robot,
            cell,
            part_vertices_mm=plan.mesh.vertices,
            part_faces=plan.mesh.faces,
            T_base_part=self.T_base_part,
        )
        self.vmax = np.asarray(robot.velocity_limits, dtype=float)
        if not np.all(self.vmax > 0):
            raise RobotError(f"the URDF of {cell.name!r} needs a velocity limit > 0 on every joint")
        home = opt.q_home if opt.q_home is not None else getattr(cell, "q_home", None)
        home = np.zeros(6) if home is None else np.asarray(home, dtype=float)
        self.q_home = np.clip(home, robot.lower, robot.upper)
        self.stats = {"ik_poses": 0, "ik_s": 0.0, "collision_checks": 0, "collision_s": 0.0}
        self.reach_mm = self._reach_bound()
        self._prefilter_cache: dict[tuple, tuple[np.ndarray, np.ndarray | None]] = {}
        self._tool_blocked: dict[bytes, bool] = {}  # flange pose bytes -> tool_blocked's answer

    # ---------------------------------------------------------------- kinematics
    def _reach_bound(self) -> float:
        return reach_bound_mm(self.robot)

    def flange(self, T_scanner: np.ndarray) -> np.ndarray:
        """Flange targets (n, 4, 4) in the base frame of scanner poses (n, 4, 4) in the part frame."""
        return flange_targets(self.T_base_part, T_scanner, self.T_flange_scanner)

    def prefilter(self, F: np.ndarray) -> np.ndarray:
        """Reason codes (n,) of flange targets F (n, 4, 4) that no IK can reach (0 = try)."""
        return self._prefilter(F)[0]

    def _prefilter(self, F: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """(reason codes (n,), the closed form's raw branches (n, 8, 6) or None): beyond the reach
        bound, no real configuration, or none inside the joint limits (arms with OPW parameters).
        The last few answers are kept (the seeds of a run ask for the same poses): the reasons are a
        fresh copy each time, the branches shared (read only)."""
        F = np.ascontiguousarray(F, dtype=float)
        key = (F.shape, F.tobytes())
        hit = self._prefilter_cache.pop(key, None)
        if hit is None:
            hit = self._prefilter_uncached(F)
            if hit[1] is not None:
                hit[1].setflags(write=False)
        self._prefilter_cache[key] = hit  # most recent last
        while len(self._prefilter_cache) > 32:
            del self._prefilter_cache[next(iter(self._prefilter_cache))]
        return hit[0].copy(), hit[1]

    def _prefilter_uncached(self, F: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        n = len(F)
        reason = np.zeros(n, dtype=np.int64)
        origin = self.robot.model.jointPlacements[1].translation * 1000.0
        far = np.linalg.norm(F[:, :3, 3] - origin, axis=1) > self.reach_mm
        reason[far] = REACH
        params = self.robot.closed_form if self.robot.closed_form is not None else self.robot.opw
        raw = None
        if params is not None and n:
            raw = opw_inverse(F, params)  # (n, 8, 6), wrapped; NaN: not a real configuration
            real = np.all(np.isfinite(raw), axis=-1)
            in_limits = within_limits_some_turn(raw, self.robot.lower, self.robot.upper)
            reason[(reason == 0) & ~real.any(axis=1)] = REACH
            reason[(reason == 0) & ~in_limits.any(axis=1)] = LIMITS
        return reason, raw

    def ik(self, T_scanner: np.ndarray, seed: np.ndarray) -> IkSolution:
        """IK of scanner poses (n, 4, 4) from ``seed`` (6,) rad: the closed form followed along the
        poses the prefilter lets through (one call), or DLS warm-started pose to pose per run."""
        return self.ik_seeds(T_scanner, [seed])[0]

    def ik_seeds(self, T_scanner: np.ndarray, seeds: list[np.ndarray]) -> list[IkSolution]:
        """:meth:`ik` of the same scanner poses (n, 4, 4) from each of ``seeds`` ((6,) rad each): by
        the closed form all seeds in one vectorised call (the same answers as one call per seed)."""
        F = self.flange(T_scanner)
        n = len(F)
        reason0, raw = self._prefilter(F)
        out = [IkSolution(np.full((n, 6), np.nan), np.zeros(n, dtype=bool), reason0.copy(), np.full(n, np.inf))
               for _ in seeds]  # fmt: skip
        idx = np.flatnonzero(reason0 == 0)
        if not len(idx) or not len(seeds):
            return out
        closed = self.robot.closed_form is not None
        runs = [idx] if closed else np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
        q0 = [np.asarray(s, dtype=float) for s in seeds]
        t0 = time.perf_counter()
        for run in runs:
            results = self.robot.solve_ik_configurations(
                F[run], np.stack(q0), limit_margin_deg=self.opt.limit_margin_deg,
                singular_sigma=self.opt.singular_sigma, solutions=raw[run] if closed else None, with_sigma=False,
                with_joint_poses=True,
            )  # fmt: skip
            for j, (res, sol) in enumerate(zip(results, out, strict=True)):
                good = res.success & self.robot.within_limits(res.q)
                sol.q[run[good]] = res.q[good]
                sol.ok[run] = good
                sol.reason[run[~good]] = NOCONV
                sol._sigma[run] = res.sigma_min  # NaN: worked out when read (pending)
                sol._pending.append((self.robot, run, res.q))
                if res.joint_poses is not None:
                    if sol.joint_poses is None:
                        sol.joint_poses = np.full((n, *res.joint_poses.shape[1:]), np.nan)
                    sol.joint_poses[run[good]] = res.joint_poses[good]
                if good.any():
                    q0[j] = res.q[good][-1]
        self.stats["ik_s"] += time.perf_counter() - t0
        self.stats["ik_poses"] += len(idx) * len(seeds)
        return out

    def seeds(
        self,
        T_scanner: np.ndarray,
        q_ref: np.ndarray | None,
        include_ref: bool = True,
        order_from: np.ndarray | None = None,
    ) -> list[np.ndarray]:
        """Seeds (6,) rad for the first pose the prefilter lets through: every OPW configuration (wrist
        joints unwrapped nearest ``q_ref``) and ``q_ref`` itself; generic arms: q_ref, home, mid.
        With ``order_from``, sorted by joint move time from there (nearest first)."""
        F = self.flange(T_scanner)
        first = np.flatnonzero(self.prefilter(F) == 0)  # all poses at once: kept for their IK (_prefilter)
        if not len(first):
            return []
        ref = self.q_home if q_ref is None or not np.all(np.isfinite(q_ref)) else q_ref
        seeds: list[np.ndarray] = []
        if self.robot.opw is not None:
            seeds += list(self.robot.seed_configurations(F[first[0]], q_ref=ref))
        if include_ref:
            seeds.append(ref)
        if self.robot.opw is None:
            seeds += [self.q_home, 0.5 * (self.robot.lower + self.robot.upper)]
        out: list[np.ndarray] = []
        for s in seeds:
            s = np.clip(np.asarray(s, dtype=float), self.robot.lower, self.robot.upper)
            if all(np.max(np.abs(s - o)) > 1e-3 for o in out):
                out.append(s)
        if order_from is not None and np.all(np.isfinite(order_from)):
            out.sort(key=lambda s: move_time_s(s - order_from, self.vmax, self.opt.ramp_s))
        return out

    def cfx(self, Q: np.ndarray) -> np.ndarray | None:
        """ABB cfx (n,) of joints Q (n, 6) rad; None for arms without OPW parameters."""
        if self.robot.opw is None:
            return None
        return confdata(np.nan_to_num(Q), self.robot.opw)[3]

    # ---------------------------------------------------------------- collision
    def check(self, Q: np.ndarray, joint_poses: np.ndarray | None = None):
        """CollisionResult of joint poses Q (n, 6) rad, counted in ``stats``; ``joint_poses``: their
        joint frames when known (:attr:`IkSolution.joint_poses`)."""
        t0 = time.perf_counter()
        res = self.world.check_poses(Q, joint_poses=joint_poses)
        self.stats["collision_s"] += time.perf_counter() - t0
        self.stats["collision_checks"] += len(Q)
        return res

    def check_path(self, Q: np.ndarray):
        """MotionCheck of the joint path through Q (m, 6) rad, sampled so that no point of the robot
        or tool moves more than ``motion_step_mm`` between checks (with the cell's clearance)."""
        t0 = time.perf_counter()
        res = self.world.check_path(Q, max_step_mm=self.opt.motion_step_mm)
        self.stats["collision_s"] += time.perf_counter() - t0
        self.stats["collision_checks"] += res.checked
        return res

    # ---------------------------------------------------------------- candidates
    def jumps(self, idx: np.ndarray, Q: np.ndarray, ok: np.ndarray) -> np.ndarray:
        """(n,) a scan pose of plan poses ``idx`` jumps (> max_jump_deg or a cfx change) from the
        previous pose of its line."""
        kind, line = self.plan.path.kind[idx], self.plan.path.line[idx]
        jump = np.zeros(len(idx), dtype=bool)
        if len(idx) < 2:
            return jump
        same = (kind[1:] == SCAN) & (kind[:-1] == SCAN) & (line[1:] == line[:-1]) & ok[1:] & ok[:-1]
        step = np.degrees(np.max(np.abs(np.diff(np.nan_to_num(Q), axis=0)), axis=1))
        bad = step > self.opt.max_jump_deg
        cfx = self.cfx(Q)
        if cfx is not None:
            bad |= cfx[1:] != cfx[:-1]
        jump[1:] = same & bad
        return jump

    def evaluate(self, idx: np.ndarray, T: np.ndarray, seed: np.ndarray, flip: bool, delta: float,
                 q_from: np.ndarray | None, worth=None, hot: np.ndarray | None = None,
                 doomed: np.ndarray | None = None, ik: IkSolution | None = None) -> Candidate | None:  # fmt: skip
        """Plan poses ``idx`` at scanner poses ``T`` solved from ``seed``, checked and scored; the
        seed time is measured from ``q_from`` (rad) when given.

        ``worth(candidate) -> bool``, when given, sees the candidate before its collision checks
        and after each chunk of them that finds a collision (its problems so far: a lower bound,
        collisions only add some); when it says no, the other checks are skipped and None is
        returned (the candidate cannot win). ``hot`` (n,) bool: poses to check first (those that
        collided in other candidates; updated with this one's), so a losing candidate shows it early.
        ``doomed`` (n,) bool: poses that collide in every arm configuration (:meth:`tool_blocked`),
        counted as colliding from the start and checked last (for their pairs). ``ik``: the
        :meth:`ik` of ``T`` from ``seed`` when the caller has it (:meth:`ik_seeds`).
        """
        ik = self.ik(T, seed) if ik is None else ik
        coll = np.zeros(len(idx), dtype=bool)
        pairs: list = [() for _ in idx]
        cand = Candidate(idx, T, ik, coll, pairs, self.jumps(idx, ik.q, ik.ok), flip, delta)
        good = np.flatnonzero(ik.ok)
        if len(good) and q_from is not None and np.all(np.isfinite(q_from)):
            cand.seed_time = move_time_s(ik.q[good[0]] - q_from, self.vmax, self.opt.ramp_s)
        sure = np.zeros(len(idx), dtype=bool) if doomed is None else doomed & ik.ok
        coll[sure] = True
        if worth is not None and not worth(cand):
            return None
        last = good[sure[good]]
        good = good[~sure[good]]
        if hot is not None:
            good = np.concatenate([good[hot[good]], good[~hot[good]]])
        start, size = 0, 32
        while start < len(good):  # in growing chunks: a candidate that can no longer win stops early
            part = good[start : start + size]
            res = self.check(ik.q[part], None if ik.joint_poses is None else ik.joint_poses[part])
            coll[part] = res.in_collision
            if hot is not None:
                hot[part] |= res.in_collision
            for k, g in enumerate(part):
                pairs[g] = res.pairs[k]
            start, size = start + size, size * 2
            if start < len(good) and res.in_collision.any() and worth is not None and not worth(cand):
                return None
        if len(last):  # the doomed poses collide anyway: checked for their pairs only if it can still win
            if worth is not None and not worth(cand):
                return None
            res = self.check(ik.q[last], None if ik.joint_poses is None else ik.joint_poses[last])
            coll[last] = res.in_collision
            for k, g in enumerate(last):
                pairs[g] = res.pairs[k]
        return cand

    def tool_blocked(self, T_scanner: np.ndarray) -> np.ndarray:
        """(n,) scanner poses (n, 4, 4) part frame whose tool meets the part, the table or a fixture
        in every arm configuration (:meth:`CollisionWorld.tool_in_obstacles`)."""
        t0 = time.perf_counter()
        F = self.flange(T_scanner)
        keys = [f.tobytes() for f in F]  # each pose answered once (the layer's and its lines' repairs ask again)
        todo = [i for i, k in enumerate(keys) if k not in self._tool_blocked]
        if todo:
            for i, b in zip(todo, self.world.tool_in_obstacles(F[todo]).tolist(), strict=True):
                self._tool_blocked[keys[i]] = b
        out = np.array([self._tool_blocked[k] for k in keys], dtype=bool)
        self.stats["collision_s"] += time.perf_counter() - t0
        return out


class PoseTable:
    """The current solution of every plan pose (P poses): scanner pose ``T`` (P, 4, 4) mm (planned:
    ``T_nom``), joints ``q`` (P, 6) rad, IK ``ok`` / ``reason`` / ``sigma``, collision ``coll`` and
    ``pairs``, ``jump``, ``flip`` (turned 180 deg) and ``delta`` (extra standoff, mm)."""

    def __init__(self, plan: Plan):
        path = plan.path
        self.plan = plan
        self.layers = plan.layers.layers
        self.P = len(path.kind)
        R = matrix_from_quat_wxyz(path.quat_wxyz)
        self.T_nom = make_pose(R, path.positions)
        self.T = self.T_nom.copy()
        self.q = np.full((self.P, 6), np.nan)
        self.ok = np.zeros(self.P, dtype=bool)
        self.reason = np.zeros(self.P, dtype=np.int64)
        self.sigma = np.full(self.P, np.inf)
        self.coll = np.zeros(self.P, dtype=bool)
        self.pairs: list[tuple] = [() for _ in range(self.P)]
        self.jump = np.zeros(self.P, dtype=bool)
        self.flip = np.zeros(self.P, dtype=bool)
        self.delta = np.zeros(self.P)

    def variant(self, idx: np.ndarray, flip: bool, delta: float) -> np.ndarray:
        """Planned scanner poses of ``idx`` moved ``delta`` mm along the layer axis, turned if ``flip``."""
        T = self.T_nom[idx].copy()
        if delta:
            axis = self.layers[int(self.plan.path.layer[idx[0]])].axis
            T[:, :3, 3] += delta * axis
        if flip:
            T = T @ RZ180
        return T

    def commit(self, c: Candidate) -> None:
        """Make candidate ``c`` the solution of its poses."""
        i = c.idx
        self.T[i] = c.T
        self.q[i] = c.ik.q
        self.ok[i] = c.ik.ok
        self.reason[i] = c.ik.reason
        self.sigma[i] = c.ik.sigma
        self.coll[i] = c.coll
        for k, j in enumerate(i):
            self.pairs[j] = c.pairs[k]
        self.jump[i] = c.jump
        self.flip[i] = c.flip
        self.delta[i] = c.delta

    def candidate(self, idx: np.ndarray, flip: bool) -> Candidate:
        """The current solution of plan poses ``idx`` as a candidate (copies)."""
        return Candidate(
            idx, self.T[idx].copy(), IkSolution(self.q[idx].copy(), self.ok[idx].copy(), self.reason[idx].copy(),
                                                self.sigma[idx].copy()),
            self.coll[idx].copy(), [self.pairs[j] for j in idx], self.jump[idx].copy(), flip, 0.0,
        )  # fmt: skip

    def has_problem(self, idx: np.ndarray) -> bool:
        """Some pose of ``idx`` is unreachable, in collision or jumps."""
        return bool((~self.ok[idx] | self.coll[idx] | self.jump[idx]).any())

    def problem_text(self, idx: np.ndarray, max_jump_deg: float, jump_sep: str = "or") -> str:
        """:func:`~workbench.robot.problems.problem_text` of plan poses ``idx``."""
        return problem_text(self.ok[idx], self.reason[idx], self.coll[idx], [self.pairs[j] for j in idx],
                            self.jump[idx], max_jump_deg, jump_sep)  # fmt: skip

    def last_q_before(self, i: int, fallback: np.ndarray | None) -> np.ndarray | None:
        """Joints (6,) rad of the last solved pose before plan pose ``i``, else ``fallback``."""
        ok = np.flatnonzero(self.ok[:i])
        return self.q[ok[-1]].copy() if len(ok) else fallback


def reach_bound_mm(robot) -> float:
    """Upper bound (mm) of the tool frame's distance from joint 1's origin (a RobotModel)."""
    m = robot.model
    total = sum(float(np.linalg.norm(m.jointPlacements[i].translation)) for i in range(2, m.njoints))
    total += float(np.linalg.norm(m.frames[robot.tool_id].placement.translation))
    return total * 1000.0 + 1.0
