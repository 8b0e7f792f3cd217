"""The console summary of a plan: lines of text from the plan.json document (:mod:`workbench.export.report`),
printed by ``workbench plan``."""

from __future__ import annotations


def summary_lines(report: dict) -> list[str]:
    """The short human summary of a plan.json document (its ``part``, ``totals``, ``method``, ``timings_ms``)."""
    part, totals, method = report["part"], report["totals"], report["method"]
    lines = [
        f"{part['name']}: {part['facets']} facets ({part['refined_facets']} after refinement), "
        f"{part['excluded_facets']} input facets excluded as fixture-facing, extents {' x '.join(f'{e:.0f}' for e in part['extents_mm'])} mm",
        f"theta_max {method['theta_max_deg']:.1f} deg -> {totals['regions']} regions, {totals['layers']} layers, "
        f"{totals['lines']} lines, {totals['viewpoints']} viewpoints",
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
    if "views" in report:  # the views planner: its coverage and what it cannot scan
        from workbench.plan.views import summary_line

        lines.append(summary_line(report["views"]))
    lines += [f"warning: {w}" for w in part["warnings"]]
    return lines


def robot_summary_lines(report: dict) -> list[str]:
    """The robot part of the summary: reach, collisions, cycle time, path updates and problems (ten each)."""
    robot, timing = report["robot"], report["timing"]
    lines = [
        f"robot {robot['name']}: {100 * robot['reachable_fraction']:.1f}% of poses reached, "
        f"{robot['unreachable']} unreachable, {robot['colliding']} colliding",
        f"cycle time {timing['cycle_s']:.1f} s (scan {timing['scan_s']:.1f} s + moves {timing['transit_s']:.1f} s)",
    ]
    if robot["reachable_fraction"] == 0:
        lines.append("the part is out of the robot's reach at this placement: move it (--placement) or the robot")
    lines += [f"path update: {u}" for u in robot["updates"][:10]]
    if len(robot["updates"]) > 10:
        lines.append(f"... and {len(robot['updates']) - 10} more path updates (plan.json)")
    lines += [f"problem: {p}" for p in robot["problems"][:10]]
    if len(robot["problems"]) > 10:
        lines.append(f"... and {len(robot['problems']) - 10} more problems (plan.json)")
    return lines
