"""Which lines any placement on the table can run (workbench/robot/line_reach.py, reach.py) and how
the CLI counts the others (export/summary.py)."""

from __future__ import annotations

import numpy as np


def one_line(T_part_scanner: np.ndarray):
    """Samples of one line: the pose twice (planned, turned 180 deg)."""
    from workbench.robot.reach import Samples
    from workbench.robot.solver import RZ180

    T = np.asarray(T_part_scanner, dtype=float)[None]
    return Samples(np.concatenate([T, T @ RZ180]), np.zeros(1, dtype=int), np.zeros(1, dtype=int),
                   np.ones(1), ((0, 0),))  # fmt: skip


def test_tool_meets_the_part_in_its_own_frame(small_plate_world, cell, scanner_down):
    from workbench.robot.reach import tool_blocked_lines

    assert not tool_blocked_lines(one_line(scanner_down(0.0, 0.0, 240.0)), cell, small_plate_world)[0]
    # the housing sits 0..96 mm behind the laser exit: 40 mm above the plate it straddles nothing,
    # 10 mm above it is within the clearance, and 40 mm below the housing passes through the plate
    assert tool_blocked_lines(one_line(scanner_down(0.0, 0.0, -40.0)), cell, small_plate_world)[0]
    assert tool_blocked_lines(one_line(scanner_down(0.0, 0.0, 5.0)), cell, small_plate_world)[0]


def test_tool_inside_the_table_is_out_of_reach_there(cell, robot, scanner_down):
    from workbench.robot.reach import reach_matrices

    T = np.asarray(cell.T_base_part)[None]
    above = reach_matrices(T, one_line(scanner_down(0.0, 0.0, 240.0)), cell, robot, lambda: None)
    assert above[0][0, 0] and above[1][0, 0]
    # 100 mm below the part origin: inside the table top (10 mm below the part), the arm still reaches it
    below = reach_matrices(T, one_line(scanner_down(0.0, 0.0, -100.0)), cell, robot, lambda: None)
    assert below[0][0, 0] and not below[1][0, 0]


def test_standoff_variants_move_along_the_layer_axis(small_plate):
    from workbench.robot.line_reach import standoff_variants
    from workbench.robot.reach import line_samples

    smp = line_samples(small_plate, 2)
    variants = standoff_variants(small_plate, smp, (0.5, 1.0))
    assert len(variants) == 3 and variants[0] is smp
    lift = variants[2].T[:, 2, 3] - smp.T[:, 2, 3]  # the plate's layer axis is +Z
    assert np.all(lift > 1.0) and np.allclose(lift, lift[0])
    assert np.allclose(variants[1].T[:, 2, 3] - smp.T[:, 2, 3], np.floor(lift[0] / 2 * 10) / 10, atol=0.11)


def _verdict(plan, **lr_fields):
    from workbench.robot.line_reach import LineReach, line_verdicts
    from workbench.robot.reach import line_samples

    smp = line_samples(plan, 2)
    L = smp.n_lines
    keys = [(1000.0, 0.0, 0.0, 0.0), (2000.0, 0.0, 90.0, 150.0)]
    base = dict(reach=np.ones((2, L), dtype=bool), reach_any=np.ones(L, dtype=bool),
                tool_blocked=np.zeros(L, dtype=bool), free_at=[None] * L, tried=np.zeros(L, dtype=int),
                keys=keys, arm_any=np.ones(L, dtype=bool))  # fmt: skip
    lr = LineReach(**{**base, **lr_fields})
    return line_verdicts(plan, smp, lr, set(), keys[0], {keys[0]: set()}, np.eye(4), -10.0)


def test_every_line_left_out_gets_its_verdict(small_plate):
    L = len(_verdict(small_plate)["not_settled"])
    assert L >= 1
    out = _verdict(small_plate, arm_any=np.zeros(L, dtype=bool), reach_any=np.zeros(L, dtype=bool))
    assert len(out["no_placement"]) == L and "out of the arm's reach" in out["no_placement"][0]["reason"]
    out = _verdict(small_plate, reach_any=np.zeros(L, dtype=bool))
    assert "inside the table" in out["no_placement"][0]["reason"]
    out = _verdict(small_plate, tool_blocked=np.ones(L, dtype=bool))
    assert "meets the part" in out["no_placement"][0]["reason"]
    out = _verdict(small_plate, free_at=[(2000.0, 0.0, 90.0, 150.0)] * L)
    assert len(out["other_placement"]) == L and out["other_placement"][0]["placement"]["rz_deg"] == 90.0
    assert out["other_placement"][0]["placement"]["riser_mm"] == 150.0
    assert "on the 150 mm riser" in out["other_placement"][0]["reason"]
    assert out["set_ups"] == []  # no placement's free lines recorded (free_sets)
    out = _verdict(small_plate, tried=np.full(L, 2))  # tested at both placements that reach it
    assert len(out["no_placement"]) == L and "collides at all 2" in out["no_placement"][0]["reason"]
    assert out["reachable_somewhere"] == out["lines"] - L


def test_set_ups_cover_the_lines_left_out_greedily():
    from workbench.robot.line_reach import LineReach, set_ups
    from workbench.robot.reach import Samples

    keys = [(0.0, 0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (2.0, 0.0, 0.0, 0.0)]
    lr = LineReach(np.ones((3, 4), dtype=bool), np.ones(4, dtype=bool), np.zeros(4, dtype=bool), [None] * 4,
                   np.zeros(4, dtype=int), keys, np.ones(4, dtype=bool))  # fmt: skip
    lr.free_sets = {keys[0]: np.array([1, 1, 0, 0], bool), keys[1]: np.array([0, 1, 1, 0], bool),
                    keys[2]: np.array([0, 0, 1, 1], bool)}  # fmt: skip
    smp = Samples(np.zeros((8, 4, 4)), np.repeat(np.arange(4), 1), np.arange(4), np.ones(4),
                  ((0, 0), (0, 1), (0, 2), (0, 3)))  # fmt: skip
    ups = set_ups(lr, smp, {(0, 0), (0, 1)}, keys[0])  # the chosen (keys[0]) exports lines 0 and 1
    assert ups == [{"x_mm": 2.0, "y_mm": 0.0, "rz_deg": 0.0, "riser_mm": 0.0, "more_lines": 2}]


def test_lines_no_placement_runs_are_reported_and_still_left_out():
    """They do not count against the placement search, but the program is still incomplete (exit 3)."""
    from workbench.export.summary import left_out_lines, placement_lines

    gone = [{"layer": 0, "line": 3, "where": "region 0 layer 0 line 3", "reason": "out of the arm's reach ..."}]
    placement = {"mode": "auto", "x_mm": 1600.0, "y_mm": 0.0, "z_mm": 600.0, "rz_deg": 0.0, "reason": "r",
                 "search_s": 1.0, "chosen": {"lines_exported": 9, "lines": 10, "area_exported_fraction": 0.9,
                                             "cycle_s": 5.0},
                 "lines": {"no_placement": gone, "other_placement": []}}  # fmt: skip
    counts = {"lines": 10, "lines_exported": 9, "poses": 100, "exported": 90}
    report = {"robot": {"counts": counts}, "placement": placement}
    left = left_out_lines(report)
    assert left and "left out: 1 of 10 scan lines" in left[0] and "1 of them no placement" in left[0]
    assert any("region 0 layer 0 line 3: out of the arm's reach" in s for s in placement_lines(placement))
    other = {**placement, "lines": {"no_placement": [], "other_placement": [{"placement": {}}] * 2,
                                    "set_ups": [{"x_mm": 2000.0, "y_mm": 300.0, "rz_deg": 90.0, "more_lines": 2}]}}
    assert placement_lines(other)[-1] == ("2 scan line(s) run only at another placement; further set-ups (the part "
                                          "moved, another program each): x 2000, y 300 mm, rotated 90 deg: +2")
    report["robot"]["counts"] = {**counts, "lines_exported": 8}
    left = left_out_lines(report)
    assert left and "left out: 2 of 10 scan lines" in left[0] and "1 of them no placement" in left[0]
    report["placement"] = {**placement, "lines": {"no_placement": []}}
    assert "no placement" not in left_out_lines(report)[0]


def test_views_plan_is_not_told_to_try_views():
    from workbench.export.summary import incomplete_summary

    report = {"robot": {"counts": {"lines": 2, "lines_exported": 1, "poses": 10, "exported": 5}},
              "method": {"planner": "views"}}  # fmt: skip
    assert not any("--method views" in t for t in incomplete_summary(report))
    report["method"] = {"planner": "article"}
    assert any("--method views" in t for t in incomplete_summary(report))
