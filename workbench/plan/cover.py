"""Coverage-driven completion (beyond the article): which candidate lines to keep so that the plan
measures the target share of what any admissible view can see.

- The scannable facets are sampled area-uniformly (:func:`~workbench.plan.visibility.sample_surface`,
  ``SAMPLE_SPACING_MM``, about ``MAX_PLAN_SAMPLES`` samples at most, at least one per facet on a mesh
  of at most that many facets; a denser mesh's small facets pooled, :func:`plan_samples`).
- **Visible at all**: a sample is visible when some candidate line measures it (the lines whose tool
  meets the part measure nothing), or some candidate view axis within theta_T of its facet's
  normal has a free segment from the sample to the laser source H along the axis
  (:meth:`~workbench.plan.visibility.RayCaster.blocked`) and the scanner's tool, the laser source
  there, clears the part (:func:`tool_clear_visible`: a view no robot can take is not admissible;
  what only such views see is reported as ``housing``, not left to the cover). The
  candidate axes are the views' axes, the region axes and their tilts within theta_T
  (:func:`~workbench.plan.visibility.tilted_axes`), merged within ``AXIS_MERGE_DEG``. The planner
  casts each (sample, axis) segment once (:class:`AxisVisibility`): the completion rounds of every
  run ask again with other masks.
- **What a line sees** (:func:`line_sees`): the sensor model of the simulator
  (:func:`~workbench.plan.visibility.sweep_line`: between two profiles, inside the fan, in the depth
  window, within theta_T) at the line's trigger-on viewpoints, and a free ray from the laser source
  of the nearest profile to the sample.
- **Selection** (:func:`select_lines`): greedy weighted set cover. Each step takes the line with the
  most still-unmeasured visible area per mm of cost (its length, one effective width for the move
  to it, and, if its layer has no line yet, the transit from the nearest layer with one: the
  straight move between their viewpoints, :func:`straight_transits`, as the path mostly runs it),
  until the measured share of the visible area reaches the target (default 99 %). Then
  lines whose area the others measure are dropped again (most costly first: length, move and, for
  a line alone in its layer, that layer's transit) while the target holds, and each opened layer,
  fewest lines first, is closed (its lines out, the greedy refills from the others) where the
  selection's cost (lines plus the spanning tree of the opened layers' transits, :func:`tree_mm`)
  falls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import sparse

from workbench.frames import make_pose
from workbench.plan.lines import LayerLines, sample_viewpoints
from workbench.plan.ordering import transit_costs
from workbench.plan.visibility import RayCaster, SensorModel, SurfaceSamples, sample_surface, sweep_line
from workbench.progress import partway

__all__ = ["SurfaceSamples"]

SAMPLE_SPACING_MM = 2.0
MAX_PLAN_SAMPLES = 15_000
AXIS_MERGE_DEG = 2.0
DEFAULT_TARGET = 0.99


def plan_samples(mesh, facets: np.ndarray) -> SurfaceSamples:
    """Area-uniform samples of ``facets`` (seed 0) for the planner's coverage estimate: at least one
    per facet while they number at most ``MAX_PLAN_SAMPLES``; beyond that (a dense mesh) the facets
    smaller than the sample cell are pooled (``sample_surface``'s ``pool_small``), so the samples, and
    the casts and the cover on them, follow the area, not the facet count (``plan/pooled.py``: the
    facets left without a sample)."""
    return sample_surface(
        mesh.vertices, mesh.faces, facets, spacing_mm=SAMPLE_SPACING_MM, seed=0, max_samples=MAX_PLAN_SAMPLES,
        pool_small=len(facets) > MAX_PLAN_SAMPLES, normals=mesh.normals, areas=mesh.areas,
    )


def merge_axes(axes: np.ndarray, limit_deg: float = AXIS_MERGE_DEG, known: np.ndarray | None = None) -> np.ndarray:
    """Unit axes (k, 3) with near-duplicates (within ``limit_deg``) dropped, first kept; with ``known``
    (j, 3, unit): also those near a known axis (the rows a greedy merge of ``known`` then ``axes`` adds)."""
    cos = math.cos(math.radians(limit_deg))
    a = np.asarray(axes, dtype=float).reshape(-1, 3)
    norm = np.linalg.norm(a, axis=1)
    ok = np.isfinite(a).all(axis=1) & (norm >= 1e-9)  # a degenerate axis (a region whose normals cancel) is no view
    a = a[ok] / norm[ok, None]
    if known is not None and len(known):
        a = a[(a @ np.asarray(known, dtype=float).T).max(axis=1) < cos]
    near, keep = a @ a.T >= cos, np.ones(len(a), dtype=bool)
    for i in range(len(a)):  # (greedy in order: a kept row drops the later rows near it)
        if keep[i]:
            keep[i + 1 :] &= ~near[i, i + 1 :]
    return a[keep]


def visible_along(
    caster: RayCaster, samples: SurfaceSamples, normals: np.ndarray, axes: np.ndarray, cos_limit: float,
    standoff_mm: float, within: np.ndarray | None = None,
) -> np.ndarray:  # fmt: skip
    """(S, K) bool: sample s seen along axis k (facet within the limit, segment to H along k free).

    Only samples in ``within`` (mask (S,), default all) are tested; the rest are False.
    """
    S, K = len(samples.points), len(axes)
    out = np.zeros((S, K), dtype=bool)
    test = np.ones(S, dtype=bool) if within is None else np.asarray(within, bool)
    for k, a in enumerate(axes):
        idx = np.flatnonzero(test & (normals @ a >= cos_limit - 1e-12))
        if len(idx):
            p = samples.points[idx]
            out[idx, k] = ~caster.blocked(p + standoff_mm * a, p, own_facet=samples.facet[idx])
    return out


def visible_at_all(
    caster: RayCaster, samples: SurfaceSamples, normals: np.ndarray, axes: np.ndarray, cos_limit: float,
    standoff_mm: float,
) -> np.ndarray:  # fmt: skip
    """(S,) bool: some axis sees the sample; axes are tried in order, each only on samples not yet seen."""
    seen = np.zeros(len(samples.points), dtype=bool)
    for a in axes:
        idx = np.flatnonzero(~seen & (normals @ a >= cos_limit - 1e-12))
        if len(idx):
            p = samples.points[idx]
            seen[idx] = ~caster.blocked(p + standoff_mm * a, p, own_facet=samples.facet[idx])
    return seen


#: The visible area is what some admissible view sees with the scanner's tool clear of the part
#: (:func:`tool_clear_visible`); False: past the part only (the tool not checked).
TOOL_CLEAR_VISIBLE = True
#: Turns of the scanner about its axis (deg) tried at a probed view: its tool is not symmetric about it.
TOOL_ROLLS_DEG = (0.0, 90.0, 180.0, 270.0)
#: Per sample, the tool is tried at this many free views at most (best incidence first).
TOOL_VIEWS = 8
#: The tool is tested at one sample per cube of this edge (mm) and facet normal (twice the samples'
#: spacing; 8 mm halves the time on housing, its answers differing in 0.4 % of the samples tested,
#: but its plan measures 98.96 % of the visible area instead of 99.06 %).
TOOL_CELL_MM = 4.0
#: Sample x axis cosines per block of :func:`tool_clear_visible` (bounded memory: about 32 MB each array).
TOOL_BLOCK_CELLS = 2**22


def tool_clear_visible(
    caster, samples: SurfaceSamples, normals: np.ndarray, axes: np.ndarray, cos_limit: float, standoff_mm: float,
    housing, which: np.ndarray, max_views: int = TOOL_VIEWS,
) -> np.ndarray:  # fmt: skip
    """(n,) bool: of the samples numbered ``which`` (n,), those some admissible view sees with the
    scanner's tool clear of the part: an axis of ``axes`` (K, 3) within the limit of the facet's
    normal whose segment to H is free (:func:`visible_at_all`'s test), where ``housing`` (a
    :class:`~workbench.plan.housing.HousingCheck`) finds no contact with the laser source at H
    along the axis, the scanner turned by one of ``TOOL_ROLLS_DEG`` about it. Each sample's axes
    are tried best incidence first, the tool at its first ``max_views`` free ones (the rest count as
    blocked: a view nearer grazing seldom clears a tool the better ones hit). The tool is tested at one
    sample per cell of ``TOOL_CELL_MM`` and facet normal, its answer its cell's. All True without
    ``TOOL_CLEAR_VISIBLE`` (the samples are taken as seen: the caller's test)."""
    which = np.asarray(which, dtype=np.int64)
    a = np.asarray(axes, dtype=float).reshape(-1, 3)
    if not TOOL_CLEAR_VISIBLE:
        return np.ones(len(which), dtype=bool)
    if not len(which) or not len(a):
        return np.zeros(len(which), dtype=bool)
    # One representative per cell of TOOL_CELL_MM and facet normal (to 0.05): the tool's contact
    # changes little over a few mm; the representative's answer is its group's.
    cell = np.floor(samples.points[which] / TOOL_CELL_MM).astype(np.int64)
    turn = np.round(normals[which] * 20.0).astype(np.int64)
    _, rep, group = np.unique(np.hstack([cell, turn]), axis=0, return_index=True, return_inverse=True)
    return _tool_clear(caster, samples, normals, a, cos_limit, standoff_mm, housing, which[rep], max_views)[
        group.reshape(-1)]


def _tool_clear(caster, samples, normals, a, cos_limit, standoff_mm, housing, which, max_views) -> np.ndarray:
    """:func:`tool_clear_visible` of every sample of ``which`` (no groups). Each sample's views (its
    first ``max_views`` free axes, each at every roll, in that order) are tried in waves: wave w tries
    the w-th view of every sample no earlier view cleared, all in one housing check."""
    out = np.zeros(len(which), dtype=bool)
    R = _scanner_rotations(a)  # (K, rolls, 3, 3)
    stages, rolls = _witness_stages(housing), R.shape[1]
    block = max(1, TOOL_BLOCK_CELLS // len(a))
    for b in range(0, len(which), block):
        idx = which[b : b + block]
        views = _free_views(caster, samples, normals, a, cos_limit, standoff_mm, idx, max_views)
        done = np.zeros(len(idx), dtype=bool)
        for w in range(max_views * rolls):
            rows = np.flatnonzero(~done & (views[:, w // rolls] >= 0))
            if not len(rows):  # (a sample's free views come first: none here, none further on)
                break
            k = views[rows, w // rolls]
            T = make_pose(R[k, w % rolls], samples.points[idx[rows]] + standoff_mm * a[k])
            hit = _witnessed(caster, stages, T)  # (certain contacts: no fcl test)
            hit[~hit] = housing.contacts(T[~hit])
            done[rows[~hit]] = True
        out[b : b + block] = done
    return out


def _free_views(caster, samples, normals, a, cos_limit, standoff_mm, idx, max_views) -> np.ndarray:
    """(n, max_views) int: of the samples numbered ``idx`` (n,), the axes (rows of ``a``) within the
    limit of the facet's normal whose segment to H is free, best incidence first, the first
    ``max_views`` of them; -1 past the last."""
    cos = normals[idx] @ a.T  # (n, K)
    order = np.argsort(-cos, axis=1, kind="stable")
    admissible = np.take_along_axis(cos, order, axis=1) >= cos_limit - 1e-12
    views = np.full((len(idx), max_views), -1, dtype=np.int64)
    tries = np.zeros(len(idx), dtype=np.int64)
    for j in range(a.shape[0]):
        rows = np.flatnonzero(admissible[:, j] & (tries < max_views))
        if not len(rows):  # (sorted by incidence: a row not admissible here is not further on)
            break
        k = order[rows, j]
        p = samples.points[idx[rows]]
        free = ~caster.blocked(p + standoff_mm * a[k], p, own_facet=samples.facet[idx[rows]])
        rows, k = rows[free], k[free]
        views[rows, tries[rows]] = k
        tries[rows] += 1
    return views


_ROTATIONS: dict[bytes, np.ndarray] = {}


def _scanner_rotations(a: np.ndarray) -> np.ndarray:
    """(K, rolls, 3, 3): the scanner looking along -axis for each of ``a`` (K, 3), turned by each of
    ``TOOL_ROLLS_DEG`` (the last few axis sets' kept: re-plans ask again)."""
    from workbench.frames import scanner_rotation
    from workbench.plan.rectangles import plane_basis

    key = np.ascontiguousarray(a).tobytes() + np.asarray(TOOL_ROLLS_DEG, dtype=float).tobytes()
    R = _ROTATIONS.get(key)
    if R is None:
        rad = np.radians(TOOL_ROLLS_DEG)
        R = np.empty((len(a), len(rad), 3, 3))
        for k, ax in enumerate(a):
            u, v = plane_basis(ax)
            for j, r in enumerate(rad):
                R[k, j] = scanner_rotation(-ax, np.cos(r) * u + np.sin(r) * v)
        if len(_ROTATIONS) >= 4:
            _ROTATIONS.pop(next(iter(_ROTATIONS)))
        _ROTATIONS[key] = R
    return R


def _witness_stages(housing) -> list[tuple[np.ndarray, np.ndarray]]:
    """(T_scanner_shape (4, 4), segments (s, 2, 3)) of ``housing``'s shapes, in the order cast:
    per shape its inner segments (a box's diagonals and axes, a cylinder's all) first, then a box's
    segments over its faces (``tool_geometry.witness_segments``, the first 7 inside the shape), for
    the poses the inner ones found no contact at."""
    from workbench.plan.tool_geometry import witness_segments

    stages = []
    for shape in housing.housing.all_shapes():
        seg = witness_segments(shape, 0.99 * housing.limit_mm)  # (the check's rule: within the limit is a contact)
        stages += [(shape.T_scanner_shape, s) for s in (seg[:7], seg[7:]) if len(s)]
    return stages


def _witnessed(caster, stages, T: np.ndarray) -> np.ndarray:
    """(n,) bool: at scanner poses ``T`` (n, 4, 4) a triangle of the part crosses a segment of
    ``stages`` (:func:`_witness_stages`): one inside a shape of the tool or over a box's face nearer
    it than the check's limit: a certain contact. Each stage is cast only at the poses the earlier
    ones found none at."""
    from workbench.plan.tool_geometry import crossed

    found = np.zeros(len(T), dtype=bool)
    v, f = np.asarray(caster.vertices, dtype=float), np.asarray(caster.faces)
    for T_shape, seg in stages:
        rows = np.flatnonzero(~found)
        if not len(rows):
            break
        S = T[rows] @ T_shape
        turn, at = S[:, :3, :3].transpose(0, 2, 1), S[:, None, :3, 3]  # (the segments' ends: seg @ R^T + t)
        a, b = ((seg[:, e] @ turn + at).reshape(-1, 3) for e in (0, 1))
        found[rows[crossed(caster, v, f, a, b).reshape(len(rows), -1).any(axis=1)]] = True
    return found


#: At most this many rays a cast of :class:`AxisVisibility` (bounded memory).
RAY_BATCH = 500_000


class AxisVisibility:
    """:func:`visible_along` and :func:`visible_at_all` of fixed ``samples`` and ``axes`` (K, 3), each
    (sample, axis) segment cast once, when first asked (the completion asks again with other masks)."""

    def __init__(self, caster: RayCaster, samples: SurfaceSamples, normals: np.ndarray, axes: np.ndarray,
                 cos_limit: float, standoff_mm: float) -> None:  # fmt: skip
        self.caster, self.samples, self.standoff_mm = caster, samples, float(standoff_mm)
        self.axes = np.asarray(axes, dtype=float).reshape(-1, 3)
        self.normals, self.cos_limit = normals, float(cos_limit)
        S, K = len(samples.points), len(self.axes)
        self._admissible = np.zeros((K, S), dtype=bool)  # (K, S): the facet within the limit of the axis
        self._admitted = np.zeros(K, dtype=bool)  # its row made (a plan often asks few axes, or none)
        self.known = np.zeros((K, S), dtype=bool)  # cast already
        self.free = np.zeros((K, S), dtype=bool)  # the segment to H along the axis is free

    def admissible(self, ks: np.ndarray | int) -> np.ndarray:
        """(k, S) bool ((S,) for one axis ``ks``): the samples whose facet is within the limit of the axes."""
        for k in np.reshape(ks, -1)[~self._admitted[ks].reshape(-1)].tolist():
            self._admissible[k] = self.normals @ self.axes[k] >= self.cos_limit - 1e-12
            self._admitted[k] = True
        return self._admissible[ks]

    def _cast(self, k: np.ndarray | int, idx: np.ndarray) -> None:
        """Cast the segments of samples ``idx`` (admissible, not known) along axes ``k`` (one or one each)."""
        p = self.samples.points[idx]
        a = self.axes[k]
        self.free[k, idx] = ~self.caster.blocked(p + self.standoff_mm * a, p, own_facet=self.samples.facet[idx])
        self.known[k, idx] = True

    def along(self, within: np.ndarray | None = None, axes: np.ndarray | None = None) -> np.ndarray:
        """(S, k) bool: :func:`visible_along` of the axes numbered ``axes`` (default all) on ``within``."""
        ks = np.arange(len(self.axes)) if axes is None else np.asarray(axes, dtype=np.int64)
        test = np.ones(len(self.samples.points), dtype=bool) if within is None else np.asarray(within, bool)
        ask = test[None, :] & self.admissible(ks)  # (k, S)
        rows, idx = np.nonzero(ask & ~self.known[ks])
        for b in range(0, len(idx), RAY_BATCH):  # (batches of rays across the axes)
            self._cast(ks[rows[b : b + RAY_BATCH]], idx[b : b + RAY_BATCH])
        return (ask & self.free[ks]).T

    def at_all(self, which: np.ndarray, axes: int | None = None) -> np.ndarray:
        """(n,) bool: :func:`visible_at_all` of the samples numbered ``which`` (n,) along the first
        ``axes`` axes (default all)."""
        seen = np.zeros(len(self.samples.points), dtype=bool)
        todo = np.zeros_like(seen)
        todo[which] = True
        count = len(self.axes) if axes is None else axes
        for k in range(count):
            partway(k / count, f"views: what is visible along {count} axes")  # (workbench.progress)
            idx = np.flatnonzero(todo & ~seen & self.admissible(k))
            if len(idx):
                cast = idx[~self.known[k, idx]]
                if len(cast):
                    self._cast(k, cast)
                seen[idx] = self.free[k, idx]
        return seen[which]


def line_poses(ll: LayerLines, step_mm: float, standoff_mm: float) -> list[np.ndarray]:
    """Per line of a layer, the (n, 4, 4) scanner poses of its trigger-on viewpoints."""
    from workbench.plan.lines import gate_viewpoints

    vp = gate_viewpoints(sample_viewpoints((ll,), step_mm, standoff_mm))
    R = ll.frame.R_part_scanner
    out = []
    for i in range(ll.count):
        lo, n = int(vp.line_first[0][i]), int(vp.line_count[0][i])
        on = vp.trigger[lo : lo + n]
        pos = vp.positions[lo : lo + n][on]
        out.append(make_pose(np.broadcast_to(R, (len(pos), 3, 3)), pos))
    return out


def line_sees(
    caster: RayCaster, samples: SurfaceSamples, normals: np.ndarray, poses: np.ndarray, model: SensorModel,
    candidates: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """Indices of the samples (among ``candidates``) that the line with scanner poses (P, 4, 4)
    measures: the sweep test, then a free ray from the nearest profile's laser source."""
    if len(poses) == 0 or len(candidates) == 0:
        return np.zeros(0, dtype=np.int64)
    sw = sweep_line(samples.points[candidates], normals[candidates], poses, model)
    ok = np.flatnonzero(sw.ok)
    if not len(ok):
        return np.zeros(0, dtype=np.int64)
    idx = candidates[ok]
    origins = poses[sw.pose[ok], :3, 3]
    free = ~caster.blocked(origins, samples.points[idx], own_facet=samples.facet[idx])
    return idx[free]


@dataclass(frozen=True)
class Candidate:
    """One candidate line: its layer (index into the candidate layer list), line number in it,
    length (mm) and the samples it measures."""

    layer: int
    line: int
    length_mm: float
    sees: np.ndarray


def reachable_target(
    candidates: list[Candidate], weights: np.ndarray, visible: np.ndarray, target: float, reach_target: float
) -> float:
    """The cover's target as a share of the visible area: ``target``, or where the candidates
    cannot measure that much (some visible samples no candidate line sees), ``reach_target`` of what
    they can measure (else the cover would keep every line that adds a sample, however little)."""
    w_vis = float(weights[visible].sum())
    reach = np.zeros(len(weights), dtype=bool)
    for c in candidates:
        reach[c.sees] = True
    w_reach = float(weights[reach & visible].sum())
    if w_vis <= 0.0 or w_reach >= target * w_vis * (1.0 - 1e-9):
        return float(target)
    return min(float(target), reach_target * w_reach / w_vis)


def select_lines(
    candidates: list[Candidate], weights: np.ndarray, visible: np.ndarray, target: float,
    join_mm: np.ndarray, transit_mm: np.ndarray, open_mm: float, tree: bool = False,
) -> list[int]:  # fmt: skip
    """Greedy weighted set cover (see the module): indices into ``candidates``, in picking order.

    ``join_mm`` (one per candidate layer) is the move to a line; the first line of a layer costs
    the transit ``transit_mm`` (L, L) from the nearest layer already opened to it (``open_mm``, its
    approach and retract, while none is). Then the redundant lines are dropped
    (:func:`drop_redundant`) and layers closed where that costs less (:func:`close_layers`); with
    ``tree`` the selection's transit is the spanning tree of its layers' (:func:`tree_mm`), else the
    sum of each one's from its nearest.
    """
    if not candidates:
        return []
    problem = _Cover.of(candidates, weights, visible, target, join_mm, transit_mm, open_mm, tree)
    chosen = problem.drop_redundant(problem.greedy([]))
    return problem.close_layers(chosen) if CLOSE_LAYERS else chosen


def tree_mm(transit: np.ndarray) -> float:
    """Length (mm) of the minimum spanning tree of layers with transits ``transit`` (n, n) mm (each
    pair's shorter way): a lower bound of any path through them all, and at least half of the best."""
    from scipy.sparse.csgraph import minimum_spanning_tree

    if len(transit) <= 1:
        return 0.0
    sym = np.minimum(transit, transit.T) + 1e-9  # (a zero is no edge to csgraph)
    np.fill_diagonal(sym, 0.0)
    return float(minimum_spanning_tree(sym).sum())


#: The cover's prices of the transits between candidate layers (:func:`transit_price`): the first is
#: the completion runs', the others re-select the kept run's candidates (the shortest path is kept).
PRICES = ("via the safe height", "straight, spanning tree", "twice straight, spanning tree")


def transit_price(
    price: int, points: np.ndarray, axes: np.ndarray, clearance_mm: float, safe_z_mm: float
) -> tuple[np.ndarray, bool]:  # fmt: skip
    """((L, L) mm, spanning tree?) the cover's transit between layers with viewpoints ``points``
    (L, 3) mm and axes (L, 3), by ``PRICES[price]``: retract, via the safe height, approach (the
    part not looked at: an upper bound), each layer's from the nearest; or the straight move between
    the viewpoints (as the path mostly runs: straight where the part and the scanner's body allow,
    turning on the way), once or twice (a tour passes most layers coming and going), the selection's
    priced as their spanning tree."""
    from scipy.spatial.distance import cdist

    p = np.asarray(points, dtype=float).reshape(-1, 3)
    if price == 0:
        return transit_costs(p, axes, p, axes, clearance_mm, safe_z_mm), False
    return float(price) * cdist(p, p), True


#: After the cover, try closing each opened layer (its lines replaced by others) while that is cheaper.
CLOSE_LAYERS = True
#: At most this many layers are tried per opened layer (the search is bounded).
CLOSE_TRIES_PER_LAYER = 2


@dataclass(frozen=True, eq=False)
class _Cover:
    """The set-cover problem of :func:`select_lines`: incidence (C, S), visible weights, need, line
    costs (length + join), candidate layers, transit (L, L) between layers, the cost of the first."""

    A: sparse.csr_matrix
    w: np.ndarray
    need: float
    line_cost: np.ndarray
    layer: np.ndarray
    transit: np.ndarray
    open_mm: float
    tree: bool = False

    @classmethod
    def of(cls, candidates, weights, visible, target, join_mm, transit_mm, open_mm, tree=False) -> _Cover:
        """The problem of :func:`select_lines`' arguments."""
        S = len(weights)
        sizes = [len(c.sees) for c in candidates]
        rows = np.repeat(np.arange(len(candidates)), sizes)
        cols = np.concatenate([c.sees for c in candidates]) if rows.size else np.zeros(0, dtype=np.int64)
        key, shape = rows * S + cols, (len(candidates), S)
        if bool(np.all(key[1:] > key[:-1])):  # each row's samples sorted and distinct: the matrix as it is
            A = sparse.csr_matrix((np.ones(len(rows)), cols, np.concatenate([[0], np.cumsum(sizes)])), shape=shape)
        else:
            A = sparse.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=shape)
        w = np.where(visible, weights, 0.0)
        layer = np.array([c.layer for c in candidates])
        line_cost = np.array([c.length_mm for c in candidates]) + np.asarray(join_mm, dtype=float)[layer]
        return cls(A=A, w=w, need=target * float(w.sum()), line_cost=line_cost, layer=layer,
                   transit=np.asarray(transit_mm, dtype=float), open_mm=float(open_mm), tree=bool(tree))  # fmt: skip

    def counts(self, chosen: list[int]) -> np.ndarray:
        """(S,) how many of ``chosen`` measure each sample."""
        if not len(chosen):
            return np.zeros(self.A.shape[1])
        ptr, idx = self.A.indptr, self.A.indices
        hits = np.concatenate([idx[ptr[c] : ptr[c + 1]] for c in chosen])
        return np.bincount(hits, minlength=self.A.shape[1]).astype(float)

    def cost(self, chosen: list[int]) -> float:
        """Lines' cost plus the opened layers' transit (mm): with ``tree`` the first one's ``open_mm``
        and the spanning tree between them (:func:`tree_mm`; a path through them all runs at least
        that), else per opened layer the transit from the nearest other one."""
        opened = np.unique(self.layer[chosen])
        if len(opened) <= 1:
            return float(self.line_cost[chosen].sum()) + self.open_mm * len(opened)
        sub = self.transit[np.ix_(opened, opened)].copy()
        if self.tree:
            return float(self.line_cost[chosen].sum()) + self.open_mm + tree_mm(sub)
        np.fill_diagonal(sub, np.inf)
        return float(self.line_cost[chosen].sum() + sub.min(axis=0).sum())

    def columns(self, cols: np.ndarray) -> sparse.csr_matrix:
        """``A[:, cols]`` for sorted distinct ``cols`` (k,), the same matrix (each row's entries in
        column order), by a mask of A's entries: scipy's column slicing converts twice."""
        A = self.A
        new = np.full(A.shape[1], -1, dtype=np.int64)
        new[cols] = np.arange(len(cols))
        at = new[A.indices]
        keep = at >= 0
        kept = np.concatenate([[0], np.cumsum(keep)])  # (kept entries before each of A's)
        return sparse.csr_matrix((A.data[keep], at[keep], kept[A.indptr]), shape=(A.shape[0], len(cols)))

    def greedy(self, chosen: list[int], banned: np.ndarray | None = None) -> list[int]:
        """``chosen`` extended greedily (most unmeasured visible area per mm) until the need is met."""
        chosen = list(chosen)
        covered = self.counts(chosen) > 0
        done = float(self.w[covered].sum())
        if done >= self.need - 1e-9:
            return chosen
        # Only candidates measuring something still unmeasured, on those samples only.
        # (Every candidate a row: those measuring none of it score -1, as the taken ones.)
        rest = np.flatnonzero(~covered & (self.w > 0))
        sub = self.columns(rest)
        picked = np.zeros(self.A.shape[0], dtype=bool)
        picked[chosen] = True
        if banned is not None:
            picked |= banned
        layer = self.layer
        opened = set(self.layer[chosen].tolist())
        nearest = self.transit[sorted(opened)].min(axis=0) if opened else np.full(len(self.transit), np.inf)
        w_rest = self.w[rest].copy()
        while done < self.need - 1e-9:
            to_open = nearest.copy() if opened else np.full(len(self.transit), self.open_mm)
            to_open[sorted(opened)] = 0.0
            gain = sub @ w_rest
            score = np.where(picked | (gain <= 1e-12), -1.0, gain / np.maximum(self.line_cost + to_open[layer], 1e-9))
            if not len(score) or score.max() <= 0:
                break
            best = int(np.argmax(score))
            picked[best] = True
            chosen.append(best)
            if int(layer[best]) not in opened:
                opened.add(int(layer[best]))
                nearest = np.minimum(nearest, self.transit[int(layer[best])])
            done += float(gain[best])
            w_rest[sub.indices[sub.indptr[best] : sub.indptr[best + 1]]] = 0.0
        return chosen

    def drop_redundant(self, chosen: list[int]) -> list[int]:
        """Lines the others make redundant dropped, most costly first (a line alone in its layer
        counts that layer's transit), while the need holds."""
        chosen = list(chosen)
        count = self.counts(chosen)
        done = float(self.w[count > 0].sum())
        if not chosen:
            return chosen
        layer = self.layer[chosen]
        alone = np.bincount(layer, minlength=len(self.transit))[layer] == 1  # (its cost: cost([c]))
        left = len(chosen)
        for k in np.argsort(-(self.line_cost[chosen] * (1 + alone) + self.open_mm * alone), kind="stable"):
            c = chosen[k]
            s = self.A.indices[self.A.indptr[c] : self.A.indptr[c + 1]]
            lost = float(self.w[s[count[s] == 1]].sum())
            if left > 1 and (lost <= 1e-12 or done - lost >= self.need - 1e-9):
                chosen[k] = -1
                count[s] -= 1
                done -= lost
                left -= 1
        return [c for c in chosen if c >= 0]

    def close_layers(self, chosen: list[int]) -> list[int]:
        """Opened layers closed one at a time (their lines out, the greedy refills) while the
        selection's :meth:`cost` falls; layers with the fewest lines tried first."""
        best = self.cost(chosen)
        tried: set[int] = set()
        budget = CLOSE_TRIES_PER_LAYER * len(np.unique(self.layer[chosen])) if chosen else 0
        while budget > 0:
            opened, lines = np.unique(self.layer[chosen], return_counts=True)
            todo = [int(j) for j in opened[np.argsort(lines, kind="stable")] if int(j) not in tried]
            if len(opened) <= 1 or not todo:
                break
            j = todo[0]
            tried.add(j)
            budget -= 1
            trial = self.greedy([c for c in chosen if self.layer[c] != j], banned=self.layer == j)
            if float(self.w[self.counts(trial) > 0].sum()) < self.need - 1e-9:
                continue
            trial = self.drop_redundant(trial)
            cost = self.cost(trial)
            if cost < best - 1e-6:
                chosen, best = trial, cost
        return chosen
