"""The text of the workbench's panels (no viser): functions of data returning markdown strings."""

from __future__ import annotations

from typing import Any

import numpy as np

from workbench.export.report import excluded_part_facets, plan_totals
from workbench.part import Part
from workbench.plan.pipeline import Plan
from workbench.robot.cell import Cell
from workbench.ui import draw
from workbench.ui.cellscene import Placement
from workbench.ui.session import PartRef
from workbench.ui.state import RobotResult, SimResult
from workbench.ui.timeline import RobotPose

ROBOT_NOT_RUN = "reachability, collisions and cycle time: robot stages off"
ROBOT_RUNNING = "robot stages running..."
#: How many problems and path updates the summary lists (all are in the Robot folder and plan.json).
SUMMARY_PROBLEMS = 4
ROBOT_INFO_ITEMS = 12
LEGEND_ENTRIES = 24


def fmt_mm(v: float) -> str:
    """A length in mm: no decimals from 10 mm up, two below."""
    return f"{v:,.0f} mm" if abs(v) >= 10 else f"{v:.2f} mm"


def _swatch(colour: Any) -> str:
    return f'<span style="color:{draw.hex_colour(colour)}">&#9632;</span>'


def status_text(
    plan: Plan | None, *, pending: bool, error: str | None, error_newer: bool, robot_busy: bool,
    robot_result: RobotResult | None, sim_busy: bool, publish_ms: float, cancelled: bool = False,
) -> str:
    """The status line: planning, refused (with the reason) or cancelled, or the plan's timings and the waves."""
    if pending:
        return "**Status:** planning..."
    if error_newer:
        shown = "showing the last good plan" if plan is not None else "no plan yet"
        if cancelled:
            return f"**Status: planning cancelled.** {error if plan is not None else 'no plan yet; change a setting to plan'}"
        return f"**Status: cannot plan.** {error} *({shown})*"
    if plan is None:
        return "**Status:** starting..."
    cached = ", ".join(plan.cached) if plan.cached else "none"
    text = (
        f"**Status:** planned in {plan.timings_ms['total']:.0f} ms (cached: {cached}); "
        f"scene sent in {publish_ms:.0f} ms"
    )
    if robot_busy:
        text += f"; {ROBOT_RUNNING}"
    elif robot_result is not None:
        text += f"; robot stages {robot_result.elapsed_s:.2f} s"
    if sim_busy:
        text += "; simulating the scan..."
    return text


def part_info_text(part: Part, ref: PartRef, scan_width_mm: float = 100.0, reach_mm: float | None = None) -> str:
    """The part's name, origin, facet count, extents (mm), its B-rep faces (STEP/IGES) and reading warnings."""
    ext = " x ".join(f"{e:.0f}" for e in part.extents_mm)
    brep = part.brep
    units = "" if ref.kind == "benchmark" else ", " + (part.units if brep is not None else ref.units)
    lines = [f"**{part.name}** ({ref.kind}{units}): {part.facet_count:,} facets, {ext} mm"]
    if brep is not None:
        from workbench.cad.faces import FACE_TYPES

        kinds, counts = np.unique(np.asarray(brep.types)[np.unique(np.asarray(brep.face_id))], return_counts=True)
        by_type = ", ".join(f"{n} {FACE_TYPES[k]}" for k, n in zip(kinds, counts, strict=True))
        lines.append(f"- {brep.source_format}: unit {(brep.file_unit or part.units).lower()} from the file (the "
                     f"Units choice applies to mesh files); {int(counts.sum())} B-rep faces ({by_type}), shown "
                     "by Display: Colour the part by B-rep face type")  # fmt: skip
    lines += [f"- {w}" for w in part.report.warnings]
    hint = "" if brep is not None else units_hint(part.extents_mm, scan_width_mm, reach_mm)
    if hint:
        lines.append(f"- **units?** {hint}")
    return "\n".join(lines)


def units_hint(extents_mm: Any, scan_width_mm: float, reach_mm: float | None) -> str:
    """A sentence when the part is smaller than the scan width or larger than the robot's reach
    (often a file in m or inches read as mm), else ""."""
    size = float(max(extents_mm))
    if size < scan_width_mm:
        return (f"the part is {size:.3g} mm across, less than the scan width {scan_width_mm:g} mm: "
                "is the file in m, cm or inches? Choose its unit under Units and upload it again")
    if reach_mm is not None and size > reach_mm:
        return (f"the part is {size:,.0f} mm across, more than the robot's reach ({reach_mm:,.0f} mm): "
                "is the file in µm or 0.1 mm? Choose its unit under Units and upload it again")
    return ""


def placement_info_text(placement: Placement, default: Placement, cell: Cell) -> str:
    """Where the part frame is in the robot base frame, against the cell's default."""
    where = "the cell's default" if placement.values() == default.values() else f"cell default: {default.label()}"
    return (
        f"Part frame in the robot base frame: {placement.label()} ({where}). "
        f"{cell.name}; table {' x '.join(f'{v:.0f}' for v in cell.table_size_mm)} mm. "
        "A change re-runs the robot stages only."
    )


def summary_text(
    plan: Plan, note: str, *, robot_enabled: bool, robot_result: RobotResult | None, sim: SimResult | None,
    setups: list[str] | tuple[str, ...] = (), shown_setup: int = 0,
) -> str:
    """The plan summary: parameters, a table of totals (with the robot's and the simulation's when
    known), problems and warnings. ``robot_result``/``sim`` are those of ``plan`` (None: not yet) and
    of the set-up shown (index ``shown_setup``); ``setups`` are the command line's set-up lines
    (:func:`workbench.export.summary.setups_lines`; empty for one set-up)."""
    t = plan_totals(plan)
    p = plan.params
    seg = plan.segmentation
    rows = [
        ("part", f"{plan.part.name} ({plan.part.facet_count:,} facets, {plan.mesh.facet_count:,} refined; "
                 f"{int(excluded_part_facets(plan).sum()):,} of the part's facets excluded as fixture-facing)"),
        ("method", plan.method),
        ("theta_max", f"{seg.theta_max_deg:.1f} deg"),
        ("regions", f"{t['regions']}" + (f" ({plan.choice.dropped} left out by the region choice)"
                                          if plan.choice is not None and plan.choice.dropped else "")),
        ("layers", f"{t['layers']}"),
        ("lines", f"{t['lines']}"),
        ("viewpoints", f"{t['viewpoints']:,}"),
        ("scan length", fmt_mm(t["scan_length_mm"])),
        ("path length", f"{fmt_mm(t['path_length_mm'])} (transit {fmt_mm(t['transit_length_mm'])})"),
        ("scan time", f"{t['scan_time_s']:.1f} s at {t['scan_speed_mm_s']:g} mm/s"),
    ]
    warnings = list(plan.part.report.warnings)
    if note:
        warnings.append(note)
    problems: list[str] = []
    if not robot_enabled:
        warnings.append(ROBOT_NOT_RUN)
    elif robot_result is None:
        rows += [("reached", ROBOT_RUNNING), ("cycle time", ROBOT_RUNNING)]
    elif robot_result.program is None:
        rows += [("reached", "robot stages failed"), ("cycle time", "-")]
        warnings.append(f"robot stages failed: {robot_result.error}")
    else:
        prog = robot_result.program
        c, tm = prog.counts, prog.timing
        rows += [
            ("reached", f"{100.0 * prog.reachable_fraction:.1f}% of {c['poses']:,} poses ({c['unreachable']:,} unreachable)"),
            ("collisions", f"{c['colliding_poses']:,} poses, {c['colliding_moves']:,} moves"),
            ("cycle time", f"{tm['cycle_s']:.1f} s (scan {tm['scan_s']:.1f} s + moves {tm['transit_s']:.1f} s)"),
            ("path updates", f"{len(prog.updates)}"),
            ("lines exported", f"{c['lines_exported']} of {c['lines']}"
                               + (f" (set-up {shown_setup + 1} of {len(robot_result.setups)})" if setups else "")),
        ]
        if prog.reachable_fraction == 0.0:
            problems.append("the part is out of the robot's reach at this placement: move it (Placement)")
        problems += list(prog.unreachable[:SUMMARY_PROBLEMS])
        if len(prog.unreachable) > SUMMARY_PROBLEMS:
            problems.append(f"... and {len(prog.unreachable) - SUMMARY_PROBLEMS} more (Robot folder, plan.json)")
        warnings += list(prog.warnings)
    if sim is not None and sim.coverage is not None:
        every = f", all {len(sim.setup_rows)} set-ups together" if sim.setup_rows else ""
        rows.append(("coverage", f"{100.0 * sim.coverage.overall:.1f}% of the scannable area (simulated scan{every})"))
    elif sim is not None:
        rows.append(("coverage", f"simulation failed: {sim.error}"))
    elif robot_enabled:
        rows.append(("coverage", "not simulated (Simulation: Simulate scan)"))
    md = [
        f"theta_T {p.theta_t_deg:g} deg, w {p.scan_width_mm:g} mm, h {p.depth_of_field_mm:g} mm, "
        f"H {p.standoff_mm:g} mm, step {p.step_mm:g} mm, {p.rate_hz:g} Hz",
        "",
        "| | |",
        "|---|---|",
    ]
    md += [f"| {k} | {v} |" for k, v in rows]
    if setups:
        md += ["", "**Set-ups**", ""] + [f"- {setups_bullet(line, shown_setup)}" for line in setups]
    if problems:
        md += ["", "**Problems**", ""] + [f"- {w}" for w in problems]
    md += ["", "**Warnings**", ""] + ([f"- {w}" for w in warnings] if warnings else ["- none"])
    return "\n".join(md)


def setups_bullet(line: str, shown_setup: int) -> str:
    """A line of :func:`workbench.export.summary.setups_lines` as a bullet; the set-up shown in bold."""
    line = line.strip()
    return f"**{line}** (shown)" if line.startswith(f"set-up {shown_setup + 1}:") else line


def setup_option(number: int, label: str, lines: int) -> str:
    """The set-up selector's option of a set-up: ``set-up 2: x 1600, y 0 mm, rotated 90 deg (17 lines)``."""
    return f"set-up {number}: {label} ({lines} line{'' if lines == 1 else 's'})"


def robot_info_text(
    cell: Cell, joint_names: tuple[str, ...] | list[str], *, robot_note: str, robot_enabled: bool,
    result: RobotResult | None,
) -> str:
    """The Robot folder: the cell, then the robot wave's statistics, path updates and problems."""
    head = [
        f"**{cell.name}** with {cell.scanner_name or 'the scanner'}; tool frame {cell.tool_frame}; "
        f"joints {', '.join(joint_names)}",
    ]
    if robot_note:
        head.append(f"*{robot_note}*")
    if not robot_enabled:
        return "\n\n".join([*head, f"*{ROBOT_NOT_RUN}*"])
    if result is None:
        return "\n\n".join([*head, f"*{ROBOT_RUNNING}*"])
    if result.program is None:
        return "\n\n".join([*head, f"robot stages failed: {result.error}"])
    prog = result.program
    st = prog.stats
    md = [
        *head,
        f"Placement: {result.placement.label()}. Robot stages {result.elapsed_s:.2f} s "
        f"(IK {st.get('ik_poses', 0):,} poses in {st.get('ik_s', 0.0):.2f} s, "
        f"{st.get('collision_checks', 0):,} collision checks in {st.get('collision_s', 0.0):.2f} s).",
        f"Near a singularity: {prog.counts['near_singular']:,} poses; near a joint limit: "
        f"{prog.counts['near_limit']:,}; lines reversed {prog.counts['lines_reversed']}, standoff changed "
        f"{prog.counts['lines_standoff_changed']}, detours {prog.counts['detours']}.",
        f"Timing: {prog.timing['acceleration_assumption']}.",
    ]
    for title, items in (("Path updates", prog.updates), ("Problems", prog.unreachable)):
        if items:
            lines = [f"- {u}" for u in items[:ROBOT_INFO_ITEMS]]
            if len(items) > ROBOT_INFO_ITEMS:
                lines.append(f"- ... and {len(items) - ROBOT_INFO_ITEMS} more (plan.json)")
            md.append(f"**{title}**\n\n" + "\n".join(lines))
    return "\n\n".join(md)


#: The legend's heading per colour mode.
LEGEND_HEADINGS = {"region": "region", "layer": "layer", "face": "B-rep face type", "coverage": "coverage"}


def legend_text(mesh: draw.ColouredMesh, mode: str) -> str:
    """The colour legend of the part mesh (by ``mode``: region, layer, face or coverage) and the fixed colours."""
    rows = [f"**Colours by {LEGEND_HEADINGS.get(mode, mode)}**", ""]
    entries = [f"{_swatch(c)} {label}" for label, c in mesh.legend[:LEGEND_ENTRIES]]
    if len(mesh.legend) > LEGEND_ENTRIES:
        entries.append(f"... and {len(mesh.legend) - LEGEND_ENTRIES} more (the palette repeats)")
    fixed = [] if mode == "face" else [  # by face type every face shows its type, scanned or not
        (draw.EXCLUDED_GREY, "not scanned: fixture-facing, or left out by the region choice"),
    ]
    fixed += [
        (draw.MOVE_COLOUR, "approach/retract/transit (dashed)"),
        (draw.VIEWPOINT_COLOUR, "viewpoints"),
        (draw.LASER_COLOUR, "laser fan; pale: depth-of-field window"),
        (draw.HIGHLIGHT_COLOUR, "current line and region"),
        (draw.PROBLEM_COLOUR, "unreachable or colliding poses (crosses; with set-ups, the lines no other set-up runs)"),
    ]
    entries.append("Region axes, layer rectangles, scan lines and viewpoints take their region's (or layer's) "
                   "colour; scan lines are drawn bold, moves thin and dashed.")
    entries += [f"{_swatch(c)} {label}" for c, label in fixed]
    rows.append("<br>".join(entries))
    if mesh.note:
        rows += ["", f"*{mesh.note}*"]
    return "\n".join(rows)


def sim_info_text(result: SimResult | None, running: bool) -> str:
    """The Simulation folder: running, not simulated, failed, or the coverage by reason (mm²) and the cloud."""
    if running:
        return "*simulating the scan...*"
    if result is None:
        return ("*not simulated*: **Simulate scan** casts the laser of every exported scan pose of the robot "
                "program against the part (a new plan or placement clears the view)")
    if result.coverage is None:
        return f"**simulation failed:** {result.error}"
    from workbench.sim.coverage import REASONS

    cov = result.coverage
    rows = [
        f"**Coverage {100.0 * cov.overall:.1f}%** of the scannable area "
        f"({cov.measured_area_mm2:,.0f} of {cov.scannable_area_mm2:,.0f} mm²); {result.profiles:,} profiles "
        f"simulated in {result.elapsed_s:.1f} s.",
        "",
        "<br>".join(
            [f"{_swatch(draw.COVERAGE_COLOURS['measured'])} measured: {cov.measured_area_mm2:,.0f} mm²"]
            + [f"{_swatch(draw.COVERAGE_COLOURS[k])} not measured, {k.replace('_', ' ')}: "
               f"{cov.by_reason_mm2.get(k, 0.0):,.0f} mm²" for k in REASONS[1:]]
            + [f"{_swatch(draw.EXCLUDED_GREY)} not scannable (excluded)"]
        ),
        "",
        "A facet shows as measured when at least half of its area was; otherwise by the main reason "
        "of its unmeasured area.",
    ]
    if result.setup_rows:  # several set-ups: the coverage above is theirs together, as `workbench simulate`
        rows[0] = rows[0].replace("**Coverage ", f"**Coverage of all {len(result.setup_rows)} set-ups together ", 1)
        rows += ["", "<br>".join(f"set-up {u['number']}: {u['label']}, {u['lines_count']} scan lines, "
                                 f"{u['profiles']:,} profiles, coverage {100 * u['coverage']:.1f}% alone"
                                 for u in result.setup_rows)]  # fmt: skip
    if result.cloud is not None:
        shown = f"every {draw.ordinal(result.cloud_stride)} shown" if result.cloud_stride > 1 else "all shown"
        which = f" of set-up {result.setup + 1} (the set-up shown)" if result.setup_rows else ""
        rows += ["", f"Simulated cloud{which}: {result.cloud_points:,} points in the robot base frame ({shown})."]
    else:
        rows += ["", f"No simulated cloud: {result.cloud_note or 'no measured points'}."]
    return "\n".join(rows)


def accept_text(
    files: dict[str, str] | None, notes: list[str], *, planning: bool, refused: bool, robot_running: bool,
    cancelled: bool = False,
) -> str:
    """The acceptance line: the accepted files (``files``, with notes), or why there is nothing to accept."""
    if files is not None:
        text = "**accepted**: " + ", ".join(files)
        if notes:
            text += "<br>" + "<br>".join(f"note: {n}" for n in notes)
        return text
    if planning:
        return "*planning...*"
    if refused and cancelled:
        return "*cannot accept: planning was cancelled, so the plan shown is not that of the current settings*"
    if refused:
        return "*cannot accept: the current settings cannot be planned (the last good plan is shown)*"
    if robot_running:
        return f"*{ROBOT_RUNNING} accept when they finish*"
    return "*not accepted*: check the plan, then accept it"


def pose_text(pose: Any, region: int, t: float, duration_s: float, *, held: bool, robot_running: bool) -> str:
    """The animation line: where on the path time ``t`` (s) is, and whether the robot reaches it."""
    where = f"line {pose.line}" if pose.kind == "scan" else pose.kind
    text = f"{where} · layer {pose.layer} (region {region}) · {float(t):.1f} of {duration_s:.1f} s"
    if held and isinstance(pose, RobotPose) and pose.q is None:
        text += " · **unreachable: no pose of the program is reachable; the robot stays where it is**"
    elif held:
        text += " · **unreachable: the robot holds its last reachable configuration**"
    elif robot_running:
        text += f" · {ROBOT_RUNNING} (scanner only)"
    return text


# ------------------------------------------------------------------------------------------ plots

#: The plots' titles when there is nothing to plot yet.
COVERAGE_PLOT_EMPTY = "Coverage per region: simulate the scan to see it"
CYCLE_PLOT_EMPTY = "Cycle time: waiting for the robot stages"
CYCLE_PLOT_NO_ROBOT = "Cycle time: no robot (--robot none), so no cycle time"


def coverage_plot(plan: Plan | None, result: SimResult | None) -> tuple[tuple[np.ndarray, np.ndarray], str]:
    """((region ids, measured %), title) of the coverage-per-region plot (empty arrays: none yet)."""
    cov = None if result is None else result.coverage
    if plan is None or cov is None or not cov.per_region:
        return (np.zeros(0), np.zeros(0)), COVERAGE_PLOT_EMPTY
    x = np.array([float(r["region"]) for r in cov.per_region])
    y = np.array([100.0 * float(r["fraction"]) for r in cov.per_region])
    worst = int(np.argmin(y))
    return (x, y), (f"Coverage per region (%): {100 * cov.overall:.1f}% overall; lowest region "
                    f"{int(x[worst])} at {y[worst]:.1f}%")


def cycle_plot(result: RobotResult | None, robot_enabled: bool = True) -> tuple[tuple[np.ndarray, np.ndarray], str]:
    """((part index, seconds), title) of the cycle-time breakdown plot: scan, moves between lines,
    line ends, from home (``RobotProgram.timing["breakdown_s"]``, as in plan.json)."""
    program = None if result is None else result.program
    parts = None if program is None else program.timing.get("breakdown_s")
    if not parts:
        return (np.zeros(0), np.zeros(0)), CYCLE_PLOT_EMPTY if robot_enabled else CYCLE_PLOT_NO_ROBOT
    values = np.array([float(v) for v in parts.values()])
    title = "Cycle time (s): " + ", ".join(f"{k} {v:.1f}" for k, v in parts.items())
    return (np.arange(len(values), dtype=float), values), title
