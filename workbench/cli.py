"""Command line: ``workbench plan | serve | record | bench | simulate | compare | calibrate | locate``.

Exit codes: 0 success, 2 bad input (the message on stderr, no traceback), 1 an internal error.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from workbench.catalog import DEFAULT_PART, resolve_part
from workbench.errors import ParameterError, WorkbenchError
from workbench.export.summary import robot_summary_lines, summary_lines
from workbench.frames import UNIT_TO_MM
from workbench.params import ScanParams
from workbench.plan.alternatives import METHODS
from workbench.progress import terminal_progress
from workbench.sim.commands import add_commands as add_sim_commands


def _add_part_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("part", nargs="?", default=None, help=f"mesh or STEP/IGES file, or an embedded part name (default {DEFAULT_PART})")
    p.add_argument("--units", choices=sorted(UNIT_TO_MM), default="mm", help="length unit of the file (default mm)")
    p.add_argument("--scale", type=float, default=1.0, help="extra scale factor applied after the units")
    p.add_argument("--tolerance", type=float, default=None, metavar="MM",
                   help="STEP/IGES: chordal tolerance of the tessellation (default min(step, width/200))")  # fmt: skip
    p.add_argument("--solid", default=None, metavar="NAME|INDEX",
                   help="STEP/IGES: plan only this solid (default: every solid of the file, together)")  # fmt: skip


def _add_scan_args(p: argparse.ArgumentParser) -> None:
    d = ScanParams()
    p.add_argument("--theta-t", type=float, default=d.theta_t_deg, help="direction-angle threshold, deg")
    p.add_argument("--width", type=float, default=d.scan_width_mm, help="scan line width w, mm")
    p.add_argument("--standoff", type=float, default=d.standoff_mm, help="best distance H, mm")
    p.add_argument("--depth", type=float, default=d.depth_of_field_mm, help="depth of field h, mm")
    p.add_argument("--step", type=float, default=d.step_mm, help="scan step between profiles, mm")
    p.add_argument("--rate", type=float, default=d.rate_hz, help="profile rate, Hz")
    p.add_argument("--clearance", type=float, default=d.clearance_mm, help="approach/retract clearance, mm")
    p.add_argument("--scan-all", action="store_true", help="also scan facets facing the fixture (down)")
    p.add_argument("--min-region-mm2", type=float, default=d.min_region_mm2,
                   help="leave out regions smaller than this area, mm^2 (default 0: every region)")
    p.add_argument("--skip-facets", type=_facet_list, default=(), metavar="I,J,...",
                   help="leave out the regions holding these input facets (indices of the mesh file)")
    p.add_argument("--only-facets", type=_facet_list, default=(), metavar="I,J,...",
                   help="scan only the regions holding these input facets")


def params_from_args(args: argparse.Namespace) -> ScanParams:
    """The ScanParams of the parsed scan options (mm, deg, Hz)."""
    return ScanParams(
        theta_t_deg=args.theta_t,
        scan_width_mm=args.width,
        depth_of_field_mm=args.depth,
        standoff_mm=args.standoff,
        step_mm=args.step,
        rate_hz=args.rate,
        scan_all=args.scan_all,
        clearance_mm=args.clearance,
        min_region_mm2=args.min_region_mm2,
        skip_facets=args.skip_facets,
        only_facets=args.only_facets,
    )


def _facet_list(text: str) -> tuple[int, ...]:
    """"3,17,40" -> (3, 17, 40); argparse turns the ValueError into a usage message."""
    return tuple(int(t) for t in text.replace(" ", "").split(",") if t)


def robot_program(plan, args: argparse.Namespace):
    """(cell, program) of the robot stages for ``--robot`` (default: the IRB 6640 cell);
    (None, None) for ``--robot none``."""
    if args.robot == "none":
        return None, None
    from workbench.robot.cell import cell_for_urdf, load_cell, placement_from_string
    from workbench.robot.program import run_robot_stages

    cell = load_cell(args.cell) if args.cell else load_cell()
    if args.robot not in ("irb6640", "default"):
        cell = cell_for_urdf(args.robot, args.tool_frame, base=cell)
    T_base_part = placement_from_string(args.placement) if args.placement else None
    with terminal_progress() as progress:
        return cell, run_robot_stages(plan, cell, T_base_part=T_base_part, progress=progress)


def cmd_plan(args: argparse.Namespace) -> int:
    """``workbench plan``: plan, robot stages, optional gap filling, write the files, print the summary."""
    from workbench.export.outputs import program_files, write_program_files
    from workbench.plan.alternatives import plan as make_plan

    params = params_from_args(args)
    if args.skip_unreachable and args.robot == "none":
        raise ParameterError("--skip-unreachable needs the robot stages (drop --robot none)")
    if args.fill_gaps and args.robot == "none":
        raise ParameterError("--fill-gaps simulates the robot program: it needs a robot (drop --robot none)")
    if not 0.0 < args.coverage_target <= 100.0:
        raise ParameterError(f"--coverage-target {args.coverage_target} must be a percentage in (0, 100]")
    from workbench.cad.reader import default_tolerance_mm

    tolerance = default_tolerance_mm(params.scan_width_mm, params.step_mm) if args.tolerance is None else args.tolerance
    part = resolve_part(args.part, units=args.units, scale=args.scale, tolerance_mm=tolerance, solid=args.solid)
    if part.brep is not None and args.units != "mm":
        print(f"note: --units {args.units} ignored: {part.name} states its unit ({part.brep.file_unit})")
    plan = make_plan(part, params, args.method)
    out_dir = Path(args.out) if args.out else Path("out") / part.name
    cell, program = robot_program(plan, args)
    if args.skip_unreachable and program is not None:
        from workbench.robot.problems import out_of_reach_facets

        far = out_of_reach_facets(plan, program)
        if far:  # leave those regions out (recorded as skip_facets in plan.json) and run again
            print(f"skipping {len(far)} region(s) out of reach of the robot")
            params = ScanParams(**{**params.as_dict(), "skip_facets": params.skip_facets + far})
            plan = make_plan(part, params, args.method)
            cell, program = robot_program(plan, args)
    gap_report = None
    if args.fill_gaps:
        from workbench.sim.gaps import fill_gaps_for_cli

        with terminal_progress() as progress:
            plan, program, gap_report = fill_gaps_for_cli(plan, program, cell, args.coverage_target / 100.0,
                                                          progress=progress)
    files, notes = program_files(plan, program, fill_gaps=gap_report)
    written = write_program_files(files, out_dir)
    report = json.loads(files["plan.json"])
    for line in summary_lines(report):
        print(line)
    if program is not None:
        for line in robot_summary_lines(report):
            print(line)
    if gap_report is not None:
        print(
            f"gap filling: coverage {100 * gap_report['initial_coverage']:.2f}% -> "
            f"{100 * gap_report['final_coverage']:.2f}% in {len(gap_report['rounds'])} rounds "
            f"(target {args.coverage_target:g}%, {gap_report['stopped']})"
        )
    for note in notes:
        print(f"note: {note}")
    print("wrote " + ", ".join(str(p) for p in written))
    return program_exit_code(files, program)


#: ``workbench plan`` exit codes beyond 0 / 1 / 2: the program leaves out scan lines (the files
#: are written, the lines left out are listed); our RAPID check found problems in what was written.
EXIT_LINES_LEFT_OUT = 3
EXIT_RAPID_CHECK = 4


def program_exit_code(files: dict[str, str], program) -> int:
    """0, or EXIT_RAPID_CHECK when our RAPID check finds anything in the written modules, or
    EXIT_LINES_LEFT_OUT when the robot program leaves out scan lines; says what and what to try."""
    if program is None:
        return 0
    modules = {name: text for name, text in files.items() if name.endswith(".mod")}
    if modules:
        from workbench.export.rapid_check import check_rapid

        problems = check_rapid(modules, program)
        if problems:
            for p in problems[:20]:
                print(f"workbench: RAPID check: {p}", file=sys.stderr)
            print(f"workbench: error: our RAPID check found {len(problems)} problem(s) in the modules written; "
                  "do not load them (report it)", file=sys.stderr)  # fmt: skip
            return EXIT_RAPID_CHECK
    left = [r for r in program.unreachable_lines if not r.get("exported", False)]
    if left:
        where = ", ".join(f"region {r['region']} layer {r['layer']} line {r['line']}" for r in left[:8])
        print(
            f"workbench: incomplete program: {len(left)} of {program.counts['lines']} scan lines left out "
            f"({where}{' ...' if len(left) > 8 else ''}; reasons above and in plan.json). Try: move the part "
            "(--placement x,y,z,rx,ry,rz), --placement auto, or another theta_T (--theta-t)",
            file=sys.stderr,
        )
        return EXIT_LINES_LEFT_OUT
    return 0


def cmd_serve(args: argparse.Namespace) -> int:
    """``workbench serve``: start the browser workbench."""
    from workbench.ui.app import serve

    serve(args.part, host=args.host, port=args.port, units=args.units, present=args.present)
    return 0


def cmd_record(args: argparse.Namespace) -> int:
    """``workbench record``: plan, robot stages, simulate, and write the offline demo (one HTML file)."""
    from workbench.plan.alternatives import plan as make_plan
    from workbench.ui.record import check_demo_path, record_cli

    check_demo_path(args.out)
    part = resolve_part(args.part, units=args.units, scale=args.scale)
    plan = make_plan(part, params_from_args(args), args.method)
    cell, program = robot_program(plan, args)
    print(record_cli(plan, program, cell, args.out, simulate=not args.no_simulate))
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    """``workbench bench``: run the benchmark and write its report."""
    from workbench.bench.report import run_bench
    from workbench.catalog import real_meshes_dir

    with terminal_progress() as progress:
        run_bench(quick=args.quick, out=Path(args.out), real_meshes=real_meshes_dir(args.real_meshes),
                  progress=progress)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The ``workbench`` argument parser with every command."""
    parser = argparse.ArgumentParser(prog="workbench", description="Scan paths for a robot-carried 2-D laser scanner.")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("plan", help="plan a part headless and write plan.json and program.csv")
    _add_part_args(p)
    _add_scan_args(p)
    p.add_argument("--out", default=None, help="output folder (default out/PARTNAME)")
    p.add_argument(
        "--robot",
        default="irb6640",
        help="irb6640 (the default cell), a URDF path (CSV export only), or none (the core's outputs only)",
    )
    p.add_argument("--tool-frame", default="tool0", help="flange frame of a --robot URDF (default tool0)")
    p.add_argument(
        "--cell",
        default=None,
        help="cell file (YAML), or a bundled cell: abb_irb6640_185_280 (the default, real link shapes) or "
        "abb_irb6640_180_255 (the 2.55 m arm, links as boxes); see docs/cell.md",
    )
    p.add_argument("--placement", default=None, help="part placement x,y,z,rx,ry,rz (mm, deg) in the robot base frame")
    p.add_argument("--method", choices=METHODS, default="article",
                   help="planner: article (default), article-rect (lines along the minimum rectangle, as the "
                   "article), article-unordered (no transit ordering), kmeans or box (baselines, see docs/benchmarks.md)")  # fmt: skip
    p.add_argument("--fill-gaps", action="store_true",
                   help="simulate the program and add short lines over unmeasured areas until --coverage-target")  # fmt: skip
    p.add_argument("--skip-unreachable", action="store_true",
                   help="leave out every region with a scan pose the robot cannot reach, then plan again")
    p.add_argument("--coverage-target", type=float, default=99.5, help="coverage goal of --fill-gaps, %% (default 99.5)")
    p.set_defaults(func=cmd_plan)

    s = sub.add_parser("serve", help="start the browser workbench (default: the embedded airfoil)")
    s.add_argument("part", nargs="?", default=None, help=f"mesh file, or an embedded part name (default {DEFAULT_PART})")
    s.add_argument("--units", choices=sorted(UNIT_TO_MM), default="mm", help="length unit of the file (default mm)")
    s.add_argument("--host", default="127.0.0.1", help="interface to listen on (default 127.0.0.1: this machine only)")
    s.add_argument("--port", type=int, default=8080, help="port (default 8080; the next free one if taken)")
    s.add_argument("--present", action="store_true",
                   help="presenter mode: the first tab (or the one with the printed key) controls the plan, "
                   "every other tab follows read-only (default: every tab shares and changes one state)")  # fmt: skip
    s.set_defaults(func=cmd_serve)

    r = sub.add_parser("record", help="write an offline demo: one HTML file that plays the plan in the cell")
    _add_part_args(r)
    _add_scan_args(r)
    r.add_argument("--out", default="demo.html", help="the HTML file to write (default demo.html)")
    r.add_argument("--method", choices=METHODS, default="article", help="planner (default article)")
    r.add_argument("--robot", default="irb6640", help="irb6640 (the default cell), a URDF path, or none (scanner only)")
    r.add_argument("--tool-frame", default="tool0", help="flange frame of a --robot URDF (default tool0)")
    r.add_argument("--cell", default=None, help="cell file (YAML) instead of the default cell")
    r.add_argument("--placement", default=None, help="part placement x,y,z,rx,ry,rz (mm, deg) in the robot base frame")
    r.add_argument("--no-simulate", action="store_true", help="leave out the simulated cloud and the coverage")
    r.set_defaults(func=cmd_record)

    b = sub.add_parser("bench", help="run the benchmark and write docs/benchmarks.md")
    b.add_argument("--quick", action="store_true", help="a subset that runs in under a minute")
    b.add_argument("--out", default="docs/benchmarks.md", help="report file (default docs/benchmarks.md)")
    b.add_argument("--real-meshes", default=None, metavar="DIR",
                   help="folder of real meshes to plan too (default $WORKBENCH_REAL_MESHES, else shared/parts-real "
                   "beside the checkout if it exists)")  # fmt: skip
    b.set_defaults(func=cmd_bench)

    add_sim_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one command; the exit code (0 success, 2 bad input, 1 internal error, 130 interrupted;
    ``plan`` also 3 when scan lines are left out of the robot program, 4 when our RAPID check finds
    a problem in the modules it wrote)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except WorkbenchError as exc:
        print(f"workbench: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("workbench: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if args.debug:
            raise
        print(
            f"workbench: internal error: {type(exc).__name__}: {exc} (run with --debug for the traceback "
            "and report it)",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":
    sys.exit(main())
