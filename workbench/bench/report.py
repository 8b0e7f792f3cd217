"""``workbench bench``: the report. Runs every section (planning, robot, browser, simulator, methods,
real meshes, scaling) and writes docs/benchmarks.md.

The machine is shared and noisy, so every figure is a median over repeated runs, and the scaling
runs each size in a fresh process so its peak memory is its own.
"""

from __future__ import annotations

import statistics
from pathlib import Path

from workbench.bench.common import REAL_PART_SIZE_MM, fitted_exponent, load_real_parts, machine_info
from workbench.bench.common import fmt as _fmt
from workbench.bench.methods import method_scaling, methods_section, plot_scaling
from workbench.bench.planning import plan_figures, real_parts, scaling
from workbench.bench.simulator import bench_handeye, bench_handeye_lines, bench_sim, bench_sim_lines
from workbench.catalog import BENCHMARK_NAMES as BENCH_PARTS
from workbench.params import ScanParams
from workbench.progress import Progress, no_progress


def robot_section(repeats: int, parts: tuple[str, ...] = BENCH_PARTS) -> list[str]:
    """IK and collision throughput and the robot stage time per benchmark part (medians)."""
    from workbench.bench.robot import bench_robot
    from workbench.catalog import resolve_part
    from workbench.plan.pipeline import plan_part
    from workbench.robot.cell import load_cell
    from workbench.robot.kinematics import RobotModel

    cell = load_cell()
    robot = RobotModel.from_cell(cell)
    lines = [
        "",
        f"## Robot stages ({cell.name} cell, default placement; one core)",
        "",
        "IK: the closed-form OPW solution followed along each layer path and checked by the URDF's forward "
        "kinematics; collision: the links' convex hulls, scanner housing, bracket and cable, part BVH, table and "
        "fixtures with python-fcl at the cell's clearance; stage: IK with arm-configuration seeds, collision "
        "checks of poses and swept moves, repairs and timing.",
        "",
        "| part | poses | reached | colliding | cycle s | IK poses/s | collision checks/s | robot stage s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name in parts:
        plan = plan_part(resolve_part(name))
        runs = [bench_robot(plan, cell, robot) for _ in range(repeats)]
        med = {k: statistics.median(r[k] for r in runs) for k in runs[0]}
        lines.append(
            f"| {name} | {med['poses']:.0f} | {100 * med['reachable_fraction']:.1f}% | {med['colliding']:.0f} "
            f"| {_fmt(med['cycle_s'])} | {_fmt(med['ik_poses_per_s'], 0)} | {_fmt(med['collision_checks_per_s'], 0)} "
            f"| {_fmt(med['robot_stage_s'], 2)} |"
        )
    return lines


def ik_section(quick: bool) -> list[str]:
    """IK poses/s (closed form against damped least squares) and the robot stages at the default and
    at a partly reachable placement (:mod:`workbench.bench.ik`), wall and CPU seconds."""
    from workbench.bench.ik import PARTLY_REACHABLE_PLACEMENT, bench_ik, bench_robot_stages
    from workbench.catalog import resolve_part
    from workbench.plan.pipeline import plan_part

    ik = bench_ik(poses=20_000 if quick else 100_000, dls_poses=500 if quick else 2_000)
    names = ("rotary",) if quick else BENCH_PARTS
    stages = bench_robot_stages({n: plan_part(resolve_part(n)) for n in names})
    met = "met" if ik["solve_all_poses_per_s"] >= 100_000 else "NOT met"
    lines = [
        "",
        "## Inverse kinematics and robot stage time (default cell, one core)",
        "",
        f"IK on {ik['poses']:,} reachable poses: all 8 configurations at once (closed-form OPW, joint limits) "
        f"**{ik['solve_all_poses_per_s']:,.0f} poses/s** (CPU time: {ik['solve_all_poses_per_s_cpu']:,.0f}; goal "
        f">= 100,000: {met}); followed along lines and checked by the URDF's forward kinematics "
        f"{ik['closed_poses_per_s']:,.0f} poses/s; pinocchio's damped least squares {ik['dls_poses_per_s']:,.0f} "
        f"poses/s ({ik['speedup']:.0f} x slower). Closed form: {100 * ik['closed_success_fraction']:.1f} % solved, "
        f"largest position error {ik['closed_max_pos_err_mm']:.2g} mm.",
        "",
        f"Robot stages (IK, collisions with the clearance, repairs, moves, timing) per part; \"partly reachable\" "
        f"is the part at {PARTLY_REACHABLE_PLACEMENT} (1,000 mm further out). Goal <= 3 s.",
        "",
        "| part / placement | poses reached | lines exported | robot stages s | CPU s | goal |",
        "|---|---|---|---|---|---|",
    ]
    for key, r in stages.items():
        lines.append(
            f"| {key} | {100 * r['reachable_fraction']:.1f}% | {r['lines_exported']}/{r['lines']} "
            f"| {r['robot_stage_s']:.2f} | {r['robot_stage_cpu_s']:.2f} | {'met' if r['robot_stage_s'] <= 3 else 'NOT met'} |"
        )
    return lines


def machined_section(quick: bool, real_meshes: Path | None) -> list[str]:
    """Every planner on the machined-parts suite (and the real meshes), with simulated coverage."""
    from workbench.bench.machined import bench_machined, bench_machined_lines, machined_parts

    parts = machined_parts(None if quick else real_meshes)
    if quick:
        parts = parts[:1]
    rows = bench_machined(parts)
    return [
        "",
        "## Machined parts (defaults, no robot; coverage simulated, occlusion included)",
        "",
        "Coverage of the scannable area and of the area some admissible view sees (the `views` planner's "
        "visibility estimate). Goals (issue 9): transit <= scan, coverage >= 99 % of the visible and >= 95 % of "
        "the scannable area, path <= 0.8 x the shortest of article, kmeans and box.",
        "",
        *bench_machined_lines(rows),
    ]


def ui_section(parts: tuple[str, ...], changes: int, robot: bool = True) -> list[str]:
    """Slider change -> scene update sent, per benchmark part (the browser workbench, in-process)."""
    from workbench.bench.browser import measure_replan_latency

    lines = [
        "",
        "## Browser workbench: slider change to scene update",
        "",
        f"A theta_T change (distinct values, {changes} changes, each planned to completion) on a server started in "
        "process with a websocket client attached: time from the change to the geometry wave's messages "
        "flushed (goal <= 150 ms median), and the bytes sent for that update. The robot wave (IK, collisions, "
        "timing) follows on its own thread and is timed separately.",
        "",
        "| part | median ms (goal <= 150) | p90 ms | max ms | plan ms | client received ms | update KB "
        "| robot wave ms |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name in parts:
        r = measure_replan_latency(name, n=changes, slider="theta_t", robot=robot)

        def cell(key: str, scale: float = 1.0, r: dict = r) -> str:
            return "n/a" if r.get(key) is None else _fmt(r[key] / scale)

        lines.append(
            f"| {name} | {cell('median_ms')} | {cell('p90_ms')} | {cell('max_ms')} | {cell('median_plan_ms')} "
            f"| {cell('median_received_ms')} | {cell('median_wire_bytes', 1024)} | {cell('median_robot_wave_ms')} |"
        )
        if r.get("errors"):
            lines.append(f"| {name}: server errors: {'; '.join(map(str, r['errors']))[:200]} | | | | | | | |")
    return lines


def run_bench(quick: bool = False, out: Path = Path("docs/benchmarks.md"), real_meshes: Path | None = None,
              progress: Progress = no_progress) -> str:
    """Run the benchmark, write the markdown report to ``out`` and return it.

    ``real_meshes``: a folder of real meshes to plan too (``--real-meshes``; skipped in quick mode);
    ``progress(fraction, label)`` hears each section start (:mod:`workbench.progress`).
    """
    from workbench.catalog import resolve_part

    repeats = 3 if quick else 9
    info = machine_info()
    lines = [
        "# Benchmarks",
        "",
        f"Generated by `workbench bench{' --quick' if quick else ''}` on {info['date']}: {info['cores']} cores, "
        f"Python {info['python']}, {info['platform']}.",
        f"Packages: {info['packages']}.",
        "",
        f"Every time is the median of {repeats} runs with an empty cache unless it says otherwise; "
        "the machine is shared, so compare figures within one report.",
        "",
        *(["**Quick run** (`--quick`, for CI): the robot and browser figures on the rotary part only, the baselines "
           "without robot and simulator, no real meshes, scaling to 100k facets. `workbench bench` runs it all.", ""]
          if quick else []),
        "## Planning the benchmark parts (defaults: w 100, H 240, h 100 mm, step 1 mm, 200 Hz, theta_T 30 deg)",
        "",
        "| part | facets | regions | layers | lines | viewpoints | scan mm | transit mm | path mm | scan s "
        "| lower bound s | efficiency | plan ms (goal <= 50) | re-plan after step ms | after theta_T ms |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    stage_rows = []
    progress(0.0, "bench: planning the benchmark parts")
    for name in BENCH_PARTS:
        fig = plan_figures(resolve_part(name), ScanParams(), repeats)
        t, e = fig["totals"], fig["efficiency"]
        lines.append(
            f"| {name} | {fig['facets']} | {t['regions']} | {t['layers']} | {t['lines']} | {t['viewpoints']} "
            f"| {_fmt(t['scan_length_mm'], 0)} | {_fmt(t['transit_length_mm'], 0)} | {_fmt(t['path_length_mm'], 0)} "
            f"| {_fmt(t['scan_time_s'])} | {_fmt(e['scan_time_lower_bound_s'])} | {e['scan_efficiency']:.3f} "
            f"| {_fmt(fig['plan_ms'])} | {_fmt(fig['replan_step_ms'])} | {_fmt(fig['replan_theta_ms'])} |"
        )
        stage_rows.append((name, fig["stages_ms"]))
    stages = list(stage_rows[0][1])
    lines += [
        "",
        "Scan efficiency = total line length x w / the scannable area projected on each layer's plane "
        "(1.0 would be no overlap and no overhang); the lower bound sweeps that area once at w and the scan speed.",
        "",
        "Median time per stage (ms):",
        "",
        "| part | " + " | ".join(stages) + " |",
        "|---|" + "---|" * len(stages),
    ]
    for name, st in stage_rows:
        lines.append(f"| {name} | " + " | ".join(_fmt(st[s], 2) for s in stages) + " |")

    progress(0.15, "bench: robot stages")
    lines += robot_section(repeats=1 if quick else 3, parts=("rotary",) if quick else BENCH_PARTS)
    lines += ik_section(quick)
    if quick:
        lines += ui_section(("rotary",), 3, robot=False)
    else:
        lines += ui_section(BENCH_PARTS, 20)

    progress(0.5, "bench: simulator")
    lines += bench_sim_lines(bench_sim(quick=quick))
    lines += bench_handeye_lines(bench_handeye(seeds=5 if quick else 50))

    from workbench.bench.step import step_section

    lines += step_section(quick)

    real_parts_loaded, real_notes = load_real_parts(real_meshes)
    progress(0.7, "bench: planners compared")
    lines += methods_section(quick, out.parent, real_parts_loaded)
    lines += machined_section(quick, real_meshes)

    from workbench.bench.placement import placement_section

    progress(0.75, "bench: automatic placement")
    lines += placement_section(quick)

    from workbench.bench.ordering import ordering_section

    lines += ["", *ordering_section(quick)]

    real = [] if quick else real_parts(real_parts_loaded, real_notes, 5)
    real_folder = f"{real_meshes.parent.name}/{real_meshes.name}" if real_meshes else ""
    if real:
        lines += [
            "",
            f"## Real meshes ({real_folder}, each scaled so its largest extent is {REAL_PART_SIZE_MM:.0f} mm)",
            "",
            "| file | facets | refined | regions | layers | lines | viewpoints | path mm | plan ms |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for name, fig in real:
            if isinstance(fig, str):
                lines.append(f"| {name} | not planned: {fig} | | | | | | | |")
                continue
            t = fig["totals"]
            lines.append(
                f"| {name} | {fig['facets']} | {fig['refined']} | {t['regions']} | {t['layers']} | {t['lines']} "
                f"| {t['viewpoints']} | {_fmt(t['path_length_mm'], 0)} | {_fmt(fig['plan_ms'])} |"
            )

    targets = [10_000, 100_000] if quick else [10_000, 100_000, 300_000, 1_000_000]
    rows = scaling(targets, 1 if quick else 3)
    exponent = fitted_exponent([r["facets"] for r in rows], [r["plan_ms"] for r in rows])
    lines += [
        "",
        "## Scaling with facet count (the freeform patch refined; each size in a fresh process)",
        "",
        "Goals: 100k facets <= 1 s, 1M facets <= 10 s and <= 2 GB peak memory, near-linear growth.",
        "",
        "| facets | plan ms | segment ms | refine ms | planner's peak allocation MB (tracemalloc) "
        "| process peak RSS MB | of which before planning (imports, making the part) MB |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['facets']:,} | {_fmt(r['plan_ms'])} | {_fmt(r['stages_ms']['segment'])} "
            f"| {_fmt(r['stages_ms']['refine'])} | {_fmt(r['plan_peak_mb'], 0)} | {_fmt(r['peak_mb'], 0)} "
            f"| {_fmt(r['before_plan_mb'], 0)} |"
        )
    mem_exponent = fitted_exponent([r["facets"] for r in rows], [r["plan_peak_mb"] for r in rows])
    lines += [
        "",
        f"Fitted exponent of plan time against facets (log-log least squares): **{exponent:.2f}**; of the "
        f"planner's peak allocation: {mem_exponent:.2f}.",
        "",
    ]
    scaling_rows = [{**r, "method": "article"} for r in rows]
    if not quick:
        others = method_scaling([10_000, 30_000, 100_000], methods=("kmeans", "box"))
        scaling_rows += others
        lines += [
            "The baselines on the same patch (in one process, one run each):",
            "",
            "| method | facets | plan ms |",
            "|---|---|---|",
            *(f"| {r['method']} | {r['facets']:,} | {_fmt(r['plan_ms'])} |" for r in others),
            "",
        ]
    lines += [f"![scaling]({plot_scaling(scaling_rows, out.parent).name})", ""]
    text = "\n".join(lines)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(text)
    return text
