"""The article's method against the alternative planners (issue 6): table, differences, plots.

:func:`method_table` plans every part with every method of :mod:`workbench.plan.alternatives`, runs
the robot stages on each plan (cycle time) and, when the simulator (``workbench.sim``) exists, its
coverage; :func:`differences` compares ``article`` with each alternative; :func:`markdown` is the
section for docs/benchmarks.md; :func:`plot_methods` and :func:`plot_scaling` write PNGs
(matplotlib, Agg backend). ``workbench bench`` (:mod:`workbench.bench.report`) puts them in docs/benchmarks.md.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from workbench.bench.robustness import robustness, robustness_lines, sign
from workbench.catalog import BENCHMARK_NAMES as BENCH_PARTS
from workbench.errors import WorkbenchError
from workbench.params import ScanParams
from workbench.part import Part
from workbench.plan.alternatives import (
    BOX_GROWTH,
    BOX_OVERLAP_FRACTION,
    KMEANS_MAX_K,
    KMEANS_SEED,
    METHODS,
)
from workbench.plan.alternatives import plan as make_plan

#: Copies of each benchmark part in the round-off tables (:mod:`workbench.bench.robustness`).
ROUND_OFF_COPIES = 16
ROUND_OFF_COPIES_QUICK = 3

#: The article's reported path-length savings against its comparison method (Wu et al.), mm.
ARTICLE_SAVINGS_MM = {"rotary": 804.0, "freeform": 1182.4}


def sim_coverage(plan, program) -> float:
    """Coverage fraction (0..1) of the program by the simulator.

    Profiles at every exported scan pose (:func:`workbench.sim.scanner.simulate_program`, the
    scanner from the plan's parameters), then :func:`workbench.sim.coverage.measure_coverage` of the
    plan's scannable facets: the same measurement for every method.
    """
    from workbench.sim.coverage import measure_coverage
    from workbench.sim.scanner import simulate_program
    scan = simulate_program(program, plan.mesh, params=plan.params)
    return float(measure_coverage(plan, scan, program).overall)


def _median_plan(part: Part, params: ScanParams, method: str, repeats: int):
    """Plan once untimed (imports), then ``repeats`` times: (median total ms, stage medians, plan).

    The ``views`` planner's own stage cache is emptied before each timed run, so its figure is a
    cold plan as the other methods' are (the pipeline's cache is per call already).
    """
    from workbench.plan.views import clear_cache

    plan = make_plan(part, params, method)
    totals, stages = [], {}
    for _ in range(max(1, repeats)):
        clear_cache()
        start = time.perf_counter()
        plan = make_plan(part, params, method)
        totals.append((time.perf_counter() - start) * 1000.0)
        for stage, ms in plan.timings_ms.items():
            stages.setdefault(stage, []).append(ms)
    return statistics.median(totals), {s: statistics.median(v) for s, v in stages.items()}, plan


def method_table(
    parts: dict[str, Part],
    params: ScanParams | None = None,
    repeats: int = 5,
    methods: Sequence[str] = METHODS,
    cell=None,
    robot: bool = True,
) -> list[dict[str, Any]]:
    """One row per part and method: counts, lengths (mm), robot times (s), coverage, planning time (ms).

    ``plan_ms`` is the median wall time of ``plan`` over ``repeats`` runs after one
    untimed run; ``scan_s`` and ``cycle_s`` come from :func:`run_robot_stages` in ``cell`` (default:
    :func:`load_cell`), None with ``robot=False``; ``coverage`` is None with ``robot=False``.
    A method that cannot plan a part (a WorkbenchError) gives a row with only part, method, facets
    and ``error`` (the message); the other functions skip such rows.
    """
    from workbench.export.report import plan_totals

    params = params or ScanParams()
    if robot:
        from workbench.robot.cell import load_cell
        from workbench.robot.program import SCAN, run_robot_stages

        cell = cell if cell is not None else load_cell()
    rows = []
    for name, part in parts.items():
        for method in methods:
            try:
                plan_ms, stages_ms, plan = _median_plan(part, params, method, repeats)
            except WorkbenchError as exc:
                rows.append({"part": name, "method": method, "facets": part.facet_count, "error": str(exc)})
                continue
            t = plan_totals(plan)
            row: dict[str, Any] = {
                "part": name,
                "method": method,
                "facets": part.facet_count,
                "refined": plan.mesh.facet_count,
                "regions": t["regions"],
                "layers": t["layers"],
                "lines": t["lines"],
                "viewpoints": t["viewpoints"],
                "scan_mm": plan.path.scan_length_mm,
                "transit_mm": plan.path.transit_length_mm,
                "path_mm": plan.path.path_length_mm,
                "plan_ms": plan_ms,
                "stages_ms": stages_ms,
                "scan_s": None,
                "cycle_s": None,
                "robot_s": None,
                "scan_reachable": None,
                "lines_exported": None,
                "coverage": None,
                "sim_s": None,
                "error": None,
            }
            if robot:
                start = time.perf_counter()
                program = run_robot_stages(plan, cell)
                scan = program.kind == SCAN
                robot_s = time.perf_counter() - start
                start = time.perf_counter()
                coverage = sim_coverage(plan, program)
                row.update(
                    scan_s=float(program.timing["scan_s"]),
                    cycle_s=float(program.timing["cycle_s"]),
                    robot_s=robot_s,
                    scan_reachable=float(program.reachable[scan].mean()) if scan.any() else 1.0,
                    lines_exported=f"{program.counts['lines_exported']}/{program.counts['lines']}",
                    coverage=coverage,
                    sim_s=None if coverage is None else time.perf_counter() - start,
                )
            rows.append(row)
    return rows


def differences(table: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per part, ``article`` against each other method: alternative minus article.

    Positive ``path_mm`` means the article's path is that much shorter (``path_pct``: in % of the
    article's path); positive ``regions`` that the article needs fewer regions.
    """
    rows = [r for r in table if not r.get("error")]
    out = []
    for part in dict.fromkeys(r["part"] for r in rows):
        mine = [r for r in rows if r["part"] == part]
        base = next((r for r in mine if r["method"] == "article"), None)
        if base is None:
            continue
        for r in mine:
            if r is base:
                continue
            cycle = None if r["cycle_s"] is None or base["cycle_s"] is None else r["cycle_s"] - base["cycle_s"]
            cov = None if r["coverage"] is None or base["coverage"] is None else r["coverage"] - base["coverage"]
            out.append(
                {
                    "part": part,
                    "against": r["method"],
                    "regions": r["regions"] - base["regions"],
                    "path_mm": r["path_mm"] - base["path_mm"],
                    "path_pct": 100.0 * (r["path_mm"] - base["path_mm"]) / base["path_mm"] if base["path_mm"] else 0.0,
                    "scan_mm": r["scan_mm"] - base["scan_mm"],
                    "transit_mm": r["transit_mm"] - base["transit_mm"],
                    "cycle_s": cycle,
                    "coverage": cov,
                }
            )
    return out


def _f(x: float | None, digits: int = 0) -> str:
    return "" if x is None else f"{x:,.{digits}f}"


def markdown(
    table: Sequence[dict[str, Any]],
    diffs: Sequence[dict[str, Any]],
    repeats: int | None = None,
    figures: Sequence[Path | str] = (),
    scaling_rows: Sequence[dict[str, Any]] = (),
    robust: tuple[Sequence[dict[str, Any]], Sequence[dict[str, Any]]] | None = None,
) -> str:
    """The "against alternative planners" section of docs/benchmarks.md.

    ``robust``: (rows, differences) of :func:`workbench.bench.robustness.robustness`; their tables
    follow the one-run differences, and the comparison with the article's figures uses their medians
    and spreads.
    """
    lines = [
        "## The article's method against alternative planners",
        "",
        "Same part, same parameters (defaults), same downstream stages: every method gives a full plan that "
        "the robot stage (IK, collisions, timing) runs on.",
        "",
        "- `article`: the article's pipeline (region division with the merge of neighbours, depth layers, minimum "
        "rectangles, lines clipped to the layer within each strip and turned to the direction with the shortest "
        "layer path, transit ordering).",
        "- `article-rect`: the same, with the lines along the minimum-area rectangle's long side as the article "
        "lays them (no turning).",
        "- `article-unordered`: the same plan with the layers in index order, each entered at its first line "
        "(no transit ordering).",
        f"- `kmeans`: facet normals clustered by area-weighted k-means (scikit-learn, seed {KMEANS_SEED}), the "
        f"smallest k (up to {KMEANS_MAX_K}) whose clusters all keep every facet within theta_T of the cluster's "
        "mean normal; a cluster may be several separate patches. Depth layers as the article; each layer "
        "scanned over its bounding box aligned with the part's X/Y projected on the layer plane, with the "
        "article's fan-aware line count, full-length lines.",
        f"- `box`: the article's regions and layers, each layer's oriented (PCA) bounding box grown by "
        f"{BOX_GROWTH:.0%} per side and sliced every w - overlap = {1 - BOX_OVERLAP_FRACTION:.2f} w (overlap "
        f"{BOX_OVERLAP_FRACTION:.0%} of the nominal w; the spacing ignores the fan), full-length lines "
        "(ROS-Industrial's earlier profilometer planner).",
        "- The baselines keep the article's transit ordering, so their difference to `article` is region "
        "division and rectangles only.",
        "",
        "Scan and cycle time come from the robot stage on the default IRB 6640 cell (cycle: scan at step x rate, "
        "other moves by trapezoidal joint profiles) and time the exported program only (a line with an unreachable or "
        "colliding pose is left out), so they compare methods only where every line is exported. Planning time "
        "is the median of "
        f"{repeats if repeats else 'repeated'} runs after one untimed run, each from nothing cached "
        "(the `views` planner's stage cache emptied too).",
        "",
        "| part | method | regions | layers | lines | viewpoints | scan mm | transit mm | path mm | scan s "
        "| cycle s | scan poses reached | lines exported | coverage | plan ms |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in table:
        if r.get("error"):
            lines.append(f"| {r['part']} | {r['method']} | not planned: {r['error']} |" + " |" * 12)
            continue
        reached = "" if r["scan_reachable"] is None else f"{100 * r['scan_reachable']:.1f} %"
        coverage = "" if r["coverage"] is None else f"{100 * r['coverage']:.2f} %"
        lines.append(
            f"| {r['part']} | {r['method']} | {r['regions']} | {r['layers']} | {r['lines']} | {r['viewpoints']:,} "
            f"| {_f(r['scan_mm'])} | {_f(r['transit_mm'])} | {_f(r['path_mm'])} | {_f(r['scan_s'], 1)} "
            f"| {_f(r['cycle_s'], 1)} | {reached} | {r['lines_exported'] or ''} | {coverage} | {_f(r['plan_ms'], 1)} |"
        )
    if any(r.get("coverage") is None for r in table if not r.get("error")):
        lines += ["", "Blank robot and coverage cells: the robot stage and the simulator did not run for that row "
                  "(`--quick`, or a real mesh, which has no placement made for it in the cell)."]
    if any(r.get("coverage") is not None for r in table):
        lines += ["", "Coverage: the simulated scanner (`workbench.sim`) takes a profile at every exported scan pose; "
                  "the measured fraction of the scannable area (area-uniform samples, see `workbench/sim/coverage.py`)."]
    lines += [
        "",
        "Differences, alternative minus article (positive: the article needs fewer regions / a shorter path), "
        "one run on each part as given" + ("; the round-off tables below give their spread and sign." if robust else ":"),
        "",
        "| part | against | regions | path mm | path % of the article's | scan mm | transit mm | cycle s "
        "| coverage (points) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for d in diffs:
        cycle = "" if d["cycle_s"] is None else f"{d['cycle_s']:+.1f}"
        cov = "" if d["coverage"] is None else f"{100 * d['coverage']:+.2f}"
        lines.append(
            f"| {d['part']} | {d['against']} | {d['regions']:+d} | {d['path_mm']:+,.0f} | {d['path_pct']:+.1f} "
            f"| {d['scan_mm']:+,.0f} | {d['transit_mm']:+,.0f} | {cycle} | {cov} |"
        )
    if robust:
        lines += ["", *robustness_lines(list(robust[0]), list(robust[1]))]
    lines += ["", "Against the article's own figures (its comparison was the method of Wu et al., not these baselines; "
              "our parts reproduce the article's geometry but not its unprinted sizes):", ""]
    spread_of = {(d["part"], d["against"]): d for d in (robust[1] if robust else ())}
    for part, saving in ARTICLE_SAVINGS_MM.items():
        mine = [d for d in diffs if d["part"] == part and d["against"] in ("kmeans", "box")]
        if not mine:
            continue
        said = []
        for d in mine:
            r = spread_of.get((part, d["against"]))
            if r is None:
                said.append(f"{d['path_mm']:+,.0f} mm against `{d['against']}` ({d['regions']:+d} regions)")
                continue
            (med, low, high), regions = r["path_mm"], r["regions"]
            said.append(f"{med:+,.0f} mm against `{d['against']}` (median of {r['copies']} copies, {low:+,.0f}.."
                        f"{high:+,.0f}, sign {sign(low, high)}; regions {regions[0]:+.0f})")
        lines.append(f"- {part}: the article reports a path {saving:,.1f} mm shorter and fewer regions; here "
                     f"{'; '.join(said)}.")
    if scaling_rows:
        from workbench.bench.common import fitted_exponent

        lines += ["", "Planning time against facet count (the freeform patch refined), per method:", "",
                  "| method | facets | plan ms |", "|---|---|---|"]
        for r in scaling_rows:
            lines.append(f"| {r.get('method', 'article')} | {r['facets']:,} | {_f(r['plan_ms'], 1)} |")
        by_method = _group(scaling_rows)
        fits = [f"`{m}` {fitted_exponent([r['facets'] for r in rs], [r['plan_ms'] for r in rs]):.2f}"
                for m, rs in by_method.items() if len(rs) >= 2]
        if fits:
            lines += ["", "Fitted exponents (log-log least squares): " + ", ".join(fits) + "."]
    for fig in figures:
        name = Path(fig).name
        lines += ["", f"![{Path(name).stem}]({name})"]
    lines.append("")
    return "\n".join(lines)


def _group(rows: Iterable[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    out: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        out.setdefault(r.get("method", "article"), []).append(r)
    return out


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_methods(table: Sequence[dict[str, Any]], out_dir: Path) -> list[Path]:
    """methods_path.png (scan + transit length per part and method, stacked) and methods_counts.png
    (regions, lines and cycle time per part and method)."""
    import numpy as np

    plt = _pyplot()
    table = [r for r in table if not r.get("error")]
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    parts = list(dict.fromkeys(r["part"] for r in table))
    methods = list(dict.fromkeys(r["method"] for r in table))
    cell = {(r["part"], r["method"]): r for r in table}
    x = np.arange(len(parts))
    width = 0.8 / max(1, len(methods))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for j, m in enumerate(methods):
        scan = [cell[p, m]["scan_mm"] if (p, m) in cell else 0.0 for p in parts]
        transit = [cell[p, m]["transit_mm"] if (p, m) in cell else 0.0 for p in parts]
        pos = x + (j - (len(methods) - 1) / 2) * width
        c = colours[j % len(colours)]
        ax.bar(pos, scan, width, color=c, label=f"{m} (scan)")
        ax.bar(pos, transit, width, bottom=scan, color=c, alpha=0.45, hatch="//", label=f"{m} (transit)")
    ax.set_xticks(x, parts)
    ax.set_ylabel("path length, mm")
    ax.set_title("Path length per method: scan (solid) + transit (hatched)")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    first = out_dir / "methods_path.png"
    fig.savefig(first, dpi=120)
    plt.close(fig)

    keys = [("regions", "regions"), ("lines", "scan lines"), ("cycle_s", "cycle time, s")]
    fig, axes = plt.subplots(1, len(keys), figsize=(12, 4))
    for ax, (key, label) in zip(axes, keys, strict=True):
        for j, m in enumerate(methods):
            values = [cell[p, m][key] if (p, m) in cell and cell[p, m][key] is not None else 0.0 for p in parts]
            ax.bar(x + (j - (len(methods) - 1) / 2) * width, values, width, color=colours[j % len(colours)], label=m)
        ax.set_xticks(x, parts)
        ax.set_title(label)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    second = out_dir / "methods_counts.png"
    fig.savefig(second, dpi=120)
    plt.close(fig)
    return [first, second]


def method_scaling(targets: Sequence[int], methods: Sequence[str] = METHODS, repeats: int = 1) -> list[dict[str, Any]]:
    """Planning time (median ms) of each method on the freeform patch refined to about each target.

    In this process (no peak memory: ``workbench.bench.planning.scaling`` measures that for the article).
    """
    from workbench.bench.common import scaled_freeform

    rows = []
    for target in targets:
        part = scaled_freeform(target)
        for method in methods:
            plan_ms, stages_ms, plan = _median_plan(part, ScanParams(), method, repeats)
            rows.append({"method": method, "facets": part.facet_count, "plan_ms": plan_ms, "stages_ms": stages_ms,
                         "regions": plan.segmentation.region_count})
    return rows


def plot_scaling(rows: Sequence[dict[str, Any]], out_dir: Path) -> Path:
    """scaling.png: log-log plan time against facets, one series per ``method`` (default "article"),
    each with its least-squares line and fitted exponent in the legend; beside it the planner's
    peak allocation (``plan_peak_mb``) for the rows that have it."""
    import numpy as np

    from workbench.bench.common import fitted_exponent

    plt = _pyplot()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with_memory = [r for r in rows if r.get("plan_peak_mb")]
    fig, axes = plt.subplots(1, 2 if with_memory else 1, figsize=(11.5 if with_memory else 6.5, 4.5), squeeze=False)

    def series(ax, groups: dict[str, list[dict[str, Any]]], key: str) -> None:
        for method, rs in groups.items():
            xs = np.array([r["facets"] for r in rs], dtype=float)
            ys = np.array([r[key] for r in rs], dtype=float)
            if len(rs) >= 2:
                k = fitted_exponent(list(xs), list(ys))
                c = np.polyfit(np.log(xs), np.log(ys), 1)[1]
                line = ax.loglog(xs, ys, "o", label=f"{method}: exponent {k:.2f}")[0]
                grid = np.geomspace(xs.min(), xs.max(), 20)
                ax.loglog(grid, np.exp(c) * grid**k, "-", color=line.get_color(), alpha=0.6)
            else:
                ax.loglog(xs, ys, "o", label=method)
        ax.set_xlabel("facets")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)

    ax = axes[0][0]
    series(ax, _group(rows), "plan_ms")
    ax.set_ylabel("planning time, ms")
    ax.set_title("Planning time against facet count (log-log)")
    if with_memory:
        ax = axes[0][1]
        series(ax, _group(with_memory), "plan_peak_mb")
        ax.set_ylabel("peak allocation while planning, MB")
        ax.set_title("Planner's peak memory (tracemalloc, log-log)")
    fig.tight_layout()
    path = out_dir / "scaling.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def methods_section(quick: bool, out_dir: Path, real: dict) -> list[str]:
    """The article against the alternative planners: table, differences, plots (PNG next to the report).

    The benchmark parts run the robot stages and the simulator (not in quick mode); the real meshes
    only plan: they have no placement made for them in the cell, and their robot figures would
    measure that rather than the planners.
    """
    from workbench.catalog import resolve_part

    parts = {name: resolve_part(name) for name in BENCH_PARTS}
    repeats = 1 if quick else 5
    table = method_table(parts, repeats=repeats, robot=not quick)
    if not quick and real:
        table += method_table(real, repeats=3, robot=False)
    figures = plot_methods([r for r in table if r["part"] in BENCH_PARTS], out_dir)
    robust = robustness(parts, METHODS, ROUND_OFF_COPIES_QUICK if quick else ROUND_OFF_COPIES)
    return ["", *markdown(table, differences(table), repeats=repeats, figures=figures, robust=robust).splitlines()]
