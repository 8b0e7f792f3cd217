"""Planning figures: time per benchmark part and stage, re-plan times, real meshes, and scaling with
the facet count (each size in a fresh process: ``python -m workbench.bench.planning --scaling-child``)."""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time

from workbench.bench.common import (
    median_ms,
    peak_rss_kb,
    release_free_memory,
    reset_peak_rss,
    rss_kb,
    scaled_freeform,
)
from workbench.params import ScanParams


def plan_figures(part, params: ScanParams, repeats: int, method: str) -> dict:
    """Median full-plan time with ``method`` (fresh cache each run, the ``views`` planner's stage cache
    emptied too), per-stage medians, re-plan times (cache warm), and the plan's figures."""
    from workbench.export.report import efficiency, plan_totals
    from workbench.plan.alternatives import plan as make_plan
    from workbench.plan.pipeline import STAGES, Pipeline
    from workbench.plan.views import clear_cache

    stage_times: dict[str, list[float]] = {s: [] for s in STAGES}
    totals, plan = [], None
    for _ in range(repeats):
        clear_cache()
        plan = make_plan(part, params, method)
        totals.append(plan.timings_ms["total"])
        for s in STAGES:
            stage_times[s].append(plan.timings_ms[s])
    pipeline = Pipeline()
    make_plan(part, params, method, pipeline=pipeline)
    stepped = ScanParams(**{**params.as_dict(), "step_mm": params.step_mm * 1.5})
    step_ms, _ = median_ms(lambda: make_plan(part, stepped, method, pipeline=pipeline), 1)
    turned = ScanParams(**{**params.as_dict(), "theta_t_deg": params.theta_t_deg + 1})
    theta_ms, _ = median_ms(lambda: make_plan(part, turned, method, pipeline=pipeline), 1)
    return {
        "method": method,
        "facets": part.facet_count,
        "refined": plan.mesh.facet_count,
        "plan_ms": statistics.median(totals),
        "stages_ms": {s: statistics.median(v) for s, v in stage_times.items()},
        "replan_step_ms": step_ms,
        "replan_theta_ms": theta_ms,
        "totals": plan_totals(plan),
        "efficiency": efficiency(plan),
    }


def _scaling_child(target: int, repeats: int, method: str = "article") -> None:
    """Run in a fresh process: plan a refined freeform with ``method``, print JSON with times and peak memory.

    Memory of planning alone: once the part is built and the heap it freed handed back
    (:func:`release_free_memory`), the process's peak RSS is reset to its current size
    (:func:`reset_peak_rss`), so the peak after planning less the RSS before it is what planning
    added (``plan_rss_peak_mb``, None where the peak cannot be reset); ``plan_peak_mb`` is the
    planner's peak allocation seen by tracemalloc (numpy's buffers and Python objects, not C++
    libraries' own), one more untimed run; ``peak_mb`` is the whole process's peak, making the part
    included.
    """
    start = time.perf_counter()
    part = scaled_freeform(target)
    load_ms = (time.perf_counter() - start) * 1000.0
    release_free_memory()
    before_kb = rss_kb()
    made_peak_kb = peak_rss_kb()
    reset = reset_peak_rss() and before_kb is not None
    figures = plan_figures(part, ScanParams(), repeats, method)
    planning_peak_kb = peak_rss_kb()
    import tracemalloc

    from workbench.plan.alternatives import plan as make_plan
    from workbench.plan.views import clear_cache

    clear_cache()
    tracemalloc.start()
    make_plan(part, ScanParams(), method)
    plan_peak_mb = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    print(
        json.dumps(
            {
                "method": method,
                "facets": part.facet_count,
                "make_ms": load_ms,
                "plan_ms": figures["plan_ms"],
                "stages_ms": figures["stages_ms"],
                "peak_mb": max(made_peak_kb, planning_peak_kb, peak_rss_kb()) / 1024.0,
                "before_plan_mb": (before_kb if before_kb is not None else made_peak_kb) / 1024.0,
                "plan_rss_peak_mb": (planning_peak_kb - before_kb) / 1024.0 if reset else None,
                "plan_peak_mb": plan_peak_mb,
                "regions": figures["totals"]["regions"],
            }
        )
    )


def scaling(targets: list[int], repeats: int, method: str = "article") -> list[dict]:
    """One row per target facet count, planned by ``method`` (:func:`_scaling_child` in a fresh process each)."""
    rows = []
    for target in targets:
        out = subprocess.run(
            [sys.executable, "-m", "workbench.bench.planning", "--scaling-child", str(target), str(repeats), method],
            capture_output=True,
            text=True,
            check=True,
        )
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    return rows


def real_parts(parts: dict, notes: list[str], repeats: int, method: str = "article") -> list[tuple[str, dict | str]]:
    """Plan each real mesh scaled to REAL_PART_SIZE_MM with ``method``; the error message where it
    cannot be loaded or planned."""
    from workbench.errors import WorkbenchError

    rows: list[tuple[str, dict | str]] = [(n.split(":", 1)[0], n.split(": ", 1)[1]) for n in notes]
    for name, part in parts.items():
        try:
            rows.append((name, plan_figures(part, ScanParams(), repeats, method)))
        except WorkbenchError as exc:
            rows.append((name, str(exc)))
    return sorted(rows)


if __name__ == "__main__":
    if len(sys.argv) >= 2 and sys.argv[1] == "--scaling-child":
        _scaling_child(int(sys.argv[2]), int(sys.argv[3]), *sys.argv[4:5])
