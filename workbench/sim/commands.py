"""Command-line commands of the simulation layer: ``simulate``, ``compare``, ``calibrate``, ``locate``.

``add_commands(subparsers)`` registers them on the ``workbench`` parser's subparsers; each command
function takes the argparse Namespace and returns an exit code, and raises WorkbenchError
subclasses for bad input (the CLI prints the message and exits with 2). Everything heavy is
imported inside the functions, so importing this module costs nothing.

``simulate DIR`` writes DIR/scan.ply (the cloud, robot base frame, mm, binary PLY) and
DIR/simulation.json (scanner, profiles, points, coverage, deviation, program, timings); on request
DIR/profiles.npz (``--profiles``: every profile as the sensor gives it, compressed) and
DIR/deviation.ply (``--deviation-map``: the deviation colour map, binary PLY). A file not asked for
is removed, so the folder never holds one of an earlier run.
``compare PART CLOUD`` takes a PLY, or a CSV / XYZ file; ``--map`` writes its colour map.

"""

from __future__ import annotations

import argparse
from typing import Any

from workbench.errors import WorkbenchError
from workbench.frames import UNIT_TO_MM
from workbench.progress import terminal_progress


class SimulationError(WorkbenchError):
    """A plan folder cannot be simulated (missing files, a plan that does not re-create)."""


def add_commands(subparsers: Any) -> None:
    """Register ``simulate``, ``compare``, ``calibrate`` and ``locate`` on ``subparsers``."""
    s = subparsers.add_parser(
        "simulate", help="simulate the scan of a planned program (DIR from `workbench plan`): cloud, coverage, deviation"
    )
    s.add_argument("dir", help="folder written by `workbench plan` (plan.json, program.csv)")
    s.add_argument("--noise-um", type=float, default=0.0, help="Gaussian noise on z_s, micrometres (default 0; the "
                   "article's scanner resolves 12)")  # fmt: skip
    s.add_argument("--fan-deg", type=float, default=None, help="full fan angle, deg (default 2 atan(w / 2H))")
    s.add_argument("--max-angle", type=float, default=None, help="direction-angle limit, deg (default the plan's theta_T)")
    s.add_argument("--angle-reference", choices=("axis", "ray"), default="axis",
                   help="direction angle between the facet normal and the scanner axis (the article's) or each ray")  # fmt: skip
    s.add_argument("--camera", default=None, metavar="X,Y,Z", help="camera position x,y,z in the scanner frame (mm) to model the "
                   "triangulation camera's occlusion (default off)")  # fmt: skip
    s.add_argument("--cell", default=None, help="cell file (YAML) the plan was made with (default: the one plan.json names)")
    s.add_argument("--seed", type=int, default=0, help="random seed of the noise and the samples")
    s.add_argument("--no-deviation", action="store_true", help="skip the ICP alignment and deviation")
    s.add_argument("--profiles", action="store_true",
                   help="also write DIR/profiles.npz: every profile (x_mm, z_mm in the scanner frame, status, "
                   "facet, program_row), compressed")  # fmt: skip
    s.add_argument("--deviation-map", action="store_true",
                   help="also write DIR/deviation.ply: the cloud's points coloured by their deviation from CAD")  # fmt: skip
    s.add_argument("--speed-override", type=float, default=None, help="also run the program in time at this factor "
                   "of the programmed speed (e.g. 0.9), with a 4 ms pose log and the profiles on the scanner's clock "
                   "(default: not run in time; 1.0 with --trigger-lag-ms)")  # fmt: skip
    s.add_argument("--trigger-lag-ms", type=float, default=None, help="also run the program in time with this lag "
                   "between the trigger output and the scanner (ms), and calibrate it (default: not run in time; 0 ms "
                   "with --speed-override)")  # fmt: skip
    s.set_defaults(func=cmd_simulate)

    c = subparsers.add_parser("compare", help="align a point cloud to the part (ICP) and report the deviation")
    c.add_argument("part", help="mesh file, or an embedded part name")
    c.add_argument("cloud", help="point cloud: .ply, or .csv with columns x_mm,y_mm,z_mm (or x,y,z)")
    c.add_argument("--units", choices=sorted(UNIT_TO_MM), default="mm", help="length unit of the part file")
    c.add_argument("--scale", type=float, default=1.0, help="extra scale factor of the part after the units")
    c.add_argument("--cloud-units", choices=sorted(UNIT_TO_MM), default="mm", help="length unit of the cloud")
    c.add_argument("--placement", default=None, metavar="X,Y,Z,RX,RY,RZ", help="starting T_base_part x,y,z,rx,ry,rz (mm, deg): the cloud is in "
                   "the robot base frame (default: the cell's placement; 0,0,0,0,0,0 for a cloud in the part frame)")  # fmt: skip
    c.add_argument("--cell", default=None, help="cell file whose part placement is the default start (default: the shipped IRB 6640 cell)")
    c.add_argument("--no-icp", action="store_true", help="deviation at the placement as given, without ICP")
    c.add_argument("--no-robust", action="store_true", help="plain least-squares ICP (no down-weighting of outliers)")
    c.add_argument("--out", default=None, help="write the result as JSON here (default: printed only)")
    c.add_argument("--map", default=None, help="write the deviation colour map here: a PLY of the cloud's points "
                   "coloured blue (-limit) .. green (0) .. red (+limit), limit the 95th percentile of |d| (default: not written)")  # fmt: skip
    c.set_defaults(func=cmd_compare)

    k = subparsers.add_parser("calibrate", help="hand-eye calibration (T_flange_scanner) from scans of fixed points")
    k.add_argument("table", help="TABLE.csv: point,q1,q2,q3,q4,x_mm,y_mm,z_mm,xs_mm,zs_mm")
    k.add_argument("--out", required=True, help="RESULT.json to write")
    k.add_argument("--allow-coplanar", action="store_true", help="accept points that all lie in one plane")
    k.add_argument("--robot-noise-mm", type=float, default=0.05,
                   help="noise model of the refinement: the robot's flange position, 1 sigma in mm (default 0.05)")
    k.add_argument("--scanner-noise-mm", type=float, default=0.012,
                   help="noise model of the refinement: the scanner's x_s and z_s, 1 sigma in mm (default 0.012)")
    k.set_defaults(func=cmd_calibrate)

    lo = subparsers.add_parser("locate", help="the part's placement T_base_part from measured corners (rigid fit)")
    lo.add_argument("measured", help="MEASURED.csv: name,x_mm,y_mm,z_mm in the robot base frame")
    lo.add_argument("--reference", required=True, help="REFERENCE.csv: name,x_mm,y_mm,z_mm in the part frame")
    lo.add_argument("--out", default=None, help="write T_base_part and the residuals as JSON here (default: printed only)")
    lo.set_defaults(func=cmd_locate)


# ----------------------------------------------------------------------------------- simulate


def _vector3(text: str, what: str) -> tuple[float, float, float]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise SimulationError(f"{what} {text!r}: expected three numbers x,y,z (mm)") from None
    if len(values) != 3:
        raise SimulationError(f"{what} {text!r}: expected three numbers x,y,z (mm), got {len(values)}")
    return values  # type: ignore[return-value]


def simulate_dir(args: argparse.Namespace) -> dict:
    """Everything ``workbench simulate`` does; returns the simulation.json document."""
    import json
    import time
    from pathlib import Path

    import numpy as np

    from workbench.export.plan_folder import read_plan_folder
    from workbench.robot.kinematics import RobotModel
    from workbench.sim.assemble import assemble_planned, assemble_program, write_ply
    from workbench.sim.coverage import measure_coverage
    from workbench.sim.deviation import compare_cloud
    from workbench.sim.gaps import fill_gaps_for_cli
    from workbench.sim.scanner import LineScanner, RayCaster, simulate_program

    timed_options = None
    if getattr(args, "speed_override", None) is not None or getattr(args, "trigger_lag_ms", None) is not None:
        from workbench.sim.timed import timed_options_from_args

        timed_options = timed_options_from_args(args)  # bad values fail here, before any work
    times: dict[str, float] = {}
    t = time.perf_counter()
    folder = read_plan_folder(args.dir, getattr(args, "cell", None), extend=fill_gaps_for_cli)
    plan, program, cell, doc = folder.plan, folder.program, folder.cell, folder.doc
    times["replan_s"] = time.perf_counter() - t
    camera = _vector3(args.camera, "--camera") if getattr(args, "camera", None) else None
    scanner = LineScanner.from_params(
        plan.params, noise_z_um=float(args.noise_um or 0.0), fan_deg=args.fan_deg,
        max_angle_deg=getattr(args, "max_angle", None), angle_reference=getattr(args, "angle_reference", "axis"),
        camera_mm=camera,
    )  # fmt: skip
    t = time.perf_counter()
    caster = RayCaster.of(plan.mesh)
    with terminal_progress() as progress:
        scan = simulate_program(program, caster, scanner, seed=getattr(args, "seed", 0), progress=progress)
    times["simulate_s"] = time.perf_counter() - t
    t = time.perf_counter()
    robot = RobotModel.from_cell(cell)
    cloud = assemble_program(scan, program, robot)
    planned = assemble_planned(scan, program.T_base_part)
    chain_gap = float(np.abs(cloud.points - planned.points).max()) if len(cloud) else 0.0
    out_dir = Path(args.dir)
    ply = write_ply(out_dir / "scan.ply", cloud.points)
    profiles_file = out_dir / "profiles.npz"
    if getattr(args, "profiles", False):
        np.savez_compressed(
            profiles_file, program_row=scan.pose_index, x_mm=scan.x_mm.astype(np.float32),
            z_mm=scan.z_mm.astype(np.float32), status=scan.status, facet=scan.facet,
        )  # fmt: skip
    else:
        profiles_file.unlink(missing_ok=True)  # no stale profiles of an earlier run
    times["assemble_s"] = time.perf_counter() - t
    t = time.perf_counter()
    cov = measure_coverage(plan, scan, program, caster=caster, seed=getattr(args, "seed", 0))
    times["coverage_s"] = time.perf_counter() - t
    setups = None
    if len(folder.setups) > 1:  # the part moved between set-ups: each at its placement, coverage of them all
        from workbench.sim.setups import simulate_setups

        t = time.perf_counter()
        cov, setups = simulate_setups(plan, folder.setups, scan, cov, caster, scanner, seed=getattr(args, "seed", 0))
        times["setups_s"] = time.perf_counter() - t
    dev = None
    if not getattr(args, "no_deviation", False) and len(cloud):
        t = time.perf_counter()
        dev = compare_cloud(cloud.points, plan.mesh.vertices, plan.mesh.faces, program.T_base_part,
                            seed=getattr(args, "seed", 0))  # fmt: skip
        if getattr(args, "deviation_map", False):
            dev.write_map(out_dir / "deviation.ply", cloud.points)
        times["deviation_s"] = time.perf_counter() - t
    map_written = dev is not None and getattr(args, "deviation_map", False)
    if not map_written:
        (out_dir / "deviation.ply").unlink(missing_ok=True)  # no stale map of an earlier run
    timed = None
    if timed_options is not None:
        from workbench.sim.timed import run_timed_for_cli

        t = time.perf_counter()
        timed = run_timed_for_cli(plan, program, robot, caster, scanner, timed_options, out_dir,
                                  seed=getattr(args, "seed", 0))  # fmt: skip
        times["timed_s"] = time.perf_counter() - t
    else:
        from workbench.sim.timed import TIMED_FILES

        for name in TIMED_FILES:
            (out_dir / name).unlink(missing_ok=True)  # no stale files of an earlier timed run
    counts = scan.counts()
    result = {
        "plan_dir": str(out_dir),
        "part": doc.get("part", {}).get("name"),
        "scanner": scanner.as_dict(),
        "profiles": {
            "count": scan.profiles,
            "rays": int(scan.profiles * scanner.points),
            "points_per_profile": int(scanner.points),
            "program_rows": [int(r) for r in scan.pose_index],
            "points": [int(v) for v in scan.points_per_profile()],
            "rays_by_status": counts,
            "file": "profiles.npz (x_mm, z_mm in the scanner frame, NaN: no point; status, facet, program_row)"
            if profiles_file.is_file() else None,
            "rays_per_s": round(float(scan.stats["rays_per_s"]), 1),
        },
        "points": {
            "count": int(len(cloud)),
            "file": ply.name,
            "frame": "robot base",
            "units": "mm",
            "assembly": "eq. 25: T_base_flange(q) from forward kinematics of the program's joints @ T_flange_scanner "
                        "@ (x_s, 0, z_s)",
            "fk_vs_planned_max_mm": chain_gap,
            "bounds_mm": np.round([cloud.points.min(axis=0), cloud.points.max(axis=0)], 3).tolist() if len(cloud) else None,
        },
        "coverage": cov.as_dict(),
        **({"setups": setups} if setups is not None else {}),
        "deviation": {**dev.as_dict(), "map_file": "deviation.ply" if map_written else None} if dev is not None else None,
        "program": {"poses": len(program), "exported": int(program.exported.sum()),
                    "lines": int(program.counts["lines"]), "lines_exported": int(program.counts["lines_exported"]),
                    "unreachable_lines": [dict(r) for r in program.unreachable_lines]},  # fmt: skip
        "timings_s": {k: round(v, 3) for k, v in times.items()},
    }
    if timed is not None:
        result["timed"] = timed
    (out_dir / "simulation.json").write_text(json.dumps(result) + "\n")
    return result


def simulation_summary(result: dict) -> list[str]:
    """The lines ``workbench simulate`` prints from its simulation.json document."""
    p, pts, cov = result["profiles"], result["points"], result["coverage"]
    lines = [
        f"{result['part']}: {p['count']} profiles x {p['points_per_profile']} rays = {p['rays']:,} rays "
        f"({p['rays_per_s'] / 1e6:.1f} M rays/s), {pts['count']:,} points "
        f"(rays: {', '.join(f'{k} {v:,}' for k, v in p['rays_by_status'].items() if v)})",
        f"coverage {100 * cov['overall']:.2f}% of {cov['scannable_area_mm2']:.0f} mm^2 "
        + "(" + ", ".join(f"region {r['region']} {100 * r['fraction']:.2f}%" for r in cov["per_region"]) + ")",
    ]
    un = {k: v for k, v in cov["unmeasured_by_reason_mm2"].items() if v > 0}
    if un:
        lines.append(f"unmeasured: {', '.join(f'{k} {v:.1f} mm^2' for k, v in un.items())} "
                     f"({cov['unmeasured_facet_count']} facets)")  # fmt: skip
    if result.get("setups"):
        lines[1] = f"coverage of all {len(result['setups'])} set-ups together (part frame) " + lines[1][len("coverage "):]
        lines += [f"  set-up {u['number']} ({u['label']}): {u['lines_count']} scan lines, {u['profiles']} profiles, "
                  f"coverage {100 * u['coverage']:.2f}% alone" for u in result["setups"]]  # fmt: skip
        lines.append("the cloud (scan.ply), deviation and timed run are set-up 1's, in its robot base frame")
    lines.append(f"assembly by forward kinematics vs planned poses: {pts['fk_vs_planned_max_mm']:.2g} mm at most")
    dev = result.get("deviation")
    if dev:
        s = dev["stats"]
        lines.append(
            f"deviation after ICP ({s['count']:,} points): mean {s['mean_mm']:+.4f} mm, std {s['std_mm']:.4f}, "
            f"mean |d| {s['mean_abs_mm']:.4f}, max |d| {s['max_abs_mm']:.4f}, 95% |d| {s['p95_abs_mm']:.4f} mm"
        )
    if result.get("timed"):
        from workbench.sim.timed import timed_summary

        lines += timed_summary(result["timed"])
    t = result["timings_s"]
    lines.append("time: " + ", ".join(f"{k[:-2]} {v:.2f} s" for k, v in t.items()))
    return lines


def cmd_simulate(args: argparse.Namespace) -> int:
    """``workbench simulate DIR``: simulate the folder's program and write the cloud and reports."""
    from pathlib import Path

    result = simulate_dir(args)
    for line in simulation_summary(result):
        print(line)
    d = Path(args.dir)
    written = [d / "scan.ply", d / "simulation.json"]
    if result["profiles"]["file"]:
        written.append(d / "profiles.npz")
    if (result.get("deviation") or {}).get("map_file"):
        written.append(d / "deviation.ply")
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


# ------------------------------------------------------------------------------------ compare


def cmd_compare(args: argparse.Namespace) -> int:
    """``workbench compare PART CLOUD``: ICP-align the cloud to the part and report the deviation."""
    import json
    from pathlib import Path

    from workbench.catalog import resolve_part
    from workbench.robot.cell import load_cell, placement_from_string
    from workbench.sim.assemble import read_cloud
    from workbench.sim.deviation import compare_cloud

    part = resolve_part(args.part, units=args.units, scale=args.scale)
    points = read_cloud(args.cloud, units=args.cloud_units)
    if args.placement:
        T0 = placement_from_string(args.placement)
    else:
        T0 = (load_cell(args.cell) if args.cell else load_cell()).T_base_part
    dev = compare_cloud(points, part.vertices, part.faces, T0, refine=not args.no_icp, robust=not args.no_robust)
    s = dev.stats
    print(f"{part.name} vs {Path(args.cloud).name}: {s['points_in_cloud']:,} points ({s['count']:,} used)")
    if dev.icp:
        print(f"ICP: {dev.icp['iterations']} iterations, moved the part {dev.correction_mm:.4f} mm / "
              f"{dev.correction_deg:.4f} deg; RMS {dev.icp['rms_before_mm']:.4f} -> {dev.icp['rms_after_mm']:.4f} mm")  # fmt: skip
    print(f"deviation: mean {s['mean_mm']:+.4f} mm, std {s['std_mm']:.4f}, mean |d| {s['mean_abs_mm']:.4f}, "
          f"max |d| {s['max_abs_mm']:.4f}, 95% |d| {s['p95_abs_mm']:.4f} mm")  # fmt: skip
    if args.out:
        doc = {"part": part.name, "cloud": str(args.cloud), **dev.as_dict()}
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(doc) + "\n")
        print(f"wrote {args.out}")
    if args.map:
        dev.write_map(args.map, points)
        print(f"wrote {args.map} (deviation colour map, +-{dev.colour_limit_mm:.3g} mm)")
    return 0


# ---------------------------------------------------------------------------------- calibrate


def cmd_calibrate(args: argparse.Namespace) -> int:
    """``workbench calibrate TABLE``: hand-eye calibration from scans of fixed points."""
    import numpy as np

    from workbench.sim.handeye import calibrate_file

    result = calibrate_file(args.table, args.out, allow_coplanar=args.allow_coplanar,
                            robot_noise_mm=args.robot_noise_mm, scanner_noise_mm=args.scanner_noise_mm)
    d = result.as_dict()
    r = d["residuals"]
    print(f"hand-eye from {d['scans']} scans of {d['points']} points: residual RMS {r['rms_mm']:.4f} mm, "
          f"max {r['max_mm']:.4f} mm (linear solution RMS {d['linear']['rms_mm']:.4f} mm)")  # fmt: skip
    print("T_flange_scanner (mm):")
    for row in np.asarray(d["T_flange_scanner"]):
        print("  " + " ".join(f"{v:12.6f}" for v in row))
    y = d["cell_yaml"]
    print("cell file: scanner: T_flange_scanner: {" + ", ".join(f"{k}: {y[k]:.6f}" for k in ("x", "y", "z", "rx", "ry", "rz")) + "}")
    print(f"wrote {args.out} (or name it in the cell file: scanner: T_flange_scanner_file: {args.out})")
    return 0


# ------------------------------------------------------------------------------------- locate


def cmd_locate(args: argparse.Namespace) -> int:
    """``workbench locate MEASURED``: the part placement from measured corners."""
    import numpy as np

    from workbench.sim.locate import locate_files

    loc = locate_files(args.measured, args.reference, args.out)
    print(f"T_base_part from {len(loc.names)} points: residual RMS {loc.rms_mm:.4f} mm, max {loc.residuals_mm.max():.4f} mm")
    for row in loc.T_base_part:
        print("  " + " ".join(f"{v:12.6f}" for v in np.asarray(row)))
    print(f"placement: --placement {loc.placement()}")
    if loc.unmatched:
        print(f"note: unmatched point names (ignored): {', '.join(loc.unmatched)}")
    if args.out:
        print(f"wrote {args.out}")
    return 0
