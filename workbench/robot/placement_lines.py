"""Every pose of a scan line, for the lines the placement search's sample poses let through.

The cheap tests of the search (:mod:`workbench.robot.reach`) look at a few sample poses per line,
so a line can look free at a placement while the robot stages, which check every pose, leave it
out: the tool meets the part between two samples (the same at every placement: no placement runs
the line) or a pose between them is out of reach. A set-up run on such a line costs the robot
stages' whole repair search for nothing. Here the few lines left after set-up 1 are checked on
every pose, still without the robot stages:

- :func:`tool_blocked_everywhere`: the scanner, its bracket or its cable meets the part at some
  pose in every scanner orientation and at every standoff the repairs try (python-fcl, the tool
  rides on the flange, so this holds at every placement and for every arm configuration);
- :func:`dense_reach`: every pose has an arm configuration inside the joint limits and no tool
  point in the table or the riser at a placement (closed form, vectorised).

Lengths mm, poses 4x4 (``T_a_b``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from workbench.frames import invert_pose
from workbench.plan.pipeline import Plan
from workbench.robot.cell import Cell
from workbench.robot.kinematics import RobotModel
from workbench.robot.line_reach import standoff_variants
from workbench.robot.reach import Samples, line_samples, reach_matrices, subset


def every_pose(plan: Plan, lines: np.ndarray, fractions: tuple[float, ...]) -> list[Samples]:
    """Every scan pose of the lines ``lines`` (L,) bool of ``plan`` (numbered as ``line_samples``
    numbers them), at the planned standoff and at the larger ones of ``fractions`` (the repairs'
    standoffs, :func:`~workbench.robot.line_reach.standoff_variants`), each as :class:`Samples`
    of those lines only (both scanner orientations)."""
    every = line_samples(plan, max(2, len(plan.path.kind)))  # as many samples as poses: each pose once
    return standoff_variants(plan, subset(every, lines), fractions)


def tool_blocked_everywhere(variants: list[Samples], cell: Cell, world, stride: int = 1) -> np.ndarray:
    """(L,) of the lines of ``variants`` (:func:`every_pose`): in every variant and both scanner
    orientations some pose's tool (scanner, bracket, cable) meets the part
    (``world.tool_clear_of_part``, at the world's part pose; the answer is the same at any).

    A line stops being tested at the first orientation and variant found clear. ``stride`` > 1
    tests every ``stride``-th pose only (cheaper, may call a blocked line clear, never the reverse).
    """
    if not variants or variants[0].n_lines == 0:
        return np.zeros(0 if not variants else variants[0].n_lines, dtype=bool)
    T_sf = invert_pose(np.asarray(cell.T_flange_scanner, dtype=float))
    T_bp = np.asarray(world._T_base_part, dtype=float)
    L = variants[0].n_lines
    blocked = np.ones(L, dtype=bool)
    for i in range(L):
        for v in variants:
            n = len(v.line)
            rows = np.flatnonzero(v.line == i)[:: max(1, int(stride))]
            if any(_clear(world, T_bp @ v.T[rows + flip * n] @ T_sf) for flip in (0, 1)):
                blocked[i] = False
                break
    return blocked


def _clear(world, F: np.ndarray, first: int = 16) -> bool:
    """Every flange pose of ``F`` (n, 4, 4) keeps the tool clear of the part; a spread of
    ``first`` poses is tested first, so a blocked orientation usually ends early."""
    order = np.r_[np.linspace(0, len(F) - 1, min(first, len(F))).round().astype(int), np.arange(len(F))]
    seen = np.zeros(len(F), dtype=bool)
    for part in (order[:first], order[first:]):
        part = part[~seen[part]]
        seen[part] = True
        if len(part) and not world.tool_clear_of_part(F[part]).all():
            return False
    return True


def dense_reach(T_base_part: np.ndarray, riser_mm: float, variants: list[Samples], cell: Cell, robot: RobotModel,
                check: Callable[[], None], boxes: dict | None = None) -> np.ndarray:  # fmt: skip
    """(L,) of the lines of ``variants``: at placement ``T_base_part`` (4, 4) on the riser
    ``riser_mm``, in some variant and one orientation every pose has an arm configuration inside
    the joint limits and no tool point inside the table or the riser (``boxes``:
    :func:`~workbench.robot.riser.part_frame_box` per riser height)."""
    if not variants or variants[0].n_lines == 0:
        return np.zeros(0 if not variants else variants[0].n_lines, dtype=bool)
    T = np.asarray(T_base_part, dtype=float)[None]
    h = np.array([float(riser_mm)])
    return np.logical_or.reduce([reach_matrices(T, v, cell, robot, check, h, boxes)[1][0] for v in variants])


def verified_offers(plan: Plan, left: np.ndarray, proven: dict[tuple, np.ndarray], fractions: tuple[float, ...],
                   cell: Cell, robot: RobotModel, check: Callable[[], None], boxes: dict | None = None,
                   weight: np.ndarray | None = None):  # fmt: skip
    """The ``refine`` of :func:`~workbench.robot.setups.more_setups`: a set-up's offers (placement
    key -> (``T_base_part``, lines (L,) bool found free at the sample poses)) checked on every
    pose before a set-up run is spent on them. An offered line stays where :func:`dense_reach`
    holds at that placement, or where the robot stages already exported it (``proven``: placement
    key -> (L,) bool, the full runs). ``left`` (L,) the lines still left after set-up 1 (every
    later offer is within it). Offers are checked best first (by the weights ``refine`` is given,
    else ``weight`` (L,), default one per line) until the best checked one is at least the next unchecked one's offer; only checked
    offers are returned. Returns ``(refine, stats)``; stats counts the placements checked
    (``dense_checked``)."""
    first = np.asarray(left, dtype=bool).copy()
    index = np.flatnonzero(first)
    variants = every_pose(plan, first, fractions) if first.any() else []
    reach_at: dict[tuple, np.ndarray] = {}
    stats = {"dense_checked": 0}
    w_first = np.ones(len(first)) if weight is None else np.asarray(weight, dtype=float)

    def ok_at(key: tuple, T: np.ndarray) -> np.ndarray:
        if key not in reach_at:
            out = np.zeros(len(first), dtype=bool)
            if len(index):
                out[index] = dense_reach(T, float(key[3]) if len(key) > 3 else 0.0, variants, cell, robot, check,
                                         boxes)  # fmt: skip
            reach_at[key] = out
            stats["dense_checked"] += 1
        return reach_at[key]

    def refine(offers: dict, weight_now: np.ndarray | None = None) -> dict:
        w = w_first if weight_now is None else np.asarray(weight_now, dtype=float)
        out: dict = {}
        best = 0.0
        for k in sorted(offers, key=lambda k: -float(w @ offers[k][1])):
            T, runs = offers[k]
            if not runs.any() or float(w @ runs) <= best:
                break
            sure = proven.get(k, np.zeros(len(runs), dtype=bool)) & runs
            runs = sure | (runs & ok_at(k, T))
            out[k] = (T, runs)
            best = max(best, float(w @ runs))
        return out

    return refine, stats
