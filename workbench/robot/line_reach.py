"""Which scan lines any placement on the table can run, and why the others cannot (issue 15).

"Any placement on the table" is what the placement search moves: the part's origin anywhere on the
table top with the part's footprint on it, turned by any angle about the vertical, at the tilt of
the start placement and its height on the table or on one of the cell's risers (``risers_mm``, a
block under the part: :mod:`workbench.robot.riser`; tilting it would need a fixture the cell file
does not describe). A line can run at a placement when every sample
pose (:func:`~workbench.robot.reach.line_samples`) has an arm configuration inside the joint limits
that is free of collisions, in one scanner orientation (as planned or turned 180 deg about the
laser axis) at one standoff the robot stages may use (the planned one, or a larger one that keeps
the layer in the depth of field).

:func:`explore` finds the lines some placement runs (a greedy search over the grid for the lines
not yet free, within a time budget); :func:`line_verdicts` sorts every line of a program into
exported, runs at another placement (named), no placement (with the reason: proved by the closed
form on every grid placement, or by the tool meeting the part in the part's own frame, or by
collisions at every placement where it is in reach), or not settled (the budget ran out).
Lengths mm, poses 4x4.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from workbench.frames import make_pose, matrix_from_quat_wxyz
from workbench.plan.pipeline import Plan
from workbench.robot.blocks import layer_blocks, where
from workbench.robot.cell import Cell
from workbench.robot.errors import CellError
from workbench.robot.kinematics import RobotModel
from workbench.robot.occlusion import line_views
from workbench.robot.reach import Samples, free_lines, reach_matrices, subset, tool_blocked_lines, view_words
from workbench.robot.riser import riser_words


def standoff_variants(plan: Plan, smp: Samples, fractions: tuple[float, ...]) -> list[Samples]:
    """``smp`` at the planned standoff, then at the larger standoffs the robot stages' repair tries
    (``fractions`` of the most the layer's depth window allows, :mod:`workbench.robot.repairs`)."""
    h = plan.params.depth_of_field_mm
    layers = plan.layers.layers
    d_max = np.array([max(0.0, L.occupied_mm[0] - (L.mid_height_mm - h / 2.0)) for L in layers])
    axis = np.array([L.axis for L in layers]).reshape(-1, 3)
    line_layer = np.array([k[0] for k in smp.keys], dtype=int)
    out = [smp]
    for f in fractions:
        shift = (np.floor(d_max * f * 10.0) / 10.0)[:, None] * axis  # (layers, 3)
        d = np.tile(shift[line_layer[smp.line]], (2, 1))
        if not np.any(np.abs(d) >= 1.0):
            continue
        T = smp.T.copy()
        T[:, :3, 3] += d
        out.append(replace(smp, T=T))
    return out


@dataclass
class LineReach:
    """What the search learnt per line (L,): ``reach_any`` in reach (closed form) at some grid
    placement in some variant; ``tool_blocked`` the tool meets the part in every variant; ``free_at``
    the key (x, y, rz, riser) of a placement where the line runs, or None; ``in_reach`` (L,) how many grid
    placements have it in reach and ``tried`` at how many of those the collisions were checked."""

    reach: np.ndarray  # (C, L) bool, any variant
    reach_any: np.ndarray
    tool_blocked: np.ndarray
    free_at: list
    tried: np.ndarray
    keys: list  # (C,) placement keys (x mm, y mm, rz deg, riser mm) of the grid rows
    arm_any: np.ndarray  # (L,) in reach of the arm at some placement (the table aside)
    explore_s: float = 0.0
    occluded: np.ndarray | None = None  # (L,) occluded by the part itself at every standoff (self_occluded)
    occluded_why: tuple[str, ...] = ()  # (L,) its reason ("" when not occluded)

    def __post_init__(self) -> None:
        self.row = {k: i for i, k in enumerate(self.keys)}
        self.free_sets: dict[tuple, np.ndarray] = {}  # placement key -> (L,) lines found free there
        self.tested_at = np.zeros(np.shape(self.reach), dtype=bool)  # (C, L) collision-tested at that placement

    @property
    def settled_nowhere(self) -> np.ndarray:
        """(L,) free at no placement tested, and tested at every grid placement that has it in reach:
        a test again anywhere gives the same answer."""
        return ~self.free_any & np.all(self.tested_at | ~self.reach, axis=0) & self.reach_any

    @property
    def free_any(self) -> np.ndarray:
        """(L,) some placement tested runs the line."""
        return np.array([k is not None for k in self.free_at], dtype=bool)

    @property
    def in_reach(self) -> np.ndarray:
        """(L,) how many grid placements have the line in reach."""
        return self.reach.sum(axis=0)


@dataclass(frozen=True, eq=False)
class ReachMap:
    """Reach score over the table (as ROS-Industrial's REACH shows it): the grid axes ``u_mm`` (nu,)
    and ``v_mm`` (nv,) in the table frame (centre at 0), the rotations ``rz_deg`` (nr,), and
    ``score`` (nr, nv, nu): the fraction of the area the reachable lines scan, NaN where the part
    does not fit on the table. ``T_base_table`` (4, 4) places the grid in the base frame."""

    u_mm: np.ndarray
    v_mm: np.ndarray
    rz_deg: np.ndarray
    score: np.ndarray
    T_base_table: np.ndarray

    def __post_init__(self) -> None:
        for name in ("u_mm", "v_mm", "rz_deg", "score", "T_base_table"):
            a = np.array(getattr(self, name), dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def best(self) -> np.ndarray:
        """(nv, nu) the best score over the rotations (NaN where no rotation fits)."""
        s = self.score
        fits = np.isfinite(s).any(axis=0)
        return np.where(fits, np.nanmax(np.where(np.isfinite(s), s, -1.0), axis=0), np.nan)

    def points(self) -> np.ndarray:
        """(k, 3) x, y (mm, base frame) and best score of every grid point where the part fits."""
        uu, vv = np.meshgrid(self.u_mm, self.v_mm)
        best = self.best
        keep = np.isfinite(best)
        p = np.stack([uu[keep], vv[keep], np.zeros(keep.sum()), np.ones(keep.sum())], axis=1)
        xy = (p @ self.T_base_table.T)[:, :2]
        return np.column_stack([xy, best[keep]])


def line_reach(Ts: np.ndarray, keys: list, variants: list[Samples], cell: Cell, robot: RobotModel,
               check: Callable[[], None], known: tuple[np.ndarray, np.ndarray] | None = None,
               boxes: dict | None = None) -> LineReach:  # fmt: skip
    """The closed-form reach (and no tool point in the table) of every line at every grid placement
    ``Ts`` (C, 4, 4): the planned standoff for every line, the other variants for the lines it
    leaves out everywhere (``tool_blocked`` left False: :func:`tool_blocked` fills it). ``known``:
    the (arm, reach) matrices of the planned standoff at the first rows of ``Ts``, already computed;
    ``boxes`` the risers in the part frame (:func:`~workbench.robot.reach.reach_matrices`; the riser
    of a row is its key's fourth entry)."""
    k = 0 if known is None else len(known[0])
    risers = np.array([key[3] if len(key) > 3 else 0.0 for key in keys], dtype=float)
    arm, reach = reach_matrices(Ts[k:], variants[0], cell, robot, check, risers[k:], boxes)
    if known is not None:
        arm, reach = np.vstack([known[0], arm]), np.vstack([known[1], reach])
    rest = ~reach.any(axis=0)
    for v in variants[1:]:
        if rest.any():
            a, r = reach_matrices(Ts, subset(v, rest), cell, robot, check, risers, boxes)
            arm[:, rest] |= a
            reach[:, rest] |= r
    L = variants[0].n_lines
    return LineReach(reach, reach.any(axis=0), np.zeros(L, dtype=bool), [None] * L, np.zeros(L, dtype=int),
                     list(keys), arm.any(axis=0))  # fmt: skip


def self_occluded(plan: Plan, smp: Samples, variants: list[Samples], rays: int, min_seen: float
                  ) -> tuple[np.ndarray, tuple[str, ...]]:  # fmt: skip
    """(L,) lines the part itself occludes at every standoff of ``variants`` (every planned scan pose
    of the line, shifted as the variant shifts its samples; the robot stages' occlusion test,
    :mod:`~workbench.robot.occlusion`, without the table: in the part's own frame, so the same at
    every placement), and the reason of each (at the planned standoff; "" when not occluded)."""
    L = smp.n_lines
    if L == 0 or min_seen <= 0:
        return np.zeros(L, dtype=bool), ("",) * L
    path = plan.path
    T_nom = make_pose(matrix_from_quat_wxyz(path.quat_wxyz), path.positions)
    units = [(b.layer, rows) for b in layer_blocks(path) for rows in b.lines]  # line_samples' order
    occluded, why = np.ones(L, dtype=bool), [""] * L
    for k, v in enumerate(variants):
        shift = v.T[smp.starts, :3, 3] - smp.T[smp.starts, :3, 3]  # (L, 3)
        ask = np.flatnonzero(occluded)
        poses = []
        for j in ask:
            T = T_nom[units[j][1]].copy()
            T[:, :3, 3] += shift[j]
            poses.append(T)
        views, _ = line_views(plan, poses, [units[j][0] for j in ask], None, rays)
        for j, view in zip(ask, views, strict=True):
            if view.seen_fraction >= min_seen:
                occluded[j] = False
            elif k == 0:
                why[j] = view.reason(min_seen)
        if not occluded.any():
            break
    return occluded, tuple(w if o else "" for w, o in zip(why, occluded, strict=True))


def tool_blocked(variants: list[Samples], cell: Cell, world) -> np.ndarray:
    """(L,) the tool meets the part in every variant (:func:`~workbench.robot.reach.tool_blocked_lines`)."""
    return np.logical_and.reduce([tool_blocked_lines(v, cell, world) for v in variants])


def note_free(lr: LineReach, key: tuple, line_ok: np.ndarray, tested: np.ndarray | None = None) -> None:
    """Record a collision test at placement ``key``: lines ``line_ok`` run there; ``tested`` (L,)
    the lines it tested (default all)."""
    tested = np.ones(len(line_ok), dtype=bool) if tested is None else tested
    lr.free_sets[key] = lr.free_sets.get(key, np.zeros(len(line_ok), dtype=bool)) | line_ok
    for i in np.flatnonzero(line_ok & np.array([k is None for k in lr.free_at])):
        lr.free_at[i] = key
    if key in lr.row:
        lr.tried += tested & lr.reach[lr.row[key]]
        lr.tested_at[lr.row[key]] |= tested & lr.reach[lr.row[key]]


def explore(lr: LineReach, Ts: np.ndarray, variants: list[Samples], cell: Cell, robot: RobotModel, world,
            budget_s: float, check: Callable[[], None]) -> None:  # fmt: skip
    """Greedy over the grid: the placement that has most of the lines still without a free
    placement in reach is tested on those lines (every variant), until every such line is free
    somewhere or tested at every placement that reaches it, or ``budget_s`` (CPU s: the same
    tests under load) is spent."""
    t0 = time.process_time()
    tested = np.zeros(len(Ts), dtype=bool)
    while time.process_time() - t0 < budget_s:
        check()
        need = ~lr.free_any & lr.reach_any & ~lr.tool_blocked
        if lr.occluded is not None:
            need &= ~lr.occluded
        gain = (lr.reach[:, need]).sum(axis=1) * ~tested
        if not need.any() or gain.max() <= 0:
            break
        c = int(np.argmax(gain))
        tested[c] = True
        ok = np.zeros(len(need), dtype=bool)
        try:
            for v in variants:
                ask = need & lr.reach[c] & ~ok
                if ask.any():
                    ok |= free_lines(Ts[c], v, cell, robot, world, only=ask, riser_mm=lr.keys[c][3])[0]
        except CellError:  # the part meets the table or a fixture there
            continue
        note_free(lr, lr.keys[c], ok, need)
    lr.explore_s += time.process_time() - t0


def set_ups(lr: LineReach, smp: Samples, exported: set, chosen_key: tuple, limit: int = 4) -> list[dict]:
    """More placements (set-ups: the part moved between programs) for the lines the chosen one
    leaves out, greedy: each the placement found to run most of the lines still left (sample poses
    free; the robot stages there may still drop some). At most ``limit``; mm, deg."""
    left = np.array([k not in exported for k in smp.keys], dtype=bool) & ~lr.tool_blocked
    if lr.occluded is not None:
        left &= ~lr.occluded  # the part hides these at every placement
    out: list[dict] = []
    sets = {k: v for k, v in lr.free_sets.items() if k != chosen_key}
    while left.any() and len(out) < limit and sets:
        key, got = max(sets.items(), key=lambda kv: int((kv[1] & left).sum()))
        n = int((got & left).sum())
        if n == 0:
            break
        out.append({"x_mm": key[0], "y_mm": key[1], "rz_deg": key[2], "riser_mm": key[3], "more_lines": n})
        left &= ~got
    return out


def _line_where(plan: Plan, key: tuple[int, int]) -> dict:
    return {"layer": int(key[0]), "line": int(key[1]), "where": where(plan.layers.layers, int(key[0]), int(key[1]))}


def line_verdicts(plan: Plan, smp: Samples, lr: LineReach, exported: set, chosen_key: tuple,
                  exported_at: dict, T_base_part: np.ndarray, table_top_mm: float) -> dict:  # fmt: skip
    """The ``lines`` record of the placement report: every scan line not exported at the chosen
    placement, sorted by why. ``exported_at`` maps placement keys of robot stage runs to the lines
    (layer, line) they export."""
    n_grid = len(lr.keys)
    for k, lines in exported_at.items():  # what other robot stage runs exported is free there
        note_free(lr, k, np.array([key in lines for key in smp.keys], dtype=bool), np.zeros(smp.n_lines, dtype=bool))
    no_place, other, unsettled, here = [], [], [], []
    for i, key in enumerate(smp.keys):
        if key in exported:
            continue
        rec = _line_where(plan, key)
        run_at = next((k for k, lines in exported_at.items() if key in lines and k != chosen_key), None)
        free_at = run_at or lr.free_at[i]
        if not lr.arm_any[i]:
            rec["reason"] = (f"out of the arm's reach (joint limits included) at all {n_grid} placements on the "
                             f"table, both scanner orientations, every standoff tried: "
                             f"{view_words(smp, i, T_base_part, table_top_mm)}")  # fmt: skip
            no_place.append(rec)
        elif not lr.reach_any[i]:
            rec["reason"] = (f"at every one of the {n_grid} placements on the table either out of the arm's reach or "
                             f"with the scanner or its bracket inside the table or the riser (both orientations, every standoff "
                             f"tried): {view_words(smp, i, T_base_part, table_top_mm)}")  # fmt: skip
            no_place.append(rec)
        elif lr.occluded is not None and lr.occluded[i]:
            rec["reason"] = (f"the part itself hides the line from the scanner at every standoff tried (in the "
                             f"part's own frame: the same at every placement): {lr.occluded_why[i]}")  # fmt: skip
            no_place.append(rec)
        elif lr.tool_blocked[i]:
            rec["reason"] = ("the scanner, its bracket or its cable meets the part in both scanner orientations "
                             "and every standoff tried (in the part's own frame: the same at every placement)")
            no_place.append(rec)
        elif free_at is not None and free_at != chosen_key:
            rec["placement"] = {"x_mm": free_at[0], "y_mm": free_at[1], "rz_deg": free_at[2], "riser_mm": free_at[3]}
            rec["reason"] = (f"runs at another placement (x {free_at[0]:.0f}, y {free_at[1]:.0f} mm, rotated "
                             f"{free_at[2]:g} deg, {riser_words(free_at[3])}) but not with the rest at this one")  # fmt: skip
            other.append(rec)
        elif free_at is not None:
            rec["reason"] = "its sample poses are free here, but the robot stages leave it out (see robot.problems)"
            here.append(rec)
        elif lr.tried[i] >= lr.in_reach[i]:
            rec["reason"] = (f"collides at all {int(lr.in_reach[i])} placements on the table where it is in reach "
                             f"(both orientations, every standoff tried): "
                             f"{view_words(smp, i, T_base_part, table_top_mm)}")  # fmt: skip
            no_place.append(rec)
        else:
            rec["reason"] = (f"in reach at {int(lr.in_reach[i])} placements, collides at the {int(lr.tried[i])} "
                             "tested within the search's time budget")
            unsettled.append(rec)
    return {
        "lines": smp.n_lines, "exported": len(exported & set(smp.keys)),
        "reachable_somewhere": smp.n_lines - len(no_place),
        "no_placement": no_place, "other_placement": other, "not_settled": unsettled, "left_out_here": here,
        "set_ups": set_ups(lr, smp, exported, chosen_key), "explore_s": round(lr.explore_s, 3),
    }  # fmt: skip


def refute_failed(lr, keys: list, failed, exported_at: dict) -> None:
    """Forget in ``lr`` (:class:`~workbench.robot.line_reach.LineReach`) that the lines a set-up's robot
    stages were asked for and left out are free at that placement (``failed``: (placement key, lines
    (layer, line)) per run; the sample poses found them free, every pose did not), unless a full
    run there exported them (``exported_at``), so their verdict names another placement only where
    one may run them."""
    index = {k: i for i, k in enumerate(keys)}
    changed = set()
    for key, lines in failed:
        free = lr.free_sets.get(key)
        for line in lines:
            if free is not None and line not in exported_at.get(key, ()):
                free[index[line]] = False
                changed.add(index[line])
    for i in changed:
        lr.free_at[i] = next((k for k, free in lr.free_sets.items() if free[i]), None)
