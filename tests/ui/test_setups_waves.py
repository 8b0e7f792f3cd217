"""The browser's set-ups as the command line's (issues 11 and 15), in-process (no browser): a re-plan
places the part again as `workbench plan` would (the search in the robot wave), the simulation's
coverage is the union over every set-up, and "Skip what is out of reach" skips only what no set-up
reaches."""

from __future__ import annotations

import numpy as np
from ui_support import far_cell, plate_stl

from workbench.robot.placement import place_part


def _setups_key(setups) -> list[tuple]:
    return [(tuple(np.round(u.T_base_part[:3, 3], 3)), tuple(sorted(u.lines))) for u in setups]


def test_replan_places_the_part_again_as_the_command_line_does(make_app, tmp_path):
    plate = tmp_path / "plate.stl"
    plate.write_bytes(plate_stl())
    cell = far_cell()  # the cell's placement is out of reach: the search moves the part
    app = make_app(str(plate), cell=cell, default_stage=True, wait=False)
    app.controls.step.value = 8.0
    assert app.wait_idle(120)
    first = app.placement
    assert first.x_mm < 2800.0 and app.state.auto_placed is not None
    # A slider re-plan: the robot wave searches again (from the cell's placement, as the command line
    # without --placement), and its result is the command line's for the new plan.
    app.controls.width.value = 60.0
    assert app.wait_idle(180)
    assert app.plan.params.scan_width_mm == 60.0
    result, record = app.robot_result, app.state.placement_record()
    assert result is not None and result.program is app.state.placement_search.program
    assert record["mode"] == "auto" and record["setups_exported"]["lines"] == app.program.counts["lines"]
    program, cli_record, cli_setups = place_part(app.plan, cell, None)
    assert np.allclose(app.placement.T_base_part, program.T_base_part, atol=1e-6)
    assert _setups_key(result.setups) == _setups_key(cli_setups)
    assert record["setups_exported"] == cli_record["setups_exported"]
    assert app.program.counts["lines_exported"] == program.counts["lines_exported"]
    assert "Automatic placement" in app.controls.place_status.content
    # A placement the user gives is kept: a newer plan runs the robot stages there only.
    app.set_placement(x_mm=first.x_mm + 30.0)
    assert app.wait_idle(60) and app.state.auto_placed is None
    app.controls.width.value = 80.0
    assert app.wait_idle(60)
    assert app.placement.x_mm == first.x_mm + 30.0 and app.robot_result.setups == ()
    assert app.state.placement_record()["mode"] == "user"


def test_a_replan_search_is_cancelled_by_a_newer_plan(make_app, tmp_path):
    """Slider moves while the robot wave searches: each newer plan cancels the search of the last
    one; the one shown at the end is the search of the last values."""
    plate = tmp_path / "plate.stl"
    plate.write_bytes(plate_stl())
    app = make_app(str(plate), cell=far_cell(), default_stage=True, wait=False)
    app.controls.step.value = 8.0
    assert app.wait_idle(120)
    for width in (50.0, 70.0, 90.0):
        app.controls.width.value = width
    assert app.wait_idle(180)
    assert app.plan.params.scan_width_mm == 90.0
    assert app.state.placement_search.program is app.program
    assert app.robot_result.plan_generation == app.plan_generation
    assert app.program.counts["lines_exported"] == app.program.counts["lines"]

