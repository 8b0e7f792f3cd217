"""The workbench end to end in a real browser: Playwright driving Debian's Chromium (headless,
WebGL through SwiftShader). Skipped when /usr/bin/chromium or the playwright package is missing.

Needs: ``apt-get install -y chromium`` and ``pip install playwright`` (never ``playwright install``:
it downloads a browser). The tests share one app and one browser and run in file order (the upload
test switches the part to the rotary STL).
"""

from __future__ import annotations

import csv
import io
import json
import logging
import os
import re
import shutil
import time
from pathlib import Path

import pytest
from ui_support import PARTS, REPO, block_step, far_cell, free_port, plate_stl, sheet_step

from workbench.export.csv import ROBOT_CSV_COLUMNS
from workbench.ui import draw
from workbench.ui.controls import FACE_TYPE_CHOICE, UPLOAD_ACCEPT

CHROMIUM = Path("/usr/bin/chromium")
if not CHROMIUM.exists():
    pytest.skip(f"{CHROMIUM} not found (apt-get install -y chromium)", allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api", reason="the playwright package is missing (pip install playwright)")

LAUNCH_ARGS = [
    "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
    "--disable-sync", "--no-first-run",
]
TIMEOUT_MS = 60_000
SCREENSHOT = REPO / "docs" / "screenshot.png"
CSV_HEADER = list(ROBOT_CSV_COLUMNS)  # the robot program: the core columns, then joints and flags
PART_UPLOAD = f"input[type=file][accept='{UPLOAD_ACCEPT}']"  # meshes, STEP and IGES


@pytest.fixture(scope="module")
def app():
    from workbench.ui.app import WorkbenchApp

    app = WorkbenchApp(port=free_port())
    assert app.wait_idle(60)
    yield app
    app.stop()
    assert app.errors == [], f"unexpected exceptions in the app: {app.errors}"


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=LAUNCH_ARGS)
        yield b
        b.close()


def open_page(app, browser, width: int, height: int):
    """A new context and page on the app, once the app's own GUI shows (WebGL client running)."""
    context = browser.new_context(viewport={"width": width, "height": height}, accept_downloads=True)
    page = context.new_page()
    page.set_default_timeout(TIMEOUT_MS)
    page.goto(app.url)
    # "Connected" is not enough (without WebGL the client never registers): wait for our own GUI.
    page.get_by_text("scan length").wait_for()
    assert app.wait_connected(30), "the browser never registered with the server"
    return context, page


@pytest.fixture(scope="module")
def page(app, browser):
    # Software rendering costs grow with the canvas: a small window keeps key presses quick.
    context, page = open_page(app, browser, 960, 640)
    yield page
    context.close()


@pytest.fixture(autouse=True)
def no_logged_errors(caplog):
    caplog.set_level(logging.WARNING, logger="workbench.ui")
    yield
    bad = [r for r in caplog.records if r.levelno >= logging.ERROR]
    assert not bad, "errors logged: " + "; ".join(r.getMessage() for r in bad)


def slider(page, label: str):
    """The [role=slider] thumb in the row whose label is ``label``."""
    row = page.locator("div").filter(has=page.get_by_text(label, exact=True)).filter(has=page.locator("[role=slider]"))
    return row.last.locator("[role=slider]").first


def wait_for(predicate, timeout: float = 30.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def close_notifications(page, timeout: float = 15.0) -> None:
    """Close every notification (they animate in; software rendering makes that slow)."""
    notes = page.locator(".mantine-Notification-root")
    deadline = time.monotonic() + timeout
    while notes.count() and time.monotonic() < deadline:
        try:
            notes.first.locator("button").first.click(timeout=5000, force=True)
        except Exception:
            pass
        time.sleep(0.3)


def test_page_loads_the_default_part_and_panel(app, page, tmp_path):
    assert app.plan.part.name == "airfoil"
    page.get_by_text(re.compile(r"^airfoil \([0-9,]+ facets, [0-9,]+ refined")).first.wait_for()
    for label in ("theta_T (deg)", "Scan width w (mm)", "Depth of field h (mm)", "Best distance H (mm)",
                  "Scan step (mm)"):
        assert slider(page, label).count() == 1, label
    assert slider(page, "theta_T (deg)").get_attribute("aria-valuenow") == "30"
    page.get_by_text("Profile rate (Hz)").wait_for()
    page.get_by_role("button", name="Accept plan").wait_for()


    # The screenshot: the default view in a larger window, the scanner a third of the way along.
    page.set_viewport_size({"width": 1400, "height": 900})
    try:
        page.get_by_text("Software WebGL rendering detected").wait_for(timeout=10_000)
        close_notifications(page)
        app.controls.time.value = round(app._timeline.duration_s / 3, 2)
        time.sleep(3.0)  # software rendering: let the scene settle
        # docs/screenshot.png only when asked (WORKBENCH_UPDATE_SCREENSHOT=1): a test run leaves the
        # checkout as it found it.
        target = SCREENSHOT if os.environ.get("WORKBENCH_UPDATE_SCREENSHOT") else tmp_path / "screenshot.png"
        tmp = target.with_suffix(".tmp.png")
        page.screenshot(path=str(tmp))
        shutil.move(tmp, target)
    finally:
        page.set_viewport_size({"width": 960, "height": 640})
    assert target.stat().st_size > 10_000


def test_theta_slider_changes_the_summary(app, page):
    before = page.get_by_text("theta_T 30 deg").first.inner_text()
    theta = slider(page, "theta_T (deg)")
    theta.focus()
    page.keyboard.press("ArrowRight")
    page.get_by_text("theta_T 31 deg").first.wait_for()
    assert theta.get_attribute("aria-valuenow") == "31"
    assert app.wait_idle(30) and app.plan.params.theta_t_deg == 31.0
    assert page.get_by_text("theta_T 31 deg").first.inner_text() != before


def test_fifty_quick_key_presses_end_with_the_last_value(app, page):
    step = slider(page, "Scan step (mm)")
    step.focus()
    for _ in range(50):  # the keyboard directly: no actionability waits between presses
        page.keyboard.press("ArrowRight")
    wait_for(lambda: step.get_attribute("aria-valuenow") == "6", what="the slider at 6")
    wait_for(lambda: app.plan is not None and app.plan.params.step_mm == 6.0 and app.wait_idle(0.1),
             what="the plan of step 6 mm")
    page.get_by_text("step 6 mm").first.wait_for()
    assert app.errors == []


def test_stl_upload_replans(app, page):
    page.locator(PART_UPLOAD).set_input_files(str(PARTS / "rotary.stl"))
    page.get_by_text(re.compile(r"^rotary \([0-9,]+ facets, [0-9,]+ refined")).first.wait_for()
    # The part is set (and its name shown) a moment before its plan is requested: wait for its plan.
    wait_for(lambda: app.plan is not None and app.plan.part is app.part and app.wait_idle(0.1),
             timeout=60, what="the plan of the upload")
    assert app.plan.part.name == "rotary" and app.part_ref.kind == "upload"


def test_accept_and_export_download_csv(app, page, tmp_path):
    assert app.wait_idle(30)
    csv_button = page.get_by_role("button", name="Download program.csv")
    assert csv_button.is_disabled()
    page.get_by_role("button", name="Accept plan").click()
    wait_for(lambda: app.accepted_plan is not None, what="the acceptance")
    wait_for(csv_button.is_enabled, what="the export button enabled")
    with page.expect_download() as info:
        csv_button.click()
    download = info.value
    assert download.suggested_filename == "program.csv"
    target = tmp_path / "program.csv"
    download.save_as(target)
    text = target.read_text()
    assert text == app.export_files[0]["program.csv"]  # the accepted plan's file, byte for byte
    rows = list(csv.reader(io.StringIO(text)))
    assert rows[0] == CSV_HEADER
    kinds = [r[4] for r in rows[1:]]
    assert len(kinds) == len(app.accepted_program.kind)  # one row per program pose
    # The plan's poses, then each line's run-in and run-out (no detour on this part).
    assert sum(k not in ("run-in", "run-out") for k in kinds) == len(app.accepted_plan.path.kind)
    assert set(kinds) <= {"approach", "scan", "retract", "transit", "run-in", "run-out"} and "run-in" in kinds
    float(rows[1][5])


def test_bad_upload_shows_a_notification(app, page):
    plan = app.plan
    close_notifications(page)
    page.locator(PART_UPLOAD).set_input_files(
        files=[{"name": "bad.stl", "mimeType": "model/stl", "buffer": b"this is a text file, not a mesh\n"}]
    )
    page.get_by_text("Upload refused").wait_for()
    page.get_by_text("bad.stl holds no facets", exact=False).first.wait_for()
    assert app.plan is plan


def test_session_save_and_load(app, page, tmp_path):
    page.get_by_text("Session", exact=True).click()  # the folder starts collapsed
    with page.expect_download() as info:
        page.get_by_role("button", name="Save session").click()
    target = tmp_path / "session.json"
    info.value.save_as(target)
    doc = json.loads(target.read_text())
    assert doc["part"]["kind"] == "upload" and doc["part"]["name"] == "rotary.stl"
    assert doc["params"]["step_mm"] == 6.0
    page.locator("input[type=file][accept='.json']").set_input_files(str(target))
    page.get_by_text("Session loaded").wait_for()
    assert app.wait_idle(30) and app.plan.part.name == "rotary"


def test_second_tab_and_reload_show_the_current_state(app, page, browser):
    context, other = open_page(app, browser, 800, 560)
    try:
        other.get_by_text(re.compile(r"^rotary \([0-9,]+ facets, [0-9,]+ refined")).first.wait_for()  # the state, not the default part
        assert slider(other, "Scan step (mm)").get_attribute("aria-valuenow") == "6"
        # A change in one tab shows in the other (GUI state is shared).
        theta = slider(other, "theta_T (deg)")
        theta.focus()
        other.keyboard.press("ArrowLeft")
        page.get_by_text("theta_T 30 deg").first.wait_for()
        other.reload()
        other.get_by_text("theta_T 30 deg").first.wait_for()
    finally:
        context.close()


def test_simulate_scan_shows_the_coverage(app, page):
    assert app.wait_idle(60) and app.coverage is None
    page.get_by_role("button", name="Simulate scan").click()
    text = page.get_by_text(re.compile(r"^Coverage [0-9.]+%")).first
    text.wait_for(timeout=120_000)
    assert app.wait_idle(60) and app.coverage is not None
    assert f"Coverage {100 * app.coverage.overall:.1f}%" in text.inner_text()
    page.get_by_text(re.compile(r"^coverage$")).first.wait_for()  # the summary row
    assert "/cloud" in app._handles


def test_step_upload_plans_and_colours_by_face_type(app, page):
    assert ".step" in UPLOAD_ACCEPT and ".igs" in UPLOAD_ACCEPT
    data = block_step("MM")
    close_notifications(page)
    page.locator(PART_UPLOAD).set_input_files(files=[{"name": "block.step", "mimeType": "model/step", "buffer": data}])
    page.get_by_text("STEP: unit millimetre from the file", exact=False).first.wait_for()
    wait_for(lambda: app.plan is not None and app.plan.part is app.part and app.wait_idle(0.1),
             timeout=60, what="the plan of the STEP upload")
    part = app.plan.part
    assert part.name == "block" and part.brep is not None and app.part_ref.kind == "upload"
    page.get_by_text(re.compile(r"^block \([0-9,]+ facets, [0-9,]+ refined")).first.wait_for()  # the summary
    assert app.controls.colour_by() == "region" and FACE_TYPE_CHOICE in app.controls.colour_mode.options
    before = app.scene.sent_mesh
    # The colour dropdown in the page: pick the face-type mode.
    page.get_by_label("Colour the part by").click()
    page.get_by_role("option", name=FACE_TYPE_CHOICE).click()
    wait_for(lambda: app.controls.colour_by() == "face" and app.scene.sent_mesh is not before,
             what="the part coloured by face type")
    sent = app.scene.sent_mesh
    assert len(sent.triangles) == part.facet_count  # the part's own triangles, one colour per B-rep face
    by_face = {tuple(c) for c in sent.colours}
    assert draw.HOLE_WALL_COLOUR in by_face and draw.BLEND_COLOUR in by_face and len(by_face) == 3
    page.get_by_text("Colours by B-rep face type").first.wait_for()
    page.get_by_text("hole wall: too deep to see to its bottom (1 cylinder face)", exact=False).first.wait_for()
    page.get_by_text("blend: fillet, round or chamfer (4 cylinder faces)", exact=False).first.wait_for()


def test_bad_step_uploads_are_refused_and_the_part_stays(app, page):
    plan, part = app.plan, app.part
    assert part.brep is not None  # the STEP block of the test before
    good = block_step("MM")
    for name, content, why in [("half.step", good[: len(good) // 2], "corrupt|no shape"),
                               ("sheet.step", sheet_step(), r"sheet.step holds no solid \(")]:  # fmt: skip
        close_notifications(page)
        page.locator(PART_UPLOAD).set_input_files(files=[{"name": name, "mimeType": "model/step", "buffer": content}])
        page.get_by_text("Upload refused").wait_for()
        page.get_by_text(re.compile(why)).first.wait_for()
        assert app.wait_idle(30) and app.plan is plan and app.part is part
        note = app.notifications[-1]
        assert note.title == "Upload refused" and re.search(why, note.body) and "Traceback" not in note.body
        assert note.body.endswith("The current part and plan are kept.")
    assert app.controls.colour_by() == "face"  # the STEP part (and its colouring) stays


def test_upload_places_the_part_automatically(browser, tmp_path):
    """An upload the cell's placement cannot reach (the part's default at the far end of a long
    table): the part moves to the chosen placement and the summary shows every line exported."""
    from workbench.ui.app import WorkbenchApp

    app = WorkbenchApp("rotary", port=free_port(), cell=far_cell())
    try:
        app.controls.step.value = 8.0
        assert app.wait_idle(120)  # the first part is placed automatically; put it back out of reach
        app.set_placement(x_mm=3300.0)
        assert app.wait_idle(60) and app.program.counts["lines_exported"] == 0
        context, page = open_page(app, browser, 960, 640)
        try:
            stl = tmp_path / "plate.stl"
            stl.write_bytes(plate_stl(width=100.0))
            page.locator(PART_UPLOAD).set_input_files(str(stl))
            # The upload is the current part a moment before its plan is requested: wait for its plan.
            wait_for(lambda: app.part.name == "plate" and app.plan is not None and app.plan.part is app.part
                     and app.wait_idle(0.1) and app.program is not None,
                     timeout=120, what="the automatic placement of the upload")
            assert app.placement.x_mm < 2800.0
            n = app.program.counts["lines"]
            assert n > 0 and app.program.counts["lines_exported"] == n
            page.get_by_text(f"{n} of {n}", exact=True).first.wait_for()  # the summary's lines exported
            page.get_by_text(re.compile(r"^Automatic placement: ")).first.wait_for()
            assert "/cell/reach_map" in app._handles
        finally:
            context.close()
    finally:
        app.stop()
    assert app.errors == []
