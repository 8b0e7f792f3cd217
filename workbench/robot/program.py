"""The robot stages of a plan: IK along the path, collision checks and path repairs, cycle time.

:func:`run_robot_stages` turns a :class:`~workbench.plan.pipeline.Plan` into a :class:`RobotProgram`
for one robot cell; :func:`robot_csv` and :func:`robot_report` are its outputs (program.csv and the
robot part of plan.json); :mod:`workbench.export.rapid` writes the ABB RAPID modules from it.

Steps (all lengths mm, poses 4x4, joints rad inside, degrees in the outputs)

1. Scanner poses ``T_part_scanner`` of every path pose; flange targets by equation (3)
   (:func:`~workbench.robot.kinematics.flange_targets`, the only place the hand-eye is undone).
2. Per layer path (approach, its lines, retract) in run order: the first pose is seeded from every
   arm configuration the closed-form (OPW) solver finds inside the joint limits plus the previous
   layer's last joints; each seed is followed through the whole layer by damped-least-squares IK,
   warm-started pose to pose. A candidate is scored by its problem poses (unreachable, in
   collision, a joint jump > ``max_jump_deg`` or a configuration change between neighbouring poses
   of a line), then by the joint-space move time from where the robot is. The planned scanner
   orientation is tried first; only if it leaves problems is the whole layer also tried with the
   scanner turned 180 deg about its laser axis ("reversed": the same viewpoints in the same order,
   the line runs the other way in the scanner's own frame; the laser line covers the same strip).
3. Repairs per line (the line with the layer's approach when it is the first, the retract when it
   is the last) that still has problems, smallest change first: (a) the same poses from the other
   arm configurations, (b) the line reversed (180 deg about the laser axis), (c) a larger standoff
   that keeps the layer inside the depth of field: with the scanner ``H + d`` from the layer's
   projection plane (height ``mid``) it measures heights ``[mid + d - h/2, mid + d + h/2]``, which
   must contain the layer's occupied heights ``[lo, hi]``, so ``d <= lo - mid + h/2`` (tried at
   1/3, 2/3 and all of that), (d) the larger standoff reversed. The first candidate without
   problems is kept; otherwise the one with the fewest; whatever remains is reported.
4. Transit poses (rise / descend at the safe height) follow their neighbour's update and are solved
   from its joints. Every move between consecutive exported poses is checked: linear moves
   (approach -> line start, line -> next line of the layer, line end -> retract, as RAPID runs them
   with MoveL) along the Cartesian line with IK every 5 mm, joint moves (MoveJ) interpolated in
   joint space every 2 deg. A colliding move gets a detour through a safe height (two inserted
   transit poses above its ends, in the part frame: the part's top + clearance, then 100, 250,
   500 mm higher); a move still colliding is flagged on the pose it leads to and reported.
5. Cycle time: scan segments at ``step x rate``; every other move with a trapezoidal joint-space
   profile per joint (URDF velocity limit ``v``, acceleration ``v / ramp_s``, ``ramp_s = 0.5 s`` as
   robot-facts.md suggests), the slowest joint setting the move time, and never faster than its
   straight-line TCP distance at ``transit_speed_mm_s`` (the RAPID transit speed). Each move starts
   and ends at rest (conservative: the controller blends zone points); moves from/to a home pose,
   settling at fine points and the scanner's own start-up are not included.

Exported poses (``RobotProgram.exported``): reachable, collision-free poses of lines whose every
pose is reachable, collision-free and continuous; a line with a problem is left out as a whole
(and reported), never exported silently. The CSV still lists every pose with its flags.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from workbench.frames import make_pose, matrix_from_quat_wxyz, rotation_angle_deg
from workbench.plan.path import KINDS
from workbench.plan.pipeline import Plan
from workbench.robot.cell import Cell, cell_for_urdf, placement_from_string
from workbench.robot.collision import CollisionWorld
from workbench.robot.errors import RobotCancelled, RobotError
from workbench.robot.kinematics import OpwParameters, RobotModel, confdata, flange_targets, opw_inverse

__all__ = [
    "RobotOptions",
    "RobotProgram",
    "bench_robot",
    "cell_for_urdf",
    "move_time_s",
    "placement_from_string",
    "run_robot_stages",
]

APPROACH, SCAN, RETRACT, TRANSIT = (KINDS.index(k) for k in ("approach", "scan", "retract", "transit"))

#: How the robot gets to a pose: along the scan line, a linear move (MoveL), a joint move (MoveJ).
MOVE_SCAN, MOVE_LINEAR, MOVE_JOINT = "S", "L", "J"

_OK, _REACH, _LIMITS, _NOCONV = 0, 1, 2, 3
_REASON = {_REACH: "out of reach", _LIMITS: "outside the joint limits", _NOCONV: "IK did not converge"}
_RZ180 = np.diag([-1.0, -1.0, 1.0, 1.0])  # right-multiplied: 180 deg about the scanner's own Z


@dataclass(frozen=True)
class RobotOptions:
    """Tunables of the robot stages (defaults: the issue's numbers)."""

    max_jump_deg: float = 10.0  # largest joint step between neighbouring poses of a line
    limit_margin_deg: float = 2.0  # near_limit: some joint within this of a limit
    wrist_singular_deg: float = 5.0  # near_singular (OPW arms): |axis 5| below this
    singular_sigma: float = 0.02  # near_singular (any arm): smallest Jacobian singular value
    ramp_s: float = 0.5  # trapezoid: acceleration = velocity limit / ramp_s
    transit_speed_mm_s: float = 1000.0  # TCP speed cap of transit moves (RAPID vTransit)
    motion_step_deg: float = 2.0  # joint moves are checked every this much (largest joint)
    linear_step_mm: float = 5.0  # linear moves are checked every this much along the line
    standoff_fractions: tuple[float, ...] = (1.0 / 3.0, 2.0 / 3.0, 1.0)
    detour_lifts_mm: tuple[float, ...] = (0.0, 100.0, 250.0, 500.0)  # above the safe height
    q_home: tuple[float, ...] | None = None  # rad; default all zeros (clipped into the limits)


@dataclass(frozen=True, eq=False)
class RobotProgram:
    """The plan on one robot: per-pose joints and flags, the repairs made, the cycle time.

    Per-pose arrays have one row per program pose: the plan's poses in path order with any
    inserted detour poses (``path_index`` -1) before the pose they lead to.

    Attributes:
        path_index: (n,) row of ``plan.path`` (-1: a detour pose inserted by the robot stage).
        kind, layer, line: (n,) as in ScanPath (kind indexes KINDS; layer indexes plan.layers).
        T_part_scanner: (n, 4, 4) scanner pose in the part frame, mm, after any update.
        q: (n, 6) joints, rad; NaN where unreachable.
        reachable, in_collision: (n,) the pose has an IK solution / that solution collides.
        collision_pairs: per pose, the colliding object pair(s) (pose or the move into it).
        motion_collision: (n,) the move into this pose collides and no detour was found.
        near_singular: (n,) wrist singularity (|axis 5| < wrist_singular_deg) or a small Jacobian
            singular value; near_limit: (n,) some joint within limit_margin_deg of its limit.
        jump: (n,) the joints jump (or change configuration) from the previous pose of the line.
        confdata: (n, 4) int ABB cf1, cf4, cf6, cfx (0 where unreachable or no OPW parameters).
        speed_mm_s: (n,) programmed TCP speed of the move into the pose (scan or transit speed).
        trigger: (n,) 1 on the scan poses of a line, 0 elsewhere.
        move: (n,) how the robot gets there: "S" along the scan line, "L" linear, "J" joint move.
        flipped: (n,) the scanner is turned 180 deg about its laser axis against the plan.
        standoff_delta_mm: (n,) extra standoff against the plan.
        exported: (n,) the pose goes into RAPID (reachable, free, on a line without problems).
        updates: human-readable path updates ("region 1 layer 0 line 3: reversed to avoid ...").
        unreachable: per problem line (or pose), the reason, human-readable.
        unreachable_lines: the same as records (region, layer, line, poses, problems, reason).
        warnings: other findings (e.g. a scan line needing joint speeds above the limits).
        counts: summary counts; timing: scan_s, transit_s, cycle_s and the assumptions.
        T_base_part, T_flange_scanner, T_flange_housing: the frames used (4x4, mm).
        has_confdata: ABB confdata is meaningful (the arm has OPW parameters); opw: those.
        stats: work done and time spent (IK poses and seconds, collision checks and seconds).
    """

    path_index: np.ndarray
    kind: np.ndarray
    layer: np.ndarray
    line: np.ndarray
    T_part_scanner: np.ndarray
    q: np.ndarray
    reachable: np.ndarray
    in_collision: np.ndarray
    collision_pairs: tuple[tuple[tuple[str, str], ...], ...]
    motion_collision: np.ndarray
    near_singular: np.ndarray
    near_limit: np.ndarray
    jump: np.ndarray
    confdata: np.ndarray
    speed_mm_s: np.ndarray
    trigger: np.ndarray
    move: np.ndarray
    flipped: np.ndarray
    standoff_delta_mm: np.ndarray
    exported: np.ndarray
    updates: tuple[str, ...]
    unreachable: tuple[str, ...]
    unreachable_lines: tuple[dict, ...]
    warnings: tuple[str, ...]
    counts: dict
    timing: dict
    T_base_part: np.ndarray
    T_flange_scanner: np.ndarray
    T_flange_housing: np.ndarray
    robot_name: str
    urdf_path: str
    tool_frame: str
    joint_names: tuple[str, ...]
    cell_file: str | None
    has_confdata: bool
    scan_speed_mm_s: float
    transit_speed_mm_s: float
    part_name: str = ""
    opw: OpwParameters | None = None
    stats: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in (
            "path_index", "kind", "layer", "line", "T_part_scanner", "q", "reachable", "in_collision",
            "motion_collision", "near_singular", "near_limit", "jump", "confdata", "speed_mm_s",
            "trigger", "move", "flipped", "standoff_delta_mm", "exported", "T_base_part",
            "T_flange_scanner", "T_flange_housing",
        ):  # fmt: skip
            getattr(self, name).setflags(write=False)

    def __len__(self) -> int:
        return len(self.kind)

    @property
    def reachable_fraction(self) -> float:
        return float(self.reachable.mean()) if len(self.reachable) else 1.0


# ------------------------------------------------------------------------------------ helpers


def move_time_s(dq: np.ndarray, velocity: np.ndarray, ramp_s: float = 0.5) -> float:
    """Time (s) of a joint move dq (rad) from rest to rest with a trapezoidal profile per joint.

    Each joint accelerates at ``velocity / ramp_s`` up to its velocity limit (rad/s) and
    decelerates the same way (a triangle when the move is too short to reach the limit); the
    slowest joint sets the time (the others are slowed to finish with it).
    """
    d = np.abs(np.asarray(dq, dtype=float))
    v = np.asarray(velocity, dtype=float)
    if d.size == 0 or not np.any(d > 0):
        return 0.0
    if ramp_s <= 0:
        return float(np.max(d / v))
    a = v / ramp_s
    t = np.where(d >= v * ramp_s, d / v + ramp_s, 2.0 * np.sqrt(d / a))
    return float(np.max(t))


@dataclass
class _Ik:
    q: np.ndarray  # (n, 6) NaN where not ok
    ok: np.ndarray
    reason: np.ndarray
    sigma: np.ndarray


@dataclass
class _Cand:
    idx: np.ndarray  # plan pose indices
    T: np.ndarray  # (n, 4, 4) scanner poses
    ik: _Ik
    coll: np.ndarray
    pairs: list
    jump: np.ndarray
    flip: bool
    delta: float
    seed_time: float = 0.0

    @property
    def bad(self) -> np.ndarray:
        return ~self.ik.ok | self.coll | self.jump

    @property
    def n_bad(self) -> int:
        return int(self.bad.sum())


@dataclass
class _Block:
    layer: int
    transit: list[int]
    approach: int | None
    lines: list[np.ndarray]
    retract: int | None

    def unit(self, t: int) -> np.ndarray:
        """Plan indices of line t with the approach (first line) and the retract (last line)."""
        parts = []
        if t == 0 and self.approach is not None:
            parts.append([self.approach])
        parts.append(self.lines[t])
        if t == len(self.lines) - 1 and self.retract is not None:
            parts.append([self.retract])
        return np.concatenate([np.asarray(p, dtype=np.int64) for p in parts])

    def body(self) -> np.ndarray:
        """Approach, every line and the retract, in path order."""
        return np.concatenate([self.unit(t) for t in range(len(self.lines))]) if self.lines else np.zeros(0, int)


def _blocks(path) -> list[_Block]:
    kind, layer, line = path.kind, path.layer, path.line
    blocks = []
    n = len(kind)
    start = 0
    while start < n:
        end = start
        while end < n and layer[end] == layer[start]:
            end += 1
        idx = np.arange(start, end)
        k = kind[idx]
        scan = idx[k == SCAN]
        _, first = np.unique(line[scan], return_index=True)
        lines = [scan[line[scan] == line[scan[f]]] for f in sorted(first)]
        app = idx[k == APPROACH]
        ret = idx[k == RETRACT]
        blocks.append(
            _Block(
                layer=int(layer[start]),
                transit=[int(i) for i in idx[k == TRANSIT]],
                approach=int(app[0]) if len(app) else None,
                lines=lines,
                retract=int(ret[-1]) if len(ret) else None,
            )
        )
        start = end
    return blocks


def _pair_text(pairs) -> str:
    flat = sorted({"-".join(p) for pp in pairs for p in (pp if pp and isinstance(pp[0], tuple) else [pp]) if p})
    return ", ".join(flat[:3]) + (" ..." if len(flat) > 3 else "")


# ------------------------------------------------------------------------------------ the stage


class _Stage:
    def __init__(self, plan: Plan, cell: Cell, robot: RobotModel, T_base_part: np.ndarray, opt: RobotOptions):
        if robot.nq != 6:
            raise RobotError(f"the robot stages need a 6-axis arm; {cell.name!r} has {robot.nq} joints")
        self.plan, self.cell, self.robot, self.opt = plan, cell, robot, opt
        self.cancelled: Callable[[], bool] = lambda: False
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
        home = np.zeros(6) if opt.q_home is None else np.asarray(opt.q_home, dtype=float)
        self.q_home = np.clip(home, robot.lower, robot.upper)
        self.stats = {"ik_poses": 0, "ik_s": 0.0, "collision_checks": 0, "collision_s": 0.0}
        self.reach_mm = self._reach_bound()
        path = plan.path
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
        self.updates: list[str] = []
        self.tried: dict[int, str] = {}
        self.warnings: list[str] = []
        self.safe_z = float(plan.part.vertices[:, 2].max()) + plan.params.clearance_mm
        self.layers = plan.layers.layers

    # ---------------------------------------------------------------- naming
    def where(self, layer: int, line: int | None = None) -> str:
        L = self.layers[layer]
        s = f"region {L.region} layer {L.index}"
        return s if line is None else f"{s} line {line}"

    # ---------------------------------------------------------------- kinematics
    def _reach_bound(self) -> float:
        """Upper bound (mm) of the tool frame's distance from joint 1's origin."""
        m = self.robot.model
        total = sum(float(np.linalg.norm(m.jointPlacements[i].translation)) for i in range(2, m.njoints))
        total += float(np.linalg.norm(m.frames[self.robot.tool_id].placement.translation))
        return total * 1000.0 + 1.0

    def _prefilter(self, F: np.ndarray) -> np.ndarray:
        """Reason codes (n,) of flange targets F (n, 4, 4) that no IK can reach (0 = try)."""
        n = len(F)
        reason = np.zeros(n, dtype=np.int64)
        origin = self.robot.model.jointPlacements[1].translation * 1000.0
        far = np.linalg.norm(F[:, :3, 3] - origin, axis=1) > self.reach_mm
        reason[far] = _REACH
        if self.robot.opw is not None and n:
            sol = opw_inverse(F, self.robot.opw)  # (n, 8, 6)
            real = np.all(np.isfinite(sol), axis=-1)
            lo, hi = self.robot.lower, self.robot.upper
            inside = np.zeros(sol.shape[:-1] + (6,), dtype=bool)
            for s in (-2.0 * np.pi, 0.0, 2.0 * np.pi):
                v = sol + s
                inside |= (v >= lo - 1e-9) & (v <= hi + 1e-9)
            in_limits = real & np.all(inside, axis=-1)
            reason[(reason == 0) & ~real.any(axis=1)] = _REACH
            reason[(reason == 0) & ~in_limits.any(axis=1)] = _LIMITS
        return reason

    def _ik(self, T_scanner: np.ndarray, seed: np.ndarray) -> _Ik:
        F = flange_targets(self.T_base_part, T_scanner, self.T_flange_scanner)
        n = len(F)
        reason = self._prefilter(F)
        Q = np.full((n, 6), np.nan)
        ok = np.zeros(n, dtype=bool)
        sigma = np.full(n, np.inf)
        idx = np.flatnonzero(reason == 0)
        if len(idx):
            breaks = np.flatnonzero(np.diff(idx) > 1) + 1
            q0 = np.asarray(seed, dtype=float)
            t0 = time.perf_counter()
            for run in np.split(idx, breaks):
                res = self.robot.solve_ik(
                    F[run], q0, limit_margin_deg=self.opt.limit_margin_deg, singular_sigma=self.opt.singular_sigma
                )
                good = res.success & self.robot.within_limits(res.q)
                Q[run[good]] = res.q[good]
                ok[run] = good
                reason[run[~good]] = _NOCONV
                sigma[run] = res.sigma_min
                if good.any():
                    q0 = res.q[good][-1]
            self.stats["ik_s"] += time.perf_counter() - t0
            self.stats["ik_poses"] += len(idx)
        return _Ik(Q, ok, reason, sigma)

    def _seeds(
        self,
        T_scanner: np.ndarray,
        q_ref: np.ndarray | None,
        include_ref: bool = True,
        order_from: np.ndarray | None = None,
    ) -> list[np.ndarray]:
        """Seeds for the first pose the prefilter lets through: every OPW configuration (wrist
        joints unwrapped nearest ``q_ref``) and ``q_ref`` itself; generic arms: q_ref, home, mid.
        With ``order_from``, sorted by joint move time from there (nearest first)."""
        F = flange_targets(self.T_base_part, T_scanner, self.T_flange_scanner)
        reason = self._prefilter(F)
        first = np.flatnonzero(reason == 0)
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

    def _cfx(self, Q: np.ndarray) -> np.ndarray | None:
        if self.robot.opw is None:
            return None
        return confdata(np.nan_to_num(Q), self.robot.opw)[3]

    # ---------------------------------------------------------------- collision
    def _check(self, Q: np.ndarray):
        t0 = time.perf_counter()
        res = self.world.check_poses(Q)
        self.stats["collision_s"] += time.perf_counter() - t0
        self.stats["collision_checks"] += len(Q)
        return res

    def _check_path(self, Q: np.ndarray):
        t0 = time.perf_counter()
        res = self.world.check_path(Q, self.opt.motion_step_deg)
        self.stats["collision_s"] += time.perf_counter() - t0
        self.stats["collision_checks"] += len(res.q)
        return res

    # ---------------------------------------------------------------- candidates
    def _variant(self, idx: np.ndarray, flip: bool, delta: float) -> np.ndarray:
        T = self.T_nom[idx].copy()
        if delta:
            axis = self.layers[int(self.plan.path.layer[idx[0]])].axis
            T[:, :3, 3] += delta * axis
        if flip:
            T = T @ _RZ180
        return T

    def _jumps(self, idx: np.ndarray, Q: np.ndarray, ok: np.ndarray) -> np.ndarray:
        kind, line = self.plan.path.kind[idx], self.plan.path.line[idx]
        jump = np.zeros(len(idx), dtype=bool)
        if len(idx) < 2:
            return jump
        same = (kind[1:] == SCAN) & (kind[:-1] == SCAN) & (line[1:] == line[:-1]) & ok[1:] & ok[:-1]
        step = np.degrees(np.max(np.abs(np.diff(np.nan_to_num(Q), axis=0)), axis=1))
        bad = step > self.opt.max_jump_deg
        cfx = self._cfx(Q)
        if cfx is not None:
            bad |= cfx[1:] != cfx[:-1]
        jump[1:] = same & bad
        return jump

    def _evaluate(self, idx: np.ndarray, T: np.ndarray, seed: np.ndarray, flip: bool, delta: float,
                  q_from: np.ndarray | None) -> _Cand:  # fmt: skip
        ik = self._ik(T, seed)
        coll = np.zeros(len(idx), dtype=bool)
        pairs: list = [() for _ in idx]
        good = np.flatnonzero(ik.ok)
        if len(good):
            res = self._check(ik.q[good])
            coll[good] = res.in_collision
            for k, g in enumerate(good):
                pairs[g] = res.pairs[k]
        cand = _Cand(idx, T, ik, coll, pairs, self._jumps(idx, ik.q, ik.ok), flip, delta)
        if len(good) and q_from is not None and np.all(np.isfinite(q_from)):
            cand.seed_time = move_time_s(ik.q[good[0]] - q_from, self.vmax, self.opt.ramp_s)
        return cand

    def _commit(self, c: _Cand) -> None:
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

    def _problem_text(self, c: _Cand) -> str:
        parts = []
        n_un = int((~c.ik.ok).sum())
        if n_un:
            reasons = sorted({_REASON.get(int(r), "unreachable") for r in c.ik.reason[~c.ik.ok]})
            parts.append(f"{n_un} unreachable ({', '.join(reasons)})")
        n_c = int(c.coll.sum())
        if n_c:
            parts.append(f"{n_c} in collision ({_pair_text([c.pairs[k] for k in np.flatnonzero(c.coll)])})")
        n_j = int(c.jump.sum())
        if n_j:
            parts.append(f"{n_j} joint jumps > {self.opt.max_jump_deg:g} deg or configuration changes")
        return "; ".join(parts) if parts else "none"

    def _last_q_before(self, i: int, fallback: np.ndarray | None) -> np.ndarray | None:
        ok = np.flatnonzero(self.ok[:i])
        return self.q[ok[-1]].copy() if len(ok) else fallback

    def _standoff_options(self, layer: int) -> tuple[list[float], float]:
        L = self.layers[layer]
        lo, _ = L.occupied_mm
        h = self.plan.params.depth_of_field_mm
        d_max = lo - (L.mid_height_mm - h / 2.0)
        if d_max < 1.0:
            return [], max(d_max, 0.0)
        return [math.floor(d_max * f * 10.0) / 10.0 for f in self.opt.standoff_fractions], d_max

    # ---------------------------------------------------------------- layers
    def _check_cancelled(self) -> None:
        if self.cancelled():
            raise RobotCancelled("robot stages cancelled")

    def solve_blocks(self, blocks: list[_Block]) -> None:
        q_prev = self.q_home.copy()
        for b in blocks:
            self._check_cancelled()
            body = b.body()
            if not len(body):
                continue
            cands: list[_Cand] = []
            for flip in (False, True):
                T = self._variant(body, flip, 0.0)
                for s in self._seeds(T, q_prev, include_ref=self.robot.opw is None, order_from=q_prev):
                    cands.append(self._evaluate(body, T, s, flip, 0.0, q_prev))
                    if cands[-1].n_bad == 0:
                        break  # seeds come nearest first: the first clean one is the best
                if cands and min(c.n_bad for c in cands) == 0:
                    break
            if not cands:  # nothing of the layer passes the reach prefilter
                T = self._variant(body, False, 0.0)
                F = flange_targets(self.T_base_part, T, self.T_flange_scanner)
                self._commit(
                    _Cand(body, T, _Ik(np.full((len(body), 6), np.nan), np.zeros(len(body), bool),
                                       self._prefilter(F), np.full(len(body), np.inf)),
                          np.zeros(len(body), bool), [() for _ in body], np.zeros(len(body), bool), False, 0.0)
                )  # fmt: skip
                continue

            sizes = np.cumsum([len(b.unit(t)) for t in range(len(b.lines))])[:-1]

            def unit_bad(c: _Cand, sizes=sizes) -> int:
                return sum(bool(part.any()) for part in np.split(c.bad, sizes))

            best = min(cands, key=lambda c: (unit_bad(c), c.n_bad, c.flip, c.seed_time))
            if best.flip:
                planned = [c for c in cands if not c.flip]
                before = (
                    self._problem_text(min(planned, key=lambda c: c.n_bad)) if planned else "every pose out of reach"
                )
                self.updates.append(
                    f"{self.where(b.layer)}: whole layer reversed (scanner turned 180 deg about its laser axis); "
                    f"planned orientation: {before}; reversed: {self._problem_text(best)}"
                )
            self._commit(best)
            for t in range(len(b.lines)):
                self._repair_unit(b, t, q_prev, best.flip)
            last = np.flatnonzero(self.ok[body])
            if len(last):
                q_prev = self.q[body[last[-1]]].copy()

    def _quick_ok(self, T: np.ndarray, seed: np.ndarray, stride: int = 16) -> bool:
        """Cheap rejection: every ``stride``-th pose (and the last) reachable and free."""
        sub = np.unique(np.r_[np.arange(0, len(T), stride), len(T) - 1])
        ik = self._ik(T[sub], seed)
        if not ik.ok.all():
            return False
        return not self._check(ik.q).in_collision.any()

    def _repair_unit(self, b: _Block, t: int, q_block: np.ndarray, flip0: bool) -> None:
        """Repair line t of block b (with its approach / retract) when it has problems: the first
        candidate without any, in order of the smallest change, replaces it; else it stays."""
        self._check_cancelled()
        idx = b.unit(t)
        if not (~self.ok[idx] | self.coll[idx] | self.jump[idx]).any():
            return
        current = _Cand(
            idx, self.T[idx].copy(), _Ik(self.q[idx].copy(), self.ok[idx].copy(), self.reason[idx].copy(),
                                         self.sigma[idx].copy()),
            self.coll[idx].copy(), [self.pairs[j] for j in idx], self.jump[idx].copy(), flip0, 0.0,
        )  # fmt: skip
        q_ref = self._last_q_before(int(idx[0]), q_block)
        ds, d_max = self._standoff_options(b.layer)
        variants = [(flip0, 0.0), (not flip0, 0.0)]
        variants += [(flip0, d) for d in ds] + [(not flip0, d) for d in ds]
        for flip, d in variants:
            T = self._variant(idx, flip, d)
            for s in self._seeds(T, q_ref, include_ref=(flip, d) != (flip0, 0.0), order_from=q_ref):
                if not self._quick_ok(T, s):
                    continue
                c = self._evaluate(idx, T, s, flip, d, q_ref)
                if c.n_bad:
                    continue
                self._commit(c)
                changes = []
                if flip != flip0:
                    changes.append("reversed (scanner turned 180 deg about its laser axis)")
                if d:
                    changes.append(
                        f"standoff +{d:.1f} mm (allowed up to +{d_max:.1f} mm: the depth window still "
                        f"holds the layer's occupied heights)"
                    )
                if not changes:
                    changes.append("joints re-seeded from another arm configuration")
                self.updates.append(
                    f"{self.where(b.layer, t)}: {' and '.join(changes)} to avoid {self._problem_text(current)}"
                )
                return
        tried = ["the other arm configurations", "reversed (180 deg about the laser axis)"]
        if ds:
            tried.append(f"standoff up to +{ds[-1]:.1f} mm, both directions")
        else:
            tried.append(f"no larger standoff fits the depth of field (+{d_max:.1f} mm allowed)")
        self.tried[int(idx[0])] = "tried " + ", ".join(tried) + ": none clears it"

    # ---------------------------------------------------------------- transit poses
    def solve_transits(self, blocks: list[_Block]) -> None:
        for k, b in enumerate(blocks):
            if not b.transit:
                continue
            prev = blocks[k - 1] if k > 0 else None
            nxt = b.approach if b.approach is not None else (int(b.lines[0][0]) if b.lines else None)
            for j, i in enumerate(b.transit):
                # build_path: the rise above the previous retract (its orientation), then the
                # descent above this approach; each follows its neighbour's update
                owner = None
                if prev is not None and prev.retract is not None:
                    r = prev.retract
                    same_xy = np.allclose(self.T_nom[i, :2, 3], self.T_nom[r, :2, 3], atol=1e-6)
                    same_rot = rotation_angle_deg(self.T_nom[i, :3, :3], self.T_nom[r, :3, :3]) < 1e-6
                    if (j == 0 and len(b.transit) == 2) or (len(b.transit) != 2 and same_xy and same_rot):
                        owner = r
                if owner is None:
                    owner = nxt
                T = self.T_nom[i].copy()
                if owner is not None:
                    if self.flip[owner]:
                        T = T @ _RZ180
                    if self.delta[owner]:
                        new = self.T[owner, :3, 3]
                        lifted = self.T_nom[i, 2, 3] > self.T_nom[owner, 2, 3] + 1e-9
                        T[:3, 3] = [new[0], new[1], max(new[2], self.T_nom[i, 2, 3]) if lifted else new[2]]
                    self.flip[i] = self.flip[owner]
                    self.delta[i] = self.delta[owner]
                q_ref = self.q[owner] if owner is not None and self.ok[owner] else self._last_q_before(i, self.q_home)
                ik = self._ik(T[None], q_ref)
                if not ik.ok[0]:
                    for s in self._seeds(T[None], q_ref, include_ref=False):
                        ik2 = self._ik(T[None], s)
                        if ik2.ok[0]:
                            ik = ik2
                            break
                self.T[i] = T
                self.q[i] = ik.q[0]
                self.ok[i] = ik.ok[0]
                self.reason[i] = ik.reason[0]
                self.sigma[i] = ik.sigma[0]
                if ik.ok[0]:
                    res = self._check(ik.q[:1])
                    self.coll[i] = bool(res.in_collision[0])
                    self.pairs[i] = res.pairs[0]

    # ---------------------------------------------------------------- moves
    def _linear_q(self, T_a: np.ndarray, T_b: np.ndarray, q_a: np.ndarray, q_b: np.ndarray) -> np.ndarray | None:
        """Joints along the straight Cartesian move T_a -> T_b (constant-speed slerp), or None when
        the IK loses the line or ends in another configuration than q_b."""
        dist = float(np.linalg.norm(T_b[:3, 3] - T_a[:3, 3]))
        ang = float(rotation_angle_deg(T_a[:3, :3], T_b[:3, :3]))
        n = max(1, math.ceil(max(dist / self.opt.linear_step_mm, ang / 2.0)))
        s = np.linspace(0.0, 1.0, n + 1)[1:-1]
        if not len(s):
            return np.stack([q_a, q_b])
        rots = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([T_a[:3, :3], T_b[:3, :3]])))(s).as_matrix()
        T = make_pose(rots, T_a[:3, 3] + s[:, None] * (T_b[:3, 3] - T_a[:3, 3]))
        ik = self._ik(T, q_a)
        if not ik.ok.all():
            return None
        Q = np.concatenate([q_a[None], ik.q, q_b[None]])
        if np.degrees(np.max(np.abs(np.diff(Q, axis=0)))) > self.opt.max_jump_deg:
            return None
        return Q

    def _check_move(self, T_a, T_b, q_a, q_b, linear: bool):
        """(move type, MotionCheck) of the move a -> b."""
        if linear:
            Q = self._linear_q(T_a, T_b, q_a, q_b)
            if Q is not None:
                return MOVE_LINEAR, self._check_path(Q)
        return MOVE_JOINT, self._check_path(np.stack([q_a, q_b]))

    def _detour(self, T_a, T_b, q_a, q_b):
        """Two transit poses above a and b at a safe height (part frame z) whose three joint moves
        are free, or None."""
        z0 = max(self.safe_z, T_a[2, 3], T_b[2, 3])
        for lift in self.opt.detour_lifts_mm:
            z = z0 + lift
            if lift == 0.0 and z <= max(T_a[2, 3], T_b[2, 3]) + 1e-6:
                continue  # both ends already at this height: the direct move is the detour
            Ta, Tb = T_a.copy(), T_b.copy()
            Ta[2, 3] = z
            Tb[2, 3] = z
            ia, ib = self._ik(Ta[None], q_a), self._ik(Tb[None], q_b)
            if not (ia.ok[0] and ib.ok[0]):
                continue
            qa2, qb2 = ia.q[0], ib.q[0]
            if self._check(np.stack([qa2, qb2])).in_collision.any():
                continue
            legs = [(q_a, qa2), (qa2, qb2), (qb2, q_b)]
            if any(self._check_path(np.stack(leg)).in_collision for leg in legs):
                continue
            return z, (Ta, qa2, ia.sigma[0]), (Tb, qb2, ib.sigma[0])
        return None

    def _bad_lines(self, blocks: list[_Block]) -> set[tuple[int, int]]:
        bad = set()
        for k, b in enumerate(blocks):
            for t in range(len(b.lines)):
                u = b.unit(t)
                if (~self.ok[u] | self.coll[u] | self.jump[u]).any():
                    bad.add((k, t))
        return bad

    def assemble(self, blocks: list[_Block]) -> RobotProgram:
        path, params, opt = self.plan.path, self.plan.params, self.opt
        P = self.P
        exported = self.ok & ~self.coll
        bad_lines = self._bad_lines(blocks)
        for k, t in bad_lines:
            b = blocks[k]
            exported[b.lines[t]] = False
            if t == 0 and b.approach is not None:
                exported[b.approach] = False
            if t == len(b.lines) - 1 and b.retract is not None:
                exported[b.retract] = False
        block_of = np.zeros(P, dtype=np.int64)
        for k, b in enumerate(blocks):
            for i in [*b.transit, *b.body()]:
                block_of[i] = k

        move = np.full(P, MOVE_JOINT, dtype="<U1")
        motion_coll = np.zeros(P, dtype=bool)
        motion_pairs: list[tuple] = [() for _ in range(P)]
        inserted: dict[int, list[tuple[np.ndarray, np.ndarray, float]]] = {}
        seq = np.flatnonzero(exported)
        kind, line = path.kind, path.line
        for a, b in zip(seq[:-1], seq[1:], strict=True):
            same_block = block_of[a] == block_of[b]
            if kind[a] == SCAN and kind[b] == SCAN and same_block and line[a] == line[b] and b == a + 1:
                move[b] = MOVE_SCAN
                continue
            linear = bool(
                same_block
                and b == a + 1
                and self.flip[a] == self.flip[b]
                and (
                    (kind[a] == APPROACH and kind[b] == SCAN)
                    or (kind[a] == SCAN and kind[b] == RETRACT)
                    or (kind[a] == SCAN and kind[b] == SCAN and line[b] == line[a] + 1)
                )
            )
            mtype, res = self._check_move(self.T[a], self.T[b], self.q[a], self.q[b], linear)
            move[b] = mtype
            if not res.in_collision:
                continue
            det = self._detour(self.T[a], self.T[b], self.q[a], self.q[b])
            target = self._describe(b)
            if det is None:
                motion_coll[b] = True
                motion_pairs[b] = res.pairs
                continue
            z, pa, pb = det
            inserted[int(b)] = [pa, pb]
            move[b] = MOVE_JOINT
            self.updates.append(
                f"move to {target}: detour through z = {z:.0f} mm (part frame) to avoid "
                f"{_pair_text([res.pairs])} collision"
            )

        # --- the final pose list: plan poses with the detours before the pose they lead to
        # rows: (path_index or -1, source plan pose, T, q, ok, coll, pairs, motion_coll, flip, delta, sigma,
        #        exported, move)
        rows: list[tuple] = []
        for i in range(P):
            for T, q, sg in inserted.get(i, []):
                rows.append((-1, i, T, q, True, False, (), False, self.flip[i], self.delta[i], sg, True, MOVE_JOINT))
            pairs = self.pairs[i] if self.coll[i] else motion_pairs[i]
            rows.append(
                (i, i, self.T[i], self.q[i], bool(self.ok[i]), bool(self.coll[i]), pairs, bool(motion_coll[i]),
                 bool(self.flip[i]), float(self.delta[i]), float(self.sigma[i]), bool(exported[i]), move[i])
            )  # fmt: skip
        n = len(rows)
        src = np.array([r[1] for r in rows], dtype=np.int64)
        path_index = np.array([r[0] for r in rows], dtype=np.int64)
        kind_o = np.where(path_index >= 0, path.kind[src], TRANSIT)
        line_o = np.where(path_index >= 0, path.line[src], -1)
        layer_o = path.layer[src].copy()
        T_o = np.array([r[2] for r in rows]).reshape(n, 4, 4)
        Q = np.array([r[3] for r in rows]).reshape(n, 6)
        ok = np.array([r[4] for r in rows], dtype=bool)
        coll = np.array([r[5] for r in rows], dtype=bool)
        pairs_o = tuple(tuple(r[6]) for r in rows)
        mcoll = np.array([r[7] for r in rows], dtype=bool)
        flip = np.array([r[8] for r in rows], dtype=bool)
        delta = np.array([r[9] for r in rows], dtype=float)
        sigma = np.array([r[10] for r in rows], dtype=float)
        exp = np.array([r[11] for r in rows], dtype=bool)
        move_o = np.array([r[12] for r in rows], dtype="<U1")
        jump = np.where(path_index >= 0, self.jump[src], False)
        Q[~ok] = np.nan

        near_sing = sigma < opt.singular_sigma
        if self.robot.opw is not None:
            near_sing |= ok & (np.abs(np.nan_to_num(Q[:, 4], nan=1.0)) < math.radians(opt.wrist_singular_deg))
        near_sing &= ok
        near_lim = ok & self.robot.near_limit(np.nan_to_num(Q), opt.limit_margin_deg)
        if self.robot.opw is not None:
            cf = np.stack(confdata(np.nan_to_num(Q), self.robot.opw), axis=1).astype(np.int64)
        else:
            cf = np.floor(np.degrees(np.nan_to_num(Q[:, [0, 3, 5, 0]])) / 90.0 + 1e-12).astype(np.int64)
            cf[:, 3] = 0
        cf[~ok] = 0
        scan_speed = params.scan_speed_mm_s
        trigger = (kind_o == SCAN).astype(np.int64)
        speed = np.where(kind_o == SCAN, scan_speed, opt.transit_speed_mm_s)

        # --- timing over the exported sequence
        e = np.flatnonzero(exp)
        scan_s = transit_s = 0.0
        n_moves = 0
        for a, b in zip(e[:-1], e[1:], strict=True):
            if move_o[b] == MOVE_SCAN:
                scan_s += float(np.linalg.norm(T_o[b, :3, 3] - T_o[a, :3, 3])) / scan_speed
            else:
                chord = float(np.linalg.norm(T_o[b, :3, 3] - T_o[a, :3, 3]))
                transit_s += max(move_time_s(Q[b] - Q[a], self.vmax, opt.ramp_s), chord / opt.transit_speed_mm_s)
                n_moves += 1

        # --- joint speeds along the scan lines at the scan speed
        s_idx = np.flatnonzero(exp & (move_o == MOVE_SCAN))
        if len(s_idx):
            prev = s_idx - 1
            dt = np.linalg.norm(T_o[s_idx, :3, 3] - T_o[prev, :3, 3], axis=1) / scan_speed
            rate = np.abs(Q[s_idx] - Q[prev]) / np.maximum(dt, 1e-12)[:, None] / self.vmax
            worst = rate.max(axis=0)
            if np.any(worst > 1.0):
                j = int(np.argmax(worst))
                self.warnings.append(
                    f"scan lines need joint {j + 1} at up to {worst[j] * 100:.0f}% of its speed limit at "
                    f"{scan_speed:g} mm/s: the controller will slow those lines down"
                )

        # --- problems per line, counts, report texts
        records, texts = [], []
        for b in blocks:
            for t in range(len(b.lines)):
                u = b.unit(t)
                un, co, ju = ~self.ok[u], self.coll[u], self.jump[u]
                if not (un.any() or co.any() or ju.any()):
                    continue
                reasons = []
                if un.any():
                    rs = sorted({_REASON.get(int(r), "unreachable") for r in self.reason[u][un]})
                    reasons.append(f"{int(un.sum())} unreachable ({', '.join(rs)})")
                if co.any():
                    reasons.append(
                        f"{int(co.sum())} in collision ({_pair_text([self.pairs[j] for j in u[co]])})"
                    )
                if ju.any():
                    reasons.append(f"{int(ju.sum())} joint jumps > {opt.max_jump_deg:g} deg / configuration changes")
                reason = "; ".join(reasons)
                if int(u[0]) in self.tried:
                    reason += f" ({self.tried[int(u[0])]})"
                L = self.layers[b.layer]
                records.append(
                    {"region": L.region, "layer": L.index, "line": t, "poses": int(len(u)),
                     "unreachable": int(un.sum()), "colliding": int(co.sum()), "jumps": int(ju.sum()),
                     "reason": reason, "exported": False}
                )  # fmt: skip
                texts.append(f"{self.where(b.layer, t)}: {reason}; line left out of the program")
        for b in blocks:
            for i in b.transit:
                if not self.ok[i] or self.coll[i]:
                    why = _REASON.get(int(self.reason[i]), "unreachable") if not self.ok[i] else (
                        f"in collision ({_pair_text([self.pairs[i]])})")
                    texts.append(f"transit pose {i} before {self.where(b.layer)}: {why}; skipped")
        for j in np.flatnonzero(mcoll):
            texts.append(
                f"move to {self._describe(int(path_index[j]))}: {_pair_text([pairs_o[j]])} collision along the "
                f"move and no detour found; flagged (the RAPID program stops before it)"
            )

        scan_mask = kind_o == SCAN
        counts = {
            "poses": int(n),
            "plan_poses": int(P),
            "scan_poses": int(scan_mask.sum()),
            "reachable": int(ok.sum()),
            "unreachable": int((~ok).sum()),
            "colliding_poses": int(coll.sum()),
            "colliding_moves": int(mcoll.sum()),
            "colliding": int(coll.sum() + mcoll.sum()),
            "scan_reachable_free": int((scan_mask & ok & ~coll).sum()),
            "near_singular": int(near_sing.sum()),
            "near_limit": int(near_lim.sum()),
            "jumps": int(jump.sum()),
            "lines": int(sum(len(b.lines) for b in blocks)),
            "lines_exported": int(sum(len(b.lines) for b in blocks) - len(bad_lines)),
            "lines_reversed": int(sum(bool(self.flip[b.lines[t][0]]) for b in blocks for t in range(len(b.lines)))),
            "lines_standoff_changed": int(
                sum(bool(self.delta[b.lines[t][0]]) for b in blocks for t in range(len(b.lines)))
            ),
            "detours": int(len(inserted)),
            "exported": int(exp.sum()),
            "moves": int(n_moves),
        }
        timing = {
            "scan_s": round(scan_s, 3),
            "transit_s": round(transit_s, 3),
            "cycle_s": round(scan_s + transit_s, 3),
            "acceleration_assumption": (
                f"trapezoidal joint-space profile per move from rest to rest: each joint at most its URDF "
                f"velocity limit, accelerating at velocity / {opt.ramp_s:g} s (robot-facts.md; ABB does not "
                f"publish accelerations); the slowest joint sets the move time, and no move is faster than "
                f"its straight-line TCP distance at {opt.transit_speed_mm_s:g} mm/s; scan segments at "
                f"step x rate = {scan_speed:g} mm/s; zone blending, fine-point settling and moves from/to a "
                f"home pose are not included"
            ),
            "ramp_s": opt.ramp_s,
            "transit_speed_mm_s": opt.transit_speed_mm_s,
            "scan_speed_mm_s": scan_speed,
        }
        return RobotProgram(
            path_index=path_index,
            kind=kind_o.astype(np.int64),
            layer=layer_o.astype(np.int64),
            line=line_o.astype(np.int64),
            T_part_scanner=T_o,
            q=Q,
            reachable=ok,
            in_collision=coll,
            collision_pairs=pairs_o,
            motion_collision=mcoll,
            near_singular=near_sing,
            near_limit=near_lim,
            jump=jump,
            confdata=cf,
            speed_mm_s=speed.astype(float),
            trigger=trigger,
            move=move_o,
            flipped=flip,
            standoff_delta_mm=delta,
            exported=exp,
            updates=tuple(self.updates),
            unreachable=tuple(texts),
            unreachable_lines=tuple(records),
            warnings=tuple(self.warnings),
            counts=counts,
            timing=timing,
            T_base_part=self.T_base_part.copy(),
            T_flange_scanner=self.T_flange_scanner.copy(),
            T_flange_housing=np.asarray(self.cell.T_flange_housing, dtype=float).copy(),
            robot_name=self.cell.name,
            urdf_path=str(self.robot.urdf_path or self.cell.urdf_path),
            cell_file=None if self.cell.source is None else str(self.cell.source),
            tool_frame=self.robot.tool_frame,
            joint_names=tuple(self.robot.joint_names),
            has_confdata=self.robot.opw is not None,
            scan_speed_mm_s=float(scan_speed),
            transit_speed_mm_s=float(opt.transit_speed_mm_s),
            part_name=str(self.plan.part.name),
            opw=self.robot.opw,
            stats=dict(self.stats),
        )

    def _describe(self, i: int) -> str:
        path = self.plan.path
        k = KINDS[int(path.kind[i])]
        if path.kind[i] == SCAN:
            return f"{self.where(int(path.layer[i]), int(path.line[i]))} (pose {i})"
        return f"{k} pose {i} of {self.where(int(path.layer[i]))}"


# ------------------------------------------------------------------------------------ public API


def run_robot_stages(
    plan: Plan,
    cell: Cell,
    robot: RobotModel | None = None,
    T_base_part: np.ndarray | None = None,
    options: RobotOptions | None = None,
    cancelled: Callable[[], bool] | None = None,
) -> RobotProgram:
    """IK, collision checks with path repairs, and timing of ``plan`` in ``cell``.

    ``robot`` defaults to the cell's URDF (:meth:`RobotModel.from_cell`); ``T_base_part`` (4x4 mm)
    overrides the cell's part placement (see :func:`placement_from_string`). Unreachable or
    colliding poses never raise: they are flagged per pose and reported per line. ``cancelled``
    is polled between lines; when it returns True the stages stop with :class:`RobotCancelled`.
    """
    t0 = time.perf_counter()
    robot = robot if robot is not None else RobotModel.from_cell(cell)
    T = np.asarray(cell.T_base_part if T_base_part is None else T_base_part, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise RobotError(f"T_base_part must be a finite 4x4 pose, got shape {T.shape}")
    stage = _Stage(plan, cell, robot, T, options or RobotOptions())
    if cancelled is not None:
        stage.cancelled = cancelled
    blocks = _blocks(plan.path)
    stage.solve_blocks(blocks)
    stage.solve_transits(blocks)
    program = stage.assemble(blocks)
    program.stats["total_s"] = time.perf_counter() - t0
    return program


def bench_robot(plan: Plan, cell: Cell, robot: RobotModel | None = None) -> dict[str, float]:
    """Throughput of the robot stage on one plan (for ``workbench bench``).

    ``ik_poses_per_s``: every reachable pose's flange target solved once more by DLS, warm-started
    pose to pose along each layer path (approach, lines, retract, with the transits before it), the
    first pose of each from the joints the stage chose for it (as the stage seeds each layer from
    the arm configurations); ``collision_checks_per_s``: every reachable program pose checked once;
    ``robot_stage_s``: :func:`run_robot_stages` end to end (with its repairs); and the counts of
    the program.
    """
    robot = robot if robot is not None else RobotModel.from_cell(cell)
    t0 = time.perf_counter()
    program = run_robot_stages(plan, cell, robot)
    stage_s = time.perf_counter() - t0
    ok = program.reachable
    F = flange_targets(program.T_base_part, program.T_part_scanner[ok], program.T_flange_scanner)
    out = {
        "poses": float(len(program)),
        "robot_stage_s": stage_s,
        "reachable_fraction": program.reachable_fraction,
        "colliding": float(program.counts["colliding"]),
        "cycle_s": float(program.timing["cycle_s"]),
        "ik_poses_per_s": 0.0,
        "collision_checks_per_s": 0.0,
    }
    if len(F):
        layer = program.layer[ok]
        Q0 = program.q[ok]
        cuts = np.flatnonzero(np.diff(layer) != 0) + 1
        n_ok = 0
        t0 = time.perf_counter()
        for seg in np.split(np.arange(len(F)), cuts):
            n_ok += int(robot.solve_ik(F[seg], Q0[seg[0]]).success.sum())
        dt = time.perf_counter() - t0
        out["ik_poses_per_s"] = len(F) / dt
        out["ik_success_fraction"] = n_ok / len(F)
        world = CollisionWorld(
            robot, cell, part_vertices_mm=plan.mesh.vertices, part_faces=plan.mesh.faces,
            T_base_part=program.T_base_part,
        )  # fmt: skip
        Q = program.q[ok]
        t0 = time.perf_counter()
        world.check_poses(Q)
        out["collision_checks_per_s"] = len(Q) / (time.perf_counter() - t0)
    return out
