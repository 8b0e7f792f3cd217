"""What the automatic placement costs and gains, per part (:func:`bench_placement`).

For each part: the default plan, then the placement ``workbench plan`` makes without
``--placement`` (:func:`~workbench.robot.placement.place_part`: the cell's placement when complete,
else the search). Reported: the search's total time, the time it adds beyond the robot stages at
the chosen placement (which a plan at a fixed placement runs too), the scan lines exported in any
set-up (the part moved between programs, :mod:`workbench.robot.setups`; of all lines, and of the
lines some placement on the table can run), the set-ups, the cycle time, and with ``coverage`` the
simulated coverage of the set-ups' programs together (in the part frame) against the coverage of
every planned scan pose (the ``--robot none`` plan), and against those of the lines some placement
can run (:func:`runnable_program`). The search time includes the set-ups; the placement column
names the riser set-up 1 stands on, the set-ups column every set-up's.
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


def runnable_program(plan: Plan, nowhere: set) -> SimpleNamespace:
    """:func:`planned_program` without the scan lines ``nowhere`` ((layer, line) keys: those no
    placement on the table can run, e.g. the scanner inside the part at every standoff)."""
    p = planned_program(plan)
    keep = p.exported & ~np.array([(int(a), int(b)) in nowhere for a, b in zip(p.layer, p.line, strict=True)],
                                  dtype=bool)  # fmt: skip
    return SimpleNamespace(**{**vars(p), "exported": keep, "trigger": p.trigger * keep})


def simulated_coverage(plan: Plan, program, more: tuple = ()) -> float:
    """Simulated coverage (fraction of the scannable area) of a program's exported scan poses, with
    ``more`` programs (further set-ups) their profiles together in the part frame."""
    from workbench.sim.coverage import measure_coverage
    from workbench.sim.scanner import LineScanner, RayCaster, simulate_program
    from workbench.sim.setups import union_coverage

    caster, scanner = RayCaster.of(plan.mesh), LineScanner.from_params(plan.params)
    programs = (program, *more)
    scans = [simulate_program(p, caster, scanner) for p in programs]
    if len(programs) > 1:
        return float(union_coverage(plan, scans, programs, caster).overall)
    return float(measure_coverage(plan, scans[0], program, caster=caster).overall)


#: The goals of issues 15 and 11 (2): search time (s), coverage gap to ``--robot none`` (points).
SEARCH_GOAL_S = 30.0
COVERAGE_GOAL_POINTS = 1.0


def bench_placement(parts: dict[str, object], cell=None, coverage: bool = True, settings=None,
                    method: str = "article") -> list[dict]:  # fmt: skip
    """One row per part of ``parts`` (name -> Part) with the figures of the module docstring
    (times s, placement mm / deg, coverage fractions) and the goals met."""
    from workbench.plan.alternatives import plan as make_plan
    from workbench.robot.cell import load_cell
    from workbench.robot.kinematics import RobotModel
    from workbench.robot.placement import PlacementSettings, auto_place
    from workbench.robot.setups import union_counts

    cell = cell if cell is not None else load_cell()
    robot = RobotModel.from_cell(cell)
    rows = []
    for name, part in parts.items():
        plan = make_plan(part, method=method)
        t0, c0 = time.perf_counter(), time.process_time()
        result = auto_place(plan, cell, robot, settings=settings or PlacementSettings())
        total, cpu = time.perf_counter() - t0, time.process_time() - c0
        c, p = result.choice, result.program
        verdict = result.stats.get("lines") or {}
        nowhere = len(verdict.get("no_placement", ()))
        union = union_counts(result.setups)
        row = {
            "part": name, "method": method, "searched": result.searched,
            "x_mm": c.x_mm, "y_mm": c.y_mm, "rz_deg": c.rz_deg, "riser_mm": c.riser_mm, "setups": len(result.setups),
            "setup_risers_mm": [u.riser_mm for u in result.setups],
            "setup_runs": int(result.stats.get("setup_runs", 0)), "setup_cpu_s": float(result.stats.get("setup_cpu_s", 0.0)),
            "lines": int(p.counts["lines"]), "lines_exported": union["lines_exported"],
            "lines_exported_setup_1": int(p.counts["lines_exported"]),
            "lines_no_placement": nowhere, "lines_reachable_somewhere": int(p.counts["lines"]) - nowhere,
            "lines_other_placement": len(verdict.get("other_placement", ())),
            "lines_not_settled": len(verdict.get("not_settled", ())),
            "lines_any_run": result.lines_any,
            "lines_free_any_sampled": result.stats.get("lines_free_any_sampled"),
            "robot_runs": sum(1 for x in result.candidates if x.lines_exported is not None),
            "search_s": total, "search_cpu_s": cpu, "added_s": result.added_s, "chosen_robot_s": c.robot_s,
            "cycle_s": sum(float(u.program.timing["cycle_s"]) for u in result.setups), "area_exported_fraction": c.area_exported_fraction,
            "unreachable": int(p.counts["unreachable"]), "colliding": int(p.counts["colliding"]),
        }  # fmt: skip
        row["lines_goal_met"] = row["lines_exported"] >= row["lines_reachable_somewhere"]
        row["time_goal_met"] = total <= SEARCH_GOAL_S
        row["wall_bounded"] = list(result.stats.get("wall_bounded", ()))  # steps the wall-clock limit cut short
        if coverage:
            row["coverage"] = simulated_coverage(plan, p, tuple(u.program for u in result.setups[1:]))
            row["coverage_planned"] = simulated_coverage(plan, planned_program(plan))
            row["coverage_gap_points"] = 100.0 * (row["coverage_planned"] - row["coverage"])
            row["coverage_goal_met"] = row["coverage_gap_points"] <= COVERAGE_GOAL_POINTS
            keys = {(int(x["layer"]), int(x["line"])) for x in verdict.get("no_placement", ())}
            row["coverage_runnable"] = simulated_coverage(plan, runnable_program(plan, keys)) if keys else row[
                "coverage_planned"]  # fmt: skip
        rows.append(row)
    return rows


def _met(ok: bool | None) -> str:
    return "" if ok is None else ("met" if ok else "NOT met")


def bench_placement_lines(rows: list[dict]) -> list[str]:
    """A markdown table of :func:`bench_placement`'s rows, the goals marked met / NOT met."""
    out = [
        f"Goals: every scan line some placement on the table can run is exported; the exported program's "
        f"simulated coverage within {COVERAGE_GOAL_POINTS:g} point of the `--robot none` plan's; the search within "
        f"{SEARCH_GOAL_S:g} s. Lines: exported in any set-up / some placement runs (all lines less those no "
        "placement on the table can run, each with its reason in plan.json) / all; set-ups: the placements the "
        "operator moves the part between (set-up 1 is the placement shown, with the riser it stands on; the lines it "
        "exports and the riser of each set-up in brackets, 0 = the table top); "
        "'other' runs only at a placement no set-up uses, 'unsettled' collided wherever the search's budget tested "
        "it. Coverage: of every set-up's program together. Search s includes the set-ups; added s: the search "
        "beyond the robot stages at set-up 1 (which a fixed placement runs too); 'wall-bounded': the search's "
        "wall-clock limit cut steps short on a busy machine (the best found by then); cycle s: of every set-up, summed. "
        "'--robot none, runnable lines': the planned poses without the lines no placement can run (what the "
        "placement can reach at best; the rest of the gap is the plan's: e.g. the scanner inside the part).",
        "",
        "| part | method | placement | lines exported / runnable / all | set-ups (set-up 1 lines) | other / unsettled "
        "| lines goal | search s (CPU s) | added s | cycle s | coverage | --robot none | gap (points) "
        "| --robot none, runnable lines | coverage goal | time goal |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        where = (f"x {r['x_mm']:.0f}, y {r['y_mm']:.0f}, {r['rz_deg']:g} deg, "
                 + (f"{r['riser_mm']:g} mm riser" if r.get("riser_mm") else "on the table") + ("" if r["searched"] else " (cell)"))
        risers = "/".join(f"{h:g}" for h in r.get("setup_risers_mm", ()))
        cov = (f"{100 * r['coverage']:.1f}% | {100 * r['coverage_planned']:.1f}% | {r['coverage_gap_points']:.1f} "
               f"| {100 * r.get('coverage_runnable', r['coverage_planned']):.1f}%" if "coverage" in r else " | | | ")  # fmt: skip
        out.append(
            f"| {r['part']} | {r['method']} | {where} | {r['lines_exported']} / {r['lines_reachable_somewhere']} / "
            f"{r['lines']} | {r['setups']} ({r['lines_exported_setup_1']}; risers {risers} mm) "
            f"| {r['lines_other_placement']} / {r['lines_not_settled']} | {_met(r['lines_goal_met'])} "
            f"| {r['search_s']:.1f} ({r['search_cpu_s']:.1f}{'; wall-bounded' if r.get('wall_bounded') else ''}) | {r['added_s']:.1f} | {r['cycle_s']:.1f} | {cov} "
            f"| {_met(r.get('coverage_goal_met'))} | {_met(r['time_goal_met'])} |"
        )
    out.append("")
    for key, goal in (("lines_goal_met", "every scan line some placement on the table can run is exported"),
                      ("coverage_goal_met", f"simulated coverage within {COVERAGE_GOAL_POINTS:g} point of "
                                            "`--robot none`"),
                      ("time_goal_met", f"the search within {SEARCH_GOAL_S:g} s")):  # fmt: skip
        done = [r[key] for r in rows if key in r]
        mark = "not measured" if not done else ("met" if all(done) else "NOT met")
        out.append(f"- Goal: {goal}: on {sum(done)} of {len(done)} part plans; {mark}.")
    return out


def placement_section(quick: bool, methods: tuple[str, ...] = ("article", "views")) -> list[str]:
    """The bench's placement section: every machined part and benchmark part (quick: one benchmark
    part, the article's planner), each planner of ``methods``, at the default cell."""
    from workbench.catalog import BENCHMARK_NAMES, embedded_part
    from workbench.machined import MACHINED_PARTS

    names = ("rotary",) if quick else (*MACHINED_PARTS, *BENCHMARK_NAMES)
    rows = []
    for method in methods[:1] if quick else methods:
        rows += bench_placement({n: embedded_part(n) for n in names}, method=method)
    return ["", "## Automatic placement (default cell, `workbench plan` without `--placement`)", "",
            *bench_placement_lines(rows)]  # fmt: skip
