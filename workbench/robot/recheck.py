"""An independent re-check of a program's exported moves, apart from the planner's own sweep.

:func:`recheck_moves` walks the program as the controller would run it: home, every exported row in
order, home again. Each move is sampled finely and checked with the cell's clearance by a fresh
:class:`~workbench.robot.collision.CollisionWorld` (no cache, no memo shared with the planner):

- joint moves (MoveJ, MoveAbsJ, ``move`` "J"): straight in joint space, every ``joint_step_deg``
  (0.1 deg) of the joint that moves most;
- linear moves (MoveL, "L"): along the Cartesian line of the scanner (positions linear,
  orientations slerped) every ``linear_step_mm`` (1 mm), joints by IK from the row's joints;
- scan moves ("S", one step along a line): both ends, and as a linear move when the step is longer
  than ``linear_step_mm``.

Lengths mm, joints rad.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from workbench.robot.blocks import MOVE_JOINT, MOVE_LINEAR, MOVE_SCAN
from workbench.robot.collision import CollisionWorld


@dataclass(frozen=True)
class Recheck:
    """What :func:`recheck_moves` found: ``moves`` checked, ``samples`` (configurations checked),
    ``colliding`` (texts, one per colliding move: which move and which pair), ``ik_failures`` (linear
    moves whose line the IK could not follow) and ``seconds``."""

    moves: int
    samples: int
    colliding: tuple[str, ...]
    ik_failures: tuple[str, ...]
    seconds: float

    @property
    def ok(self) -> bool:
        """No exported move collides and every linear move could be followed."""
        return not self.colliding and not self.ik_failures


def _linear_joints(robot, cell, T_base_part, Ta, Tb, qa, step_mm: float) -> np.ndarray | None:
    """Joints (n, 6) along the straight scanner move Ta -> Tb (part frame), or None if IK fails."""
    A, B = T_base_part @ Ta, T_base_part @ Tb
    n = max(2, int(np.ceil(np.linalg.norm(B[:3, 3] - A[:3, 3]) / step_mm)))
    s = np.linspace(0.0, 1.0, n + 1)
    R = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([A[:3, :3], B[:3, :3]])))(s).as_matrix()
    T = np.tile(np.eye(4), (len(s), 1, 1))
    T[:, :3, :3], T[:, :3, 3] = R, A[:3, 3] + s[:, None] * (B[:3, 3] - A[:3, 3])
    ik = robot.solve_ik(T @ np.linalg.inv(cell.T_flange_scanner), qa)
    return ik.q if ik.all_success else None


def recheck_moves(plan, program, cell, robot, joint_step_deg: float = 0.1, linear_step_mm: float = 1.0) -> Recheck:
    """Re-check every move of ``program`` (home -> exported rows -> home) at fine sampling with the
    cell's clearance; ``plan`` gives the part mesh (its refined mesh, as the planner checks)."""
    t0 = time.perf_counter()
    world = CollisionWorld(robot, cell, part_vertices_mm=plan.mesh.vertices, part_faces=plan.mesh.faces,
                           T_base_part=program.T_base_part, riser_mm=getattr(program, "riser_mm", 0.0))  # fmt: skip
    rows = np.flatnonzero(program.exported)
    q_home = np.asarray(program.q_home, dtype=float)
    Q = [q_home, *program.q[rows], q_home]
    kinds = [MOVE_JOINT, *program.move[rows], MOVE_JOINT]
    T = [None, *program.T_part_scanner[rows], None]
    colliding, failures, samples = [], [], 0
    for k in range(1, len(Q)):
        qa, qb, kind = Q[k - 1], Q[k], kinds[k]
        name = "home" if k == len(Q) - 1 else f"row {int(rows[k - 1])}"
        D = None
        if kind in (MOVE_LINEAR, MOVE_SCAN) and T[k - 1] is not None and T[k] is not None:
            long = np.linalg.norm(T[k][:3, 3] - T[k - 1][:3, 3]) > linear_step_mm
            if kind == MOVE_LINEAR or long:
                D = _linear_joints(robot, cell, program.T_base_part, T[k - 1], T[k], qa, linear_step_mm)
                if D is None:
                    failures.append(f"move {k} to {name} ({kind}): the IK cannot follow the straight line")
                    continue
            else:
                D = np.stack([qa, qb])
        if D is None:
            m = max(1, int(np.ceil(np.max(np.abs(qb - qa)) / np.radians(joint_step_deg))))
            D = qa + np.linspace(0.0, 1.0, m + 1)[:, None] * (qb - qa)
        res = world.check_poses(D)
        samples += len(D)
        if res.in_collision.any():
            j = int(np.flatnonzero(res.in_collision)[0])
            colliding.append(f"move {k} to {name} ({kind}) at sample {j} of {len(D)}: {res.pairs[j]}")
    return Recheck(moves=len(Q) - 1, samples=samples, colliding=tuple(colliding), ik_failures=tuple(failures),
                   seconds=time.perf_counter() - t0)  # fmt: skip
