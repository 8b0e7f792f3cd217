"""The region tools, the plots and the progress bar in a real browser (Playwright + Debian's
Chromium, as tests/ui/test_browser.py): skipping a region by a click on the part, the minimum-area
slider, the plots after a theta_T change, the progress bar while the scan is simulated."""

from __future__ import annotations

import re
import time

import numpy as np
import pytest
from test_browser import CHROMIUM, LAUNCH_ARGS, close_notifications, open_page, slider, wait_for
from ui_support import free_port

from workbench.frames import matrix_from_quat_wxyz, transform_points

sync_api = pytest.importorskip("playwright.sync_api")


@pytest.fixture(scope="module")
def app():
    from workbench.ui.app import WorkbenchApp

    app = WorkbenchApp("rotary", port=free_port(), method="article")  # the article's regions
    assert app.wait_idle(90)
    yield app
    app.stop()
    assert app.errors == [], f"unexpected exceptions in the app: {app.errors}"


@pytest.fixture(scope="module")
def page(app):
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=LAUNCH_ARGS)
        context, page = open_page(app, browser, 1200, 800)
        yield page
        context.close()
        browser.close()


def _screen_point(app, world: np.ndarray) -> tuple[float, float] | None:
    """Where a base-frame point (mm) shows in the one client's view (CSS px), or None if behind."""
    client = next(iter(app.server.get_clients().values()))
    cam = client.camera
    R = matrix_from_quat_wxyz(np.asarray(cam.wxyz))  # camera frame (OpenCV: +z ahead, +y down) in world
    p = R.T @ (np.asarray(world) - np.asarray(cam.position))
    if p[2] <= 0:
        return None
    width, height = cam.image_width, cam.image_height
    f = 0.5 * height / np.tan(0.5 * cam.fov)
    return width / 2 + f * p[0] / p[2], height / 2 + f * p[1] / p[2]


def test_a_click_on_the_part_skips_its_region(app, page):
    plan = app.plan
    regions = plan.segmentation.region_count
    assert regions >= 2
    page.get_by_role("button", name="View the part").click()
    time.sleep(2.0)  # the camera moves; software rendering settles
    part = app.part
    normals = np.cross(*(part.vertices[part.faces[:, k]] - part.vertices[part.faces[:, 0]] for k in (1, 2)))
    up = np.flatnonzero(normals[:, 2] / np.linalg.norm(normals, axis=1) > 0.8)  # faces turned to the camera
    centres = part.vertices[part.faces[up]].mean(axis=1)
    world = transform_points(app.placement.T_base_part, centres)
    shown = [(i, _screen_point(app, w)) for i, w in zip(up, world, strict=True)]
    client = next(iter(app.server.get_clients().values()))
    inside = [(i, xy) for i, xy in shown if xy is not None and 50 < xy[0] < client.camera.image_width * 0.6
              and 50 < xy[1] < client.camera.image_height - 50]
    assert inside, "no upward face of the part in view"
    facet, (x, y) = inside[len(inside) // 2]
    page.mouse.click(x, y)
    wait_for(lambda: app.plan.segmentation.region_count == regions - 1 and app.wait_idle(0.1), 60,
             "the plan without the clicked region")
    assert len(app.plan.params.skip_facets) == 1
    page.get_by_text(re.compile(r"left out: 1 skipped")).first.wait_for()
    page.get_by_role("button", name="Scan every region").click()
    wait_for(lambda: app.plan.segmentation.region_count == regions and app.wait_idle(0.1), 60, "every region again")


def test_area_slider_leaves_out_small_regions(app, page):
    app.controls.theta_t.value = 20.0  # the rotary part at 20 deg: four small regions beside large ones
    assert app.wait_idle(90)
    areas = app.plan.choice.areas_mm2
    area = slider(page, "Minimum region area (mm²)")
    area.focus()
    for _ in range(30):  # 30 x 50 = 1,500 mm^2
        page.keyboard.press("ArrowRight")
    wait_for(lambda: area.get_attribute("aria-valuenow") == "1500", what="the slider at 1500")
    wait_for(lambda: app.plan.params.min_region_mm2 == 1500.0 and app.wait_idle(0.1), 60, "the plan at 1500 mm²")
    small = int((areas < 1500.0).sum())
    assert 0 < small < len(areas) and app.plan.segmentation.region_count == len(areas) - small
    page.get_by_text(re.compile(rf"left out: {small} below the minimum area")).first.wait_for()


def test_plots_follow_a_theta_change(app, page):
    cycle = page.locator(".u-title").filter(has_text="Cycle time (s)")
    cycle.first.wait_for()
    wait_for(lambda: app.wait_idle(0.1), 90, "idle")
    before = cycle.first.inner_text()
    assert before == app.controls.plot_cycle.title
    theta = slider(page, "theta_T (deg)")
    theta.focus()
    for _ in range(10):
        page.keyboard.press("ArrowRight")
    wait_for(lambda: app.plan.params.theta_t_deg == 30.0 and app.wait_idle(0.1), 90, "the plan at 30 deg")
    wait_for(lambda: cycle.first.inner_text() == app.controls.plot_cycle.title != before, 30, "the new cycle plot")


def test_progress_bar_while_simulating(app, page):
    close_notifications(page)
    assert app.wait_idle(90)
    bar = page.locator(".mantine-Progress-root")
    page.get_by_role("button", name="Simulate scan").click()
    bar.first.wait_for(state="visible", timeout=30_000)
    page.get_by_text(re.compile(r"^Coverage [0-9.]+%")).first.wait_for(timeout=120_000)
    assert app.wait_idle(60) and app.coverage is not None
    bar.first.wait_for(state="hidden", timeout=30_000)
    page.locator(".u-title").filter(has_text="Coverage per region (%)").first.wait_for()
