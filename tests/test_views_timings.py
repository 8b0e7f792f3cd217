"""The ``views`` planner's stage timings: its path laying is booked under ``path`` (the bench reads it)."""

from __future__ import annotations

import manifold3d as mf
import numpy as np

from workbench.params import ScanParams
from workbench.part import part_from_arrays
from workbench.plan import views
from workbench.plan.pipeline import STAGES


def test_path_laying_is_booked_under_path():
    m = (mf.Manifold.cube((160.0, 100.0, 10.0)) - mf.Manifold.cube((40.0, 30.0, 6.0)).translate((60.0, 35.0, 5.0))).to_mesh64()
    v, f = np.asarray(m.vert_properties, dtype=float)[:, :3].copy(), np.asarray(m.tri_verts, dtype=np.int64)
    part = part_from_arrays(v, f, name="pocket_plate_timings", source="test:pocket_plate_timings")
    views.clear_cache()
    try:
        cold = views.plan_views(part, ScanParams())
        warm = views.plan_views(part, ScanParams())  # every stage from the cache, the path laid already
    finally:
        views.clear_cache()
    t = cold.timings_ms
    assert t["path"] > 0.0 and t["lines"] > 0.0
    assert abs(t["total"] - sum(t[s] for s in STAGES)) < 1e-6
    assert "lines" in warm.cached and warm.timings_ms["lines"] == 0.0
    assert warm.timings_ms["path"] < t["path"]  # nothing laid again (only a re-check of the kept path)
