"""Transit poses and the moves between exported poses: the rise / descent poses follow their
neighbour's update; every move is checked (linear moves along the Cartesian line, joint moves in
joint space) and a colliding one gets a detour through a safe height.

Lengths mm (part frame), joints rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from workbench.frames import make_pose, rotation_angle_deg
from workbench.robot.blocks import (
    APPROACH,
    MOVE_JOINT,
    MOVE_LINEAR,
    MOVE_SCAN,
    RETRACT,
    SCAN,
    Block,
    describe,
)
from workbench.robot.problems import pair_text
from workbench.robot.solver import RZ180, PoseSolver, PoseTable


def solve_transits(solver: PoseSolver, table: PoseTable, blocks: list[Block]) -> None:
    """Solve every transit pose into ``table``: moved and turned like the pose it belongs to (the
    previous retract it rises from, else the approach it descends to), IK from that pose's joints."""
    tb = table
    for k, b in enumerate(blocks):
        if not b.transit:
            continue
        prev = blocks[k - 1] if k > 0 else None
        nxt = b.approach if b.approach is not None else (int(b.lines[0][0]) if b.lines else None)
        for j, i in enumerate(b.transit):
            # build_path: the rise above the previous retract (its orientation), then the
            # descent above this approach; each follows its neighbour's update
            owner = None
            if prev is not None and prev.retract is not None:
                r = prev.retract
                same_xy = np.allclose(tb.T_nom[i, :2, 3], tb.T_nom[r, :2, 3], atol=1e-6)
                same_rot = rotation_angle_deg(tb.T_nom[i, :3, :3], tb.T_nom[r, :3, :3]) < 1e-6
                if (j == 0 and len(b.transit) == 2) or (len(b.transit) != 2 and same_xy and same_rot):
                    owner = r
            if owner is None:
                owner = nxt
            T = tb.T_nom[i].copy()
            if owner is not None:
                if tb.flip[owner]:
                    T = T @ RZ180
                if tb.delta[owner]:
                    new = tb.T[owner, :3, 3]
                    lifted = tb.T_nom[i, 2, 3] > tb.T_nom[owner, 2, 3] + 1e-9
                    T[:3, 3] = [new[0], new[1], max(new[2], tb.T_nom[i, 2, 3]) if lifted else new[2]]
                tb.flip[i] = tb.flip[owner]
                tb.delta[i] = tb.delta[owner]
            q_ref = tb.q[owner] if owner is not None and tb.ok[owner] else tb.last_q_before(i, solver.q_home)
            ik = solver.ik(T[None], q_ref)
            if not ik.ok[0]:
                for s in solver.seeds(T[None], q_ref, include_ref=False):
                    ik2 = solver.ik(T[None], s)
                    if ik2.ok[0]:
                        ik = ik2
                        break
            tb.T[i] = T
            tb.q[i] = ik.q[0]
            tb.ok[i] = ik.ok[0]
            tb.reason[i] = ik.reason[0]
            tb.sigma[i] = ik.sigma[0]
            if ik.ok[0]:
                res = solver.check(ik.q[:1])
                tb.coll[i] = bool(res.in_collision[0])
                tb.pairs[i] = res.pairs[0]


def linear_joints(solver: PoseSolver, T_a: np.ndarray, T_b: np.ndarray, q_a: np.ndarray,
                  q_b: np.ndarray) -> np.ndarray | None:  # fmt: skip
    """Joints (m, 6) along the straight Cartesian move T_a -> T_b (constant-speed slerp), or None when
    the IK loses the line or ends in another configuration than q_b."""
    opt = solver.opt
    dist = float(np.linalg.norm(T_b[:3, 3] - T_a[:3, 3]))
    ang = float(rotation_angle_deg(T_a[:3, :3], T_b[:3, :3]))
    n = max(1, math.ceil(max(dist / opt.linear_step_mm, ang / 2.0)))
    s = np.linspace(0.0, 1.0, n + 1)[1:-1]
    if not len(s):
        return np.stack([q_a, q_b])
    rots = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([T_a[:3, :3], T_b[:3, :3]])))(s).as_matrix()
    T = make_pose(rots, T_a[:3, 3] + s[:, None] * (T_b[:3, 3] - T_a[:3, 3]))
    ik = solver.ik(T, q_a)
    if not ik.ok.all():
        return None
    Q = np.concatenate([q_a[None], ik.q, q_b[None]])
    if np.degrees(np.max(np.abs(np.diff(Q, axis=0)))) > opt.max_jump_deg:
        return None
    return Q


def check_move(solver: PoseSolver, T_a, T_b, q_a, q_b, linear: bool):
    """(move type, MotionCheck) of the move a -> b: linear when asked and possible, else a joint move."""
    if linear:
        Q = linear_joints(solver, T_a, T_b, q_a, q_b)
        if Q is not None:
            return MOVE_LINEAR, solver.check_path(Q)
    return MOVE_JOINT, solver.check_path(np.stack([q_a, q_b]))


def detour(solver: PoseSolver, safe_z: float, T_a, T_b, q_a, q_b):
    """Two transit poses above a and b at a safe height (part frame z, mm) whose three joint moves
    are free: ``(z, (T, q, sigma) above a, (T, q, sigma) above b)``, or None."""
    z0 = max(safe_z, T_a[2, 3], T_b[2, 3])
    for lift in solver.opt.detour_lifts_mm:
        z = z0 + lift
        if lift == 0.0 and z <= max(T_a[2, 3], T_b[2, 3]) + 1e-6:
            continue  # both ends already at this height: the direct move is the detour
        Ta, Tb = T_a.copy(), T_b.copy()
        Ta[2, 3] = z
        Tb[2, 3] = z
        ia, ib = solver.ik(Ta[None], q_a), solver.ik(Tb[None], q_b)
        if not (ia.ok[0] and ib.ok[0]):
            continue
        qa2, qb2 = ia.q[0], ib.q[0]
        if solver.check(np.stack([qa2, qb2])).in_collision.any():
            continue
        legs = [(q_a, qa2), (qa2, qb2), (qb2, q_b)]
        if any(solver.check_path(np.stack(leg)).in_collision for leg in legs):
            continue
        return z, (Ta, qa2, ia.sigma[0]), (Tb, qb2, ib.sigma[0])
    return None


@dataclass
class Moves:
    """The moves into the P plan poses: ``move`` (P,) type, ``collision`` (P,) the move collides with
    no detour, its ``pairs``; ``detours`` maps a plan pose to the two (T, q, sigma) poses inserted
    before it; ``updates`` says where detours were made."""

    move: np.ndarray
    collision: np.ndarray
    pairs: list
    detours: dict[int, list[tuple[np.ndarray, np.ndarray, float]]] = field(default_factory=dict)
    updates: list[str] = field(default_factory=list)


def plan_moves(solver: PoseSolver, table: PoseTable, blocks: list[Block], exported: np.ndarray) -> Moves:
    """Check every move between consecutive exported plan poses (``exported`` (P,) bool) and detour
    the colliding ones through the part's top + clearance (and higher)."""
    plan, tb = table.plan, table
    path, P = plan.path, table.P
    safe_z = float(plan.part.vertices[:, 2].max()) + plan.params.clearance_mm
    block_of = np.zeros(P, dtype=np.int64)
    for k, b in enumerate(blocks):
        for i in [*b.transit, *b.body()]:
            block_of[i] = k
    moves = Moves(np.full(P, MOVE_JOINT, dtype="<U1"), np.zeros(P, dtype=bool), [() for _ in range(P)])
    seq = np.flatnonzero(exported)
    kind, line = path.kind, path.line
    for a, b in zip(seq[:-1], seq[1:], strict=True):
        same_block = block_of[a] == block_of[b]
        if kind[a] == SCAN and kind[b] == SCAN and same_block and line[a] == line[b] and b == a + 1:
            moves.move[b] = MOVE_SCAN
            continue
        linear = bool(
            same_block
            and b == a + 1
            and tb.flip[a] == tb.flip[b]
            and (
                (kind[a] == APPROACH and kind[b] == SCAN)
                or (kind[a] == SCAN and kind[b] == RETRACT)
                or (kind[a] == SCAN and kind[b] == SCAN and line[b] == line[a] + 1)
            )
        )
        mtype, res = check_move(solver, tb.T[a], tb.T[b], tb.q[a], tb.q[b], linear)
        moves.move[b] = mtype
        if not res.in_collision:
            continue
        det = detour(solver, safe_z, tb.T[a], tb.T[b], tb.q[a], tb.q[b])
        target = describe(path, tb.layers, b)
        if det is None:
            moves.collision[b] = True
            moves.pairs[b] = res.pairs
            continue
        z, pa, pb = det
        moves.detours[int(b)] = [pa, pb]
        moves.move[b] = MOVE_JOINT
        moves.updates.append(
            f"move to {target}: detour through z = {z:.0f} mm (part frame) to avoid "
            f"{pair_text([res.pairs])} collision"
        )
    return moves
