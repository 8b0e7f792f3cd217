"""Region division (workbench.plan.segment): the article's steps 1-3 and the region axes."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from scipy.sparse import csgraph
from scipy.spatial.transform import Rotation

from workbench.errors import PlanError
from workbench.frames import angle_between_deg
from workbench.params import ScanParams
from workbench.part import fixture_facets, part_from_arrays, refine
from workbench.plan.segment import (
    direction_angle_ok,
    farthest_normal_pair,
    merge_neighbours,
    segment,
    trim_region,
)

HYP = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def brute_max_angle(normals: np.ndarray) -> float:
    """O(n^2) over all pairs, with the well-conditioned angle 2 atan2(|a - b|, |a + b|)."""
    best = 0.0
    for start in range(0, len(normals), 256):
        chunk = normals[start : start + 256, None, :]
        diff = np.linalg.norm(chunk - normals[None], axis=2)
        add = np.linalg.norm(chunk + normals[None], axis=2)
        best = max(best, float(np.degrees(2.0 * np.arctan2(diff, add)).max()))
    return best


def check_segmentation(mesh, seg, theta_t, scan_all):
    """Every invariant the segmentation promises, computed independently."""
    m = mesh.facet_count
    excluded = np.zeros(m, bool) if scan_all else mesh.normals[:, 2] < -np.sin(np.radians(10.0))
    label = seg.label
    assert label.shape == (m,)
    # Exactly the excluded facets are -1; every other facet has one region id in 0..r-1.
    np.testing.assert_array_equal(label == -1, excluded)
    assert label.min() >= -1 and label.max(initial=-1) < seg.region_count
    assert seg.excluded == int(excluded.sum())
    r = seg.region_count
    sizes = np.bincount(label[label >= 0], minlength=r)
    assert (sizes > 0).all(), "a region is empty"
    assert seg.axes.shape == (r, 3) and seg.seeds.shape == (r,)
    np.testing.assert_allclose(np.linalg.norm(seg.axes, axis=1), 1.0, atol=1e-12)
    if (~excluded).any():
        ang = angle_between_deg(mesh.normals[~excluded], seg.axes[label[~excluded]])
        assert ang.max() <= theta_t + 1e-9
        assert seg.theta_max_deg == pytest.approx(brute_max_angle(mesh.normals[~excluded]), abs=1e-7)
    assert direction_angle_ok(mesh, seg, theta_t)
    for region in range(r):
        members = np.flatnonzero(label == region)
        n_comp, _ = csgraph.connected_components(mesh.adjacency[members][:, members], directed=False)
        assert n_comp == 1, f"region {region} is {n_comp} patches"
        s = (mesh.normals[members] * mesh.areas[members, None]).sum(axis=0)
        np.testing.assert_allclose(seg.axes[region], s / np.linalg.norm(s), atol=1e-9)
        assert np.isin(seg.seeds[region], np.flatnonzero(~excluded))
    # No two neighbouring regions are left that could merge within theta_T.
    adj = mesh.adjacency.tocoo()
    a, b = label[adj.row], label[adj.col]
    pairs = {(int(i), int(j)) for i, j in zip(a, b, strict=True) if 0 <= i < j}
    for i, j in pairs:
        union = np.flatnonzero((label == i) | (label == j))
        s = (mesh.normals[union] * mesh.areas[union, None]).sum(axis=0)
        assert angle_between_deg(mesh.normals[union], s / np.linalg.norm(s)).max() > theta_t - 1e-9, (i, j)
    assert 1 <= seg.rounds <= max(1, int((~excluded).sum())) or not (~excluded).any()


# ------------------------------------------------------------------------------- random meshes

rotations = st.tuples(*[st.floats(-1, 1)] * 4).filter(lambda q: np.linalg.norm(q) > 0.1)


@given(
    seed=st.integers(0, 100_000),
    n=st.integers(3, 12),
    amplitude=st.floats(5.0, 250.0),
    theta_t=st.floats(3.0, 60.0),
    width=st.floats(40.0, 300.0),
    quat=st.one_of(st.none(), rotations),
    scan_all=st.booleans(),
)
@HYP
def test_segmentation_invariants_on_random_heightfields(mk, seed, n, amplitude, theta_t, width, quat, scan_all):
    v, f = mk.heightfield(seed, n=n, amplitude=amplitude)
    if quat is not None:
        v = v @ Rotation.from_quat(np.array(quat) / np.linalg.norm(quat)).as_matrix().T
    mesh = refine(part_from_arrays(v, f, name="hf"), width)
    if not scan_all and fixture_facets(mesh.normals).all():
        with pytest.raises(PlanError, match="nothing to scan"):
            segment(mesh, theta_t, scan_all)
        return
    seg = segment(mesh, theta_t, scan_all)
    check_segmentation(mesh, seg, theta_t, scan_all)


@pytest.mark.parametrize("name", ["airfoil", "rotary", "freeform"])
@pytest.mark.parametrize("theta_t", [10.0, 30.0, 45.0])
def test_segmentation_invariants_on_benchmark_parts(bench_parts, name, theta_t):
    mesh = refine(bench_parts[name], 100.0)
    check_segmentation(mesh, segment(mesh, theta_t), theta_t, False)


def test_segmentation_invariants_on_rotated_benchmark_with_fixture(bench_parts):
    part = bench_parts["rotary"]
    R = Rotation.from_euler("xyz", [100.0, 20.0, 5.0], degrees=True).as_matrix()
    mesh = refine(part_from_arrays(part.vertices @ R.T, part.faces, name="tilted"), 100.0)
    seg = segment(mesh, 30.0)
    assert seg.excluded > 0
    check_segmentation(mesh, seg, 30.0, False)
    seg_all = segment(mesh, 30.0, scan_all=True)
    assert seg_all.excluded == 0 and (seg_all.label >= 0).all()
    check_segmentation(mesh, seg_all, 30.0, True)


# ------------------------------------------------------------------------------ hand-made cases


def _roof_mesh(mk, half_angle_deg: float, n: int = 6):
    x = np.linspace(-100.0, 100.0, 2 * n + 1)
    y = np.linspace(0.0, 100.0, n + 1)
    xx, yy = np.meshgrid(x, y, indexing="ij")
    zz = 200.0 - np.abs(xx) * np.tan(np.radians(half_angle_deg))
    v = np.stack([xx, yy, zz], axis=-1).reshape(-1, 3)
    return v, mk.grid_faces(len(x), len(y))


def test_flat_plate_is_one_region_with_axis_up(mk):
    mesh = refine(part_from_arrays(*mk.flat_grid(6, 300.0), name="plate"), 100.0)
    seg = segment(mesh, 30.0)
    assert seg.region_count == 1 and seg.rounds == 1
    np.testing.assert_allclose(seg.axes[0], [0, 0, 1], atol=1e-15)
    assert seg.theta_max_deg == pytest.approx(0.0, abs=1e-9)


def test_steep_roof_splits_into_its_two_planes(mk):
    # Slopes at +-40 deg: theta_max = 80 >= 2 * 30, the seeds sit on the two planes and neither
    # plane's normals are within 2 theta_T of the other seed: exactly one region per plane.
    mesh = refine(part_from_arrays(*_roof_mesh(mk, 40.0), name="roof"), 100.0)
    seg = segment(mesh, 30.0)
    assert seg.theta_max_deg == pytest.approx(80.0, abs=1e-9)
    assert seg.region_count == 2
    left = mesh.triangles.mean(axis=1)[:, 0] < 0
    assert len(np.unique(seg.label[left])) == 1 and len(np.unique(seg.label[~left])) == 1
    assert seg.label[left][0] != seg.label[~left][0]
    s, c = np.sin(np.radians(40.0)), np.cos(np.radians(40.0))
    np.testing.assert_allclose(seg.axes[seg.label[left][0]], [-s, 0, c], atol=1e-12)
    np.testing.assert_allclose(seg.axes[seg.label[~left][0]], [s, 0, c], atol=1e-12)


def test_shallow_roof_is_one_region(mk):
    # Slopes at +-20 deg: theta_max = 40 < 60, one region, axis straight up (equal areas).
    mesh = refine(part_from_arrays(*_roof_mesh(mk, 20.0), name="roof"), 100.0)
    seg = segment(mesh, 30.0)
    assert seg.region_count == 1 and seg.rounds == 1
    np.testing.assert_allclose(seg.axes[0], [0, 0, 1], atol=1e-12)


def test_roof_with_small_theta_t(mk):
    # Slopes at +-20 deg with theta_T = 15: the mean of both planes is 20 deg off each facet, so the
    # step-3 trim must leave every facet of a region within 15 deg: two regions again.
    mesh = refine(part_from_arrays(*_roof_mesh(mk, 20.0), name="roof"), 100.0)
    seg = segment(mesh, 15.0)
    check_segmentation(mesh, seg, 15.0, False)
    assert seg.region_count == 2


def test_merge_joins_neighbours_within_theta_t_only(mk):
    v, f = mk.flat_grid(8, 400.0)
    plate = refine(part_from_arrays(v, f, name="plate"), 100.0)
    x = plate.vertices[plate.faces].mean(axis=1)[:, 0]
    label = np.digitize(x, [100.0, 200.0, 300.0])  # four strips of one flat plate
    seeds = np.array([int(np.flatnonzero(label == r)[0]) for r in range(4)])
    merged, axes, kept_seeds, absorbed = merge_neighbours(plate, label, seeds, 30.0)
    assert absorbed == 3 and (merged == 0).all()
    np.testing.assert_allclose(axes, [[0.0, 0.0, 1.0]], atol=1e-12)
    assert kept_seeds[0] in seeds
    # Two planes 60 deg apart stay two regions at theta_T = 25 deg (the union's mean is 30 deg off).
    roof = refine(part_from_arrays(*_roof_mesh(mk, 30.0, 8), name="roof"), 100.0)
    side = (roof.normals[:, 0] > 0).astype(np.int64)
    seeds = np.array([int(np.flatnonzero(side == r)[0]) for r in range(2)])
    merged, axes, _, absorbed = merge_neighbours(roof, side, seeds, 25.0)
    assert absorbed == 0 and len(axes) == 2
    np.testing.assert_array_equal(merged, side)


def test_trim_region_direct(mk):
    mesh = refine(part_from_arrays(*mk.heightfield(5, n=10, amplitude=150.0), name="hf"), 100.0)
    facets = np.arange(mesh.facet_count)
    seed = int(np.argmax(mesh.normals[:, 2]))
    kept, axis = trim_region(mesh, facets, seed, 12.0)
    assert 1 <= len(kept) <= len(facets) and np.isin(kept, facets).all()
    assert angle_between_deg(mesh.normals[kept], axis).max() <= 12.0 + 1e-9
    n_comp, _ = csgraph.connected_components(mesh.adjacency[kept][:, kept], directed=False)
    assert n_comp == 1
    s = (mesh.normals[kept] * mesh.areas[kept, None]).sum(axis=0)
    np.testing.assert_allclose(axis, s / np.linalg.norm(s), atol=1e-12)


# --------------------------------------------------------------------------- farthest normal pair

unit_vectors = st.tuples(*[st.floats(-1, 1, allow_subnormal=False)] * 3).filter(
    lambda p: np.linalg.norm(p) > 1e-3
)


#: The k-d tree search compares chord lengths near 2 (|-n_a - n_b|), so two normals closer than this
#: (deg; found by hypothesis: 6.8e-6 deg apart) may read as one direction; planning angles are degrees.
CHORD_RESOLUTION_DEG = 1e-4


@given(vectors=st.lists(unit_vectors, min_size=1, max_size=60), dup=st.integers(0, 3))
@example(vectors=[(0.0, 1.0, 0.0), (0.0, 1.0, 1.192092896e-07)], dup=0)
@settings(max_examples=40, deadline=None)
def test_farthest_normal_pair_equals_brute_force(vectors, dup):
    n = np.array(vectors, dtype=float)
    n = np.repeat(n, dup + 1, axis=0) if dup else n
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    i, j, angle = farthest_normal_pair(n)
    best = brute_max_angle(n)
    assert angle == pytest.approx(best, abs=1e-9 if best > CHORD_RESOLUTION_DEG else CHORD_RESOLUTION_DEG)
    assert angle_between_deg(n[i], n[j]) == pytest.approx(angle, abs=1e-12)


@given(seed=st.integers(0, 100_000), k=st.integers(2, 400), cap=st.floats(0.05, 5.0))
@settings(max_examples=30, deadline=None)
def test_farthest_normal_pair_on_caps(seed, k, cap):
    rng = np.random.default_rng(seed)
    n = rng.normal(size=(k, 3))
    n[:, 2] = np.abs(n[:, 2]) * cap + 0.1  # a cap around +z, like a surface seen from above
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    _, _, angle = farthest_normal_pair(n)
    assert angle == pytest.approx(brute_max_angle(n), abs=1e-9)


def test_farthest_normal_pair_small_cases():
    assert farthest_normal_pair(np.array([[0.0, 0, 1]])) == (0, 0, 0.0)
    i, j, a = farthest_normal_pair(np.array([[0.0, 0, 1], [0, 0, -1]]))
    assert {i, j} == {0, 1} and a == pytest.approx(180.0)
    i, j, a = farthest_normal_pair(np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0], [0.6, 0, -0.8]]))
    assert a == pytest.approx(np.degrees(np.arccos(-0.8)), abs=1e-9) and {i, j} == {0, 3}


# ----------------------------------------------------------------------------------- termination


@pytest.mark.parametrize("scan_all", [True, False])
def test_random_normals_soup_terminates(scan_all):
    rng = np.random.default_rng(7)
    tri = rng.normal(size=(300, 3, 3)) * 10.0 + 100.0 * rng.uniform(0, 30, (300, 1, 3))
    part = part_from_arrays(tri.reshape(-1, 3), np.arange(900).reshape(-1, 3), name="soup")
    mesh = refine(part, 1000.0)
    assert mesh.adjacency.nnz == 0
    seg = segment(mesh, 30.0, scan_all)
    check_segmentation(mesh, seg, 30.0, scan_all)
    # No facet shares an edge: every region is one facet, one per scannable facet.
    assert seg.region_count == mesh.facet_count - seg.excluded


@pytest.mark.parametrize("theta_t", [30.0, 5.0])
def test_closed_sphere_scan_all_terminates(theta_t):
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=150.0)
    mesh = refine(part_from_arrays(sphere.vertices, sphere.faces, name="ball"), 1000.0)
    seg = segment(mesh, theta_t, scan_all=True)
    check_segmentation(mesh, seg, theta_t, True)
    assert seg.theta_max_deg > 179.0
    assert seg.region_count >= 4  # no cap of half-angle theta_T holds a sphere


def test_tiny_theta_t_terminates(mk):
    mesh = refine(part_from_arrays(*mk.heightfield(3, n=8, amplitude=100.0), name="hf"), 1000.0)
    seg = segment(mesh, 1.0)
    check_segmentation(mesh, seg, 1.0, False)
    assert seg.region_count > 10


# ------------------------------------------------------------------------------ benchmark counts


@pytest.mark.parametrize(
    "name, theta_max", [("airfoil", 53.4), ("rotary", 100.3), ("freeform", 95.7)]
)
def test_benchmark_theta_max(bench_plans, name, theta_max):
    assert bench_plans[name].segmentation.theta_max_deg == pytest.approx(theta_max, abs=0.05)


def test_benchmark_counts_with_defaults(bench_plans):
    assert bench_plans["airfoil"].params == ScanParams()
    airfoil = bench_plans["airfoil"]
    assert airfoil.segmentation.region_count == 1
    assert len(airfoil.layers.layers) == 2
    assert airfoil.layers.depth_spread_mm[0] == pytest.approx(124.0, abs=3.0)
    # The counts the README states (the article: 6 and 3; our merge of neighbours makes the rotary 2).
    assert bench_plans["rotary"].segmentation.region_count == 2
    assert bench_plans["freeform"].segmentation.region_count == 3
    for plan in bench_plans.values():
        assert plan.segmentation.excluded == 0  # patches seen from above
        assert not fixture_facets(plan.mesh.normals).any()


def test_seeds_do_not_depend_on_where_the_part_stands(bench_parts):
    part = bench_parts["rotary"]
    moved = part_from_arrays(part.vertices + [0.0, 500.0, 0.0], part.faces, name="moved")
    a, b = refine(part, 100.0), refine(moved, 100.0)
    # Same facets, same normals up to round-off (1e-14): the geometry has not changed.
    assert np.abs(a.normals - b.normals).max() < 1e-13
    sa, sb = segment(a, 30.0), segment(b, 30.0)
    np.testing.assert_array_equal(sa.seeds, sb.seeds)
    np.testing.assert_array_equal(sa.label, sb.label)


def _reference_pair(n: np.ndarray) -> tuple[int, int, float]:
    """The tie rule of farthest_normal_pair by brute force over all rows: the smallest row whose
    nearest -normal is within 1e-9 of the best, then its smallest partner within 1e-9."""
    gap = np.linalg.norm(n[:, None, :] + n[None, :, :], axis=2)  # |a + b| = distance from -a to b
    best = gap.min()
    i = int(np.flatnonzero(gap.min(axis=1) <= best + 1e-9).min())
    j = int(np.flatnonzero(gap[i] <= best + 1e-9).min())
    i, j = min(i, j), max(i, j)
    return i, j, float(angle_between_deg(n[i], n[j]))


@given(seed=st.integers(0, 100_000), k=st.integers(2, 12), opposite=st.booleans())
@settings(max_examples=40, deadline=None)
def test_farthest_normal_pair_distinct_and_opposite_classes(seed, k, opposite):
    """Repeated normals (a flat face), exact negations (opposite walls), round-off copies: the pair
    found over the distinct normals (with the opposite map) is the one the all-rows rule picks."""
    from workbench.frames import distinct_rows

    rng = np.random.default_rng(seed)
    base = rng.normal(size=(k, 3))
    base /= np.linalg.norm(base, axis=1, keepdims=True)
    if opposite:
        base = np.vstack([base, -base[: max(1, k // 2)]])
    rows = base[rng.integers(0, len(base), 60)]
    rows[::7] *= 1 + 1e-16 * rng.integers(1, 4, len(rows[::7]))[:, None]  # copies off by round-off
    distinct, classes = distinct_rows(rows)
    keys = {r.tobytes(): c for c, r in enumerate(distinct)}
    opposites = np.array([keys.get((-r).tobytes(), -1) for r in distinct])
    expected = _reference_pair(rows)
    assert farthest_normal_pair(rows) == expected
    assert farthest_normal_pair(rows, classes, opposites) == expected


def test_refined_mesh_normal_classes():
    box = trimesh.creation.box(extents=(100.0, 80.0, 60.0))
    mesh = refine(part_from_arrays(box.vertices, box.faces, name="box"), 40.0)
    distinct, classes = mesh.normal_classes
    np.testing.assert_array_equal(distinct[classes], mesh.normals)
    assert len(np.unique(distinct + 0.0, axis=0)) == 6  # a box: six face normals (and signed zeros)
    assert len(distinct) < mesh.facet_count / 4
    opposite = mesh.opposite_classes
    has = opposite >= 0
    assert has.any()
    assert (distinct[opposite[has]].tobytes() == (-distinct[has]).tobytes())
    keys = {r.tobytes() for r in distinct}
    assert all(((-r).tobytes() in keys) == h for r, h in zip(distinct, has, strict=True))


def test_angle_between_deg_same_bits_as_numpy_cross():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(20_000, 3))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    a[5] = 0.0
    for b in (a[7], a[::-1], a[:1]):
        cross = np.linalg.norm(np.cross(a, b), axis=-1)
        dot = np.sum(a * b, axis=-1)
        reference = np.where((cross == 0) & (dot == 0), 180.0, np.degrees(np.arctan2(cross, dot)))
        np.testing.assert_array_equal(angle_between_deg(a, b), reference)


def test_induced_subgraph_equals_scipy_slicing(bench_parts):
    """The neighbour-table subgraph has exactly the edges of adjacency[members][:, members]."""
    from workbench.plan.segment import induced_subgraph

    mesh = refine(bench_parts["freeform"], 100.0)
    rng = np.random.default_rng(0)
    for fraction in (0.01, 0.3, 1.0):
        members = np.sort(rng.choice(mesh.facet_count, max(1, int(fraction * mesh.facet_count)), replace=False))
        got = induced_subgraph(mesh, members)
        want = mesh.adjacency[members][:, members]
        assert got.shape == want.shape and (got != want.astype(np.float64)).nnz == 0
