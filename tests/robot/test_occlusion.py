"""Occluded scan lines: a line whose own simulated profiles see too little of its layer (in the
depth of field) is never exported; the definition checked on a plate, through the robot stages
with something in the laser's way, and against the full simulator on a pocketed part."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from workbench.robot.occlusion import line_views


@pytest.fixture(scope="module")
def plate_program(plate, cell, robot):
    """(plan, program) of the flat plate (one layer, a few lines) in the default cell."""
    from workbench.robot.program import run_robot_stages

    plan = plate(120.0, 4.0)
    return plan, run_robot_stages(plan, cell, robot)


def _line_poses(program, line: int) -> np.ndarray:
    rows = np.flatnonzero((program.kind == 1) & (program.line == line) & (program.path_index >= 0))
    return program.T_part_scanner[rows]


def test_a_clear_line_sees_its_layer_and_a_blocked_one_does_not(plate_program):
    plan, prog = plate_program
    assert prog.counts["lines_occluded"] == 0 and not prog.occluded.any()
    assert prog.counts["lines_exported"] == prog.counts["lines"]
    poses = _line_poses(prog, 0)
    (clear,), stats = line_views(plan, [poses], [0])
    assert clear.seen_fraction > 0.9 and stats["rays"] == len(poses) * 33
    # a slab 100 mm above the plate, between the scanner (240 mm up) and the line: nothing reaches it
    lo, hi = poses[:, :3, 3].min(axis=0), poses[:, :3, 3].max(axis=0)
    slab = trimesh.creation.box(extents=(hi[0] - lo[0] + 300, hi[1] - lo[1] + 300, 5.0))
    slab.apply_translation([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 100.0])
    (blocked,), _ = line_views(plan, [poses], [0], obstacles=slab)
    assert blocked.seen == 0 and blocked.own == blocked.other == blocked.depth == 0
    assert blocked.obstacle == clear.own + clear.other + clear.depth > 0  # every ray that hit the plate
    assert "hit the table or a fixture in front of it" in blocked.reason(0.05)
    # the same poses 200 mm higher: the plate lies beyond the depth of field
    high = poses.copy()
    high[:, 2, 3] += 200.0
    (far,), _ = line_views(plan, [high], [0])
    assert far.seen == 0 and far.depth > 0 and "outside the depth of field" in far.reason(0.05)


def test_an_occluded_line_is_left_out_and_reported(monkeypatch, plate_program, cell, robot):
    """A box in the laser's way of one line only (not in the robot's way): that line, and only it,
    is left out as occluded, flagged in program.csv, and the plan exits incomplete."""
    import workbench.robot.occlusion as occlusion
    from workbench.cli import program_exit_code
    from workbench.errors import EXIT_INCOMPLETE
    from workbench.export.csv import ROBOT_CSV_COLUMNS
    from workbench.export.outputs import program_files
    from workbench.robot.program import run_robot_stages

    plan, prog = plate_program
    poses = _line_poses(prog, 1)
    lo, hi = poses[:, :3, 3].min(axis=0), poses[:, :3, 3].max(axis=0)
    # 40 mm below the scanner the fan is 17 mm wide: a 24 mm bar there along the line blocks its
    # fan alone (the neighbouring lines run 60 mm beside it)
    across = np.abs(poses[0, :3, 0])  # the fan's direction (scanner X), axis-aligned on the plate
    size = np.where(across > 0.9, 24.0, hi - lo + 40.0)
    size[2] = 5.0
    block = trimesh.creation.box(extents=size)
    block.apply_translation([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, float(lo[2]) - 40.0])
    real = occlusion.obstacle_mesh
    monkeypatch.setattr(occlusion, "obstacle_mesh", lambda c, T: trimesh.util.concatenate([real(c, T), block]))
    again = run_robot_stages(plan, cell, robot)
    assert again.counts["lines_occluded"] == 1
    assert again.counts["lines_exported"] == prog.counts["lines"] - 1
    (rec,) = again.unreachable_lines
    assert rec["occluded"] and rec["line"] == 1 and rec["reason"].startswith("occluded: 0 of")
    assert any("line 1: occluded" in t and "left out" in t for t in again.unreachable)
    assert not (again.exported & again.occluded).any() and again.occluded[(again.kind == 1) & (again.line == 1)].all()
    files, _ = program_files(plan, again)
    header, *rows = files["program.csv"].splitlines()
    col = header.split(",").index("occluded")
    assert header.split(",") == list(ROBOT_CSV_COLUMNS)
    assert sum(r.split(",")[col] == "1" for r in rows) == int(again.occluded.sum()) > 0
    import json

    assert program_exit_code(files, again, json.loads(files["plan.json"])) == EXIT_INCOMPLETE


@pytest.fixture(scope="module")
def pocket(cell, robot):
    """(plan, program) of the pocketed block: 10 mm step, regions of 1500 mm^2 and more (fast)."""
    from workbench.catalog import resolve_part
    from workbench.params import ScanParams
    from workbench.plan.pipeline import plan_part
    from workbench.robot.program import run_robot_stages

    plan = plan_part(resolve_part("pocket_block"), ScanParams(step_mm=10.0, min_region_mm2=1500.0))
    return plan, run_robot_stages(plan, cell, robot)


def test_the_simulator_agrees_with_the_occlusion_check(pocket):
    """Every line of the pocketed block simulated by the simulator's full sensor (640 rays,
    direction-angle limit): the lines left out as occluded measure (almost) nothing of their own
    layer, the exported ones measure it on most profiles."""
    from workbench.sim.scanner import LineScanner, simulate_scans

    plan, prog = pocket
    assert prog.counts["lines_occluded"] >= 1
    scanner = LineScanner.from_params(plan.params)
    scan = prog.kind == 1
    lines = {(int(L), int(t)) for L, t in zip(prog.layer[scan], prog.line[scan], strict=True)}
    checked = {"occluded": 0, "exported": 0}
    for L, t in sorted(lines):
        rows = np.flatnonzero(scan & (prog.layer == L) & (prog.line == t))
        result = simulate_scans(plan.mesh, prog.T_part_scanner[rows], scanner)
        own = np.isin(result.facet, plan.layers.layers[L].parent) & result.valid
        seen = float(own.any(axis=1).mean())
        if prog.occluded[rows].all():
            assert seen < 0.05, (L, t, seen)
            checked["occluded"] += 1
        elif prog.exported[rows].all():
            assert seen > 0.5, (L, t, seen)
            checked["exported"] += 1
    assert checked["occluded"] == prog.counts["lines_occluded"] and checked["exported"] >= 1
