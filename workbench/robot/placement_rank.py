"""How the placement search ranks its candidates (:mod:`workbench.robot.placement`): a robot stage
run's figures and the choice's order, the cheap scores' order, the spread pool of the collision
test, grid neighbours, the choice in words and what it would gain over a user's placement.
Lengths mm, angles deg."""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from workbench.robot.placement import PlacementCandidate, PlacementResult
    from workbench.robot.program import RobotProgram
    from workbench.robot.reach import Samples


def run_figures(program: RobotProgram, base: PlacementCandidate, elapsed: float, smp: Samples) -> PlacementCandidate:
    """``base`` with the figures of its robot stages (the area of ``smp``'s lines it exports)."""
    from workbench.robot.setups import exported_lines

    c = program.counts
    scan = max(int(c["scan_poses"]), 1)
    scan_exported = int((program.exported & (program.trigger == 1)).sum())
    done = exported_lines(program)
    area = sum(a for a, k in zip(smp.area, smp.keys, strict=True) if k in done) / max(float(smp.area.sum()), 1e-9)
    return dataclasses.replace(base, lines_exported=int(c["lines_exported"]), lines=int(c["lines"]),
                               scan_exported_fraction=scan_exported / scan, cycle_s=float(program.timing["cycle_s"]),
                               robot_s=elapsed, area_exported_fraction=area)  # fmt: skip


def full_key(c: PlacementCandidate) -> tuple:
    """Sort key of candidates with robot stages: every line first, then the most area scanned by
    the lines exported (more lines on walls and holes can cover less than a few on a face), the
    most lines, the lowest riser (none is the simplest set-up), the shortest cycle."""
    complete = c.lines is not None and c.lines_exported == c.lines
    return (not complete, -round(c.area_exported_fraction or 0.0, 4), -(c.lines_exported or 0), c.riser_mm,
            c.cycle_s or math.inf)  # fmt: skip


def cheap_key(c: PlacementCandidate, start: PlacementCandidate) -> tuple:
    """Sort key of the cheap scores: area of the collision-free lines, their number, then the same
    for reach (best first); ties go to the placement nearest ``start`` (position, then turn)."""
    turn = abs(((c.rz_deg - start.rz_deg + 180.0) % 360.0) - 180.0)
    return (-round(c.free_area if c.free_area is not None else -1.0, 9), -round(c.free_lines or 0.0, 9),
            -round(c.reach_area, 9), -round(c.reach_lines, 9), c.riser_mm,
            math.hypot(c.x_mm - start.x_mm, c.y_mm - start.y_mm), turn)  # fmt: skip


def diverse_pool(cands: list[PlacementCandidate], n: int, start: PlacementCandidate,
                  tolerance: float) -> list[PlacementCandidate]:  # fmt: skip
    """``n`` candidates for the collision score: among those whose reach score is within
    ``tolerance`` of the best, spread over the table and the rotations (farthest point first, from
    the best; 1 deg of turn counts as 3 mm, 1 mm of riser as 1 mm), then the next best by reach."""
    ranked = sorted(cands, key=lambda c: cheap_key(c, start))
    near = [c for c in ranked if c.reach_area >= ranked[0].reach_area - tolerance]
    xyr = np.array([(c.x_mm, c.y_mm, c.rz_deg, c.riser_mm) for c in near])
    pool = [0]
    gap = np.full(len(near), np.inf)
    while len(pool) < min(n, len(near)):
        turn = np.abs(((xyr[:, 2] - xyr[pool[-1], 2] + 180.0) % 360.0) - 180.0)
        gap = np.minimum(gap, np.hypot(*(xyr[:, :2] - xyr[pool[-1], :2]).T) + 3.0 * turn
                         + np.abs(xyr[:, 3] - xyr[pool[-1], 3]))  # fmt: skip
        gap[pool] = -1.0
        pool.append(int(np.argmax(gap)))
    chosen = [near[k] for k in pool]
    return chosen + [c for c in ranked if all(c is not d for d in chosen)][: n - len(chosen)]


def distinct(c: PlacementCandidate, done: list[PlacementCandidate], grid_mm: float) -> bool:
    """``c`` is not a grid neighbour (same rotation and riser, within one grid step) of a candidate run."""
    for d in done:
        same_turn = abs(((c.rz_deg - d.rz_deg + 180.0) % 360.0) - 180.0) < 1e-6 and c.riser_mm == d.riser_mm
        if same_turn and math.hypot(c.x_mm - d.x_mm, c.y_mm - d.y_mm) <= 1.01 * grid_mm:
            return False
    return True


def reason_words(chosen: PlacementCandidate, runs: list[PlacementCandidate], start: PlacementCandidate, n: int,
            verdicts: dict | None) -> str:  # fmt: skip
    """Why this placement, in words."""
    total = chosen.lines or 0
    what = (f"{n} placements on the table scored by a reach test of every scan line, the best "
            f"{len(runs)} run through the robot stages")  # fmt: skip
    if chosen.lines_exported == total:
        tied = [r for r in runs if r.lines_exported == total]
        why = f"it exports all {total} scan lines"
        if len(tied) > 1:
            why += f" with the shortest cycle of the {len(tied)} complete placements ({chosen.cycle_s:.1f} s)"
        else:
            why += f" (cycle {chosen.cycle_s:.1f} s)"
    else:
        why = (f"it exports {chosen.lines_exported} of {total} scan lines, "
               f"{100 * (chosen.area_exported_fraction or 0):.0f}% of the area to scan, the most of the {len(runs)} "
               f"placement(s) run through the robot stages")  # fmt: skip
        if verdicts is not None:
            why += (f"; {len(verdicts['no_placement'])} lines no placement on the table can run (placement.lines."
                    f"no_placement has the reason of each), {len(verdicts['other_placement'])} run only at another "
                    "placement")  # fmt: skip
    if chosen is start:
        return f"{what}: the current placement is kept, {why}"
    gain = (chosen.lines_exported or 0) - (start.lines_exported or 0) if start.lines_exported is not None else None
    vs = f" ({gain:+d} lines against the current placement)" if gain is not None else ""
    return f"{what}: {chosen.label}, {why}{vs}"


def advice(user: RobotProgram, result: PlacementResult, how: str = "drop --placement, or use --placement auto"
           ) -> str | None:  # fmt: skip
    """What the automatic placement would gain over a user placement whose program is partial (a
    sentence ending in ``how``), or None when the user's program exports every line or the search
    finds nothing better."""
    c = user.counts
    if c["lines_exported"] == c["lines"]:
        return None
    best, mine = result.choice, result.candidates[0]  # candidates[0]: the user's placement, run
    if best is mine or best.lines_exported is None:
        return None
    return (
        f"the program at this placement exports {c['lines_exported']} of {c['lines']} scan lines "
        f"({100 * (mine.area_exported_fraction or 0):.0f}% of the area to scan); the automatic placement "
        f"({best.label}) would export {best.lines_exported} ({100 * (best.area_exported_fraction or 0):.0f}%), "
        f"cycle {best.cycle_s:.1f} s: {how}"
    )
