"""Scanning as a real cell does it, in the program and its RAPID: run-ins and run-outs (the
simulator's numbers), shortened ones, trigger gating over gaps, the trigger lag, zones, the log."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from workbench.bench.robot import rapidchecker_errors
from workbench.export.rapid import rapid_modules
from workbench.export.rapid_check import check_rapid
from workbench.export.rapid_rules import program_line_counts
from workbench.plan.path import KINDS
from workbench.robot.program import run_robot_stages
from workbench.robot.runin import (
    PATH_ACCEL_MM_S2,
    PATH_JERK_MM_S3,
    RUN_MARGIN_MM,
    run_in_length_mm,
    with_run_ins,
)

SCAN = KINDS.index("scan")


def _rapidchecker_errors(text: str) -> list[str]:
    pytest.importorskip("rapidchecker.cli", reason="rapidchecker (PyPI) is not installed")
    return rapidchecker_errors(text)


def _both_checkers(mods: dict[str, str], prog, **kw) -> None:
    assert check_rapid(mods, prog, **kw) == []
    for name, text in mods.items():
        assert _rapidchecker_errors(text) == [], name


def test_run_in_length_is_the_simulators():
    """One source of truth: the robot stages' run-in is the simulated controller's speed ramp + margin."""
    from workbench.sim.motion import MotionSettings, SpeedRamp

    m = MotionSettings()
    assert (m.accel_mm_s2, m.jerk_mm_s3, m.run_margin_mm) == (PATH_ACCEL_MM_S2, PATH_JERK_MM_S3, RUN_MARGIN_MM)
    # 200 mm/s at 2 m/s^2 with jerk 20 m/s^3: 0.1 s jerk up, 0.1 s jerk down: 20 mm, + 5 mm margin
    assert run_in_length_mm(200.0) == pytest.approx(25.0)
    assert run_in_length_mm(400.0) == pytest.approx(SpeedRamp(400.0, 2000.0, 20000.0).distance_mm + 5.0)
    assert run_in_length_mm(200.0, jerk_mm_s3=None, margin_mm=0.0) == pytest.approx(200.0**2 / (2 * 2000.0))


def test_with_run_ins_extends_each_line_along_its_ends(plate):
    plan = plate(60.0)
    runs = with_run_ins(plan.path, 25.0)
    p = runs.path
    assert len(p.kind) == len(plan.path.kind) + 2 * plan.lines[0].count
    assert np.array_equal(p.positions[runs.origin >= 0], plan.path.positions)
    assert not p.trigger[runs.run != 0].any() and (p.kind[runs.run != 0] == SCAN).all()
    for r in np.flatnonzero(runs.run):
        s = runs.scan_of[r]
        assert abs(s - r) == 1 and p.line[s] == p.line[r] and np.allclose(p.quat_wxyz[s], p.quat_wxyz[r])
        nxt = s + (1 if runs.run[r] < 0 else -1)  # the next pose into the line
        out = (p.positions[r] - p.positions[s]) / 25.0
        into = (p.positions[nxt] - p.positions[s]) / np.linalg.norm(p.positions[nxt] - p.positions[s])
        assert np.isclose(np.linalg.norm(out), 1.0) and np.isclose(out @ into, -1.0)
    assert len(with_run_ins(plan.path, 0.0).path.kind) == len(plan.path.kind)


def _gated(plan, off_x: tuple[float, float], single_x: float):
    """The plan with the trigger off on line 0 where off_x[0] < x < off_x[1], and line 1 on at
    only the viewpoint nearest single_x (a one-pose stretch)."""
    p = plan.path
    trig = np.asarray(p.trigger).copy()
    scan = p.kind == SCAN
    x = p.positions[:, 0]
    trig[scan & (p.line == 0) & (x > off_x[0]) & (x < off_x[1])] = False
    l1 = np.flatnonzero(scan & (p.line == 1))
    trig[l1] = False
    trig[l1[np.argmin(np.abs(x[l1] - single_x))]] = True
    return dataclasses.replace(plan, path=dataclasses.replace(p, trigger=trig))


def test_gated_lines_switch_the_trigger_per_stretch(plate, cell, robot):
    plan = _gated(plate(200.0), (-50.0, 10.0), 100.0)
    prog = run_robot_stages(plan, cell, robot)
    assert prog.exported.all()
    own = prog.path_index >= 0
    # issue 9's gating in the program: the trigger is the plan's, never on a run pose or off the lines
    assert np.array_equal(prog.trigger[own] == 1, plan.path.trigger[prog.path_index[own]])
    assert not prog.trigger[prog.run != 0].any()
    assert program_line_counts(prog) == (3, 2)  # line 0: two stretches around the gap; line 1: one pose
    mods = rapid_modules(plan, prog, trigger_lag_ms=5.0)
    _both_checkers(mods, prog, trigger_lag_ms=5.0)
    text = mods["program.mod"]
    ons = re.findall(r"TriggL (p\w+), vScan, trOn[ ,]", text)
    offs = re.findall(r"TriggL (p\w+), vScan, (?:trOff|trOn \\T2:=trOff)[ ,]", text)
    assert len(ons) == len(offs) == 3
    # the switch targets are the first and last trigger-on pose of each stretch (one pose: to the next)
    rows_on = [int(t[2:]) for t in ons]
    assert all(prog.trigger[i] == 1 and prog.trigger[i - 1] == 0 for i in rows_on)
    assert all(prog.run[int(t[2:]) + 1] != 0 or prog.trigger[int(t[2:]) + 1] == 0 for t in offs)
    # 5 ms at 400 mm/s (step 2 mm x 200 Hz): the DO changes 2 mm before each switch pose
    d = f"{plan.params.scan_speed_mm_s * 0.005:g}"
    assert d == "2" and set(re.findall(r"TriggIO tr(?:On|Off), ([\d.]+) \\DOp", text)) == {d}
    # the checker counts the stretches: one missing pair is found
    first_off = re.search(r"TriggIO trOff, 2 \\DOp:=doScanTrigger, 0;\n\s+TriggL (pS\d+), vScan, trOff, z0,", text)
    broken = text.replace(first_off.group(0), f"MoveL {first_off.group(1)}, vScan, z0,")
    found = " | ".join(check_rapid({**mods, "program.mod": broken}, prog, trigger_lag_ms=5.0))
    assert "trigger switched on while already on" in found and "trigger on/off pairs" in found


def test_zones_fly_except_at_line_starts_and_home(plate, cell, robot):
    plan = plate(200.0)
    prog = run_robot_stages(plan, cell, robot)
    text = rapid_modules(plan, prog)["program.mod"]
    body = [s.strip() for s in text.splitlines() if re.match(r"^\s+(MoveL|MoveJ|TriggL|MoveAbsJ) ", s)]
    fine = [s for s in body if ", fine," in s]
    starts = [s for s in body if re.match(r"MoveL pI\d+, vApproach, fine,", s)]
    homes = [s for s in body if s.startswith("MoveAbsJ jHome")]
    assert len(starts) == plan.lines[0].count and len(fine) == len(starts) + len(homes) == len(starts) + 2
    assert all(", z0," in s for s in body if s.startswith("TriggL"))
    assert all(", z1," in s for s in body if s.startswith("MoveL pO"))
    v = float(re.search(r"speeddata vScan := \[([\d.]+),", text).group(1))
    assert v == pytest.approx(plan.params.step_mm * plan.params.rate_hz)  # step x rate, the override scales it


def test_blocked_run_in_is_shortened_and_reported(plate, box_cell, robot):
    """A post just before the first line's start, where the run-in would take the scanner housing:
    the run-in is cut back to the last clear sample, the line stays, and the RAPID says how long."""
    plan = plate(60.0)
    scan = plan.path.kind == SCAN
    line0 = plan.path.positions[scan & (plan.path.line == 0)]
    u = (line0[0] - line0[1]) / np.linalg.norm(line0[0] - line0[1])  # out of the line at its start
    run = run_in_length_mm(plan.params.scan_speed_mm_s)
    post = line0[0] + (run - 8.0) * u
    # a post at housing height, clear of the line's own poses
    cell = box_cell([post[0], post[1], post[2] + 5.0], [6.0, 6.0, 30.0]).replace(clearance_mm=0.0)
    prog = run_robot_stages(plan, cell, robot)
    assert prog.counts["run_ins_shortened"] >= 1
    text = next(t for t in prog.updates if "run-in shortened" in t)
    kept = float(re.search(r"shortened from [\d.]+ to ([\d.]+) mm", text).group(1))
    assert 0.0 <= kept < run - 2.0
    first = int(np.flatnonzero(prog.run < 0)[0])
    length = float(np.linalg.norm(prog.T_part_scanner[first, :3, 3] - prog.T_part_scanner[first + 1, :3, 3]))
    assert (length == pytest.approx(kept, abs=1e-6)) or (kept == 0.0 and not prog.exported[first])
    assert prog.exported[prog.run == 0].all() and not (prog.exported & prog.in_collision).any()
    mods = rapid_modules(plan, prog)
    _both_checkers(mods, prog)


def test_cell_trigger_lag_reaches_the_rapid(plate, cell, robot):
    plan = plate(60.0, step=4.0)
    prog = run_robot_stages(plan, cell.replace(trigger_lag_ms=2.5), robot)
    assert prog.trigger_lag_ms == 2.5
    mods = rapid_modules(plan, prog)
    _both_checkers(mods, prog)
    # 2.5 ms x 800 mm/s = 2 mm before each switch pose; the run-in is sized for 800 mm/s
    assert set(re.findall(r"TriggIO tr(?:On|Off), ([\d.]+) \\DOp", mods["program.mod"])) == {"2"}
    assert prog.run_in_mm == pytest.approx(run_in_length_mm(800.0))
    assert "does not match" not in " ".join(check_rapid(mods, prog))
    assert any("is not the trigger lag" in p for p in check_rapid(mods, prog, trigger_lag_ms=0.0))


def test_log_module_shares_the_line_id(plate, cell, robot):
    plan = plate(200.0)
    prog = run_robot_stages(plan, cell, robot)
    mods = rapid_modules(plan, prog, motion_task="T_ROB1")
    log, data, main = mods["program_log.mod"], mods["program_data.mod"], mods["program.mod"]
    for name, kind in (("WbScanProgram_LineId", "num"), ("WbScanProgram_LogOn", "bool")):
        assert f"PERS {kind} {name} :=" in log and f"PERS {kind} {name} :=" in data
    assert 'CRobT(\\TaskName:="T_ROB1" \\Tool:=tool0 \\WObj:=wobj0)' in log and "ClkRead(cLog \\HighRes)" in log
    assert "WaitTime 0.004;" in log and "ISignalDO doScanTrigger, 2, iEdge;" in log
    ids = [int(v) for v in re.findall(r"WbScanProgram_LineId := (\d+);", main)]
    assert ids == list(range(plan.lines[0].count))
    with pytest.raises(Exception, match="motion task name"):
        rapid_modules(plan, prog, motion_task="T ROB1")


def test_fast_scan_run_in_is_capped_and_said(plate, cell, robot):
    plan = plate(60.0, step=10.0)  # 2000 mm/s: 1105 mm to reach from rest
    prog = run_robot_stages(plan, cell, robot)
    assert prog.run_in_mm == 300.0
    assert any("needs 1105 mm" in w and "cut to 300 mm" in w for w in prog.warnings)
    assert check_rapid(rapid_modules(plan, prog), prog) == []
