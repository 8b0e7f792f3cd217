"""Machined parts: every planner on the machined-parts suite (and the shared real meshes), with the
independent simulated coverage of its planned scan poses (no robot, occlusion included).

Per part and method: regions, layers, lines, scan / transit / path length (mm), gated length,
planning time, and the coverage of the simulator (``workbench.sim``: 640-ray profiles at every
trigger-on scan pose, area-uniform samples every 2 mm) as a share of the scannable area and of the
area some admissible view sees (the ``views`` planner's visibility estimate for that part).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from workbench.params import ScanParams

METHODS = ("article", "kmeans", "box", "views")
REAL_MESHES = (("plate_holes.STL", "mm"), ("featuretype.STL", "in"))


@dataclass(frozen=True)
class PlannedProgram:
    """The planned path as the simulator's coverage reads a RobotProgram (no robot: all exported)."""

    kind: np.ndarray
    trigger: np.ndarray
    layer: np.ndarray
    line: np.ndarray
    exported: np.ndarray
    T_part_scanner: np.ndarray

    @classmethod
    def of(cls, plan) -> PlannedProgram:
        """The plan's path as a program: every pose exported, scanner poses (P, 4, 4) mm in the part frame."""
        from workbench.frames import make_pose, matrix_from_quat_wxyz

        path = plan.path
        return cls(
            kind=np.asarray(path.kind), trigger=np.asarray(path.trigger, dtype=np.int64), layer=np.asarray(path.layer),
            line=np.asarray(path.line), exported=np.ones(len(path.kind), dtype=bool),
            T_part_scanner=make_pose(matrix_from_quat_wxyz(path.quat_wxyz), path.positions),
        )  # fmt: skip


def simulated_coverage(plan, caster=None) -> tuple[float, float]:
    """(measured area mm^2, scannable area mm^2) of the plan's trigger-on scan poses, simulated."""
    from workbench.sim.coverage import measure_coverage
    from workbench.sim.scanner import LineScanner, RayCaster, simulate_scans

    program = PlannedProgram.of(plan)
    caster = caster or RayCaster.of(plan.mesh)
    rows = np.flatnonzero((program.kind == 1) & (program.trigger == 1))
    scan = simulate_scans(caster, program.T_part_scanner[rows], LineScanner.from_params(plan.params), pose_index=rows)
    cov = measure_coverage(plan, scan, program, caster=caster)
    return cov.measured_area_mm2, cov.scannable_area_mm2


def machined_parts(real_dir: str | Path | None = None) -> list[tuple[str, object]]:
    """(name, Part) of the machined suite, then the real meshes found in ``real_dir``."""
    from workbench.machined import MACHINED_PARTS
    from workbench.part import load_part, part_from_arrays

    parts = [
        (name, part_from_arrays(*make(), name=name, source=f"embedded:{name}")) for name, make in MACHINED_PARTS.items()
    ]
    if real_dir is not None and Path(real_dir).is_dir():
        for file, units in REAL_MESHES:
            if (Path(real_dir) / file).is_file():
                parts.append((file, load_part(Path(real_dir) / file, units=units)))
    return parts


#: Directions of the independent "visible at all" check: a Fibonacci sphere (about 4.6 deg apart).
CHECK_DIRECTIONS = 2000
#: Free views per sample at which the check tries the scanner's tool (best incidence first): its
#: directions are dense, so more than the planner's ``cover.TOOL_VIEWS`` over its sparser probe axes
#: (32 of them span about 25 deg about the best; 8 would span about 12 and find too few views clear).
CHECK_TOOL_VIEWS = 32


def visible_share_checked(plan, directions: int = CHECK_DIRECTIONS) -> float:
    """Share of the plan's scannable area that some admissible direction sees: each area-uniform sample
    of the scannable facets tried along ``directions`` evenly spread over the sphere (those within
    theta_T of its facet normal), seen when the segment to the best distance H along it is free of the
    part and (``cover.TOOL_CLEAR_VISIBLE``) the scanner's tool, its laser source at H along it, clears
    the part (``cover.tool_clear_visible``). Independent of the ``views`` planner's own estimate (which
    probes its candidate axes only)."""
    import math

    from workbench.plan import cover
    from workbench.plan.housing import housing_check, params_housing
    from workbench.plan.segment import segment
    from workbench.plan.select import select_regions
    from workbench.sim.scanner import RayCaster

    p = plan.params
    # The scannable facets as the planners see them (before a planner's own choice of what to scan).
    seg, _ = select_regions(plan.mesh, segment(plan.mesh, p.theta_t_deg, p.scan_all), p, plan.part)
    samples = cover.plan_samples(plan.mesh, np.flatnonzero(seg.label >= 0))
    caster = RayCaster.of(plan.mesh)
    i = np.arange(directions) + 0.5
    polar, azimuth = np.arccos(1.0 - 2.0 * i / directions), math.pi * (1.0 + 5.0**0.5) * i
    sphere = np.stack([np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)], axis=1)
    cos_limit = math.cos(math.radians(p.theta_t_deg))
    normals = caster.normals[samples.facet]
    seen = cover.visible_at_all(caster, samples, normals, sphere, cos_limit, p.standoff_mm)
    if cover.TOOL_CLEAR_VISIBLE:  # as the planner's estimate: only views whose tool clears the part
        idx = np.flatnonzero(seen)
        seen[idx] = cover.tool_clear_visible(caster, samples, normals, sphere, cos_limit, p.standoff_mm,
                                             housing_check(plan.mesh, params_housing(p)), idx, CHECK_TOOL_VIEWS)  # fmt: skip
    return float(samples.weight[seen].sum() / max(samples.weight.sum(), 1e-12))


def bench_machined(
    parts: list[tuple[str, object]] | None = None, methods: tuple[str, ...] = METHODS,
    params: ScanParams | None = None, simulate: bool = True,
) -> list[dict]:  # fmt: skip
    """One row per (part, method); see the module. ``parts`` default :func:`machined_parts`."""
    from workbench.plan.alternatives import plan as plan_with_method
    from workbench.plan.views import plan_views

    p = params or ScanParams()
    rows: list[dict] = []
    for name, part in parts if parts is not None else machined_parts():
        t0 = time.perf_counter()
        reference = plan_views(part, p)  # its visibility estimate is the part's "visible at all"
        views_s = time.perf_counter() - t0
        visible_share = reference.completion.visible_area_mm2 / max(reference.completion.scannable_area_mm2, 1e-9)
        checked_share = visible_share_checked(reference) if simulate else None
        caster = None
        for method in methods:
            t0 = time.perf_counter()
            try:
                plan = plan_with_method(part, p, method)
            except Exception as exc:  # a planner that fails on a part is a result of the bench
                rows.append({"part": name, "method": method, "error": f"{type(exc).__name__}: {exc}"})
                continue
            seconds = views_s if method == "views" else time.perf_counter() - t0  # (views: from the cache)
            path = plan.path
            row = {
                "part": name, "facets": part.facet_count, "method": method,
                "regions": plan.segmentation.region_count, "layers": len(plan.layers.layers),
                "lines": int(sum(ll.count for ll in plan.lines)),
                "scan_mm": path.scan_length_mm, "transit_mm": path.transit_length_mm,
                "path_mm": path.path_length_mm, "gated_mm": path.gated_length_mm, "plan_s": seconds,
            }  # fmt: skip
            if simulate:
                if caster is None:
                    from workbench.sim.scanner import RayCaster

                    caster = RayCaster.of(plan.mesh)
                measured, scannable = simulated_coverage(plan, caster)
                row["coverage_scannable"], row["measured_mm2"] = measured / max(scannable, 1e-9), measured
                row["coverage_visible"] = row["coverage_scannable"] / max(visible_share, 1e-9)
                row["visible_share"], row["visible_checked"] = visible_share, checked_share
                if method == "views" and reference.completion.measurable_area_mm2 is not None:
                    row["measurable_share"] = reference.completion.measurable_area_mm2 / max(
                        reference.completion.visible_area_mm2, 1e-9)
            rows.append(row)
    return rows


def bench_machined_lines(rows: list[dict]) -> list[str]:
    """A markdown table of :func:`bench_machined` rows."""
    out = [
        "| part | method | regions | lines | scan mm | transit mm | path mm | transit/scan | coverage (scannable) "
        "| coverage (visible) | plan s |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        if "error" in r:
            out.append(f"| {r['part']} | {r['method']} | {r['error']} |")
            continue
        cs, cv = r.get("coverage_scannable"), r.get("coverage_visible")
        out.append(
            f"| {r['part']} | {r['method']} | {r['regions']} | {r['lines']} | {r['scan_mm']:.0f} | {r['transit_mm']:.0f} "
            f"| {r['path_mm']:.0f} | {r['transit_mm'] / max(r['scan_mm'], 1e-9):.2f} "
            f"| {'' if cs is None else f'{cs:.1%}'} | {'' if cv is None else f'{cv:.1%}'} | {r['plan_s']:.2f} |"
        )
    return out + _suite_exponent_lines(rows)


def _suite_exponent_lines(rows: list[dict]) -> list[str]:
    """A sentence: per method, the log-log least-squares exponent of plan s against facet count over
    the parts of ``rows`` (different parts, so it shows the trend with facet count, not one part refined)."""
    from workbench.bench.common import fitted_exponent

    fits = []
    for method in dict.fromkeys(r["method"] for r in rows if "error" not in r):
        got = [(r["facets"], r["plan_s"]) for r in rows if r.get("method") == method and "error" not in r]
        if len({f for f, _ in got}) >= 2 and all(s > 0 for _, s in got):
            fits.append(f"`{method}` {fitted_exponent(*map(list, zip(*got, strict=True))):.2f}")
    facets = sorted({r["facets"] for r in rows if "facets" in r})
    if not fits:
        return []
    return ["", f"Fitted exponent of plan time against facet count over these parts ({facets[0]:,} to {facets[-1]:,} "
            f"facets; log-log least squares): {', '.join(fits)}."]


#: Goals of issue 9 for the planner built for it, per part: coverage of the visible and of the
#: scannable area (fractions), path against the shortest of the earlier planners (ratio).
GOAL_COVERAGE_VISIBLE = 0.99
GOAL_COVERAGE_SCANNABLE = 0.95
GOAL_PATH_RATIO = 0.8
EARLIER_PLANNERS = ("article", "kmeans", "box")


def bench_machined_visibility_lines(rows: list[dict], method: str = "views") -> list[str]:
    """A markdown table: per part, the share of the scannable area some admissible view sees, by the
    ``views`` planner's estimate and by the independent check (:func:`visible_share_checked`)."""
    out = [
        f"| part | visible share (the {method} planner's estimate) | visible share ({CHECK_DIRECTIONS:,} directions) "
        "| occluded from every admissible direction |",
        "|---|---:|---:|---:|",
    ]
    for r in rows:
        if r.get("method") == method and r.get("visible_checked") is not None:
            out.append(f"| {r['part']} | {r['visible_share']:.1%} | {r['visible_checked']:.1%} "
                       f"| {1.0 - r['visible_checked']:.1%} |")  # fmt: skip
    return out


def bench_machined_goal_lines(rows: list[dict], method: str = "views") -> list[str]:
    """A markdown table of issue 9's goals for ``method`` on each part of :func:`bench_machined` rows,
    each marked met or NOT met (not measured where the part lacks the figure)."""
    from workbench.bench.common import goal_mark

    out = [
        f"| part | `{method}`: transit <= scan | coverage >= {GOAL_COVERAGE_VISIBLE:.0%} of the visible "
        f"| >= {GOAL_COVERAGE_SCANNABLE:.0%} of the scannable | path <= {GOAL_PATH_RATIO:g} x the shortest of "
        f"{', '.join(EARLIER_PLANNERS)} | path per mm^2 measured, x the least of those |",
        "|---|---|---|---|---|---|",
    ]
    ok = [r for r in rows if "error" not in r]
    for part in dict.fromkeys(r["part"] for r in rows):
        mine = next((r for r in ok if r["part"] == part and r["method"] == method), None)
        if mine is None:
            out.append(f"| {part} | not planned | | | | |")
            continue
        earlier = [r["path_mm"] for r in ok if r["part"] == part and r["method"] in EARLIER_PLANNERS]
        # The path for what it measures: a plan that covers more may need a longer path.
        per_area = [r["path_mm"] / r["measured_mm2"] for r in ok
                    if r["part"] == part and r["method"] in EARLIER_PLANNERS and r.get("measured_mm2")]  # fmt: skip
        mine_per_area = mine["path_mm"] / mine["measured_mm2"] if mine.get("measured_mm2") else None
        relative = f"{mine_per_area / min(per_area):.2f} x" if per_area and mine_per_area else "not measured"
        cv, cs = mine.get("coverage_visible"), mine.get("coverage_scannable")
        ratio = mine["path_mm"] / min(earlier) if earlier else None
        bound = mine.get("visible_checked")
        why = (f" (at most {bound:.1%} is seen from any admissible direction)"
               if cs is not None and cs < GOAL_COVERAGE_SCANNABLE and bound is not None and bound < GOAL_COVERAGE_SCANNABLE
               else "")  # fmt: skip
        reach = mine.get("measurable_share")
        short = (f" (a line with the tool clear of the part measures at most {reach:.1%} of it)"
                 if cv is not None and cv < GOAL_COVERAGE_VISIBLE and reach is not None and reach < GOAL_COVERAGE_VISIBLE
                 else "")  # fmt: skip
        out.append(
            f"| {part} | {goal_mark(mine['transit_mm'] <= mine['scan_mm'])} "
            f"| {goal_mark(None if cv is None else cv >= GOAL_COVERAGE_VISIBLE)}{short} "
            f"| {goal_mark(None if cs is None else cs >= GOAL_COVERAGE_SCANNABLE)}{why} "
            f"| {'' if ratio is None else f'{ratio:.2f} x: '}{goal_mark(None if ratio is None else ratio <= GOAL_PATH_RATIO)} "
            f"| {relative} |"
        )
    return out
