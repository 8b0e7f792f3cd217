"""Direct transits: the straight move between layers where it keeps the clearance from the part."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from test_ordering import _brute_force  # every permutation and variant (the ordering tests')

from workbench.plan import clearance
from workbench.plan.clearance import _marked_cells, part_clearance
from workbench.plan.ordering import (
    DIRECT,
    LIFT,
    SKIP,
    held_karp,
    heuristic_steps,
    order_layers,
    ordering_problem,
    pair_transits,
    transit_costs,
)
from workbench.plan.path import transit_polyline

C = 20.0  # clearance, mm


@pytest.fixture(scope="module")
def box():
    """A 100 x 100 x 50 mm block on z = 0 and its obstacle test (safe height 70 mm)."""
    mesh = trimesh.creation.box(extents=(100.0, 100.0, 50.0))
    mesh.apply_translation((0.0, 0.0, 25.0))
    return mesh, part_clearance(mesh.vertices, mesh.faces, C), 50.0 + C


def _length(points):
    return float(np.linalg.norm(np.diff(np.array(points), axis=0), axis=1).sum())


def _sampled_distance(mesh, a, b, n=401):
    """Smallest distance (mm) of n points along a -> b to the mesh surface, inside counted as 0."""
    pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
    _, dist, _ = trimesh.proximity.closest_point(mesh, pts)
    return float(np.where(mesh.contains(pts), 0.0, dist).min())


def test_a_free_move_goes_direct_and_a_blocked_one_via_the_safe_height(box):
    mesh, obstacle, safe_z = box
    side = np.array([-1.0, 0.0, 0.0])  # a view from -x: retracts go further to -x
    p, q = np.array([-80.0, -40.0, 20.0]), np.array([-80.0, 40.0, 20.0])  # both 50 mm off the -x face
    free = transit_polyline(p, side, q, side, C, safe_z, obstacle)
    assert len(free) == 2  # retract, approach: straight
    np.testing.assert_allclose(free[0], p + C * side)
    np.testing.assert_allclose(free[1], q + C * side)
    # Across the block to a view from +x: the straight move runs through it.
    q_far = np.array([80.0, 0.0, 20.0])
    blocked = transit_polyline(p, side, q_far, -side, C, safe_z, obstacle)
    assert len(blocked) == 4
    assert blocked[1][2] == blocked[2][2] == safe_z
    # Without a part every move below the safe height rises (today's rule).
    assert len(transit_polyline(p, side, q, side, C, safe_z, None)) == 4
    cost = transit_costs(p[None], side, q_far[None], -side, C, safe_z, obstacle)[0, 0]
    assert cost == pytest.approx(2 * C + _length(blocked), rel=1e-12)
    # The same axis and a free move between the viewpoints: straight there, no retract and approach.
    length, how = pair_transits(p, side, q, side, C, safe_z, obstacle)
    assert how[0] == SKIP and length[0] == pytest.approx(np.linalg.norm(q - p), rel=1e-12)
    assert transit_costs(p[None], side, q[None], side, C, safe_z, obstacle)[0, 0] == length[0]
    # ... the straight move between the retract points when the axes differ.
    tilted = np.array([-0.8, 0.0, 0.6])
    length, how = pair_transits(p, side, q, tilted, C, safe_z, obstacle)
    r_p, r_q = p + C * side, q + C * tilted
    assert how[0] == DIRECT and length[0] == pytest.approx(2 * C + np.linalg.norm(r_q - r_p), rel=1e-12)
    assert pair_transits(p, side, q, side, C, safe_z, None)[1][0] == LIFT


def test_free_is_never_optimistic_and_decides_clear_cases(box):
    mesh, obstacle, _ = box
    rng = np.random.default_rng(4)
    a = rng.uniform(-130, 130, (150, 3)) + [0, 0, 25]
    b = rng.uniform(-130, 130, (150, 3)) + [0, 0, 25]
    outside = ~mesh.contains(a) & ~mesh.contains(b)
    a, b = a[outside], b[outside]
    free = obstacle.free(a, b)
    dist = np.array([_sampled_distance(mesh, x, y) for x, y in zip(a, b, strict=True)])
    assert (dist[free] >= C - 1e-9).all()  # a free segment keeps the clearance everywhere
    clear = dist >= C + obstacle.slack_mm + 2.0
    assert free[clear].all()  # ... and a clearly free one is found free
    assert free.any() and (~free).any()


def _random_solid(kind, size, seed):
    """A small watertight mesh: a box, a cylinder, an icosphere or a thin slab, turned at random."""
    rng = np.random.default_rng(seed)
    if kind == "box":
        mesh = trimesh.creation.box(extents=rng.uniform(0.2, 1.0, 3) * size)
    elif kind == "cylinder":
        mesh = trimesh.creation.cylinder(radius=0.3 * size, height=size, sections=12)
    elif kind == "sphere":
        mesh = trimesh.creation.icosphere(subdivisions=1, radius=0.5 * size)
    else:  # a thin slab cut in long slivers (a fan of one corner)
        mesh = trimesh.creation.box(extents=(size, 0.6 * size, 0.02 * size))
    mesh.apply_transform(trimesh.transformations.random_rotation_matrix(rng.random(3)))
    return mesh


@settings(max_examples=12, deadline=None)
@given(
    kind=st.sampled_from(["box", "cylinder", "sphere", "slab"]),
    size=st.floats(20.0, 200.0),
    clearance_mm=st.floats(5.0, 60.0),
    proxy=st.booleans(),
    seed=st.integers(0, 10_000),
)
def test_free_never_passes_closer_than_the_clearance(kind, size, clearance_mm, proxy, seed):
    """Property: a segment called free keeps the clearance at every one of 301 points along it
    (trimesh's own distance, inside the solid counted as 0), with the proxy and with the convex
    bounds alone."""
    mesh = _random_solid(kind, size, seed)
    rng = np.random.default_rng(seed + 1)
    reach = size + 2.0 * clearance_mm
    a, b = rng.uniform(-reach, reach, (40, 3)), rng.uniform(-reach, reach, (40, 3))
    b[:10] = a[:10] + rng.normal(0.0, 0.3 * size, (10, 3))  # short moves too
    with pytest.MonkeyPatch.context() as mp:  # no piece budget: no proxy, the convex bounds alone
        mp.setattr(clearance, "MAX_PIECES", clearance.MAX_PIECES if proxy else 0)
        obstacle = part_clearance(mesh.vertices, mesh.faces, clearance_mm)
        free = obstacle.free(a, b)
        assert proxy or obstacle.pitch_mm is None  # (a proxy over its piece budget is left out too)
    for x, y in zip(a[free], b[free], strict=True):
        assert _sampled_distance(mesh, x, y, n=301) >= clearance_mm - 1e-9


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), pitch=st.floats(0.5, 20.0), sliver=st.booleans())
def test_the_marked_cells_hold_every_point_of_every_triangle(seed, pitch, sliver):
    """Property: every point of a triangle (corners, edges, inside) lies in a marked cell, slivers too."""
    rng = np.random.default_rng(seed)
    tri = rng.uniform(-60.0, 60.0, (6, 3, 3))
    if sliver:  # the third corner close to the first edge
        tri[:, 2] = tri[:, 0] + rng.uniform(0.0, 1.0, (6, 1)) * (tri[:, 1] - tri[:, 0]) + rng.normal(0, 0.05, (6, 3))
    origin = tri.reshape(-1, 3).min(axis=0)
    cells = {tuple(c) for c in _marked_cells(tri, origin, pitch).tolist()}
    w = rng.dirichlet(np.ones(3), 400)
    w[:30] = np.eye(3)[rng.integers(0, 3, 30)]  # corners
    w[30:60, 2] = 0.0  # an edge
    w[30:60, :2] = rng.dirichlet(np.ones(2), 30)
    points = np.einsum("pk,mkd->mpd", w, tri).reshape(-1, 3)
    for cell in np.floor((points - origin) / pitch).astype(np.int64).tolist():
        assert tuple(cell) in cells


@settings(max_examples=10, deadline=None)
@given(kind=st.sampled_from(["box", "cylinder", "sphere", "slab"]), size=st.floats(20.0, 200.0),
       clearance_mm=st.floats(5.0, 160.0), seed=st.integers(0, 10_000))  # fmt: skip
def test_the_coarse_tree_decides_as_the_fine_tree(kind, size, clearance_mm, seed):
    """Property: the proxy's answers (clear, blocked) with the coarse tree's bounds first are those
    of the fine tree alone, at points near and far, for pieces short and long."""
    mesh = _random_solid(kind, size, seed)
    obstacle = part_clearance(mesh.vertices, mesh.faces, clearance_mm)
    proxy = obstacle._proxy
    rng = np.random.default_rng(seed + 2)
    x = rng.uniform(-1.0, 1.0, (2000, 3)) * (size + 3.0 * clearance_mm)
    half = rng.choice([0.0, 0.5, 2.0, 10.0, 100.0], 2000) * rng.random(2000)
    clear, near = clearance._proxy_test(proxy, x, half, clearance_mm)
    h = proxy.pitch_mm
    d, _ = proxy.tree.query(x)
    below = h * np.sqrt(3.0) / 2.0 + 1e-6
    assert np.array_equal(clear, d - below >= clearance_mm + half)
    assert np.array_equal(near, d - below < clearance_mm - 1e-6)
    assert 0.0 < proxy.coarse_slack_mm <= clearance.COARSE_BLOCK * h * np.sqrt(3.0) / 2.0 + 1e-6


def _plain_bisection(obstacle, a, b):
    """The segment test without its shortcuts (the fine tree alone, blocked only where the upper
    bound is below c or at the finest piece): the reference of ``PartClearance.free``."""
    lo, hi, dop = obstacle._convex
    proxy, c = obstacle._proxy, obstacle.clearance_mm
    h = proxy.pitch_mm
    below, above = h * np.sqrt(3.0) / 2.0 + 1e-6, 2.5 * np.sqrt(3.0) * h
    ok = np.ones(len(a), dtype=bool)
    for i in range(len(a)):
        pieces = [(0.0, 1.0)]
        while pieces and ok[i]:
            t0, t1 = pieces.pop()
            half = 0.5 * (t1 - t0) * np.linalg.norm(b[i] - a[i])
            x = a[i] + 0.5 * (t0 + t1) * (b[i] - a[i])
            bound = max(np.linalg.norm(np.maximum(np.maximum(lo - x, x - hi), 0.0)),
                        (clearance._dop_projections(x[None]) - dop).max())  # fmt: skip
            if bound >= c + half:
                continue
            d, _ = proxy.tree.query(x)
            if d - below >= c + half:
                continue
            if d + above < c or half <= 0.5 * h:
                ok[i] = False
            pieces += [(t0, 0.5 * (t0 + t1)), (0.5 * (t0 + t1), t1)]
    return ok


@settings(max_examples=6, deadline=None)
@given(kind=st.sampled_from(["box", "cylinder", "sphere", "slab"]), size=st.floats(20.0, 150.0),
       clearance_mm=st.floats(5.0, 60.0), seed=st.integers(0, 10_000))  # fmt: skip
def test_free_answers_as_the_plain_bisection(kind, size, clearance_mm, seed):
    """Property: ``free`` (coarse tree first, stopping where no piece can clear) answers as the plain
    bisection, on segments passing near the clearance and far from it."""
    mesh = _random_solid(kind, size, seed)
    obstacle = part_clearance(mesh.vertices, mesh.faces, clearance_mm)
    rng = np.random.default_rng(seed + 3)
    points, facet = trimesh.sample.sample_surface(mesh, 60, seed=seed)
    a = points + mesh.face_normals[facet] * (clearance_mm + rng.uniform(-0.3, 1.0, (60, 1)) * clearance_mm)
    b = np.roll(a, 1, axis=0)
    b[:20] = a[:20] + rng.normal(0.0, 0.3 * size, (20, 3))
    free = obstacle.free(a, b)
    assert obstacle.pitch_mm is not None
    assert free.tolist() == _plain_bisection(obstacle, a, b).tolist()


def test_free_answers_repeated_and_asked_segments_as_each_alone(box):
    """A call holding the same segment several times, and segments asked before, answers each as a
    fresh test of it alone does (each distinct segment is tested once)."""
    mesh, _, _ = box
    rng = np.random.default_rng(5)
    a = rng.uniform(-90.0, 90.0, (12, 3)) + [0.0, 0.0, 40.0]
    b = rng.uniform(-90.0, 90.0, (12, 3)) + [0.0, 0.0, 40.0]
    alone = [bool(part_clearance(mesh.vertices, mesh.faces, C).free(a[i : i + 1], b[i : i + 1])[0]) for i in range(12)]
    assert any(alone) and not all(alone)
    obstacle = part_clearance(mesh.vertices, mesh.faces, C)
    assert obstacle.free(a[:5], b[:5]).tolist() == alone[:5]
    rows = np.array([3, 7, 3, 11, 0, 7, 7, 9, 1])
    assert obstacle.free(a[rows], b[rows]).tolist() == [alone[i] for i in rows]


def test_big_meshes_go_without_the_proxy_and_stay_conservative(box, monkeypatch):
    mesh, _, _ = box
    monkeypatch.setattr(clearance, "MAX_PIECES", 0)
    obstacle = part_clearance(mesh.vertices, mesh.faces, C)
    side = np.array([-80.0, 0.0, 25.0])
    # beside the block: the box bound decides; across it: blocked; no proxy is built either way
    free = obstacle.free(np.array([side + [0, -60, 0], side]), np.array([side + [0, 60, 0], -side]))
    assert free.tolist() == [True, False]
    assert obstacle.pitch_mm is None and obstacle.slack_mm is None


def test_transit_costs_are_the_polyline_lengths(box):
    _, obstacle, safe_z = box
    rng = np.random.default_rng(1)
    a = rng.uniform(-120, 120, (12, 3)) + [0, 0, 40]
    b = rng.uniform(-120, 120, (10, 3)) + [0, 0, 40]
    axis_a, axis_b = np.array([0.0, -0.6, 0.8]), np.array([0.6, 0.0, 0.8])
    got = transit_costs(a, axis_a, b, axis_b, C, safe_z, obstacle)
    direct = 0
    for i, j in itertools.product(range(len(a)), range(len(b))):
        points = transit_polyline(a[i], axis_a, b[j], axis_b, C, safe_z, obstacle)
        assert got[i, j] == pytest.approx(2 * C + _length(points), rel=1e-12)
        direct += len(points) == 2
    assert 0 < direct < got.size  # both kinds of move occur


def _layers_around(box, n, seed):
    """n layers seen from the four sides and the top of the block: corners (n, 4, 3), axes, lines."""
    rng = np.random.default_rng(seed)
    sides = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], dtype=float)
    axes = sides[rng.integers(0, 5, n)]
    centre = np.array([0.0, 0.0, 25.0]) + axes * [90, 90, 60] + rng.uniform(-15, 15, (n, 3))
    corners = centre[:, None, :] + rng.uniform(-25, 25, (n, 4, 3)) * (1 - np.abs(axes))[:, None, :]
    return corners, axes, rng.integers(1, 5, n)


@pytest.mark.parametrize("seed, n", [(0, 3), (1, 4), (2, 4)])
def test_ordering_with_direct_moves_against_brute_force(box, seed, n):
    _, obstacle, safe_z = box
    corners, axes, n_lines = _layers_around(box, n, seed)
    problem = ordering_problem(corners, axes, n_lines, C, safe_z, obstacle)
    assert len(problem.direct_keys) > 0
    # With 4n <= 17 corners every pair is a candidate: the problem is the exact transit matrix.
    pts = corners.reshape(-1, 3)
    point_axes = np.repeat(axes, 4, axis=0)
    matrix = transit_costs(pts, point_axes, pts, point_axes, C, safe_z, obstacle)
    ids = np.arange(4 * n)
    other = ids[:, None] // 4 != ids[None, :] // 4
    cost = problem.cost(ids[:, None], ids[None, :])
    np.testing.assert_allclose(cost[other], matrix[other], rtol=1e-12)
    best = _brute_force(problem)
    assert problem.tour_cost(*held_karp(problem)) == pytest.approx(best, rel=1e-12)
    order, variants = order_layers(corners, axes, n_lines, C, safe_z, obstacle)
    assert problem.tour_cost(order, variants) == pytest.approx(best, rel=1e-12)
    heuristic = problem.tour_cost(*heuristic_steps(problem)[-1][1:])
    assert heuristic == pytest.approx(best, rel=1e-9) or heuristic > best


def test_heuristic_prices_direct_moves_in_every_step(box):
    _, obstacle, safe_z = box
    corners, axes, n_lines = _layers_around(box, 60, 7)
    with_part = ordering_problem(corners, axes, n_lines, C, safe_z, obstacle)
    without = ordering_problem(corners, axes, n_lines, C, safe_z)
    steps = heuristic_steps(with_part)
    costs = [with_part.tour_cost(order, variants) for _, order, variants in steps]
    assert all(b <= a + 1e-6 for a, b in itertools.pairwise(costs[1:]))  # never longer after the construction
    for _, order, _ in steps:
        assert sorted(order.tolist()) == list(range(60))
    # The tour that knows the free moves is shorter than the one that rises every time.
    plain = without.tour_cost(*heuristic_steps(without)[-1][1:])
    assert costs[-1] < plain


def test_layers_of_one_axis_run_straight_from_scan_to_scan(box):
    """Two one-line layers of one view beside the block: the move between them goes straight from
    viewpoint to viewpoint (no retract and approach), and the ordering takes the shortest such move."""
    from workbench.plan.ordering import variant_corners

    _, obstacle, safe_z = box
    side = np.array([-1.0, 0.0, 0.0])
    corners = np.array([[[-80.0, y0, 10.0], [-80.0, y0 + 30, 10.0], [-80.0, y0, 30.0], [-80.0, y0 + 30, 30.0]]
                        for y0 in (-45.0, 15.0)])  # fmt: skip
    axes = np.array([side, side])
    order, variants = order_layers(corners, axes, np.array([1, 1]), C, safe_z, obstacle)
    costs = transit_costs(corners.reshape(-1, 3), np.repeat(axes, 4, axis=0), corners.reshape(-1, 3),
                          np.repeat(axes, 4, axis=0), C, safe_z, obstacle)  # fmt: skip
    assert costs[1, 4] == pytest.approx(np.linalg.norm(corners[1, 0] - corners[0, 1]))  # straight, no 2 c
    (_, xa), (eb, _) = variant_corners(1)[variants[0]], variant_corners(1)[variants[1]]
    got = costs[4 * order[0] + xa, 4 * order[1] + eb]
    assert got == pytest.approx(min(costs[:4, 4:].min(), costs[4:, :4].min())) and got < 2 * C
