"""The robot stages of a plan: IK along the path, collision checks and path repairs, cycle time.

:func:`run_robot_stages` turns a :class:`~workbench.plan.pipeline.Plan` into a :class:`RobotProgram`
for one robot cell; :mod:`workbench.export` writes it (program.csv, the robot part of plan.json,
ABB RAPID). This module ties the parts together: :mod:`.blocks` (layer runs, pose kinds),
:mod:`.solver` (IK, seeds, configurations, collision accounting), :mod:`.repairs` (steps 2-3),
:mod:`.transits` (step 4), :mod:`.timing` (step 5), :mod:`.problems` (the problem texts).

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
   from its joints. Every move of the program is checked with the cell's clearance: from home
   (the cell's ``robot.home``) to the first exported pose, between consecutive exported poses and
   back home; linear moves (approach -> line start, line -> next line of the layer, line end ->
   retract, as RAPID runs them with MoveL) along the Cartesian line with IK every 5 mm, joint
   moves (MoveJ, MoveAbsJ) in joint space, sampled so that no point of the robot or tool moves more
   than ``motion_step_mm`` (4 mm) between checks. A colliding move gets a detour through a safe
   height (two inserted transit poses above its ends, in the part frame: the part's top +
   clearance, then 100, 250, 500 mm higher); a move still colliding is never exported: the line it
   leads into is left out (and reported) and the moves around the gap are checked instead.
5. Cycle time: scan segments at ``step x rate``; every other move with a trapezoidal joint-space
   profile per joint (URDF velocity limit ``v``, acceleration ``v / ramp_s``, ``ramp_s = 0.5 s`` as
   robot-facts.md suggests), the slowest joint setting the move time, and never faster than its
   straight-line TCP distance at ``transit_speed_mm_s`` (the RAPID transit speed). Each move starts
   and ends at rest (conservative: the controller blends zone points); moves from/to a home pose,
   settling at fine points and the scanner's own start-up are not included.

Run-in and run-out (:mod:`.runin`): before step 2 every scan line of at least two poses gets a run
pose before its first and after its last scan pose (trigger off), as long as the TCP needs to reach
the scan speed from rest plus a margin, so the robot is at constant speed over the whole part. They
are solved after the repairs from the line's solved ends (IK followed out along the line, every
sample collision-checked) and their moves checked like the others; one that cannot be run to its
full length is cut back to its last clear sample, or dropped (reported in ``updates``).

Exported poses (``RobotProgram.exported``): reachable, collision-free poses of lines whose every
pose is reachable, collision-free and continuous; a line with a problem is left out as a whole
(and reported), never exported silently; so is an occluded line, whose own profiles, ray-cast
from its final poses, see too little of its layer in the depth of field (:mod:`.occlusion`). The CSV still lists every pose with its flags.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Collection
from dataclasses import dataclass, field, replace

import numpy as np

from workbench.plan.pipeline import Plan
from workbench.progress import Progress, no_progress
from workbench.robot.blocks import (
    APPROACH,
    MOVE_JOINT,
    MOVE_LINEAR,
    MOVE_SCAN,
    RETRACT,
    SCAN,
    TRANSIT,
    Block,
    describe,
    layer_blocks,
    where,
)
from workbench.robot.cell import Cell, cell_for_urdf, placement_from_string
from workbench.robot.errors import RobotError, RunAbandoned
from workbench.robot.kinematics import OpwParameters, RobotModel, confdata
from workbench.robot.occlusion import occluded_lines
from workbench.robot.options import RobotOptions
from workbench.robot.problems import pair_text, reason_text
from workbench.robot.repairs import LayerRepairs
from workbench.robot.runin import RunIns, run_in_length_mm, solve_runs, with_run_ins
from workbench.robot.solver import PoseSolver, PoseTable
from workbench.robot.timing import cycle_times, move_time_s, scan_speed_warning, time_breakdown, timing_report
from workbench.robot.transits import Moves, plan_moves, solve_transits, transit_owner

__all__ = [
    "APPROACH",
    "MOVE_JOINT",
    "MOVE_LINEAR",
    "MOVE_SCAN",
    "RETRACT",
    "SCAN",
    "TRANSIT",
    "ProgramRow",
    "RobotOptions",
    "RobotProgram",
    "cell_for_urdf",
    "move_time_s",
    "placement_from_string",
    "run_robot_stages",
]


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
        trigger: (n,) 1 on the scan poses of a line whose viewpoint has the trigger on (the plan's
            gating over gaps, ``plan.path.trigger``), 0 elsewhere (run-in / run-out included).
        run: (n,) -1 a run-in pose (before a line's first scan pose), 1 a run-out pose (after its
            last), 0 otherwise (:mod:`workbench.robot.runin`); run poses are kind scan, trigger 0,
            ``path_index`` -1.
        move: (n,) how the robot gets there: "S" along the scan line, "L" linear, "J" joint move.
        flipped: (n,) the scanner is turned 180 deg about its laser axis against the plan.
        standoff_delta_mm: (n,) extra standoff against the plan.
        exported: (n,) the pose goes into RAPID (reachable, free, on a line without problems).
        occluded: (n,) the pose's line was left out as occluded (its simulated profiles see too
            little of its own layer, :mod:`workbench.robot.occlusion`).
        updates: human-readable path updates ("region 1 layer 0 line 3: reversed to avoid ...").
        unreachable: per problem line (or pose), the reason, human-readable.
        unreachable_lines: the same as records (region, layer, line, poses, problems, reason).
        warnings: other findings (e.g. a scan line needing joint speeds above the limits).
        counts: summary counts; timing: scan_s, transit_s, cycle_s and the assumptions.
        T_base_part, T_flange_scanner, T_flange_housing: the frames used (4x4, mm).
        has_confdata: ABB confdata is meaningful (the arm has OPW parameters); opw: those.
        stats: work done and time spent (IK poses and seconds, collision checks and seconds).
        q_home: (6,) rad, the home the program starts from and returns to (RAPID ``jHome``).
        run_in_mm: the planned run-in / run-out length (mm; 0: none).
        trigger_lag_ms: the scanner's trigger lag (the cell's), made up for by the RAPID trigger distances.
        riser_mm: the riser the part stands on (mm, 0 = the table top; the cell's ``riser_mm``).
        skipped: (n,) the pose is not run here (its line is not in ``only_lines`` of
            :func:`run_robot_stages`): never solved (q NaN, not reachable), never exported, not a problem.
        skipped_lines: the lines not run here as records (region, layer, line, poses, reason).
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
    occluded: np.ndarray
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
    q_home: np.ndarray | None = None
    run: np.ndarray | None = None
    run_in_mm: float = 0.0
    trigger_lag_ms: float = 0.0
    skipped: np.ndarray | None = None
    skipped_lines: tuple[dict, ...] = ()
    riser_mm: float = 0.0

    def __post_init__(self) -> None:
        if self.run is None:
            object.__setattr__(self, "run", np.zeros(len(self.kind), dtype=np.int64))
        if self.skipped is None:
            object.__setattr__(self, "skipped", np.zeros(len(self.kind), dtype=bool))
        for name in (
            "path_index", "kind", "layer", "line", "T_part_scanner", "q", "reachable", "in_collision",
            "motion_collision", "near_singular", "near_limit", "jump", "confdata", "speed_mm_s",
            "trigger", "move", "flipped", "standoff_delta_mm", "exported", "occluded", "T_base_part",
            "T_flange_scanner", "T_flange_housing", "run", "skipped",
        ):  # fmt: skip
            getattr(self, name).setflags(write=False)

    def __len__(self) -> int:
        """Number of program poses (plan poses and inserted detours)."""
        return len(self.kind)

    @property
    def reachable_fraction(self) -> float:
        """Share of the program's poses run here with an IK solution (1.0 when none is run)."""
        run = ~self.skipped
        return float(self.reachable[run].mean()) if run.any() else 1.0


@dataclass(frozen=True, eq=False)
class ProgramRow:
    """One pose of the program being assembled: a plan pose, or a detour pose inserted before the
    plan pose ``source`` (``path_index`` -1). ``T`` (4, 4) mm part frame, ``q`` (6,) rad, ``sigma``
    the smallest Jacobian singular value; the flags as in :class:`RobotProgram`."""

    path_index: int
    source: int
    T: np.ndarray
    q: np.ndarray
    reachable: bool
    in_collision: bool
    pairs: tuple
    motion_collision: bool
    flipped: bool
    standoff_delta_mm: float
    sigma: float
    exported: bool
    move: str


def _column(rows: list[ProgramRow], name: str, dtype=None) -> np.ndarray:
    """One field of every row as an array."""
    return np.array([getattr(r, name) for r in rows], dtype=dtype)


# ------------------------------------------------------------------------------------ assembly


def _bad_lines(table: PoseTable, blocks: list[Block]) -> set[tuple[int, int]]:
    """(block, line) of every line (with its approach / retract) that still has a problem."""
    return {(k, t) for k, b in enumerate(blocks) for t in range(len(b.lines)) if table.has_problem(b.unit(t))}


def _exported(table: PoseTable, blocks: list[Block], bad_lines: set[tuple[int, int]]) -> np.ndarray:
    """(P,) reachable, collision-free plan poses that are not on a line with a problem."""
    exported = table.ok & ~table.coll
    for k, t in bad_lines:
        b = blocks[k]
        exported[b.lines[t]] = False
        if t == 0 and b.approach is not None:
            exported[b.approach] = False
        if t == len(b.lines) - 1 and b.retract is not None:
            exported[b.retract] = False
    return exported


def _rows(table: PoseTable, moves: Moves, exported: np.ndarray) -> list[ProgramRow]:
    """The final pose list: plan poses with the detours before the pose they lead to."""
    tb = table
    rows: list[ProgramRow] = []
    for i in range(tb.P):
        for T, q, sg in moves.detours.get(i, []):
            rows.append(ProgramRow(-1, i, T, q, True, False, (), False, tb.flip[i], tb.delta[i], sg, True, MOVE_JOINT))
        pairs = tb.pairs[i] if tb.coll[i] else moves.pairs[i]
        rows.append(
            ProgramRow(i, i, tb.T[i], tb.q[i], bool(tb.ok[i]), bool(tb.coll[i]), pairs, bool(moves.collision[i]),
                       bool(tb.flip[i]), float(tb.delta[i]), float(tb.sigma[i]), bool(exported[i]), moves.move[i])
        )  # fmt: skip
    last = int(np.flatnonzero(exported)[-1]) if exported.any() else tb.P - 1
    for T, q, sg in moves.detours_home:  # on the way back home, after the last exported pose
        rows.append(ProgramRow(-1, last, T, q, True, False, (), False, tb.flip[last], tb.delta[last], sg, True,
                               MOVE_JOINT))  # fmt: skip
    return rows


def _line_problems(table: PoseTable, blocks: list[Block], tried: dict[int, str], max_jump_deg: float,
                   left_out: dict[tuple[int, int], str], occluded: dict) -> tuple[list[dict], list[str]]:  # fmt: skip
    """Records and texts of every line left out (a problem pose, or a move into it that collides),
    then the texts of unsolved transit poses."""
    tb = table
    records, texts = [], []
    for k, b in enumerate(blocks):
        for t in range(len(b.lines)):
            u = b.unit(t)
            if not tb.has_problem(u) and (k, t) not in left_out:
                continue
            un, co, ju = ~tb.ok[u], tb.coll[u], tb.jump[u]
            reason = tb.problem_text(u, max_jump_deg, jump_sep="/") if tb.has_problem(u) else left_out[(k, t)]
            if int(u[0]) in tried:
                reason += f" ({tried[int(u[0])]})"
            L = tb.layers[b.layer]
            records.append(
                {"region": L.region, "layer": L.index, "line": b.number(t), "poses": int(len(u)),
                 "unreachable": int(un.sum()), "colliding": int(co.sum()), "jumps": int(ju.sum()),
                 "occluded": (k, t) in occluded, "reason": reason, "exported": False}
            )  # fmt: skip
            texts.append(f"{where(tb.layers, b.layer, b.number(t))}: {reason}; line left out of the program")
    for b in blocks:
        for i in b.transit:
            if not tb.ok[i] or tb.coll[i]:
                why = reason_text(tb.reason[i]) if not tb.ok[i] else f"in collision ({pair_text([tb.pairs[i]])})"
                texts.append(f"transit pose {i} before {where(tb.layers, b.layer)}: {why}; skipped")
    return records, texts


def _assemble(solver: PoseSolver, table: PoseTable, blocks: list[Block], repairs: LayerRepairs, runs: RunIns,
              no_run: np.ndarray, run_updates: list[str], skipped: np.ndarray,
              skipped_lines: tuple[dict, ...], give_up: Callable[[set], bool] | None = None) -> RobotProgram:  # fmt: skip
    """The :class:`RobotProgram` of the solved table: moves and detours, flags, timing, reports.
    ``no_run`` (P,) marks run poses shortened to nothing (never exported), ``skipped`` (P,) the
    poses of the lines not run (``blocks`` hold only the lines run)."""
    plan, robot, opt, tb = solver.plan, solver.robot, solver.opt, table
    path, P = plan.path, tb.P
    bad_lines = _bad_lines(tb, blocks)
    core = [replace(b, lines=[ln[runs.run[ln] == 0] for ln in b.lines]) for b in blocks]  # without the runs
    occluded, occ_stats = occluded_lines(solver, tb, core, bad_lines)
    bad_lines |= set(occluded)
    if give_up is not None:  # the moves can only leave out more
        left = {(int(core[k].layer), int(path.line[core[k].lines[t][0]])) for k, t in bad_lines}
        if give_up(left):
            every = {(int(b.layer), int(path.line[ln[0]])) for b in core for ln in b.lines if len(ln)}
            raise RunAbandoned(f"{len(left)} scan lines left out: the run cannot win", frozenset(every - left))
    moves = plan_moves(solver, tb, blocks, _exported(tb, blocks, bad_lines) & ~no_run)
    exported = moves.exported
    bad_lines |= set(moves.left_out)
    left_out = {**occluded, **moves.left_out}
    occluded_plan = np.zeros(P, dtype=bool)
    for k, t in occluded:
        occluded_plan[blocks[k].unit(t)] = True
    rows = _rows(tb, moves, exported)
    n = len(rows)
    src = _column(rows, "source", np.int64)
    path_index = _column(rows, "path_index", np.int64)
    skip_o = (path_index >= 0) & skipped[src]
    run_o = np.where(path_index >= 0, runs.run[np.maximum(path_index, 0)], 0)
    kind_o = np.where(path_index >= 0, path.kind[src], TRANSIT)
    trigger_o = (path_index >= 0) & (kind_o == SCAN) & (run_o == 0) & np.asarray(path.trigger)[src]
    line_o = np.where(path_index >= 0, path.line[src], -1)
    path_index = np.where(path_index >= 0, runs.origin[np.maximum(path_index, 0)], -1)
    layer_o = path.layer[src].copy()
    T_o = _column(rows, "T").reshape(n, 4, 4)
    Q = _column(rows, "q").reshape(n, 6)
    ok = _column(rows, "reachable", bool)
    coll = _column(rows, "in_collision", bool)
    pairs_o = tuple(tuple(r.pairs) for r in rows)
    mcoll = _column(rows, "motion_collision", bool)
    sigma = _column(rows, "sigma", float)
    exp = _column(rows, "exported", bool)
    move_o = _column(rows, "move", "<U1")
    jump = np.where(path_index >= 0, tb.jump[src], False)
    Q[~ok] = np.nan

    near_sing = sigma < opt.singular_sigma
    if robot.opw is not None:
        near_sing |= ok & (np.abs(np.nan_to_num(Q[:, 4], nan=1.0)) < math.radians(opt.wrist_singular_deg))
    near_sing &= ok
    near_lim = ok & robot.near_limit(np.nan_to_num(Q), opt.limit_margin_deg)
    if robot.opw is not None:
        cf = np.stack(confdata(np.nan_to_num(Q), robot.opw), axis=1).astype(np.int64)
    else:
        cf = np.floor(np.degrees(np.nan_to_num(Q[:, [0, 3, 5, 0]])) / 90.0 + 1e-12).astype(np.int64)
        cf[:, 3] = 0
    cf[~ok] = 0
    scan_speed = plan.params.scan_speed_mm_s
    speed = np.where(kind_o == SCAN, scan_speed, opt.transit_speed_mm_s)

    scan_s, transit_s, n_moves = cycle_times(T_o, Q, move_o, exp, solver.vmax, scan_speed, opt)
    warning = scan_speed_warning(T_o, Q, move_o, exp, solver.vmax, scan_speed)
    records, texts = _line_problems(tb, blocks, repairs.tried, opt.max_jump_deg, left_out, occluded)
    for j in np.flatnonzero(mcoll & (kind_o == TRANSIT)):
        texts.append(
            f"move to {describe(path, tb.layers, int(path_index[j]))}: {pair_text([pairs_o[j]])} collision along "
            f"the move and no detour found; the transit pose is skipped"
        )

    scan_mask = (kind_o == SCAN) & (run_o == 0)
    n_lines = int(sum(len(b.lines) for b in blocks))
    first_poses = [b.lines[t][0] for b in blocks for t in range(len(b.lines))]
    counts = {
        "poses": int(n),
        "plan_poses": int(np.count_nonzero(runs.origin >= 0)),
        "scan_poses": int(scan_mask.sum()),
        "reachable": int(ok.sum()),
        "unreachable": int((~ok & ~skip_o).sum()),
        "skipped_poses": int(skip_o.sum()),
        "colliding_poses": int(coll.sum()),
        "colliding_moves": int(mcoll.sum()),
        "colliding": int(coll.sum() + mcoll.sum()),
        "scan_reachable_free": int((scan_mask & ok & ~coll).sum()),
        "run_poses": int((run_o != 0).sum()),
        "run_poses_exported": int(((run_o != 0) & exp).sum()),
        "run_ins_shortened": int(len(run_updates)),
        "near_singular": int(near_sing.sum()),
        "near_limit": int(near_lim.sum()),
        "jumps": int(jump.sum()),
        "lines": n_lines,
        "lines_exported": int(n_lines - len(bad_lines)),
        "lines_skipped": int(len(skipped_lines)),
        "lines_occluded": int(len(occluded)),
        "lines_reversed": int(sum(bool(tb.flip[i]) for i in first_poses)),
        "lines_standoff_changed": int(sum(bool(tb.delta[i]) for i in first_poses)),
        "detours": int(len(moves.detours)),
        "exported": int(exp.sum()),
        "moves": int(n_moves),
    }
    cell = solver.cell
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
        trigger=trigger_o.astype(np.int64),
        move=move_o,
        flipped=_column(rows, "flipped", bool),
        standoff_delta_mm=_column(rows, "standoff_delta_mm", float),
        exported=exp,
        occluded=np.where((path_index >= 0) | (run_o != 0), occluded_plan[src], False),
        updates=tuple(repairs.updates + run_updates + moves.updates),
        unreachable=tuple(texts),
        unreachable_lines=tuple(records),
        warnings=() if warning is None else (warning,),
        counts=counts,
        timing={**timing_report(scan_s, transit_s, scan_speed, opt),
                "breakdown_s": time_breakdown(T_o, Q, move_o, kind_o, exp, solver.vmax, scan_speed, opt, solver.q_home)},
        T_base_part=solver.T_base_part.copy(),
        T_flange_scanner=solver.T_flange_scanner.copy(),
        T_flange_housing=np.asarray(cell.T_flange_housing, dtype=float).copy(),
        robot_name=cell.name,
        urdf_path=str(robot.urdf_path or cell.urdf_path),
        cell_file=None if cell.source is None else str(cell.source),
        tool_frame=robot.tool_frame,
        joint_names=tuple(robot.joint_names),
        has_confdata=robot.opw is not None,
        scan_speed_mm_s=float(scan_speed),
        transit_speed_mm_s=float(opt.transit_speed_mm_s),
        part_name=str(plan.part.name),
        opw=robot.opw,
        stats={**solver.stats, "occlusion_s": occ_stats["s"], "occlusion_rays": occ_stats["rays"]},
        q_home=solver.q_home.copy(),
        run=run_o.astype(np.int64),
        run_in_mm=runs.length_mm,
        trigger_lag_ms=float(cell.trigger_lag_ms),
        skipped=skip_o,
        skipped_lines=skipped_lines,
        riser_mm=float(cell.riser_mm),
    )


def _run_length_mm(plan: Plan, opt: RobotOptions) -> tuple[float, str | None]:
    """The planned run-in / run-out length (mm): ``opt.run_in_mm``, else the speed ramp + margin, at
    most ``opt.max_run_in_mm``; and the warning when the ramp had to be cut."""
    if opt.run_in_mm is not None:
        if not (math.isfinite(opt.run_in_mm) and opt.run_in_mm >= 0):
            raise RobotError(f"run-in must be a length >= 0 mm (0: none), got {opt.run_in_mm!r}")
        return float(opt.run_in_mm), None
    v = plan.params.scan_speed_mm_s
    need = run_in_length_mm(v, opt.path_accel_mm_s2, opt.path_jerk_mm_s3, opt.run_margin_mm)
    if need <= opt.max_run_in_mm:
        return need, None
    return float(opt.max_run_in_mm), (
        f"the scan speed {v:g} mm/s needs {need:.0f} mm to reach from rest at {opt.path_accel_mm_s2:g} mm/s^2: "
        f"run-ins cut to {opt.max_run_in_mm:g} mm, the TCP still accelerates over the first "
        f"{need - opt.max_run_in_mm:.0f} mm of each line (a smaller step or rate scans slower)"
    )


def _run_blocks(table: PoseTable, blocks: list[Block], runs: RunIns, only_lines: Collection[tuple[int, int]],
                reason: str) -> tuple[list[Block], np.ndarray, tuple[dict, ...]]:  # fmt: skip
    """The blocks with only the scan lines keyed (plan layer, line) in ``only_lines``, and the transit
    poses into a layer run that belong to a pose run (:func:`~workbench.robot.transits.transit_owner`); the (P,) mask
    of the poses left out, and a record (region, layer, line, poses, reason) per line left out."""
    try:
        keep = {(int(k[0]), int(k[1])) for k in only_lines}
    except (TypeError, ValueError, IndexError) as exc:
        raise RobotError(f"only_lines must hold (layer, line) pairs of integers: {exc}") from None
    every = {(b.layer, b.number(t)) for b in blocks for t in range(len(b.lines))}
    unknown = sorted(keep - every)
    if unknown:
        raise RobotError(f"only_lines names scan lines the plan does not have (layer, line): {unknown[:5]}"
                         f"{' ...' if len(unknown) > 5 else ''}; use the keys of the plan's scan path")  # fmt: skip
    subs = [b.subset({t for L, t in keep if L == b.layer}) for b in blocks]
    run_poses = {int(i) for sb in subs for i in sb.body()}
    for k, (b, sb) in enumerate(zip(blocks, subs, strict=True)):
        owners = [transit_owner(table, blocks, k, j) for j in range(len(b.transit))]
        sb.transit = [i for i, o in zip(b.transit, owners, strict=True) if sb.lines and o in run_poses | {None}]
    skipped = np.ones(table.P, dtype=bool)
    skipped[[int(i) for i in run_poses] + [i for sb in subs for i in sb.transit]] = False
    records = []
    for b in blocks:
        L = table.layers[b.layer]
        for t, ln in enumerate(b.lines):
            if (b.layer, b.number(t)) not in keep:
                records.append({"region": L.region, "layer": L.index, "line": b.number(t),
                                "poses": int(np.count_nonzero(runs.run[ln] == 0)), "reason": reason,
                                "exported": False})  # fmt: skip
    return subs, skipped, tuple(records)


# ------------------------------------------------------------------------------------ public API


def run_robot_stages(
    plan: Plan,
    cell: Cell,
    robot: RobotModel | None = None,
    T_base_part: np.ndarray | None = None,
    options: RobotOptions | None = None,
    cancelled: Callable[[], bool] | None = None,
    progress: Progress = no_progress,
    only_lines: Collection[tuple[int, int]] | None = None,
    skip_reason: str = "run in another set-up",
    give_up: Callable[[set], bool] | None = None,
) -> RobotProgram:
    """IK, collision checks with path repairs, and timing of ``plan`` in ``cell``.

    ``robot`` defaults to the cell's URDF (:meth:`RobotModel.from_cell`); ``T_base_part`` (4x4 mm)
    overrides the cell's part placement (see :func:`placement_from_string`). Unreachable or
    colliding poses never raise: they are flagged per pose and reported per line. ``cancelled``
    is polled between lines; when it returns True the stages stop with :class:`RobotCancelled`.
    ``progress(fraction, label)`` hears how far they are (:mod:`workbench.progress`).
    ``only_lines``: the (plan layer, line) keys (as ``ScanPath.layer`` / ``.line``) of the scan
    lines to run; the others are not solved at all (``RobotProgram.skipped``, ``skipped_lines``
    with ``skip_reason``), never exported, not counted as problems, and the moves join only the
    lines run. None: every line. ``give_up(left_out)`` is asked after each layer with the (plan
    layer, line) keys of the lines left out so far; when it returns True the stages stop with
    :class:`~workbench.robot.errors.RunAbandoned` (the placement search's early rejection).
    """
    t0 = time.perf_counter()
    robot = robot if robot is not None else RobotModel.from_cell(cell)
    T = np.asarray(cell.T_base_part if T_base_part is None else T_base_part, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise RobotError(f"T_base_part must be a finite 4x4 pose, got shape {T.shape}")
    opt = options or RobotOptions()
    run_mm, run_warning = _run_length_mm(plan, opt)
    runs = with_run_ins(plan.path, run_mm)
    plan_x = replace(plan, path=runs.path)  # the plan's path with every line's run-in and run-out
    solver = PoseSolver(plan_x, cell, robot, T, opt)
    table = PoseTable(plan_x)
    repairs = LayerRepairs(solver, table, cancelled, progress, give_up)
    blocks = layer_blocks(plan_x.path)
    skipped, skipped_lines = np.zeros(table.P, dtype=bool), ()
    if only_lines is not None:
        blocks, skipped, skipped_lines = _run_blocks(table, blocks, runs, only_lines, skip_reason)
    # the lines without their runs through the repairs (a run never changes how its line is solved)
    repairs.solve_blocks([replace(b, lines=[ln[runs.run[ln] == 0] for ln in b.lines]) for b in blocks])
    no_run, run_updates = solve_runs(solver, table, blocks, runs)
    progress(0.9, "robot stages: moves between lines")
    solve_transits(solver, table, blocks)
    program = _assemble(solver, table, blocks, repairs, runs, no_run, run_updates, skipped, skipped_lines,
                        give_up)
    if run_warning is not None:
        program = replace(program, warnings=(*program.warnings, run_warning))
    program.stats["total_s"] = time.perf_counter() - t0
    return program
