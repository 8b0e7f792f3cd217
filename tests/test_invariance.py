"""The plan does not depend on where the part stands: rigid motions about the vertical axis.

Only rotations about +Z (plus any translation) keep the fixture exclusion (it looks at the normals'
z), so those are the motions a plan must be invariant under: same regions, layers, lines and
viewpoints (moved with the part), same scan length and path length.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from workbench.part import part_from_arrays
from workbench.plan.pipeline import plan_part

HYP = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])

motions = st.tuples(
    st.floats(-np.pi, np.pi),
    st.tuples(st.floats(-2000, 2000), st.floats(-2000, 2000), st.floats(-2000, 2000)),
)


def _moved_plan(mk, part, angle, shift):
    R = mk.z_rotation(angle)
    t = np.array(shift)
    moved = part_from_arrays(part.vertices @ R.T + t, part.faces, name=part.name)
    return plan_part(moved), R, t


def _counts(plan):
    return (
        plan.segmentation.region_count,
        len(plan.layers.layers),
        sum(ll.count for ll in plan.lines),
        plan.viewpoints.count,
    )


def assert_same_plan(base, plan, R, t):
    assert _counts(plan) == _counts(base)
    assert plan.path.scan_length_mm == pytest.approx(base.path.scan_length_mm, rel=1e-6)
    assert plan.path.path_length_mm == pytest.approx(base.path.path_length_mm, rel=1e-3)
    # Viewpoints moved with the part are the new plan's, as sets (order may differ).
    expected = base.viewpoints.positions @ R.T + t
    got = np.asarray(plan.viewpoints.positions)
    d_there, _ = cKDTree(got).query(expected)
    d_back, _ = cKDTree(expected).query(got)
    assert max(d_there.max(), d_back.max()) < 1e-6
    # Region axes turn with the part; layer rectangles keep their sizes.
    axes = base.segmentation.axes @ R.T
    for a in plan.segmentation.axes:
        assert np.min(np.linalg.norm(axes - a, axis=1)) < 1e-9
    sizes = sorted((round(f.rect.length_mm, 6), round(f.rect.width_mm, 6)) for f in base.frames)
    assert sorted((round(f.rect.length_mm, 6), round(f.rect.width_mm, 6)) for f in plan.frames) == sizes
    # The whole path (scan, approach, retract and transit poses) moves with the part.
    expected = np.asarray(base.path.positions) @ R.T + t
    got = np.asarray(plan.path.positions)
    assert got.shape == expected.shape
    assert cKDTree(got).query(expected)[0].max() < 1e-6 and cKDTree(expected).query(got)[0].max() < 1e-6
    assert plan.path.transit_length_mm == pytest.approx(base.path.transit_length_mm, rel=1e-3)


@pytest.mark.parametrize("name", ["airfoil", "rotary", "freeform"])
@given(motion=motions)
@HYP
def test_plan_invariant_under_z_rotation_and_translation(mk, bench_parts, bench_plans, name, motion):
    angle, shift = motion
    plan, R, t = _moved_plan(mk, bench_parts[name], angle, shift)
    assert_same_plan(bench_plans[name], plan, R, t)


def test_identity_motion_reproduces_the_plan(mk, bench_parts, bench_plans):
    for name in ("airfoil", "rotary", "freeform"):
        plan, R, t = _moved_plan(mk, bench_parts[name], 0.0, (0.0, 0.0, 0.0))
        np.testing.assert_array_equal(plan.viewpoints.positions, bench_plans[name].viewpoints.positions)
        np.testing.assert_array_equal(plan.path.positions, bench_plans[name].path.positions)
