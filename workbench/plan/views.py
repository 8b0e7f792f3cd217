"""The ``views`` planner (beyond the article): views across disconnected patches, small features
absorbed, coverage-driven completion.

1. **Regions** as the article divides them (:func:`~workbench.plan.segment.segment`); on a part
   with B-rep faces (STEP/IGES) whole faces where one view can take them
   (:mod:`workbench.plan.faceviews`: planes and large cylinders seed views, hole walls and blends
   only join, no face split between views unless it must be).
2. **Views** (:func:`group_views`): a scanner orientation serves every patch it sees within theta_T,
   connected or not. Regions join a view, largest first, while every facet of the union stays within
   theta_T of the union's area-weighted mean normal (the view's axis; the scanner looks along it).
   Small regions (:func:`small_region_area_mm2`) never open a view of their own: they join a
   compatible one, else they stay candidates only the completion may pick.
3. **Layers over the whole view**: the article's depth layers (eqs. 15-17) of the view's facets; a
   layer is split where its pieces are farther apart on its plane than :func:`split_gap_mm` (then
   the move between them costs less as a transit than as a line running across). Smaller gaps are
   crossed by the lines with the trigger off (:func:`~workbench.plan.lines.gate_viewpoints`).
4. **Lines** as the ``article`` method lays them (minimum rectangle, turned to the shortest layout,
   fan-aware spacing), then **completion** (``workbench.plan.cover``): every line, trimmed to what
   it sees (``workbench.plan.trim``), is a candidate, together with lines of views tilted towards
   what is left (each such axis twice: a view of what is left, and one of all it sees, whose
   layers take in more lines); the fewest, shortest lines that measure the target share of the
   visible area are kept, each then trimmed to what no other kept line measures. The greedy
   cover is sensitive to its candidate pool, so it runs twice (``COMPLETION_AXES``: 6 and 10
   tilted views per round; the first round and each view's candidates are shared), then once on
   both runs' candidates together; of the runs that reach the target, the one whose kept lines
   give the shortest ordered path is kept (if none does, the one that measures most);
   ``Completion.runs`` says which. Then the kept run's views of near axes are merged
   (``workbench.plan.view_merge``: one view, hence fewer and longer lines, instead of several
   a few degrees apart) and the cover runs again with their lines as more candidates, kept where
   its path is shorter; last, the kept run's candidates selected again with the transits priced
   otherwise (``cover.PRICES``; not where no price can change the choice: ``view_cover.forced_choice``),
   the shortest path kept. Where the candidates cannot measure the
   target share of the visible area at all, the cover's target is ``REACH_TARGET`` of what they
   can measure: else it would keep every line that adds a sample, however little, each with its
   approach, retract and transit.
5. Facets are labelled with the view whose kept lines measure most of them; what no kept line
   measures is reported per feature (:class:`Unscanned`), with the reason.

Thresholds, and why:

- small region: area below ``w_near^2`` with ``w_near = w (H - h/2) / H``, the fan's width at the
  near edge of the depth window (the narrowest line). Such a region gives less than one line of
  ``w_near`` of scanning for its approach, retract and transit (``2 clearance`` and more), so it is
  not worth a line of its own unless nothing else sees it. (At the defaults: 79.2 mm, 6,267 mm^2.)
- split gap: ``2 clearance + w_near``. Running across a gap costs its length at the scan speed;
  splitting the layer there costs a retract and an approach (``2 clearance``) and the step to the
  next line, so only gaps longer than that split.
"""

from __future__ import annotations

import functools
import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, replace

import numpy as np

from workbench.frames import unit
from workbench.params import ScanParams
from workbench.part import Part, RefinedMesh, refine
from workbench.plan import cover, pooled, trim, view_cover, view_merge, view_paths, views_report
from workbench.plan.clearance import PartClearance, housing_body, part_clearance, scanner_clearance
from workbench.plan.faceviews import face_split_report, face_units, keep_if_better, whole_face_labels
from workbench.plan.housing import (
    HousingCheck,
    housing_check,
    leave_out_contacts,
    params_housing,
)
from workbench.plan.layers import Layer, Layers
from workbench.plan.lines import LayerLines
from workbench.plan.normal_pairs import region_normals
from workbench.plan.pipeline import STAGES, Plan
from workbench.plan.segment import Segmentation, segment
from workbench.plan.select import select_regions
from workbench.plan.view_layers import kept_lines, near_width_mm, split_gap_mm, view_layers
from workbench.plan.views_report import Completion, Unscanned, summary_line, unscanned_features
from workbench.plan.visibility import RayCaster, SensorModel, SurfaceSamples, tilted_axes
from workbench.progress import partway, span, step

__all__ = ["Completion", "Unscanned", "group_views", "plan_views", "small_region_area_mm2", "split_gap_mm", "summary_line"]

#: Views tilted towards what is left, per completion round: one run of the cover and its rounds per
#: count (each a different candidate pool); the run whose kept lines give the shortest path is kept.
COMPLETION_AXES = (6, 10)
#: Where the candidate lines cannot measure the target share of the visible area, the cover's
#: target is this share of what they can measure (plan/cover.py ``reachable_target``).
REACH_TARGET = 0.995
#: Share of the visible area a run may fall short of the runs' highest need (their visible areas differ).
REACH_SLACK = 1e-4
#: Completion rounds per run.
COMPLETION_ROUNDS = 4
#: A third run: the cover on both runs' candidates together.
UNION_RUN = True
#: Lines trimmed to what they measure (plan/trim.py): candidates before, kept lines after the cover.
TRIM_LINES = True
#: Completion axes also as views of all they see (plan/views.py, step 4).
WHOLE_COMPLETION_VIEWS = True
#: A run whose completion may take views tilted further too (``tilted_axes``: tilts x theta_T, azimuths)
#: in ``WIDE_ROUNDS`` rounds, where the moves are longer than the scanning: one view, like features of several patches.
WIDE_TILTS, WIDE_ROUNDS = ((0.5, 1.0), 12), 1
#: Rounds of merging the kept views of near axes (plan/view_merge.py), while the path shortens.
MERGE_ROUNDS = 2
#: Kept views whose axes are within this share of theta_T of a cluster's first view merge with it.
MERGE_FRACTION = 0.5
#: A completion's progress (workbench.progress) in steps: two before the cover, then its most cover selections.
PROGRESS_STEPS = 2 + len(COMPLETION_AXES) * (COMPLETION_ROUNDS + 1) + UNION_RUN + WIDE_ROUNDS + MERGE_ROUNDS + len(cover.PRICES)


def small_region_area_mm2(params: ScanParams) -> float:
    """Below this area a region does not open a view of its own (see the module)."""
    return near_width_mm(params) ** 2


# ------------------------------------------------------------------------------------ grouping


def _unique_normals(normals: np.ndarray, areas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(distinct normals (u, 3) rounded to 1e-9, in row order, unit; their areas (u,)): ``np.unique``
    of the rows by a lexicographic sort (a quarter of its time), -0.0 read as 0.0."""
    r = np.round(normals, 9) + 0.0
    order = np.lexsort((r[:, 2], r[:, 1], r[:, 0]))
    ordered = r[order]
    first = np.ones(len(r), dtype=bool)
    first[1:] = np.any(ordered[1:] != ordered[:-1], axis=1)
    inv = np.empty(len(r), dtype=np.int64)
    inv[order] = np.cumsum(first) - 1
    return unit(ordered[first]), np.bincount(inv, weights=areas, minlength=int(first.sum()))


def group_views(
    mesh: RefinedMesh, seg: Segmentation, theta_t_deg: float, small_mm2: float, may_seed: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Views of regions: (view (R,) per region; axes (V, 3); minor (k,) the views opened by a
    region that may not seed, which only such regions joined).

    Regions that may seed first (``may_seed`` (R,) bool; default: not small), by area; each joins
    the view that stays most compatible (largest least cosine to the union's axis) if the union
    stays within theta_T, else opens a view. The others then join a view the same way; one that
    none takes opens a minor view (its lines are candidates like all others: the completion keeps
    them only where nothing else measures its facets).
    """
    cos_limit = math.cos(math.radians(theta_t_deg)) - 1e-12
    R = seg.region_count
    labelled = seg.label >= 0
    area = np.bincount(seg.label[labelled], weights=mesh.areas[labelled], minlength=R)
    seeds = area >= small_mm2 if may_seed is None else np.asarray(may_seed, dtype=bool)
    order = np.lexsort((np.arange(R), -area, ~seeds))
    facets_of = np.split(np.argsort(seg.label, kind="stable")[np.count_nonzero(~labelled):],
                         np.cumsum(np.bincount(seg.label[labelled], minlength=R))[:-1])  # fmt: skip
    view = np.full(R, -1, dtype=np.int64)
    members: list[tuple[np.ndarray, np.ndarray]] = []  # per view: unique normals, their areas
    minor: set[int] = set()
    for r in order:
        partway(0.0, "views: grouping regions into views")  # (where a newer request may stop the plan)
        f = facets_of[r]
        n_r, w_r = region_normals(mesh, f)
        best, best_cos = -1, cos_limit
        for v, (n_v, w_v) in enumerate(members):
            axis = unit(n_v.T @ w_v + n_r.T @ w_r)
            least = min(float((n_v @ axis).min()), float((n_r @ axis).min()))
            if least >= best_cos:
                best, best_cos = v, least
        if best >= 0:
            n_v, w_v = members[best]
            members[best] = _unique_normals(np.concatenate([n_v, n_r]), np.concatenate([w_v, w_r]))
            view[r] = best
        else:
            members.append((n_r, w_r))
            view[r] = len(members) - 1
            if not seeds[r]:
                minor.add(len(members) - 1)
    axes = np.array([unit(n.T @ w) for n, w in members]).reshape(-1, 3)
    return view, axes, np.array(sorted(minor), dtype=np.int64)


# ---------------------------------------------------------------------------------- completion


@dataclass(frozen=True, eq=False)
class _Chosen:
    """The completion's result: kept lines per candidate layer, facet labels, the report."""

    lines: tuple[LayerLines, ...]
    region_axes: np.ndarray
    label: np.ndarray
    completion: Completion


def _candidates(layers: list[Layer], first: int, params: ScanParams, caster: RayCaster, samples, normals: np.ndarray,
                model: SensorModel, housing: HousingCheck) -> tuple[list[LayerLines], list[cover.Candidate]]:  # fmt: skip
    """:func:`~workbench.plan.view_cover.candidates` of ``layers``, trimmed with ``TRIM_LINES``."""
    return view_cover.candidates(layers, first, params, caster, samples, normals, model, housing, TRIM_LINES)


@dataclass(frozen=True, eq=False)
class _Run:
    """One run of the cover and its completion rounds: kept candidates, the candidate layers' lines
    and candidates as the run left them, view axes, visible samples, kept lines, their views, the
    planned path length (mm), the completion rounds that added views, the candidates before the
    trim (its pool: layers' lines, candidates, visible, axes, view count), the visible area its lines
    measure (mm^2) and whether that reaches the target."""

    chosen: list[int]
    lls: list[LayerLines]
    cands: list[cover.Candidate]
    axes: np.ndarray
    visible: np.ndarray
    lines: tuple[LayerLines, ...]
    used_views: list[int]
    path_mm: float
    rounds: int
    pool: tuple
    planned_mm2: float
    need_mm2: float


def _path_length(lines: tuple[LayerLines, ...], params: ScanParams, safe_z_mm: float, obstacle: PartClearance) -> float:
    """Scan plus transit (mm) of the path through ``lines`` as the planner lays it (inf: no lines)."""
    return view_paths.laid(lines, params, safe_z_mm, obstacle)[1].path_length_mm if lines else math.inf


def complete(
    mesh: RefinedMesh, seg: Segmentation, params: ScanParams, target: float = cover.DEFAULT_TARGET,
    caster: RayCaster | None = None, samples: SurfaceSamples | None = None, part: Part | None = None,
    group_by_faces: bool = True,
) -> _Chosen:  # fmt: skip
    """Views, candidate lines, the greedy cover and its completion rounds (see the module).

    ``caster`` (of ``mesh``) and ``samples`` (:func:`~workbench.plan.cover.plan_samples` of the
    labelled facets) are built when not given. ``part``: the part of ``mesh``; with B-rep faces the
    views are grouped from whole faces (:mod:`workbench.plan.faceviews`) unless ``group_by_faces``
    is False (the triangles' grouping, as an STL of the part: its lines), and either way each face
    is labelled whole to one view where one admits it, and the split faces reported.
    """
    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    model = SensorModel.of_params(params)
    small = small_region_area_mm2(params)
    caster = caster or RayCaster(mesh.vertices, mesh.faces)
    scannable = np.flatnonzero(seg.label >= 0)
    samples = samples or cover.plan_samples(mesh, scannable)
    normals = mesh.normals[samples.facet]
    w = samples.weight
    safe_z = float(mesh.vertices[:, 2].max()) + params.clearance_mm
    obstacle = (  # the final path's (plan_views): direct transits where free
        scanner_clearance(part, params) if part is not None
        else part_clearance(mesh.vertices, mesh.faces, params.clearance_mm, housing_body(params))
    )  # fmt: skip
    units = grouping = None
    if part is not None and part.brep is not None and mesh.face_id is not None:  # B-rep faces: plan/faceviews.py
        units = face_units(part, mesh, seg.label, params, small)
        if group_by_faces:
            grouping = replace(seg, label=units.label, axes=np.zeros((len(units.face), 3)))
    grouping = grouping or seg
    view, all_axes, minor = group_views(mesh, grouping, params.theta_t_deg, small,
                                        None if grouping is seg else units.may_seed)
    view_of_facet = np.append(view, -1)[grouping.label]  # (label -1: no region, no view)
    facets_per_view = [np.flatnonzero(view_of_facet == v) for v in range(len(all_axes))]
    view_count = len(all_axes) - len(minor)
    timings["group"] = (time.perf_counter() - t0) * 1e3
    t = time.perf_counter()
    layers = view_layers(mesh, facets_per_view, all_axes, params)
    housing = housing_check(mesh, params_housing(params))
    lls, cands = _candidates(layers, 0, params, caster, samples, normals, model, housing)
    timings["candidates"] = (time.perf_counter() - t) * 1e3
    step("views: what is visible")
    # Visible at all: seen by a candidate line, else probed along the candidate axes.
    t = time.perf_counter()
    visible = np.zeros(len(w), dtype=bool)
    for c in cands:
        visible[c.sees] = True

    @functools.cache
    def probing() -> tuple[np.ndarray, int, cover.AxisVisibility]:
        """The probe axes (the views', the regions', their tilts; after the ``narrow`` every run may take, the
        wide run's) and their casts, made when first asked (often never: the candidate lines see it all)."""
        tilts = [tilted_axes(a, params.theta_t_deg) for a in seg.axes if np.linalg.norm(a) > 0.5]  # (finite, unit)
        probe_axes = cover.merge_axes(np.concatenate([all_axes, seg.axes, *tilts]))
        narrow = len(probe_axes)
        wide = [tilted_axes(a, params.theta_t_deg, *WIDE_TILTS) for a in all_axes if WIDE_TILTS and np.linalg.norm(a) > 0.5]
        probe_axes = np.concatenate([probe_axes, cover.merge_axes(np.concatenate([np.zeros((0, 3)), *wide]), known=probe_axes)])
        # Each (sample, probe axis) segment cast once, here and in the completion rounds of every run.
        return probe_axes, narrow, cover.AxisVisibility(caster, samples, normals, probe_axes, model.cos_limit, params.standoff_mm)

    rest = seen = np.flatnonzero(~visible)
    clear = np.zeros(0, dtype=bool)
    if len(rest):  # (then only where the tool clears the part; all True unless TOOL_CLEAR_VISIBLE)
        probe_axes, narrow, along = probing()
        seen = rest[along.at_all(rest, narrow)]
        clear = cover.tool_clear_visible(caster, samples, normals, probe_axes[:narrow], model.cos_limit, params.standoff_mm, housing, seen)
    visible[seen[clear]], tool_only = True, seen[~clear]  # (tool_only: seen only from views whose tool meets it)
    timings["visible"] = (time.perf_counter() - t) * 1e3

    # Shared by the runs (their first round is the same): what each probe axis sees of what is left
    # (by the left mask), what one sees of the visible (by the mask and the axis), each view's candidates.
    first_seen: dict[tuple[bytes, bool], np.ndarray] = {}
    whole_seen: dict[tuple[bytes, int], np.ndarray] = {}
    view_cands: dict[tuple[int, bytes], tuple[list[LayerLines], list[cover.Candidate]]] = {}

    def candidates_of_view(k: int, facets: np.ndarray, region: int, first: int):
        """Lines and candidates of the view of ``facets`` along probe axis ``k`` (region, first layer)."""
        key = (k, facets.tobytes())
        if key not in view_cands:
            probe_axes = probing()[0]
            view_cands[key] = _candidates(view_layers(mesh, [facets], probe_axes[k : k + 1], params), 0, params,
                                          caster, samples, normals, model, housing)  # fmt: skip
        v_lls, v_cands = view_cands[key]
        v_lls = [replace(ll, frame=replace(ll.frame, layer=replace(ll.frame.layer, region=region))) for ll in v_lls]
        return v_lls, [replace(c, layer=c.layer + first) for c in v_cands]

    same_choice: dict[tuple, _Run] = {}  # (id of its pool, its kept candidates) -> the run

    def run(axes_per_round: int, pool: tuple | None = None, price: int = 0, wide: bool = False) -> _Run:
        """The cover and its completion rounds with ``axes_per_round`` tilted views per round (none on a
        given ``pool``: candidate layers' lines, candidates, visible, view axes, view count), its
        transits priced by ``cover.PRICES[price]``; ``wide``: the completion may take the wide tilts too."""
        lls_r, cands_r, vis = list(lls), list(cands), visible.copy()
        axes_r, views_r = all_axes, len(facets_per_view)
        if pool is not None:
            lls_r, cands_r, vis, axes_r, views_r = list(pool[0]), list(pool[1]), pool[2].copy(), pool[3], pool[4]
        marked = [0]  # candidates whose samples are in ``vis`` already
        need = [target]  # the cover's target (a share of the visible): lower where the candidates cannot reach it

        def select() -> list[int]:  # (and a step of the progress, where a newer request may stop the plan)
            step(f"views: cover run {len(same_choice) + 1}")
            for c in cands_r[marked[0]:]:
                vis[c.sees] = True
            marked[0] = len(cands_r)
            join = np.array([ll.effective_width_mm for ll in lls_r])
            centres = np.array([0.5 * (ll.starts + ll.ends).mean(axis=0) + params.standoff_mm * ll.frame.layer.axis
                                if ll.count else np.zeros(3) for ll in lls_r])  # fmt: skip
            axes_l = np.array([ll.frame.layer.axis for ll in lls_r]).reshape(-1, 3)
            transit, tree = cover.transit_price(price, centres, axes_l, params.clearance_mm, safe_z)
            need[0] = cover.reachable_target(cands_r, w, vis, target, REACH_TARGET)
            return cover.select_lines(cands_r, w, vis, need[0], join, transit, 2.0 * params.clearance_mm, tree)

        chosen = select()
        rounds = 0
        for _ in range((WIDE_ROUNDS if wide else COMPLETION_ROUNDS) if pool is None else 0):
            covered = np.zeros(len(w), dtype=bool)
            for c in chosen:
                covered[cands_r[c].sees] = True
            left = vis & ~covered
            if float(w[covered & vis].sum()) >= target * float(w[vis].sum()) - 1e-9 or not left.any():
                break
            probe_axes, narrow, along = probing()
            key = (np.packbits(left).tobytes(), wide)
            if key not in first_seen:  # (the first round is the same for every run; the wide run's adds axes)
                first_seen[key] = along.along(left, np.arange(len(probe_axes) if wide else narrow))
            seen = first_seen[key]
            gain = w[left] @ seen[left]  # (seen is False outside what is left)
            top = [int(k) for k in np.argsort(-gain, kind="stable")[:axes_per_round] if gain[k] > 0]
            if not top:
                break
            new_facets = [pooled.view_facets(samples, seen[:, k], mesh, probe_axes[k], params.theta_t_deg) for k in top]
            if WHOLE_COMPLETION_VIEWS:  # each axis also as a view of all it sees, not only what is left
                vis_key = np.packbits(vis).tobytes()
                todo = [k for k in top if (vis_key, k) not in whole_seen]
                if todo:
                    seen_all = along.along(vis, todo)
                    whole_seen.update({(vis_key, k): seen_all[:, i] for i, k in enumerate(todo)})
                new_facets += [pooled.view_facets(samples, whole_seen[(vis_key, k)], mesh, probe_axes[k],
                                                  params.theta_t_deg) for k in top]  # fmt: skip
                top = top + top
            axes_r = np.concatenate([axes_r, probe_axes[top]])
            for k, facets in zip(top, new_facets, strict=True):
                if len(facets):
                    more_lls, more = candidates_of_view(k, facets, views_r, len(lls_r))
                    lls_r += more_lls
                    cands_r += more
                views_r += 1
            rounds += 1
            chosen = select()
        grown = (list(lls_r), list(cands_r), vis.copy(), axes_r, views_r)
        if (id(pool), tuple(sorted(chosen))) in same_choice:  # (a pool's run choosing the same lines: its path)
            return same_choice[(id(pool), tuple(sorted(chosen)))]
        if TRIM_LINES and chosen:
            lls_r, trimmed = trim.trim_to_needed(
                lls_r, np.array([cands_r[c].layer for c in chosen]), np.array([cands_r[c].line for c in chosen]),
                [cands_r[c].sees for c in chosen], samples.points, len(w), trim.margin_mm(params.step_mm))  # fmt: skip
            for c, sees in zip(chosen, trimmed, strict=True):
                cands_r[c] = replace(cands_r[c], sees=sees,
                                     length_mm=trim.line_length(lls_r[cands_r[c].layer], cands_r[c].line))  # fmt: skip
        out_lines, used_views = kept_lines(lls_r, [cands_r[c] for c in chosen])
        path_mm = _path_length(out_lines, params, safe_z, obstacle)
        measured = np.zeros(len(w), dtype=bool)
        for c in chosen:
            measured[cands_r[c].sees] = True
        planned = float(w[measured & vis].sum())
        out = _Run(chosen=chosen, lls=lls_r, cands=cands_r, axes=axes_r, visible=vis, lines=out_lines,
                   used_views=used_views, path_mm=path_mm, rounds=rounds, pool=grown, planned_mm2=planned,
                   need_mm2=need[0] * float(w[vis].sum()))  # fmt: skip
        same_choice[(id(grown), tuple(sorted(chosen)))] = out
        return out

    def union_pool(a: tuple, b: tuple) -> tuple:
        """The candidates of two runs' pools together (b's views after a's)."""
        n0, c0, v0 = len(lls), len(cands), len(facets_per_view)
        shift_v, shift_l = a[4] - v0, len(a[0]) - n0
        b_lls = [replace(ll, frame=replace(ll.frame, layer=replace(ll.frame.layer, region=ll.frame.layer.region + shift_v)))
                 for ll in b[0][n0:]]  # fmt: skip
        b_cands = [replace(c, layer=c.layer + shift_l) for c in b[1][c0:]]
        return (a[0] + b_lls, a[1] + b_cands, a[2] | b[2], np.concatenate([a[3], b[3][v0:]]), a[4] + b[4] - v0)

    # Runs that reach the target first, by path length; else the most coverage (the first of equals).
    def reaching(rs: list[_Run]) -> list[bool]:
        """Whether each run measures its own need and the highest but the wide runs' (``REACH_SLACK`` less)."""
        need_mm2 = max(r.need_mm2 for r in [r for r in rs if not any(r is x for x in wide_runs)] or rs)
        need_mm2 -= REACH_SLACK * float(w[visible].sum()) + 1e-9
        return [r.planned_mm2 >= max(need_mm2, r.need_mm2 * (1.0 - 1e-9) - 1e-9) for r in rs]

    def pick(rs: list[_Run]) -> _Run:
        ok = reaching(rs)
        return min(rs, key=lambda r: (0.0, r.path_mm) if ok[rs.index(r)] else (1.0, -r.planned_mm2))

    t = time.perf_counter()
    runs, wide_runs = [run(COMPLETION_AXES[0])], []  # (the runs the completion may take the wide tilts in)
    if runs[0].rounds:  # (without a completion round every run is the same)
        runs += [run(k) for k in COMPLETION_AXES[1:]]
        if UNION_RUN:
            pool = runs[0].pool
            for other in runs[1:]:
                pool = union_pool(pool, other.pool)
            runs.append(run(0, pool))
        kept = pick(runs)  # the wide run only where the moves are longer than the scanning (issue 9's aim)
        probe_axes, narrow, _ = probing()
        if len(probe_axes) > narrow and kept.path_mm > 2.0 * sum(kept.cands[c].length_mm for c in kept.chosen):
            wide_runs.append(run(COMPLETION_AXES[-1], wide=True))
        runs += wide_runs
    best, merged = pick(runs), 0
    for _ in range(MERGE_ROUNDS):  # kept views of near axes merged into one view each, a run on the pool with them
        extra = view_merge.merged_views(best, params.theta_t_deg * MERGE_FRACTION, samples, w)
        if not extra:
            break
        runs.append(run(0, view_merge.merged_pool(best.pool, extra, lambda axis, facets, first: _candidates(
            view_layers(mesh, [facets], axis[None], params), first, params, caster, samples, normals, model, housing))))
        merged += 1
        if pick([best, runs[-1]]) is best:
            break
        best = runs[-1]
    best = pick(runs)
    if view_cover.forced_choice(best.pool[1], w, best.pool[2], best.need_mm2, best.chosen):
        runs += [best] * (len(cover.PRICES) - 1)  # (no price can make the cover keep other lines)
    else:
        runs += [run(0, best.pool, price) for price in range(1, len(cover.PRICES))]  # (the kept run's, priced otherwise)
    best = pick(runs)
    chosen, lls, cands, all_axes, visible = best.chosen, best.lls, best.cands, best.axes, best.visible
    out_lines, used_views = best.lines, best.used_views
    new_id = {v: k for k, v in enumerate(used_views)}
    timings["select"] = (time.perf_counter() - t) * 1e3
    base = len(runs) - merged - len(cover.PRICES) + 1 - len(wide_runs)
    names = [f"{k} views a round" for k in COMPLETION_AXES][:base] + ["both together"][: max(base - len(COMPLETION_AXES), 0)]
    names += [f"{COMPLETION_AXES[-1]} views a round, tilted up to theta_T"] * len(wide_runs)
    names += [f"near views merged ({k + 1})" for k in range(merged)]
    names += [f"the kept run's candidates, transits priced {price}" for price in cover.PRICES[1:]]
    completion_runs = {"runs": names, "path_mm": [round(r.path_mm, 1) for r in runs],
                       "reached_target": reaching(runs), "kept": names[runs.index(best)]}  # fmt: skip

    # Facet labels: the region whose kept lines measure most of the facet.
    R = len(used_views)
    measured = np.zeros((mesh.facet_count, max(R, 1)))
    covered = np.zeros(len(w), dtype=bool)
    for c in chosen:
        s = cands[c].sees
        region = new_id[lls[cands[c].layer].frame.layer.region]
        np.add.at(measured[:, region], samples.facet[s], w[s])
        covered[s] = True
    measured = pooled.spread_measured(measured, samples, mesh, all_axes[used_views], params.theta_t_deg)  # (dense meshes)
    label = np.where(measured.max(axis=1) > 0, np.argmax(measured, axis=1), -1).astype(np.int64)
    if units is not None:  # each face whole to one view where one admits it
        label = whole_face_labels(mesh, label, measured, all_axes[used_views], params.theta_t_deg, len(units.whole))
    missing = scannable[label[scannable] < 0]  # (np.setdiff1d: scannable is sorted)
    measurable = np.zeros(len(w), dtype=bool)  # what some candidate line measures, its tool clear of the part
    measurable[np.concatenate([c.sees for c in cands] or [np.zeros(0, dtype=np.int64)])] = True
    unscanned = unscanned_features(mesh, missing, samples, visible, tool_only)
    completion = Completion(
        scannable_area_mm2=float(mesh.areas[scannable].sum()), visible_area_mm2=float(w[visible].sum()),
        planned_area_mm2=float(w[covered & visible].sum()), target=float(target), unscanned=tuple(unscanned),
        candidate_lines=len(cands), kept_lines=len(chosen), views=view_count, orientations=views_report.orientation_count(out_lines), small_region_mm2=small,
        split_gap_mm=split_gap_mm(params), samples=int(len(w)),
        timings_ms={**timings, "total": (time.perf_counter() - t0) * 1e3},
        faces={} if units is None else face_split_report(mesh, label, all_axes[used_views], params.theta_t_deg, units),
        runs=completion_runs, measurable_area_mm2=float(w[measurable & visible].sum()), cover_target=best.need_mm2 / max(float(w[visible].sum()), 1e-12),
    )  # fmt: skip
    return _Chosen(lines=tuple(out_lines), region_axes=all_axes[used_views].copy(), label=label, completion=completion)


# ------------------------------------------------------------------------------------- planner

_CACHE: dict[str, OrderedDict[tuple, object]] = {}
_CACHE_LOCK = threading.Lock()
_CACHE_SIZE = 4


def _cached(stage: str, key: tuple, compute):
    """(value, reused) of ``compute()`` under an LRU of four entries per stage (thread-safe)."""
    with _CACHE_LOCK:
        store = _CACHE.setdefault(stage, OrderedDict())
        if key in store:
            store.move_to_end(key)
            return store[key], True
    value = compute()
    with _CACHE_LOCK:
        store[key] = value
        while len(store) > _CACHE_SIZE:
            store.popitem(last=False)
    return value, False


def clear_cache() -> None:
    """Forget every cached ``views`` stage (the bench times cold plans with it)."""
    with _CACHE_LOCK:
        _CACHE.clear()


def plan_views(part: Part, params: ScanParams | None = None, target: float = cover.DEFAULT_TARGET):
    """Plan ``part`` with the ``views`` method: a Plan whose ``completion`` holds the coverage report.

    Stages cached (LRU of four each) on the part and the parameters they read: ``refine`` (w),
    ``segment`` (theta_T, scan_all), ``probe`` (the ray caster and the surface samples: w,
    scan_all), ``lines`` (the views, candidates and the cover: all of the above, h, H, step,
    clearance), ``viewpoints``; the path always re-runs (timing ``path``: with the kept path's laying)."""
    p = params or ScanParams()
    timings: dict[str, float] = {}
    hits: list[str] = []

    def stage(name: str, key: tuple, compute):
        t = time.perf_counter()
        value, reused = _cached(name, key, compute)
        timings[name] = 0.0 if reused else (time.perf_counter() - t) * 1e3
        if reused:
            hits.append(name)
        return value

    k_refine = (part.key, p.scan_width_mm)
    k_segment = (*k_refine, p.theta_t_deg, p.scan_all)
    mesh = stage("refine", k_refine, lambda: refine(part, p.scan_width_mm))
    divided = stage("segment", k_segment, lambda: segment(mesh, p.theta_t_deg, p.scan_all))
    # The region choice (plan/select.py) leaves regions out before the views are chosen.
    k_choice = (p.min_region_mm2, p.skip_facets, p.only_facets)
    seg, choice = stage("select", (*k_segment, *k_choice), lambda: select_regions(mesh, divided, p, part))
    # The ray caster and the samples depend on the mesh and the facets to scan only.
    probe = stage("probe", (*k_refine, p.scan_all, *k_choice), lambda: (
        RayCaster(mesh.vertices, mesh.faces, normals=mesh.normals), cover.plan_samples(mesh, np.flatnonzero(seg.label >= 0))))  # fmt: skip
    k_lines = (*k_segment, *k_choice, p.depth_of_field_mm, p.standoff_mm, p.step_mm, p.clearance_mm, float(target),
              p.scanner_housing)

    def lines_stage():
        chosen = complete(mesh, seg, p, target, caster=probe[0], samples=probe[1], part=part)
        if part.brep is not None:  # with B-rep faces and without (the STL's plan): the better kept
            plain = complete(mesh, seg, p, target, caster=probe[0], samples=probe[1], part=part, group_by_faces=False)
            z = float(part.vertices[:, 2].max()) + p.clearance_mm
            obstacle = scanner_clearance(part, p)  # the final path's transits (below)
            chosen, faces = keep_if_better(chosen, plain, lambda c: _path_length(c.lines, p, z, obstacle))
            chosen = replace(chosen, completion=replace(chosen.completion, faces=faces))
        R = len(chosen.region_axes)
        seeds = np.zeros(R, dtype=np.int64)
        for r in range(R):
            f = np.flatnonzero(chosen.label == r)
            if len(f):
                seeds[r] = int(f[np.argmax(mesh.normals[f] @ chosen.region_axes[r])])
        views_seg = Segmentation(
            label=chosen.label, axes=chosen.region_axes, seeds=seeds, theta_max_deg=seg.theta_max_deg,
            rounds=seg.rounds, excluded=seg.excluded, merged=max(seg.region_count - R, 0),
        )  # fmt: skip
        spread = np.zeros(R)
        for r in range(R):
            h = [ll.frame.layer.triangles @ ll.frame.layer.axis for ll in chosen.lines if ll.frame.layer.region == r]
            if h:
                spread[r] = float(np.ptp(np.concatenate([x.ravel() for x in h])))
        layers = Layers(layers=tuple(ll.frame.layer for ll in chosen.lines), depth_spread_mm=spread, split_facets=0)
        return views_seg, layers, chosen.lines, chosen.completion

    counted = span(0.06, 0.97, steps=PROGRESS_STEPS * (1 + (part.brep is not None)))(lines_stage)  # (the progress)
    seg_v, layers, lines, completion = stage("lines", k_lines, counted)
    safe_z, obstacle = float(part.vertices[:, 2].max()) + p.clearance_mm, scanner_clearance(part, p)
    t = time.perf_counter()
    laid_vp, laid_path = view_paths.laid(lines, p, safe_z, obstacle)  # (the kept run's: laid once)
    laying_ms = view_paths.laid_ms(lines, p, safe_z, obstacle) if "lines" not in hits else (time.perf_counter() - t) * 1e3
    timings["lines"] -= laying_ms if "lines" not in hits else 0.0
    # The cover keeps no line whose housing meets the part; a kept line trimmed after it is checked again.
    viewpoints, layers, housing = stage("viewpoints", k_lines, lambda: leave_out_contacts(
        part, laid_vp, lambda kept: view_paths.gated(kept, p), layers, params_housing(p)))  # fmt: skip
    lines = viewpoints.lines
    t = time.perf_counter()
    path = view_paths.final(viewpoints, laid_path if viewpoints is laid_vp else None, p, safe_z, obstacle)
    timings["path"] = laying_ms + (time.perf_counter() - t) * 1e3
    timings["lines"] += timings.pop("probe")  # the ray caster and samples serve the completion
    timings["layers"] = timings["rectangles"] = 0.0  # (inside "lines": the completion lays them)
    timings["total"] = sum(timings[s] for s in STAGES)
    timings["housing"] = 0.0 if "viewpoints" in hits else housing.ms  # (inside "viewpoints")
    return Plan(
        part=part, params=p, mesh=mesh, segmentation=seg_v, layers=layers, frames=tuple(ll.frame for ll in lines),
        lines=lines, viewpoints=viewpoints, path=path, timings_ms=timings, method="views",
        cached=tuple(hits), completion=completion, choice=choice, housing=housing,
    )  # fmt: skip
