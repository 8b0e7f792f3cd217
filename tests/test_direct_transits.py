"""Direct transits: the straight move between layers where it keeps the clearance from the part."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import trimesh

from workbench.plan.clearance import part_clearance
from workbench.plan.ordering import (
    held_karp,
    heuristic_steps,
    order_layers,
    ordering_problem,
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
    for a, axis_a, b, axis_b, points in ((p, side, q, side, free), (p, side, q_far, -side, blocked)):
        cost = transit_costs(a[None], axis_a, b[None], axis_b, C, safe_z, obstacle)[0, 0]
        assert cost == pytest.approx(2 * C + _length(points), rel=1e-12)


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


def _brute_force(problem):
    n = problem.n
    combos = np.array(list(itertools.product(range(4), repeat=n)))
    best = np.inf
    for perm in itertools.permutations(range(n)):
        perm = np.array(perm)
        x = problem.exit_[perm[:-1], combos[:, :-1]]
        e = problem.entry[perm[1:], combos[:, 1:]]
        best = min(best, float(problem.cost(x, e).sum(axis=1).min()))
    return best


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
