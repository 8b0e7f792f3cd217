"""Automatic placement (workbench/robot/placement.py) and its command-line wiring."""

from __future__ import annotations

import json

import numpy as np
import pytest

from workbench.frames import make_pose


@pytest.fixture(scope="module")
def long_table(cell):
    """The default cell with a 2.4 m table (x 1100 to 3500 mm) reaching far beyond the arm, and the
    part's placement at its far end (x 3300 mm: out of reach)."""
    T_table = make_pose(np.eye(3), [2300.0, 0.0, 295.0])
    T_part = make_pose(np.eye(3), [3300.0, 0.0, 600.0])
    return cell.replace(table_size_mm=[2400.0, 800.0, 590.0], T_base_table=T_table, T_base_part=T_part)


@pytest.fixture(scope="module")
def small_plate(plate):
    return plate(width=120.0, step=8.0)


@pytest.fixture(scope="module")
def far_result(small_plate, long_table, robot):
    from workbench.robot.placement import PlacementSettings, auto_place

    seen = []
    settings = PlacementSettings(grid_mm=200.0, rz_step_deg=90.0, max_full_runs=2)
    result = auto_place(small_plate, long_table, robot, settings=settings, progress=lambda f, t: seen.append(f))
    return result, seen


def test_search_from_out_of_reach_exports_every_line(far_result, long_table):
    result, seen = far_result
    start = result.candidates[0]
    assert start.reach_lines == 0.0  # the far end of the table is out of reach
    assert result.searched
    c = result.program.counts
    assert c["lines"] > 0 and c["lines_exported"] == c["lines"]
    assert c["unreachable"] == 0 and c["colliding"] == 0
    assert np.allclose(result.program.T_base_part, result.T_base_part)
    assert result.T_base_part[0, 3] < 2800.0  # moved towards the robot
    assert result.T_base_part[2, 3] == pytest.approx(600.0)  # height kept
    assert result.choice.lines_exported == c["lines"]
    assert "exports all" in result.reason
    assert len(result.setups) == 1 and result.setups[0].program is result.program  # complete: one set-up
    assert result.report()["setups_exported"]["lines_exported"] == c["lines"]
    assert seen == sorted(seen) and seen[-1] == 1.0
    verdict = result.report()["lines"]  # every line exported: nothing left to explain
    assert verdict["exported"] == verdict["lines"] == verdict["reachable_somewhere"] == c["lines"]
    assert verdict["no_placement"] == verdict["other_placement"] == verdict["not_settled"] == []


def test_reach_map_covers_the_table(far_result, long_table):
    result, _ = far_result
    m = result.reach_map
    assert m.u_mm.tolist() == [-1200.0 + 200.0 * k for k in range(13)]
    assert m.v_mm.tolist() == [-400.0 + 200.0 * k for k in range(5)]
    assert m.rz_deg.tolist() == [0.0, 90.0, -180.0, -90.0]
    assert m.score.shape == (4, 5, 13)
    fits = np.isfinite(m.score)
    assert not fits[:, [0, -1]].any() and not fits[:, :, [0, -1]].any()  # the 400 x 120 mm plate sticks out
    assert fits[:, 2, 1:-1].all()  # on the table's middle line it fits at every rotation
    assert np.nanmax(m.score) == 1.0 and np.nanmin(m.score) == 0.0  # reachable near the robot, not far
    assert m.best[2, -2] == 0.0 and m.best[2, 1] == 1.0
    pts = m.points()
    assert pts.shape == (int(np.isfinite(m.best).sum()), 3)
    assert pts[:, 0].min() >= 1100.0 and pts[:, 0].max() <= 3500.0


def test_cell_placement_kept_when_complete(small_plate, cell, robot):
    from workbench.robot.placement import auto_place

    result = auto_place(small_plate, cell, robot)
    assert not result.searched and result.reach_map is None
    assert np.allclose(result.T_base_part, cell.T_base_part)
    assert result.report()["mode"] == "cell"


def test_cancel_stops_the_search(small_plate, long_table, robot):
    from workbench.robot.errors import RobotCancelled
    from workbench.robot.placement import auto_place

    with pytest.raises(RobotCancelled):
        auto_place(small_plate, long_table, robot, cancelled=lambda: True)


def test_user_placement_respected_with_advice(small_plate, long_table):
    from workbench.robot.placement import place_part

    program, record, setups = place_part(small_plate, long_table, "3300,0,600,0,0,0")
    assert len(setups) == 1 and setups[0].program is program  # a user placement is one set-up
    assert np.allclose(program.T_base_part[:3, 3], [3300.0, 0.0, 600.0])
    assert program.counts["lines_exported"] == 0
    assert record["mode"] == "user"
    assert "would export" in record["advice"] and f"of {program.counts['lines']} scan lines" in record["advice"]
    assert record["automatic"]["chosen"]["lines_exported"] == program.counts["lines"]


def test_plan_json_and_rapid_carry_the_chosen_placement(small_plate, long_table, far_result):
    from workbench.export.outputs import program_files

    result, _ = far_result
    files, _ = program_files(small_plate, result.program, placement=result.report())
    doc = json.loads(files["plan.json"])
    assert np.allclose(doc["frames"]["T_base_part"], result.T_base_part, atol=1e-6)
    assert doc["placement"]["mode"] == "auto"
    assert doc["placement"]["x_mm"] == pytest.approx(result.T_base_part[0, 3])
    from workbench.export.rapid import _pose_text

    mod = "".join(text for name, text in files.items() if name.endswith(".mod"))
    wobj = next(line for line in mod.splitlines() if "wobjdata wobjPart :=" in line)
    assert _pose_text(result.T_base_part) in wobj
    assert not np.allclose(result.T_base_part, long_table.T_base_part)


def test_benchmark_patch_keeps_its_cell_placement(tmp_path, cell):
    from workbench.cli import main

    assert main(["plan", "rotary", "--out", str(tmp_path)]) == 0
    doc = json.loads((tmp_path / "plan.json").read_text())
    assert doc["placement"]["mode"] == "cell" and not doc["placement"]["searched"]
    assert np.allclose(doc["frames"]["T_base_part"], cell.T_base_part)
    assert doc["robot"]["counts"]["lines_exported"] == doc["robot"]["counts"]["lines"]


def test_cli_places_automatically_and_simulate_recreates_at_that_placement(tmp_path, capsys):
    """`workbench plan` with a cell whose placement is out of reach places the plate automatically;
    plan.json and RAPID carry the chosen placement and `workbench simulate` re-creates the program there."""
    import trimesh
    import yaml

    from workbench.cli import main
    from workbench.robot.cell import DEFAULT_CELL_PATH

    doc = yaml.safe_load(DEFAULT_CELL_PATH.read_text())
    doc["robot"]["urdf"] = str((DEFAULT_CELL_PATH.parent / doc["robot"]["urdf"]).resolve())
    doc["table"].update(size=[2400.0, 800.0, 590.0], centre=[2300.0, 0.0, 295.0])
    doc["part"]["T_base_part"] = {"x": 3300.0, "y": 0.0, "z": 600.0}
    cell_file = tmp_path / "cell.yaml"
    cell_file.write_text(yaml.safe_dump(doc))
    v = np.array([[-200.0, -60.0, 0.0], [200.0, -60.0, 0.0], [200.0, 60.0, 0.0], [-200.0, 60.0, 0.0]])
    stl = tmp_path / "plate.stl"
    trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False).export(stl)
    out = tmp_path / "out"
    assert main(["plan", str(stl), "--step", "8", "--cell", str(cell_file), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "part placed automatically: x " in printed and "why: " in printed and "reach score: " in printed
    plan_doc = json.loads((out / "plan.json").read_text())
    T = np.array(plan_doc["frames"]["T_base_part"])
    assert plan_doc["placement"]["mode"] == "auto" and T[0, 3] < 2800.0
    assert plan_doc["robot"]["counts"]["lines_exported"] == plan_doc["robot"]["counts"]["lines"]
    import re

    from workbench.frames import quat_wxyz_from_matrix

    rapid = "".join(f.read_text() for f in out.glob("program*.mod"))  # the work object is in the data module
    uframe = re.search(r'wobjdata wobjPart := \[FALSE,TRUE,"",\[\[([^\]]*)\],\[([^\]]*)\]\]', rapid)
    assert uframe is not None
    assert np.allclose([float(v) for v in uframe.group(1).split(",")], T[:3, 3], atol=1e-3)
    q = quat_wxyz_from_matrix(T[:3, :3])
    assert np.allclose(np.abs(np.dot([float(v) for v in uframe.group(2).split(",")], q)), 1.0, atol=1e-6)
    assert main(["simulate", str(out), "--no-deviation"]) == 0
    sim = json.loads((out / "simulation.json").read_text())
    assert sim["coverage"]["overall"] > 0.95


def test_bench_rows(small_plate, long_table):
    from workbench.bench.placement import bench_placement, bench_placement_lines
    from workbench.robot.placement import PlacementSettings

    settings = PlacementSettings(grid_mm=200.0, rz_step_deg=90.0, max_full_runs=1)
    (row,) = bench_placement({"plate": small_plate.part}, cell=long_table, settings=settings)
    assert row["part"] == "plate" and row["searched"] and row["x_mm"] < 2800.0
    assert row["lines_exported"] == row["lines"] == row["lines_any_run"] > 0
    assert 0.0 <= row["added_s"] <= row["search_s"] and row["robot_runs"] == 1
    assert row["coverage_planned"] > 0.9 and abs(row["coverage_gap_points"]) <= 1.0
    lines = bench_placement_lines([row])
    assert len(lines) == 9 and lines[4].startswith("| plate | article | x ")
    assert row["lines_goal_met"] and row["coverage_goal_met"] and row["lines_no_placement"] == 0
    assert "| met | met |" in lines[4]
    assert row["riser_mm"] == 0.0 and ", on the table |" in lines[4]  # complete on the table: no riser needed
    assert "risers 0 mm" in lines[4]
    assert lines[-3:] == [
        "- Goal: every scan line some placement on the table can run is exported: on 1 of 1 part plans; met.",
        "- Goal: simulated coverage within 1 point of `--robot none`: on 1 of 1 part plans; met.",
        f"- Goal: the search within 30 s: on 1 of 1 part plans; {'met' if row['search_s'] <= 30 else 'NOT met'}.",
    ]


def test_choice_prefers_complete_then_area_then_cycle():
    from workbench.robot.placement import PlacementCandidate
    from workbench.robot.placement_rank import full_key

    def cand(lines_exported, area, cycle):
        return PlacementCandidate(0.0, 0.0, 0.0, np.eye(4), 1.0, 1.0, None, None, lines_exported, 10, area, cycle,
                                  1.0, area)

    many_short, few_long = cand(8, 0.5, 50.0), cand(5, 0.8, 60.0)
    assert min([many_short, few_long], key=full_key) is few_long  # more area beats more lines
    complete_slow, complete_fast = cand(10, 1.0, 90.0), cand(10, 1.0, 80.0)
    assert min([few_long, complete_slow, complete_fast], key=full_key) is complete_fast


def test_start_placement_run_in_the_search_is_a_candidate(small_plate, cell, robot):
    """A search from a complete start (--placement auto): the start is scored, run, and can be chosen."""
    from workbench.robot.placement import PlacementSettings, auto_place

    settings = PlacementSettings(grid_mm=300.0, rz_step_deg=180.0, max_full_runs=1, keep_complete_start=False)
    result = auto_place(small_plate, cell, robot, settings=settings)
    assert result.searched
    start = result.candidates[0]
    assert start.lines_exported == start.lines  # the start ran (its score is the best's)
    assert result.choice in result.candidates and result.choice.lines_exported == result.choice.lines
