"""The region tools in-process: a click on the part skips or chooses its region, the minimum-area
slider, "Skip what is out of reach", "Scan every region", and the choice in the session."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.frames import transform_points
from workbench.plan.pipeline import plan_part
from workbench.robot.problems import out_of_reach_facets
from workbench.ui.regions import CLICK_OFF, CLICK_ONLY


def _ray_onto(app, facet: int) -> tuple[np.ndarray, np.ndarray]:
    """A click ray (base frame) that hits input ``facet`` (the file's index) of the shown part from outside."""
    part = app.part
    tri = part.vertices[part.faces[part.part_facets([facet])[0]]]
    centre = tri.mean(axis=0)
    n = np.cross(tri[1] - tri[0], tri[2] - tri[0])
    n /= np.linalg.norm(n)
    T = app.placement.T_base_part
    origin = transform_points(T, (centre + 300.0 * n)[None])[0]
    return origin, -(T[:3, :3] @ n)


def _facet_of_region(plan, region: int) -> int:
    facets = plan.segmentation.facets_of(region)
    return int(plan.part.source_facet[plan.mesh.parent[facets[len(facets) // 2]]])


def test_click_skips_a_region_and_a_second_click_brings_it_back(make_app):
    app = make_app("rotary")
    full = app.plan
    regions = full.segmentation.region_count
    assert regions >= 2 and f"all {regions} regions scanned" in app.controls.choice_info.content
    facet = _facet_of_region(full, 1)
    assert app.picker.click_ray(*_ray_onto(app, facet)) == facet
    assert app.wait_idle(60)
    assert app.plan.segmentation.region_count == regions - 1
    assert app.plan.params.skip_facets == (facet,)
    assert "left out: 1 skipped" in app.controls.choice_info.content
    hit = np.isin(app.plan.mesh.parent, app.part.part_facets([facet]))
    assert (app.plan.segmentation.label[hit] == -1).all()
    # the same region, clicked anywhere, is scanned again
    other = int(full.part.source_facet[full.mesh.parent[np.flatnonzero(full.segmentation.label == 1)[0]]])
    app.picker.click_ray(*_ray_onto(app, other))
    assert app.wait_idle(60) and app.plan.segmentation.region_count == regions
    assert app.plan.params.skip_facets == ()


def test_only_the_chosen_regions_then_every_region(make_app):
    app = make_app("rotary")
    full = app.plan
    app.controls.click_mode.value = CLICK_ONLY
    facet = _facet_of_region(full, 0)
    app.picker.click_ray(*_ray_onto(app, facet))
    assert app.wait_idle(60)
    assert app.plan.segmentation.region_count == 1 and app.plan.params.only_facets == (facet,)
    np.testing.assert_allclose(app.plan.segmentation.axes[0], full.segmentation.axes[0])
    app.controls.click_mode.value = CLICK_OFF
    assert app.picker.click_ray(*_ray_onto(app, _facet_of_region(full, 1))) is not None
    assert app.wait_idle(60) and app.plan.segmentation.region_count == 1  # a click does nothing now
    app.controls.min_area.value = 1000.0
    assert app.wait_idle(60)
    app.picker.clear()
    assert app.wait_idle(60)
    assert app.plan.segmentation.region_count == full.segmentation.region_count
    assert app.controls.min_area.value == 0.0 and app.plan.params.only_facets == ()


def test_area_slider_drops_small_regions_like_the_core(make_app):
    app = make_app("freeform", method="article")  # the article's regions, as plan_part divides them
    app.controls.theta_t.value = 20.0  # small regions (a few hundred mm^2) beside large ones
    assert app.wait_idle(60)
    areas = app.plan.choice.areas_mm2
    limit = 1000.0
    assert (areas < limit).any() and (areas >= limit).any()
    app.controls.min_area.value = limit
    assert app.wait_idle(60)
    assert app.plan.segmentation.region_count == int((areas >= limit).sum())
    core = plan_part(app.part, app.plan.params)
    np.testing.assert_array_equal(app.plan.path.positions, core.path.positions)
    assert "below the minimum area" in app.controls.choice_info.content


def test_the_choice_is_part_of_the_session(make_app):
    a = make_app("rotary")
    facet = _facet_of_region(a.plan, 1)
    a.picker.click_ray(*_ray_onto(a, facet))
    a.controls.min_area.value = 500.0
    assert a.wait_idle(60)
    data = a.save_session()
    b = make_app("airfoil")
    assert b.load_session(data) and b.wait_idle(60)
    assert b.plan.params == a.plan.params
    assert b.plan.params.skip_facets == (facet,) and b.plan.params.min_region_mm2 == 500.0


def test_skip_what_is_out_of_reach(make_app):
    app = make_app("freeform")
    assert not app.picker.skip_unreachable()  # in the default placement every region is in reach
    app.set_placement(x_mm=app.placement.x_mm + 600.0)  # one of the three regions goes beyond the arm
    assert app.wait_idle(120)
    program, regions = app.program, app.plan.segmentation.region_count
    facets = out_of_reach_facets(app.plan, program)
    assert 0 < len(facets) < regions
    assert app.picker.skip_unreachable() and app.wait_idle(120)
    assert app.plan.segmentation.region_count == regions - len(facets)
    assert set(facets) <= set(app.plan.params.skip_facets)
    scan = (app.program.trigger == 1) & (app.program.path_index >= 0)
    assert app.program.reachable[scan].all()


def test_plots_follow_the_plan_robot_and_simulation(make_app):
    from workbench.ui.panels import COVERAGE_PLOT_EMPTY

    app = make_app("rotary")
    c = app.controls
    x, y = c.plot_cycle.data
    breakdown = app.program.timing["breakdown_s"]
    np.testing.assert_allclose(y, list(breakdown.values()))
    assert sum(list(breakdown.values())[:3]) == pytest.approx(app.program.timing["cycle_s"], abs=0.01)
    assert c.plot_coverage.title == COVERAGE_PLOT_EMPTY and len(c.plot_coverage.data[0]) == 0
    assert app.simulate() and app.wait_idle(120)
    rx, ry = c.plot_coverage.data
    per_region = app.coverage.per_region
    np.testing.assert_allclose(ry, [100 * r["fraction"] for r in per_region])
    assert len(rx) == app.plan.segmentation.region_count
    before = c.plot_cycle.title
    c.theta_t.value = 20.0  # more regions: the plots follow the new plan
    assert app.wait_idle(120)
    assert c.plot_coverage.title == COVERAGE_PLOT_EMPTY  # the simulation no longer fits
    assert c.plot_cycle.title != before
    np.testing.assert_allclose(c.plot_cycle.data[1], list(app.program.timing["breakdown_s"].values()))


def test_small_things_units_hint_ordinals_and_one_excluded_count(bench_plans):
    from workbench.export.report import excluded_part_facets, plan_report
    from workbench.ui import draw
    from workbench.ui.panels import summary_text, units_hint

    assert "scan width" in units_hint((0.4, 0.3, 0.1), 100.0, 2600.0)  # a part in m read as mm
    assert "reach" in units_hint((25_000.0, 100.0, 10.0), 100.0, 2600.0)  # in 0.1 mm
    assert units_hint((500.0, 300.0, 100.0), 100.0, 2600.0) == ""
    assert [draw.ordinal(n) for n in (1, 2, 3, 4, 11, 12, 13, 21, 22, 103)] == [
        "1st", "2nd", "3rd", "4th", "11th", "12th", "13th", "21st", "22nd", "103rd"]
    plan = bench_plans["rotary"]
    n = int(excluded_part_facets(plan).sum())
    assert plan_report(plan)["part"]["excluded_facets"] == n
    text = summary_text(plan, "", robot_enabled=False, robot_result=None, sim=None)
    assert f"{n:,} of the part's facets excluded as fixture-facing" in text
    assert draw.PROBLEM_COLOUR != draw.LASER_COLOUR and min(draw.CLOUD_COLOUR) > 150


def test_views_unscanned_features_have_their_reasons_colours_and_legend_rows():
    """The region colours of a views plan: each not-scanned feature's facets in its reason's colour,
    its legend row first; an article plan has none."""
    from dataclasses import replace

    from workbench.catalog import resolve_part
    from workbench.plan.alternatives import plan
    from workbench.plan.views_report import Unscanned
    from workbench.ui import draw

    part = resolve_part("airfoil")
    views_plan = plan(part, None, "views")
    plain = draw.coloured_mesh(views_plan, "region")
    hidden, walls = np.arange(0, 12), np.arange(40, 45)
    feature = [Unscanned(facets=f, area_mm2=1.0, centre_mm=np.zeros(3), normal=np.array([0.0, 0.0, 1.0]), reason=r)
               for f, r in ((hidden, "occluded"), (walls, "housing"))]
    shown = replace(views_plan, completion=replace(views_plan.completion, unscanned=tuple(feature)))
    cm = draw.coloured_mesh(shown, "region")
    occluded, housing = draw.UNSCANNED_COLOURS["occluded"], draw.UNSCANNED_COLOURS["housing"]
    assert (cm.colours[hidden] == occluded[0]).all() and (cm.colours[walls] == housing[0]).all()
    rest = np.setdiff1d(np.arange(len(cm.colours)), np.concatenate([hidden, walls]))
    assert (cm.colours[rest] == plain.colours[rest]).all()
    assert cm.legend[:2] == ((occluded[1], occluded[0]), (housing[1], housing[0]))
    assert cm.legend[2:] == plain.legend
    article = draw.coloured_mesh(plan(part, None, "article"), "region")
    assert not any(label.startswith(("not scannable", "left out")) for label, _ in article.legend)
