"""The bench's published figures recomputed from the plans themselves.

The sections of docs/benchmarks.md are built by the functions ``workbench bench`` calls
(:func:`planning_section`, :func:`method_table` + :func:`markdown`, :func:`robustness`); here they run
on the benchmark parts (the whole quick bench takes minutes) and every count, length, time and
efficiency in their tables is recomputed from :func:`plan_totals` and from the plan's own arrays
(path poses, layers' triangles), independently of ``ScanPath``'s sums and of :func:`efficiency`.
"""

from __future__ import annotations

import numpy as np
import pytest

from workbench.bench.methods import differences, markdown, method_table
from workbench.bench.report import planning_section
from workbench.bench.robustness import perturbed_part, robustness, robustness_lines, sign
from workbench.catalog import BENCHMARK_NAMES, resolve_part
from workbench.export.report import plan_totals
from workbench.params import ScanParams
from workbench.plan.alternatives import METHODS
from workbench.plan.alternatives import plan as make_plan
from workbench.plan.path import KINDS

SCAN = KINDS.index("scan")


def _tables(lines: list[str]) -> list[list[dict[str, str]]]:
    """Every markdown table in ``lines`` as a list of rows keyed by the header."""
    tables, current = [], []
    for line in [*lines, ""]:
        if line.startswith("|"):
            current.append([c.strip() for c in line.strip().strip("|").split("|")])
        elif current:
            header, _rule, *rows = current
            tables.append([dict(zip(header, r, strict=True)) for r in rows])
            current = []
    return tables


def _num(cell: str) -> float:
    return float(cell.replace(",", "").replace("%", "").strip())


def _spread(cell: str) -> tuple[float, float, float]:
    """"median (min..max)" or a single value, as (median, min, max)."""
    if "(" not in cell:
        v = _num(cell)
        return v, v, v
    med, rest = cell.split("(")
    low, high = rest.rstrip(")").split("..")
    return _num(med), _num(low), _num(high)


def _lengths(plan) -> tuple[float, float]:
    """(scan, transit) mm from the path's poses: a step is scanning when both ends are scan poses of
    the same line of the same layer; every other step is transit."""
    path = plan.path
    kind, line, layer = np.asarray(path.kind), np.asarray(path.line), np.asarray(path.layer)
    step = np.linalg.norm(np.diff(np.asarray(path.positions), axis=0), axis=1)
    scanning = (kind[1:] == SCAN) & (kind[:-1] == SCAN) & (line[1:] == line[:-1]) & (layer[1:] == layer[:-1])
    return float(step[scanning].sum()), float(step[~scanning].sum())


def _projected_area(plan) -> float:
    """Each layer's pieces projected on the plane normal to its axis, by the shoelace formula in
    in-plane coordinates (a right-handed basis u, v, axis)."""
    total = 0.0
    for layer in plan.layers.layers:
        axis = np.asarray(layer.axis) / np.linalg.norm(layer.axis)
        u = np.linalg.svd(axis[None, :])[2][1]
        v = np.cross(axis, u)
        tri = np.asarray(layer.triangles)
        x, y = tri @ u, tri @ v
        total += 0.5 * float(np.sum((x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0])))
    return total


def _counts(plan) -> dict[str, int]:
    label = np.asarray(plan.segmentation.label)
    return {
        "regions": len(np.unique(label[label >= 0])),
        "layers": len(plan.layers.layers),
        "lines": sum(len(ll.starts) for ll in plan.lines),
        "viewpoints": int((np.asarray(plan.path.kind) == SCAN).sum()),
    }


def _close(cell: str, value: float, digits: int) -> None:
    """The cell shows ``value`` rounded to ``digits`` decimals: half a unit of the last digit, and a tenth
    for the figures rounded twice (plan_totals and efficiency round before the table does)."""
    assert abs(_num(cell) - value) <= 0.6 * 10.0**-digits, (cell, value)


@pytest.fixture(scope="module")
def parts():
    return {name: resolve_part(name) for name in BENCHMARK_NAMES}


def test_planning_table_recomputed_from_the_plans(parts) -> None:
    params = ScanParams()
    lines = planning_section(parts, repeats=1, params=params)
    table, stages = _tables(lines)
    assert [r["part"] for r in table] == list(parts) == [r["part"] for r in stages]
    speed = params.step_mm * params.rate_hz
    w = params.scan_width_mm
    for row in table:
        plan = make_plan(parts[row["part"]], params, "article")  # (the section's method)
        totals = plan_totals(plan)
        counts = _counts(plan)
        scan, transit = _lengths(plan)
        area = _projected_area(plan)
        assert int(row["facets"]) == parts[row["part"]].facet_count
        for key, value in counts.items():
            assert int(row[key].replace(",", "")) == value == totals[key], key
        _close(row["scan mm"], scan, 0)
        _close(row["transit mm"], transit, 0)
        _close(row["path mm"], scan + transit, 0)
        for key, mine in (("scan_length_mm", scan), ("transit_length_mm", transit), ("path_length_mm", scan + transit)):
            assert totals[key] == pytest.approx(mine, abs=0.01), key
        _close(row["scan s"], scan / speed, 1)
        assert totals["scan_time_s"] == pytest.approx(scan / speed, abs=1e-3)
        _close(row["lower bound s"], area / w / speed, 1)
        _close(row["efficiency"], scan * w / area, 3)
        mark = row[next(k for k in row if k.startswith("goal <="))]
        assert mark == ("met" if _num(row["plan ms"]) <= 50 else "NOT met")


def test_methods_tables_recomputed_from_the_plans(parts) -> None:
    params = ScanParams()
    table = method_table(parts, params, repeats=1, robot=False)
    text = markdown(table, differences(table), repeats=1).splitlines()
    rows, diffs = _tables(text)[:2]
    assert {(r["part"], r["method"]) for r in rows} == {(p, m) for p in parts for m in METHODS}
    mine = {}
    for row in rows:
        plan = make_plan(parts[row["part"]], params, row["method"])
        scan, transit = _lengths(plan)
        counts = _counts(plan)
        mine[row["part"], row["method"]] = {**counts, "scan": scan, "transit": transit, "path": scan + transit}
        for key, value in counts.items():
            assert int(row[key].replace(",", "")) == value == plan_totals(plan)[key], (row["part"], row["method"], key)
        _close(row["scan mm"], scan, 0)
        _close(row["transit mm"], transit, 0)
        _close(row["path mm"], scan + transit, 0)
    assert len(diffs) == len(parts) * (len(METHODS) - 1)
    for d in diffs:
        alt, base = mine[d["part"], d["against"]], mine[d["part"], "article"]
        assert int(d["regions"]) == alt["regions"] - base["regions"]
        _close(d["path mm"], alt["path"] - base["path"], 0)
        _close(d["path % of the article's"], 100.0 * (alt["path"] - base["path"]) / base["path"], 1)
        _close(d["scan mm"], alt["scan"] - base["scan"], 0)
        _close(d["transit mm"], alt["transit"] - base["transit"], 0)


def test_perturbed_copies_are_rigid_motions_plus_jitter(parts) -> None:
    part = parts["rotary"]
    assert perturbed_part(part, 0) is part
    jittered, moved = perturbed_part(part, 1), perturbed_part(part, 2)
    assert np.array_equal(jittered.faces, part.faces)
    assert 0 < np.abs(jittered.vertices - part.vertices).max() < 1e-7  # 1e-9 mm sigma
    # The turned copy's Part is in its own canonical order: source_facet names the part's facet it was
    # made from (perturbed_part passes the part's faces as the copy's file).
    assert np.array_equal(np.sort(moved.source_facet), np.arange(part.facet_count))
    before = part.vertices[part.faces[moved.source_facet]]
    after = moved.vertices[moved.faces]

    def edges(t):
        return np.sort(np.linalg.norm(t - np.roll(t, 1, axis=1), axis=2), axis=1)

    assert np.abs(edges(after) - edges(before)).max() < 1e-6  # every facet the same triangle, moved
    assert np.abs(after.mean(axis=1) - before.mean(axis=1)).max() > 1e-3
    np.testing.assert_array_equal(perturbed_part(part, 2).vertices, moved.vertices)  # the same copies every run


def test_round_off_tables_show_each_copy_s_spread(parts) -> None:
    """The report shows the spread over the copies (the choice made for k-means: its split of the
    rotary part flips with a 1e-9 mm jitter, so no single run's sign is published)."""
    subset, methods, copies = {"rotary": parts["rotary"]}, ("article", "kmeans", "box"), 3
    rows, diffs = robustness(subset, methods, copies)
    table, diff_table = _tables(robustness_lines(rows, diffs))
    per_copy = {m: [] for m in methods}
    for k in range(copies):
        copy = perturbed_part(parts["rotary"], k)
        for m in methods:
            plan = make_plan(copy, ScanParams(), m)
            scan, transit = _lengths(plan)
            per_copy[m].append({**_counts(plan), "scan": scan, "transit": transit, "path": scan + transit})
    for row in table:
        got = per_copy[row["method"]]
        for col, key in (("regions", "regions"), ("lines", "lines"), ("scan mm", "scan"), ("transit mm", "transit"),
                         ("path mm", "path")):
            values = [g[key] for g in got]
            med, low, high = _spread(row[col])
            _close(str(med), float(np.median(values)), 0)
            _close(str(low), min(values), 0)
            _close(str(high), max(values), 0)
    for d in diff_table:
        delta = [a["path"] - b["path"] for a, b in zip(per_copy[d["against"]], per_copy["article"], strict=True)]
        med, low, high = _spread(d["path mm"])
        _close(str(med), float(np.median(delta)), 0)
        _close(str(low), min(delta), 0)
        _close(str(high), max(delta), 0)
        assert d["sign"] == sign(min(delta), max(delta))


def test_sign_is_published_only_when_every_copy_agrees() -> None:
    assert sign(6.0, 48.0) == "+" and sign(-470.0, -2.0) == "-"
    assert sign(-470.0, 48.0) == "+/-"
    assert sign(-1e-9, 1e-9) == "0"  # round-off below the shown mm is no sign
    assert sign(-0.4, 3.0) == "+/-"  # -0.4 shows as -0: not above zero on every copy


def _scaling_row(facets: int, plan_ms: float, peak_mb: float) -> dict:
    stages = {"segment": plan_ms / 2, "refine": plan_ms / 4}
    return {"facets": facets, "plan_ms": plan_ms, "stages_ms": stages, "peak_mb": peak_mb, "before_plan_mb": peak_mb / 2,
            "plan_rss_peak_mb": peak_mb / 4, "plan_peak_mb": peak_mb / 8}


def test_scaling_goals_are_marked() -> None:
    from workbench.bench.report import scaling_section

    def goals(rows: list[dict]) -> list[str]:
        return [line for line in scaling_section(rows) if line.startswith("- Goal:")]

    quick = goals([_scaling_row(9_000, 80.0, 130.0), _scaling_row(104_000, 1_200.0, 260.0)])
    assert len(quick) == 4
    assert quick[0].endswith("1.20 s, NOT met.")  # 100k facets > 1 s
    assert quick[1].endswith("no row in this run, not measured.") and quick[2].endswith("not measured.")
    assert quick[3].endswith(", met.")  # exponent 1.11 <= 1.2
    full = goals([_scaling_row(10_000, 70.0, 130.0), _scaling_row(1_000_000, 9_000.0, 2_100.0)])
    assert full[0].endswith("no row in this run, not measured.")
    assert full[1].endswith("9.00 s, met.") and full[2].endswith("2,100 MB (the whole process), NOT met.")


def test_real_meshes_table_recomputed_from_the_plans(parts) -> None:
    from workbench.bench.planning import real_parts
    from workbench.bench.report import real_meshes_section

    subset = {name: parts[name] for name in ("airfoil", "rotary")}
    rows = real_parts(subset, ["empty.stl: holds no facets"], repeats=1)
    (table,) = _tables(real_meshes_section(rows, "shared/parts-real"))
    assert [r["file"] for r in table] == ["airfoil", "empty.stl", "rotary"]
    assert table[1]["facets"] == "not planned: holds no facets"
    for row in (table[0], table[2]):
        plan = make_plan(subset[row["file"]], ScanParams(), "article")  # (real_parts' method)
        scan, transit = _lengths(plan)
        assert int(row["facets"]) == subset[row["file"]].facet_count and int(row["refined"]) == plan.mesh.facet_count
        for key, value in _counts(plan).items():
            assert int(row[key]) == value, key
        _close(row["path mm"], scan + transit, 0)


def test_machined_table_recomputed_from_the_plans(parts) -> None:
    from workbench.bench.machined import (
        EARLIER_PLANNERS,
        bench_machined,
        bench_machined_goal_lines,
        bench_machined_lines,
    )

    rows = bench_machined([("rotary", parts["rotary"])], simulate=False)
    (table,) = _tables(bench_machined_lines(rows))
    (goals,) = _tables(bench_machined_goal_lines(rows))
    mine = {}
    for row in table:
        plan = make_plan(parts["rotary"], ScanParams(), row["method"])
        scan, transit = _lengths(plan)
        mine[row["method"]] = scan + transit
        counts = _counts(plan)
        assert (int(row["regions"]), int(row["lines"])) == (counts["regions"], counts["lines"])
        _close(row["scan mm"], scan, 0)
        _close(row["transit mm"], transit, 0)
        _close(row["path mm"], scan + transit, 0)
        _close(row["transit/scan"], transit / scan, 2)
        if row["method"] == "views":
            views = (scan, transit)
    (goal,) = goals
    keys = list(goal)
    assert goal[keys[1]] == ("met" if views[1] <= views[0] else "NOT met")
    assert goal[keys[2]] == goal[keys[3]] == "not measured"  # no simulation here
    ratio = mine["views"] / min(mine[m] for m in EARLIER_PLANNERS)
    assert goal[keys[4]] == f"{ratio:.2f} x: " + ("met" if ratio <= 0.8 else "NOT met")


def test_machined_goal_says_what_lines_with_the_tool_clear_can_measure() -> None:
    from workbench.bench.machined import bench_machined_goal_lines

    def row(method, path, coverage, measurable=None):
        return {"part": "p", "method": method, "scan_mm": 100.0, "transit_mm": 50.0, "path_mm": path,
                "measured_mm2": 1000.0, "coverage_visible": coverage, "coverage_scannable": coverage,
                "visible_checked": 1.0, **({} if measurable is None else {"measurable_share": measurable})}

    short = bench_machined_goal_lines([row("views", 150.0, 0.964, 0.969), row("article", 200.0, 0.9)])
    assert "NOT met (a line with the tool clear of the part measures at most 96.9% of it)" in short[-1]
    enough = bench_machined_goal_lines([row("views", 150.0, 0.991, 0.999), row("article", 200.0, 0.9)])
    assert "measures at most" not in enough[-1] and "| met |" in enough[-1]


def test_visible_check_finds_the_floor_of_a_deep_narrow_hole_occluded() -> None:
    import trimesh

    from workbench.bench.machined import visible_share_checked
    from workbench.part import part_from_arrays

    # A 200 mm block with a 10 mm hole 100 mm deep: at theta_T 30 the hole's floor is seen only
    # along axes within 30 deg of vertical, whose segment to H leaves the hole only if it is steep
    # enough (tan 30 x 100 > 10 mm: most are blocked), and its wall is seen from nowhere.
    block = trimesh.creation.box(extents=(200.0, 200.0, 150.0))
    block.apply_translation((0.0, 0.0, 75.0))
    hole = trimesh.creation.cylinder(radius=5.0, height=200.0, sections=32)
    hole.apply_translation((0.0, 0.0, 150.0))
    drilled = block.difference(hole)
    part = part_from_arrays(drilled.vertices, drilled.faces, name="drilled", source="test")
    plan = make_plan(part, ScanParams(), "article")
    share = visible_share_checked(plan, directions=500)
    wall_mm2 = np.pi * 10.0 * 100.0
    top_mm2 = 200.0 * 200.0 - np.pi * 25.0
    # The upward faces and the outer sides are seen; the hole's wall is not (its floor hardly).
    assert 0.9 < share < 1.0
    scannable = plan.mesh.areas[plan.segmentation.label >= 0].sum()
    assert share <= 1.0 - 0.9 * wall_mm2 / scannable and top_mm2 < scannable
    plate = trimesh.creation.box(extents=(200.0, 200.0, 5.0))
    flat = part_from_arrays(plate.vertices, plate.faces, name="plate", source="test")
    assert visible_share_checked(make_plan(flat, ScanParams(), "article"), directions=500) > 0.999


def test_machined_table_fits_plan_time_against_facets_per_method() -> None:
    from workbench.bench.machined import bench_machined_lines

    def row(part: str, method: str, facets: int, plan_s: float) -> dict:
        return {"part": part, "method": method, "facets": facets, "regions": 1, "lines": 1, "scan_mm": 1.0,
                "transit_mm": 1.0, "path_mm": 2.0, "plan_s": plan_s}

    rows = [row("a", "views", 1_000, 1.0), row("b", "views", 100_000, 10.0),
            row("a", "article", 1_000, 0.1), row("b", "article", 100_000, 10.0)]
    fit = bench_machined_lines(rows)[-1]
    assert "`views` 0.50" in fit and "`article` 1.00" in fit and "1,000 to 100,000 facets" in fit
    assert bench_machined_lines(rows[:1])[-1].startswith("| a | views")  # one part: no fit


def test_real_meshes_table_marks_the_default_planners_transit_goal(parts) -> None:
    from workbench.bench.planning import real_parts
    from workbench.bench.report import real_meshes_section
    from workbench.plan.alternatives import DEFAULT_METHOD

    subset = {"airfoil": parts["airfoil"]}
    rows = real_parts(subset, [], repeats=1) + real_parts(subset, [], 1, DEFAULT_METHOD)
    lines = real_meshes_section(rows, "shared/parts-real")
    (table,) = _tables(lines)
    assert [(r["file"], r["method"]) for r in table] == [("airfoil", "article"), ("airfoil", DEFAULT_METHOD)]
    plan = make_plan(subset["airfoil"], ScanParams(), DEFAULT_METHOD)
    scan, transit = _lengths(plan)
    _close(table[1]["transit/scan"], transit / scan, 2)
    goal = [line for line in lines if line.startswith("- Goal")]
    assert goal == [f"- Goal (issue 9): transit <= scan with the default planner (`{DEFAULT_METHOD}`) on every real mesh: "
                    f"on {int(transit <= scan)} of 1; {'met' if transit <= scan else 'NOT met'}."]
