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


def transit_owner(table: PoseTable, blocks: list[Block], k: int, j: int) -> int | None:
    """The plan pose transit pose ``j`` of block ``k`` belongs to: the previous block's retract it
    rises from, else the approach (or first line pose) it descends to; None without either."""
    tb, b = table, blocks[k]
    i = b.transit[j]
    prev = blocks[k - 1] if k > 0 else None
    nxt = b.approach if b.approach is not None else (int(b.lines[0][0]) if b.lines else None)
    # build_path: the rise above the previous retract (its orientation), then the descent above
    # this approach; each follows its neighbour's update
    if prev is not None and prev.retract is not None:
        r = prev.retract
        same_xy = np.allclose(tb.T_nom[i, :2, 3], tb.T_nom[r, :2, 3], atol=1e-6)
        same_rot = rotation_angle_deg(tb.T_nom[i, :3, :3], tb.T_nom[r, :3, :3]) < 1e-6
        if (j == 0 and len(b.transit) == 2) or (len(b.transit) != 2 and same_xy and same_rot):
            return r
    return nxt


def solve_transits(solver: PoseSolver, table: PoseTable, blocks: list[Block]) -> None:
    """Solve every transit pose into ``table``: moved and turned like the pose it belongs to
    (:func:`transit_owner`), IK from that pose's joints; the solved ones collision-checked together."""
    tb = table
    solved: list[int] = []
    for k, b in enumerate(blocks):
        for j, i in enumerate(b.transit):
            owner = transit_owner(tb, blocks, k, j)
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
                solved.append(i)
    if solved:  # each pose's check is its own: one call for all
        res = solver.check(tb.q[solved])
        for k, i in enumerate(solved):
            tb.coll[i] = bool(res.in_collision[k])
            tb.pairs[i] = res.pairs[k]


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
    """The moves into the P plan poses: ``move`` (P,) type, ``collision`` (P,) the move into the pose
    collides with no detour (the pose's line was then left out), its ``pairs``; ``detours`` maps a
    plan pose to the two (T, q, sigma) poses inserted before it, ``detours_home`` the poses after
    the last one on the way back home; ``exported`` (P,) what is left to export; ``left_out`` maps
    (block, line) of every line left out because a move into it collides to the reason;
    ``updates`` says where detours were made."""

    move: np.ndarray
    collision: np.ndarray
    pairs: list
    exported: np.ndarray
    detours: dict[int, list[tuple[np.ndarray, np.ndarray, float]]] = field(default_factory=dict)
    detours_home: list[tuple[np.ndarray, np.ndarray, float]] = field(default_factory=list)
    left_out: dict[tuple[int, int], str] = field(default_factory=dict)
    updates: list[str] = field(default_factory=list)


def home_pose(solver: PoseSolver) -> np.ndarray:
    """The scanner pose (4, 4) in the part frame (mm) at the home joints."""
    T_base_scanner = solver.robot.fk(solver.q_home) @ solver.T_flange_scanner
    return np.linalg.solve(solver.T_base_part, T_base_scanner)


def plan_moves(solver: PoseSolver, table: PoseTable, blocks: list[Block], exported: np.ndarray) -> Moves:
    """Check every move of the program: home -> the first exported plan pose, between consecutive
    exported poses (``exported`` (P,) bool), the last one -> home. A colliding move gets a detour
    through the part's top + clearance (and higher); a move that still collides is never exported:
    the line it leads into (with its approach / retract) is left out, a transit pose is skipped, and
    the moves around the gap are checked in its place. Settled a second way too, where a line whose
    moves out collide into two lines after it goes instead of them; the way that exports more lines
    is kept (the first on a tie)."""
    units = {int(i): (k, t) for k, b in enumerate(blocks) for t in range(len(b.lines)) for i in b.unit(t)}
    memo: dict = {}  # (a, b) -> (move type, check, detour): a pass after a drop re-checks only new moves
    plain = _settle(solver, table, blocks, exported, units, memo, swap=False)
    if not plain.left_out:
        return plain
    swapped = _settle(solver, table, blocks, exported, units, memo, swap=True)
    return swapped if len(swapped.left_out) < len(plain.left_out) else plain


def _settle(solver: PoseSolver, table: PoseTable, blocks: list[Block], exported: np.ndarray, units: dict,
            memo: dict, swap: bool) -> Moves:  # fmt: skip
    """:func:`plan_moves` one way (``swap``: a line whose moves out collide twice goes instead)."""
    exported = exported.copy()
    left_out: dict[tuple[int, int], str] = {}
    collided: dict[int, tuple] = {}
    dropped_from: dict[tuple[int, int], list[tuple[tuple[int, int], int]]] = {}  # source line -> (line, pose)
    restored: set[tuple[int, int]] = set()
    for _ in range(2 * (len(units) + len(exported)) + 2):
        moves, drop = _check_moves(solver, table, blocks, exported, memo)
        if drop is None:
            break
        pose, pairs, what, source = drop
        collided[pose] = pairs
        unit = units.get(pose)
        if unit is None:
            exported[pose] = False  # a transit pose: the moves around it are checked instead
            continue
        k, t = unit
        exported[blocks[k].unit(t)] = False
        left_out[unit] = f"the move {what} would collide ({pair_text([pairs])}) and no detour clears it"
        came = units.get(source) if swap and source is not None else None
        if came is None or came == unit:
            continue
        # The moves out of one line into two lines after it collide: that line may be what is in the
        # way (a pose the robot leaves only through an obstacle); it goes, they come back (once each).
        dropped_from.setdefault(came, []).append((unit, pose))
        back = [(u, q) for u, q in dropped_from[came] if u not in restored]
        if len(back) >= 2:
            for u, q in back:
                exported[blocks[u[0]].unit(u[1])] = True
                left_out.pop(u, None)
                collided.pop(q, None)
                restored.add(u)
            exported[blocks[came[0]].unit(came[1])] = False
            left_out[came] = (f"the moves from it to the next lines would collide ({pair_text([pairs])}) "
                              f"and no detour clears them")
    moves.exported, moves.left_out = exported, left_out
    for pose, pairs in collided.items():
        moves.collision[pose] = True
        moves.pairs[pose] = pairs
    return moves


def _neighbour_scan_steps(solver: PoseSolver, table: PoseTable, seq: np.ndarray, block_of: np.ndarray) -> np.ndarray:
    """(len(seq) - 1,) bool: the step seq[j] -> seq[j + 1] joins neighbouring scan poses of one line
    at most ``linear_step_mm`` apart (each pose is checked itself: no move check). The distances are
    taken at once; one within 1e-9 mm of the step is taken again as ``np.linalg.norm`` of its own."""
    a, b = seq[:-1], seq[1:]
    kind, line = table.plan.path.kind, table.plan.path.line
    pair = (kind[a] == SCAN) & (kind[b] == SCAN) & (block_of[a] == block_of[b]) & (line[a] == line[b]) & (b == a + 1)
    D = table.T[b, :3, 3] - table.T[a, :3, 3]
    d = np.sqrt(np.einsum("ij,ij->i", D, D))
    step = solver.opt.linear_step_mm
    close = d <= step
    for j in np.flatnonzero(pair & (np.abs(d - step) <= 1e-9)):
        close[j] = np.linalg.norm(D[j]) <= step
    return pair & close


def _check_moves(solver: PoseSolver, table: PoseTable, blocks: list[Block], exported: np.ndarray, memo: dict):
    """(Moves, None) when every move of the exported poses is free (detours made where needed), else
    (partial Moves, (pose, pairs, what, source)) of the first move that collides without a detour
    (source: the exported pose the move into a line starts from; None for home and along a line). ``memo``
    keeps the checks of earlier passes, by (from, to) pose (None = home)."""
    plan, tb = table.plan, table
    path, P = plan.path, table.P
    safe_z = float(plan.part.vertices[:, 2].max()) + plan.params.clearance_mm
    block_of = np.zeros(P, dtype=np.int64)
    for k, b in enumerate(blocks):
        for i in [*b.transit, *b.body()]:
            block_of[i] = k
    moves = Moves(np.full(P, MOVE_JOINT, dtype="<U1"), np.zeros(P, dtype=bool), [() for _ in range(P)], exported)
    seq = np.flatnonzero(exported)
    if not len(seq):
        return moves, None
    kind, line = path.kind, path.line
    T_home, q_home = home_pose(solver), solver.q_home
    steps = [(None, int(seq[0]))] + list(zip(seq[:-1].tolist(), seq[1:].tolist(), strict=True)) + [(int(seq[-1]), None)]
    near = _neighbour_scan_steps(solver, table, seq, block_of)  # (len(seq) - 1,): step seq[j] -> seq[j + 1]
    for j in np.flatnonzero(near):
        moves.move[seq[j + 1]] = MOVE_SCAN
    for a, b in (st for st, skip in zip(steps, np.r_[False, near, False].tolist(), strict=True) if not skip):
        if a is not None and b is not None:
            same_block = block_of[a] == block_of[b]
            if kind[a] == SCAN and kind[b] == SCAN and same_block and line[a] == line[b] and b == a + 1:
                moves.move[b] = MOVE_SCAN
                # a longer stretch of the line (a run-in or run-out): checked along the Cartesian line
                if (a, b) not in memo:
                    mtype, res = check_move(solver, tb.T[a], tb.T[b], tb.q[a], tb.q[b], True)
                    memo[(a, b)] = (mtype, res, None)
                mtype, res, _ = memo[(a, b)]
                if res.in_collision or mtype != MOVE_LINEAR:
                    what = f"along {describe(path, tb.layers, b)}"
                    return moves, (int(b), res.pairs, what, None)
                continue
            # Straight where the planner laid a straight move near the part: into and out of a line,
            # line to line, and the direct transits between layers (the segment it kept clear of the
            # part: retract to approach, or the last scan pose of a layer to the next layer's first).
            linear = bool(
                b == a + 1
                and tb.flip[a] == tb.flip[b]
                and (
                    (same_block and kind[a] == APPROACH and kind[b] == SCAN)
                    or (same_block and kind[a] == SCAN and kind[b] == RETRACT)
                    or (same_block and kind[a] == SCAN and kind[b] == SCAN and line[b] == line[a] + 1)
                    or (not same_block and kind[a] == RETRACT and kind[b] == APPROACH)
                    or (not same_block and kind[a] == SCAN and kind[b] == SCAN)
                )
            )
        else:
            linear = False  # from and back to home: joint moves (MoveJ / MoveAbsJ)
        Ta, qa = (T_home, q_home) if a is None else (tb.T[a], tb.q[a])
        Tb, qb = (T_home, q_home) if b is None else (tb.T[b], tb.q[b])
        if (a, b) not in memo:
            mtype, res = check_move(solver, Ta, Tb, qa, qb, linear)
            memo[(a, b)] = (mtype, res, detour(solver, safe_z, Ta, Tb, qa, qb) if res.in_collision else None)
        mtype, res, det = memo[(a, b)]
        if b is not None:
            moves.move[b] = mtype
        if not res.in_collision:
            continue
        target = "home" if b is None else describe(path, tb.layers, b)
        if det is None:
            what = f"from home to {target}" if a is None else f"to {target}"
            return moves, (int(a if b is None else b), res.pairs, what, None if b is None else a)
        z, pa, pb = det
        if b is None:
            moves.detours_home = [pa, pb]
        else:
            moves.detours[int(b)] = [pa, pb]
            moves.move[b] = MOVE_JOINT
        moves.updates.append(
            f"move {'from home ' if a is None else ''}to {target}: detour through z = {z:.0f} mm (part frame) "
            f"to avoid {pair_text([res.pairs])} collision"
        )
    return moves, None
