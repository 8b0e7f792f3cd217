"""Programs in several set-ups (workbench/robot/setups.py): the greedy choice, disjoint lines, the
records, the summary and the coverage of the set-ups together."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from workbench.frames import make_pose


def _program(T, keys, exported):
    """A stand-in RobotProgram: one scan pose per line of ``keys``, exported where in ``exported``."""
    n = len(keys)
    return SimpleNamespace(
        T_base_part=np.asarray(T, dtype=float), trigger=np.ones(n, dtype=int), path_index=np.arange(n),
        layer=np.array([k[0] for k in keys]), line=np.array([k[1] for k in keys]),
        exported=np.array([k in exported for k in keys]), stats={"total_s": 0.01 * n},
        counts={"lines": n}, timing={"cycle_s": 1.0},
    )  # fmt: skip


def test_more_setups_greedy_disjoint_each_line_once():
    from workbench.robot.setups import SetUp, more_setups

    keys = [(k, 0) for k in range(6)]
    TA, TB, TC = (make_pose(np.eye(3), [x, 0.0, 600.0]) for x in (1400.0, 1800.0, 2000.0))
    first = SetUp(1, _program(np.eye(4), keys, {(0, 0), (1, 0)}), "start", "the chosen placement")
    mask = {"A": [2, 3, 4], "B": [4, 5], "C": [5]}
    known = {(1400.0, 0.0, 0.0): (TA, "A"), (1800.0, 0.0, 0.0): (TB, "B"), (2000.0, 0.0, 0.0): (TC, "C")}
    asked = []

    def propose(left):
        return {k: (T, np.isin(np.arange(6), mask[m])) for k, (T, m) in known.items()}

    def run_at(T, lines, riser_mm=0.0):
        asked.append(set(lines))
        drop = {(4, 0)} if T is TA else set()  # the robot stages at A leave line 4 out
        return _program(T, keys, set(lines) - drop)

    setups, stats = more_setups(first, keys, propose, run_at, limit=4, time_left=lambda: 100.0)
    assert [u.number for u in setups] == [1, 2, 3]
    assert asked == [{(2, 0), (3, 0), (4, 0)}, {(4, 0), (5, 0)}]  # only the lines still left, most first
    assert setups[1].lines == {(2, 0), (3, 0)} and setups[2].lines == {(4, 0), (5, 0)}
    every = [k for u in setups for k in u.lines]
    assert sorted(every) == keys and len(every) == len(set(every))  # each line exported once
    assert setups[2].label == "x 1800, y 0 mm, rotated 0 deg" and "runs 2 scan lines" in setups[2].reason
    assert stats["setup_runs"] == 2 and "no line left" in stats["stopped"]
    short, s2 = more_setups(first, keys, propose, run_at, limit=2, time_left=lambda: 100.0)
    assert len(short) == 2 and s2["stopped"] == "the limit of 2 set-ups"
    none, s3 = more_setups(first, keys, propose, run_at, limit=4, time_left=lambda: 0.0)
    assert len(none) == 1 and "time budget" in s3["stopped"]


def test_more_setups_probes_further_when_a_round_offers_nothing_new():
    from workbench.robot.setups import SetUp, more_setups

    keys = [(k, 0) for k in range(3)]
    TA, TB = (make_pose(np.eye(3), [x, 0.0, 600.0]) for x in (1400.0, 1800.0))
    first = SetUp(1, _program(np.eye(4), keys, {(0, 0)}), "start", "the chosen placement")
    calls = []

    def propose(left):  # A (lines 1, 2) is known at once; B (line 2) only on the third call (a later probe)
        calls.append(left.copy())
        offers = {(1400.0, 0.0, 0.0): (TA, np.array([False, True, True]))}
        if len(calls) >= 3:
            offers[(1800.0, 0.0, 0.0)] = (TB, np.array([False, False, True]))
        return offers

    def run_at(T, lines, riser_mm=0.0):  # the robot stages at A leave line 2 out
        return _program(T, keys, set(lines) - ({(2, 0)} if T is TA else set()))

    setups, stats = more_setups(first, keys, propose, run_at, limit=4, time_left=lambda: 100.0)
    assert [sorted(u.lines) for u in setups[1:]] == [[(1, 0)], [(2, 0)]] and stats["probe_rounds"] == 1
    calls.clear()
    none, s2 = more_setups(first, keys, propose, run_at, limit=4, time_left=lambda: 100.0, probe_rounds=0)
    assert len(none) == 2 and "probe_rounds" not in s2  # without further probes line 2 stays left


def test_more_setups_refuses_a_run_that_exports_other_lines():
    from workbench.robot.errors import RobotError
    from workbench.robot.setups import SetUp, more_setups

    keys = [(0, 0), (0, 1)]
    first = SetUp(1, _program(np.eye(4), keys, {(0, 0)}), "start", "")
    T = make_pose(np.eye(3), [1500.0, 0.0, 600.0])
    with pytest.raises(RobotError, match="not asked to run"):
        more_setups(first, keys, lambda left: {(1500.0, 0.0, 0.0): (T, np.ones(2, dtype=bool))},
                    lambda T, lines, riser: _program(T, keys, set(keys)), 4, lambda: 100.0)  # fmt: skip


@pytest.fixture(scope="module")
def wide_plate(plate):
    return plate(width=300.0, step=8.0)  # one layer, three lines


@pytest.fixture(scope="module")
def two_setups(wide_plate, cell, robot):
    """Set-up 1 runs line 0 only (as if the rest were out of reach there); set-up 2, the part moved
    and turned, gets the robot stages on the lines still left."""
    from workbench.robot.program import run_robot_stages
    from workbench.robot.setups import SetUp, more_setups

    keys = sorted({(int(a), int(b)) for a, b in zip(wide_plate.path.layer, wide_plate.path.line, strict=True) if b >= 0})
    first = SetUp(1, run_robot_stages(wide_plate, cell, robot, only_lines={keys[0]}), "cell", "the chosen placement")
    rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    T2 = make_pose(rz, [1700.0, 100.0, 600.0])
    setups, _ = more_setups(first, keys, lambda left: {(1700.0, 100.0, 90.0): (T2, np.ones(len(keys), bool))},
                            lambda T, lines, riser: run_robot_stages(wide_plate, cell, robot, T_base_part=T, only_lines=lines),
                            4, lambda: 100.0)  # fmt: skip
    return keys, setups


def test_real_setups_run_disjoint_lines_and_record(two_setups, wide_plate):
    from workbench.robot.setups import setups_record, union_counts

    keys, setups = two_setups
    assert len(setups) == 2
    assert setups[0].lines == {keys[0]} and setups[1].lines == set(keys[1:])
    assert not (setups[0].lines & setups[1].lines)
    assert np.allclose(setups[1].T_base_part[:3, 3], [1700.0, 100.0, 600.0])
    u = union_counts(setups)
    assert u == {"setups": 2, "lines": len(keys), "lines_exported": len(keys),
                 "scan_poses": u["scan_poses"], "scan_poses_exported": u["scan_poses"]}  # fmt: skip
    rec = setups_record(setups)
    assert [r["number"] for r in rec] == [1, 2] and rec[1]["rz_deg"] == pytest.approx(90.0)
    assert rec[1]["lines"] == [list(k) for k in keys[1:]] and rec[1]["lines_count"] == len(keys) - 1
    assert rec[1]["x_mm"] == 1700.0 and rec[1]["cycle_s"] > 0 and "runs 2 scan lines" in rec[1]["reason"]
    assert np.allclose(rec[1]["T_base_part"], setups[1].T_base_part)


def test_summary_and_exit_count_lines_of_every_setup(two_setups):
    from workbench.export.summary import left_out_lines, placement_lines
    from workbench.robot.setups import setups_record, union_counts

    _, setups = two_setups
    c = setups[0].program.counts
    record = {"mode": "auto", "x_mm": 1600.0, "y_mm": 0.0, "z_mm": 600.0, "rz_deg": 0.0, "reason": "test",
              "search_s": 1.0, "chosen": {"lines_exported": 1, "lines": 3, "area_exported_fraction": 0.3, "cycle_s": 5.0},
              "lines": {"no_placement": [], "other_placement": []},
              "setups": setups_record(setups), "setups_exported": union_counts(setups)}  # fmt: skip
    printed = placement_lines(record)
    assert ("all 3 runnable scan lines exported in 2 set-ups (the operator moves the part between them: see "
            "plan.json placement.setups)") in printed  # fmt: skip
    assert any(p.startswith("  set-up 2: x 1700, y 100 mm, rotated 90 deg, 2 scan lines") for p in printed)
    report = {"robot": {"counts": c}, "placement": record}
    assert c["lines_exported"] < 3 and left_out_lines(report) == []  # set-up 2 runs the rest: nothing left out
    partial = {**record, "setups": record["setups"][:1] * 2,
               "setups_exported": {**record["setups_exported"], "lines_exported": 2}}
    assert left_out_lines({"robot": {"counts": c}, "placement": partial})[0].startswith(
        "left out: 1 of 3 scan lines in all 2 set-ups")
    assert any(p.startswith("2 of 3 runnable scan lines exported in 2 set-ups") for p in placement_lines(partial))


def test_union_coverage_of_the_setups(two_setups, wide_plate, cell, robot):
    """The set-ups together cover the plate as one complete program does; each alone less."""
    from workbench.robot.program import run_robot_stages
    from workbench.sim.coverage import measure_coverage
    from workbench.sim.scanner import LineScanner, RayCaster, simulate_program
    from workbench.sim.setups import simulate_setups

    _, setups = two_setups
    caster, scanner = RayCaster.of(wide_plate.mesh), LineScanner.from_params(wide_plate.params)
    first_scan = simulate_program(setups[0].program, caster, scanner)
    first_cov = measure_coverage(wide_plate, first_scan, setups[0].program, caster=caster)
    union, rows = simulate_setups(wide_plate, setups, first_scan, first_cov, caster, scanner)
    whole = run_robot_stages(wide_plate, cell, robot)
    alone = measure_coverage(wide_plate, simulate_program(whole, caster, scanner), whole, caster=caster).overall
    assert [r["number"] for r in rows] == [1, 2]
    assert max(r["coverage"] for r in rows) < union.overall - 0.1
    assert union.overall == pytest.approx(alone, abs=0.01)


def test_placement_result_reports_its_setups(two_setups):
    from workbench.robot.placement import PlacementCandidate, PlacementResult

    keys, setups = two_setups
    T = setups[0].T_base_part
    cand = PlacementCandidate(T[0, 3], T[1, 3], 0.0, T, 1.0, 1.0, lines_exported=1, lines=len(keys), cycle_s=1.0)
    result = PlacementResult(T, setups[0].program, (cand,), 0, "test", None, True, {"setup_runs": 1}, setups)
    rec = result.report()
    assert [s["number"] for s in rec["setups"]] == [1, 2]
    assert rec["setups"][1]["lines"] == [list(k) for k in keys[1:]]
    assert rec["setups_exported"]["lines_exported"] == len(keys) and rec["setups_search"] == {"setup_runs": 1}
    single = PlacementResult(T, setups[0].program, (cand,), 0, "test", None, True, {})
    assert len(single.setups) == 1 and single.setups[0].program is setups[0].program


def test_plan_folder_recreates_the_further_setups(two_setups, wide_plate, cell, tmp_path):
    from workbench.export.plan_folder import PlanFolderError, _setups
    from workbench.robot.setups import setups_record

    keys, setups = two_setups
    doc = {"placement": {"setups": setups_record(setups)}}
    again = _setups(doc, wide_plate, cell, setups[0].program, tmp_path / "plan.json")
    assert [u.number for u in again] == [1, 2] and again[0].program is setups[0].program
    assert again[1].lines == setups[1].lines and np.allclose(again[1].T_base_part, setups[1].T_base_part)
    assert len(_setups({}, wide_plate, cell, setups[0].program, tmp_path / "plan.json")) == 1
    bad = {"placement": {"setups": [doc["placement"]["setups"][0], {"number": 2, "lines": [[0, 1]]}]}}
    with pytest.raises(PlanFolderError, match="T_base_part"):
        _setups(bad, wide_plate, cell, setups[0].program, tmp_path / "plan.json")


def test_with_first_program_reruns_the_further_setups(two_setups, wide_plate, cell):
    """What `workbench plan --fill-gaps` does with set-ups: set-up 1 takes the new program, the
    others run their own lines again on the (grown) plan."""
    from workbench.robot.setups import with_first_program

    _, setups = two_setups
    again = with_first_program(wide_plate, cell, setups, setups[0].program)
    assert again[0].program is setups[0].program and again[1].program is not setups[1].program
    assert [u.lines for u in again] == [u.lines for u in setups]


def test_a_failed_setup_run_no_longer_counts_its_lines_free_there():
    from workbench.robot.placement import refute_failed

    keys = [(0, 0), (1, 0), (2, 0)]
    A, B = (1400.0, 0.0, 0.0, 0.0), (1800.0, 0.0, 90.0, 300.0)
    lr = SimpleNamespace(free_sets={A: np.array([True, True, False]), B: np.array([False, True, True])},
                         free_at=[A, A, B])  # fmt: skip
    # The run at A left lines 0 and 1 out; a full run at A had exported line 0 (it stays free there).
    refute_failed(lr, keys, [(A, [(0, 0), (1, 0)])], {A: {(0, 0)}})
    assert lr.free_sets[A].tolist() == [True, False, False] and lr.free_at == [A, B, B]
    refute_failed(lr, keys, [(B, [(1, 0)])], {})
    assert lr.free_at[1] is None  # free nowhere the search knows: its verdict no longer names a placement
