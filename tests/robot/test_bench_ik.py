"""The IK / collision / robot-stage figures of workbench.bench.ik on small inputs."""

from __future__ import annotations

import pytest


def test_bench_ik_figures(cell):
    from workbench.bench.ik import bench_ik

    out = bench_ik(cell, poses=3000, dls_poses=300, per_line=300)
    assert out["poses"] == 3000 and out["dls_poses"] == 300
    assert out["closed_success_fraction"] == 1.0 and out["closed_max_pos_err_mm"] < 1e-6
    assert out["closed_vs_dls_max_rad"] < 1e-6  # the two solvers agree along the lines
    assert 4.0 <= out["configurations_per_pose"] <= 8.0
    for key in ("solve_all_poses_per_s", "closed_poses_per_s", "dls_poses_per_s"):
        assert out[key] > 0


def test_bench_collisions_and_stages(plate, cell):
    from workbench.bench.ik import bench_collisions, bench_robot_stages
    from workbench.robot.program import run_robot_stages

    plan = plate(60.0, 4.0)
    program = run_robot_stages(plan, cell)
    out = bench_collisions(plan, cell, program)
    assert out["checks"] == int(program.reachable.sum()) > 0 and out["collision_checks_per_s"] > 0
    stages = bench_robot_stages({"plate": plan}, cell, {"default": None, "far": "2900,0,600,0,0,0"})
    assert set(stages) == {"plate / default", "plate / far"}
    assert stages["plate / default"]["reachable_fraction"] == pytest.approx(1.0)
    assert stages["plate / far"]["reachable_fraction"] < 1.0  # 2.9 m out: beyond the 2.55 m reach
    assert all(v["robot_stage_s"] > 0 for v in stages.values())
