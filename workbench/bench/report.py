"""``workbench bench``: the report. Runs every section (planning, robot, browser, simulator, methods,
real meshes, scaling) and writes docs/benchmarks.md.

The machine is shared and noisy, so every figure is a median over repeated runs, and the scaling
runs each size in a fresh process so its peak memory is its own.
"""

from __future__ import annotations

import os
import statistics
from collections.abc import Callable
from pathlib import Path

from workbench.bench import SECTIONS
from workbench.bench.common import (
    REAL_PART_SIZE_MM,
    fitted_exponent,
    goal_mark,
    load_real_parts,
    machine_info,
)
from workbench.bench.common import fmt as _fmt
from workbench.bench.methods import method_scaling, methods_section, plot_scaling
from workbench.bench.planning import plan_figures, real_parts, scaling
from workbench.bench.simulator import bench_handeye, bench_handeye_lines, bench_sim, bench_sim_lines
from workbench.catalog import BENCHMARK_NAMES as BENCH_PARTS
from workbench.errors import ParameterError
from workbench.params import ScanParams
from workbench.part import Part
from workbench.plan.alternatives import DEFAULT_METHOD
from workbench.progress import Progress, no_progress

#: Goals the report marks (the issues' figures): plan time of a benchmark part (ms), IK poses/s,
#: robot stages (s), browser re-plan median (ms), scaling (facets: plan ms), peak memory at 1M
#: facets (MB) and the largest fitted exponent that counts as near-linear growth.
GOAL_PLAN_MS = 50.0
GOAL_IK_POSES_PER_S = 100_000
GOAL_ROBOT_STAGES_S = 3.0
GOAL_REPLAN_MS = 150.0
GOAL_SCALING_MS = {100_000: 1_000.0, 1_000_000: 10_000.0}
GOAL_PEAK_MB_1M = 2048.0
GOAL_NEAR_LINEAR_EXPONENT = 1.2
GOAL_PAGE_READY_S = 5.0


def safety_section(quick: bool, real_meshes: Path | None) -> list[str]:
    """Every exported move of the safe-program parts re-checked at 0.1 deg (the rotary part at
    0.5 deg when ``quick``), and a U-channel of the real meshes when ``real_meshes`` holds one; planned
    by the article's method and (rows named by it) by the default planner."""
    from workbench.bench.robot import SAFETY_PARTS, bench_safety, safety_lines
    from workbench.catalog import resolve_part
    from workbench.plan.alternatives import plan
    from workbench.robot.cell import load_cell
    from workbench.robot.kinematics import RobotModel

    cell = load_cell()
    robot = RobotModel.from_cell(cell)
    parts = {n: resolve_part(n) for n in (("rotary",) if quick else SAFETY_PARTS)}
    if not quick:
        real, _ = load_real_parts(real_meshes)
        parts.update({n: p for n, p in real.items() if "channel" in n.lower().replace("-", "_")})
    step = 0.5 if quick else 0.1
    methods = ("article",) if quick or DEFAULT_METHOD == "article" else ("article", DEFAULT_METHOD)
    rows = [bench_safety(name if method == "article" else f"{name} ({method})", plan(part, None, method), cell, robot,
                         joint_step_deg=step)
            for method in methods for name, part in parts.items()]
    return safety_lines(rows, cell, joint_step_deg=step)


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
    from workbench.machined import MACHINED_PARTS
    from workbench.plan.pipeline import plan_part

    ik = bench_ik(poses=20_000 if quick else 100_000, dls_poses=500 if quick else 2_000)
    names = ("rotary",) if quick else (*BENCH_PARTS, *MACHINED_PARTS)  # the machined parts: partly reachable
    stages = bench_robot_stages({n: plan_part(resolve_part(n)) for n in names})
    if not quick:  # the default planner's plans of the machined suite too
        from workbench.plan.alternatives import DEFAULT_METHOD, plan

        stages.update(bench_robot_stages({f"{n} ({DEFAULT_METHOD})": plan(resolve_part(n), None, DEFAULT_METHOD)
                                          for n in MACHINED_PARTS}))  # fmt: skip
    met = goal_mark(ik["solve_all_poses_per_s"] >= GOAL_IK_POSES_PER_S)
    lines = [
        "",
        "## Inverse kinematics and robot stage time (default cell, one core)",
        "",
        f"IK on {ik['poses']:,} reachable poses: all 8 configurations at once (closed-form OPW, joint limits) "
        f"**{ik['solve_all_poses_per_s']:,.0f} poses/s** (CPU time: {ik['solve_all_poses_per_s_cpu']:,.0f}; goal "
        f">= {GOAL_IK_POSES_PER_S:,}: {met}); followed along lines and checked by the URDF's forward kinematics "
        f"{ik['closed_poses_per_s']:,.0f} poses/s; pinocchio's damped least squares {ik['dls_poses_per_s']:,.0f} "
        f"poses/s ({ik['speedup']:.0f} x slower). Closed form: {100 * ik['closed_success_fraction']:.1f} % solved, "
        f"largest position error {ik['closed_max_pos_err_mm']:.2g} mm.",
        "",
        f"Robot stages (IK, collisions with the clearance, repairs, moves, timing) per part (the benchmark "
        f"parts, then the machined suite, whose lines are partly reachable even at the default placement), "
        f"planned by the article's method, then the machined suite planned by the default planner (named); "
        f"\"partly reachable\" is the part at {PARTLY_REACHABLE_PLACEMENT} (1,000 mm further out). "
        f"Goal <= {GOAL_ROBOT_STAGES_S:g} s.",
        "",
        "| part / placement | poses reached | lines exported | robot stages s | CPU s | goal |",
        "|---|---|---|---|---|---|",
    ]
    for key, r in stages.items():
        lines.append(
            f"| {key} | {100 * r['reachable_fraction']:.1f}% | {r['lines_exported']}/{r['lines']} "
            f"| {r['robot_stage_s']:.2f} | {r['robot_stage_cpu_s']:.2f} | {goal_mark(r['robot_stage_s'] <= GOAL_ROBOT_STAGES_S)} |"
        )
    return lines


def machined_section(quick: bool, real_meshes: Path | None) -> list[str]:
    """Every planner on the machined-parts suite (and the real meshes), with simulated coverage."""
    from workbench.bench.machined import (
        CHECK_DIRECTIONS,
        bench_machined,
        bench_machined_goal_lines,
        bench_machined_lines,
        bench_machined_visibility_lines,
        machined_parts,
    )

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
        "",
        "What some admissible view sees at all (a scanner axis within theta_T of the facet normal, the segment "
        "from the surface to the best distance H along it free of the part, and the scanner's tool, its laser "
        "source there, clear of the part at one of four turns about the axis): the `views` planner's estimate "
        f"(its candidate axes) and an independent check over {CHECK_DIRECTIONS:,} directions spread evenly over "
        "the sphere. What neither sees is occluded for this scanner and theta_T, whatever the plan; it bounds "
        "the coverage of the scannable area.",
        "",
        *bench_machined_visibility_lines(rows),
        "",
        *bench_machined_goal_lines(rows),
    ]


def ui_section(parts: tuple[str, ...], changes: int, robot: bool = True) -> list[str]:
    """Slider change -> scene update sent, per benchmark part (the browser workbench, in-process)."""
    from workbench.bench.browser import measure_replan_latency

    lines = [
        "",
        "## Browser workbench: slider change to scene update",
        "",
        f"A theta_T change (distinct values, {changes} changes, each planned to completion) with the browser's "
        f"default planner ({DEFAULT_METHOD}) on a server started in "
        "process with a websocket client attached: time from the change to the geometry wave's messages "
        f"flushed (goal <= {GOAL_REPLAN_MS:g} ms median), and the bytes sent for that update. The robot wave (IK, "
        "collisions, timing) follows on its own thread and is timed separately.",
        "",
        f"| part | median ms (goal <= {GOAL_REPLAN_MS:g}) | goal | p90 ms | max ms | plan ms | client received ms "
        "| update KB | robot wave ms |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name in parts:
        r = measure_replan_latency(name, n=changes, slider="theta_t", robot=robot)

        def cell(key: str, scale: float = 1.0, r: dict = r) -> str:
            return "n/a" if r.get(key) is None else _fmt(r[key] / scale)

        lines.append(
            f"| {name} | {cell('median_ms')} "
            f"| {goal_mark(None if r.get('median_ms') is None else r['median_ms'] <= GOAL_REPLAN_MS)} | {cell('p90_ms')} | {cell('max_ms')} | {cell('median_plan_ms')} "
            f"| {cell('median_received_ms')} | {cell('median_wire_bytes', 1024)} | {cell('median_robot_wave_ms')} |"
        )
        if r.get("errors"):
            lines.append(f"| {name}: server errors: {'; '.join(map(str, r['errors']))[:200]} | | | | | | | | |")
    if robot:
        lines += page_ready_lines()
    return lines


def page_ready_lines(runs: int = 5) -> list[str]:
    """Page-ready time of the browser (headless Chromium), with and without the robot drawn."""
    from workbench.bench.browser import measure_page_ready

    lines = ["", f"Page ready (goal <= {GOAL_PAGE_READY_S:g} s): headless Chromium (SwiftShader WebGL, 1280 x 800) opening the page of an "
             "app that has planned the airfoil, until our panel shows, the websocket is quiet (the scene received) and "
             f"two frames are drawn; median and max of {runs} fresh pages.", "",
             "| app | median s | goal | max s | panel shown s | received KB |", "|---|---|---|---|---|---|"]  # fmt: skip
    for robot in (True, False):
        try:
            r = measure_page_ready("airfoil", runs=runs, robot=robot)
        except RuntimeError as exc:
            return [*lines[:3], f"Not measured: {exc}."]
        lines.append(f"| {'with the robot' if robot else 'without the robot'} | {r['median_ready_s']:.2f} "
                     f"| {goal_mark(r['median_ready_s'] <= GOAL_PAGE_READY_S)} | {r['max_ready_s']:.2f} | {r['median_gui_s']:.2f} | {r['median_received_bytes'] / 1024:.0f} |")
    return lines


def planning_section(parts: dict[str, Part], repeats: int, params: ScanParams | None = None,
                     method: str = "article") -> list[str]:
    """The report's first section: per part the plan's counts, lengths (mm), scan time and its lower
    bound (s), efficiency (:func:`plan_figures`), plan time against its goal, re-plan times; then the
    median time per stage. ``method``: the planner (the article's: its plan-time goal is that method's;
    the ``methods`` section has every planner side by side)."""
    params = params or ScanParams()
    lines = [
        f"## Planning the benchmark parts ({method} method; defaults: w {params.scan_width_mm:g}, H {params.standoff_mm:g}, "
        f"h {params.depth_of_field_mm:g} mm, step {params.step_mm:g} mm, {params.rate_hz:g} Hz, "
        f"theta_T {params.theta_t_deg:g} deg)",
        "",
        "| part | facets | regions | layers | lines | viewpoints | scan mm | transit mm | path mm | scan s "
        f"| lower bound s | efficiency | plan ms | goal <= {GOAL_PLAN_MS:g} ms | re-plan after step ms "
        "| after theta_T ms |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    stage_rows = []
    for name, part in parts.items():
        fig = plan_figures(part, params, repeats, method)
        t, e = fig["totals"], fig["efficiency"]
        lines.append(
            f"| {name} | {fig['facets']} | {t['regions']} | {t['layers']} | {t['lines']} | {t['viewpoints']} "
            f"| {_fmt(t['scan_length_mm'], 0)} | {_fmt(t['transit_length_mm'], 0)} | {_fmt(t['path_length_mm'], 0)} "
            f"| {_fmt(t['scan_time_s'])} | {_fmt(e['scan_time_lower_bound_s'])} | {e['scan_efficiency']:.3f} "
            f"| {_fmt(fig['plan_ms'])} | {goal_mark(fig['plan_ms'] <= GOAL_PLAN_MS)} | {_fmt(fig['replan_step_ms'])} "
            f"| {_fmt(fig['replan_theta_ms'])} |"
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
    return lines


def _nearest_row(rows: list[dict], facets: int) -> dict | None:
    """The scaling row within 20 % of ``facets`` (the patch is refined to about each target), or None."""
    near = [r for r in rows if abs(r["facets"] / facets - 1) <= 0.2]
    return min(near, key=lambda r: abs(r["facets"] - facets)) if near else None


def scaling_section(rows: list[dict], method: str = "article", heading: bool = True) -> list[str]:
    """The scaling table of :func:`workbench.bench.planning.scaling` rows planned by ``method``, its
    fitted exponents and each goal marked (not measured where this run has no row for it); ``heading``:
    the section's heading and its note on memory first (once per section)."""
    exponent = fitted_exponent([r["facets"] for r in rows], [r["plan_ms"] for r in rows])

    def mb(x: float | None) -> str:
        return "n/a" if x is None else _fmt(x, 0)

    lines = [
        "",
        "## Scaling with facet count (the freeform patch refined; each size in a fresh process)",
        "",
        "Memory: *planning's peak RSS* is the process's peak while planning (peak reset once the part is built, "
        "Linux clear_refs, after the heap freed by making it is handed back) less its resident size just before: "
        "what planning alone adds. The planner's peak "
        "allocation is what tracemalloc sees (numpy buffers and Python objects, not C++ libraries' own). The "
        "process peak includes making the part (refining the patch).",
    ] if heading else []
    lines += [
        "",
        f"`{method}` planner:",
        "",
        "| facets | plan ms | segment ms | refine ms | planning's peak RSS MB | planner's peak allocation MB "
        "(tracemalloc) | RSS before planning MB | process peak RSS MB (making the part included) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['facets']:,} | {_fmt(r['plan_ms'])} | {_fmt(r['stages_ms']['segment'])} "
            f"| {_fmt(r['stages_ms']['refine'])} | {mb(r.get('plan_rss_peak_mb'))} | {mb(r['plan_peak_mb'])} "
            f"| {mb(r['before_plan_mb'])} | {mb(r['peak_mb'])} |"
        )
    mem_exponent = fitted_exponent([r["facets"] for r in rows], [r["plan_peak_mb"] for r in rows])
    rss = [(r["facets"], r.get("plan_rss_peak_mb")) for r in rows]
    rss_exponent = ""
    if len(rss) >= 2 and all(mb is not None and mb > 0 for _, mb in rss):
        rss_exponent = f"; of planning's peak RSS: {fitted_exponent(*map(list, zip(*rss, strict=True))):.2f}"
    goals = []
    for facets, goal_ms in GOAL_SCALING_MS.items():
        row = _nearest_row(rows, facets)
        got = "no row in this run" if row is None else f"{_fmt(row['plan_ms'] / 1000.0, 2)} s"
        goals.append(f"- Goal: {facets:,} facets planned in <= {goal_ms / 1000.0:g} s: {got}, "
                     f"{goal_mark(None if row is None else row['plan_ms'] <= goal_ms)}.")
    row = _nearest_row(rows, 1_000_000)
    got = "no row in this run" if row is None else f"{_fmt(row['peak_mb'], 0)} MB (the whole process)"
    goals.append(f"- Goal: 1,000,000 facets in <= {GOAL_PEAK_MB_1M / 1024:g} GB peak memory: {got}, "
                 f"{goal_mark(None if row is None else row['peak_mb'] <= GOAL_PEAK_MB_1M)}.")
    goals.append(f"- Goal: near-linear growth (fitted exponent <= {GOAL_NEAR_LINEAR_EXPONENT:g}): {exponent:.2f}, "
                 f"{goal_mark(exponent <= GOAL_NEAR_LINEAR_EXPONENT if len(rows) >= 2 else None)}.")
    return lines + [
        "",
        f"Fitted exponent of plan time against facets (log-log least squares): **{exponent:.2f}**; of the "
        f"planner's peak allocation: {mem_exponent:.2f}{rss_exponent}.",
        "",
        *goals,
        "",
    ]


def real_meshes_section(rows: list[tuple[str, dict | str]], folder: str) -> list[str]:
    """The real meshes' table of :func:`workbench.bench.planning.real_parts` rows (a row's message
    where the mesh could not be loaded or planned), a row per mesh and method, in file order;
    ``folder`` names where they came from. With the default planner's rows, its transit <= scan goal."""
    lines = [
        "",
        f"## Real meshes ({folder}, each scaled so its largest extent is {REAL_PART_SIZE_MM:.0f} mm)",
        "",
        "| file | method | facets | refined | regions | layers | lines | viewpoints | scan mm | transit mm "
        "| transit/scan | path mm | plan ms |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    ratios = []
    for name, fig in sorted(rows, key=lambda r: r[0]):
        if isinstance(fig, str):
            lines.append(f"| {name} | | not planned: {fig} | | | | | | | | | | |")
            continue
        t = fig["totals"]
        ratio = t["transit_length_mm"] / max(t["scan_length_mm"], 1e-9)
        if fig["method"] == DEFAULT_METHOD:
            ratios.append(ratio)
        lines.append(
            f"| {name} | {fig['method']} | {fig['facets']} | {fig['refined']} | {t['regions']} | {t['layers']} "
            f"| {t['lines']} | {t['viewpoints']} | {_fmt(t['scan_length_mm'], 0)} | {_fmt(t['transit_length_mm'], 0)} "
            f"| {ratio:.2f} | {_fmt(t['path_length_mm'], 0)} | {_fmt(fig['plan_ms'])} |"
        )
    if ratios:
        met = sum(r <= 1.0 for r in ratios)
        lines += ["", f"- Goal (issue 9): transit <= scan with the default planner (`{DEFAULT_METHOD}`) on every real "
                      f"mesh: on {met} of {len(ratios)}; {goal_mark(met == len(ratios))}."]
    return lines


def _section_runners(quick: bool, out: Path, real_meshes: Path | None) -> dict[str, Callable[[], list[str]]]:
    """Each section's name to a function that runs it and returns its markdown lines."""
    from workbench.catalog import resolve_part

    repeats = 3 if quick else 9
    real_loaded: list = []

    def real_parts_loaded() -> tuple:
        if not real_loaded:
            real_loaded.append(load_real_parts(real_meshes))
        return real_loaded[0]

    def simulator() -> list[str]:
        return bench_sim_lines(bench_sim(quick=quick)) + bench_handeye_lines(bench_handeye(seeds=5 if quick else 50))

    def step() -> list[str]:
        from workbench.bench.step import step_section

        return step_section(quick)

    def placement() -> list[str]:
        from workbench.bench.placement import placement_section

        return placement_section(quick)

    def ordering() -> list[str]:
        from workbench.bench.ordering import ordering_section

        return ["", *ordering_section(quick)]

    def real() -> list[str]:
        loaded, notes = real_parts_loaded()
        rows = [] if quick else real_parts(loaded, notes, 5)
        if rows and DEFAULT_METHOD != "article":  # the default planner's rows beside the article's
            rows += real_parts(loaded, [], 3, DEFAULT_METHOD)
        return real_meshes_section(rows, f"{real_meshes.parent.name}/{real_meshes.name}") if rows else []

    def scaling_lines() -> list[str]:
        targets = [10_000, 100_000] if quick else [10_000, 100_000, 300_000, 1_000_000]
        rows = scaling(targets, 1 if quick else 3)
        lines = scaling_section(rows)
        scaling_rows = [{**r, "method": "article"} for r in rows]
        if DEFAULT_METHOD != "article":  # the default planner's own rows and goals
            default_rows = scaling(targets, 1, DEFAULT_METHOD)
            lines += scaling_section(default_rows, DEFAULT_METHOD, heading=False)
            scaling_rows += default_rows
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
        return lines + [f"![scaling]({plot_scaling(scaling_rows, out.parent).name})", ""]

    return {
        "planning": lambda: planning_section({name: resolve_part(name) for name in BENCH_PARTS}, repeats),
        "robot": lambda: robot_section(repeats=1 if quick else 3, parts=("rotary",) if quick else BENCH_PARTS),
        "ik": lambda: ik_section(quick),
        "safety": lambda: safety_section(quick, real_meshes),
        "browser": lambda: ui_section(("rotary",), 3, robot=False) if quick else ui_section(BENCH_PARTS, 20),
        "simulator": simulator,
        "step": step,
        "methods": lambda: methods_section(quick, out.parent, real_parts_loaded()[0]),
        "machined": lambda: machined_section(quick, real_meshes),
        "placement": placement,
        "ordering": ordering,
        "real": real,
        "scaling": scaling_lines,
    }


#: The report's last line starts so (the load average when the full run ended).
CLOSING_LOAD = "1-min load average at the end of the run:"


def _blocks(text: str) -> list[list[str]]:
    """``text`` cut before each ``## `` heading: the preamble first, then one block per heading."""
    blocks: list[list[str]] = [[]]
    for line in text.splitlines():
        if line.startswith("## "):
            blocks.append([])
        blocks[-1].append(line)
    return blocks


def _heading_key(line: str) -> str:
    """A heading without its parenthesised parameters: how a re-run section finds its old block."""
    return line.split(" (")[0].strip()


def splice_sections(old_text: str, new_lines: list[str], note: str) -> str:
    """``old_text`` (a report) with the blocks whose headings ``new_lines`` holds replaced by the new
    blocks (matched by heading without its parameters), each new block headed by ``note``; a new block
    without an old one is appended, the closing load line stays last."""
    closing = [line for line in old_text.splitlines() if line.startswith(CLOSING_LOAD)]
    old = _blocks("\n".join(line for line in old_text.splitlines() if not line.startswith(CLOSING_LOAD)))
    new = _blocks("\n".join(new_lines))[1:]
    by_key = {_heading_key(b[0]): b for b in new}
    out: list[list[str]] = [old[0]]
    used: set[str] = set()
    for block in old[1:]:
        key = _heading_key(block[0])
        if key in by_key and key not in used:
            fresh = by_key[key]
            out.append([fresh[0], "", note, *fresh[1:]])
            used.add(key)
        else:
            out.append(block)
    for key, block in by_key.items():
        if key not in used:
            out.append([block[0], "", note, *block[1:]])
    return "\n".join([*("\n".join(b) for b in out), *closing, ""])


def run_bench(quick: bool = False, out: Path = Path("docs/benchmarks.md"), real_meshes: Path | None = None,
              progress: Progress = no_progress, only: tuple[str, ...] = ()) -> str:
    """Run the benchmark, write the markdown report to ``out`` and return it.

    ``real_meshes``: a folder of real meshes to plan too (``--real-meshes``; skipped in quick mode);
    ``progress(fraction, label)`` hears each section start (:mod:`workbench.progress`). ``only``: run
    these sections (names in :data:`SECTIONS`) and replace them in the report already at ``out``
    (a report of only these when there is none).
    """
    unknown = sorted(set(only) - set(SECTIONS))
    if unknown:
        raise ParameterError(f"no bench section {', '.join(unknown)}: choose from {', '.join(SECTIONS)}")
    runners = _section_runners(quick, out, real_meshes)
    names = [name for name in SECTIONS if not only or name in only]
    info = machine_info()
    load_start = os.getloadavg()[0]
    body: list[str] = []
    for k, name in enumerate(names):
        progress(k / len(names), f"bench: {name}")
        body += runners[name]()
    load_end = os.getloadavg()[0]
    if only and out.exists():
        note = (f"*This section re-run alone (`workbench bench --only {','.join(names)}`) on {info['date']}; "
                f"1-min load average {load_start:.2f} at its start, {load_end:.2f} at its end.*")
        text = splice_sections(out.read_text(), body, note)
    else:
        head = [
            "# Benchmarks",
            "",
            f"Generated by `workbench bench{' --quick' if quick else ''}` on {info['date']}: {info['cores']} cores, "
            f"Python {info['python']}, {info['platform']}.",
            f"Packages: {info['packages']}.",
            "",
            f"Every time is the median of {3 if quick else 9} runs with an empty cache unless it says otherwise; "
            "the machine is shared, so compare figures within one report. How idle it was: the 1-min load "
            f"average {load_start:.2f} at the start (the end's is the report's last line).",
            "",
            *(["**Quick run** (`--quick`, for CI): the robot and browser figures on the rotary part only, the "
               "baselines without robot and simulator, no real meshes, scaling to 100k facets. `workbench bench` "
               "runs it all.", ""] if quick else []),
        ]
        text = "\n".join([*head, *body, f"{CLOSING_LOAD} {load_end:.2f}.", ""])
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(text)
    return text
