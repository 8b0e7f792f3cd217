"""run_robot_stages(only_lines=...): only the scan lines named are solved, exported and joined."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.errors import WorkbenchError
from workbench.plan.path import KINDS
from workbench.robot.program import run_robot_stages
from workbench.robot.setups import exported_lines

SCAN = KINDS.index("scan")


@pytest.fixture(scope="module")
def plate_plan(plate):
    return plate(width=300.0, step=6.0)


@pytest.fixture(scope="module")
def full(plate_plan, cell, robot):
    return run_robot_stages(plate_plan, cell, robot)


def _keys(plan) -> list[tuple[int, int]]:
    path = plan.path
    scan = path.kind == SCAN
    return sorted({(int(L), int(t)) for L, t in zip(path.layer[scan], path.line[scan], strict=True)})


def test_every_line_named_is_todays_run(plate_plan, full, cell, robot):
    every = run_robot_stages(plate_plan, cell, robot, only_lines=_keys(plate_plan))
    assert not every.skipped.any() and every.skipped_lines == ()
    np.testing.assert_array_equal(every.exported, full.exported)
    np.testing.assert_array_equal(every.path_index, full.path_index)
    np.testing.assert_allclose(np.nan_to_num(every.q), np.nan_to_num(full.q))
    assert every.unreachable == full.unreachable and every.updates == full.updates


def test_lines_not_named_are_skipped_not_solved_not_problems(plate_plan, full, cell, robot):
    keys = _keys(plate_plan)
    assert len(keys) >= 3
    run = keys[1::2]
    sub = run_robot_stages(plate_plan, cell, robot, only_lines=run)
    assert exported_lines(sub) == exported_lines(full) & set(run)
    assert exported_lines(sub), "the plate's lines run at the default placement"
    plan_row = sub.path_index >= 0
    named = np.array([(int(L), int(t)) in set(run) for L, t in zip(sub.layer, sub.line, strict=True)])
    scan = sub.kind == SCAN
    # every scan pose of a line not named is skipped: no joints, not exported, not a problem
    assert np.all(sub.skipped[scan & plan_row & ~named])
    assert not sub.skipped[scan & named].any()
    assert np.all(np.isnan(sub.q[sub.skipped])) and not sub.exported[sub.skipped].any()
    assert sub.counts["unreachable"] == int((~sub.reachable & ~sub.skipped).sum())
    assert sub.counts["lines"] == len(run) and sub.counts["lines_skipped"] == len(keys) - len(run)
    assert {r["line"] for r in sub.skipped_lines} == {t for _, t in keys if (_, t) not in set(run)}
    assert all(r["reason"] == "run in another set-up" for r in sub.skipped_lines)
    assert not any(r["line"] not in {t for _, t in run} for r in sub.unreachable_lines)
    # proportionally cheaper: the IK never sees the lines not run
    assert sub.stats["ik_poses"] < full.stats["ik_poses"]
    # the moves join the lines run: no scan move into a skipped line's poses
    exp = np.flatnonzero(sub.exported)
    assert set(zip(sub.layer[exp][scan[exp]].tolist(), sub.line[exp][scan[exp]].tolist(), strict=True)) <= set(run)


def test_unknown_line_is_refused(plate_plan, cell, robot):
    with pytest.raises(WorkbenchError, match="does not have"):
        run_robot_stages(plate_plan, cell, robot, only_lines=[(0, 999)])


def test_a_layer_not_run_leaves_no_pose_of_its_own(cell, robot):
    import trimesh

    from workbench.params import ScanParams
    from workbench.part import part_from_arrays
    from workbench.plan.pipeline import plan_part

    box = trimesh.creation.box((160.0, 80.0, 40.0))
    box.apply_translation((0.0, 0.0, 20.0))
    plan = plan_part(part_from_arrays(box.vertices, box.faces, name="box"), ScanParams(step_mm=4.0))
    full = run_robot_stages(plan, cell, robot)
    done = exported_lines(full)
    assert done and len(_keys(plan)) > len(done)
    sub = run_robot_stages(plan, cell, robot, only_lines=sorted(done))
    assert exported_lines(sub) == done
    layers = {L for L, _ in done}
    assert set(sub.layer[sub.exported & (sub.path_index >= 0)].tolist()) <= layers  # transits included
    assert not sub.unreachable and sub.counts["unreachable"] == 0
