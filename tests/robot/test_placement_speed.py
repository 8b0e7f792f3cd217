"""The placement search's savings: robot stage runs stopped once they cannot win (``give_up``), no
placement run twice, the tool-point tests batched (workbench/robot/placement.py, program.py, reach.py)."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.frames import make_pose


@pytest.fixture(scope="module")
def small_plate(plate):
    return plate(width=120.0, step=8.0)


def test_give_up_stops_the_run_and_never_changes_a_finished_one(small_plate, cell, robot):
    from workbench.robot.errors import RunAbandoned
    from workbench.robot.program import run_robot_stages

    far = make_pose(np.eye(3), [3300.0, 0.0, 600.0])  # out of the arm's reach: every line left out
    asked = []
    with pytest.raises(RunAbandoned) as stopped:
        run_robot_stages(small_plate, cell, robot, T_base_part=far, give_up=lambda left: asked.append(set(left)) or True)
    keys = {(int(a), int(b)) for a, b in zip(small_plate.path.layer, small_plate.path.line, strict=True)
            if b >= 0}  # fmt: skip
    assert asked and asked[0] <= keys and stopped.value.solved == frozenset()
    plain = run_robot_stages(small_plate, cell, robot)
    kept = run_robot_stages(small_plate, cell, robot, give_up=lambda left: False)
    assert plain.counts == kept.counts
    assert np.array_equal(plain.exported, kept.exported) and np.allclose(plain.q, kept.q, equal_nan=True)


def test_no_placement_gets_the_robot_stages_twice(small_plate, cell, robot, monkeypatch):
    import workbench.robot.placement as placement

    full_runs = []
    real = placement.run_robot_stages

    def counted(plan, c, rb=None, **kw):
        if kw.get("only_lines") is None:
            full_runs.append((tuple(np.round(kw["T_base_part"][:3, 3], 3)), round(float(kw["T_base_part"][0, 0]), 6),
                              c.riser_mm))  # fmt: skip
        return real(plan, c, rb, **kw)

    monkeypatch.setattr(placement, "run_robot_stages", counted)
    settings = placement.PlacementSettings(grid_mm=300.0, rz_step_deg=180.0, max_full_runs=3, keep_complete_start=False,
                                           max_setups=1)  # fmt: skip
    result = placement.auto_place(small_plate, cell, robot, settings=settings)
    assert full_runs and len(full_runs) == len(set(full_runs))
    assert result.choice.lines_exported == result.choice.lines
    assert result.stats["runs_abandoned"] + result.report()["robot_stage_runs"] == len(full_runs)


def test_tool_points_in_the_table_as_before(cell):
    from workbench.frames import invert_pose
    from workbench.robot.reach import _in_table, tool_points

    rng = np.random.default_rng(3)
    R = np.linalg.qr(rng.normal(size=(200, 3, 3)))[0]
    F = np.tile(np.eye(4), (200, 1, 1))
    F[:, :3, :3] = R
    F[:, :3, 3] = np.asarray(cell.T_base_table)[:3, 3] + rng.uniform(-900.0, 900.0, size=(200, 3))
    pts = tool_points(cell)
    G = invert_pose(np.asarray(cell.T_base_table, dtype=float)) @ F  # the plain loop over poses and points
    inside = [any(np.all(np.abs(G[n, :3, :3] @ p + G[n, :3, 3]) < np.asarray(cell.table_size_mm) / 2.0) for p in pts)
              for n in range(len(F))]  # fmt: skip
    got = _in_table(F, pts, cell)
    assert got.any() and not got.all()
    assert got.tolist() == inside


def test_wall_clock_limit_keeps_the_best_found_and_says_so(small_plate, cell, robot):
    from workbench.robot.placement import PlacementSettings, auto_place

    settings = PlacementSettings(grid_mm=300.0, rz_step_deg=180.0, max_full_runs=3, keep_complete_start=False,
                                 wall_budget_s=0.0)  # fmt: skip
    result = auto_place(small_plate, cell, robot, settings=settings)
    report = result.report()
    assert report["robot_stage_runs"] == 1  # the first run always; none after the limit
    assert "the robot stage runs on the best placements" in result.stats["wall_bounded"]
    assert "wall-clock limit" in result.reason and "wall-clock limit" in report["time_bounded"]
    assert result.choice.lines_exported is not None
    relaxed = auto_place(small_plate, cell, robot, settings=PlacementSettings(
        grid_mm=300.0, rz_step_deg=180.0, max_full_runs=3, keep_complete_start=False, max_setups=1))
    assert "time_bounded" not in relaxed.report() and "wall_bounded" not in relaxed.stats
