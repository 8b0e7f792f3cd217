"""Automatic part placement: where on the table (x, y) and turned how far about the vertical the part
lets the robot run every scan line, then the shortest cycle.

The search, cheapest test first (lengths mm, poses 4x4, angles deg outside, rad inside):

1. Candidates: the part's origin on a grid over the table top (``grid_mm``, in the table's own
   frame) at rotations about the base's vertical every ``rz_step_deg``, and on each riser of the
   cell (``Cell.risers_mm``: the part lifted by the riser's height, a block under it in the collision
   model, :mod:`~workbench.robot.riser`) at the ``riser_share`` of those where the table blocks a
   line the arm reaches (the most area in the arm's reach first; and, for the lines left out only,
   every grid placement where a line only a riser clears is in the arm's reach), keeping the tilt of
   the start placement (the cell file's, or the user's) and its height above the table top or
   riser, where the part's footprint lies on the table. The start (on the table top) is candidate 0.
2. Reach map (every candidate): a few sample poses of every scan line (``samples_per_line``, first
   and last included), as planned and turned 180 deg about the laser axis (the robot stages' first
   repair), through the closed-form (OPW) inverse kinematics (arms without one: the reach sphere):
   a line is reachable when, in one orientation, each sample has an arm configuration inside the
   joint limits (:func:`~workbench.robot.reach.reach_configurations`) and no tool point inside the
   table (a sure collision), as planned or at the larger standoffs the repairs use. The reach
   score is the fraction of the area the reachable lines scan (a line weighs its share of its
   layer's area), beside the fraction of lines.
3. Collision score (``collision_candidates`` of step 2, spread over the table and the rotations
   among those within ``reach_tolerance`` of the best reach score): the same samples' configurations
   checked against the table, the part and the robot itself (python-fcl); a line counts when each
   sample has a configuration that is reachable and collision-free. Then, within ``explore_s``,
   the lines these leave out are looked for at the other placements
   (:mod:`~workbench.robot.line_reach`: which lines any placement on the table runs, and why not).
4. Robot stages (:func:`~workbench.robot.program.run_robot_stages`) on the best of step 3, within
   ``time_budget_s`` less ``setup_min_s`` (at least one run, at most ``max_full_runs``; a candidate
   whose sampled free area is ``run_margin`` below the area a run exports is skipped, and a run
   stops once the lines it left out leave it less area than a run before: it cannot win), and on
   the start placement when its collision score is within ``start_margin`` of the best run's: the
   choice exports every line if one does, then the most area scanned by the lines exported (many
   lines on walls and in holes can cover less than a few on a face), the most lines, the shortest cycle.
5. Further set-ups (:func:`~workbench.robot.setups.more_setups`, up to ``max_setups`` in all): the
   part moved to the placement found to run most of the area of the lines still left out (the lines found free
   there, and each round ``setup_probes`` grid placements tested on those lines), the robot stages
   run there on only those lines, what they export kept; until no placement found runs a line still
   left, or the time budget (the whole search's; at least ``setup_min_s``) would run out. Lines the
   part itself hides from the scanner at every standoff (:func:`~workbench.robot.line_reach.self_occluded`)
   and lines whose tool meets the part at some pose in every orientation and standoff (every pose
   checked, :func:`~workbench.robot.placement_lines.tool_blocked_everywhere`) are never tried: no
   placement can run them. An offer is checked on every pose's closed-form reach first (unless a
   robot stage run already exported the line there, :func:`~workbench.robot.placement_lines.verified_offers`),
   and a line a set-up run failed on weighs ``setup_retry_weight`` less per such run (the others first)
   and is no longer counted free there (:func:`refute_failed`). A round that offers no placement not
   run yet probes ``setup_probes`` more grid placements, up to ``setup_probe_rounds`` times.
6. Every line the set-ups leave out gets its verdict (``report()["lines"]``): runs at another
   placement (with the further set-ups that would run them), no placement on the table can run it
   (with the reason; ``workbench plan`` does not count these against the placement), or not settled.

The budgets count CPU s (the same search under load); ``wall_budget_s`` (wall-clock s) ends steps
3-5 early on a busy machine: the result is the best found by then and says so (``time_bounded``).

With ``keep_complete_start`` (the default of ``workbench plan`` without ``--placement``) the start
placement is tried first and kept, without a search, when its program exports every scan line.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from workbench.plan.pipeline import Plan
from workbench.robot.cell import Cell, placement_from_string
from workbench.robot.errors import CellError, RobotCancelled, RunAbandoned
from workbench.robot.kinematics import RobotModel
from workbench.robot.line_reach import (
    ReachMap,
    explore,
    line_reach,
    line_verdicts,
    note_free,
    refute_failed,
    self_occluded,
    standoff_variants,
)
from workbench.robot.options import RobotOptions
from workbench.robot.placement_lines import every_pose, tool_blocked_everywhere, verified_offers
from workbench.robot.placement_rank import (
    advice,
    cheap_key,
    distinct,
    diverse_pool,
    full_key,
    reason_words,
    run_figures,
)
from workbench.robot.program import RobotProgram, run_robot_stages
from workbench.robot.reach import (
    free_lines,
    line_fractions,
    line_samples,
    placement_pose,
    reach_fractions,
    reach_matrices,
    table_grid,
    yaw_deg,
)
from workbench.robot.riser import lifted_rows, part_frame_box, rows_for_risen_lines
from workbench.robot.setups import (
    SetUp,
    exported_lines,
    more_setups,
    proposer,
    setup_label,
    setups_record,
    union_counts,
)

#: progress(fraction in [0, 1], what is being done)
Progress = Callable[[float, str], None]


@dataclass(frozen=True)
class PlacementSettings:
    """Tunables of the search (lengths mm, angles deg, times s)."""

    grid_mm: float = 100.0  # spacing of candidate part origins over the table
    rz_step_deg: float = 45.0  # rotations about the vertical tried, from the start placement's
    samples_per_line: int = 3  # sample poses per scan line of the cheap tests (first, middle, last)
    collision_candidates: int = 8  # candidates of the collision score (step 3)
    reach_tolerance: float = 0.05  # step 3 spreads its candidates over those this close to the best reach
    max_full_runs: int = 4  # robot stage runs at most (step 4)
    time_budget_s: float = 30.0  # no further robot stage run starts once it would end after this (CPU s)
    wall_budget_s: float = 27.0  # ... nor after this wall-clock s (a busy machine); the result then says so
    keep_complete_start: bool = True  # keep the start placement when it exports every line
    start_margin: float = 0.1  # the start also gets the robot stages when its free score is this close
    run_margin: float = 0.02  # step 4 skips a candidate whose free area is below the best run's exported less this
    explore_s: float = 4.0  # the search for a free placement of each line the best ones leave out
    max_setups: int = 8  # set-ups at most (operator moves bounded; each is added only for lines no earlier one runs)
    setup_retry_weight: float = 0.25  # a line's weight in the set-up choice, per set-up run that failed it
    setup_probes: int = 8  # grid placements collision-tested on the lines still left, per further set-up
    setup_probe_rounds: int = 16  # more such probes when a round finds no new placement for the lines left
    setup_min_s: float = 8.0  # kept for the further set-ups: step 4 leaves it, and they get it when over budget
    risers: bool = True  # also try the part on each of the cell's risers (Cell.risers_mm)
    riser_share: float = 0.34  # ... at this share of the grid placements where the table blocks lines (riser.lifted_rows)


@dataclass(frozen=True, eq=False)
class PlacementCandidate:
    """One placement tried: the part origin (mm) and rotation about the vertical (deg) in the base
    frame, its pose, and its scores. Scores are fractions in [0, 1]; None where that test did not
    run on this candidate. ``lines_exported`` / ``scan_exported`` / ``cycle_s`` come from the robot
    stages."""

    x_mm: float
    y_mm: float
    rz_deg: float
    T_base_part: np.ndarray
    reach_lines: float
    reach_area: float
    free_lines: float | None = None
    free_area: float | None = None
    lines_exported: int | None = None
    lines: int | None = None
    scan_exported_fraction: float | None = None
    cycle_s: float | None = None
    robot_s: float | None = None
    area_exported_fraction: float | None = None
    riser_mm: float = 0.0

    def __post_init__(self) -> None:
        T = np.array(self.T_base_part, dtype=float)
        T.setflags(write=False)
        object.__setattr__(self, "T_base_part", T)

    @property
    def key(self) -> tuple[float, float, float, float]:
        """(x, y, rz, riser) rounded: the same placement has the same key."""
        return (round(self.x_mm, 3), round(self.y_mm, 3), round(self.rz_deg % 360.0, 3) % 360.0,
                round(self.riser_mm, 3))  # fmt: skip

    @property
    def label(self) -> str:
        """``x 1600, y 0 mm, rotated 90 deg`` (``, on the 150 mm riser``)."""
        return setup_label(self.x_mm, self.y_mm, self.rz_deg, self.riser_mm)

    def as_dict(self) -> dict:
        """JSON-ready record (mm, deg, s)."""
        def r(v, n=4):
            return None if v is None else round(float(v), n)

        return {
            "x_mm": r(self.x_mm, 3), "y_mm": r(self.y_mm, 3), "rz_deg": r(self.rz_deg, 3),
            "riser_mm": r(self.riser_mm, 3), "reach_lines": r(self.reach_lines), "reach_area": r(self.reach_area),
            "free_lines": r(self.free_lines), "free_area": r(self.free_area),
            "lines_exported": self.lines_exported, "lines": self.lines,
            "scan_exported_fraction": r(self.scan_exported_fraction),
            "area_exported_fraction": r(self.area_exported_fraction), "cycle_s": r(self.cycle_s, 3),
        }  # fmt: skip


@dataclass(frozen=True, eq=False)
class PlacementResult:
    """The search's outcome: the chosen ``T_base_part`` (4, 4 mm) and its robot ``program``, every
    candidate tried (``candidates[chosen]`` is the choice, ``candidates[0]`` the start placement),
    the ``reason`` in words, the ``reach_map``, whether a search ran (``searched``: False when the
    start placement was kept as complete), times/counts in ``stats``, and the ``setups`` (set-up 1:
    ``program`` at ``T_base_part``; further ones run the lines it leaves out, the part moved)."""

    T_base_part: np.ndarray
    program: RobotProgram
    candidates: tuple[PlacementCandidate, ...]
    chosen: int
    reason: str
    reach_map: ReachMap | None
    searched: bool
    stats: dict
    setups: tuple[SetUp, ...] = ()

    def __post_init__(self) -> None:
        T = np.array(self.T_base_part, dtype=float)
        T.setflags(write=False)
        object.__setattr__(self, "T_base_part", T)
        if not self.setups:
            object.__setattr__(self, "setups", (SetUp(1, self.program, self.choice.label, "the chosen placement"),))

    @property
    def choice(self) -> PlacementCandidate:
        """The chosen candidate, ``candidates[chosen]``."""
        return self.candidates[self.chosen]

    @property
    def added_s(self) -> float:
        """Seconds the placement took beyond the robot stages of the chosen placement (which a plan
        at a fixed placement runs too)."""
        return float(self.stats.get("total_s", 0.0)) - float(self.choice.robot_s or 0.0)

    @property
    def lines_any(self) -> int:
        """Distinct scan lines exported at some placement the robot stages ran at."""
        return int(self.stats.get("lines_any", 0))

    def report(self) -> dict:
        """The ``placement`` section of plan.json (mm, deg, s)."""
        c = self.choice
        full = [k for k, x in enumerate(self.candidates) if x.lines_exported is not None]
        return {
            "mode": "auto" if self.searched else "cell",
            "x_mm": round(c.x_mm, 3), "y_mm": round(c.y_mm, 3), "z_mm": round(float(self.T_base_part[2, 3]), 3),
            "rz_deg": round(c.rz_deg, 3), "riser_mm": round(c.riser_mm, 3), "reason": self.reason,
            "searched": self.searched,
            **({"time_bounded": "stopped by the wall-clock limit: the best placement and set-ups found by then "
                                f"(cut short: {', '.join(self.stats['wall_bounded'])})"}
               if self.stats.get("wall_bounded") else {}),
            "candidates_tried": len(self.candidates), "robot_stage_runs": len(full),
            "lines_any_placement": self.lines_any,
            "chosen": c.as_dict(), "robot_runs": [self.candidates[k].as_dict() for k in full],
            "search_s": round(float(self.stats.get("total_s", 0.0)), 3),
            "search_cpu_s": round(float(self.stats.get("total_cpu_s", 0.0)), 3),
            "added_s": round(self.added_s, 3),
            **({"lines": self.stats["lines"]} if "lines" in self.stats else {}),
            "setups": setups_record(self.setups), "setups_exported": union_counts(self.setups),
            "setups_search": {k: (round(v, 3) if isinstance(v, float) else v) for k, v in self.stats.items()
                              if k in ("setup_runs", "setup_cpu_s", "setup_probe_cpu_s", "setup_dense_cpu_s",
                                       "dense_checked", "probe_rounds", "stopped", "runs_abandoned")},
        }  # fmt: skip


# ------------------------------------------------------------------------------------ the search


def auto_place(
    plan: Plan,
    cell: Cell,
    robot: RobotModel | None = None,
    options: RobotOptions | None = None,
    settings: PlacementSettings | None = None,
    start: np.ndarray | None = None,
    start_program: RobotProgram | None = None,
    progress: Progress | None = None,
    cancelled: Callable[[], bool] | None = None,
) -> PlacementResult:
    """Search the part's placement on the table (module docstring) and run the robot stages there.

    ``start`` (4, 4 mm; default ``cell.T_base_part``) gives the height and tilt kept and is
    candidate 0; ``start_program`` is its robot program when already computed (not run again).
    ``progress(fraction, text)`` is called along the way; ``cancelled()`` is polled between steps
    and robot stage lines (:class:`RobotCancelled` when it returns True).
    """
    t0, c0 = time.perf_counter(), time.process_time()  # the budgets count CPU s: the same choice under load
    s = settings or PlacementSettings()
    robot = robot if robot is not None else RobotModel.from_cell(cell)
    start = np.asarray(cell.T_base_part if start is None else start, dtype=float)
    say: Progress = progress or (lambda f, text: None)
    stop = cancelled or (lambda: False)

    def check() -> None:
        if stop():
            raise RobotCancelled("placement search cancelled")

    def cannot_win(T: np.ndarray) -> Callable[[set], bool]:
        """f(lines left out so far) -> with them and the lines no arm configuration reaches at ``T``
        (a sample out of the closed form's reach in both orientations at every standoff the repairs
        try: the robot stages leave them out too) the run scans less area (rounded as
        :func:`~workbench.robot.placement_rank.full_key`) than a run made before: it cannot be the choice."""
        best = max((r.area_exported_fraction or 0.0 for r in runs), default=None)
        if best is None:
            return lambda left_out: False
        arm = np.logical_or.reduce([reach_matrices(T[None], v, cell, robot, check)[0][0] for v in variants])
        sure = {k for k, ok in zip(smp.keys, arm.tolist(), strict=True) if not ok}
        total = max(float(smp.area.sum()), 1e-9)
        return lambda left_out: round(1.0 - sum(area_of.get(k, 0.0) for k in left_out | sure) / total, 4) < round(best, 4)

    def run(c: PlacementCandidate) -> tuple[RobotProgram, PlacementCandidate]:
        t, tc = time.perf_counter(), time.process_time()
        try:
            program = run_robot_stages(plan, cell.replace(riser_mm=c.riser_mm), robot, T_base_part=c.T_base_part,
                                       options=options, cancelled=stop, give_up=cannot_win(c.T_base_part))  # fmt: skip
        finally:
            stats["run_cpu_s"] = stats.get("run_cpu_s", 0.0) + time.process_time() - tc
        run_cpu[id(program)] = time.process_time() - tc
        return program, run_figures(program, c, time.perf_counter() - t, smp)

    def cpu_used() -> float:
        return time.process_time() - c0

    def wall_cpu_left(reserve_s: float) -> float:
        """CPU s left before the wall-clock limit less ``reserve_s`` (wall s), at the load so far
        (wall s per CPU s of the search)."""
        wall = time.perf_counter() - t0
        per_cpu = max(1.0, wall / max(cpu_used(), 1e-3))
        return (s.wall_budget_s - reserve_s - wall) / per_cpu

    bounded: list[str] = []  # the steps the wall-clock limit cut short

    run_cpu: dict[int, float] = {}

    def timed(f: Callable, name: str) -> Callable:  # f, its CPU s added up in stats[name]
        def g(*a):
            t = time.process_time()
            try:
                return f(*a)
            finally:
                stats[name] = stats.get(name, 0.0) + time.process_time() - t

        return g

    smp = line_samples(plan, s.samples_per_line)
    area_of = dict(zip(smp.keys, smp.area.tolist(), strict=True))
    variants = standoff_variants(plan, smp, (options or RobotOptions()).standoff_fractions)
    say(0.02, "placement: reach test of the current placement")
    start_c = PlacementCandidate(start[0, 3], start[1, 3], yaw_deg(start), start,
                                 *reach_fractions(start[None], variants, cell, robot, check)[0])  # fmt: skip
    programs: dict[int, RobotProgram] = {}
    runs: list[PlacementCandidate] = []
    abandoned: list[PlacementCandidate] = []  # robot stage runs stopped early: they could not win
    solved_at: dict[tuple, frozenset] = {}  # ... and the lines they solved free at every pose before stopping
    exported_any: set[tuple[int, int]] = set()
    stats: dict = {"sample_poses": int(len(smp.T))}

    def record(c: PlacementCandidate, program: RobotProgram) -> PlacementCandidate:
        programs[id(c)] = program
        runs.append(c)
        exported_any.update(exported_lines(program))
        return c

    if start_program is not None:
        start_c = record(run_figures(start_program, start_c, 0.0, smp), start_program)
    elif s.keep_complete_start and start_c.reach_lines == 1.0:
        say(0.05, "placement: robot stages at the current placement")
        program, start_c = run(start_c)
        start_c = record(start_c, program)
    if start_c.lines_exported is not None and start_c.lines_exported == start_c.lines and s.keep_complete_start:
        stats.update(total_s=time.perf_counter() - t0, total_cpu_s=cpu_used(), lines_any=len(exported_any),
                     candidates=1)  # fmt: skip
        return PlacementResult(start, programs[id(start_c)], (start_c,), 0,
                               f"the current placement ({start_c.label}) exports all {start_c.lines} scan lines: "
                               f"kept, no search (cycle {start_c.cycle_s:.1f} s)", None, False, stats)  # fmt: skip

    # 1-2: the grid and its reach map
    u, v, rz, rows, T_bt = table_grid(cell, start, plan.mesh.vertices, s.grid_mm, s.rz_step_deg)
    rows = [(*row, 0.0) for row in rows]  # (iu, iv, ir, x, y, rz, riser): on the table top, then on risers
    say(0.1, f"placement: reach test of {len(rows)} placements on the table")
    t1 = time.perf_counter()
    known = reach_matrices(np.array([placement_pose(start, *r[3:]) for r in rows]).reshape(-1, 4, 4), smp, cell,
                           robot, check)  # fmt: skip
    if s.risers:
        rows += lifted_rows(rows, *known, smp.area, cell.risers_mm, s.riser_share)
    n_pool = len(rows)  # the rows steps 3-4 choose from; the rest only for the lines only a riser clears
    if s.risers:
        rows += rows_for_risen_lines(rows[: len(known[0])], *known, cell.risers_mm, rows)
    Ts = np.array([placement_pose(start, x, y, r, h) for *_, x, y, r, h in rows]).reshape(-1, 4, 4)
    grid_keys = [PlacementCandidate(x, y, r, Ts[k], 0.0, 0.0, riser_mm=h).key for k, (*_, x, y, r, h) in enumerate(rows)]
    boxes = {h: part_frame_box(cell, plan.mesh.vertices, placement_pose(start, 0, 0, 0, h), h) for h in cell.risers_mm}
    lr = line_reach(Ts, grid_keys, variants, cell, robot, check, known=known, boxes=boxes)
    opt = options or RobotOptions()
    lr.occluded, lr.occluded_why = self_occluded(plan, smp, variants, opt.occlusion_rays, opt.occlusion_min_seen)
    lines, poses = line_fractions(lr.reach, smp)
    stats["reach_s"] = time.perf_counter() - t1
    stats["reach_poses_per_s"] = len(Ts) * len(smp.T) / max(stats["reach_s"], 1e-9)
    score = np.full((len(rz), len(v), len(u)), np.nan)  # the best riser's
    grid: list[PlacementCandidate] = []
    for k, (iu, iv, ir, x, y, r, h) in enumerate(rows):
        score[ir, iv, iu] = np.fmax(score[ir, iv, iu], poses[k])
        grid.append(PlacementCandidate(x, y, r, Ts[k], float(lines[k]), float(poses[k]), riser_mm=h))
    reach_map = ReachMap(u, v, rz, score, T_bt)

    # 3: collisions of the samples at the best few
    from workbench.robot.collision import CollisionWorld

    world = None
    pool = diverse_pool([start_c, *grid[:n_pool]], max(1, s.collision_candidates), start_c, s.reach_tolerance)
    if all(c is not start_c for c in pool):
        pool.append(start_c)  # the fallback: scored always
    t1 = time.perf_counter()
    scored = []
    free_any = np.zeros(smp.n_lines, dtype=bool)
    for k, c in enumerate(pool):
        check()
        say(0.15 + 0.25 * k / len(pool), f"placement: collision test {k + 1}/{len(pool)}")
        try:  # a placement where the part meets the table or a fixture scores nothing
            if world is None:
                world = CollisionWorld(robot, cell, part_vertices_mm=plan.mesh.vertices, part_faces=plan.mesh.faces,
                                       T_base_part=c.T_base_part)  # fmt: skip
            line_ok, fp = free_lines(c.T_base_part, smp, cell, robot, world, riser_mm=c.riser_mm)
        except CellError:
            line_ok, fp = np.zeros(smp.n_lines, dtype=bool), 0.0
        free_any |= line_ok
        note_free(lr, c.key, line_ok, np.zeros(len(line_ok), dtype=bool))
        fl = float(line_ok.mean()) if len(line_ok) else 1.0
        full = c.lines_exported is not None
        new = dataclasses.replace(c, free_lines=fl, free_area=fp)
        if full:
            programs[id(new)] = programs[id(c)]
            runs[runs.index(c)] = new
        if c is start_c:
            start_c = new
        scored.append(new)
    stats["collision_s"] = time.perf_counter() - t1
    if world is not None:  # which lines the best few leave out does some other placement run, and why not
        say(0.4, "placement: a free placement for each line the best ones leave out")
        ask = ~lr.occluded if lr.occluded is not None else np.ones(smp.n_lines, dtype=bool)
        if ask.any():  # every pose: a line free at its samples can still meet the part between them
            t = time.process_time()
            lr.tool_blocked[ask] = tool_blocked_everywhere(every_pose(plan, ask, opt.standoff_fractions), cell, world)
            stats["tool_check_cpu_s"] = time.process_time() - t
        budget = min(s.explore_s, max(0.0, wall_cpu_left(s.setup_min_s)))
        explore(lr, Ts, variants, cell, robot, world, budget, check)
        if budget < s.explore_s and lr.explore_s >= budget:
            bounded.append("the search for a free placement of each line")
    stats["lines_free_any_sampled"] = int(lr.free_any.sum())
    scored.sort(key=lambda c: cheap_key(c, start_c))

    # 4: robot stages on the best, within the time budget (less what the further set-ups are kept)
    budget_4 = s.time_budget_s - (s.setup_min_s if s.max_setups > 1 else 0.0)
    t1 = time.perf_counter()
    for c in scored:
        if c.lines_exported is not None:
            continue
        if len(runs) + len(abandoned) >= s.max_full_runs:
            break
        expect = sum(run_cpu.values()) / max(len(run_cpu), 1)
        if runs and cpu_used() + expect > budget_4:
            break
        if runs and expect > wall_cpu_left(s.setup_min_s):
            bounded.append("the robot stage runs on the best placements")
            break
        if not distinct(c, runs + abandoned, s.grid_mm):
            continue
        if runs and (c.free_area or 0.0) + s.run_margin < max(r.area_exported_fraction or 0.0 for r in runs):
            continue  # its samples free less area than a run exports: it cannot be the choice
        check()
        say(0.4 + 0.55 * len(runs) / s.max_full_runs, f"placement: robot stages at {c.label}")
        try:
            program, full_c = run(c)
        except CellError:  # the part meets the table or a fixture there
            continue
        except RunAbandoned as stopped:  # the lines it left out already make it lose to a run made before
            abandoned.append(c)
            solved_at[c.key] = stopped.solved
            continue
        record(full_c, program)
    start_now = next((c for c in runs if c.key == start_c.key), None)  # run in the loop above: not again
    start_now = start_now or next(c for c in scored if c.key == start_c.key)
    best_free = max([(c.free_area or 0.0) for c in runs], default=0.0)
    expect = sum(run_cpu.values()) / max(len(run_cpu), 1)
    in_budget = not runs or (cpu_used() + expect <= budget_4 and expect <= wall_cpu_left(s.setup_min_s))
    close = (start_now.free_area or 0.0) >= best_free - s.start_margin
    tried = start_now.lines_exported is not None or any(c.key == start_now.key for c in abandoned)
    if not tried and close and (in_budget or (start_now.free_area or 0.0) > best_free):
        check()  # the start placement scores close to the best run: run it too (the choice must not be worse)
        say(0.95, f"placement: robot stages at the current placement {start_now.label}")
        try:
            program, full_c = run(start_now)
            start_c = record(full_c, program)
        except CellError:
            pass
        except RunAbandoned as stopped:
            abandoned.append(start_now)
            solved_at[start_now.key] = stopped.solved
    stats["runs_abandoned"] = len(abandoned)
    if not runs:
        raise CellError("no placement on the table keeps the part clear of the table and the fixtures at the "
                        "current height and tilt: check the part placement's z (--placement or the cell file)")
    stats["robot_s"] = time.perf_counter() - t1
    exported_at = {c.key: exported_lines(programs[id(c)]) for c in runs}
    start_c = next((r for r in runs if r.key == start_c.key), start_c)  # its most informed version
    chosen_c = min(runs, key=full_key)
    latest: dict[tuple, PlacementCandidate] = {}
    for c in [start_c, *runs, *scored, *grid]:  # the most informed version of each placement first
        latest.setdefault(c.key, c)
    candidates = list(latest.values())
    table_top = float(cell.T_base_table[2, 3] + cell.table_size_mm[2] / 2.0)
    setups = (SetUp(1, programs[id(chosen_c)], chosen_c.label, "the chosen placement"),)
    first_lines = setups[0].lines
    if world is not None and s.max_setups > 1 and len(first_lines) < smp.n_lines:  # 5: further set-ups
        say(0.96, "placement: further set-ups (the part moved) for the lines left out")
        for k, done in [*exported_at.items(), *solved_at.items()]:  # exported, or solved before a run stopped:
            note_free(lr, k, np.array([key in done for key in smp.keys], dtype=bool), np.zeros(smp.n_lines, bool))  # free
        c_setups = cpu_used()
        wall_binding = [False]

        def setup_time_left() -> float:  # CPU s: the budget's, or less when the wall clock is nearer
            cpu_left = max(s.time_budget_s - cpu_used(), c_setups + s.setup_min_s - cpu_used())
            wall_binding[0] = wall_cpu_left(0.0) < cpu_left
            return min(cpu_left, wall_cpu_left(0.0))
        first = programs[id(chosen_c)]
        base = proposer(lr, Ts, {c.key: c.T_base_part for c in runs}, variants, cell, robot, world,
                        s.setup_probes, check, smp.area)  # fmt: skip
        left = np.array([k not in first_lines for k in smp.keys], dtype=bool) & ~lr.tool_blocked
        proven = {k: np.array([key in done for key in smp.keys], dtype=bool) for k, done in exported_at.items()}
        refine, dense_stats = verified_offers(plan, left, proven, opt.standoff_fractions, cell, robot, check, boxes,
                                              smp.area)  # fmt: skip
        setups, setup_stats = more_setups(
            setups[0], smp.keys, timed(lambda left: base(left & ~lr.tool_blocked), "setup_probe_cpu_s"),
            lambda T, lines, h: run_robot_stages(plan, cell.replace(riser_mm=h), robot, T_base_part=T, options=options,
                                                 cancelled=stop, only_lines=lines),
            s.max_setups, setup_time_left,
            run_cpu.get(id(first), first.stats.get("total_s", 0.0)) / max(int(first.counts["lines"]), 1),
            smp.area, timed(refine, "setup_dense_cpu_s"), s.setup_retry_weight, s.setup_probe_rounds)  # fmt: skip
        refute_failed(lr, smp.keys, setup_stats.pop("failed", ()), exported_at)
        if wall_binding[0] and str(setup_stats.get("stopped", "")).startswith("the search's time budget"):
            bounded.append("the further set-ups")
        stats.update(setup_stats, **dense_stats)
    done_any = set().union(*(u.lines for u in setups))
    exported_any |= done_any
    verdicts = None  # no verdict when the part meets the table at every placement of the grid
    if world is not None:
        verdicts = line_verdicts(plan, smp, lr, done_any, chosen_c.key, exported_at, chosen_c.T_base_part, table_top)
    stats.update(total_s=time.perf_counter() - t0, total_cpu_s=cpu_used(), lines_any=len(exported_any),
                 candidates=len(candidates))  # fmt: skip
    if verdicts is not None:
        stats["lines"] = verdicts
    say(1.0, f"placement: {chosen_c.label}")
    reason = reason_words(chosen_c, runs, start_c, len(candidates), verdicts)
    if bounded:
        stats["wall_bounded"] = list(dict.fromkeys(bounded))
        reason += (f"; the search stopped at its wall-clock limit ({s.wall_budget_s:g} s, the machine busy): the best "
                   f"found by then (cut short: {', '.join(stats['wall_bounded'])})")  # fmt: skip
    if len(setups) > 1:
        reason += (f"; with {len(setups) - 1} further set-up(s) (the part moved between programs) "
                   f"{len(done_any)} of {smp.n_lines} scan lines are exported")  # fmt: skip
    return PlacementResult(chosen_c.T_base_part, programs[id(chosen_c)], tuple(candidates),
                           candidates.index(chosen_c), reason, reach_map, True, stats, setups)  # fmt: skip


def user_placement_record(T_base_part: np.ndarray) -> dict:
    """The plan.json ``placement`` record of a placement the user gave (4, 4 mm; mm and deg)."""
    T = np.asarray(T_base_part, dtype=float)
    return {"mode": "user", "x_mm": round(float(T[0, 3]), 3), "y_mm": round(float(T[1, 3]), 3),
            "z_mm": round(float(T[2, 3]), 3), "rz_deg": round(yaw_deg(T), 3), "riser_mm": 0.0,
            "reason": "given by the user (always respected)"}  # fmt: skip


def place_part(plan: Plan, cell: Cell, placement: str | None, robot: RobotModel | None = None,
               settings: PlacementSettings | None = None) -> tuple[RobotProgram, dict, tuple[SetUp, ...]]:  # fmt: skip
    """The robot program at the placement asked for (``workbench plan --placement``), the
    plan.json record of where the part is and why, and the set-ups (set-up 1 is that program; the
    automatic placement adds further ones, the part moved, for the lines it leaves out; a placement
    given by the user is one set-up).

    ``None``: the cell's placement when its program exports every scan line, else the automatic
    placement; ``"auto"``: the automatic placement (searched even when the cell's placement is
    complete); ``"x,y,z,rx,ry,rz"``: that placement, always, with ``advice`` in the record when its
    program is partial and the automatic placement (searched at its height and tilt) exports more.
    """
    robot = robot if robot is not None else RobotModel.from_cell(cell)
    s = settings or PlacementSettings()
    if placement is None or placement.strip().lower() == "auto":
        s = dataclasses.replace(s, keep_complete_start=placement is None)
        result = auto_place(plan, cell, robot, settings=s)
        return result.program, result.report(), result.setups
    T = placement_from_string(placement)
    program = run_robot_stages(plan, cell, robot, T_base_part=T)
    record = user_placement_record(T)
    if program.counts["lines_exported"] < program.counts["lines"]:
        s = dataclasses.replace(s, keep_complete_start=False)
        result = auto_place(plan, cell, robot, settings=s, start=T, start_program=program)
        record["advice"] = advice(program, result)
        record["automatic"] = result.report()
    return program, record, (SetUp(1, program, setup_label(T[0, 3], T[1, 3], yaw_deg(T)), "given by the user"),)
