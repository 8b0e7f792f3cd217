"""python-fcl collision world: scanner into a box part, free poses, self-collision, motions, the
clearance, the tool shapes, swept-distance sampling and a part refused inside the table."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from workbench.robot.collision import CollisionWorld
from workbench.robot.errors import CellError
from workbench.robot.kinematics import flange_targets

PART_BOX = (400.0, 300.0, 100.0)  # a box part standing on the table: part z = 0 .. 100 mm


@pytest.fixture(scope="module")
def world(robot, cell):
    box = trimesh.creation.box(PART_BOX)
    box.apply_translation((0.0, 0.0, PART_BOX[2] / 2.0))
    return CollisionWorld(robot, cell, part_vertices_mm=box.vertices, part_faces=box.faces)


def _q_for_scanner(robot, cell, T_part_scanner):
    T = flange_targets(cell.T_base_part, T_part_scanner[None], cell.T_flange_scanner)
    seeds = robot.seed_configurations(T[0])
    res = robot.solve_ik(T, seeds[0])
    assert res.all_success
    return res.q[0]


def test_world_contents(world):
    assert set(world.object_names) == {
        "base_link",
        "link_1",
        "link_2",
        "link_3",
        "link_4",
        "link_5",
        "link_6",
        "cylinder_link",
        "piston_link",
        "scanner",
        "bracket",
        "cable",
        "table",
        "part",
    }
    assert world.clearance_mm == 10.0
    pairs = {frozenset(p) for p in world.checked_pairs}
    assert frozenset(("link_5", "link_6")) not in pairs  # adjacent
    assert frozenset(("link_1", "cylinder_link")) not in pairs  # the balancer's parent
    assert frozenset(("cylinder_link", "piston_link")) not in pairs  # allowed in the cell file
    assert frozenset(("link_4", "link_6")) in pairs  # real shapes: nothing else exempt
    assert frozenset(("link_2", "link_4")) in pairs
    for tool in ("scanner", "bracket", "cable"):
        assert frozenset((tool, "link_6")) not in pairs  # mounted on it
        assert frozenset((tool, "link_5")) in pairs and frozenset((tool, "part")) in pairs
    assert frozenset(("scanner", "bracket")) not in pairs  # one rigid tool
    assert frozenset(("link_1", "link_3")) in pairs
    assert frozenset(("part", "table")) not in pairs
    assert world.skipped_geometry == ()


def test_real_shapes_leave_the_arm_clear_at_rest(robot, cell, rng):
    """With the link hulls no pair is within the clearance at home or zero, nor anywhere in a
    wide range around them (j3 within +-60 deg, |j5| <= 90 deg): only the arm reaching down onto
    its own base can touch."""
    w = CollisionWorld(robot, cell)
    assert not w.check_poses(np.stack([cell.q_home, np.zeros(6)])).in_collision.any()
    lo = np.radians([-170, -65, -60, -180, -90, -200])
    hi = np.radians([170, 85, 60, 180, 90, 200])
    res = CollisionWorld(robot, cell.replace(table_size_mm=np.ones(3))).check_poses(
        rng.uniform(lo, hi, (400, 6)), all_pairs=True
    )
    seen = {p for pp in res.pairs for p in pp if "table" not in p}
    assert seen <= {("base_link", f"link_{k}") for k in (4, 5, 6)} | {("base_link", t) for t in w.tool_objects}
    assert res.in_collision.mean() < 0.05


def test_clearance_counts_near_misses(robot, cell):
    """A plate 6 mm below the scanner's laser window collides with the 10 mm clearance, not without."""
    q = np.radians([0.0, 20.0, 10.0, 0.0, 60.0, 0.0])
    T_scanner = robot.fk(q) @ cell.T_flange_scanner
    plate = trimesh.creation.box((200.0, 200.0, 4.0))
    plate.apply_translation((0.0, 0.0, 6.0 + 2.0))  # 6 mm beyond the window (scanner z = 0)
    T_base_part = T_scanner.copy()
    w = CollisionWorld(robot, cell, part_vertices_mm=plate.vertices, part_faces=plate.faces, T_base_part=T_base_part)
    res = w.check_poses(q[None], all_pairs=True)
    assert res.in_collision[0] and ("scanner", "part") in res.pairs[0]
    w0 = CollisionWorld(
        robot, cell, part_vertices_mm=plate.vertices, part_faces=plate.faces, T_base_part=T_base_part, clearance_mm=0.0
    )
    assert ("scanner", "part") not in w0.check_poses(q[None], all_pairs=True).pairs[0]
    w5 = CollisionWorld(
        robot, cell, part_vertices_mm=plate.vertices, part_faces=plate.faces, T_base_part=T_base_part, clearance_mm=5.0
    )
    assert ("scanner", "part") not in w5.check_poses(q[None], all_pairs=True).pairs[0]


def test_tool_shapes_collide(robot, cell):
    """The cable beside the housing hits a block the housing and the bracket clear (by 2.5 mm, so
    without the clearance)."""
    q = np.radians([0.0, 20.0, 10.0, 0.0, 60.0, 0.0])
    T_tool = robot.fk(q)
    cable = next(s for s in cell.tool_shapes if s.name == "cable")
    post = trimesh.creation.box((20.0, 20.0, 20.0))
    T = T_tool @ cable.T_frame_shape  # a small block on the cable's axis, past the housing's side
    w = CollisionWorld(
        robot, cell, part_vertices_mm=post.vertices, part_faces=post.faces, T_base_part=T, clearance_mm=0.0
    )
    assert w.check_poses(q[None], all_pairs=True).pairs[0] == (("cable", "part"),)


def test_part_inside_the_table_is_refused(robot, cell):
    box = trimesh.creation.box(PART_BOX)
    box.apply_translation((0.0, 0.0, PART_BOX[2] / 2.0))
    T = cell.T_base_part.copy()
    T[2, 3] -= 50.0  # the box's bottom 40 mm into the table top
    with pytest.raises(CellError, match="intersects the table.*lowest point is at z = 550.0 mm"):
        CollisionWorld(robot, cell, part_vertices_mm=box.vertices, part_faces=box.faces, T_base_part=T)
    w = CollisionWorld(robot, cell, part_vertices_mm=box.vertices, part_faces=box.faces)
    with pytest.raises(CellError, match="--placement"):
        w.set_part_pose(T)
    np.testing.assert_allclose(w._T_base_part, cell.T_base_part)  # the refused pose is not kept


def test_swept_sampling_bounds_every_point(robot, cell):
    """No vertex of any link hull or tool shape moves more than max_step_mm between the samples of
    a joint move (measured by FK), and the move from home to a scan pose is sampled that way."""
    w = CollisionWorld(robot, cell)
    q_a = cell.q_home
    q_b = np.radians([40.0, 30.0, -20.0, 90.0, -60.0, 150.0])
    D = w.interpolate(q_a, q_b, max_step_mm=4.0)
    assert len(D) > 100
    objs = [o for o in w._objs if o.link is not None]
    pts = {}
    for o in objs:
        h = o.half
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h + o.centre
        pts[o.name] = (o.link, (o.T_link_geom[:3, :3] @ corners.T).T + o.T_link_geom[:3, 3])
    frames = sorted({link for link, _ in pts.values()})
    F = robot.frame_poses_many(D, frames)
    worst = 0.0
    for link, p in pts.values():
        X = np.einsum("nij,kj->nki", F[:, frames.index(link), :3, :3], p) + F[:, frames.index(link), None, :3, 3]
        worst = max(worst, float(np.max(np.linalg.norm(np.diff(X, axis=0), axis=2))))
    assert 3.0 < worst <= 4.0
    assert w.max_travel_mm(D) == pytest.approx(worst)
    with pytest.raises(Exception, match="max_step_mm"):
        w.interpolate(q_a, q_b, max_step_mm=0.0)


def test_scanner_pushed_into_the_part_collides(robot, cell, world, scanner_down):
    q_in = _q_for_scanner(robot, cell, scanner_down(0.0, 0.0, 50.0))  # laser origin 50 mm into the box
    q_ok = _q_for_scanner(robot, cell, scanner_down(0.0, 0.0, 100.0 + 240.0))  # 240 mm above its top
    res = world.check_poses(np.stack([q_in, q_ok]), all_pairs=True)
    assert list(res.in_collision) == [True, False]
    assert ("scanner", "part") in res.pairs[0]
    assert res.pairs[1] == ()
    # the motion down into the part collides; first contact is before the end
    m = world.check_motion(q_ok, q_in, max_step_mm=2.0)
    assert m.in_collision and 0 < m.first_index < len(m.q) - 1
    assert world.max_travel_mm(m.q) <= 2.0


def test_far_pose_is_free(robot, world):
    q_far = np.radians([90.0, 0.0, 0.0, 0.0, 30.0, 0.0])  # arm turned to the side, away from table and part
    res = world.check_poses(q_far[None])
    assert not res.in_collision[0]
    assert not world.check_poses(np.zeros((1, 6))).in_collision[0]
    assert not world.check_motion(np.zeros(6), q_far).in_collision


def test_table_and_self_collision(robot, world):
    q_fold = np.array([0.0, -1.0, -3.0, 0.0, 0.0, 0.0])  # forearm folded back down onto the base
    res = world.check_poses(q_fold[None], all_pairs=True)
    assert res.in_collision[0]
    assert ("link_2", "link_4") in res.pairs[0]  # the forearm folded onto the lower arm
    q_down = np.radians([0.0, 60.0, 30.0, 0.0, 0.0, 0.0])  # wrist driven down into the table
    res = world.check_poses(q_down[None], all_pairs=True)
    assert res.in_collision[0] and any("table" in p or "part" in p for p in res.pairs[0])


def test_prefilter_agrees_with_brute_force(robot, world, rng):
    import fcl

    Q = rng.uniform(robot.lower, robot.upper, (200, 6))
    res = world.check_poses(Q, all_pairs=True)
    P = world._object_poses(Q)
    for k in range(len(Q)):
        brute = set()
        for a, b in world._pairs:
            for o in (a, b):
                world._objs[o].obj.setTransform(fcl.Transform(P[k, o, :3, :3], P[k, o, :3, 3] / 1000.0))
            d = fcl.distance(world._objs[a].obj, world._objs[b].obj, fcl.DistanceRequest(), fcl.DistanceResult())
            if d * 1000.0 < world.clearance_mm:
                brute.add((world._objs[a].name, world._objs[b].name))
        assert brute == set(res.pairs[k])
    assert 0 < res.in_collision.sum() < len(Q)


def test_part_can_be_moved_and_replaced(robot, cell, scanner_down):
    box = trimesh.creation.box(PART_BOX)
    box.apply_translation((0.0, 0.0, PART_BOX[2] / 2.0))
    w = CollisionWorld(robot, cell, part_vertices_mm=box.vertices, part_faces=box.faces)
    q_in = _q_for_scanner(robot, cell, scanner_down(0.0, 0.0, 50.0))
    assert w.check_poses(q_in[None]).in_collision[0]
    T = cell.T_base_part.copy()
    T[1, 3] += 800.0  # part moved 800 mm to the side: the scanner is free; only the table is below
    w.set_part_pose(T)
    res = w.check_poses(q_in[None], all_pairs=True)
    assert ("scanner", "part") not in res.pairs[0]


def test_swept_sampling_catches_a_thin_plate_that_joint_steps_miss(robot, cell):
    """A 4 mm plate across the tool's way on a 30 deg turn of joint 1: checks every 2 deg of the
    largest joint (points travel 76 mm between them) miss it, the swept sampling does not."""
    from workbench.frames import make_pose

    q_a = np.radians([-15.0, 20.0, 10.0, 0.0, 60.0, 0.0])
    q_b = q_a + np.radians([30.0, 0, 0, 0, 0, 0])
    c = (robot.fk(q_a + np.radians([1.0, 0, 0, 0, 0, 0])) @ cell.T_flange_housing)[:3, 3]
    along = np.cross([0.0, 0.0, 1.0], c)
    along /= np.linalg.norm(along)  # the housing's direction of travel, between two 2 deg samples
    R = np.column_stack([[0.0, 0.0, 1.0], np.cross(along, [0.0, 0.0, 1.0]), along])
    plate = trimesh.creation.box((200.0, 200.0, 4.0))
    w = CollisionWorld(robot, cell.replace(table_size_mm=np.ones(3)), part_vertices_mm=plate.vertices,
                       part_faces=plate.faces, T_base_part=make_pose(R, c), clearance_mm=0.0)  # fmt: skip
    every_2_deg = q_a + np.linspace(0.0, 1.0, 16)[:, None] * (q_b - q_a)
    assert w.max_travel_mm(every_2_deg) > 60.0
    assert not w.check_poses(every_2_deg).in_collision.any()
    m = w.check_motion(q_a, q_b)
    assert m.in_collision and any("part" in p for p in m.pairs) and w.max_travel_mm(m.q) <= 4.0


def test_boxes_cell_needs_no_exempt_pairs(rng):
    """The 2.55 cell (links as boxes and cylinders) lists no allowed pairs: no pair of links within
    the clearance at home or zero, nor at sampled poses over the range the planner uses (joint 2
    from -55 deg, joint 3 within -80 .. +50 deg, |joint 5| <= 100 deg), except the arm reaching down
    onto its base; the flange does meet the wrist fork at the joint 5 limit. (With joint 2 at its
    -65 deg limit the elbow box can meet the bounding box of link_1.)"""
    from workbench.robot.cell import IRB6640_255_CELL_PATH, load_cell
    from workbench.robot.kinematics import RobotModel

    cell = load_cell(IRB6640_255_CELL_PATH)
    robot = RobotModel.from_cell(cell)
    assert cell.allowed_collisions == ()
    w = CollisionWorld(robot, cell.replace(table_size_mm=np.ones(3)))
    pairs = {frozenset(p) for p in w.checked_pairs}
    assert {frozenset(("link_2", "link_4")), frozenset(("link_4", "link_6"))} <= pairs
    assert not w.check_poses(np.stack([cell.q_home, np.zeros(6)])).in_collision.any()
    lo = np.radians([-170, -55, -80, -180, -100, -200])
    hi = np.radians([170, 85, 50, 180, 100, 200])
    res = w.check_poses(rng.uniform(lo, hi, (300, 6)), all_pairs=True)
    seen = {p for pp in res.pairs for p in pp if "table" not in p}
    assert seen <= {("base_link", f"link_{k}") for k in (4, 5, 6)} | {("base_link", t) for t in w.tool_objects}
    wrist = w.check_poses(np.radians([[0, 0, 0, 0, q5, 0] for q5 in (0, 60, 100, 120)]), all_pairs=True)
    assert wrist.in_collision.tolist() == [False, False, False, True]
    assert ("link_4", "link_6") in wrist.pairs[3]
