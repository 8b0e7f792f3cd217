"""Programs in several set-ups: the part moved on the table between them (issues 11 and 15).

One placement of a machined part rarely lets the arm run every scan line (walls seen from opposite
sides need the scanner on opposite sides of the part). A set-up is one placement of the part and
the robot program run there; the set-ups of a plan run, in order, the lines the earlier ones leave
out, with the operator moving the part between them. Set-up 1 is the chosen placement.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from workbench.robot.cell import Cell
from workbench.robot.errors import CellError, RobotError
from workbench.robot.kinematics import RobotModel
from workbench.robot.line_reach import LineReach, note_free
from workbench.robot.program import RobotProgram
from workbench.robot.reach import Samples, free_lines, yaw_deg
from workbench.robot.riser import riser_words


@dataclass(frozen=True)
class SetUp:
    """One placement of the part and its robot program.

    Attributes:
        number: 1-based, the order in which the set-ups run.
        program: the robot stages at ``program.T_base_part``; its exported poses are the lines
            this set-up runs (a line an earlier set-up runs is not exported again here).
        label: where the part is, for people ("x 1600, y 0 mm, rotated 0 deg").
        reason: why this set-up ("runs 41 scan lines the set-ups before it cannot").
    """

    number: int
    program: RobotProgram
    label: str
    reason: str

    @property
    def T_base_part(self) -> np.ndarray:
        """(4, 4) mm: the part in the robot base frame in this set-up."""
        return self.program.T_base_part

    @property
    def riser_mm(self) -> float:
        """The riser the part stands on in this set-up (mm, 0 = the table top)."""
        return float(getattr(self.program, "riser_mm", 0.0))

    @property
    def lines(self) -> frozenset[tuple[int, int]]:
        """The (layer, line) keys of the scan lines this set-up exports."""
        return frozenset(exported_lines(self.program))


def exported_lines(program: RobotProgram) -> set[tuple[int, int]]:
    """(layer, line) of every scan line ``program`` exports (every triggered scan pose exported)."""
    scan = (np.asarray(program.trigger) == 1) & (np.asarray(program.path_index) >= 0)
    keys = np.stack([np.asarray(program.layer)[scan], np.asarray(program.line)[scan]], axis=1).astype(np.int64)

    def distinct(rows: np.ndarray) -> set[tuple[int, int]]:
        return {(a, b) for a, b in np.unique(rows, axis=0).tolist()} if len(rows) else set()

    return distinct(keys) - distinct(keys[~np.asarray(program.exported)[scan]])


#: (4, 4) T_base_part of a placement, the scan lines (layer, line) to run there and the riser (mm) -> its program.
RunAt = Callable[[np.ndarray, frozenset, float], RobotProgram]
#: lines still left (L,) bool -> {placement key (x, y, rz, riser): (T_base_part (4, 4), lines (L,) bool it runs)}.
Propose = Callable[[np.ndarray], dict]


def setup_label(x_mm: float, y_mm: float, rz_deg: float, riser_mm: float = 0.0) -> str:
    """``x 1600, y 0 mm, rotated 90 deg`` (``, on the 150 mm riser`` when on one): where the part
    is, for people."""
    on = f", {riser_words(riser_mm)}" if riser_mm > 0 else ""
    return f"x {x_mm:.0f}, y {y_mm:.0f} mm, rotated {rz_deg:g} deg{on}"


def more_setups(
    first: SetUp,
    keys: Sequence[tuple[int, int]],
    propose: Propose,
    run_at: RunAt,
    limit: int,
    time_left: Callable[[], float],
    per_line_s: float | None = None,
    weight: np.ndarray | None = None,
    refine: Callable[[dict, np.ndarray], dict] | None = None,
    retry_weight: float = 0.25,
    probe_rounds: int = 4,
) -> tuple[tuple[SetUp, ...], dict]:
    """``first`` and the further set-ups that run the scan lines it leaves out, greedy.

    ``keys`` (L,) the (layer, line) of every scan line. Each round ``propose(left)`` names
    placements (key (x mm, y mm, rz deg, riser mm) -> ``T_base_part`` (4, 4) and the lines (L,) bool found
    to run there) for the lines still left (``left`` (L,) bool); the one that runs most of them
    (by ``weight`` (L,), e.g. the area each line scans; default: one per line; not tried before) gets the robot stages on only those lines (``run_at``), and what they export
    is kept. It stops when no placement runs a line still left, at ``limit`` set-ups (``first``
    included), or when the next run is expected to take longer than ``time_left()`` (CPU s; from
    the seconds per line of the runs so far, ``per_line_s`` before the first; default: set-up 1's
    robot stages' time per line). ``refine(offers, weight) -> offers`` (optional) checks the offers
    of a round (placements not tried yet; the lines' weights now) further and may drop lines from them (e.g. every pose's
    reach, :func:`~workbench.robot.placement_lines.verified_offers`). Returns the set-ups (disjoint
    lines, numbered from 1) and stats (runs, seconds, why it stopped; ``failed``: (placement key, the
    lines its run was asked for and did not export) per such run). A line that set-up runs asked
    for and did not export weighs ``retry_weight`` times less per such run in the choice (the time
    goes to the other lines first; it is tried again while the budget lasts). A round with no new
    offer asks ``propose`` again (it probes further placements each call) up to ``probe_rounds``
    more times while the budget lasts: a line the runs so far failed, or one no probed placement
    frees, may run at a placement not probed yet.
    """
    setups = [first]
    w = np.ones(len(keys)) if weight is None else np.asarray(weight, dtype=float)
    index = {k: i for i, k in enumerate(keys)}
    done = first.lines
    left = np.array([k not in done for k in keys], dtype=bool)
    tried = [first.T_base_part]
    failed = np.zeros(len(keys), dtype=int)  # set-up runs that asked for the line and did not export it
    if per_line_s is None:
        per_line_s = float(first.program.stats.get("total_s", 0.0)) / max(int(first.program.counts["lines"]), 1)
    stats: dict = {"setup_runs": 0, "setup_cpu_s": 0.0, "stopped": "no line left that a placement found runs"}
    while left.any():
        if len(setups) >= limit:
            stats["stopped"] = f"the limit of {limit} set-ups"
            break
        w_now = w * float(retry_weight) ** failed

        def offers(w_now: np.ndarray) -> dict:
            out = {k: (T, runs & left) for k, (T, runs) in propose(left.copy()).items()
                   if not any(np.allclose(T, t) for t in tried)}  # fmt: skip
            return refine(out, w_now) if refine is not None else out

        options, probe_s = offers(w_now), 0.0
        for _ in range(max(int(probe_rounds), 0)):
            if any(runs.any() for _, runs in options.values()) or time_left() <= probe_s:
                break
            t = time.process_time()
            options = offers(w_now)
            probe_s = time.process_time() - t
            stats["probe_rounds"] = stats.get("probe_rounds", 0) + 1
        key = max(options, key=lambda k: (float(w_now @ options[k][1]), int(options[k][1].sum()), k), default=None)
        if key is None or not options[key][1].any():
            break
        T, runs = options[key]
        wanted = frozenset(keys[i] for i in np.flatnonzero(runs))
        expect = per_line_s * len(wanted)
        if expect > time_left():
            stats["stopped"] = (f"the search's time budget (the next set-up, {len(wanted)} lines, would take about "
                                f"{expect:.1f} s, {max(time_left(), 0.0):.1f} s left)")  # fmt: skip
            break
        tried.append(T)
        t = time.process_time()
        program = run_at(T, wanted, float(key[3]) if len(key) > 3 else 0.0)
        took = time.process_time() - t
        stats["setup_runs"] += 1
        stats["setup_cpu_s"] += took
        per_line_s = took / max(len(wanted), 1)
        got = exported_lines(program)
        if not got <= wanted:
            raise RobotError(f"a set-up run exported {len(got - wanted)} scan lines it was not asked to run "
                             "(run_robot_stages only_lines)")  # fmt: skip
        failed[[index[k] for k in wanted - got]] += 1
        if wanted - got:
            stats.setdefault("failed", []).append((key, sorted(wanted - got)))
        if not got:
            continue
        setups.append(SetUp(len(setups) + 1, program, setup_label(*key[:4]),
                            f"runs {len(got)} scan lines the set-up(s) before it cannot"))  # fmt: skip
        left[[index[k] for k in got]] = False
    return tuple(setups), stats


def union_counts(setups: Sequence[SetUp]) -> dict:
    """Lines and scan poses of the plan (set-up 1 has every line) and how many some set-up exports."""
    first = setups[0].program
    lines = set().union(*(s.lines for s in setups))
    scan_exported = sum(int((s.program.exported & (s.program.trigger == 1) & (s.program.path_index >= 0)).sum())
                        for s in setups)  # fmt: skip
    scan = (first.trigger == 1) & (first.path_index >= 0)  # every line's rows (lines not run: skipped rows)
    every = set(zip(first.layer[scan].tolist(), first.line[scan].tolist(), strict=True))
    return {"setups": len(setups), "lines": len(every), "lines_exported": len(lines),
            "scan_poses": int(scan.sum()), "scan_poses_exported": scan_exported}  # fmt: skip


def setups_record(setups: Sequence[SetUp]) -> list[dict]:
    """plan.json ``placement.setups``: per set-up its number, where (mm, deg), the riser it stands on
    (``riser_mm``, 0 = the table top), ``T_base_part``, the lines it runs, their count, its cycle (s) and why."""
    out = []
    for s in setups:
        T, rz = s.T_base_part, yaw_deg(s.T_base_part)
        out.append({
            "number": s.number, "x_mm": round(float(T[0, 3]), 3), "y_mm": round(float(T[1, 3]), 3),
            "z_mm": round(float(T[2, 3]), 3), "rz_deg": round(float(rz), 3), "riser_mm": round(s.riser_mm, 3),
            "label": s.label,
            "T_base_part": np.round(T, 6).tolist(),
            "lines": [list(k) for k in sorted(s.lines)], "lines_count": len(s.lines),
            "cycle_s": round(float(s.program.timing["cycle_s"]), 3), "reason": s.reason,
        })  # fmt: skip
    return out


def proposer(lr: LineReach, Ts: np.ndarray, poses: dict[tuple, np.ndarray], variants: list[Samples], cell: Cell,
             robot: RobotModel, world, probes: int, check: Callable[[], None],
             weight: np.ndarray | None = None) -> Propose:  # fmt: skip
    """The ``propose`` of :func:`more_setups` from what the placement search learnt: the lines found
    free at each placement (``lr.free_sets``, robot stage runs included), and each round the
    ``probes`` grid placements with the most lines still left in reach (closed form; by ``weight``
    (L,), default one per line) tested on
    those lines (sample collisions, every standoff variant; :func:`~workbench.robot.reach.free_lines`).
    ``Ts`` (C, 4, 4) are the grid placements (``lr.keys``); ``poses`` maps placement keys outside the
    grid (robot stage runs) to their ``T_base_part``."""
    probed: set[tuple] = set()

    def pose(key: tuple) -> np.ndarray | None:
        return poses.get(key) if key not in lr.row else Ts[lr.row[key]]

    def propose(left: np.ndarray) -> dict:
        if lr.occluded is not None:  # the part hides these at every placement
            left = left & ~lr.occluded
        w = np.ones(len(left)) if weight is None else np.asarray(weight, dtype=float)
        gain = lr.reach[:, left] @ w[left]
        settled = lr.settled_nowhere  # tested wherever in reach and free nowhere: not tested again
        for c in [c for c in np.argsort(-gain, kind="stable") if gain[c] > 0 and lr.keys[c] not in probed][:probes]:
            check()
            probed.add(lr.keys[c])
            ask, ok = left & lr.reach[c] & ~settled, np.zeros(len(left), dtype=bool)
            try:
                for v in variants:
                    if (ask & ~ok).any():
                        ok |= free_lines(Ts[c], v, cell, robot, world, only=ask & ~ok, riser_mm=lr.keys[c][3])[0]
            except CellError:  # the part meets the table or a fixture there
                continue
            note_free(lr, lr.keys[c], ok, ask)
        return {k: (pose(k), runs & left) for k, runs in lr.free_sets.items() if pose(k) is not None}

    return propose


def with_first_program(plan, cell: Cell, setups: Sequence[SetUp], program: RobotProgram) -> tuple[SetUp, ...]:
    """``setups`` with set-up 1 running ``program`` (a plan changed after the set-ups were chosen,
    e.g. by gap filling) and the further set-ups' robot stages run again on ``plan``, each on its
    own lines at its placement (keeping only what they still export)."""
    from workbench.robot.program import run_robot_stages

    out = [SetUp(1, program, setups[0].label, setups[0].reason)]
    for u in setups[1:]:
        redo = run_robot_stages(plan, cell.replace(riser_mm=u.riser_mm), T_base_part=u.T_base_part, only_lines=u.lines)
        out.append(SetUp(u.number, redo, u.label, u.reason))
    return tuple(out)
