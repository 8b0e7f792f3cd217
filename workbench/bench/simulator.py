"""Simulator figures for ``workbench bench``: rays per second, time per program and
the hand-eye calibration's error distribution.

``bench_sim()`` plans each benchmark part with the default parameters, runs the robot stages in the
default IRB 6640 cell, and times (median of ``repeats``) the simulation of its full program: every
exported scan pose's 640-ray fan cast against the refined part and the profiles formed. Rays per
second is the ray casting alone (embree), over all parts' rays; the end-to-end rate includes the
numpy work around it (fans, float64 intersection, depth and angle tests). Coverage, assembly and
deviation are timed once per part for information. Goals: >= 2 million rays/s, <= 5 s a program.
``quick=True`` (``workbench bench --quick``, a few seconds) simulates the planned scan poses of the
rotary and freeform parts once, without the robot stages, coverage or deviation.

``bench_handeye()`` calibrates synthetic tables of 5 points x 3 scans (12 um scanner noise on x_s
and z_s, 0.05 mm robot noise on the flange position) over many seeds against a known hand-eye and
reports the error distribution, of the linear solution (eqs. 12-13) and after the refinement.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from workbench.bench.common import goal_mark
from workbench.catalog import BENCHMARK_NAMES as BENCH_PARTS

GOAL_RAYS_PER_S = 2_000_000
GOAL_SIMULATE_S = 5.0


QUICK_PARTS = ("rotary", "freeform")


def _planned_scan_poses(plan):
    """(T_part_scanner (P, 4, 4), pose rows) of the planned scan poses: the program without the robot."""
    from workbench.frames import make_pose, matrix_from_quat_wxyz

    path = plan.path
    rows = np.flatnonzero(np.asarray(path.kind) == 1)
    return make_pose(matrix_from_quat_wxyz(path.quat_wxyz[rows]), path.positions[rows]), rows


def bench_sim(
    parts: tuple[str, ...] | None = None, repeats: int = 3, full: bool = True, quick: bool = False
) -> dict:
    """Simulator throughput and per-part times; ``full`` also times coverage, assembly and deviation.

    ``quick``: the parts of QUICK_PARTS (unless ``parts`` is given), their planned scan poses (no
    robot stages), one run each, no coverage or deviation.
    """
    from workbench.catalog import resolve_part
    from workbench.plan.pipeline import plan_part
    from workbench.sim.scanner import LineScanner, RayCaster, has_embree, simulate_program, simulate_scans

    if quick:
        parts = parts or QUICK_PARTS
        repeats, full = 1, False
    parts = parts or BENCH_PARTS
    if not quick:
        from workbench.robot.cell import load_cell
        from workbench.robot.kinematics import RobotModel
        from workbench.robot.program import run_robot_stages

        cell = load_cell()
        robot = RobotModel.from_cell(cell)
    rows: dict[str, dict] = {}
    cast_rates, end_rates = [], []
    for name in parts:
        plan = plan_part(resolve_part(name))
        caster = RayCaster.of(plan.mesh)
        scanner = LineScanner.from_params(plan.params)
        if quick:
            T, pose_rows = _planned_scan_poses(plan)
            program = None

            def run(T=T, pose_rows=pose_rows, caster=caster, scanner=scanner):
                return simulate_scans(caster, T, scanner, pose_index=pose_rows)
        else:
            program = run_robot_stages(plan, cell, robot)

            def run(program=program, caster=caster, scanner=scanner):
                return simulate_program(program, caster, scanner)

        times, scan = [], None
        for _ in range(max(1, repeats)):
            t0 = time.perf_counter()
            scan = run()
            times.append(time.perf_counter() - t0)
            cast_rates.append(scan.stats["rays_per_s"])
            end_rates.append(scan.stats["rays"] / max(times[-1], 1e-12))
        row = {
            "profiles": scan.profiles,
            "rays": int(scan.stats["rays"]),
            "points": scan.point_count,
            "simulate_s": statistics.median(times),
            "rays_per_s": scan.stats["rays"] / max(statistics.median(times), 1e-12),
            "poses": "planned" if quick else "program",
        }
        if full:
            from workbench.sim.assemble import assemble_program
            from workbench.sim.coverage import measure_coverage
            from workbench.sim.deviation import compare_cloud

            t0 = time.perf_counter()
            cloud = assemble_program(scan, program, robot)
            row["assemble_s"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            cov = measure_coverage(plan, scan, program, caster=caster)
            row["coverage_s"] = time.perf_counter() - t0
            row["coverage"] = cov.overall
            t0 = time.perf_counter()
            dev = compare_cloud(cloud.points, plan.mesh.vertices, plan.mesh.faces, program.T_base_part)
            row["deviation_s"] = time.perf_counter() - t0
            row["mean_abs_deviation_mm"] = dev.stats["mean_abs_mm"]
        rows[name] = row
    return {
        "backend": "embree" if has_embree() else "numpy",
        "quick": bool(quick),
        "runs": len(cast_rates),
        "rays_per_s": statistics.median(cast_rates) if cast_rates else 0.0,
        "rays_per_s_end_to_end": statistics.median(end_rates) if end_rates else 0.0,
        "goal_rays_per_s": GOAL_RAYS_PER_S,
        "goal_simulate_s": GOAL_SIMULATE_S,
        "parts": rows,
    }


def _cell(v, fmt: str) -> str:
    return "" if v is None else format(v, fmt)


def bench_sim_lines(result: dict) -> list[str]:
    """A markdown section of :func:`bench_sim`'s result for docs/benchmarks.md."""
    goal_s = result["goal_simulate_s"]
    what = ("quick: the planned scan poses of a subset, one run, no robot stages" if result.get("quick")
            else "each part's full robot program, median of the runs")  # fmt: skip
    lines = [
        "",
        f"## Simulated scanning ({result['backend']}; one core)",
        "",
        f"Ray casting {result['rays_per_s'] / 1e6:.1f} M rays/s, median of {result.get('runs', 0)} runs "
        f"(goal >= {result['goal_rays_per_s'] / 1e6:.0f} M: "
        f"{goal_mark(result['rays_per_s'] >= result['goal_rays_per_s'])}); "
        f"{result['rays_per_s_end_to_end'] / 1e6:.1f} M rays/s end to end (fans, float64 hit points, depth and "
        f"angle tests). Time to simulate {what}; goal <= {goal_s:g} s a part. 640 rays a profile.",
        "",
        f"| part | profiles | rays | points | simulate s | goal <= {goal_s:g} s | coverage | assemble s | coverage s "
        "| deviation s | mean abs deviation mm |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in result["parts"].items():
        cov = f"{100 * r['coverage']:.3f}%" if "coverage" in r else "-"
        lines.append(
            f"| {name} | {r['profiles']} | {r['rays']:,} | {r['points']:,} | {r['simulate_s']:.2f} "
            f"| {goal_mark(r['simulate_s'] <= goal_s)} | {cov} "
            f"| {_cell(r.get('assemble_s'), '.2f') or '-'} | {_cell(r.get('coverage_s'), '.2f') or '-'} "
            f"| {_cell(r.get('deviation_s'), '.2f') or '-'} | {_cell(r.get('mean_abs_deviation_mm'), '.2g') or '-'} |"
        )
    return lines


# ------------------------------------------------------------------------------------ hand-eye

#: The known hand-eye of the synthetic calibrations (mm, deg): off-axis and turned, not the cell's.
HANDEYE_TRUE = ((62.5, -4.0, 151.0), (1.5, -2.0, 91.0))
#: Five fixed points in the base frame around the part placement, not in one plane (mm).
HANDEYE_POINTS = ((1500, 0, 600), (1650, 100, 620), (1550, -120, 700), (1700, -50, 650), (1600, 80, 760))


def bench_handeye(seeds: int = 20, points: int = 5, scans_per_point: int = 3, robot_noise_mm: float = 0.05,
                  scanner_noise_mm: float = 0.012) -> dict:  # fmt: skip
    """Error distribution of the noisy hand-eye calibration over ``seeds`` synthetic tables."""
    from workbench.frames import pose_from_xyz_rpy_deg
    from workbench.sim.handeye import calibrate, hand_eye_error, synthetic_scans

    if seeds < 1:
        raise ValueError(f"seeds must be >= 1, got {seeds}")
    T_true = pose_from_xyz_rpy_deg(np.array(HANDEYE_TRUE[0]), np.array(HANDEYE_TRUE[1]))
    P = np.array(HANDEYE_POINTS[:points], dtype=float)
    keys = ("translation_mm", "rotation_deg", "at_standoff_mm")
    errs = {"refined": {k: [] for k in keys}, "linear": {k: [] for k in keys}}
    rms, times = [], []
    for seed in range(seeds):
        scans = synthetic_scans(T_true, P, scans_per_point, rng=np.random.default_rng(seed),
                                robot_noise_mm=robot_noise_mm, scanner_noise_mm=scanner_noise_mm)  # fmt: skip
        t0 = time.perf_counter()
        result = calibrate(scans, robot_noise_mm=robot_noise_mm, scanner_noise_mm=scanner_noise_mm)
        times.append(time.perf_counter() - t0)
        rms.append(float(np.sqrt(np.mean(result.residuals_mm**2))))
        for kind, T in (("refined", result.T_flange_scanner), ("linear", result.T_linear)):
            for k, v in hand_eye_error(T, T_true).items():
                errs[kind][k].append(v)

    def dist(values) -> dict:
        v = np.asarray(values, dtype=float)
        return {"median": float(np.median(v)), "p95": float(np.percentile(v, 95)), "max": float(v.max())}

    return {
        "seeds": int(seeds),
        "points": int(len(P)),
        "scans_per_point": int(scans_per_point),
        "robot_noise_mm": robot_noise_mm,
        "scanner_noise_mm": scanner_noise_mm,
        "refined": {k: dist(v) for k, v in errs["refined"].items()},
        "linear": {k: dist(v) for k, v in errs["linear"].items()},
        "residual_rms_mm": dist(rms),
        "seconds_per_calibration": statistics.median(times),
    }


def bench_handeye_lines(result: dict) -> list[str]:
    """A markdown section of :func:`bench_handeye`'s result."""
    lines = [
        "",
        f"## Hand-eye calibration ({result['points']} points x {result['scans_per_point']} scans, "
        f"{result['seeds']} seeds)",
        "",
        f"Synthetic tables from a known T_flange_scanner: {1000 * result['scanner_noise_mm']:g} um Gaussian noise on "
        f"x_s and z_s, {result['robot_noise_mm']:g} mm on each flange coordinate; views within 25 deg of "
        "straight down, turned at random about the laser axis. Error of the estimate against the truth: the "
        "scanner origin (translation), the rotation, and a point at the standoff (0, 0, H) of the scanner frame. "
        f"Residual RMS median {result['residual_rms_mm']['median']:.3f} mm; "
        f"{1000 * result['seconds_per_calibration']:.0f} ms a calibration.",
        "",
        "| solution | error | median | 95th percentile | max |",
        "|---|---|---|---|---|",
    ]
    names = {"translation_mm": "translation mm", "rotation_deg": "rotation deg", "at_standoff_mm": "at standoff mm"}
    for kind, label in (("linear", "linear (eqs. 12-13)"), ("refined", "refined (weighted least squares)")):
        for k, title in names.items():
            d = result[kind][k]
            lines.append(f"| {label} | {title} | {d['median']:.4f} | {d['p95']:.4f} | {d['max']:.4f} |")
    return lines
