"""Throughput of the robot stages for ``workbench bench``: IK poses and collision checks per second,
the stage end to end (:func:`bench_robot`)."""

from __future__ import annotations

import time

import numpy as np

from workbench.plan.pipeline import Plan
from workbench.robot.cell import Cell
from workbench.robot.collision import CollisionWorld
from workbench.robot.kinematics import RobotModel, flange_targets
from workbench.robot.program import run_robot_stages


def bench_robot(plan: Plan, cell: Cell, robot: RobotModel | None = None) -> dict[str, float]:
    """Throughput of the robot stage on one plan (for ``workbench bench``).

    ``ik_poses_per_s``: every reachable pose's flange target solved once more by
    :meth:`RobotModel.solve_ik` (the closed form on OPW arms, DLS otherwise), followed pose to pose
    along each layer path (approach, lines, retract, with the transits before it), the
    first pose of each from the joints the stage chose for it (as the stage seeds each layer from
    the arm configurations); ``collision_checks_per_s``: every reachable program pose checked once;
    ``robot_stage_s``: :func:`run_robot_stages` end to end (with its repairs); and the counts of
    the program.
    """
    robot = robot if robot is not None else RobotModel.from_cell(cell)
    t0 = time.perf_counter()
    program = run_robot_stages(plan, cell, robot)
    stage_s = time.perf_counter() - t0
    ok = program.reachable
    F = flange_targets(program.T_base_part, program.T_part_scanner[ok], program.T_flange_scanner)
    out = {
        "poses": float(len(program)),
        "robot_stage_s": stage_s,
        "reachable_fraction": program.reachable_fraction,
        "colliding": float(program.counts["colliding"]),
        "cycle_s": float(program.timing["cycle_s"]),
        "ik_poses_per_s": 0.0,
        "collision_checks_per_s": 0.0,
    }
    if len(F):
        layer = program.layer[ok]
        Q0 = program.q[ok]
        cuts = np.flatnonzero(np.diff(layer) != 0) + 1
        n_ok = 0
        t0 = time.perf_counter()
        for seg in np.split(np.arange(len(F)), cuts):
            n_ok += int(robot.solve_ik(F[seg], Q0[seg[0]]).success.sum())
        dt = time.perf_counter() - t0
        out["ik_poses_per_s"] = len(F) / dt
        out["ik_success_fraction"] = n_ok / len(F)
        world = CollisionWorld(
            robot, cell, part_vertices_mm=plan.mesh.vertices, part_faces=plan.mesh.faces,
            T_base_part=program.T_base_part,
        )  # fmt: skip
        Q = program.q[ok]
        t0 = time.perf_counter()
        world.check_poses(Q)
        out["collision_checks_per_s"] = len(Q) / (time.perf_counter() - t0)
    return out
