"""Hull and minimum-area rectangle (workbench.plan.rectangles), and the layer frames built on them."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull
from shapely.geometry import MultiPoint

from workbench.plan.rectangles import convex_hull_2d, fit_layer, min_area_rectangle, plane_basis

HYP = settings(max_examples=40, deadline=None)


def brute_min_rectangle_area(points: np.ndarray) -> float:
    """Freeman-Shapira by brute force: try every hull edge direction against every point."""
    hull = points[ConvexHull(points).vertices]
    best = np.inf
    for k in range(len(hull)):
        e = hull[(k + 1) % len(hull)] - hull[k]
        length = np.linalg.norm(e)
        if length == 0:
            continue
        d = e / length
        n = np.array([-d[1], d[0]])
        a, b = points @ d, points @ n
        best = min(best, (a.max() - a.min()) * (b.max() - b.min()))
    return float(best)


def contains(rect, points, tol):
    d = rect.long_dir
    n = np.array([-d[1], d[0]])
    q = points - rect.centre
    return bool((np.abs(q @ d) <= rect.length_mm / 2 + tol).all() and (np.abs(q @ n) <= rect.width_mm / 2 + tol).all())


def _hull_ok(points):
    try:
        ConvexHull(points)
    except Exception:
        return False
    return True


point_sets = st.builds(
    lambda seed, k, sx, sy, kind: _make_points(seed, k, sx, sy, kind),
    st.integers(0, 100_000),
    st.integers(3, 120),
    st.floats(0.01, 1000.0),
    st.floats(0.01, 1000.0),
    st.sampled_from(["normal", "uniform", "grid", "circle", "rotated-rect"]),
)


def _make_points(seed, k, sx, sy, kind):
    rng = np.random.default_rng(seed)
    if kind == "normal":
        p = rng.normal(size=(k, 2)) * [sx, sy]
    elif kind == "uniform":
        p = rng.uniform(-1, 1, (k, 2)) * [sx, sy]
    elif kind == "grid":  # many collinear hull points and exact ties
        p = rng.integers(0, 7, (k, 2)).astype(float) * [sx / 7, sy / 7]
    elif kind == "circle":
        t = rng.uniform(0, 2 * np.pi, k)
        p = np.stack([np.cos(t), np.sin(t)], 1) * [sx, sy]
    else:
        c, s = np.cos(seed), np.sin(seed)
        p = rng.uniform(0, 1, (k, 2)) * [sx, sy] @ np.array([[c, -s], [s, c]])
    return p


@given(points=point_sets)
@HYP
def test_min_area_rectangle_matches_brute_force_and_shapely(points):
    if not _hull_ok(points):
        return
    rect = min_area_rectangle(points)
    scale = float(np.ptp(points, axis=0).max())
    brute = brute_min_rectangle_area(points)
    assert rect.area_mm2 == pytest.approx(brute, rel=1e-9, abs=1e-12 * scale**2)
    shapely_area = MultiPoint([tuple(p) for p in points]).minimum_rotated_rectangle.area
    assert rect.area_mm2 == pytest.approx(shapely_area, rel=1e-9, abs=1e-12 * scale**2)
    assert contains(rect, points, tol=1e-9 * scale)
    assert rect.length_mm >= rect.width_mm >= 0
    assert np.linalg.norm(rect.long_dir) == pytest.approx(1.0, abs=1e-12)
    # The corners are a rectangle of those sides, and its area is what it reports.
    c = rect.corners
    assert np.linalg.norm(c[1] - c[0]) == pytest.approx(rect.length_mm, abs=1e-9 * scale)
    assert np.linalg.norm(c[3] - c[0]) == pytest.approx(rect.width_mm, abs=1e-9 * scale)
    assert abs(np.dot(c[1] - c[0], c[3] - c[0])) <= 1e-9 * scale**2
    # Counter-clockwise corners (positive shoelace area).
    x, y = c[:, 0], c[:, 1]
    shoelace = 0.5 * (np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    assert shoelace == pytest.approx(rect.area_mm2, rel=1e-9, abs=1e-12 * scale**2)


@given(points=point_sets, shift=st.tuples(st.floats(-1e4, 1e4), st.floats(-1e4, 1e4)), angle=st.floats(0, 6.3))
@settings(max_examples=25, deadline=None)
def test_min_area_rectangle_is_rigid_invariant(points, shift, angle):
    if not _hull_ok(points):
        return
    c, s = np.cos(angle), np.sin(angle)
    moved = points @ np.array([[c, -s], [s, c]]).T + np.array(shift)
    a, b = min_area_rectangle(points), min_area_rectangle(moved)
    scale = float(np.ptp(points, axis=0).max())
    assert b.area_mm2 == pytest.approx(a.area_mm2, rel=1e-7, abs=1e-9 * scale**2)


def test_axis_aligned_rectangle_exact():
    p = np.array([[0.0, 0], [300, 0], [300, 100], [0, 100], [150, 50], [10, 90]])
    rect = min_area_rectangle(p)
    assert rect.length_mm == pytest.approx(300.0) and rect.width_mm == pytest.approx(100.0)
    np.testing.assert_allclose(rect.centre, [150.0, 50.0], atol=1e-12)
    assert abs(rect.long_dir[0]) == pytest.approx(1.0)


def test_tall_rectangle_long_side_is_reported():
    p = np.array([[0.0, 0], [20, 0], [20, 200], [0, 200]])
    rect = min_area_rectangle(p)
    assert rect.length_mm == pytest.approx(200.0) and rect.width_mm == pytest.approx(20.0)
    assert abs(rect.long_dir[1]) == pytest.approx(1.0)


def test_diamond_beats_axis_aligned_box():
    # A square rotated by 45 deg: the bounding box has twice its area.
    p = np.array([[1.0, 0], [0, 1], [-1, 0], [0, -1]])
    rect = min_area_rectangle(p)
    assert rect.area_mm2 == pytest.approx(2.0)
    assert rect.length_mm == pytest.approx(np.sqrt(2)) and rect.width_mm == pytest.approx(np.sqrt(2))


@pytest.mark.parametrize(
    "points, length",
    [
        (np.array([[0.0, 0], [1, 1], [2, 2], [3, 3]]), 3 * np.sqrt(2)),  # collinear
        (np.array([[0.0, 0], [5, 0], [2, 0], [5, 0]]), 5.0),  # collinear with a repeat
        (np.array([[7.0, -3]] * 5), 0.0),  # one point, repeated
        (np.array([[7.0, -3]]), 0.0),  # a single point
        (np.array([[0.0, 0], [0, 4]]), 4.0),  # two points
    ],
)
def test_degenerate_inputs_do_not_crash(points, length):
    rect = min_area_rectangle(points)
    assert rect.width_mm == 0.0
    assert rect.length_mm == pytest.approx(length)
    assert np.linalg.norm(rect.long_dir) == pytest.approx(1.0)
    assert contains(rect, points, tol=1e-9)
    hull = convex_hull_2d(points)
    assert 1 <= len(hull) <= 2 or len(points) < 3


def test_convex_hull_is_counter_clockwise_and_contains_points():
    rng = np.random.default_rng(2)
    p = rng.normal(size=(200, 2))
    hull = convex_hull_2d(p)
    edges = np.roll(hull, -1, axis=0) - hull
    cross = edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1] - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
    assert (cross > 0).all()
    for a, e in zip(hull, edges, strict=True):
        assert ((p - a) @ np.array([-e[1], e[0]]) >= -1e-12).all()


# ----------------------------------------------------------------------------------- layer frames


@pytest.mark.parametrize("name", ["airfoil", "rotary", "freeform"])
def test_layer_frames_of_benchmark_plans(bench_plans, name):
    plan = bench_plans[name]
    assert len(plan.frames) == len(plan.layers.layers)
    for frame, layer in zip(plan.frames, plan.layers.layers, strict=True):
        assert frame.layer is layer
        axis = layer.axis
        basis = frame.basis
        np.testing.assert_allclose(basis @ basis.T, np.eye(2), atol=1e-12)
        np.testing.assert_allclose(np.cross(basis[0], basis[1]), axis, atol=1e-12)
        # O_j on the axis line at the window's middle height.
        assert frame.origin @ axis == pytest.approx(layer.mid_height_mm, abs=1e-9)
        # The rectangle holds every projected piece vertex; its corners lie on Pi_j.
        uv = layer.triangles.reshape(-1, 3) @ basis.T
        # The rectangle the lines are laid in holds them all too; min_rect is the true minimum.
        assert contains(frame.rect, uv, tol=1e-6) and contains(frame.min_rect, uv, tol=1e-6)
        assert frame.min_rect.area_mm2 == pytest.approx(
            MultiPoint([tuple(q) for q in uv]).minimum_rotated_rectangle.area, rel=1e-7
        )
        assert frame.rect.area_mm2 >= frame.min_rect.area_mm2 * (1 - 1e-9)
        np.testing.assert_allclose(frame.corners_mm @ axis, layer.mid_height_mm, atol=1e-9)
        # Scanner pose (eq. 20): Z = -axis, Y along the long side, X across, right-handed.
        R = frame.R_part_scanner
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(R[:, 2], -axis, atol=1e-12)
        np.testing.assert_allclose(R[:, 1], frame.rect.long_dir @ basis, atol=1e-12)
        np.testing.assert_allclose(np.cross(R[:, 0], R[:, 1]), R[:, 2], atol=1e-12)


@given(axis=st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda a: np.linalg.norm(a) > 0.1))
@settings(max_examples=30, deadline=None)
def test_plane_basis_is_right_handed(axis):
    a = np.array(axis) / np.linalg.norm(axis)
    b = plane_basis(a)
    np.testing.assert_allclose(b @ b.T, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(b @ a, 0.0, atol=1e-12)
    np.testing.assert_allclose(np.cross(b[0], b[1]), a, atol=1e-12)


def test_fit_layer_is_deterministic(bench_plans):
    layer = bench_plans["freeform"].layers.layers[0]
    frame = fit_layer(layer)
    again = fit_layer(layer)
    np.testing.assert_array_equal(frame.rect.centre, again.rect.centre)
    assert frame.rect.length_mm == again.rect.length_mm


def _lattice_and_random_sets(seed: int) -> list[np.ndarray]:
    """Point sets with the ties machined parts give (lattices, rotated lattices, thin strips) and without."""
    rng = np.random.default_rng(seed)
    sets = []
    for k in range(60):
        n = int(rng.integers(3, 200))
        if k % 4 == 0:
            points = rng.integers(0, 6, size=(n, 2)).astype(float)
        elif k % 4 == 1:
            turn = rng.random() * 6.28
            rot = np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]])
            points = (rng.integers(0, 8, size=(n, 2)) * 0.37) @ rot.T + rng.random(2) * 100
        elif k % 4 == 2:
            points = rng.random((n, 2)) * [100.0, 1e-3]
        else:
            points = rng.normal(size=(n, 2)) * 40
        sets.append(points)
    sets.append(np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]))  # collinear: a segment
    return sets


def test_hull_vertices_are_qhulls():
    """Qhull run without ConvexHull's other outputs gives ConvexHull's vertices, in its order."""
    from workbench.plan.rectangles import _hull_vertices

    for points in _lattice_and_random_sets(1)[:-1]:
        assert np.array_equal(_hull_vertices(points), ConvexHull(points).vertices)


def test_rectangles_in_one_pass_equal_one_at_a_time():
    """The batched rectangles (fit_layers' pass) are min_area_rectangle's of each hull, bit for bit."""
    from workbench.plan.rectangles import _hull_rectangles

    hulls = [convex_hull_2d(convex_hull_2d(points)) for points in _lattice_and_random_sets(2)]
    for hull, got in zip(hulls, _hull_rectangles(hulls), strict=True):
        want = min_area_rectangle(hull)
        assert np.array_equal(got.centre, want.centre) and np.array_equal(got.long_dir, want.long_dir)
        assert (got.length_mm, got.width_mm) == (want.length_mm, want.width_mm)


def test_large_hulls_drop_inside_points_before_the_repeats():
    """From ``_SORT_AFTER_FROM`` points the inside points go before the repeats: the same points, in the same
    order, reach Qhull as repeats first, then the inside points (each kept at its first occurrence)."""
    from workbench.plan import rectangles as r

    def repeats_first(points):
        _, first = np.unique(points.view(np.complex128).ravel(), return_index=True)
        kept = points[np.sort(first)]
        keep = r._hull_candidates(kept) if len(kept) >= r._INSIDE_FROM else None
        kept = kept if keep is None else kept[keep]
        return kept[r._hull_vertices(kept)]

    rng = np.random.default_rng(5)
    grid = rng.integers(0, 40, size=(20_000, 2)).astype(float)  # repeats, ties at the extremes
    shared = rng.normal(size=(4_000, 2))[rng.integers(0, 4_000, 30_000)]  # a mesh's shared corners
    few = np.repeat(rng.normal(size=(900, 2)), 12, axis=0)  # fewer distinct points than _INSIDE_FROM
    square = np.concatenate([rng.random((15_000, 2)), [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]] * 3])
    for points in (grid, shared, few, square, rng.normal(size=(12_000, 2))):
        assert len(points) >= r._SORT_AFTER_FROM
        assert np.array_equal(convex_hull_2d(points), repeats_first(points))
