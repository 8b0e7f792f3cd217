"""The console summary of a plan: lines of text from the plan.json document (:mod:`workbench.export.report`),
printed by ``workbench plan``."""

from __future__ import annotations


def _count(n: int, noun: str) -> str:
    """``1 region``, ``2 regions``."""
    return f"{n} {noun}{'' if n == 1 else 's'}"


def summary_lines(report: dict) -> list[str]:
    """The short human summary of a plan.json document (its ``part``, ``totals``, ``method``, ``timings_ms``)."""
    part, totals, method = report["part"], report["totals"], report["method"]
    lines = [
        f"{part['name']}: {part['facets']} facets ({part['refined_facets']} after refinement), "
        f"{part['excluded_facets']} input facets excluded as fixture-facing, extents {' x '.join(f'{e:.0f}' for e in part['extents_mm'])} mm",
        f"theta_max {method['theta_max_deg']:.1f} deg -> {_count(totals['regions'], 'region')}, "
        f"{_count(totals['layers'], 'layer')}, {_count(totals['lines'], 'line')}, "
        f"{_count(totals['viewpoints'], 'viewpoint')}",
        f"scan {totals['scan_length_mm']:.0f} mm + transit {totals['transit_length_mm']:.0f} mm = path "
        f"{totals['path_length_mm']:.0f} mm; scan time {totals['scan_time_s']:.1f} s at {totals['scan_speed_mm_s']:g} mm/s",
        f"planned in {report['timings_ms']['total']:.0f} ms",
    ]
    choice = method.get("region_choice") or {}
    if choice.get("dropped_regions"):
        reasons: dict[str, int] = {}
        for d in choice["dropped"]:
            reasons[d["reason"]] = reasons.get(d["reason"], 0) + 1
        said = ", ".join(f"{n} {r}" for r, n in reasons.items())
        lines.insert(2, f"region choice: {choice['dropped_regions']} of {choice['source_regions']} regions left out ({said})")
    housing = report.get("housing") or {}
    if housing.get("lines_left_out"):  # lines no robot can run: the scanner body would be in the part
        lines.insert(2, f"left out: {_count(housing['lines_left_out'], 'scan line')} where the scanner housing "
                        "meets the part (no robot can run them)")
    if "views" in report:  # the views planner: its coverage and what it cannot scan
        from workbench.plan.views import summary_line

        lines.append(summary_line(report["views"]))
    if report.get("faces"):  # a STEP/IGES part: its faces, hole walls and blends
        from workbench.export.faces import faces_summary_lines

        lines += faces_summary_lines(report["faces"])
    lines += [f"warning: {w}" for w in part["warnings"]]
    return lines


def robot_summary_lines(report: dict) -> list[str]:
    """The robot part of the summary: reach, collisions, cycle time, path updates and problems (ten each)."""
    robot, timing = report["robot"], report["timing"]
    lines = placement_lines(report["placement"]) if report.get("placement") else []
    several = len((report.get("placement") or {}).get("setups") or []) > 1
    lines += [
        f"{'set-up 1: ' if several else ''}robot {robot['name']}: {100 * robot['reachable_fraction']:.1f}% of poses reached, "
        f"{robot['unreachable']} unreachable, {robot['colliding']} colliding",
        f"cycle time {timing['cycle_s']:.1f} s (scan {timing['scan_s']:.1f} s + moves {timing['transit_s']:.1f} s)",
    ]
    scanning = robot.get("scanning")
    if scanning and scanning["run_in_mm"] > 0:
        short = scanning["run_ins_shortened"]
        lines.append(f"scan lines run {scanning['run_in_mm']:.1f} mm in and out off the part (constant "
                     f"{scanning['scan_speed_mm_s']:g} mm/s over it){f'; {short} run-in/out(s) shortened' if short else ''}; "
                     f"trigger lag {scanning['trigger_lag_ms']:g} ms made up for in the RAPID")  # fmt: skip
    if robot["reachable_fraction"] == 0:
        lines.append("the part is out of the robot's reach at this placement: move it (--placement) or the robot")
    lines += [f"path update: {u}" for u in robot["updates"][:10]]
    if len(robot["updates"]) > 10:
        lines.append(f"... and {len(robot['updates']) - 10} more path updates (plan.json)")
    lines += [f"problem: {p}" for p in robot["problems"][:10]]
    if len(robot["problems"]) > 10:
        lines.append(f"... and {len(robot['problems']) - 10} more problems (plan.json)")
    return lines


#: What to try when a program leaves something out (printed after :func:`left_out_lines`). Helpers
#: that add a remedy (another CLI option) add its line here.
WHAT_TO_TRY: tuple[str, ...] = (
    "move the part: --placement x,y,z,rx,ry,rz (mm, deg; `workbench locate` measures it) or in the browser's "
    "placement controls",
    "--placement auto (searches the table for a placement that reaches every line)",
    "another --theta-t (a larger one gives fewer, broader scan orientations; a smaller one steeper views)",
    "--method views (one set of lines per scanner orientation across holes and pockets: machined parts)",
    "another robot or cell (--robot, --cell), or --fill-gaps for what the lines miss",
)


def left_out_lines(report: dict) -> list[str]:
    """What the program of a plan.json document leaves out, one line each; [] when it is complete.

    Left out: scan lines not exported (unreachable, colliding or occluded), poses not exported, and with
    ``--fill-gaps`` a final coverage below its target. A plan without a robot program leaves out nothing.
    ``workbench plan`` prints these with :data:`WHAT_TO_TRY` and exits with
    :data:`workbench.errors.EXIT_INCOMPLETE`.
    """
    lines: list[str] = []
    robot = report.get("robot")
    union = (report.get("placement") or {}).get("setups_exported")
    if robot is not None and union is not None and union["setups"] > 1:  # lines exported in any set-up
        left = union["lines"] - union["lines_exported"]
        if left:
            nowhere = min(left, len(no_placement_lines(report)))
            but = f"; {nowhere} of them no placement on the table can run (placement.lines.no_placement)" if nowhere else ""
            lines.append(f"left out: {left} of {union['lines']} scan lines in all {union['setups']} set-ups "
                         f"(unreachable, colliding or occluded{but})")  # fmt: skip
        if union["scan_poses_exported"] < union["scan_poses"]:
            lines.append(f"left out: {union['scan_poses'] - union['scan_poses_exported']} of {union['scan_poses']} "
                         "scan poses in all set-ups")  # fmt: skip
        if lines:
            lines.append("which and why: plan.json placement.lines (the lines no set-up exports, and why)")
    elif robot is not None:
        c = robot["counts"]
        left = c["lines"] - c["lines_exported"]
        if left:
            # Lines no placement can run still count as left out (exit 3): the program is incomplete.
            nowhere = min(left, len(no_placement_lines(report)))
            but = f"; {nowhere} of them no placement on the table can run (placement.lines.no_placement)" if nowhere else ""
            lines.append(f"left out: {left} of {c['lines']} scan lines (unreachable, colliding or occluded{but})")
        runs_dropped = c.get("run_poses", 0) - c.get("run_poses_exported", 0)  # reported as path updates
        if c["exported"] < c["poses"] - runs_dropped:
            lines.append(f"left out: {c['poses'] - runs_dropped - c['exported']} of {c['poses'] - runs_dropped} poses")
        if lines:
            lines.append("which and why: the problem lines above, all of them in plan.json (robot.problems, "
                         "robot.unreachable_lines)")
    gaps = report.get("fill_gaps")
    if gaps is not None and not gaps["reached"]:
        lines.append(
            f"coverage {100 * gaps['final_coverage']:.2f}% is below the target {100 * gaps['target']:g}% "
            f"({gaps['stopped']})"
        )
    return lines


def no_placement_lines(report: dict) -> list[dict]:
    """The scan lines no placement on the table can run, with the reason of each (the placement
    search's ``placement.lines.no_placement``, or that of the automatic placement searched beside a
    user placement); [] when no search ran."""
    placement = report.get("placement") or {}
    verdict = placement.get("lines") or (placement.get("automatic") or {}).get("lines") or {}
    return list(verdict.get("no_placement", ()))


def incomplete_summary(report: dict) -> list[str]:
    """:func:`left_out_lines` followed by :data:`WHAT_TO_TRY`; [] when the program is complete."""
    left = left_out_lines(report)
    searched = (report.get("placement") or {}).get("mode") == "auto"
    views = (report.get("method") or {}).get("planner") == "views"
    tries = [t for t in WHAT_TO_TRY if not (searched and t.startswith("--placement auto"))
             and not (views and t.startswith("--method views"))]  # fmt: skip
    return [*left, *(f"try: {t}" for t in tries)] if left else []


def placement_lines(placement: dict) -> list[str]:
    """Where the part was put and why (the ``placement`` record of plan.json)."""
    riser = float(placement.get("riser_mm") or 0.0)
    where = (f"x {placement['x_mm']:.0f}, y {placement['y_mm']:.0f}, z {placement['z_mm']:.0f} mm, "
             f"rotated {placement['rz_deg']:g} deg about Z" + (f", on the {riser:g} mm riser" if riser > 0 else ""))  # fmt: skip
    mode = {"auto": "placed automatically", "cell": "cell-file placement", "user": "placement as given"}
    lines = [f"part {mode.get(placement['mode'], placement['mode'])}: {where}"]
    if placement["mode"] != "user":
        c = placement["chosen"]
        lines.append(f"why: {placement['reason']}")
        lines.append(f"reach score: {c['lines_exported']} of {c['lines']} scan lines, "
                     f"{100 * (c['area_exported_fraction'] or 0):.1f}% of the area to scan; cycle {c['cycle_s']:.1f} s; "
                     f"placement search {placement['search_s']:.1f} s")  # fmt: skip
    elif placement.get("advice"):
        lines.append(f"placement: {placement['advice']}")
    nowhere = no_placement_lines({"placement": placement})
    if nowhere:
        lines.append(f"{len(nowhere)} scan line(s) no placement on the table can run (left out, and "
                     "not counted against this placement):")  # fmt: skip
        lines += [f"  {r['where']}: {r['reason']}" for r in nowhere[:10]]
        if len(nowhere) > 10:
            lines.append(f"  ... and {len(nowhere) - 10} more (plan.json placement.lines.no_placement)")
    verdict = placement.get("lines") or {}
    lines += setups_lines(placement)
    other = verdict.get("other_placement") or []
    if other:
        ups = "; ".join(f"x {u['x_mm']:.0f}, y {u['y_mm']:.0f} mm, rotated {u['rz_deg']:g} deg"
                        + (f", on the {u['riser_mm']:g} mm riser" if u.get("riser_mm") else "") + f": +{u['more_lines']}"
                        for u in verdict.get("set_ups", ()))  # fmt: skip
        lines.append(f"{len(other)} scan line(s) run only at another placement"
                     + (f"; further set-ups (the part moved, another program each): {ups}" if ups else ""))
    return lines


def setups_lines(placement: dict) -> list[str]:
    """How many runnable scan lines the set-ups of the ``placement`` record of plan.json export, then
    one indented line per set-up (where the part is, its lines, its cycle); [] for one set-up."""
    setups = placement.get("setups") or []
    if len(setups) < 2:
        return []
    u = placement["setups_exported"]
    runnable = u["lines"] - len(no_placement_lines({"placement": placement}))
    done = min(u["lines_exported"], runnable)
    what = f"all {runnable}" if done >= runnable else f"{done} of {runnable}"
    return [f"{what} runnable scan lines exported in {len(setups)} set-ups (the operator moves the part "
            "between them: see plan.json placement.setups)",
            *(f"  set-up {x['number']}: {x['label']}, {x['lines_count']} scan lines, cycle {x['cycle_s']:.1f} s"
              for x in setups)]  # fmt: skip
