"""The canonical order of a Part (workbench.cleaning.canonical_order): the same triangles in any
order, and wherever the part stands, give the same Part and the same plans; the file's facet
indices (``Part.source_facet``) still name the facets engineers give (``skip_facets``)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from workbench.params import ScanParams
from workbench.part import part_from_arrays
from workbench.plan.alternatives import plan

PARAMS = ScanParams(scan_width_mm=40.0, standoff_mm=120.0, depth_of_field_mm=60.0, step_mm=4.0)


def _shuffled(vertices: np.ndarray, faces: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The same triangles: vertices and facets permuted, each facet's corners rotated (winding kept).
    Returns (vertices, faces, the original facet of each new row)."""
    rng = np.random.default_rng(seed)
    vo, fo = rng.permutation(len(vertices)), rng.permutation(len(faces))
    new_index = np.empty_like(vo)
    new_index[vo] = np.arange(len(vo))
    f = new_index[faces[fo]]
    shift = rng.integers(0, 3, len(f))
    f = np.take_along_axis(f, (shift[:, None] + np.arange(3)) % 3, axis=1)
    return vertices[vo], f, fo


@pytest.fixture(scope="module")
def bumpy(mk):
    """A 300 mm heightfield with a few bumps (regions, layers, lines to tie-break)."""
    return mk.heightfield(seed=4, n=14, amplitude=60.0)


def test_same_triangles_in_any_order_give_the_same_part(bumpy):
    v, f = bumpy
    a = part_from_arrays(v, f, name="a")
    v2, f2, fo = _shuffled(v, f, seed=1)
    b = part_from_arrays(v2, f2, name="b")
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.faces, b.faces)
    # source_facet: the file's row of every Part facet, the same triangle with the same winding
    for part, (fv, ff) in ((a, (v, f)), (b, (v2, f2))):
        file_tri = fv[ff[part.source_facet]]
        part_tri = part.vertices[part.faces]
        turns = [np.roll(file_tri, -k, axis=1) for k in range(3)]
        assert all(any(np.array_equal(t[i], part_tri[i]) for t in turns) for i in range(part.facet_count))
    np.testing.assert_array_equal(fo[b.source_facet], a.source_facet)
    np.testing.assert_array_equal(b.part_facets(b.file_facets([3, 7])), [3, 7])


def test_order_moves_with_the_part(bumpy, mk):
    """Rotated about z and moved, the part keeps its facet order (its own frame): the plan's
    tie-breaks do not depend on where it stands."""
    v, f = bumpy
    a = part_from_arrays(v, f, name="a")
    R = mk.z_rotation(2.1)
    b = part_from_arrays(v @ R.T + np.array([400.0, -30.0, 12.0]), f, name="b")
    np.testing.assert_array_equal(a.faces, b.faces)
    np.testing.assert_allclose(b.vertices, a.vertices @ R.T + np.array([400.0, -30.0, 12.0]), atol=1e-9)


def test_cleaning_keeps_the_file_index_of_every_facet(mk):
    v, f = mk.cube()
    extra = np.vstack([f, f[[4]], [[0, 0, 1]]])  # a duplicate of facet 4 and a degenerate facet
    part = part_from_arrays(v, extra[::-1].copy(), name="cube")
    assert part.facet_count == 12 and part.report.input_facets == 14
    kept = sorted(part.source_facet.tolist())
    assert 0 not in kept  # the degenerate one (first in the reversed file)
    assert len(set(kept)) == 12 and max(kept) <= 13


@pytest.mark.parametrize("method", ["article", "views"])
def test_shuffled_mesh_gives_the_identical_plan(bumpy, method):
    v, f = bumpy
    base = plan(part_from_arrays(v, f, name="bumpy"), PARAMS, method)
    v2, f2, _ = _shuffled(v, f, seed=2)
    again = plan(part_from_arrays(v2, f2, name="bumpy"), PARAMS, method)
    np.testing.assert_array_equal(again.path.positions, base.path.positions)
    np.testing.assert_array_equal(again.path.quat_wxyz, base.path.quat_wxyz)
    assert again.path.path_length_mm == base.path.path_length_mm


def test_skip_facets_name_the_file_facets(bumpy):
    """A facet skipped by its index in a file leaves out the same region whatever the file's order."""
    v, f = bumpy
    part = part_from_arrays(v, f, name="bumpy")
    params = dataclasses.replace(PARAMS, theta_t_deg=12.0)  # a few regions
    full = plan(part, params, "article")  # (its regions: the article's division)
    assert full.segmentation.region_count >= 2
    facet = int(part.source_facet[full.mesh.parent[full.segmentation.facets_of(1)[0]]])
    skipped = plan(part, dataclasses.replace(params, skip_facets=(facet,)), "article")
    v2, f2, fo = _shuffled(v, f, seed=3)
    moved = part_from_arrays(v2, f2, name="bumpy")
    new_row = int(np.flatnonzero(fo == facet)[0])  # the same triangle's row in the shuffled file
    again = plan(moved, dataclasses.replace(params, skip_facets=(new_row,)), "article")
    assert skipped.segmentation.region_count == full.segmentation.region_count - 1
    np.testing.assert_array_equal(again.path.positions, skipped.path.positions)


def test_cleaning_a_clean_part_changes_nothing(bumpy):
    """The order is taken on what cleaning leaves: a part with degenerate facets and stray vertices,
    cleaned again (shuffled), is the same Part."""
    v, f = bumpy
    stray = np.vstack([v, [[1e3, 1e3, 1e3]]])
    dirty = np.vstack([f, [[0, 0, 1], [0, 1, 1]], [[1, 2, len(v)]]])  # two degenerate, one to a stray vertex
    a = part_from_arrays(stray, dirty[:-1], name="a")  # the stray vertex unused
    assert a.report.degenerate_dropped == 2
    v2, f2, _ = _shuffled(a.vertices, a.faces, seed=5)
    b = part_from_arrays(v2, f2, name="b")
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.faces, b.faces)
