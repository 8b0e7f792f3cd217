"""The ``views`` planner's candidate lines and what the cover can make of them.

- :func:`candidates`: the lines of each layer (the article's layout), each measured (what its
  trigger-on profiles see), trimmed to that, and left measuring nothing where its tool meets the part.
- :func:`forced_choice`: whether the cover (:func:`~workbench.plan.cover.select_lines`) must keep
  exactly the lines a run kept, whatever the transits cost; then selecting the run's candidates
  again at other transit prices (``cover.PRICES``) cannot change the choice, and the planner skips it.
"""

from __future__ import annotations

import threading
from collections import OrderedDict

import numpy as np

from workbench.frames import distinct_ints
from workbench.params import ScanParams
from workbench.plan import cover, trim
from workbench.plan.housing import HousingCheck, fitting_lines
from workbench.plan.layers import Layer
from workbench.plan.lines import LayerLines, layer_lines, sample_viewpoints
from workbench.plan.pipeline import refuse_many_scan_poses, scan_pose_count
from workbench.plan.visibility import RayCaster, SensorModel, SurfaceSamples, sweep_line
from workbench.progress import partway


def candidates(
    layers: list[Layer], first: int, params: ScanParams, caster: RayCaster, samples: SurfaceSamples,
    normals: np.ndarray, model: SensorModel, housing: HousingCheck, trim_lines: bool = True,
) -> tuple[list[LayerLines], list[cover.Candidate]]:  # fmt: skip
    """Lines of each layer (the article's layout) and what each measures, as candidates (their layer
    numbered from ``first``); with ``trim_lines`` each line trimmed to what it sees. A line whose
    tool meets the part (``housing``) measures nothing, so the cover never keeps it (turned: a layer
    more). More scan poses on the lines than the planner takes is a PlanError (a part in the wrong units)."""
    laid = [layer_lines(x, params.scan_width_mm, params.standoff_mm, caster) for x in layers]  # (cached)
    refuse_many_scan_poses(scan_pose_count(tuple(laid), params.step_mm), params, caster.extent_mm, "the views' lines")
    lls, seens, extra = [], [], []
    for j, (layer, ll) in enumerate(zip(layers, laid, strict=True)):
        partway(j / len(layers), f"views: candidate lines, layer {j + 1} of {len(layers)}")  # (a newer request may stop here)
        admissible = np.flatnonzero(normals @ layer.axis >= model.cos_limit - 1e-12)
        # Samples in plane coordinates across (t) and along (s) the lines: a line can only see the
        # band of the fan's half-width at the far end of the window, between its ends.
        frame = ll.frame
        uv = samples.points[admissible] @ frame.basis.T - frame.rect.centre
        d = frame.rect.long_dir
        s_pt, t_pt = uv @ d, uv @ np.array([-d[1], d[0]])
        reach = model.window_mm[1] * model.tan_half_fan + 1.0
        start = ((ll.starts - frame.origin) @ frame.basis.T - frame.rect.centre) @ d
        end = ((ll.ends - frame.origin) @ frame.basis.T - frame.rect.centre) @ d
        seen = []
        for i, measure in enumerate(_measures(ll, params, caster, samples, model)):
            near = (np.abs(t_pt - ll.offsets_mm[i]) <= reach) & (s_pt >= min(start[i], end[i]) - params.step_mm - 1.0)
            near &= s_pt <= max(start[i], end[i]) + params.step_mm + 1.0
            seen.append(measure.sees(caster, samples, normals, model, admissible[near]))
        if trim_lines:
            ll = trim.trim_to_seen(ll, seen, samples.points, trim.margin_mm(params.step_mm))
        # A line whose tool meets the part sees nothing (no robot runs it); turned, it may fit (after the layers).
        seen, turned = fitting_lines(housing, ll, seen, lambda x: sample_viewpoints(x, params.step_mm, params.standoff_mm))
        lls, seens, extra = [*lls, ll], [*seens, seen], extra + turned
    lls, seens = lls + [t for t, _ in extra], seens + [s for _, s in extra]
    return lls, [cover.Candidate(layer=first + j, line=i, length_mm=trim.line_length(ll, i), sees=sees)
                 for j, (ll, seen) in enumerate(zip(lls, seens, strict=True)) for i, sees in enumerate(seen)]


class _LineMeasure:
    """What one line measures (:func:`~workbench.plan.cover.line_sees`), kept per sample as far as
    asked: the sweep's nearest pose and its fan and depth tests, and the ray from that pose's laser
    source, none of which depends on theta_T (only the angle test does, made afresh each time). A
    re-plan that lays the same line again (a theta_T change that keeps the views) casts no ray twice."""

    def __init__(self, poses: np.ndarray, sample_count: int) -> None:
        self.poses = poses  # (P, 4, 4) the trigger-on scanner poses
        self.pose = np.zeros(sample_count, dtype=np.int64)  # the nearest pose (where known)
        self.swept = np.zeros(sample_count, dtype=bool)  # in the fan, between two profiles, in the window
        self.known = np.zeros(sample_count, dtype=bool)  # swept and pose known
        self.cast = np.zeros(sample_count, dtype=bool)  # ray cast
        self.free = np.zeros(sample_count, dtype=bool)  # the ray is free
        self.lock = threading.Lock()

    def sees(self, caster: RayCaster, samples: SurfaceSamples, normals: np.ndarray, model: SensorModel,
             candidates: np.ndarray) -> np.ndarray:  # fmt: skip
        """``cover.line_sees`` of this line's poses among ``candidates`` (sorted sample indices), the same bits."""
        if len(self.poses) == 0 or len(candidates) == 0:
            return np.zeros(0, dtype=np.int64)
        with self.lock:
            fresh = ~self.known[candidates]
            ok = np.zeros(len(candidates), dtype=bool)
            if fresh.any():  # (their angle test as sweep_line makes it with this theta_T)
                new = candidates[fresh]
                sw = sweep_line(samples.points[new], normals[new], self.poses, model)
                self.pose[new], self.swept[new], self.known[new] = sw.pose, sw.swept & sw.depth_ok, True
                ok[fresh] = sw.ok
            again = np.flatnonzero(~fresh)
            again = again[self.swept[candidates[again]]]
            if len(again):  # (the angle test made afresh, as sweep_line makes it)
                near = candidates[again]
                Tp = self.poses[self.pose[near]]
                if model.angle_reference == "axis":
                    towards = Tp[:, :3, 2]
                else:
                    rel = samples.points[near] - Tp[:, :3, 3]
                    towards = rel / np.maximum(np.linalg.norm(rel, axis=1), 1e-12)[:, None]
                ok[again] = -np.einsum("ij,ij->i", normals[near], towards) >= model.cos_limit - 1e-12
            idx = candidates[ok]
            todo = idx[~self.cast[idx]]
            if len(todo):
                origins = self.poses[self.pose[todo], :3, 3]
                self.free[todo] = ~caster.blocked(origins, samples.points[todo], own_facet=samples.facet[todo])
                self.cast[todo] = True
            return idx[self.free[idx]]


#: The measures of the last lines laid (per layer's lines, by identity: the lines, samples and caster held).
_MEASURES: OrderedDict[tuple, tuple] = OrderedDict()
_MEASURES_SIZE = 16
_MEASURES_LOCK = threading.Lock()


def _measures(ll: LayerLines, params: ScanParams, caster: RayCaster, samples: SurfaceSamples,
              model: SensorModel) -> list[_LineMeasure]:  # fmt: skip
    """A :class:`_LineMeasure` per line of ``ll``, kept for the last few layers' lines (the sweep's
    numbers but theta_T's, and the poses' step and standoff, in the key)."""
    key = (id(ll), id(samples), id(caster), float(params.step_mm), float(params.standoff_mm), model.window_mm,
           model.tan_half_fan, model.step_mm, model.angle_reference)  # fmt: skip
    with _MEASURES_LOCK:
        hit = _MEASURES.get(key)
        if hit is not None and hit[0] is ll and hit[1] is samples and hit[2] is caster:
            _MEASURES.move_to_end(key)
            return hit[3]
    measures = [_LineMeasure(poses, len(samples.points)) for poses in cover.line_poses(ll, params.step_mm, params.standoff_mm)]
    with _MEASURES_LOCK:
        _MEASURES[key] = (ll, samples, caster, measures)
        while len(_MEASURES) > _MEASURES_SIZE:
            _MEASURES.popitem(last=False)
    return measures


def forced_choice(
    cands: list[cover.Candidate], weights: np.ndarray, visible: np.ndarray, need_mm2: float, chosen: list[int]
) -> bool:
    """True when :func:`~workbench.plan.cover.select_lines` on ``cands`` (weights (S,) mm^2 of the
    samples, ``visible`` (S,) bool, the need ``need_mm2`` of visible area) keeps the lines ``chosen``
    (indices into ``cands``) and no others, whatever the transits (``join_mm``, ``transit_mm``,
    ``open_mm``, ``tree``).

    It holds when ``chosen`` measures the need and each chosen line is essential: the other
    candidates together, all of them, measure less than the need without it (it alone measures
    enough of what no other line does). Then every selection that meets the need holds all of
    ``chosen``, so the greedy cannot stop before it has taken them all, and stops then (the need
    is met); the redundant lines are dropped again (each other line's samples ``chosen`` measures
    too, so the need holds without it; no chosen line can go); and no opened layer can be closed
    (each holds a chosen line, which the refill may not take). Both sides keep a margin of a
    millionth of the visible area (the sums' rounding differs with their order); short of it: False.
    """
    if not chosen:
        return False
    w = np.where(visible, weights, 0.0)
    margin = 1e-6 * float(w.sum()) + 1e-6
    S = len(w)
    rows = np.repeat(np.arange(len(cands), dtype=np.int64), [len(c.sees) for c in cands])
    pairs = distinct_ints(rows * S + np.concatenate([np.asarray(c.sees, dtype=np.int64) for c in cands] or [rows]))
    count = np.bincount(pairs % S, minlength=S)  # (S,) how many candidates measure each sample
    kept = np.zeros(S, dtype=bool)
    for c in chosen:
        kept[cands[c].sees] = True
    if float(w[kept].sum()) < need_mm2 + margin:
        return False
    measurable = float(w[count > 0].sum())
    for c in chosen:
        s = distinct_ints(np.asarray(cands[c].sees, dtype=np.int64))
        if measurable - float(w[s[count[s] == 1]].sum()) >= need_mm2 - margin:
            return False
    return True

