"""The automatic placement in several set-ups in a real browser (Playwright + Debian's Chromium, as
tests/ui/test_browser.py; issue 15): an uploaded machined part that one placement cannot scan
whole moves to its chosen placement, the summary shows every runnable line exported over the
set-ups, the set-up selector moves the part, the RAPID downloaded is the one over all set-ups, the
simulated coverage is that of every set-up together, and a slider re-plan places the part again in
set-ups (the search in the robot wave)."""

from __future__ import annotations

import re
import zipfile

import numpy as np
import pytest
from test_browser import CHROMIUM, LAUNCH_ARGS, PART_UPLOAD, close_notifications, open_page, slider, wait_for
from ui_support import PARTS, free_port

from workbench.export.summary import setups_lines

sync_api = pytest.importorskip("playwright.sync_api")
POCKET_BLOCK = PARTS / "machined" / "pocket_block.stl"


def test_machined_upload_is_placed_in_set_ups_and_the_selector_moves_the_part(tmp_path):
    from workbench.ui.app import WorkbenchApp

    app = WorkbenchApp("rotary", port=free_port())
    try:
        assert app.wait_idle(120)
        with app._quiet():  # the views planner for the upload (one set of lines per scanner orientation)
            app.controls.method.value = "views"
        with sync_api.sync_playwright() as p:
            browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=LAUNCH_ARGS)
            context, page = open_page(app, browser, 1200, 900)
            try:
                page.locator(PART_UPLOAD).set_input_files(str(POCKET_BLOCK))
                # The upload is the current part a moment before its plan is requested: wait for its
                # plan, then for its automatic placement.
                wait_for(lambda: app.part.name == "pocket_block" and app.plan is not None
                         and app.plan.part is app.part and app.wait_idle(0.1) and app.program is not None,
                         timeout=300, what="the automatic placement of the upload")  # fmt: skip
                setups = app.robot_result.setups
                assert app.plan.method == "views" and len(setups) >= 2
                assert np.allclose(app.placement.T_base_part, setups[0].T_base_part)  # moved to set-up 1
                assert np.allclose(app.scene.part_node.position, setups[0].T_base_part[:3, 3])
                union = setups_lines(app.state.placement_record())[0]
                assert re.match(rf"all \d+ runnable scan lines exported in {len(setups)} set-ups", union)
                page.get_by_text(union).first.wait_for()  # the summary (and the Placement folder)
                page.get_by_text(re.compile(r"^Automatic placement: ")).first.wait_for()
                # The set-up selector: set-up 2 moves the part and animates its program.
                close_notifications(page)
                page.get_by_label("Set-up", exact=True).click()
                page.get_by_role("option", name=re.compile(r"^set-up 2: ")).click()
                # (the part moves first, the program follows in the same update: wait for both)
                wait_for(lambda: np.allclose(app.scene.part_node.position, setups[1].T_base_part[:3, 3])
                         and app.animator.robot_timeline.program is setups[1].program,
                         what="the part at set-up 2, its program animated")  # fmt: skip
                page.get_by_text(re.compile(rf"\(set-up 2 of {len(setups)}\)")).first.wait_for()
                # Accept and download the RAPID: one program over every set-up, as workbench plan writes.
                page.get_by_role("button", name="Accept plan").click()
                wait_for(lambda: app.export_files is not None, what="the acceptance")
                files = app.export_files[0]
                modules = {k: v for k, v in files.items() if k.endswith(".mod")}
                assert "program.mod" in modules and '"setups"' in files["plan.json"]
                button = page.get_by_role("button", name=re.compile(r"^Download (RAPID|program\.mod)"))
                wait_for(button.is_enabled, what="the RAPID download enabled")
                with page.expect_download() as info:
                    button.click()
                target = tmp_path / info.value.suggested_filename
                info.value.save_as(target)
                if len(modules) == 1:
                    assert target.read_text() == modules["program.mod"]
                else:
                    with zipfile.ZipFile(target) as z:
                        assert {n: z.read(n).decode() for n in z.namelist()} == modules
                # Simulate scan: the coverage of every set-up together (as workbench simulate).
                page.get_by_role("button", name="Simulate scan").click()
                text = page.get_by_text(re.compile(rf"^Coverage of all {len(setups)} set-ups together [0-9.]+%")).first
                text.wait_for(timeout=180_000)
                assert app.wait_idle(60) and len(app.sim_result.setup_rows) == len(setups)
                assert f"{100 * app.coverage.overall:.1f}%" in text.inner_text()
                # A slider re-plan: the robot wave places the part again, in set-ups, for the new lines.
                close_notifications(page)
                step = slider(page, "Scan step (mm)")
                step.focus()
                page.keyboard.press("ArrowRight")
                before = app.plan
                wait_for(lambda: app.plan is not before and app.wait_idle(0.1) and app.program is not None,
                         timeout=300, what="the placement of the re-plan")  # fmt: skip
                again = app.robot_result
                assert again.program is app.state.placement_search.program and len(again.setups) >= 2
                assert np.allclose(app.placement.T_base_part, again.setups[0].T_base_part)
                union = setups_lines(app.state.placement_record())[0]
                assert re.match(rf"all \d+ runnable scan lines exported in {len(again.setups)} set-ups", union)
                page.get_by_text(union).first.wait_for()
            finally:
                context.close()
                browser.close()
    finally:
        app.stop()
    assert app.errors == [], f"unexpected exceptions in the app: {app.errors}"
