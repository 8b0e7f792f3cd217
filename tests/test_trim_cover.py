"""The ``views`` planner's path steps: lines trimmed to what they measure (plan/trim.py), redundant
lines dropped and layers closed after the cover (plan/cover.py), completion views of all they see."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.params import ScanParams
from workbench.part import part_from_arrays
from workbench.plan import cover, trim, views
from workbench.plan.cover import Candidate, select_lines
from workbench.plan.layers import Layer
from workbench.plan.lines import scan_lines
from workbench.plan.rectangles import fit_layer


def _flat_lines():
    """One layer of a 100 x 20 mm strip on z = 0 (axis +z): its article lines."""
    tri = np.array([[[0, 0, 0], [100, 0, 0], [100, 20, 0]], [[0, 0, 0], [100, 20, 0], [0, 20, 0]]], dtype=float)
    layer = Layer(region=0, index=0, axis=np.array([0.0, 0.0, 1.0]), window_mm=(-5.0, 5.0), triangles=tri,
                  parent=np.array([0, 1]))  # fmt: skip
    return scan_lines(fit_layer(layer), 100.0, 240.0)


def _on_line(ll, fractions):
    """Points on line 0 of ``ll`` at ``fractions`` of its length from its start (mm)."""
    d = ll.ends[0] - ll.starts[0]
    return ll.starts[0] + np.asarray(fractions, dtype=float)[:, None] * d


def test_trim_to_seen_spans_what_the_line_sees():
    ll = _flat_lines()
    length = trim.line_length(ll, 0)
    points = _on_line(ll, [0.3, 0.55, 0.9])
    out = trim.trim_to_seen(ll, [np.array([0, 1])], points, margin_mm=0.5)
    ends = sorted([trim.along_line(ll, 0, out.starts[:1])[0], trim.along_line(ll, 0, out.ends[:1])[0]])
    assert np.allclose(ends, [0.3 * length - 0.5, 0.55 * length + 0.5])
    assert trim.line_length(out, 0) == pytest.approx(0.25 * length + 1.0)


def test_trim_to_needed_keeps_the_union_and_cuts_the_longer_line():
    a = _flat_lines()
    points = _on_line(a, np.linspace(0.02, 0.98, 50))
    long_sees = np.arange(50)  # the whole line
    short_sees = np.arange(25, 50)  # its second half
    b = trim.trim_to_seen(a, [short_sees], points, 0.1)
    lls, sees = trim.trim_to_needed([a, b], np.array([0, 1]), np.array([0, 0]), [long_sees, short_sees],
                                    points, len(points), 0.1)  # fmt: skip
    assert set(np.concatenate(sees).tolist()) == set(range(50))
    assert trim.line_length(lls[0], 0) < 0.55 * trim.line_length(a, 0)  # only its own half is left
    assert trim.line_length(lls[1], 0) == pytest.approx(trim.line_length(b, 0))


def _cands(sets, layers, lengths):
    return [Candidate(layer=j, line=k, length_mm=float(n), sees=np.array(sorted(s), dtype=np.int64))
            for k, (s, j, n) in enumerate(zip(sets, layers, lengths, strict=True))]  # fmt: skip


def _no_redundant(cands, chosen, target):
    w = np.ones(1 + max(int(c.sees.max()) for c in cands))
    need = target * w.sum()
    for c in chosen:
        rest = [k for k in chosen if k != c]
        covered = np.zeros(len(w), bool)
        for k in rest:
            covered[cands[k].sees] = True
        if rest and w[covered].sum() >= need - 1e-9:
            return False
    return True


def test_cover_leaves_no_redundant_line():
    # The greedy takes X (6 samples) first, then Y and Z for 6 and 7: they measure all X does.
    cands = _cands([{0, 1, 2, 3, 4, 5}, {0, 1, 2, 6}, {3, 4, 5, 7}], [0, 1, 2], [1, 1, 1])
    zero = np.zeros((3, 3))
    chosen = select_lines(cands, np.ones(8), np.ones(8, bool), 1.0, np.zeros(3), zero, 0.0)
    assert sorted(chosen) == [1, 2] and _no_redundant(cands, chosen, 1.0)


def test_cover_closes_a_layer_when_that_is_cheaper(monkeypatch):
    # Layer 0: A (0-5), B (6, 7), C (8, 9); layer 1: M (6-9), short. The greedy takes A, then M
    # (4 samples for 0.5 + 1 mm), which opens layer 1; closing it (B and C instead) costs less.
    cands = _cands([set(range(6)), {6, 7}, {8, 9}, {6, 7, 8, 9}], [0, 0, 0, 1], [1, 1, 1, 0.5])
    transit = np.array([[0.0, 1.0], [1.0, 0.0]])
    args = (cands, np.ones(10), np.ones(10, bool), 1.0, np.zeros(2), transit, 0.0)
    assert sorted(select_lines(*args)) == [0, 1, 2]
    monkeypatch.setattr(cover, "CLOSE_LAYERS", False)
    assert sorted(select_lines(*args)) == [0, 3]


def test_reachable_target_only_lower_where_the_target_is_out_of_reach():
    # 10 visible samples of 1 mm^2; the candidates measure 0-8 (90 %): a target of 99 % is out of
    # reach, so the cover aims at 99.5 % of the 90 % they can measure; 80 % is within reach.
    cands = _cands([set(range(5)), set(range(4, 9))], [0, 1], [1, 1])
    w, vis = np.ones(10), np.ones(10, bool)
    assert cover.reachable_target(cands, w, vis, 0.99, 0.995) == pytest.approx(0.995 * 0.9)
    assert cover.reachable_target(cands, w, vis, 0.8, 0.995) == 0.8
    chosen = select_lines(cands, w, vis, cover.reachable_target(cands, w, vis, 0.99, 0.995), np.zeros(2),
                          np.zeros((2, 2)), 0.0)  # fmt: skip
    assert sorted(chosen) == [0, 1]  # both lines: what they can measure, to the reach target


def test_near_views_merge_into_one():
    """Three kept views: two 5 deg apart (one cluster at 15 deg: their area-weighted mean axis and
    the facets both measure), one at 90 deg (alone: no merged view)."""
    from types import SimpleNamespace

    from workbench.plan import view_merge

    def layer_of(view):
        return SimpleNamespace(frame=SimpleNamespace(layer=SimpleNamespace(region=view)))

    tilt = np.radians(5.0)
    axes = np.array([[0.0, 0.0, 1.0], [np.sin(tilt), 0.0, np.cos(tilt)], [1.0, 0.0, 0.0]])
    cands = _cands([{0, 1, 2}, {3}, {4, 5}], [0, 1, 2], [1, 1, 1])
    run = SimpleNamespace(chosen=[0, 1, 2], cands=cands, lls=[layer_of(0), layer_of(1), layer_of(2)], axes=axes)
    samples = SimpleNamespace(facet=np.array([10, 10, 11, 12, 13, 13]))
    out = view_merge.merged_views(run, 15.0, samples, np.ones(6))
    assert len(out) == 1
    axis, facets = out[0]
    assert np.allclose(axis, (3 * axes[0] + axes[1]) / np.linalg.norm(3 * axes[0] + axes[1]))
    assert facets.tolist() == [10, 11, 12]
    assert view_merge.merged_views(run, 4.0, samples, np.ones(6)) == []


@pytest.fixture(scope="module")
def channel():
    from workbench.machined import u_channel

    return part_from_arrays(*u_channel(), name="u_channel", source="embedded:u_channel")


def _plan(part, **flags):
    saved = {k: getattr(views, k) for k in ("TRIM_LINES", "WHOLE_COMPLETION_VIEWS")} | {"CLOSE": cover.CLOSE_LAYERS}
    try:
        views.TRIM_LINES = flags.get("trim", True)
        views.WHOLE_COMPLETION_VIEWS = flags.get("whole", True)
        cover.CLOSE_LAYERS = flags.get("close", True)
        views._CACHE.clear()
        return views.plan_views(part, ScanParams())
    finally:
        views.TRIM_LINES, views.WHOLE_COMPLETION_VIEWS = saved["TRIM_LINES"], saved["WHOLE_COMPLETION_VIEWS"]
        cover.CLOSE_LAYERS = saved["CLOSE"]
        views._CACHE.clear()


def test_each_step_shortens_the_channel_path(channel):
    """u_channel: the path with every step is shorter than with any one of them off, and the plan
    still measures the target share of the visible area."""
    full = _plan(channel)
    c = full.completion
    assert c.planned_area_mm2 >= c.target * c.visible_area_mm2 - 1e-6
    for off in ("trim", "whole", "close"):
        assert full.path.path_length_mm < _plan(channel, **{off: False}).path.path_length_mm, off


def test_completion_keeps_the_shortest_run_that_reaches_the_target(channel):
    """u_channel needs completion rounds: several runs, each listed; the plan is the kept one's (its
    tour then polished, view_paths.final: never longer than the run's, compared with the others)."""
    plan = _plan(channel)
    runs = plan.completion.runs
    assert len(runs["runs"]) == len(runs["path_mm"]) == len(runs["reached_target"]) >= 2
    kept = runs["runs"].index(runs["kept"])
    assert plan.path.scan_length_mm < plan.path.path_length_mm <= runs["path_mm"][kept] + 0.1
    reaching = [p for p, ok in zip(runs["path_mm"], runs["reached_target"], strict=True) if ok]
    assert runs["reached_target"][kept] and runs["path_mm"][kept] == min(reaching)
    # The kept run's candidates are selected again with each other transit price (plan/cover.py PRICES).
    repriced = [name for name in runs["runs"] if name.startswith("the kept run's candidates")]
    assert repriced == [f"the kept run's candidates, transits priced {p}" for p in cover.PRICES[1:]]
    assert plan.completion.as_dict()["completion_runs"] == runs
    # It scans longer than it moves: no run with the wide tilts (plan/views.py WIDE_TILTS).
    assert plan.path.transit_length_mm < plan.path.scan_length_mm
    assert not any("tilted up to theta_T" in name for name in runs["runs"])


def test_axis_visibility_answers_as_the_casts_axis_by_axis():
    """The cached casts (AxisVisibility) give what visible_along / visible_at_all cast afresh, asked
    in any order with any masks, on a part that hides some samples from some axes (a box on a plate)."""
    import trimesh

    from workbench.plan.visibility import RayCaster, sample_surface, tilted_axes

    mesh = trimesh.boolean.union([trimesh.creation.box((120, 120, 4)),
                                  trimesh.creation.box((20, 20, 30), transform=trimesh.transformations.translation_matrix((0, 0, 15)))])  # fmt: skip
    caster = RayCaster(np.asarray(mesh.vertices), np.asarray(mesh.faces))
    samples = sample_surface(np.asarray(mesh.vertices), np.asarray(mesh.faces), np.arange(len(mesh.faces)),
                             spacing_mm=4.0, seed=0, max_samples=3000)  # fmt: skip
    normals = np.asarray(mesh.face_normals)[samples.facet]
    axes = cover.merge_axes(np.concatenate([[[0.0, 0.0, 1.0]], tilted_axes(np.array([0.0, 0.0, 1.0]), 40.0),
                                            [[1.0, 0.0, 0.0]]]))  # fmt: skip
    cos_limit, H = float(np.cos(np.radians(40.0))), 240.0
    cached = cover.AxisVisibility(caster, samples, normals, axes, cos_limit, H)
    rng = np.random.default_rng(1)
    rest = np.flatnonzero(rng.random(len(samples.points)) < 0.5)
    sub = cover.SurfaceSamples(points=samples.points[rest], facet=samples.facet[rest], weight=samples.weight[rest],
                               spacing_mm=samples.spacing_mm)  # fmt: skip
    assert np.array_equal(cached.at_all(rest), cover.visible_at_all(caster, sub, normals[rest], axes, cos_limit, H))
    for _ in range(3):
        within = rng.random(len(samples.points)) < 0.6
        ks = np.sort(rng.choice(len(axes), size=max(1, len(axes) // 2), replace=False))
        fresh = cover.visible_along(caster, samples, normals, axes[ks], cos_limit, H, within)
        assert np.array_equal(cached.along(within, ks), fresh)
    full = cover.visible_along(caster, samples, normals, axes, cos_limit, H)
    assert np.array_equal(cached.along(), full) and full.any() and not full.all()
