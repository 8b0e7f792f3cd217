"""Scan efficiency (published in plan.json and docs/benchmarks.md) checked by hand on plates."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.export.report import efficiency
from workbench.part import part_from_arrays
from workbench.plan.pipeline import plan_part


def _plate(length_mm: float, width_mm: float, n: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """A flat length x width plate in z = 0 (n x n cells, two triangles each), normals +Z."""
    x, y = np.linspace(0.0, length_mm, n + 1), np.linspace(0.0, width_mm, n + 1)
    xx, yy = np.meshgrid(x, y, indexing="ij")
    vertices = np.stack([xx, yy, np.zeros_like(xx)], axis=-1).reshape(-1, 3)
    a = (np.arange(n)[:, None] * (n + 1) + np.arange(n)[None, :]).ravel()
    faces = np.concatenate([np.stack([a, a + n + 1, a + 1], 1), np.stack([a + 1, a + n + 1, a + n + 2], 1)])
    return vertices, faces


def _x_rotation(deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


# By hand, a 300 x 80 mm plate at the defaults (w = 100 mm, 1 mm step at 200 Hz = 200 mm/s): one line
# (80 mm <= w) running the plate's 300 mm; the projected area 300 x 80 = 24,000 mm^2; efficiency
# 300 x 100 / 24,000 = 1.25; the lower bound sweeps 24,000 mm^2 at 100 mm wide: 240 mm at 200 mm/s = 1.2 s.
BY_HAND = {"projected_area_mm2": 24000.0, "scan_efficiency": 1.25, "scan_time_lower_bound_s": 1.2}


def test_flat_plate():
    v, f = _plate(300.0, 80.0)
    plan = plan_part(part_from_arrays(v, f, name="flat"))
    assert plan.path.scan_length_mm == pytest.approx(300.0)
    assert efficiency(plan) == pytest.approx(BY_HAND)


def test_tilted_plate():
    """The same plate tilted 25 deg: the scanner's axis follows the plate; nothing changes."""
    v, f = _plate(300.0, 80.0)
    plan = plan_part(part_from_arrays(v @ _x_rotation(25.0).T, f, name="tilted"))
    assert plan.path.scan_length_mm == pytest.approx(300.0)
    assert efficiency(plan) == pytest.approx(BY_HAND)


def test_roof_projects_its_faces_on_the_layer_plane():
    """Two halves at +-20 deg (a ridge across the 300 mm side): 25,541 mm^2 of surface, 24,000 mm^2
    projected on the layer's plane (area x cos 20 deg), which is what the line sweeps."""
    v, f = _plate(300.0, 80.0)
    v[:, 2] = -np.abs(v[:, 0] - 150.0) * np.tan(np.radians(20.0))
    plan = plan_part(part_from_arrays(v, f, name="roof"))
    assert plan.segmentation.region_count == 1 and len(plan.layers.layers) == 1
    assert plan.part.area_mm2 == pytest.approx(24000.0 / np.cos(np.radians(20.0)))
    assert efficiency(plan) == pytest.approx(BY_HAND)
