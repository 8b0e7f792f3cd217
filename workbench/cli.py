"""Command line: ``workbench plan | serve | record | bench | simulate | compare | calibrate | locate``.

Exit codes (:data:`workbench.errors.EXIT_CODES`): 0 complete, 2 bad input (the message on stderr,
no traceback), 1 an internal error, 3 a program that leaves out scan lines or poses or misses the
coverage target (the files are written; the summary says what and what to try).
Every command's ``--help`` shows each option's default and unit (:class:`HelpFormatter`).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from workbench.bench import SECTIONS as BENCH_SECTIONS
from workbench.catalog import DEFAULT_PART, resolve_part
from workbench.errors import (
    EXIT_BAD_INPUT,
    EXIT_CODES,
    EXIT_INCOMPLETE,
    EXIT_INTERNAL_ERROR,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_RAPID_CHECK,
    ParameterError,
    WorkbenchError,
)
from workbench.export.summary import incomplete_summary, left_out_lines, robot_summary_lines, summary_lines
from workbench.frames import UNIT_TO_MM
from workbench.params import ScanParams
from workbench.plan.alternatives import DEFAULT_METHOD, METHODS
from workbench.progress import listening, terminal_progress
from workbench.sim.commands import add_commands as add_sim_commands

if TYPE_CHECKING:  # the robot libraries load only when a command needs them
    from workbench.robot.cell import Cell

#: The bench's output folder when neither --out nor --write-docs is given (git-ignored).
BENCH_OUT = "bench-out"


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Appends "(default: X)" to every option's help unless the help already says its default;
    flags (store_true) and defaults of None are left to the help text (tests/test_readme.py checks
    that every option with a value says its default)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "default" in text.lower() or action.nargs == 0 or action.default in (None, argparse.SUPPRESS):
            return text
        return super()._get_help_string(action)


class WorkbenchParser(argparse.ArgumentParser):
    """An ArgumentParser whose help (and every sub-command's: they are made with this class too)
    uses :class:`HelpFormatter`."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)


def _add_part_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("part", nargs="?", default=None, help=f"mesh or STEP/IGES file, or an embedded part name (default {DEFAULT_PART})")
    p.add_argument("--units", choices=sorted(UNIT_TO_MM), default="mm", help="length unit of the file")
    p.add_argument("--scale", type=float, default=1.0, help="extra scale factor applied after the units")
    p.add_argument("--tolerance", type=float, default=None, metavar="MM",
                   help="STEP/IGES: chordal tolerance of the tessellation (default min(step, width/200))")  # fmt: skip
    p.add_argument("--solid", default=None, metavar="NAME|INDEX",
                   help="STEP/IGES: plan only this solid (default: every solid of the file, together)")  # fmt: skip


def _add_robot_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--robot",
        default="irb6640",
        metavar="irb6640|URDF|none",
        help="irb6640 (the cell file's robot), a URDF path (CSV export only, the cell's scanner, table and "
        "placement), or none (no robot stages)",
    )
    p.add_argument("--tool-frame", default="tool0", help="flange frame of a --robot URDF")
    p.add_argument("--cell", default=None, metavar="CELL.yaml|NAME",
                   help="cell file (YAML; keys in docs/cell.md), or a shipped cell: abb_irb6640_185_280 (real link "
                   "shapes) or abb_irb6640_180_255 (the 2.55 m arm, links as boxes and cylinders) (default: abb_irb6640_185_280)")  # fmt: skip


def _add_scan_args(p: argparse.ArgumentParser) -> None:
    d = ScanParams()
    p.add_argument("--theta-t", type=float, metavar="DEG", default=d.theta_t_deg, help="direction-angle threshold, deg")
    p.add_argument("--width", type=float, metavar="MM", default=d.scan_width_mm, help="scan line width w, mm")
    p.add_argument("--standoff", type=float, metavar="MM", default=d.standoff_mm, help="best distance H, mm")
    p.add_argument("--depth", type=float, metavar="MM", default=d.depth_of_field_mm, help="depth of field h, mm")
    p.add_argument("--step", type=float, metavar="MM", default=d.step_mm, help="scan step between profiles, mm")
    p.add_argument("--rate", type=float, metavar="HZ", default=d.rate_hz, help="profile rate, Hz")
    p.add_argument("--clearance", type=float, metavar="MM", default=d.clearance_mm, help="approach/retract clearance, mm")
    p.add_argument("--scan-all", action="store_true", help="also scan facets facing the fixture (down)")
    p.add_argument("--min-region-mm2", type=float, metavar="MM2", default=d.min_region_mm2,
                   help="leave out regions smaller than this area, mm^2 (default 0: every region)")
    p.add_argument("--skip-facets", type=_facet_list, default=(), metavar="I,J,...",
                   help="leave out the regions holding these input facets (indices of the mesh file)")
    p.add_argument("--only-facets", type=_facet_list, default=(), metavar="I,J,...",
                   help="scan only the regions holding these input facets")


def params_from_args(args: argparse.Namespace) -> ScanParams:
    """The ScanParams of the parsed scan options (mm, deg, Hz), with the scanner housing of ``--cell``
    (the planner keeps that box off the part; the shipped scanner's needs no entry)."""
    from workbench.plan.housing import housing_numbers_for

    housing = housing_numbers_for(cell_from_args(args).scanner_housing) if getattr(args, "cell", None) else ()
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
        scanner_housing=housing,
    )


def _facet_list(text: str) -> tuple[int, ...]:
    """"3,17,40" -> (3, 17, 40); argparse turns the ValueError into a usage message."""
    return tuple(int(t) for t in text.replace(" ", "").split(",") if t)


def cell_from_args(args: argparse.Namespace) -> Cell:
    """The Cell of ``--cell`` (default: the shipped IRB 6640 cell) with ``--robot URDF --tool-frame``
    applied; the same for ``plan`` and ``serve``."""
    from workbench.robot.cell import cell_for_urdf, load_cell

    cell = load_cell(args.cell) if args.cell else load_cell()
    if args.robot not in ("irb6640", "default", "none"):
        cell = cell_for_urdf(args.robot, args.tool_frame, base=cell)
    lag = getattr(args, "trigger_lag_ms", None)
    if lag is not None:
        if not (math.isfinite(lag) and 0.0 <= lag <= 500.0):
            raise ParameterError(f"--trigger-lag-ms must be within 0..500 ms, got {lag:g}")
        cell = cell.replace(trigger_lag_ms=float(lag))
    return cell


def robot_program(plan, args: argparse.Namespace):
    """(cell, program, placement, setups) of the robot stages for ``--robot`` (default: the IRB 6640
    cell) at ``--placement`` (default: automatic, see :func:`~workbench.robot.placement.place_part`);
    all None for ``--robot none``. ``placement`` is the plan.json record of where and why; ``setups``
    the set-ups (set-up 1 runs ``program``; more when the part is moved for the lines it leaves out)."""
    if args.robot == "none":
        return None, None, None, None
    from workbench.robot.placement import place_part

    cell = cell_from_args(args)
    program, placement, setups = place_part(plan, cell, args.placement)
    return cell.replace(riser_mm=program.riser_mm), program, placement, setups  # the cell as set-up 1 stands


def plan_on_terminal(part, params: ScanParams, method: str):
    """``plan(part, params, method)`` with the planner's checkpoints (workbench.progress) drawn as a
    bar on stderr while it is a terminal; none otherwise (logs and pipes stay clean)."""
    from workbench.plan.alternatives import plan as make_plan

    with terminal_progress() as bar:
        with listening(bar) if bar.active else contextlib.nullcontext():
            return make_plan(part, params, method)


def cmd_plan(args: argparse.Namespace) -> int:
    """``workbench plan``: plan, robot stages, optional gap filling, write the files, print the summary;
    EXIT_INCOMPLETE when the program leaves something out (:func:`workbench.export.summary.left_out_lines`)."""
    from workbench.export.outputs import program_files, write_program_files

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
    plan = plan_on_terminal(part, params, args.method)
    out_dir = Path(args.out) if args.out else Path("out") / part.name
    cell, program, placement, setups = robot_program(plan, args)
    if args.skip_unreachable and program is not None:
        from workbench.robot.problems import out_of_reach_facets

        far = out_of_reach_facets(plan, program, setups or ())  # what no set-up reaches
        if far:  # leave those regions out (recorded as skip_facets in plan.json) and run again
            print(f"skipping {len(far)} region(s) out of reach of the robot")
            params = ScanParams(**{**params.as_dict(), "skip_facets": params.skip_facets + far})
            plan = plan_on_terminal(part, params, args.method)
            cell, program, placement, setups = robot_program(plan, args)
    gap_report = None
    if args.fill_gaps:
        from workbench.sim.gaps import fill_gaps_for_cli

        with terminal_progress() as progress:  # gaps: what no set-up measures; the grown plan's set-ups
            plan, program, gap_report, grown = fill_gaps_for_cli(plan, program, cell, args.coverage_target / 100.0,
                                                                 progress=progress, setups=setups)  # fmt: skip
        setups = grown if setups is not None else None
    files, notes = program_files(plan, program, fill_gaps=gap_report, placement=placement, setups=setups)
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
    return program_exit_code(files, program, report, setups)


def program_exit_code(files: dict[str, str], program, report: dict, setups=None) -> int:
    """EXIT_OK; EXIT_RAPID_CHECK when our RAPID check finds anything in the written modules;
    EXIT_INCOMPLETE when the program leaves something out (:func:`workbench.export.summary.left_out_lines`:
    scan lines, poses, coverage below the target), after printing what and what to try."""
    modules = {name: text for name, text in files.items() if name.endswith(".mod")}
    if program is not None and modules:
        from workbench.export.rapid_check import check_rapid

        problems = check_rapid(modules, program, setups=setups if setups is not None and len(setups) > 1 else None)
        if problems:
            for p in problems[:20]:
                print(f"workbench: RAPID check: {p}", file=sys.stderr)
            print(f"workbench: error: our RAPID check found {len(problems)} problem(s) in the modules written; "
                  "do not load them (report it)", file=sys.stderr)  # fmt: skip
            return EXIT_RAPID_CHECK
    incomplete = incomplete_summary(report)
    for line in incomplete:
        print(line)
    if incomplete:
        print(f"workbench: incomplete program: {'; '.join(left_out_lines(report))} (exit code {EXIT_INCOMPLETE})",
              file=sys.stderr)  # fmt: skip
        return EXIT_INCOMPLETE
    return EXIT_OK


def cmd_serve(args: argparse.Namespace) -> int:
    """``workbench serve``: start the browser workbench."""
    from workbench.ui.app import serve

    serve(args.part, host=args.host, port=args.port, units=args.units, present=args.present,
          cell=cell_from_args(args), robot=args.robot != "none")  # fmt: skip
    return EXIT_OK


def cmd_record(args: argparse.Namespace) -> int:
    """``workbench record``: plan, robot stages, simulate, and write the offline demo (one HTML file)."""
    from workbench.ui.record import check_demo_path, record_cli

    check_demo_path(args.out)
    part = resolve_part(args.part, units=args.units, scale=args.scale)
    plan = plan_on_terminal(part, params_from_args(args), args.method)
    cell, program, _, _ = robot_program(plan, args)
    print(record_cli(plan, program, cell, args.out, simulate=not args.no_simulate))
    return EXIT_OK


def bench_out_dir(args: argparse.Namespace) -> Path:
    """The bench's output folder: ``--out DIR``, docs/ with ``--write-docs``, else :data:`BENCH_OUT`."""
    if args.write_docs and args.out is not None:
        raise ParameterError("--write-docs writes into docs/: drop --out, or drop --write-docs to write into --out")
    return Path("docs") if args.write_docs else Path(args.out or BENCH_OUT)


def cmd_bench(args: argparse.Namespace) -> int:
    """``workbench bench``: run the benchmark and write its report (benchmarks.md and the plots) into
    ``--out`` (default bench-out/), or into docs/ with ``--write-docs``."""
    from workbench.bench.report import run_bench
    from workbench.catalog import real_meshes_dir

    out_dir = bench_out_dir(args)
    with terminal_progress() as progress:
        run_bench(quick=args.quick, out=out_dir / "benchmarks.md", real_meshes=real_meshes_dir(args.real_meshes),
                  progress=progress, only=tuple(n.strip() for n in args.only.split(",") if n.strip()))
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    """The ``workbench`` argument parser with every command."""
    parser = WorkbenchParser(
        prog="workbench",
        description="Scan paths for a robot-carried 2-D laser scanner. Lengths in mm, angles in degrees.",
        epilog="exit codes: " + "; ".join(f"{code} {text}" for code, text in EXIT_CODES.items()),
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("plan", help="plan a part headless and write plan.json and program.csv")
    _add_part_args(p)
    _add_scan_args(p)
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default out/PARTNAME)")
    _add_robot_args(p)
    p.add_argument("--placement", default=None, metavar="X,Y,Z,RX,RY,RZ|auto",
                   help="part placement x,y,z,rx,ry,rz (mm, deg) in the robot base frame, or auto (search the "
                   "table); default: the cell's placement when it reaches every scan line, else auto")  # fmt: skip
    p.add_argument("--method", choices=METHODS, default=DEFAULT_METHOD,
                   help=f"planner (default {DEFAULT_METHOD}): views (views across patches, coverage-driven "
                   "completion), article (the article's method), article-rect (lines along the minimum rectangle, "
                   "as the article), article-unordered (no transit ordering), kmeans or box (baselines, see "
                   "docs/benchmarks.md)")  # fmt: skip
    p.add_argument("--fill-gaps", action="store_true",
                   help="simulate the program and add short lines over unmeasured areas until --coverage-target")  # fmt: skip
    p.add_argument("--skip-unreachable", action="store_true",
                   help="leave out every region with a scan pose the robot cannot reach, then plan again")
    p.add_argument("--coverage-target", type=float, default=99.5, metavar="PCT", help="coverage goal of --fill-gaps, %% (default 99.5)")
    p.add_argument("--trigger-lag-ms", type=float, default=None, metavar="MS",
                   help="the scanner's trigger lag the RAPID trigger distances make up for (default: the cell's "
                   "scanner.trigger_lag_ms, else 0)")  # fmt: skip
    p.set_defaults(func=cmd_plan)

    s = sub.add_parser("serve", help="start the browser workbench (default: the embedded airfoil)")
    s.add_argument("part", nargs="?", default=None, help=f"mesh file, or an embedded part name (default {DEFAULT_PART})")
    s.add_argument("--units", choices=sorted(UNIT_TO_MM), default="mm", help="length unit of the file")
    _add_robot_args(s)
    s.add_argument("--host", default="127.0.0.1", help="interface to listen on (default 127.0.0.1: this machine "
                   "only; 0.0.0.0 every interface)")  # fmt: skip
    s.add_argument("--port", type=int, default=8080, help="port (default 8080; the next free one if taken)")
    s.add_argument("--present", action="store_true",
                   help="presenter mode: the first tab (or the one with the printed key) controls the plan, "
                   "every other tab follows read-only (default: every tab shares and changes one state)")  # fmt: skip
    s.set_defaults(func=cmd_serve)

    r = sub.add_parser("record", help="write an offline demo: one HTML file that plays the plan in the cell")
    _add_part_args(r)
    _add_scan_args(r)
    r.add_argument("--out", default="demo.html", metavar="FILE.html", help="the HTML file to write (default demo.html)")
    r.add_argument("--method", choices=METHODS, default=DEFAULT_METHOD, help=f"planner (default {DEFAULT_METHOD})")
    _add_robot_args(r)
    r.add_argument("--placement", default=None, metavar="X,Y,Z,RX,RY,RZ", help="part placement x,y,z,rx,ry,rz "
                   "(mm, deg) in the robot base frame (default: the cell file's)")  # fmt: skip
    r.add_argument("--no-simulate", action="store_true", help="leave out the simulated cloud and the coverage")
    r.set_defaults(func=cmd_record)

    b = sub.add_parser("bench", help=f"run the benchmark and write benchmarks.md and its plots into {BENCH_OUT}/")
    b.add_argument("--quick", action="store_true", help="a subset that runs in under a minute")
    b.add_argument("--out", default=None, metavar="DIR", help=f"output folder (default {BENCH_OUT}/)")
    b.add_argument("--write-docs", action="store_true",
                   help="write docs/benchmarks.md and its plots (the committed report) instead of --out")  # fmt: skip
    b.add_argument("--real-meshes", default=None, metavar="DIR",
                   help="folder of real meshes to plan too (default $WORKBENCH_REAL_MESHES, else shared/parts-real "
                   "beside the checkout if it exists)")  # fmt: skip
    b.add_argument("--only", default="", metavar="SECTION,...",
                   help="run only these sections and replace them in the report already there (sections: "
                   f"{', '.join(BENCH_SECTIONS)})")  # fmt: skip
    b.set_defaults(func=cmd_bench)

    add_sim_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one command; the exit code (:data:`workbench.errors.EXIT_CODES`)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except WorkbenchError as exc:
        print(f"workbench: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"workbench: {args.command} interrupted (Ctrl+C) before it finished", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:
        if args.debug:
            raise
        print(
            f"workbench: internal error: {type(exc).__name__}: {exc} (run with --debug for the traceback "
            "and report it)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL_ERROR


if __name__ == "__main__":
    sys.exit(main())
