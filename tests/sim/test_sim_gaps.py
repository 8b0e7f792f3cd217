"""Gap filling: extra short lines over the areas the default plan leaves unmeasured."""

from __future__ import annotations

import json

import numpy as np
import pytest
from sim_support import combine, overhang_pipe, plan_of, plate, write_stl

from workbench.errors import ParameterError
from workbench.sim.coverage import measure_coverage
from workbench.sim.gaps import fill_gaps, fill_gaps_program
from workbench.sim.scanner import LineScanner, simulate_program


@pytest.fixture(scope="module")
def pipe_plan():
    v, f = overhang_pipe()
    return plan_of(v, f, name="overhang_pipe")


@pytest.fixture(scope="module")
def pipe_filled(pipe_plan, cell, robot):
    return fill_gaps_program(pipe_plan, None, cell, robot=robot)


def test_default_plan_leaves_an_occluded_gap_that_filling_closes(pipe_plan, pipe_filled, robot):
    plan, program, cov, report = pipe_filled
    first = report["rounds"][0]
    # The default plan: the strip hides a band of the flank from the region's vertical view.
    assert report["initial_coverage"] < 0.98
    assert max(first["unmeasured_by_reason_mm2"], key=first["unmeasured_by_reason_mm2"].get) == "occluded"
    assert first["unmeasured_by_reason_mm2"]["occluded"] > 1000.0
    # Gap filling: short lines along the flank's own normal; the target is reached and said so.
    assert report["final_coverage"] >= 0.995 and report["reached"]
    assert report["stopped"] == "target reached"
    assert len(report["rounds"]) >= 2 and all(r["kept"] for r in report["rounds"][1:])
    added = report["added_regions"]
    assert added and all(r["lines"] >= 1 for r in added)
    tilt = np.degrees(np.arccos(np.clip(np.array([r["axis"] for r in added])[:, 2], -1, 1)))
    assert np.all(tilt > 5.0), f"the gap lines must look along the flank's own normal, not straight down: {tilt}"
    # Short: only the 150 mm band under the strip, not another pass over the part.
    assert sum(r["line_length_mm"] for r in added) < 0.5 * report["rounds"][0]["scan_length_mm"]
    assert plan.segmentation.region_count == pipe_plan.segmentation.region_count + len(added)
    assert sum(ll.count for ll in plan.lines) > sum(ll.count for ll in pipe_plan.lines)
    # Re-simulating the returned program independently gives the reported coverage.
    scan = simulate_program(program, plan.mesh, LineScanner.from_params(plan.params))
    again = measure_coverage(plan, scan, program)
    assert again.overall == pytest.approx(report["final_coverage"], abs=1e-5)
    assert cov.overall == pytest.approx(again.overall, abs=1e-9)
    assert program.counts["lines_exported"] == sum(ll.count for ll in plan.lines)


@pytest.fixture(scope="module")
def shelf_plan():
    """A 60 x 60 mm plate floating 20 mm over a 200 x 200 mm floor: the floor under it is hidden
    from straight above; within the 30 deg angle limit only ~10 mm under each edge can be seen."""
    v, f = combine(plate(size=200.0, n=4), plate(size=60.0, n=2, z=20.0))
    return plan_of(v, f, name="shelf")


def test_overhang_seen_from_the_sides(shelf_plan, cell, robot):
    # Along the gap's own normal (straight down) the floor under the plate stays hidden.
    _, _, _, down = fill_gaps_program(shelf_plan, None, cell, robot=robot, max_rounds=3, views=False)
    assert down["initial_coverage"] < 0.95
    assert down["final_coverage"] - down["initial_coverage"] < 0.005
    # Tilted views (within the angle limit) see under the plate's edges; the centre stays hidden,
    # so the target is not reached and the report says why it stopped and what is left.
    _, _, cov, report = fill_gaps_program(shelf_plan, None, cell, robot=robot, max_rounds=3)
    assert report["final_coverage"] - report["initial_coverage"] > 0.015
    assert not report["reached"]
    assert report["stopped"] in ("no progress", "no new gap facets", "no view sees the gaps", "max rounds")
    assert report["unmeasured_by_reason_mm2"]["occluded"] > 1000.0
    assert cov.by_reason_mm2["occluded"] == pytest.approx(report["unmeasured_by_reason_mm2"]["occluded"], abs=0.01)
    tilt = np.degrees(np.arccos(np.clip(np.array([r["axis"] for r in report["added_regions"]])[:, 2], -1, 1)))
    assert tilt.max() > 10.0 and tilt.max() <= 30.0 + 1e-6
    # A dropped round (no progress) is reported as not kept; a kept one gained area.
    for a, b in zip(report["rounds"], report["rounds"][1:], strict=False):
        assert b["kept"] == (b["coverage"] - a["coverage"] >= 1e-6)


def test_round_limit_and_bad_target(pipe_plan, cell, robot):
    plan, report = fill_gaps(pipe_plan, cell, max_rounds=0, robot=robot)
    assert report["stopped"] == "max rounds" and len(report["rounds"]) == 1
    assert plan is pipe_plan
    with pytest.raises(ParameterError, match="target coverage"):
        fill_gaps(pipe_plan, cell, target=1.5, robot=robot)
    with pytest.raises(ParameterError, match="max_rounds"):
        fill_gaps(pipe_plan, cell, max_rounds=-1, robot=robot)


def test_target_already_met_adds_nothing(cell, robot):
    v, f = plate(size=200.0, n=4)
    plan = plan_of(v, f, name="flat", step_mm=2.0)
    new_plan, report = fill_gaps(plan, cell, target=0.99, robot=robot)
    assert report["stopped"] == "target reached" and report["added_regions"] == []
    assert new_plan is plan


def _main(argv):
    from workbench.cli import main

    return main([str(a) for a in argv])


def test_plan_fill_gaps_cli_and_simulate(tmp_path, capsys):
    stl = write_stl(tmp_path / "overhang_pipe.stl", *overhang_pipe())
    plain, filled = tmp_path / "plain", tmp_path / "filled"
    # The article's method leaves the occluded band (the views planner's own completion covers it).
    assert _main(["plan", stl, "--method", "article", "--out", plain]) == 0
    assert _main(["plan", stl, "--method", "article", "--out", filled, "--fill-gaps", "--coverage-target", "99"]) == 0
    out = capsys.readouterr().out
    assert "gap filling: coverage" in out and "target reached" in out
    doc = json.loads((filled / "plan.json").read_text())
    gaps = doc["fill_gaps"]
    assert gaps["target"] == pytest.approx(0.99) and gaps["reached"] and gaps["final_coverage"] >= 0.99
    assert gaps["initial_coverage"] < 0.98 and gaps["added_regions"]
    rows = lambda d: len((d / "program.csv").read_text().splitlines())  # noqa: E731
    assert rows(filled) > rows(plain)
    # simulate re-creates the extended plan (the same poses as program.csv) and measures it.
    assert _main(["simulate", filled, "--no-deviation"]) == 0
    sim = json.loads((filled / "simulation.json").read_text())
    assert sim["coverage"]["overall"] == pytest.approx(gaps["final_coverage"], abs=1e-4)
    assert sim["program"]["poses"] == rows(filled) - 1
    assert _main(["simulate", plain, "--no-deviation"]) == 0
    sim_plain = json.loads((plain / "simulation.json").read_text())
    assert sim_plain["coverage"]["overall"] == pytest.approx(gaps["initial_coverage"], abs=1e-4)
    assert sim_plain["coverage"]["unmeasured_by_reason_mm2"]["occluded"] > 1000.0
    # --fill-gaps needs the robot.
    assert _main(["plan", stl, "--out", tmp_path / "none", "--fill-gaps", "--robot", "none"]) == 2
    assert "needs a robot" in capsys.readouterr().err
