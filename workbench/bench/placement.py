"""What the automatic placement costs and gains, per part (:func:`bench_placement`).

For each part: the default plan, then the placement ``workbench plan`` makes without
``--placement`` (:func:`~workbench.robot.placement.place_part`: the cell's placement when complete,
else the search). Reported: the search's total time, the time it adds beyond the robot stages at
the chosen placement (which a plan at a fixed placement runs too), the scan lines exported (of all
lines, of the lines exported at some placement the robot stages ran at, and of the lines whose
sampled poses are reachable and collision-free at some placement scored), the cycle time, and
with ``coverage`` the simulated coverage of the exported program against the coverage of every
planned scan pose (the ``--robot none`` plan).
"""

from __future__ import annotations

import time
from types import SimpleNamespace

import numpy as np

from workbench.plan.pipeline import Plan


def planned_program(plan: Plan) -> SimpleNamespace:
    """Every planned scan pose as an exported program (what ``--robot none`` describes), in the
    form the simulator and the coverage read: ``T_part_scanner`` (P, 4, 4) mm, ``kind``,
    ``layer``, ``line``, ``trigger``, ``exported``."""
    from workbench.frames import make_pose, matrix_from_quat_wxyz
    from workbench.robot.blocks import SCAN

    path = plan.path
    scan = np.asarray(path.kind) == SCAN
    return SimpleNamespace(
        T_part_scanner=make_pose(matrix_from_quat_wxyz(path.quat_wxyz), path.positions),
        kind=np.asarray(path.kind), layer=np.asarray(path.layer), line=np.asarray(path.line),
        trigger=scan.astype(np.int64), exported=scan.copy(),
    )  # fmt: skip


def simulated_coverage(plan: Plan, program) -> float:
    """Simulated coverage (fraction of the scannable area) of a program's exported scan poses."""
    from workbench.sim.coverage import measure_coverage
    from workbench.sim.scanner import LineScanner, RayCaster, simulate_program

    caster = RayCaster.of(plan.mesh)
    scan = simulate_program(program, caster, LineScanner.from_params(plan.params))
    return float(measure_coverage(plan, scan, program, caster=caster).overall)


def bench_placement(parts: dict[str, object], cell=None, coverage: bool = True, settings=None) -> list[dict]:
    """One row per part of ``parts`` (name -> Part) with the figures of the module docstring
    (times s, placement mm / deg, coverage fractions)."""
    from workbench.plan.alternatives import plan as make_plan
    from workbench.robot.cell import load_cell
    from workbench.robot.kinematics import RobotModel
    from workbench.robot.placement import PlacementSettings, auto_place

    cell = cell if cell is not None else load_cell()
    robot = RobotModel.from_cell(cell)
    rows = []
    for name, part in parts.items():
        plan = make_plan(part)
        t0 = time.perf_counter()
        result = auto_place(plan, cell, robot, settings=settings or PlacementSettings())
        total = time.perf_counter() - t0
        c, p = result.choice, result.program
        row = {
            "part": name, "searched": result.searched,
            "x_mm": c.x_mm, "y_mm": c.y_mm, "rz_deg": c.rz_deg,
            "lines": int(p.counts["lines"]), "lines_exported": int(p.counts["lines_exported"]),
            "lines_any_run": result.lines_any,
            "lines_free_any_sampled": result.stats.get("lines_free_any_sampled"),
            "robot_runs": sum(1 for x in result.candidates if x.lines_exported is not None),
            "search_s": total, "added_s": result.added_s, "chosen_robot_s": c.robot_s,
            "cycle_s": float(p.timing["cycle_s"]), "area_exported_fraction": c.area_exported_fraction,
            "unreachable": int(p.counts["unreachable"]), "colliding": int(p.counts["colliding"]),
        }  # fmt: skip
        if coverage:
            row["coverage"] = simulated_coverage(plan, p)
            row["coverage_planned"] = simulated_coverage(plan, planned_program(plan))
            row["coverage_gap_points"] = 100.0 * (row["coverage_planned"] - row["coverage"])
        rows.append(row)
    return rows


def bench_placement_lines(rows: list[dict]) -> list[str]:
    """A markdown table of :func:`bench_placement`'s rows."""
    out = [
        "| part | placement | lines exported / any run / all | search s | added s | cycle s | coverage | "
        "--robot none | gap (points) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        where = f"x {r['x_mm']:.0f}, y {r['y_mm']:.0f}, {r['rz_deg']:g} deg" + ("" if r["searched"] else " (cell)")
        cov = (f"{100 * r['coverage']:.1f}% | {100 * r['coverage_planned']:.1f}% | {r['coverage_gap_points']:.1f}"
               if "coverage" in r else " | | ")  # fmt: skip
        out.append(
            f"| {r['part']} | {where} | {r['lines_exported']} / {r['lines_any_run']} / {r['lines']} | "
            f"{r['search_s']:.1f} | {r['added_s']:.1f} | {r['cycle_s']:.1f} | {cov} |"
        )
    return out
