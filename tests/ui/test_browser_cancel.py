"""The planner's progress and the Cancel button in a real browser (Playwright + Debian's Chromium,
as tests/ui/test_browser.py). The planner is slowed by checkpoints before the real plan
(test_cancel.SlowPlanner) so a plan runs long enough to be watched and cancelled; no robot."""

from __future__ import annotations

import re

import pytest
from test_browser import CHROMIUM, LAUNCH_ARGS, open_page, slider, wait_for
from test_cancel import SlowPlanner
from ui_support import free_port

from workbench.ui import waves as waves_module

sync_api = pytest.importorskip("playwright.sync_api")


@pytest.fixture(scope="module")
def slow_app():
    from workbench.ui.app import WorkbenchApp

    planner = SlowPlanner(steps=400, dt=0.05)  # 20 s a plan while slow
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(waves_module, "plan", planner)
        app = WorkbenchApp(port=free_port(), robot=False)
        assert app.wait_idle(60)
        yield app, planner
        app.stop()
    assert app.errors == [], f"unexpected exceptions in the app: {app.errors}"


def test_progress_shows_and_cancel_keeps_the_last_good_plan(slow_app, tmp_path):
    app, planner = slow_app
    good = app.plan
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=LAUNCH_ARGS)
        context, page = open_page(app, browser, 960, 720)
        planner.slow.set()
        theta = slider(page, "theta_T (deg)")
        theta.focus()
        page.keyboard.press("ArrowRight")
        page.get_by_text(re.compile(r"planning\.\.\. \(slow stage \d+: \d+%\)")).first.wait_for(timeout=30_000)
        assert page.locator(".mantine-Progress-root").first.is_visible()
        cancel = page.get_by_role("button", name="Cancel planning")
        cancel.wait_for(state="visible", timeout=30_000)
        page.screenshot(path=str(tmp_path / "planning.png"))
        cancel.click()
        page.get_by_text("planning cancelled").first.wait_for(timeout=30_000)
        cancel.wait_for(state="hidden", timeout=30_000)
        wait_for(lambda: app.wait_idle(0.1), 30, "the cancelled plan to stop")
        assert not planner.run_of(31.0)["finished"]  # stopped at a checkpoint, long before its 20 s
        assert app.plan is good and "planning cancelled" in app.status_text
        page.screenshot(path=str(tmp_path / "cancelled.png"))
        context.close()
        browser.close()
