"""The cheap tests in front of fcl's exact ones give the exact answers: oriented-box overlap, the
part's convex hull before its mesh, the distance certificates along paths, motion checks stopping
at the first hit, the tool in the table."""

from __future__ import annotations

import math

import fcl
import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from workbench.frames import MM_PER_M
from workbench.robot.collision import CollisionWorld
from workbench.robot.geometry import obb_overlap
from workbench.robot.kinematics import flange_targets


@pytest.fixture(scope="module")
def world(robot, cell):
    """A part with a pocket (not convex: its hull is not the part) on the table."""
    outer = trimesh.creation.box((400.0, 300.0, 100.0))
    pocket = trimesh.creation.box((300.0, 200.0, 80.0))
    pocket.apply_translation((0.0, 0.0, 30.0))
    part = outer.difference(pocket)
    part.apply_translation((0.0, 0.0, 50.0))
    return CollisionWorld(robot, cell, part_vertices_mm=part.vertices, part_faces=part.faces)


def test_obb_overlap_is_fcls_box_test():
    rng = np.random.default_rng(3)
    m = 2000
    ca, cb = rng.uniform(-3, 3, (m, 3)), rng.uniform(-3, 3, (m, 3))
    Ra, Rb = Rotation.random(m, random_state=4).as_matrix(), Rotation.random(m, random_state=5).as_matrix()
    ea, eb = rng.uniform(0.2, 2, (m, 3)), rng.uniform(0.2, 2, (m, 3))
    req = fcl.CollisionRequest()
    ref = np.array([
        fcl.collide(fcl.CollisionObject(fcl.Box(*(2 * ea[k])), fcl.Transform(Ra[k], ca[k])),
                    fcl.CollisionObject(fcl.Box(*(2 * eb[k])), fcl.Transform(Rb[k], cb[k])), req,
                    fcl.CollisionResult()) > 0
        for k in range(m)
    ])  # fmt: skip
    assert 0.1 < ref.mean() < 0.9
    np.testing.assert_array_equal(obb_overlap(ca, Ra, ea, cb, Rb, eb), ref)


def _plain_check(world: CollisionWorld, Q: np.ndarray) -> np.ndarray:
    """(n,) collision by fcl's distance on every checked pair, no prefilter and no bound."""
    P = world._object_poses(Q)
    c_m = world.clearance_mm / MM_PER_M
    hit = np.zeros(len(Q), dtype=bool)
    for k in range(len(Q)):
        for a, b in world._pairs:
            for o in (a, b):
                if world._objs[o].link is not None:
                    world._objs[o].obj.setRotation(np.ascontiguousarray(P[k, o, :3, :3]))
                    world._objs[o].obj.setTranslation(np.ascontiguousarray(P[k, o, :3, 3] / MM_PER_M))
            d = fcl.distance(world._objs[a].obj, world._objs[b].obj, world._dreq, fcl.DistanceResult())
            if d < c_m:
                hit[k] = True
                break
    return hit


def test_bounded_checks_match_plain_fcl(world, robot, cell):
    """Scanner poses over, in and beside the pocket, every arm configuration: plain fcl's verdicts."""
    rng = np.random.default_rng(7)
    n = 60
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.from_euler("xyz", np.c_[np.pi + rng.uniform(-0.6, 0.6, n), rng.uniform(-0.6, 0.6, n),
                                                      np.zeros(n)]).as_matrix()  # laser down, tilted
    T[:, :3, 3] = np.c_[rng.uniform(-250, 250, n), rng.uniform(-200, 200, n), rng.uniform(20, 400, n)]
    F = flange_targets(cell.T_base_part, T, cell.T_flange_scanner)
    q, valid = robot.solve_all(F)  # every arm configuration of every pose
    Q = q[valid]
    assert len(Q) > 40
    fast = world.check_poses(Q).in_collision
    assert 0 < fast.sum() < len(Q)
    np.testing.assert_array_equal(fast, _plain_check(world, Q))


def _plain_pairs(world: CollisionWorld, Q: np.ndarray) -> list[tuple]:
    """Per pose, every checked pair (labels, in pair order) plain fcl finds nearer than the clearance."""
    P = world._object_poses(Q)
    c_m = world.clearance_mm / MM_PER_M
    out = []
    for k in range(len(Q)):
        found = []
        for a, b in world._pairs:
            for o in (a, b):
                world._objs[o].obj.setRotation(np.ascontiguousarray(P[k, o, :3, :3]))
                world._objs[o].obj.setTranslation(np.ascontiguousarray(P[k, o, :3, 3] / MM_PER_M))
            if fcl.distance(world._objs[a].obj, world._objs[b].obj, world._dreq, fcl.DistanceResult()) < c_m:
                found.append((world._objs[a].label, world._objs[b].label))
        out.append(tuple(dict.fromkeys(found)))
    return out


def test_certificates_along_paths_give_plain_fcls_answers(robot, cell, world):
    """Smooth joint paths in and out of collisions (self, table, part), checked in pieces so the
    references carry over between calls: the verdicts and pairs of plain fcl, and far fewer exact
    tests than candidates."""
    rng = np.random.default_rng(11)
    ends = np.vstack([np.radians([0.0, 0.0, 0.0, 0.0, 60.0, 0.0]), rng.uniform(robot.lower, robot.upper, (3, 6)) * 0.7,
                      np.radians([0.0, 70.0, 40.0, 0.0, 0.0, 0.0]), np.array([0.0, -1.0, -3.0, 0.0, 0.0, 0.0])])  # fmt: skip
    Q = np.concatenate([np.linspace(a, b, 100) for a, b in zip(ends[:-1], ends[1:], strict=True)])  # <= 2 deg steps
    calls = {"exact": 0}
    bounds = world._pair_bounds

    def counting(clearance_mm=None):
        f = bounds(clearance_mm)

        def g(a, b):
            calls["exact"] += 1
            return f(a, b)

        return g

    world._pair_bounds = counting
    try:
        plain = _plain_pairs(world, Q)
        every = [world.check_poses(Q[s : s + 37], all_pairs=True).pairs for s in range(0, len(Q), 37)]
        calls["exact"] = 0
        first = [world.check_poses(Q[s : s + 50]) for s in range(0, len(Q), 50)]
        with_certificates = calls["exact"]
        certs, calls["exact"] = world._certificates, 0
        certs.free_above, certs.hit_below = math.inf, -math.inf  # no certificate settles a test
        again = [world.check_poses(Q[s : s + 50]).pairs for s in range(0, len(Q), 50)]
    finally:
        del world._pair_bounds
        world._build_pairs()
    every = [p for chunk in every for p in chunk]
    hit = np.concatenate([r.in_collision for r in first])
    firsts = [p for r in first for p in r.pairs]
    assert [set(p) for p in every] == [set(p) for p in plain]
    np.testing.assert_array_equal(hit, [bool(p) for p in plain])
    assert all(f[0] == p[0] for f, p in zip(firsts, plain, strict=True) if p)  # the first pair in order
    assert 0.1 < hit.mean() < 0.9
    assert [p for chunk in again for p in chunk] == firsts
    assert with_certificates < 0.5 * calls["exact"]


def test_motion_check_stops_at_its_first_hit(world, robot, cell):
    q_free = np.radians([0.0, 0.0, 0.0, 0.0, 60.0, 0.0])
    q_low = np.radians([0.0, 70.0, 40.0, 0.0, 0.0, 0.0])  # the arm swung down into the table
    res = world.check_path(np.stack([q_free, q_low]))
    full = world.check_poses(res.q).in_collision
    assert res.in_collision and full.any()
    assert res.first_index == int(np.argmax(full)) and res.checked < len(res.q)
    free = world.check_path(np.stack([q_free, q_free + np.radians([10.0, 0, 0, 0, 0, 0])]))
    assert not free.in_collision and free.checked == len(free.q)


def test_tool_in_the_table_collides_in_every_configuration(world, robot, cell):
    down = np.diag([1.0, -1.0, -1.0, 1.0])
    T = np.stack([down, down, down])
    T[:, :3, 3] = [[0.0, 400.0, 300.0], [0.0, 0.0, 250.0], [0.0, 300.0, -60.0]]  # free, over the pocket, in the table
    F = flange_targets(cell.T_base_part, T, cell.T_flange_scanner)
    blocked = world.tool_in_obstacles(F)
    np.testing.assert_array_equal(blocked, [False, False, True])
    for q in robot.seed_configurations(F[2]):
        assert world.check_poses(q[None]).in_collision[0]
