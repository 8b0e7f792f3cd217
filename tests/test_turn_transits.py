"""Straight transits that turn the scanner: the body (housing) keeps the clearance along the move."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation, Slerp

from workbench.frames import pose_from_xyz_rpy_deg, scanner_rotation
from workbench.plan.clearance import (
    TURN_AT_ENTRY,
    TURN_AT_EXIT,
    TURN_BLOCKED,
    TURN_DURING,
    body_cylinder,
    part_clearance,
)
from workbench.plan.ordering import LIFT, SKIP, pair_transits

C = 20.0  # clearance, mm
LO, HI = np.array([-50.0, -50.0, 0.0]), np.array([50.0, 50.0, 50.0])  # the block
SIZE = np.array([60.0, 30.0, 80.0])  # a housing box behind the origin: scanner z -80 .. 0
T_BODY = pose_from_xyz_rpy_deg(np.array([0.0, 0.0, -40.0]), np.zeros(3))


@pytest.fixture(scope="module")
def block():
    mesh = trimesh.creation.box(bounds=np.stack([LO, HI]))
    body = body_cylinder(SIZE, T_BODY)
    return part_clearance(mesh.vertices, mesh.faces, C, body), body


def _box_distance(points: np.ndarray) -> np.ndarray:
    """Exact distance (mm) of points (n, 3) to the block (0 inside)."""
    return np.linalg.norm(np.maximum(np.maximum(LO - points, points - HI), 0.0), axis=1)


def _body_points(R: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """(k, 3) points of the housing box (a 5 x 5 x 5 grid, surface and inside) at scanner rotations
    R (n, 3, 3) and origins (n, 3), all poses together."""
    g = np.linspace(-0.5, 0.5, 5)
    local = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3) * SIZE + T_BODY[:3, 3]
    return (np.einsum("nij,kj->nki", R, local) + origin[:, None, :]).reshape(-1, 3)


def _rotation(axis: np.ndarray, roll_deg: float) -> np.ndarray:
    """The scanner rotation looking along -axis, turned ``roll_deg`` about it."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    R = scanner_rotation(-axis, helper)
    return Rotation.from_rotvec(np.radians(roll_deg) * -axis).as_matrix() @ R


def test_body_cylinder_holds_the_box():
    r, z_lo, z_hi = body_cylinder(SIZE, T_BODY)
    assert (z_lo, z_hi) == pytest.approx((-80.0, 0.0))
    assert r == pytest.approx(np.hypot(30.0, 15.0))


def test_far_turns_go_straight_and_a_blocked_one_does_not(block):
    obstacle, _ = block
    a, b = np.array([-200.0, 0.0, 25.0]), np.array([-140.0, -120.0, 25.0])
    axis_a, axis_b = np.array([-1.0, 0.0, 0.0]), np.array([-np.sqrt(0.5), -np.sqrt(0.5), 0.0])  # 45 deg apart
    length, how = pair_transits(a, axis_a, b, axis_b, C, 100.0, obstacle)
    assert how[0] == SKIP and length[0] == pytest.approx(np.linalg.norm(b - a))
    # Without the body the same move keeps its retract and approach.
    bare = part_clearance(obstacle.vertices, obstacle.faces, C)
    assert pair_transits(a, axis_a, b, axis_b, C, 100.0, bare)[1][0] != SKIP
    # Through the block: never straight.
    far = np.array([200.0, 0.0, 25.0])
    assert obstacle.turn_free(a, axis_a, far, -axis_a)[0] == TURN_BLOCKED
    assert pair_transits(a, axis_a, far, -axis_a, C, 100.0, obstacle)[1][0] == LIFT


def test_turning_moves_keep_the_body_clear(block):
    """Random moves near the block: wherever ``turn_free`` lets one go straight, every point of the
    housing keeps the clearance at every pose of the move (any turn on the way for TURN_DURING, the
    turn in place then the move for TURN_AT_EXIT / TURN_AT_ENTRY), each roll about the axes tried."""
    obstacle, _ = block
    rng = np.random.default_rng(7)
    m = 400
    a = rng.uniform(-170.0, 170.0, (m, 3)) + np.array([0.0, 0.0, 25.0])
    b = rng.uniform(-170.0, 170.0, (m, 3)) + np.array([0.0, 0.0, 25.0])
    axis_a, axis_b = rng.normal(size=(m, 3)), rng.normal(size=(m, 3))
    axis_a /= np.linalg.norm(axis_a, axis=1, keepdims=True)
    axis_b /= np.linalg.norm(axis_b, axis=1, keepdims=True)
    way = obstacle.turn_free(a, axis_a, b, axis_b)
    assert {TURN_DURING, TURN_AT_EXIT, TURN_AT_ENTRY, TURN_BLOCKED} <= set(way.tolist())  # every case met
    t = np.linspace(0.0, 1.0, 41)
    for i in np.flatnonzero(way != TURN_BLOCKED):
        for roll_a, roll_b in ((0.0, 0.0), (90.0, -45.0)):
            Ra, Rb = _rotation(axis_a[i], roll_a), _rotation(axis_b[i], roll_b)
            turn = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([Ra, Rb])))(t).as_matrix()
            line = a[i] + t[:, None] * (b[i] - a[i])
            if way[i] == TURN_DURING:
                R, origin = turn, line
            elif way[i] == TURN_AT_EXIT:
                R = np.concatenate([turn, np.broadcast_to(Rb, turn.shape)])
                origin = np.concatenate([np.broadcast_to(a[i], line.shape), line])
            else:
                R = np.concatenate([np.broadcast_to(Ra, turn.shape), turn])
                origin = np.concatenate([line, np.broadcast_to(b[i], line.shape)])
            assert _box_distance(_body_points(R, origin)).min() >= C - 1e-6
