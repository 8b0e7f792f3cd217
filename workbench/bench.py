"""``workbench bench``: speed and memory figures, written to docs/benchmarks.md.

The machine is shared and noisy, so every figure is a median over repeated runs, and the scaling
runs each size in a fresh process so its peak memory is its own.
"""

from __future__ import annotations

import datetime as dt
import json
import math
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from importlib import metadata
from pathlib import Path

import numpy as np

from workbench.params import ScanParams

#: Real meshes are scaled so their largest extent is this many mm (a part a 100 mm line suits).
REAL_PART_SIZE_MM = 400.0
REAL_PARTS_DIR = Path(__file__).resolve().parents[2] / "shared" / "parts-real"
BENCH_PARTS = ("airfoil", "rotary", "freeform")


def _median_ms(fn: Callable[[], object], repeats: int) -> tuple[float, object]:
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        times.append((time.perf_counter() - start) * 1000.0)
    return statistics.median(times), result


def machine_info() -> dict[str, str]:
    versions = {}
    for pkg in ("numpy", "scipy", "trimesh", "shapely", "pin", "python-fcl", "viser", "embreex", "scikit-learn",
                "matplotlib"):
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            continue
    return {
        "date": dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "cores": str(os.cpu_count()),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "packages": ", ".join(f"{k} {v}" for k, v in versions.items()),
    }


def plan_figures(part, params: ScanParams, repeats: int) -> dict:
    """Median full-plan time (fresh cache each run), per-stage medians, and the plan's figures."""
    from workbench.export.report import efficiency, plan_totals
    from workbench.plan.pipeline import STAGES, Pipeline

    stage_times: dict[str, list[float]] = {s: [] for s in STAGES}
    totals, plan = [], None
    for _ in range(repeats):
        plan = Pipeline(entries_per_stage=1).run(part, params)
        totals.append(plan.timings_ms["total"])
        for s in STAGES:
            stage_times[s].append(plan.timings_ms[s])
    pipeline = Pipeline()
    pipeline.run(part, params)
    step_ms, _ = _median_ms(lambda: pipeline.run(part, ScanParams(**{**params.as_dict(), "step_mm": params.step_mm * 1.5})), 1)
    theta_ms, _ = _median_ms(
        lambda: pipeline.run(part, ScanParams(**{**params.as_dict(), "theta_t_deg": params.theta_t_deg + 1})), 1
    )
    return {
        "facets": part.facet_count,
        "refined": plan.mesh.facet_count,
        "plan_ms": statistics.median(totals),
        "stages_ms": {s: statistics.median(v) for s, v in stage_times.items()},
        "replan_step_ms": step_ms,
        "replan_theta_ms": theta_ms,
        "totals": plan_totals(plan),
        "efficiency": efficiency(plan),
    }


def scaled_freeform(target_facets: int):
    """The freeform patch refined to about ``target_facets`` facets (same surface, smaller facets)."""
    from workbench.benchparts import freeform
    from workbench.part import facet_areas, part_from_arrays, subdivide_to_edge

    vertices, faces = freeform()
    mean_area = facet_areas(vertices[faces]).mean()
    # Facet count goes as 1 / edge^2; correct the first guess by what it gave, twice.
    edge = math.sqrt(4 * mean_area * len(faces) / target_facets / math.sqrt(3))
    for _ in range(3):
        v, f, *_ = subdivide_to_edge(vertices, faces, edge)
        if abs(len(f) / target_facets - 1) < 0.1:
            break
        edge *= math.sqrt(len(f) / target_facets)
    return part_from_arrays(v, f, name=f"freeform-{len(f)}")


def _peak_rss_kb() -> float:
    """This process's peak resident memory (kB): VmHWM, which starts afresh at exec (ru_maxrss on
    Linux keeps the forking parent's, which would charge the bench's own memory to the child)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return float(line.split()[1])
    except OSError:
        pass
    return float(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)


def _scaling_child(target: int, repeats: int) -> None:
    """Run in a fresh process: plan a refined freeform, print JSON with times and peak memory."""
    start = time.perf_counter()
    part = scaled_freeform(target)
    load_ms = (time.perf_counter() - start) * 1000.0
    base_kb = _peak_rss_kb()
    figures = plan_figures(part, ScanParams(), repeats)
    peak_kb = _peak_rss_kb()
    # The planner's own peak: numpy reports its buffers to tracemalloc (one more, untimed run).
    import tracemalloc

    from workbench.plan.pipeline import plan_part

    tracemalloc.start()
    plan_part(part)
    plan_peak_mb = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    print(
        json.dumps(
            {
                "facets": part.facet_count,
                "make_ms": load_ms,
                "plan_ms": figures["plan_ms"],
                "stages_ms": figures["stages_ms"],
                "peak_mb": peak_kb / 1024.0,
                "before_plan_mb": base_kb / 1024.0,
                "plan_peak_mb": plan_peak_mb,
                "regions": figures["totals"]["regions"],
            }
        )
    )


def scaling(targets: list[int], repeats: int) -> list[dict]:
    rows = []
    for target in targets:
        out = subprocess.run(
            [sys.executable, "-m", "workbench.bench", "--scaling-child", str(target), str(repeats)],
            capture_output=True,
            text=True,
            check=True,
        )
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    return rows


def fitted_exponent(xs: list[float], ys: list[float]) -> float:
    """Slope of log(y) against log(x) by least squares."""
    return float(np.polyfit(np.log(xs), np.log(ys), 1)[0])


def load_real_parts() -> tuple[dict, list[str]]:
    """The meshes in shared/parts-real, each scaled so its largest extent is ``REAL_PART_SIZE_MM``
    ({file name: Part}), and a note per file that cannot be loaded (the loader's message)."""
    from workbench.errors import WorkbenchError
    from workbench.part import load_part

    parts, notes = {}, []
    if not REAL_PARTS_DIR.is_dir():
        return parts, notes
    for path in sorted(REAL_PARTS_DIR.iterdir()):
        if path.suffix.lower() not in (".stl", ".obj", ".ply"):
            continue
        try:
            raw = load_part(path)
            parts[path.name] = load_part(path, scale=REAL_PART_SIZE_MM / float(raw.extents_mm.max()))
        except WorkbenchError as exc:
            notes.append(f"{path.name}: {exc}")
    return parts, notes


def real_parts(repeats: int) -> list[tuple[str, dict | str]]:
    """Plan each real mesh scaled to REAL_PART_SIZE_MM; the error message where it cannot be loaded or planned."""
    from workbench.errors import WorkbenchError

    parts, notes = load_real_parts()
    rows: list[tuple[str, dict | str]] = [(n.split(":", 1)[0], n.split(": ", 1)[1]) for n in notes]
    for name, part in parts.items():
        try:
            rows.append((name, plan_figures(part, ScanParams(), repeats)))
        except WorkbenchError as exc:
            rows.append((name, str(exc)))
    return sorted(rows)


def robot_section(repeats: int, parts: tuple[str, ...] = BENCH_PARTS) -> list[str]:
    """IK and collision throughput and the robot stage time per benchmark part (medians)."""
    from workbench.cli import resolve_part
    from workbench.plan.pipeline import plan_part
    from workbench.robot.cell import load_cell
    from workbench.robot.kinematics import RobotModel
    from workbench.robot.program import bench_robot

    cell = load_cell()
    robot = RobotModel.from_cell(cell)
    lines = [
        "",
        "## Robot stages (IRB 6640 cell, default placement; one core)",
        "",
        "IK: damped least squares warm-started pose to pose along each layer path (goal >= 10,000 poses/s); "
        "collision: robot links, scanner housing, part BVH and table with python-fcl (goal >= 20,000 poses/s); "
        "stage: IK with arm-configuration seeds, collision checks of poses and moves, repairs and timing.",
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


def methods_section(quick: bool, out_dir: Path, real: dict) -> list[str]:
    """The article against the alternative planners: table, differences, plots (PNG next to the report).

    The benchmark parts run the robot stages and the simulator (not in quick mode); the real meshes
    only plan: they have no placement made for them in the cell, and their robot figures would
    measure that rather than the planners.
    """
    from workbench.bench_methods import differences, markdown, method_table, plot_methods
    from workbench.cli import resolve_part

    parts = {name: resolve_part(name) for name in BENCH_PARTS}
    repeats = 1 if quick else 5
    table = method_table(parts, repeats=repeats, robot=not quick)
    if not quick and real:
        table += method_table(real, repeats=3, robot=False)
    figures = plot_methods([r for r in table if r["part"] in BENCH_PARTS], out_dir)
    return ["", *markdown(table, differences(table), repeats=repeats, figures=figures).splitlines()]


def _fmt(x: float, digits: int = 1) -> str:
    return f"{x:,.{digits}f}"


def run_bench(quick: bool = False, out: Path = Path("docs/benchmarks.md")) -> str:
    """Run the benchmark, write the markdown report to ``out`` and return it."""
    from workbench.cli import resolve_part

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

    lines += robot_section(repeats=1 if quick else 3, parts=("rotary",) if quick else BENCH_PARTS)
    if quick:
        lines += ui_section(("rotary",), 3, robot=False)
    else:
        lines += ui_section(BENCH_PARTS, 20)

    from workbench.sim.bench import bench_handeye, bench_handeye_lines, bench_sim, bench_sim_lines

    lines += bench_sim_lines(bench_sim(quick=quick))
    lines += bench_handeye_lines(bench_handeye(seeds=5 if quick else 50))

    real_meshes, _ = load_real_parts()
    lines += methods_section(quick, out.parent, real_meshes)

    real = [] if quick else real_parts(5)
    if real:
        lines += [
            "",
            f"## Real meshes (shared/parts-real, each scaled so its largest extent is {REAL_PART_SIZE_MM:.0f} mm)",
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
    from workbench.bench_methods import method_scaling, plot_scaling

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


if __name__ == "__main__":
    if len(sys.argv) >= 2 and sys.argv[1] == "--scaling-child":
        _scaling_child(int(sys.argv[2]), int(sys.argv[3]))
