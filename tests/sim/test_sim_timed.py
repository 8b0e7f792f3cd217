"""The time-parameterised run: speed profiles, lines with run-in, gate-mode profile stream, the 4 ms
pose log, assembly from stamps and log, and the trigger-lag calibration (small wavy patch)."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.errors import ParameterError
from workbench.sim.motion import MotionSettings, SpeedRamp, slerp_quat, time_program
from workbench.sim.timed import (
    ProfileClock,
    assemble_from_log,
    calibrate_lag,
    profile_stream,
    record_pose_log,
    simulate_timed,
    timed_report,
    true_scanner_poses,
)


def _wavy(length: float = 240.0, width: float = 150.0, amp: float = 3.0, wave: float = 80.0, n: int = 96):
    """z = amp sin(2 pi x / wave) over length x width mm (slopes up to 13 deg along x)."""
    x = np.linspace(-length / 2, length / 2, n + 1)
    y = np.linspace(-width / 2, width / 2, 7)
    xx, yy = np.meshgrid(x, y, indexing="ij")
    v = np.stack([xx, yy, amp * np.sin(2 * np.pi * xx / wave)], axis=-1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n), np.arange(6), indexing="ij")
    a = (i * 7 + j).ravel()
    f = np.concatenate([np.stack([a, a + 7, a + 8], 1), np.stack([a, a + 8, a + 1], 1)]).astype(np.int64)
    return v, f


@pytest.fixture(scope="module")
def wavy(cell, robot):
    """(plan, program) of the wavy patch, step 2 mm (scan speed 400 mm/s at 200 Hz)."""
    from sim_support import plan_of

    from workbench.robot.program import run_robot_stages

    plan = plan_of(*_wavy(), name="wavy", step_mm=2.0)
    program = run_robot_stages(plan, cell, robot)
    assert program.counts["lines_exported"] == program.counts["lines"] >= 2
    scan = np.flatnonzero(program.trigger == 1)
    step = np.abs(np.diff(program.T_part_scanner[scan[:2], :3, 3], axis=0))[0]
    assert step[0] > 1.9 and step[1] < 1e-6  # the lines run along x, across the waves
    return plan, program


def _derivative(f, t, h=1e-5):
    return (f(t + h) - f(t - h)) / (2 * h)


@pytest.mark.parametrize("jerk", [None, 20000.0, 1e9])
def test_speed_ramp_reaches_speed_within_the_limits(jerk):
    ramp = SpeedRamp(200.0, 2000.0, jerk)
    T = ramp.duration_s
    assert ramp.position(np.array([T]))[0] == pytest.approx(ramp.distance_mm, rel=1e-9)
    t = np.linspace(3e-4, T - 3e-4, 400)
    v = _derivative(ramp.position, t)
    acc = _derivative(lambda s: _derivative(ramp.position, s, 1e-4), t, 1e-4)
    assert v.min() >= -1e-6 and v.max() <= 200.0 + 1e-3 and np.all(np.diff(v) >= -1e-6)
    assert _derivative(ramp.position, np.array([T - 1e-6]), 1e-7)[0] == pytest.approx(200.0, abs=0.01)
    assert np.abs(acc).max() <= 2000.0 * 1.01
    if jerk is None:
        assert T == pytest.approx(0.1) and ramp.distance_mm == pytest.approx(10.0)
    else:  # the S curve takes longer than the trapezoid, by a / j
        assert T == pytest.approx(0.1 + 2000.0 / jerk)


def test_bad_settings_are_refused():
    with pytest.raises(ParameterError, match="speed override"):
        MotionSettings(speed_override=0.0)
    with pytest.raises(ParameterError, match="trigger lag"):
        ProfileClock(200.0, float("nan"))


def test_lines_run_at_constant_speed_over_the_part(wavy, robot):
    plan, program = wavy
    motion = time_program(program, robot, MotionSettings(speed_override=0.9))
    v = 0.9 * plan.params.scan_speed_mm_s
    assert len(motion.lines) == program.counts["lines"]
    for L in motion.lines:
        assert L.speed_mm_s == pytest.approx(v)
        assert L.run_in_mm >= L.ramp.distance_mm
        assert L.path_coordinate(np.array([L.t_on, L.t_off])) == pytest.approx([0.0, L.length_mm], abs=1e-9)
        t = np.linspace(L.t_on, L.t_off, 50)
        assert _derivative(L.path_coordinate, t) == pytest.approx(np.full(50, v), rel=1e-6)
        assert L.path_coordinate(np.array([L.t_start, L.t_end])) == pytest.approx([-L.run_in_mm, L.length_mm + L.run_out_mm])
        # the programmed poses are on the path: first and last scan pose at the trigger points
        T = L.poses_at(np.array([0.0, L.length_mm]))
        np.testing.assert_allclose(T[:, :3, 3], program.T_part_scanner[L.rows[[0, -1]], :3, 3], atol=1e-9)
    starts = [L.t_start for L in motion.lines]
    assert np.all(np.diff(starts) > 0) and motion.duration_s == pytest.approx(motion.lines[-1].t_end)
    with pytest.raises(ParameterError, match="run-in"):
        time_program(program, robot, MotionSettings(run_in_mm=1.0))


def test_gate_mode_stream_and_pose_log(wavy, robot):
    plan, program = wavy
    motion = time_program(program, robot, MotionSettings())
    clock = ProfileClock(plan.params.rate_hz, trigger_lag_ms=5.0, phase_ms=1.7)
    s = profile_stream(motion, clock)
    for L in motion.lines:
        t = s.t_exposure_s[s.line_id == L.line_id]
        assert t.min() >= L.t_on + 0.005 - 1e-12 and t.max() <= L.t_off + 0.005 + 1e-12
        assert np.diff(t) == pytest.approx(np.full(len(t) - 1, 1.0 / plan.params.rate_hz))
        assert abs(len(t) - L.length_mm / L.speed_mm_s * plan.params.rate_hz) <= 1.0
    np.testing.assert_allclose(s.t_stamp_s, s.t_exposure_s - 0.005)

    log = record_pose_log(motion, program, robot)
    assert np.diff(log.t_s) == pytest.approx(np.full(len(log) - 1, 0.004))
    assert log.t_s[-1] >= motion.duration_s - 0.004 and log.unreached == 0
    assert set(np.unique(log.line_id)) == {-1, *range(len(motion.lines))}
    # the logged flange pose is the FK of the logged joints, and on a line the true pose
    np.testing.assert_allclose(robot.fk_many(log.q[::50])[:, :3, 3], log.position_mm[::50], atol=1e-9)
    on = np.flatnonzero(log.line_id == 0)
    L = motion.lines[0]
    T_true = program.T_base_part @ L.poses_at(L.path_coordinate(log.t_s[on])) @ np.linalg.inv(program.T_flange_scanner)
    np.testing.assert_allclose(log.T_base_flange_at(log.t_s[on]), T_true, atol=1e-6)
    # between samples the interpolation is exact at constant speed along a straight piece
    mid = 0.5 * (L.t_on + L.t_off) + 0.0013
    T_mid = program.T_base_part @ L.poses_at(L.path_coordinate(np.array([mid]))) @ np.linalg.inv(program.T_flange_scanner)
    assert np.abs(log.T_base_flange_at(np.array([mid]))[0, :3, 3] - T_mid[0, :3, 3]).max() < 0.01
    q = slerp_quat(log.quat_wxyz[:1], log.quat_wxyz[:1], np.array([0.3]))
    np.testing.assert_allclose(q, log.quat_wxyz[:1])


def test_lag_calibration_puts_the_cloud_back_on_the_cad(wavy, robot):
    from workbench.sim.deviation import SurfaceIndex
    from workbench.sim.scanner import LineScanner, RayCaster

    plan, program = wavy
    scanner = LineScanner.from_params(plan.params, points=160)
    caster = RayCaster.of(plan.mesh)
    clock = ProfileClock(plan.params.rate_hz, trigger_lag_ms=5.0, phase_ms=0.9)
    report, cloud, run = timed_report(plan, program, robot, caster, scanner, clock, MotionSettings(speed_override=0.9),
                                      max_points=20_000)  # fmt: skip
    spacing = report["spacing_mm"]
    assert spacing["expected"] == pytest.approx(0.9 * plan.params.step_mm)
    assert spacing["min"] == pytest.approx(spacing["expected"], rel=1e-6)
    assert spacing["max"] == pytest.approx(spacing["expected"], rel=1e-6)
    assert report["shift_uncalibrated_mm"] == pytest.approx(0.9 * 400.0 * 0.005)
    assert abs(report["lag_calibration"]["error_ms"]) < 0.1
    assert abs(report["lag_both_ways"]["error_ms"]) < 0.1  # the same lag without the CAD
    un = report["deviation_uncalibrated"]["after_icp"]["mean_abs_mm"]
    ca = report["deviation_calibrated"]["after_icp"]["mean_abs_mm"]
    assert un > 0.1 and ca <= 0.05  # 1.8 mm along 13 deg slopes vs the lag put back
    assert len(cloud) == report["points"] == run.scan.point_count
    # the truth: profiles cast at the true poses; the assembly with the true lag reproduces them
    truth = program.T_base_part @ true_scanner_poses(run.motion, run.stream)
    exact = assemble_from_log(run.scan, run.stream.t_stamp_s, run.log, program.T_flange_scanner, 0.005)
    np.testing.assert_allclose(exact.points, run.scan.points_through(truth), atol=1e-6)
    # and without the lag at all (lag 0, a perfectly wired cell) the calibration finds 0
    run0 = simulate_timed(program, robot, caster, scanner, ProfileClock(plan.params.rate_hz))
    cal0 = calibrate_lag(run0.scan, run0.stream.t_stamp_s, run0.log, program.T_flange_scanner,
                         SurfaceIndex(plan.mesh.vertices, plan.mesh.faces), program.T_base_part, max_points=5000)  # fmt: skip
    assert abs(cal0.lag_ms) < 0.1 and cal0.mean_abs_mm < 0.01


def test_simulate_command_with_override_and_lag(tmp_path, capsys):
    import json

    from sim_support import write_stl

    from workbench.cli import main

    stl = write_stl(tmp_path / "wavy.stl", *_wavy())
    out = tmp_path / "plan"
    assert main(["plan", str(stl), "--out", str(out), "--step", "2"]) == 0
    argv = ["simulate", str(out), "--no-deviation", "--speed-override", "0.9", "--trigger-lag-ms", "5"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "spacing along the lines: mean 1.8000 mm" in text and "calibrated lag 5.0" in text
    t = json.loads((out / "simulation.json").read_text())["timed"]
    assert t["speed_override"] == 0.9 and t["trigger_lag_ms"] == 5.0
    assert t["deviation_calibrated"]["after_icp"]["mean_abs_mm"] <= 0.05
    assert t["deviation_uncalibrated"]["at_placement"]["mean_abs_mm"] > 0.1
    log = np.loadtxt(out / "pose_log.csv", delimiter=",", skiprows=1)
    assert log.shape[1] == 15 and np.allclose(np.diff(log[:, 0]), 0.004, atol=1e-4)
    assert (out / "scan_timed.ply").is_file() and (out / "profiles_timed.npz").is_file()
    before = (out / "simulation.json").stat().st_mtime_ns
    assert main(["simulate", str(out), "--speed-override", "0"]) == 2  # a clear error, not a traceback
    assert "speed override must be in (0, 2]" in capsys.readouterr().err
    assert (out / "simulation.json").stat().st_mtime_ns == before  # refused before any work
