"""Alternative planners (workbench.plan.alternatives): the default planner's contract, per method.

The checks are compact, independent restatements of the stage contracts (test_segment, test_layers,
test_lines_path), minus what only the article promises (connected regions, clipped lines).
"""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest

from workbench.errors import ParameterError, PlanError
from workbench.export.csv import program_csv
from workbench.export.report import plan_report
from workbench.frames import angle_between_deg, matrix_from_quat_wxyz
from workbench.params import ScanParams
from workbench.part import part_from_arrays, refine
from workbench.plan.alternatives import (
    BOX_GROWTH,
    BOX_OVERLAP_FRACTION,
    METHODS,
    STRATEGIES,
    _weighted_kmeans,
    kmeans_segment,
)
from workbench.plan.alternatives import plan as make_plan
from workbench.plan.clearance import TURN_BLOCKED, clearance_of, scanner_clearance
from workbench.plan.layers import DEPTH_TOL_MM
from workbench.plan.lines import viewpoints_per_line
from workbench.plan.ordering import EXACT_LIMIT, SAME_AXIS_DEG, TURN_SKIP_DEG, variant_corners
from workbench.plan.path import KINDS
from workbench.plan.pipeline import STAGES
from workbench.plan.rectangles import fit_layer

APPROACH, SCAN, RETRACT, TRANSIT = (KINDS.index(k) for k in ("approach", "scan", "retract", "transit"))
NAMES = ("airfoil", "rotary", "freeform")
CASES = list(itertools.product(NAMES, METHODS))
ids = "-".join


@pytest.fixture(scope="module")
def plans(bench_parts, bench_plans):
    out = {key: make_plan(bench_parts[key[0]], ScanParams(), key[1]) for key in CASES}
    # Extra: thin layers, a narrow line and the scanner close to the part (more than EXACT_LIMIT
    # layers, so the heuristic ordering; many lines; transits that rise to the safe height).
    thin = ScanParams(depth_of_field_mm=12.0, scan_width_mm=50.0, step_mm=4.0, standoff_mm=60.0, clearance_mm=20.0)
    for method in METHODS:
        out["freeform-thin", method] = make_plan(bench_parts["freeform"], thin, method)
    return out


ALL_CASES = CASES + [("freeform-thin", m) for m in METHODS]
#: The planners run as the Pipeline's stages (one region per facet label, layers of the regions'
#: facets, every strip's line). ``views`` keeps a subset of candidate lines, labels a facet with the
#: view that measures it and may tilt a view's axis off its facets' mean: tests/test_views.py.
STAGED_CASES = [key for key in ALL_CASES if STRATEGIES[key[1]].whole is None]


def test_the_cases_cover_heuristic_ordering_and_transits(plans):
    assert len(plans["freeform-thin", "article"].layers.layers) > EXACT_LIMIT
    for m in METHODS:  # every method moves between layers below the safe height: straight or via it
        plan = plans["freeform-thin", m]
        k, z = plan.path.kind, plan.path.positions[:, 2]
        safe_z = float(plan.part.vertices[:, 2].max()) + plan.params.clearance_mm
        direct = (k[:-1] == RETRACT) & (k[1:] == APPROACH) & ((z[:-1] < safe_z) | (z[1:] < safe_z))
        skip = (k[:-1] == SCAN) & (k[1:] == SCAN) & (np.diff(plan.path.layer) != 0)  # one axis: scan to scan
        assert (k == TRANSIT).any() or direct.any() or skip.any()


# ------------------------------------------------------------------------------------- regions


@pytest.mark.parametrize("key", STAGED_CASES, ids=ids)
def test_regions_cover_every_scannable_facet_within_theta_t(plans, key):
    plan = plans[key]
    mesh, seg, theta_t = plan.mesh, plan.segmentation, plan.params.theta_t_deg
    scannable = mesh.normals[:, 2] >= -np.sin(np.radians(10.0))
    np.testing.assert_array_equal(seg.label >= 0, scannable)  # one label per facet: exactly one region
    r = seg.region_count
    assert seg.label.max() == r - 1
    assert (np.bincount(seg.label[scannable], minlength=r) > 0).all()
    ang = angle_between_deg(mesh.normals[scannable], seg.axes[seg.label[scannable]])
    assert ang.max() <= theta_t + 1e-9
    for region in range(r):
        members = seg.facets_of(region)
        s = (mesh.normals[members] * mesh.areas[members, None]).sum(axis=0)
        np.testing.assert_allclose(seg.axes[region], s / np.linalg.norm(s), atol=1e-9)
        assert seg.label[seg.seeds[region]] == region


@pytest.mark.parametrize("name", NAMES)
def test_kmeans_takes_the_smallest_k(bench_parts, name):
    mesh = refine(bench_parts[name], 100.0)
    seg = kmeans_segment(mesh, 30.0)
    k = seg.rounds
    assert seg.region_count <= k
    if k > 1:  # k - 1 clusters break the direction angle somewhere
        pool = np.flatnonzero(seg.label >= 0)
        normals, areas = mesh.normals[pool], mesh.areas[pool]
        unique, inverse = np.unique(normals, axis=0, return_inverse=True)
        weights = np.bincount(inverse.reshape(-1), weights=areas)
        lab = np.zeros(len(unique), int) if k == 2 else _weighted_kmeans(unique, weights, k - 1, 0)
        lab = lab[inverse.reshape(-1)]
        worst = 0.0
        for c in np.unique(lab):
            sel = lab == c
            axis = (normals[sel] * areas[sel, None]).sum(axis=0)
            worst = max(worst, float(angle_between_deg(normals[sel], axis / np.linalg.norm(axis)).max()))
        assert worst > 30.0


def test_kmeans_is_deterministic(bench_parts):
    mesh = refine(bench_parts["freeform"], 100.0)
    a, b = kmeans_segment(mesh, 30.0), kmeans_segment(mesh, 30.0)
    np.testing.assert_array_equal(a.label, b.label)
    np.testing.assert_array_equal(a.axes, b.axes)


def test_kmeans_cap_gives_a_clear_error(bench_parts):
    mesh = refine(bench_parts["rotary"], 100.0)
    with pytest.raises(PlanError, match="no k up to 1 .*theta_T"):
        kmeans_segment(mesh, 30.0, max_k=1)


def test_unknown_method_lists_the_methods(bench_parts):
    with pytest.raises(ParameterError, match="article, article-rect, article-unordered, kmeans, box"):
        make_plan(bench_parts["airfoil"], ScanParams(), "wu")


def test_one_pipeline_serves_every_method(bench_parts):
    """plan(..., pipeline=) caches per stage and method: the same plan as a fresh run, a step change
    re-runs only viewpoints and path, and methods never share their segment-onwards entries."""
    from workbench.plan.pipeline import Pipeline

    part, pipe = bench_parts["rotary"], Pipeline()
    for method in ("article", "kmeans"):
        fresh = make_plan(part, ScanParams(), method)
        first = make_plan(part, ScanParams(), method, pipeline=pipe)
        again = make_plan(part, ScanParams(), method, pipeline=pipe)
        assert first.method == again.method == method
        assert again.cached == STAGES
        np.testing.assert_array_equal(first.path.positions, fresh.path.positions)
        np.testing.assert_array_equal(again.segmentation.label, fresh.segmentation.label)
        stepped = make_plan(part, ScanParams(step_mm=2.0), method, pipeline=pipe)
        assert stepped.cached == ("refine", "segment", "select", "layers", "rectangles", "lines")
    assert make_plan(part, ScanParams(), "box", pipeline=pipe).cached == ("refine",)


@pytest.mark.parametrize("name", ["airfoil", "freeform", "rotary"])
def test_article_has_no_more_regions_than_kmeans(plans, name):
    assert plans[name, "article"].segmentation.region_count <= plans[name, "kmeans"].segmentation.region_count


# -------------------------------------------------------------------------------------- layers


@pytest.mark.parametrize("key", STAGED_CASES, ids=ids)
def test_layers_inside_their_windows_and_complete(plans, key):
    plan = plans[key]
    mesh, seg, h = plan.mesh, plan.segmentation, plan.params.depth_of_field_mm
    for layer in plan.layers.layers:
        lo, hi = layer.window_mm
        assert 0 <= hi - lo <= h + 1e-9
        heights = layer.triangles @ layer.axis
        assert heights.min() >= lo - DEPTH_TOL_MM and heights.max() <= hi + DEPTH_TOL_MM
        np.testing.assert_array_equal(layer.axis, seg.axes[layer.region])
        assert (seg.label[layer.parent] == layer.region).all()
    parent = np.concatenate([layer.parent for layer in plan.layers.layers])
    tri = np.concatenate([layer.triangles for layer in plan.layers.layers])
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    total = np.bincount(parent, weights=area, minlength=mesh.facet_count)
    labelled = seg.label >= 0
    np.testing.assert_allclose(total[labelled], mesh.areas[labelled], rtol=1e-6)
    assert (total[~labelled] == 0).all()


# --------------------------------------------------------------------------- rectangles, lines


def _contains(frame, tol=1e-6):
    rect = frame.rect
    uv = frame.layer.triangles.reshape(-1, 3) @ frame.basis.T - rect.centre
    along, across = uv @ rect.long_dir, uv @ np.array([-rect.long_dir[1], rect.long_dir[0]])
    return bool(np.all(np.abs(along) <= rect.length_mm / 2 + tol) and np.all(np.abs(across) <= rect.width_mm / 2 + tol))


@pytest.mark.parametrize("key", ALL_CASES, ids=ids)
def test_frames_hold_the_layer_and_orient_the_scanner(plans, key):
    plan = plans[key]
    method = key[1]
    for frame, layer in zip(plan.frames, plan.layers.layers, strict=True):
        assert frame.layer is layer and _contains(frame)
        assert frame.rect.width_mm >= 0 and frame.rect.length_mm >= 0
        assert frame.origin @ layer.axis == pytest.approx(layer.mid_height_mm, abs=1e-9)
        R = frame.R_part_scanner
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(R[:, 2], -layer.axis, atol=1e-12)
        np.testing.assert_allclose(R[:, 1], frame.rect.long_dir @ frame.basis, atol=1e-12)
        best = fit_layer(layer).rect.area_mm2
        if method == "kmeans":
            # Sides along part X or Y projected on the plane (whichever projects longer) and its normal.
            ex, ey = frame.basis[:, 0], frame.basis[:, 1]
            d = ex if np.linalg.norm(ex) >= np.linalg.norm(ey) else ey
            cos = abs(frame.rect.long_dir @ d) / np.linalg.norm(d)
            assert min(cos, 1 - cos) == pytest.approx(0.0, abs=1e-12)  # long side along d or across it
            assert frame.rect.area_mm2 >= best * (1 - 1e-9)
            if abs(layer.axis[2]) > 1 - 1e-12:  # axis along Z: the part's own XY box
                pts = layer.triangles.reshape(-1, 3)
                sides = sorted([np.ptp(pts[:, 0]), np.ptp(pts[:, 1])])
                assert [frame.rect.width_mm, frame.rect.length_mm] == pytest.approx(sides)
        elif method == "box":
            assert frame.rect.area_mm2 >= best * (1 + BOX_GROWTH) ** 2 * (1 - 1e-9)
            # The grown box: every side exceeds the layer's extent along it by the growth.
            uv = layer.triangles.reshape(-1, 3) @ frame.basis.T
            spread = np.ptp(uv @ frame.rect.long_dir)
            assert frame.rect.length_mm == pytest.approx(spread * (1 + BOX_GROWTH), rel=1e-9)
        elif method == "article-rect":
            assert frame.rect.area_mm2 == pytest.approx(best, rel=1e-12) and frame.rect is frame.min_rect
            assert frame.rect.length_mm >= frame.rect.width_mm
        else:
            # The lines' rectangle may be turned from the minimum one, which the frame keeps.
            assert frame.min_rect.area_mm2 == pytest.approx(best, rel=1e-12)
            assert frame.rect.area_mm2 >= best * (1 - 1e-9)


@pytest.mark.parametrize("key", STAGED_CASES, ids=ids)
def test_lines_cover_the_rectangle_width(plans, key):
    plan = plans[key]
    method = key[1]
    w, H = plan.params.scan_width_mm, plan.params.standoff_mm
    for ll in plan.lines:
        frame, layer = ll.frame, ll.frame.layer
        near = float((layer.triangles @ layer.axis).max())
        assert ll.effective_width_mm == pytest.approx(w * (H - (near - layer.mid_height_mm)) / H, rel=1e-12)
        width = frame.rect.width_mm
        off = np.sort(np.asarray(ll.offsets_mm))
        np.testing.assert_allclose(ll.starts @ layer.axis, layer.mid_height_mm, atol=1e-9)
        np.testing.assert_allclose(ll.ends @ layer.axis, layer.mid_height_mm, atol=1e-9)
        length = np.linalg.norm(ll.ends - ll.starts, axis=1)
        d = (ll.ends - ll.starts)[length > 1e-9] / length[length > 1e-9, None]
        np.testing.assert_allclose(d, np.broadcast_to(frame.R_part_scanner[:, 1], d.shape), atol=1e-9)
        if method in ("article", "article-rect", "article-unordered"):
            assert (length <= frame.rect.length_mm + 1e-9).all()
            continue
        # Baselines: full-length lines, no strip dropped.
        np.testing.assert_allclose(length, frame.rect.length_mm, rtol=1e-12, atol=1e-9)
        if method == "kmeans":
            # Eq. 21 with the fan: N equal strips, each no wider than the effective width, N minimal.
            n = 1 if width <= ll.effective_width_mm else math.ceil(width / ll.effective_width_mm)
            assert ll.count == n
            np.testing.assert_allclose(off, (np.arange(n) + 0.5) * width / n - width / 2, atol=1e-9)
            reach = width / n / 2
            assert width / n <= ll.effective_width_mm * (1 + 1e-12)
        else:
            # box: lines (1 - overlap) w apart, their w-wide swaths cover the width, centred, minimal.
            spacing = w * (1 - BOX_OVERLAP_FRACTION)
            if ll.count > 1:
                np.testing.assert_allclose(np.diff(off), spacing, atol=1e-9)
                assert (ll.count - 2) * spacing + w < width  # one line fewer would not cover
            assert off.sum() == pytest.approx(0.0, abs=1e-9)
            reach = w / 2
        assert off[0] - reach <= -width / 2 + 1e-9 and off[-1] + reach >= width / 2 - 1e-9
        assert (np.diff(off) <= 2 * reach + 1e-9).all()


# --------------------------------------------------------------------------- viewpoints, path


@pytest.mark.parametrize("key", ALL_CASES, ids=ids)
def test_viewpoints_one_step_apart(plans, key):
    plan = plans[key]
    vp, step, H = plan.viewpoints, plan.params.step_mm, plan.params.standoff_mm
    total = 0
    for k, ll in enumerate(plan.lines):
        for li in range(ll.count):
            first, count = vp.line_first[k][li], vp.line_count[k][li]
            pts = vp.positions[first : first + count]
            L = float(np.linalg.norm(ll.ends[li] - ll.starts[li]))
            assert count == viewpoints_per_line(L, step)
            np.testing.assert_allclose(np.linalg.norm(np.diff(pts, axis=0), axis=1), step, atol=1e-9)
            np.testing.assert_allclose(pts @ ll.frame.layer.axis - ll.frame.layer.mid_height_mm, H, atol=1e-9)
            np.testing.assert_allclose(pts.mean(axis=0), (ll.starts[li] + ll.ends[li]) / 2 + H * ll.frame.layer.axis,
                                       atol=1e-9)
            total += count
    assert total == vp.count


def _sorted_rows(a):
    return a[np.lexsort(a.T[::-1])]


def _transit(p, axis_p, q, axis_q, c, safe_z, obstacle, skip=True):
    """Straight from p to q when the axes agree (SAME_AXIS_DEG, ``skip``) and that move is free of the
    part, or (with the scanner's body known: ``views``) when they differ up to TURN_SKIP_DEG, the
    straight move is shorter and keeps the body clear; else via the safe height when an end is below
    it and the straight move is not free."""
    if skip and np.dot(axis_p, axis_q) >= np.cos(np.radians(SAME_AXIS_DEG)) and obstacle.free(p, q)[0]:
        return float(np.linalg.norm(p - q))
    r_p, r_q = p + c * axis_p, q + c * axis_q
    if (r_p[2] < safe_z or r_q[2] < safe_z) and not obstacle.free(r_p, r_q)[0]:
        hp, hq = r_p.copy(), r_q.copy()
        hp[2], hq[2] = max(r_p[2], safe_z), max(r_q[2], safe_z)
        other = 2 * c + (hp[2] - r_p[2]) + float(np.linalg.norm(hp - hq)) + (hq[2] - r_q[2])
    else:
        other = 2 * c + float(np.linalg.norm(r_p - r_q))
    straight = float(np.linalg.norm(p - q))
    if (skip and obstacle.body and straight < other and np.dot(axis_p, axis_q) >= np.cos(np.radians(TURN_SKIP_DEG))
            and obstacle.turn_free(p, axis_p, q, axis_q)[0] != TURN_BLOCKED):  # fmt: skip
        return straight
    return other


@pytest.mark.parametrize("key", ALL_CASES, ids=ids)
def test_path_visits_every_viewpoint_once_in_serpentine_blocks(plans, key):
    plan = plans[key]
    path, vp, c = plan.path, plan.viewpoints, plan.params.clearance_mm
    n = len(plan.lines)
    scan = path.kind == SCAN
    assert scan.sum() == vp.count
    np.testing.assert_array_equal(_sorted_rows(path.positions[scan]), _sorted_rows(np.asarray(vp.positions)))
    assert sorted(path.order) == list(range(n))
    if key[1] == "article-unordered":
        assert path.order == tuple(range(n)) and path.variants == (0,) * n
    blocks = np.split(np.arange(len(path.kind)), np.flatnonzero(np.diff(path.layer)) + 1)
    assert [int(path.layer[b[0]]) for b in blocks] == list(path.order)
    corners_of = {}
    skipped = []  # per move between layers: straight from the last scan pose to the next first one
    for t, (b, k, v) in enumerate(zip(blocks, path.order, path.variants, strict=True)):
        kinds = path.kind[b]
        nt = int((kinds == TRANSIT).sum())
        assert nt in ((0,) if t == 0 else (0, 1, 2)) and (kinds[:nt] == TRANSIT).all()
        rest, pos = kinds[nt:], path.positions[b][nt:]
        has_approach, has_retract = bool(rest[0] == APPROACH), bool(rest[-1] == RETRACT)
        assert has_approach or (t > 0 and nt in (0, 1))  # only a skipped move enters a layer at its scan
        if nt == 1:  # the scanner turned in place: at the previous exit (this orientation) or here (the previous)
            assert key[1] == "views" and not has_approach
            at_exit = np.array_equal(path.positions[b[0]], corners_of[path.order[t - 1]][1])
            assert at_exit or np.array_equal(path.positions[b[0]], pos[0])
            turned = plan.frames[k if at_exit else path.order[t - 1]].R_part_scanner
            np.testing.assert_allclose(matrix_from_quat_wxyz(path.quat_wxyz[b[0]]), turned, atol=1e-9)
        assert has_retract or t < n - 1
        if t > 0:
            assert skipped[-1] == (not has_approach)
        skipped.append(not has_retract)
        assert (rest[int(has_approach) : len(rest) - int(has_retract)] == SCAN).all()
        axis = plan.lines[k].frame.layer.axis
        scan_pos = pos[int(has_approach) : len(pos) - int(has_retract)]
        if has_approach:
            np.testing.assert_allclose(pos[0], scan_pos[0] + c * axis, atol=1e-9)
        if has_retract:
            np.testing.assert_allclose(pos[-1], scan_pos[-1] + c * axis, atol=1e-9)
        first, count = vp.line_first[k], vp.line_count[k]
        p = vp.positions
        corners = [p[first[0]], p[first[0] + count[0] - 1], p[first[-1]], p[first[-1] + count[-1] - 1]]
        entry, exit_ = variant_corners(plan.lines[k].count)[v]
        np.testing.assert_array_equal(scan_pos[0], corners[entry])
        np.testing.assert_array_equal(scan_pos[-1], corners[exit_])
        corners_of[k] = (corners[entry], corners[exit_], axis)
        quats = path.quat_wxyz[b][nt:]
        assert (quats == quats[0]).all()
        np.testing.assert_allclose(matrix_from_quat_wxyz(quats[0]), plan.frames[k].R_part_scanner, atol=1e-9)
    if key[1] == "article-unordered":
        assert not any(skipped)  # each layer's block keeps its approach and retract
    # Lengths: the polyline's own; transit = approaches/retracts + line links + between layers.
    seg = np.linalg.norm(np.diff(path.positions, axis=0), axis=1)
    assert seg.sum() == pytest.approx(path.path_length_mm, rel=1e-12)
    assert path.scan_length_mm == pytest.approx(sum(((cnt - 1) * vp.step_mm).sum() for cnt in vp.line_count), rel=1e-9)
    link = scan[1:] & scan[:-1] & (path.layer[1:] == path.layer[:-1]) & (path.line[1:] != path.line[:-1])
    safe_z = float(plan.part.vertices[:, 2].max()) + c
    obstacle = scanner_clearance(plan.part, plan.params) if key[1] == "views" else clearance_of(plan.part, c)
    between = sum(
        _transit(*corners_of[a][1:], *corners_of[b][::2], c, safe_z, obstacle, key[1] != "article-unordered") - 2 * c
        for a, b in itertools.pairwise(path.order)
    )
    assert path.transit_length_mm == pytest.approx(2 * c * n + seg[link].sum() + between, rel=1e-9)


@pytest.mark.parametrize("name", NAMES + ("freeform-thin",))
def test_unordered_is_the_article_plan_without_ordering(plans, name):
    ordered, unordered = plans[name, "article"], plans[name, "article-unordered"]
    np.testing.assert_array_equal(ordered.segmentation.label, unordered.segmentation.label)
    np.testing.assert_array_equal(ordered.viewpoints.positions, unordered.viewpoints.positions)
    assert ordered.path.scan_length_mm == pytest.approx(unordered.path.scan_length_mm, rel=1e-12)
    if len(ordered.lines) <= EXACT_LIMIT:  # exact ordering: never worse than index order
        assert ordered.path.transit_length_mm <= unordered.path.transit_length_mm + 1e-9


@pytest.mark.parametrize("method", METHODS)
def test_timings_and_exports(plans, method):
    plan = plans["rotary", method]
    assert set(STAGES) <= set(plan.timings_ms) and "total" in plan.timings_ms
    assert plan.timings_ms["total"] == pytest.approx(sum(plan.timings_ms[s] for s in STAGES))
    json.dumps(plan_report(plan))
    assert program_csv(plan).count("\n") == len(plan.path.kind) + 1


@pytest.mark.parametrize("method", ["kmeans", "box"])
@pytest.mark.parametrize("seed", [3, 17])
def test_baselines_on_random_heightfields(mk, method, seed):
    v, f = mk.heightfield(seed, n=10, amplitude=150.0)
    part = part_from_arrays(v, f, name="hf")
    plan = make_plan(part, ScanParams(step_mm=5.0), method)
    seg, mesh = plan.segmentation, plan.mesh
    ok = seg.label >= 0
    assert angle_between_deg(mesh.normals[ok], seg.axes[seg.label[ok]]).max() <= 30.0 + 1e-9
    assert all(_contains(fr) for fr in plan.frames)
    assert (plan.path.kind == SCAN).sum() == plan.viewpoints.count


# ------------------------------------------------------------------------------------- robot


@pytest.mark.parametrize("key", CASES, ids=ids)
def test_robot_stage_reaches_the_scan_poses(plans, cell, key):
    from workbench.robot.program import run_robot_stages

    plan = plans[key]
    program = run_robot_stages(plan, cell)
    scan = (program.kind == SCAN) & (program.run == 0)  # the planned scan poses (not the run-in/out)
    assert scan.sum() == plan.viewpoints.count
    assert program.reachable[scan].all()
    assert program.exported[scan].all()
    assert program.timing["cycle_s"] >= program.timing["scan_s"] > 0


# ------------------------------------------------------------------------------- bench tables


def test_method_table_differences_and_markdown(bench_parts, tmp_path):
    from workbench.bench.methods import differences, markdown, method_table

    table = method_table({"airfoil": bench_parts["airfoil"]}, repeats=1, robot=False)
    assert [r["method"] for r in table] == list(METHODS)
    diffs = differences(table)
    assert [d["against"] for d in diffs] == [m for m in METHODS if m != "article"]
    base = table[0]
    for d, r in zip(diffs, table[1:], strict=True):
        assert d["path_mm"] == pytest.approx(r["path_mm"] - base["path_mm"])
        assert d["regions"] == r["regions"] - base["regions"]
    text = markdown(table + [{"part": "x", "method": "kmeans", "facets": 1, "error": "no k"}], diffs)
    rows = [line for line in text.splitlines() if line.startswith("| airfoil |") or line.startswith("| x |")]
    assert len(rows) == len(table) + len(diffs) + 1
    header = next(line for line in text.splitlines() if line.startswith("| part | method |"))
    assert all(row.count("|") == header.count("|") for row in rows[: len(table) + 1])
    pytest.importorskip("matplotlib")
    from workbench.bench.methods import plot_methods, plot_scaling

    paths = plot_methods(table, tmp_path)
    paths.append(plot_scaling([{"facets": n, "plan_ms": n / 100.0} for n in (1_000, 10_000)], tmp_path))
    assert all(p.stat().st_size > 0 and p.read_bytes()[:4] == b"\x89PNG" for p in paths)


@pytest.mark.parametrize("method", METHODS)
def test_simulated_coverage_of_each_method(plans, cell, method):
    from workbench.bench.methods import sim_coverage
    from workbench.robot.program import run_robot_stages

    plan = plans["rotary", method]
    assert sim_coverage(plan, run_robot_stages(plan, cell)) >= 0.99
