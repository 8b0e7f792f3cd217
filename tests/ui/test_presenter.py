"""Presenter mode in a real browser: the first tab presents; a second tab shows its controls
disabled, cannot change the plan (the server drops what it sends), follows the presenter's changes
within a second, and takes over with the presenter key. Without --present the page says that
every tab shares one state."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from ui_support import free_port

CHROMIUM = Path("/usr/bin/chromium")
if not CHROMIUM.exists():
    pytest.skip(f"{CHROMIUM} not found (apt-get install -y chromium)", allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api", reason="the playwright package is missing")

LAUNCH_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--no-first-run"]
KEY = "presenter-key-1"


def slider(page, label: str):
    row = page.locator("div").filter(has=page.get_by_text(label, exact=True)).filter(has=page.locator("[role=slider]"))
    return row.last.locator("[role=slider]").first


def wait_for(predicate, timeout: float = 30.0, what: str = "condition") -> float:
    """Wait until ``predicate()``; returns the seconds it took."""
    start = time.monotonic()
    while time.monotonic() < start + timeout:
        if predicate():
            return time.monotonic() - start
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=LAUNCH_ARGS)
        yield b
        b.close()


def open_tab(app, browser):
    context = browser.new_context(viewport={"width": 800, "height": 560})
    page = context.new_page()
    page.set_default_timeout(60_000)
    n = len(app.server.get_clients())
    page.goto(app.url)
    page.get_by_text("scan length").wait_for()
    wait_for(lambda: len(app.server.get_clients()) > n, what="the tab to register")
    return context, page


def test_second_tab_follows_read_only_and_takes_over_with_the_key(browser):
    from workbench.ui.app import WorkbenchApp

    app = WorkbenchApp("rotary", port=free_port(), robot=False, present=True, presenter_key=KEY)
    contexts = []
    try:
        assert app.wait_idle(60)
        ctx, presenter = open_tab(app, browser)
        contexts.append(ctx)
        ctx, follower = open_tab(app, browser)
        contexts.append(ctx)
        presenter.get_by_text("You are the presenter").wait_for()
        follower.get_by_text("Following the presenter").wait_for()
        theta_f = slider(follower, "theta_T (deg)")
        wait_for(lambda: theta_f.get_attribute("data-disabled") is not None
                 or theta_f.get_attribute("aria-disabled") == "true", what="the follower's slider disabled")
        assert follower.get_by_role("button", name="Accept plan").is_disabled()
        assert not presenter.get_by_role("button", name="Accept plan").is_disabled()

        # The follower's key presses and clicks change nothing.
        gen = app.plan_generation
        theta_f.focus()
        follower.keyboard.press("ArrowRight")
        follower.get_by_role("button", name="Accept plan").click(force=True)
        time.sleep(1.5)
        assert app.controls.theta_t.value == 30 and app.plan_generation == gen
        assert app.accepted_plan is None
        wait_for(lambda: theta_f.get_attribute("aria-valuenow") == "30", what="the follower's slider put back")

        # The presenter's change shows in the follower's tab within a second.
        # Timed in the pages (Date.now(): one clock): the key press in the presenter's tab, the
        # follower's slider changing (a MutationObserver).
        theta_f.evaluate("""e => { window.followedAt = null; new MutationObserver(() => {
            if (e.getAttribute('aria-valuenow') === '31' && window.followedAt === null) window.followedAt = Date.now();
        }).observe(e, {attributes: true}); }""")
        theta_p = slider(presenter, "theta_T (deg)")
        theta_p.focus()
        pressed = presenter.evaluate("() => Date.now()")
        presenter.keyboard.press("ArrowRight")
        wait_for(lambda: app.controls.theta_t.value == 31, what="the presenter's change")
        wait_for(lambda: follower.evaluate("() => window.followedAt") is not None, timeout=10.0,
                 what="the follower to follow")
        took = (follower.evaluate("() => window.followedAt") - pressed) / 1000.0
        assert took < 1.0, f"the follower followed after {took:.2f} s"
        assert app.wait_idle(60)
        follower.get_by_text("theta_T 31 deg").first.wait_for()

        # The key makes the follower the presenter.
        key_field = follower.locator("div").filter(has=follower.get_by_text("Presenter key", exact=True)).filter(
            has=follower.locator("input")).last.locator("input").first
        key_field.fill(KEY)  # sent as typed; the right key hides the field
        follower.get_by_text("You are the presenter").wait_for()
        presenter.get_by_text("Following the presenter").wait_for()
        wait_for(lambda: theta_f.get_attribute("data-disabled") is None
                 and theta_f.get_attribute("aria-disabled") != "true", what="the new presenter's slider enabled")
        theta_f.focus()
        follower.keyboard.press("ArrowRight")
        wait_for(lambda: app.controls.theta_t.value == 32, what="the new presenter's change")
        assert app.roles.refused >= 1  # the follower's slider key press reached the server and was dropped
    finally:
        for c in contexts:
            c.close()
        app.stop()
    assert app.errors == []


def test_shared_mode_says_every_tab_shares_one_state(browser):
    from workbench.ui.app import WorkbenchApp

    app = WorkbenchApp("rotary", port=free_port(), robot=False)
    try:
        assert app.wait_idle(60)
        ctx, page = open_tab(app, browser)
        try:
            page.get_by_text("Sharing").click()
            page.get_by_text("Every tab open on this address").wait_for()
        finally:
            ctx.close()
    finally:
        app.stop()
