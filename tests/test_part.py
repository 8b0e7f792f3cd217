"""Part input (workbench.part): loading, units, errors, cleaning, winding, refinement, topology."""

from __future__ import annotations

import math
import struct
from collections import deque

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.sparse import csgraph

from workbench.errors import PartError
from workbench.frames import angle_between_deg
from workbench.part import (
    edge_topology,
    face_adjacency,
    fix_winding,
    fixture_facets,
    load_part,
    neighbourhood_rings,
    part_from_arrays,
    part_from_bytes,
    refine,
    subdivide_to_edge,
)
from workbench.plan.pipeline import plan_part

HYP = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def file_triangles(part, triangles: np.ndarray) -> np.ndarray:
    """(m, 3, 3) the file's ``triangles`` (m0, 3, 3) as the Part holds them: the rows its facets came
    from (``Part.source_facet``), each turned to start at the same corner (the winding kept)."""
    file_tri = np.asarray(triangles, dtype=float)[part.source_facet]
    part_tri = part.vertices[part.faces]
    turns = np.stack([np.roll(file_tri, -k, axis=1) for k in range(3)])  # (3, m, 3, 3)
    best = np.argmin(np.abs(turns - part_tri[None]).reshape(3, len(part_tri), -1).max(axis=2), axis=0)
    return turns[best, np.arange(len(part_tri))]


# ------------------------------------------------------------------------------------------ loading


def test_binary_and_ascii_stl_load_the_same(tmp_path, mk, bench_meshes):
    v, f = bench_meshes["freeform"]
    tri32 = v[f].astype(np.float32)
    (tmp_path / "bin.stl").write_bytes(mk.binary_stl(tri32))
    (tmp_path / "asc.stl").write_bytes(mk.ascii_stl(tri32))
    a = load_part(tmp_path / "bin.stl")
    b = load_part(tmp_path / "asc.stl")
    assert a.facet_count == b.facet_count == len(f)
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.faces, b.faces)
    assert a.key == b.key
    # Both are the file's triangles (in canonical order); shared vertices merged (grid: (49 x 41) vertices).
    np.testing.assert_array_equal(a.vertices[a.faces], file_triangles(a, tri32))
    assert sorted(a.source_facet.tolist()) == list(range(len(f)))
    assert len(a.vertices) == 49 * 41
    assert a.report.components == 1 and a.report.winding_flipped == 0


def _obj_text(v: np.ndarray, f: np.ndarray) -> bytes:
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in v.tolist()]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f.tolist()]
    return ("\n".join(lines) + "\n").encode()


def _ply_text(v: np.ndarray, f: np.ndarray) -> bytes:
    head = [
        "ply",
        "format ascii 1.0",
        f"element vertex {len(v)}",
        "property double x",
        "property double y",
        "property double z",
        f"element face {len(f)}",
        "property list uchar int vertex_indices",
        "end_header",
    ]
    body = [f"{x!r} {y!r} {z!r}" for x, y, z in v.tolist()] + [f"3 {a} {b} {c}" for a, b, c in f.tolist()]
    return ("\n".join(head + body) + "\n").encode()


@pytest.mark.parametrize("suffix", [".obj", ".ply", ".OBJ"])
def test_obj_and_ply_load(tmp_path, mk, suffix):
    v, f = mk.heightfield(7, n=8)
    writer = _ply_text if suffix.lower() == ".ply" else _obj_text
    path = tmp_path / f"patch{suffix}"
    path.write_bytes(writer(v, f))
    part = load_part(path)
    assert part.facet_count == len(f)
    assert len(part.vertices) == len(v)
    np.testing.assert_allclose(part.vertices[part.faces], file_triangles(part, v[f]), atol=1e-9, rtol=0)
    assert part.area_mm2 == pytest.approx(mk.tri_areas(v[f]).sum(), rel=1e-12)
    assert part.name == "patch"


def test_binary_ply_from_trimesh_loads(tmp_path, mk):
    v, f = mk.heightfield(8, n=6)
    path = tmp_path / "p.ply"
    trimesh.Trimesh(v, f, process=False).export(path)
    part = load_part(path)
    np.testing.assert_allclose(part.vertices[part.faces], file_triangles(part, v[f]), atol=1e-9)


# -------------------------------------------------------------------------------------- units/scale

SQUARE_V = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
SQUARE_F = np.array([[0, 1, 2], [0, 2, 3]])


@pytest.mark.parametrize(
    "units, area", [("mm", 1.0), ("in", 645.16), ("m", 1.0e6)]
)
def test_units_scale_area(units, area):
    square = part_from_arrays(SQUARE_V, SQUARE_F, name="sq", units=units)
    assert square.area_mm2 == pytest.approx(area, rel=1e-12)
    triangle = part_from_arrays(SQUARE_V, SQUARE_F[:1], name="tri", units=units)
    assert triangle.area_mm2 == pytest.approx(area / 2, rel=1e-12)
    assert square.units == units


def test_units_through_file(tmp_path, mk):
    (tmp_path / "sq.stl").write_bytes(mk.binary_stl(SQUARE_V[SQUARE_F]))
    inch = load_part(tmp_path / "sq.stl", units="in")
    assert inch.area_mm2 == pytest.approx(645.16, rel=1e-9)
    np.testing.assert_allclose(inch.extents_mm, [25.4, 25.4, 0.0])
    metre = load_part(tmp_path / "sq.stl", units="m", scale=0.5)
    assert metre.area_mm2 == pytest.approx(0.25e6, rel=1e-9)


@given(scale=st.floats(1e-3, 1e3), units=st.sampled_from(["mm", "in", "m"]))
@HYP
def test_scale_factor(scale, units):
    mm = {"mm": 1.0, "in": 25.4, "m": 1000.0}[units]
    base = part_from_arrays(SQUARE_V, SQUARE_F, name="sq")
    part = part_from_arrays(SQUARE_V, SQUARE_F, name="sq", units=units, scale=scale)
    np.testing.assert_allclose(part.vertices, base.vertices * mm * scale, rtol=1e-12)
    assert part.area_mm2 == pytest.approx((mm * scale) ** 2, rel=1e-9)
    assert part.scale == scale


@pytest.mark.parametrize("units", ["ft", "MM", "", "inch"])
def test_unknown_units_is_part_error(units):
    with pytest.raises(PartError, match="unit"):
        part_from_arrays(SQUARE_V, SQUARE_F, name="sq", units=units)


@pytest.mark.parametrize("scale", [0.0, -1.0, math.nan, math.inf, "2"])
def test_bad_scale_is_part_error(scale):
    with pytest.raises(PartError, match="scale"):
        part_from_arrays(SQUARE_V, SQUARE_F, name="sq", scale=scale)


# ------------------------------------------------------------------------------------------- errors


def _nan_stl(mk, value):
    tri = SQUARE_V[SQUARE_F].astype(np.float32)
    tri[1, 2, 0] = value
    return mk.binary_stl(tri)


@pytest.mark.parametrize(
    "case, match",
    [
        ("missing", "not found"),
        ("folder", "folder"),
        ("zero", "0 bytes"),
        ("header_only", "no facets"),
        ("header_count_lies", "no facets"),
        ("ascii_empty", "no facets"),
        ("garbage", "no facets|could not be read"),
        ("nan_stl", "NaN or infinite"),
        ("inf_stl", "NaN or infinite"),
        ("nan_obj", "NaN or infinite"),
        ("degenerate", "degenerate"),
        ("suffix_step", "names no FILE_SCHEMA"),
        ("suffix_none", "unsupported file type"),
        ("ply_garbage", "could not be read"),
        ("obj_bad_index", "could not be read|do not exist"),
    ],
)
def test_load_errors_are_part_errors_with_a_message(tmp_path, mk, case, match):
    rng = np.random.default_rng(3)
    files = {
        "zero": ("p.stl", b""),
        "header_only": ("p.stl", b"\0" * 80 + struct.pack("<I", 0)),
        "header_count_lies": ("p.stl", b"\0" * 80 + struct.pack("<I", 7)),
        "ascii_empty": ("p.stl", b"solid nothing\nendsolid nothing\n"),
        "garbage": ("p.stl", rng.bytes(777)),
        "nan_stl": ("p.stl", _nan_stl(mk, np.nan)),
        "inf_stl": ("p.stl", _nan_stl(mk, np.inf)),
        "nan_obj": ("p.obj", b"v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"),
        "degenerate": (
            "p.stl",
            mk.binary_stl(np.array([[[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 0, 0], [0, 0, 0], [1, 1, 0]]], float)),
        ),
        "suffix_step": ("p.step", b"ISO-10303-21;"),  # a STEP header and nothing else
        "suffix_none": ("part", mk.binary_stl(SQUARE_V[SQUARE_F])),
        "ply_garbage": ("p.ply", rng.bytes(300)),
        "obj_bad_index": ("p.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n"),
    }
    if case == "missing":
        path = tmp_path / "nowhere" / "p.stl"
    elif case == "folder":
        path = tmp_path / "a_folder.stl"
        path.mkdir()
    else:
        name, data = files[case]
        path = tmp_path / name
        path.write_bytes(data)
    with pytest.raises(PartError, match=match) as info:
        load_part(path)
    message = str(info.value)
    assert path.name in message  # says which file
    assert len(message) > 25  # and something about it


def test_all_degenerate_arrays_message_counts_them():
    v = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]])
    with pytest.raises(PartError, match=r"dropping 2 degenerate"):
        part_from_arrays(v, np.array([[0, 1, 2], [1, 2, 3]]), name="line")


@pytest.mark.parametrize(
    "vertices, faces, match",
    [
        (np.zeros((3, 2)), np.array([[0, 1, 2]]), "expected"),
        (np.eye(3), np.array([[0, 1, 2, 0]]), "expected"),
        (np.eye(3), np.zeros((0, 3), int), "no facets"),
        (np.eye(3), np.array([[0, 1, 3]]), "do not exist"),
        (np.eye(3), np.array([[0, 1, -1]]), "do not exist"),
        (np.array([[0, 0, np.inf], [1, 0, 0], [0, 1, 0]]), np.array([[0, 1, 2]]), "NaN"),
    ],
)
def test_bad_arrays_are_part_errors(vertices, faces, match):
    with pytest.raises(PartError, match=match):
        part_from_arrays(vertices, faces, name="arr")


@given(data=st.binary(min_size=0, max_size=1500), file_type=st.sampled_from(["stl", "obj", "ply", "off"]))
@settings(max_examples=40, deadline=None)
def test_garbage_bytes_never_raise_another_exception(data, file_type):
    try:
        part = part_from_bytes(data, file_type, name="fuzz")
    except PartError as exc:
        assert str(exc)
    else:  # a lucky parse must still be a clean part
        assert part.facet_count > 0
        assert np.isfinite(part.vertices).all()


@given(cut=st.integers(1, 2000))
@settings(max_examples=25, deadline=None)
def test_truncated_stl_never_raises_another_exception(mk, cut):
    v, f = mk.heightfield(1, n=6)
    data = mk.binary_stl(v[f])
    for blob in (data[:cut], mk.ascii_stl(v[f])[: cut * 3]):
        try:
            part_from_bytes(blob, "stl", name="cut")
        except PartError:
            pass


# ----------------------------------------------------------------------------------------- cleaning


def test_degenerate_and_duplicate_facets_dropped_and_counted(mk):
    v, f = mk.heightfield(11, n=5)
    n_v, n_f = len(v), len(f)
    extra_v = np.vstack([v, v[f[3]], [[0.0, 0.0, 500.0], [10.0, 10.0, 500.0], [20.0, 20.0, 500.0]]])
    copies = np.arange(n_v, n_v + 3)  # coordinates of facet 3, as separate vertices
    line = np.arange(n_v + 3, n_v + 6)  # three collinear points
    degenerate = np.array(
        [line, line[[0, 2, 1]], [line[0], line[1], line[1]], [f[0, 0], f[0, 0], f[0, 1]], [f[1, 2], f[1, 2], f[1, 2]]]
    )
    duplicates = np.array([f[0], f[5], f[5][::-1], copies, f[7][[1, 2, 0]]])
    faces = np.vstack([f, degenerate, duplicates])
    rng = np.random.default_rng(0)
    faces = faces[rng.permutation(len(faces))]
    part = part_from_arrays(extra_v, faces, name="dirty")
    r = part.report
    assert r.input_facets == n_f + 5 + 5
    assert r.degenerate_dropped == 5
    assert r.duplicate_dropped == 5
    assert part.facet_count == n_f
    assert part.area_mm2 == pytest.approx(mk.tri_areas(v[f]).sum(), rel=1e-12)
    assert any("degenerate" in w for w in r.warnings) and any("duplicate" in w for w in r.warnings)
    # The unused collinear vertices are gone; the copies merged into the grid's.
    assert len(part.vertices) == n_v
    assert r.components == 1


def test_clean_part_reports_nothing(bench_parts):
    r = bench_parts["airfoil"].report
    assert (r.degenerate_dropped, r.duplicate_dropped, r.winding_flipped, r.nonmanifold_edges) == (0, 0, 0, 0)
    assert not r.watertight and r.open_edges > 0


# ------------------------------------------------------------------------------------------ winding


def _outward_ok(part, centre) -> np.ndarray:
    tri = part.vertices[part.faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return np.einsum("ij,ij->i", n, tri.mean(axis=1) - centre) > 0


@given(
    flips=st.sets(st.integers(0, 11)),
    shift=st.tuples(*[st.floats(-500, 500)] * 3),
    size=st.floats(1.0, 400.0),
)
@HYP
def test_cube_with_flipped_faces_comes_out_watertight_and_outward(mk, flips, shift, size):
    v, f = mk.cube(size)
    v = v + np.array(shift)
    f = f.copy()
    idx = np.array(sorted(flips), dtype=int)
    f[idx] = f[idx][:, ::-1]
    part = part_from_arrays(v, f, name="cube")
    assert part.report.watertight
    assert part.report.open_edges == 0 and part.report.nonmanifold_edges == 0
    assert mk.signed_volume(part.vertices, part.faces) == pytest.approx(size**3, rel=1e-6)
    assert _outward_ok(part, v.mean(axis=0)).all()
    assert part.report.winding_flipped == len(flips)
    assert trimesh.Trimesh(part.vertices, part.faces, process=False).is_winding_consistent


@given(seed=st.integers(0, 10_000), frac=st.floats(0.0, 0.45))
@HYP
def test_open_patch_takes_the_majority_winding(mk, seed, frac):
    v, f = mk.heightfield(seed, n=6)
    rng = np.random.default_rng(seed)
    k = int(frac * len(f))
    minority = rng.choice(len(f), size=k, replace=False)
    bad = f.copy()
    bad[minority] = bad[minority][:, ::-1]
    # Minority flipped: all back up. Majority flipped (complement): all consistently down.
    for faces, up, flipped in ((bad, True, k), (bad[:, ::-1], False, k)):
        part = part_from_arrays(v, faces, name="patch")
        n = mk.tri_normals(part.vertices[part.faces])
        assert (n[:, 2] > 0).all() if up else (n[:, 2] < 0).all()
        assert part.report.winding_flipped == flipped
        assert part.facet_count == len(f)


def test_each_patch_keeps_its_own_majority(mk):
    v1, f1 = mk.heightfield(2, n=4)
    v2 = v1 + [1000.0, 0, 0]
    f = np.vstack([f1, f1 + len(v1)])
    f[[0, 5, 9]] = f[[0, 5, 9]][:, ::-1]  # patch 1: 3 of 32 flipped
    second = len(f1) + np.arange(20)
    f[second] = f[second][:, ::-1]  # patch 2: 20 of 32 flipped
    part = part_from_arrays(np.vstack([v1, v2]), f, name="two")
    n = mk.tri_normals(part.vertices[part.faces])
    left = part.vertices[part.faces][:, 0, 0] < 500
    assert (n[left, 2] > 0).all() and (n[~left, 2] < 0).all()
    assert part.report.winding_flipped == 3 + 12
    assert part.report.components == 2


def test_fix_winding_direct_on_inside_out_cube(mk):
    v, f = mk.cube(10.0)
    faces, flipped, orientable = fix_winding(f[:, ::-1].copy(), v)
    assert orientable and flipped == 12
    assert mk.signed_volume(v, faces) == pytest.approx(1000.0)


def test_triangle_soup_is_reported():
    rng = np.random.default_rng(4)
    tri = rng.uniform(0, 10, (20, 3, 3)) + 50.0 * np.arange(20)[:, None, None]
    part = part_from_arrays(tri.reshape(-1, 3), np.arange(60).reshape(-1, 3), name="soup")
    assert part.report.components == 20
    assert part.report.open_edges == 60
    assert any("soup" in w for w in part.report.warnings)


def test_units_warning_for_tiny_part():
    part = part_from_arrays(SQUARE_V * 0.1, SQUARE_F, name="tiny")
    assert any("units" in w for w in part.report.warnings)


def test_fixture_facets_threshold():
    s = math.sin(math.radians(10.0))
    z = np.array([-1.0, -s - 1e-9, -s + 1e-9, 0.0, 1.0])
    normals = np.stack([np.sqrt(1 - z**2), np.zeros(5), z], axis=1)
    np.testing.assert_array_equal(fixture_facets(normals), [True, True, False, False, False])


# --------------------------------------------------------------------------------------- refinement


def _euler(vertices_used: int, faces: np.ndarray) -> int:
    topo = edge_topology(faces)
    return vertices_used - len(topo.edges) + len(faces)


def _boundary_length(vertices, faces) -> float:
    topo = edge_topology(faces)
    e = topo.edges[topo.counts == 1]
    return float(np.linalg.norm(vertices[e[:, 0]] - vertices[e[:, 1]], axis=1).sum())


def _check_refinement(mk, part, width):
    mesh = refine(part, width)
    topo = edge_topology(mesh.faces)
    lengths = np.linalg.norm(mesh.vertices[topo.edges[:, 0]] - mesh.vertices[topo.edges[:, 1]], axis=1)
    assert lengths.max() < width
    # Conforming: manifold stays manifold, closed stays closed, no T-junctions (Euler, boundary).
    before = edge_topology(part.faces)
    assert topo.counts.max() <= max(2, int(before.counts.max()))
    if part.report.watertight:
        assert (topo.counts == 2).all()
    assert np.count_nonzero(topo.counts == 1) >= np.count_nonzero(before.counts == 1)
    assert _boundary_length(mesh.vertices, mesh.faces) == pytest.approx(
        _boundary_length(part.vertices, part.faces), rel=1e-9, abs=1e-9
    )
    used = len(np.unique(mesh.faces))
    assert _euler(used, mesh.faces) == _euler(len(np.unique(part.faces)), part.faces)
    # Area, per parent and in total; normals equal their parent's; pieces inside the parent.
    parent_area = mk.tri_areas(part.vertices[part.faces])
    sums = np.bincount(mesh.parent, weights=mesh.areas, minlength=part.facet_count)
    np.testing.assert_allclose(sums, parent_area, rtol=1e-9)
    assert mesh.areas.sum() == pytest.approx(part.area_mm2, rel=1e-12)
    parent_normal = mk.tri_normals(part.vertices[part.faces])[mesh.parent]
    assert angle_between_deg(mesh.normals, parent_normal).max() < 1e-6
    ptri = part.vertices[part.faces][mesh.parent]
    centroid = mesh.triangles.mean(axis=1)
    e1, e2, d = ptri[:, 1] - ptri[:, 0], ptri[:, 2] - ptri[:, 0], centroid - ptri[:, 0]
    gram = np.stack([np.einsum("ij,ij->i", e1, e1), np.einsum("ij,ij->i", e1, e2), np.einsum("ij,ij->i", e2, e2)], 1)
    rhs = np.stack([np.einsum("ij,ij->i", d, e1), np.einsum("ij,ij->i", d, e2)], 1)
    det = gram[:, 0] * gram[:, 2] - gram[:, 1] ** 2
    b1 = (rhs[:, 0] * gram[:, 2] - rhs[:, 1] * gram[:, 1]) / det
    b2 = (rhs[:, 1] * gram[:, 0] - rhs[:, 0] * gram[:, 1]) / det
    assert (b1 > -1e-9).all() and (b2 > -1e-9).all() and (b1 + b2 < 1 + 1e-9).all()
    # Adjacency stays intact: the same number of connected patches.
    n_before, _ = csgraph.connected_components(face_adjacency(part.faces), directed=False)
    n_after, _ = csgraph.connected_components(mesh.adjacency, directed=False)
    assert n_after == n_before
    assert mesh.max_edge_mm == width
    return mesh


@pytest.mark.parametrize("width", [150.0, 37.0, 9.5])
def test_refine_closed_cube(mk, width):
    part = part_from_arrays(*mk.cube(300.0), name="cube")
    mesh = _check_refinement(mk, part, width)
    assert mk.signed_volume(mesh.vertices, mesh.faces) == pytest.approx(300.0**3, rel=1e-9)


def test_refine_icosphere_stays_watertight(mk):
    sphere = trimesh.creation.icosphere(subdivisions=1, radius=200.0)
    part = part_from_arrays(sphere.vertices, sphere.faces, name="ball")
    assert part.report.watertight
    mesh = _check_refinement(mk, part, 33.0)
    assert mesh.rounds >= 2


def test_refine_skinny_triangles(mk):
    # A fan of slivers: long thin triangles are the hard case for midpoint subdivision.
    angles = np.linspace(0, np.radians(20.0), 21)
    v = np.vstack([[0.0, 0, 0], np.stack([500 * np.cos(angles), 500 * np.sin(angles), np.zeros(21)], 1)])
    f = np.stack([np.zeros(20, int), np.arange(1, 21), np.arange(2, 22)], 1)
    _check_refinement(mk, part_from_arrays(v, f, name="fan"), 40.0)


@given(seed=st.integers(0, 10_000), width=st.floats(8.0, 120.0))
@settings(max_examples=25, deadline=None)
def test_refine_random_heightfields(mk, seed, width):
    part = part_from_arrays(*mk.heightfield(seed, n=5), name="hf")
    _check_refinement(mk, part, width)


def test_refine_benchmark_part_small_width(mk, bench_parts):
    _check_refinement(mk, bench_parts["rotary"], 12.0)


def test_no_refinement_needed_keeps_the_mesh(bench_parts):
    part = bench_parts["airfoil"]
    mesh = refine(part, 100.0)
    assert mesh.rounds == 0 and mesh.facet_count == part.facet_count
    np.testing.assert_array_equal(mesh.parent, np.arange(part.facet_count))


def test_refinement_too_fine_is_a_part_error():
    with pytest.raises(PartError, match="scan width"):
        refine(part_from_arrays(SQUARE_V, SQUARE_F, name="sq", units="m"), 0.05)


def test_subdivide_edge_split_into_exact_halves():
    v = np.array([[0.0, 0, 0], [10, 0, 0], [5, 1, 0]])  # only the 10 mm edge is too long
    verts, faces, parent, rounds = subdivide_to_edge(v, np.array([[0, 1, 2]]), 6.0)
    assert rounds == 1 and len(faces) == 2 and (parent == 0).all()
    assert any(np.allclose(p, [5.0, 0, 0]) for p in verts)


# ----------------------------------------------------------------------------------------- topology


def _bfs_rings(faces: np.ndarray, seed: int, order: int) -> list[set[int]]:
    """Independent reference: facets sharing two vertices are neighbours; plain BFS."""
    by_edge: dict[tuple[int, int], list[int]] = {}
    for k, (a, b, c) in enumerate(faces.tolist()):
        for e in ((a, b), (b, c), (c, a)):
            by_edge.setdefault(tuple(sorted(e)), []).append(k)
    nbr: dict[int, set[int]] = {k: set() for k in range(len(faces))}
    for fs in by_edge.values():
        for x in fs:
            nbr[x].update(y for y in fs if y != x)
    dist = {seed: 0}
    queue = deque([seed])
    while queue:
        x = queue.popleft()
        for y in nbr[x]:
            if y not in dist:
                dist[y] = dist[x] + 1
                queue.append(y)
    return [{k for k, d in dist.items() if d == r} for r in range(order + 1)]


@pytest.mark.parametrize("which", ["abc", "acd"])
def test_rings_on_a_triangulated_grid_are_honeycomb_shells(mk, which):
    # Every cell cut on the same diagonal: the facet graph is a honeycomb, whose k-th shell has 3k
    # facets (and 1 + 3k(k+1)/2 facets lie within k steps), as long as it does not reach the border.
    n = 21
    _, faces = mk.flat_grid(n)
    cells = (n - 1) // 2 * n + (n - 1) // 2  # the middle cell
    seed = cells if which == "abc" else cells + n * n
    order = 6
    rings = neighbourhood_rings(face_adjacency(faces), seed, order)
    assert len(rings) == order + 1
    assert [len(r) for r in rings] == [1] + [3 * k for k in range(1, order + 1)]
    assert rings[0].tolist() == [seed]
    flat = np.concatenate(rings)
    assert len(flat) == len(set(flat.tolist())) == 1 + 3 * order * (order + 1) // 2  # disjoint
    reference = _bfs_rings(faces, seed, order)
    assert [set(r.tolist()) for r in rings] == reference


def test_rings_on_a_hexagon_fan():
    faces = np.array([[0, 1 + k, 1 + (k + 1) % 6] for k in range(6)])
    rings = neighbourhood_rings(face_adjacency(faces), 0, 5)
    assert [len(r) for r in rings] == [1, 2, 2, 1, 0, 0]
    assert set(rings[1].tolist()) == {1, 5} and set(rings[2].tolist()) == {2, 4} and rings[3].tolist() == [3]


@given(seed=st.integers(0, 10_000), order=st.integers(0, 6))
@settings(max_examples=30, deadline=None)
def test_rings_match_bfs_on_refined_heightfields(mk, seed, order):
    part = part_from_arrays(*mk.heightfield(seed, n=4), name="hf")
    mesh = refine(part, 60.0)
    start = seed % mesh.facet_count
    rings = neighbourhood_rings(mesh.adjacency, start, order)
    got = [set(r.tolist()) for r in rings]
    assert got == _bfs_rings(np.asarray(mesh.faces), start, order)
    flat = np.concatenate(rings)
    assert len(flat) == len(np.unique(flat))


def test_face_adjacency_on_grid(mk):
    _, faces = mk.flat_grid(5)
    adj = face_adjacency(faces)
    assert (adj != adj.T).nnz == 0
    deg = np.asarray(adj.sum(axis=1)).ravel()
    topo = edge_topology(faces)
    assert adj.nnz == 2 * int(np.count_nonzero(topo.counts == 2))
    assert deg.max() == 3 and deg.min() >= 1
    # 5 x 5 cells: 25 * 2 facets, interior edges = 3 * 50 / 2 - boundary / 2; boundary edges = 20.
    assert int(np.count_nonzero(topo.counts == 1)) == 20
    assert len(topo.edges) == (3 * 50 + 20) // 2


# ------------------------------------------------------------------------------------- real meshes

#: file -> (units, scale): a plausible unit from the README and a scale to ~300 mm.
REAL = {
    "featuretype.STL": ("in", 2.3),
    "angle_block.STL": ("in", 8.0),
    "cylinder.stl": ("in", 1.0),
    "plate_holes.STL": ("mm", 1.0),
    "teapot.stl": ("mm", 5.0),
    "soup.stl": ("mm", 300.0),
    "busted.STL": ("mm", 27.0),
}


@pytest.mark.parametrize("name", sorted(REAL))
def test_real_meshes_plan(real_parts_dir, name):
    path = real_parts_dir / name
    if not path.is_file():
        pytest.skip(f"{name} not in {real_parts_dir}")
    units, scale = REAL[name]
    part = load_part(path, units=units, scale=scale)
    assert 50.0 <= part.extents_mm.max() <= 1000.0
    assert not any("units" in w for w in part.report.warnings)
    plan = plan_part(part)
    seg = plan.segmentation
    assert seg.region_count >= 1
    scannable = ~fixture_facets(plan.mesh.normals)
    np.testing.assert_array_equal(seg.label >= 0, scannable)
    assert plan.viewpoints.count > 0 and np.isfinite(plan.path.path_length_mm)
    assert plan.mesh.facet_count < 20 * part.facet_count + 2000  # refinement stayed small
    if name == "soup.stl":
        assert part.report.components == part.facet_count
        assert any("soup" in w for w in part.report.warnings)


def test_real_empty_file_is_a_part_error(real_parts_dir):
    path = real_parts_dir / "empty.stl"
    if not path.is_file():
        pytest.skip("empty.stl absent")
    with pytest.raises(PartError, match="no facets|empty") as info:
        load_part(path)
    assert "empty.stl" in str(info.value)


# ------------------------------------------------------------------------------- known defects


def test_numpy_float32_scale_is_accepted():
    part = part_from_arrays(SQUARE_V, SQUARE_F, name="sq", scale=np.float32(2.0))
    assert part.area_mm2 == pytest.approx(4.0)


def test_fractional_face_indices_are_a_part_error():
    with pytest.raises(PartError):
        part_from_arrays(np.eye(3), np.array([[0.0, 1.0, 2.5]]), name="frac")
