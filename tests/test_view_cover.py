"""The ``views`` planner's candidates kept across re-plans and the cover's forced choice
(plan/view_cover.py): a re-plan gives the plan a cold one gives, line measures answer as
``cover.line_sees``, and where the choice is forced every transit price keeps the same lines."""

from __future__ import annotations

import manifold3d as mf
import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from test_cover_prices import random_cover

from workbench.frames import distinct_ints, make_pose, scanner_rotation
from workbench.params import ScanParams
from workbench.part import part_from_arrays
from workbench.plan import cover, view_cover, views
from workbench.plan.cover import Candidate, select_lines
from workbench.plan.visibility import RayCaster, SensorModel, sample_surface


@given(values=st.lists(st.integers(-50, 50), max_size=40))
@settings(max_examples=40, deadline=None)
def test_distinct_ints_is_np_unique(values):
    x = np.array(values, dtype=np.int64)
    assert np.array_equal(distinct_ints(x), np.unique(x)) and distinct_ints(x).dtype == np.unique(x).dtype


def test_line_measure_answers_as_line_sees_whatever_was_asked_before():
    """A line over a plate with a block on it (the block hides samples from some profiles): the kept
    measure, asked with several theta_T and candidate sets in turn, gives line_sees' indices."""
    plate = trimesh.creation.box((160, 100, 4))
    block = trimesh.creation.box((20, 30, 40), transform=trimesh.transformations.translation_matrix((10, 0, 20)))
    mesh = trimesh.util.concatenate([plate, block])
    caster = RayCaster(np.asarray(mesh.vertices), np.asarray(mesh.faces))
    samples = sample_surface(mesh.vertices, mesh.faces, spacing_mm=2.0, seed=1)
    normals = np.asarray(mesh.face_normals)[samples.facet]
    R = scanner_rotation(np.array([0.3, 0.0, -1.0]) / np.hypot(0.3, 1.0), np.array([0.0, 1.0, 0.0]))
    positions = np.stack([np.full(81, -60.0), np.linspace(-40.0, 40.0, 81), np.full(81, 200.0)], axis=1)
    poses = make_pose(np.broadcast_to(R, (81, 3, 3)), positions)
    measure = view_cover._LineMeasure(poses, len(samples.points))
    rng = np.random.default_rng(0)
    every = np.arange(len(samples.points))
    for theta in (20.0, 60.0, 35.0, 80.0, 20.0):
        model = SensorModel.of_params(ScanParams(theta_t_deg=theta, depth_of_field_mm=300.0))
        for candidates in (every, np.sort(rng.choice(every, len(every) // 3, replace=False)), every[:0]):
            expected = cover.line_sees(caster, samples, normals, poses, model, candidates)
            assert np.array_equal(measure.sees(caster, samples, normals, model, candidates), expected)
    assert measure.cast.any() and not measure.free[measure.cast].all()  # (some rays blocked by the block)


@pytest.fixture(scope="module")
def stepped():
    """A 200 x 120 mm plate with a raised pad and a pocket: a few views, cheap to plan."""
    solid = mf.Manifold.cube((200.0, 120.0, 10.0))
    solid = solid + mf.Manifold.cube((60.0, 50.0, 15.0)).translate((20.0, 30.0, 10.0))
    solid = solid - mf.Manifold.cube((50.0, 40.0, 6.0)).translate((120.0, 40.0, 5.0))
    m = solid.to_mesh64()
    v, f = np.asarray(m.vert_properties, dtype=float)[:, :3].copy(), np.asarray(m.tri_verts, dtype=np.int64)
    return part_from_arrays(v, f, name="stepped", source="test:stepped")


def _signature(plan):
    return (plan.path.positions.tobytes(), plan.path.kind.tobytes(), plan.path.quat_wxyz.tobytes(),
            plan.completion.runs, plan.completion.planned_area_mm2)  # fmt: skip


def test_a_re_plan_is_the_cold_plan(stepped):
    """theta_T moved with the caches warm (lines, their measures) plans as a fresh start does."""
    views.clear_cache()
    view_cover._MEASURES.clear()
    for theta in (30.0, 34.0, 45.0):
        views.plan_views(stepped, ScanParams(theta_t_deg=theta))
    warm = views.plan_views(stepped, ScanParams(theta_t_deg=34.0, step_mm=1.5))
    views.clear_cache()
    view_cover._MEASURES.clear()
    assert _signature(views.plan_views(stepped, ScanParams(theta_t_deg=34.0, step_mm=1.5))) == _signature(warm)


@given(seed=st.integers(0, 100_000), n_cands=st.integers(1, 12), n_samples=st.integers(1, 30),
       n_layers=st.integers(1, 5), target=st.sampled_from([0.5, 0.8, 0.95, 1.0]))  # fmt: skip
@settings(max_examples=150, deadline=None)
def test_a_forced_choice_is_every_prices_choice(seed, n_cands, n_samples, n_layers, target):
    """Random covers: where forced_choice holds for the lines the first price keeps, every price
    (and any move and transit costs) keeps exactly those lines."""
    rng, cands, w, visible, points, axes = random_cover(seed, n_cands, n_samples, n_layers)
    share = cover.reachable_target(cands, w, visible, target, 0.995)
    need_mm2 = share * float(w[visible].sum())

    def keep(price, join):
        transit, tree = cover.transit_price(price, points, axes, 50.0, 250.0)
        return select_lines(cands, w, visible, share, join, transit, 100.0, tree)

    chosen = keep(0, rng.uniform(0, 20, n_layers))
    if not view_cover.forced_choice(cands, w, visible, need_mm2, chosen):
        return
    for price in range(len(cover.PRICES)):
        for _ in range(3):
            assert sorted(keep(price, rng.uniform(0, 200, n_layers))) == sorted(chosen)


def test_forced_choice_holds_for_essential_lines_only():
    """Lines 0 and 1 each alone measure two of four samples, line 2 the middle two: for 3.5 samples
    both are essential; for 1.5 line 0 is not (the others measure enough without it); a choice that
    does not measure the need, or only just (within the margin), is not forced."""
    cands = [Candidate(layer=0, line=0, length_mm=1.0, sees=np.array([0, 1])),
             Candidate(layer=1, line=0, length_mm=1.0, sees=np.array([2, 3])),
             Candidate(layer=1, line=1, length_mm=5.0, sees=np.array([1, 2]))]  # fmt: skip
    w, visible = np.ones(4), np.ones(4, dtype=bool)
    assert view_cover.forced_choice(cands, w, visible, 3.5, [0, 1])
    assert not view_cover.forced_choice(cands, w, visible, 1.5, [0])
    assert not view_cover.forced_choice(cands, w, visible, 3.5, [])
    assert not view_cover.forced_choice(cands, w, visible, 3.5, [0])
    assert not view_cover.forced_choice(cands, w, visible, 4.0, [0, 1])
