"""Robot-stage throughput: IK poses/s (closed form against pinocchio's damped least squares),
collision checks/s (python-fcl) and the robot stages' time per part at two placements.

Figures only; nothing here is written to disk. Each function returns a dict of numbers.
"""

from __future__ import annotations

import time

import numpy as np

#: A placement of the part 1,000 mm further from the robot than the default cell's: with the
#: IRB 6640-185/2.80 the benchmark parts are then partly out of reach (about 66 % airfoil, 77 %
#: rotary, 63 % freeform of the poses reachable), where the repair search works hardest.
PARTLY_REACHABLE_PLACEMENT = "2600,0,600,0,0,0"


def _sequences(robot, n: int, per_line: int, rng: np.random.Generator) -> np.ndarray:
    """n joint vectors (n, 6) in lines of ``per_line`` small steps (about 0.05 deg a step), inside
    the limits: the joint paths of scan lines at 1 mm steps."""
    lines = -(-n // per_line)
    start = rng.uniform(robot.lower * 0.8, robot.upper * 0.8, (lines, 1, 6))
    step = rng.normal(0.0, np.radians(0.05), (lines, 1, 6))
    Q = start + step * np.arange(per_line)[None, :, None]
    return np.clip(Q.reshape(-1, 6)[:n], robot.lower, robot.upper)


def bench_ik(cell=None, poses: int = 100_000, dls_poses: int = 2_000, per_line: int = 500, seed: int = 0) -> dict:
    """IK throughput on reachable poses (FK of joints inside the limits), one core.

    - ``solve_all_poses_per_s``: every arm configuration (8) of every pose at once, joint limits and
      validity masks included (:meth:`RobotModel.solve_all`).
    - ``closed_poses_per_s``: :meth:`RobotModel.solve_ik` by the closed form, followed along lines
      of ``per_line`` poses from the first pose's joints, each solution checked by the URDF's
      forward kinematics, with the Jacobian's smallest singular value.
    - ``dls_poses_per_s``: the same lines by damped least squares (pinocchio), ``dls_poses`` of them.
    - errors: the largest position error (mm) of the closed form, its success fraction, the
      largest joint difference (rad) between closed form and DLS on the common poses.
    - ``*_cpu``: the same rates per CPU second of this process (on a shared machine the wall-clock
      rates fall with the load; the CPU-time rates much less).
    """
    from workbench.robot.cell import load_cell
    from workbench.robot.kinematics import RobotModel

    cell = cell if cell is not None else load_cell()
    robot = RobotModel.from_cell(cell)
    if robot.closed_form is None:
        raise ValueError(f"{cell.name}: no closed-form IK for this arm")
    rng = np.random.default_rng(seed)
    Q = _sequences(robot, poses, per_line, rng)
    T = robot.fk_many(Q)
    t0, c0 = time.perf_counter(), time.process_time()
    _, valid = robot.solve_all(T)
    all_s, all_c = time.perf_counter() - t0, time.process_time() - c0
    cuts = np.arange(0, poses, per_line)
    t0, c0 = time.perf_counter(), time.process_time()
    closed = [robot.solve_ik(T[c : c + per_line], Q[c], method="closed") for c in cuts]
    closed_s, closed_c = time.perf_counter() - t0, time.process_time() - c0
    nd = min(dls_poses, poses)
    t0, c0 = time.perf_counter(), time.process_time()
    dls = [robot.solve_ik(T[c : min(c + per_line, nd)], Q[c], method="dls") for c in cuts[cuts < nd]]
    dls_s, dls_c = time.perf_counter() - t0, time.process_time() - c0
    q_closed = np.concatenate([r.q for r in closed])
    q_dls = np.concatenate([r.q for r in dls])
    return {
        "poses": poses,
        "solve_all_poses_per_s": poses / all_s,
        "configurations_per_pose": float(valid.sum(axis=1).mean()),
        "closed_poses_per_s": poses / closed_s,
        "closed_success_fraction": float(np.mean(np.concatenate([r.success for r in closed]))),
        "closed_max_pos_err_mm": float(np.concatenate([r.pos_err_mm for r in closed]).max()),
        "dls_poses": nd,
        "dls_poses_per_s": nd / dls_s,
        "closed_vs_dls_max_rad": float(np.abs(q_closed[:nd] - q_dls).max()),
        "speedup": (poses / closed_s) / (nd / dls_s),
        "solve_all_poses_per_s_cpu": poses / max(all_c, 1e-9),
        "closed_poses_per_s_cpu": poses / max(closed_c, 1e-9),
        "dls_poses_per_s_cpu": nd / max(dls_c, 1e-9),
    }


def bench_collisions(plan, cell, program, robot=None) -> dict:
    """Collision checks per second: every reachable program pose checked once (python-fcl)."""
    from workbench.robot.collision import CollisionWorld
    from workbench.robot.kinematics import RobotModel

    robot = robot if robot is not None else RobotModel.from_cell(cell)
    world = CollisionWorld(robot, cell, part_vertices_mm=plan.mesh.vertices, part_faces=plan.mesh.faces,
                           T_base_part=program.T_base_part)  # fmt: skip
    Q = program.q[program.reachable]
    t0 = time.perf_counter()
    world.check_poses(Q)
    dt = time.perf_counter() - t0
    return {"checks": int(len(Q)), "collision_checks_per_s": len(Q) / dt if dt > 0 else float("inf")}


def bench_robot_stages(plans: dict, cell=None, placements: dict | None = None) -> dict:
    """The robot stages of each plan at each placement: seconds (wall and CPU), reachable fraction,
    lines exported.

    ``plans``: name -> Plan; ``placements``: label -> ``x,y,z,rx,ry,rz`` text or None (the cell's);
    default the cell's and :data:`PARTLY_REACHABLE_PLACEMENT`.
    """
    from workbench.robot.cell import load_cell, placement_from_string
    from workbench.robot.kinematics import RobotModel
    from workbench.robot.program import run_robot_stages

    cell = cell if cell is not None else load_cell()
    robot = RobotModel.from_cell(cell)
    placements = placements or {"default": None, "partly reachable": PARTLY_REACHABLE_PLACEMENT}
    out: dict = {}
    for name, plan in plans.items():
        for label, text in placements.items():
            T = None if text is None else placement_from_string(text)
            t0, c0 = time.perf_counter(), time.process_time()
            program = run_robot_stages(plan, cell, robot, T_base_part=T)
            dt, dc = time.perf_counter() - t0, time.process_time() - c0
            st = program.stats
            out[f"{name} / {label}"] = {
                "robot_stage_s": dt,
                "robot_stage_cpu_s": dc,
                "reachable_fraction": program.reachable_fraction,
                "lines_exported": int(program.counts["lines_exported"]),
                "lines": int(program.counts["lines"]),
                "ik_poses": int(st.get("ik_poses", 0)),
                "ik_s": float(st.get("ik_s", 0.0)),
                "collision_checks": int(st.get("collision_checks", 0)),
                "collision_s": float(st.get("collision_s", 0.0)),
            }
    return out
