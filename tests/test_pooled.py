"""Pooled sampling of dense meshes (``visibility.sample_surface(pool_small=True)``, ``plan/pooled.py``)."""

from __future__ import annotations

import manifold3d as mf
import numpy as np
import pytest

from workbench.frames import angle_between_deg
from workbench.params import ScanParams
from workbench.part import fixture_facets, part_from_arrays
from workbench.plan import cover, views
from workbench.plan.visibility import sample_surface


def _cylinder_plate() -> tuple[np.ndarray, np.ndarray]:
    """A 120 x 80 x 10 mm plate with a finely tessellated boss (many facets far smaller than a sample cell)."""
    plate = mf.Manifold.cube((120.0, 80.0, 10.0))
    boss = mf.Manifold.cylinder(12.0, 15.0, quality=400).translate((60.0, 40.0, 0.0))
    m = (plate + boss).to_mesh64()
    return np.asarray(m.vert_properties, dtype=float)[:, :3].copy(), np.asarray(m.tri_verts, dtype=np.int64)


def test_pooled_samples_follow_the_area():
    v, f = _cylinder_plate()
    plain = sample_surface(v, f, spacing_mm=2.0, seed=0)
    pooled = sample_surface(v, f, spacing_mm=2.0, seed=0, pool_small=True)
    area = plain.weight.sum()
    assert pooled.weight.sum() == pytest.approx(area, rel=1e-9)  # the runs' areas add up to the whole
    assert len(plain.points) >= len(f)  # one a facet at least, without pooling
    assert len(pooled.points) <= 1.05 * area / 4.0 + 1  # about one a cell (2 mm)^2 with it
    bare, stand = pooled.pooled
    assert not np.isin(bare, pooled.facet).any() and np.isin(stand, pooled.facet).all()
    assert np.array_equal(np.union1d(bare, pooled.facet), np.arange(len(f)))  # every facet sampled or pooled
    from workbench.part import facet_normals

    n = facet_normals(v[f])
    assert angle_between_deg(n[bare], n[stand]).max() < 60.0  # runs of like normals
    centre = v[f].mean(axis=1)
    assert np.percentile(np.linalg.norm(centre[bare] - centre[stand], axis=1), 90) < 10.0  # and near facets


def test_no_pooling_below_the_cap():
    """Meshes of at most ``MAX_PLAN_SAMPLES`` facets keep one sample a facet at least (their plans unchanged)."""
    v, f = _cylinder_plate()
    mesh = views.refine(part_from_arrays(v, f, name="boss"), 100.0)
    s = cover.plan_samples(mesh, np.arange(mesh.facet_count))
    assert mesh.facet_count <= cover.MAX_PLAN_SAMPLES and s.pooled is None
    assert np.array_equal(np.unique(s.facet), np.arange(mesh.facet_count))


def test_pooled_plan_keeps_the_grouping_properties(monkeypatch):
    """Forced to pool (a low cap): views within theta_T of their axes, every scannable facet in one view or reported."""
    v, f = _cylinder_plate()
    part = part_from_arrays(v, f, name="boss_pooled", source="test:boss_pooled")
    monkeypatch.setattr(cover, "MAX_PLAN_SAMPLES", 300)
    views.clear_cache()
    try:
        p = views.plan_views(part, ScanParams())
    finally:
        views.clear_cache()
    assert p.completion.samples < 0.5 * p.mesh.facet_count
    seg, mesh = p.segmentation, p.mesh
    labelled = seg.label >= 0
    assert labelled.any()
    assert angle_between_deg(mesh.normals[labelled], seg.axes[seg.label[labelled]]).max() <= p.params.theta_t_deg + 1e-6
    reported = np.zeros(mesh.facet_count, dtype=int)
    for feature in p.completion.unscanned:
        reported[feature.facets] += 1
    scannable = ~fixture_facets(mesh.normals)
    assert np.all(reported <= 1) and np.all(labelled[scannable] ^ (reported[scannable] == 1))
    assert p.completion.planned_area_mm2 >= 0.99 * p.completion.visible_area_mm2 - 1e-6
