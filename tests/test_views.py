"""The ``views`` planner: grouping, gating and coverage properties on small machined parts."""

from __future__ import annotations

import json

import manifold3d as mf
import numpy as np
import pytest
from shapely.geometry import LineString, Polygon

from workbench.frames import angle_between_deg
from workbench.params import ScanParams
from workbench.part import fixture_facets, part_from_arrays
from workbench.plan.alternatives import METHODS
from workbench.plan.alternatives import plan as plan_with_method
from workbench.plan.lines import band_extents
from workbench.plan.path import KINDS
from workbench.plan.views import group_views, plan_views, small_region_area_mm2, split_gap_mm
from workbench.plan.views_report import summary_line


def _mesh(solid: mf.Manifold) -> tuple[np.ndarray, np.ndarray]:
    m = solid.to_mesh64()
    return np.asarray(m.vert_properties, dtype=float)[:, :3].copy(), np.asarray(m.tri_verts, dtype=np.int64)


@pytest.fixture(scope="module")
def holed_plate():
    """A 240 x 160 x 8 mm plate with two through holes, a deep narrow bore and a pocket."""
    plate = mf.Manifold.cube((240.0, 160.0, 8.0))
    cuts = [
        mf.Manifold.cylinder(10.0, 12.0, quality=24).translate((60.0, 80.0, -1.0)),
        mf.Manifold.cylinder(10.0, 12.0, quality=24).translate((180.0, 80.0, -1.0)),
        mf.Manifold.cylinder(10.0, 1.5, quality=12).translate((120.0, 30.0, 2.0)),  # blind, narrow
        mf.Manifold.cube((40.0, 30.0, 5.0)).translate((100.0, 100.0, 4.0)),
    ]
    solid = plate - mf.Manifold.batch_boolean(cuts, mf.OpType.Add)
    v, f = _mesh(solid)
    return part_from_arrays(v, f, name="holed_plate", source="test:holed_plate")


@pytest.fixture(scope="module")
def plan(holed_plate):
    return plan_views(holed_plate, ScanParams())


def test_registered_and_named():
    assert "views" in METHODS and "article" in METHODS


def test_every_view_facet_within_theta_of_its_axis(plan):
    seg, mesh = plan.segmentation, plan.mesh
    labelled = seg.label >= 0
    ang = angle_between_deg(mesh.normals[labelled], seg.axes[seg.label[labelled]])
    assert ang.max() <= plan.params.theta_t_deg + 1e-6
    for layer in plan.layers.layers:  # and the layers are laid along their view's axis
        assert np.allclose(layer.axis, seg.axes[layer.region])


def test_every_scannable_facet_in_one_view_or_reported(plan):
    seg, mesh = plan.segmentation, plan.mesh
    scannable = ~fixture_facets(mesh.normals)
    reported = np.zeros(mesh.facet_count, dtype=int)
    for feature in plan.completion.unscanned:
        reported[feature.facets] += 1
        assert feature.reason in ("occluded", "housing", "left_out") and feature.area_mm2 > 0
    in_view = seg.label >= 0
    assert np.all(reported <= 1)
    assert np.all(in_view[scannable] ^ (reported[scannable] == 1))
    assert not np.any(in_view[~scannable]) and not np.any(reported[~scannable])


def test_narrow_bore_is_reported_not_scanned(plan):
    """The 3 mm blind bore's wall and floor: no view within theta_T sees them past the plate."""
    occluded = [u for u in plan.completion.unscanned if u.reason == "occluded"]
    near = [u for u in occluded if np.linalg.norm(u.centre_mm[:2] - np.array([120.0, 30.0])) < 3.0]
    assert near, "the narrow bore should be reported as not scannable"
    doc = plan.completion.as_dict()
    assert doc["not_scanned"] and doc["not_scanned_mm2"]["occluded"] > 0


def test_measurable_area_bounds_the_planned(plan):
    """What the kept lines measure is part of what some candidate line measures with its tool clear,
    which is part of the visible area; plan.json and the CLI line carry that share."""
    c = plan.completion
    assert c.planned_area_mm2 <= c.measurable_area_mm2 + 1e-6 <= c.visible_area_mm2 + 2e-6
    doc = c.as_dict()
    assert 0.0 < doc["measurable_of_visible"] <= 1.0
    squeezed = {**doc, "measurable_of_visible": 0.5}
    assert "can measure 50.0% of it" in summary_line(squeezed)
    if doc["measurable_of_visible"] >= doc["target_of_visible"]:
        assert "can measure" not in summary_line(doc)


def test_no_sliver_gets_a_line_of_its_own(plan):
    """Far fewer lines than regions of the article's division (one line per sliver there)."""
    article = plan_with_method(plan.part, plan.params, "article")
    assert sum(ll.count for ll in plan.lines) < 0.5 * sum(ll.count for ll in article.lines)


def _footprints(plan):
    """Per scan pose: its layer's pieces in the pose's scanner frame (x, y) and the fan half-width."""
    path = plan.path
    scan = np.flatnonzero(path.kind == KINDS.index("scan"))
    for i in scan:
        k = int(path.layer[i])
        ll = plan.lines[k]
        R = ll.frame.R_part_scanner
        xy = ((ll.frame.layer.triangles - path.positions[i]) @ R)[:, :, :2]
        yield i, xy, ll.effective_width_mm / 2.0


def test_no_trigger_on_pose_over_a_gap(plan):
    """Trigger on: a piece of the layer lies within a step of the fan's footprint; off: none does
    (exact distances with shapely, not the planner's own test)."""
    step = plan.params.step_mm
    gated = 0
    for i, xy, half in _footprints(plan):
        footprint = LineString([(-half, 0.0), (half, 0.0)])
        # only pieces whose bounding box comes within 2 steps of the footprint can be near it
        box = (xy[:, :, 1].min(axis=1) <= 2 * step) & (xy[:, :, 1].max(axis=1) >= -2 * step)
        box &= (xy[:, :, 0].min(axis=1) <= half + 2 * step) & (xy[:, :, 0].max(axis=1) >= -half - 2 * step)
        near = min((Polygon(t).distance(footprint) for t in xy[box]), default=np.inf)
        if plan.path.trigger[i]:
            assert near <= step + 1e-6, f"pose {i} has the trigger on {near:.2f} mm from any surface"
        else:
            gated += 1
            assert near >= step - 1e-6, f"pose {i} is gated {near:.2f} mm from the surface"
    assert gated > 0, "the holes must gate some poses"
    assert plan.path.gated_length_mm > 0
    assert not plan.path.trigger[plan.path.kind != KINDS.index("scan")].any()


def test_band_extents_exact():
    s = np.array([[0.0, 10.0, 0.0]])
    t = np.array([[0.0, 0.0, 10.0]])
    lo, hi = band_extents(s, t, 4.0, 6.0)
    assert np.allclose([lo[0], hi[0]], [0.0, 6.0])
    lo, hi = band_extents(s, t, 11.0, 12.0)
    assert np.isnan(lo[0]) and np.isnan(hi[0])


def test_planned_coverage_reaches_target(plan):
    c = plan.completion
    aim = c.target if c.cover_target is None else c.cover_target  # (lower only where the target is out of reach)
    assert aim <= c.target + 1e-12
    assert c.planned_area_mm2 >= aim * c.visible_area_mm2 - 1e-6
    assert c.visible_area_mm2 <= c.scannable_area_mm2 + 1e-6


def test_thresholds_follow_the_sensor():
    p = ScanParams()
    near = p.scan_width_mm * (p.standoff_mm - p.depth_of_field_mm / 2) / p.standoff_mm
    assert small_region_area_mm2(p) == pytest.approx(near**2)
    assert split_gap_mm(p) == pytest.approx(2 * p.clearance_mm + near)
    assert small_region_area_mm2(ScanParams(scan_width_mm=50.0)) < small_region_area_mm2(p)


def test_disconnected_patches_share_a_view(plan):
    """Two plateaus of one normal that do not touch (plate top either side of the pocket rim and
    the pocket floor) are one view."""
    from workbench.part import refine
    from workbench.plan.segment import segment

    mesh = refine(plan.part, plan.params.scan_width_mm)
    seg = segment(mesh, plan.params.theta_t_deg)
    view, axes, _ = group_views(mesh, seg, plan.params.theta_t_deg, small_region_area_mm2(plan.params))
    up = np.flatnonzero(seg.axes[:, 2] > 0.99)
    assert len(up) >= 2 and len(set(view[up])) == 1


def test_report_and_csv(plan):
    from workbench.export.csv import program_csv
    from workbench.export.report import plan_report

    doc = plan_report(plan)
    assert doc["method"]["planner"] == "views" and "views" in doc
    json.dumps(doc)
    assert program_csv(plan).count("\n") == len(plan.path.kind) + 1


@pytest.mark.parametrize("name", ["airfoil", "rotary", "freeform"])
def test_no_worse_than_article_on_benchmark_patches(name):
    from workbench.catalog import resolve_part

    part = resolve_part(name)
    views = plan_with_method(part, ScanParams(), "views")
    article = plan_with_method(part, ScanParams(), "article")
    assert views.path.path_length_mm <= article.path.path_length_mm * (1 + 1e-9)
    assert views.completion.planned_area_mm2 >= 0.99 * views.completion.visible_area_mm2


@pytest.mark.parametrize("theta", [15.0, 45.0, 75.0])
def test_grouping_properties_across_theta(holed_plate, theta):
    """At other thresholds too: views within theta_T; every scannable facet in one view or reported."""
    p = plan_views(holed_plate, ScanParams(theta_t_deg=theta))
    seg, mesh = p.segmentation, p.mesh
    labelled = seg.label >= 0
    assert angle_between_deg(mesh.normals[labelled], seg.axes[seg.label[labelled]]).max() <= theta + 1e-6
    reported = np.zeros(mesh.facet_count, dtype=int)
    for feature in p.completion.unscanned:
        reported[feature.facets] += 1
    scannable = ~fixture_facets(mesh.normals)
    assert np.all(labelled[scannable] ^ (reported[scannable] == 1))
    assert p.completion.planned_area_mm2 >= 0.99 * p.completion.visible_area_mm2 - 1e-6


def test_machined_bench_rows(holed_plate):
    from workbench.bench.machined import bench_machined, bench_machined_lines

    rows = bench_machined([("holed_plate", holed_plate)], methods=("article", "views"))
    assert [r["method"] for r in rows] == ["article", "views"]
    for r in rows:
        assert r["path_mm"] == pytest.approx(r["scan_mm"] + r["transit_mm"])
        assert 0.0 < r["coverage_scannable"] <= r["coverage_visible"] + 1e-9
    views = rows[1]
    assert views["coverage_visible"] >= 0.97  # the simulator agrees with the planner's estimate
    assert len(bench_machined_lines(rows)) == 4


def test_wide_tilts_stay_within_theta():
    """The wide run's axes (plan/views.py WIDE_TILTS): each within theta_T of the view it tilts, one at the limit."""
    from workbench.plan import views
    from workbench.plan.visibility import tilted_axes

    axis = np.array([0.6, 0.0, 0.8])
    out = tilted_axes(axis, 30.0, *views.WIDE_TILTS)
    assert len(out) == 1 + len(views.WIDE_TILTS[0]) * views.WIDE_TILTS[1]
    angles = np.degrees(np.arccos(np.clip(out @ axis, -1.0, 1.0)))
    assert angles.max() <= 30.0 + 1e-6 and angles.max() >= 30.0 - 1e-6
    assert np.allclose(np.linalg.norm(out, axis=1), 1.0)


def test_wide_run_shortens_the_holed_plate_with_its_coverage(real_parts_dir):
    """plate_holes.STL moves longer than it scans: the wide run takes the holes' walls in fewer views, a
    shorter path with the target share still measured (without the wide tilts: no such run, longer)."""
    from workbench.part import load_part
    from workbench.plan import views

    path = real_parts_dir / "plate_holes.STL"
    if not path.is_file():
        pytest.skip(f"plate_holes.STL not in {real_parts_dir}")
    part = load_part(path, units="mm")
    saved = views.WIDE_TILTS
    try:
        views.clear_cache()
        views.WIDE_TILTS = None
        plain = plan_views(part, ScanParams())
        views.clear_cache()
        views.WIDE_TILTS = saved
        wide = plan_views(part, ScanParams())
    finally:
        views.WIDE_TILTS = saved
        views.clear_cache()
    name = f"{views.COMPLETION_AXES[-1]} views a round, tilted up to theta_T"
    assert name not in plain.completion.runs["runs"] and name in wide.completion.runs["runs"]
    assert wide.path.path_length_mm < plain.path.path_length_mm
    assert wide.path.transit_length_mm / wide.path.scan_length_mm < plain.path.transit_length_mm / plain.path.scan_length_mm
    c = wide.completion
    assert c.planned_area_mm2 >= c.cover_target * c.visible_area_mm2 - 1e-6 and c.cover_target >= 0.99 - 1e-4


def test_merge_axes_is_the_greedy_merge_in_order():
    """cover.merge_axes: as the plain loop (each row kept unless within the limit of a row kept before);
    with ``known``: the rows that loop over (known, more) keeps after ``known``."""
    import math

    from workbench.plan import cover
    from workbench.plan.visibility import tilted_axes

    def loop(axes):
        cos, kept = math.cos(math.radians(cover.AXIS_MERGE_DEG)), []
        for a in axes:
            if np.all(np.isfinite(a)) and np.linalg.norm(a) >= 1e-9 and (not kept or max(k @ a for k in kept) < cos):
                kept.append(a / np.linalg.norm(a))
        return np.array(kept).reshape(-1, 3)

    known = loop(np.concatenate([tilted_axes(np.array([0.0, 0.0, 1.0]), 30.0),
                                 tilted_axes(np.array([1.0, 0.0, 0.0]), 30.0)]))  # fmt: skip
    more = np.concatenate([tilted_axes(np.array([0.0, 0.0, 1.0]), 30.0, (0.5, 1.0), 12),
                           tilted_axes(np.array([0.7071, 0.0, 0.7071]), 30.0, (0.5, 1.0), 12)])  # fmt: skip
    merged = loop(np.concatenate([known, more]))
    assert np.allclose(cover.merge_axes(np.concatenate([known, more, [[0.0, 0.0, 0.0]]])), merged)
    assert np.allclose(merged[: len(known)], known)
    assert np.allclose(cover.merge_axes(more, known=known), merged[len(known) :])
    assert 0 < len(merged) - len(known) < len(more)  # (some rows near the known ones or each other dropped)


def test_line_bands_are_band_extents_of_every_piece():
    """Each line's bands (lines.py ``_line_bands``: the deep pieces' extents from their corners, the rest
    by ``band_extents``, kept per layer) are band_extents' of every piece reaching into the band, bit for bit."""
    from workbench.plan import lines
    from workbench.plan.layers import Layer
    from workbench.plan.rectangles import fit_layer

    rng = np.random.default_rng(3)
    xy = rng.random((3000, 2)) * [300.0, 120.0]
    tri = np.concatenate([xy[:, None, :] + rng.normal(scale=4.0, size=(3000, 3, 2)), rng.random((3000, 3, 1))], axis=2)
    layer = Layer(region=0, index=0, axis=np.array([0.0, 0.0, 1.0]), window_mm=(0.0, 1.0), triangles=tri,
                  parent=np.arange(3000))  # fmt: skip
    ll = lines.place_lines(fit_layer(layer), 50.0, 240.0)
    every = np.arange(ll.count)
    got = lines._line_bands(ll, every, 1.0)
    again = lines._line_bands(ll, every[::-1], 1.0)  # (kept: the same arrays, in the order asked)
    assert all(a is b for a, b in zip(got, again[::-1], strict=True))
    s, t = lines._layer_st(ll.frame)
    half = ll.effective_width_mm / 2.0
    for k, (lo, reach) in enumerate(got):
        a, b = band_extents(s, t, ll.offsets_mm[k] - half, ll.offsets_mm[k] + half)
        inside = np.flatnonzero(np.isfinite(a))
        order = inside[np.argsort(a[inside], kind="stable")]
        assert np.array_equal(lo, a[order] - 1.0)
        assert np.array_equal(reach, np.maximum.accumulate(b[order] + 1.0))


def test_region_normals_are_the_unique_normals(holed_plate):
    """Grouping's distinct normals of a region by the mesh's normal classes are ``_unique_normals``' bit for bit."""
    from workbench.part import refine
    from workbench.plan.normal_pairs import region_normals
    from workbench.plan.views import _unique_normals

    mesh = refine(holed_plate, 30.0)
    rng = np.random.default_rng(2)
    for facets in (np.arange(mesh.facet_count), np.sort(rng.choice(mesh.facet_count, 200, replace=False)), np.array([3])):
        want, got = _unique_normals(mesh.normals[facets], mesh.areas[facets]), region_normals(mesh, facets)
        assert want[0].tobytes() == got[0].tobytes() and want[1].tobytes() == got[1].tobytes()
