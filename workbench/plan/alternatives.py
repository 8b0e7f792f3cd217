"""Every planner behind one table, and the one entry point ``plan(part, params, method, pipeline=...)``.

Each method is a :class:`~workbench.plan.pipeline.Strategy` in :data:`STRATEGIES` (the article's
included) run by the same :class:`~workbench.plan.pipeline.Pipeline`, so every method returns the
same Plan and the robot stage, the exports and the simulator take any of them unchanged.

``article``
    The default pipeline (region division, depth layers, minimum rectangles, lines clipped to the
    pieces of each strip, ordered transits).
``article-rect``
    The article's layout to the letter: lines along the long side of each layer's minimum-area
    rectangle (no turning of the line direction, :func:`~workbench.plan.lines.orient_lines`),
    clipped and ordered as ``article``.
``article-unordered``
    The same plan as ``article`` up to the viewpoints, but the layers run in index order, each entered at its
    variant-0 corner (first line, forwards): the transit ordering switched off.
``kmeans``
    A common baseline in robotic line-scanner planning. Facet normals are clustered by area-weighted
    k-means (scikit-learn, fixed seed); k is the smallest (1, 2, ... up to ``KMEANS_MAX_K``) whose
    clusters all satisfy the direction angle (every facet within theta_T of its cluster's area-weighted
    mean normal). A cluster is a region even when it is several separate patches. Depth layers as the
    article (eqs. 15-17); each layer is scanned over its bounding box aligned with the part frame
    (part X or Y projected on the layer's plane, whichever projects longer, and its in-plane
    perpendicular), long side = motion. Lines by eq. 21 with the same fan-aware spacing as the
    article, but every line runs the full box length and no strip is dropped.
``views``
    Beyond the article (issue 9, :mod:`workbench.plan.views`): regions grouped into views across
    disconnected patches, lines gated over gaps, small features covered by compatible views, and
    the lines kept by a coverage-driven set cover (ray-cast visibility) to 99 % of the visible area.
    It runs its own stages (``Strategy.whole``), cached on their own parameters.
``box``
    The approach of ROS-Industrial's earlier profilometer planner on the article's region division
    and depth layers: each layer's oriented bounding box (principal axes of its projected vertices),
    grown by ``BOX_GROWTH`` (10 %) in both directions, sliced in a serpentine at a spacing of
    ``w - overlap`` with the overlap ``BOX_OVERLAP_FRACTION`` (10 %) of the nominal w, so lines are
    0.9 w apart; the spacing ignores the fan (the line is narrower than w nearer the scanner), as that
    planner does. Lines run the full (grown) box length.

The baselines use the article's transit ordering (:func:`~workbench.plan.path.build_path`), so the
comparison against them is of region division and rectangles, not of ordering;
``article-unordered`` measures the ordering on its own.
"""

from __future__ import annotations

import math

import numpy as np

from workbench.errors import ParameterError, PlanError
from workbench.frames import angle_between_deg, scanner_rotation, unit
from workbench.params import ScanParams
from workbench.part import Part, RefinedMesh
from workbench.plan.clearance import PartClearance
from workbench.plan.layers import Layer
from workbench.plan.lines import (
    LayerLines,
    Viewpoints,
    effective_width,
    place_lines,
)
from workbench.plan.path import KINDS, ScanPath, build_path, transit_polyline
from workbench.plan.pipeline import ARTICLE, Pipeline, Plan, Strategy
from workbench.plan.rectangles import (
    LayerFrame,
    Rectangle2D,
    convex_hull_2d,
    fit_layer,
    min_area_rectangle,
    plane_basis,
)
from workbench.plan.segment import Segmentation, excluded_facets, farthest_normal_pair
from workbench.plan.views import plan_views

#: k-means: largest k tried before giving up, the seed and the restarts of every fit.
KMEANS_MAX_K = 32
KMEANS_SEED = 0
KMEANS_RESTARTS = 10
#: box: growth of the oriented box (each side) and the overlap of neighbouring lines (fraction of w).
BOX_GROWTH = 0.10
BOX_OVERLAP_FRACTION = 0.10


# ------------------------------------------------------------------------------ k-means division


def _weighted_kmeans(points: np.ndarray, weights: np.ndarray, k: int, seed: int) -> np.ndarray:
    """Labels (n,) of weighted k-means (scikit-learn, k-means++ init, fixed seed and restarts).

    One OpenMP thread: on a shared machine the parallel version's timings vary tenfold with the
    load, and the fits here are small.
    """
    from sklearn.cluster import KMeans
    from threadpoolctl import threadpool_limits

    model = KMeans(n_clusters=k, n_init=KMEANS_RESTARTS, random_state=seed)
    with threadpool_limits(limits=1, user_api="openmp"):
        return model.fit(points, sample_weight=weights).labels_


def kmeans_segment(
    mesh: RefinedMesh,
    theta_t_deg: float,
    scan_all: bool = False,
    max_k: int = KMEANS_MAX_K,
    seed: int = KMEANS_SEED,
) -> Segmentation:
    """Regions as clusters of facet normals: the smallest k whose clusters keep the direction angle.

    Identical normals are merged (areas summed) before clustering, which leaves the weighted k-means
    objective unchanged and makes flat parts cheap. Regions are numbered by their smallest facet
    index; a region's axis is its area-weighted mean normal and its seed the facet nearest that axis.
    ``rounds`` holds the number of k values tried. Raises PlanError when no k <= ``max_k`` works.
    """
    m = mesh.facet_count
    excluded = excluded_facets(mesh, scan_all)
    pool = np.flatnonzero(~excluded)
    normals, areas = mesh.normals[pool], mesh.areas[pool]
    unique, inverse = np.unique(normals, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    weights = np.bincount(inverse, weights=areas, minlength=len(unique))
    _, _, theta_max = farthest_normal_pair(unique)
    limit = min(max_k, len(unique))
    for k in range(1, limit + 1):
        cluster = np.zeros(len(unique), dtype=np.int64) if k == 1 else _weighted_kmeans(unique, weights, k, seed)
        facet_cluster = cluster[inverse]
        # Canonical numbering: by the smallest facet index in each cluster (empty clusters vanish).
        first = np.full(k, np.iinfo(np.int64).max)
        np.minimum.at(first, facet_cluster, np.arange(len(pool)))
        present = np.flatnonzero(first < np.iinfo(np.int64).max)
        rank = np.empty(k, dtype=np.int64)
        rank[present[np.argsort(first[present])]] = np.arange(len(present))
        region_of = rank[facet_cluster]
        r = len(present)
        sums = np.zeros((r, 3))
        np.add.at(sums, region_of, normals * areas[:, None])
        axes = unit(sums)
        if np.all(angle_between_deg(normals, axes[region_of]) <= theta_t_deg):
            label = np.full(m, -1, dtype=np.int64)
            label[pool] = region_of
            closeness = np.einsum("ij,ij->i", normals, axes[region_of])
            seeds = np.zeros(r, dtype=np.int64)
            for region in range(r):
                members = np.flatnonzero(region_of == region)
                c = closeness[members]
                seeds[region] = int(pool[members[c >= c.max() - 1e-12].min()])
            return Segmentation(
                label=label, axes=axes, seeds=seeds, theta_max_deg=float(theta_max), rounds=k,
                excluded=int(excluded.sum()),
            )  # fmt: skip
    raise PlanError(
        f"kmeans: no k up to {limit} gives clusters whose facets all lie within theta_T = {theta_t_deg:g} deg "
        f"of their mean normal (theta_max {theta_max:.1f} deg); raise theta_T or KMEANS_MAX_K"
    )


# ------------------------------------------------------------------------------ bounding boxes


def _perp(d: np.ndarray) -> np.ndarray:
    return np.array([-d[1], d[0]])


def _box_frame(layer: Layer, basis: np.ndarray, points: np.ndarray, d1: np.ndarray, growth: float) -> LayerFrame:
    """The frame of the rectangle with sides along unit d1 and its perpendicular that holds ``points``.

    Both sides are grown by ``growth`` (a fraction) about the centre; the longer side is the motion.
    """
    d2 = _perp(d1)
    s, t = points @ d1, points @ d2
    len_s, len_t = float(np.ptp(s)) * (1 + growth), float(np.ptp(t)) * (1 + growth)
    centre = d1 * (s.min() + s.max()) / 2 + d2 * (t.min() + t.max()) / 2
    long_dir, length, width = (d1, len_s, len_t) if len_s >= len_t else (d2, len_t, len_s)
    rect = Rectangle2D(centre=centre, long_dir=long_dir.copy(), length_mm=length, width_mm=width)
    R = scanner_rotation(-layer.axis, long_dir @ basis)
    return LayerFrame(
        layer=layer, origin=layer.axis * layer.mid_height_mm, basis=basis, hull=convex_hull_2d(points),
        rect=rect, R_part_scanner=R, min_rect=min_area_rectangle(points),
    )  # fmt: skip


def axis_aligned_frame(layer: Layer) -> LayerFrame:
    """kmeans: the layer's bounding box aligned with the part frame, on the layer's projection plane.

    The part's X axis projected on the plane gives one side (Y when it projects longer, i.e. the
    axis leans towards X); the other side is its in-plane perpendicular. For an axis along +Z this
    is the part's XY bounding box.
    """
    basis = plane_basis(layer.axis)
    points = layer.triangles.reshape(-1, 3) @ basis.T
    ex, ey = basis[:, 0], basis[:, 1]  # part X and Y in plane coordinates
    d = ex if np.linalg.norm(ex) >= np.linalg.norm(ey) else ey
    return _box_frame(layer, basis, points, d / np.linalg.norm(d), 0.0)


def principal_direction(points: np.ndarray) -> np.ndarray:
    """Unit direction (2,) of the largest spread of points (n, 2); sign fixed (first non-zero > 0)."""
    centred = points - points.mean(axis=0)
    if len(points) < 2 or not np.any(centred):
        return np.array([1.0, 0.0])
    values, vectors = np.linalg.eigh(centred.T @ centred)
    d = vectors[:, int(np.argmax(values))]
    if d[0] < -1e-12 or (abs(d[0]) <= 1e-12 and d[1] < 0):
        d = -d
    return d / np.linalg.norm(d)


def oriented_box_frame(layer: Layer, growth: float = BOX_GROWTH) -> LayerFrame:
    """box: the layer's PCA-aligned box (principal axes of its distinct projected vertices), grown."""
    basis = plane_basis(layer.axis)
    points = layer.triangles.reshape(-1, 3) @ basis.T
    distinct = np.unique(points, axis=0)
    return _box_frame(layer, basis, points, principal_direction(distinct), growth)


# --------------------------------------------------------------------------------------- lines


def full_length_lines(frame: LayerFrame, offsets_mm: np.ndarray, scan_width_mm: float, standoff_mm: float) -> LayerLines:
    """Lines at ``offsets_mm`` across the rectangle, each running its full length (no clipping)."""
    rect = frame.rect
    offsets = np.asarray(offsets_mm, dtype=float)
    across = _perp(rect.long_dir)
    centres = rect.centre + offsets[:, None] * across
    half = rect.long_dir * rect.length_mm / 2
    return LayerLines(
        frame=frame,
        effective_width_mm=float(effective_width(frame, scan_width_mm, standoff_mm)),
        offsets_mm=offsets,
        starts=frame.to_part(centres - half),
        ends=frame.to_part(centres + half),
    )


def strip_offsets(width_mm: float, line_width_mm: float) -> np.ndarray:
    """Eq. (21): one line if the width fits, else ceil(width / line width) equal strips, at their centres."""
    n = 1 if width_mm <= line_width_mm else int(math.ceil(width_mm / line_width_mm))
    return (np.arange(n) + 0.5) * (width_mm / n) - width_mm / 2


def raster_offsets(width_mm: float, scan_width_mm: float, spacing_mm: float) -> np.ndarray:
    """Lines ``spacing_mm`` apart whose w-wide swaths cover the width, centred (one if it fits)."""
    n = 1 if width_mm <= scan_width_mm else int(math.ceil((width_mm - scan_width_mm) / spacing_mm - 1e-9)) + 1
    return (np.arange(n) - (n - 1) / 2) * spacing_mm


def kmeans_lines(frame: LayerFrame, scan_width_mm: float, standoff_mm: float) -> LayerLines:
    """kmeans: eq. (21) strips (fan-aware width) over the box, each line the full box length."""
    w_eff = effective_width(frame, scan_width_mm, standoff_mm)
    return full_length_lines(frame, strip_offsets(frame.rect.width_mm, w_eff), scan_width_mm, standoff_mm)


def box_lines(
    frame: LayerFrame, scan_width_mm: float, standoff_mm: float, overlap_fraction: float = BOX_OVERLAP_FRACTION
) -> LayerLines:
    """box: a serpentine ``w (1 - overlap)`` apart over the grown box (ignores the fan), full length."""
    spacing = scan_width_mm * (1.0 - overlap_fraction)
    return full_length_lines(frame, raster_offsets(frame.rect.width_mm, scan_width_mm, spacing), scan_width_mm, standoff_mm)


# ---------------------------------------------------------------------------------------- path


def _single_layer(viewpoints: Viewpoints, k: int) -> Viewpoints:
    """The viewpoints of layer k alone (as layer 0)."""
    first, count = viewpoints.line_first[k], viewpoints.line_count[k]
    lo = int(first[0]) if len(first) else 0
    hi = lo + int(count.sum())
    return Viewpoints(
        lines=(viewpoints.lines[k],),
        positions=viewpoints.positions[lo:hi],
        layer=np.zeros(hi - lo, dtype=np.int64),
        line=viewpoints.line[lo:hi],
        line_first=(first - lo,),
        line_count=(count,),
        step_mm=viewpoints.step_mm,
    )


def path_in_index_order(
    viewpoints: Viewpoints, clearance_mm: float, safe_z_mm: float, obstacle: PartClearance | None = None
) -> ScanPath:
    """The path with layers in index order, each entered at its variant-0 corner (no ordering).

    Each layer's block (approach, serpentine, retract) is :func:`build_path` of that layer alone
    (one layer: order [0], variant 0); the blocks are joined by :func:`transit_polyline` as
    build_path joins them (the rise keeps the previous layer's orientation, the descent takes the
    next one's), and the lengths are measured on the whole polyline as build_path measures them.
    """
    transit = KINDS.index("transit")
    kinds, layers, lines, positions, quats = [], [], [], [], []
    previous: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    for k, ll in enumerate(viewpoints.lines):
        block = build_path(_single_layer(viewpoints, k), clearance_mm, safe_z_mm)
        axis = ll.frame.layer.axis
        entry, exit_ = block.positions[1], block.positions[-2]
        if previous is not None:
            waypoints = transit_polyline(previous[0], previous[1], entry, axis, clearance_mm, safe_z_mm, obstacle)
            if len(waypoints) > 2:
                kinds.append(np.full(2, transit, dtype=np.int64))
                layers.append(np.full(2, k, dtype=np.int64))
                lines.append(np.full(2, -1, dtype=np.int64))
                positions.append(np.array(waypoints[1:3]))
                quats.append(np.stack([previous[2], block.quat_wxyz[0]]))
        kinds.append(block.kind)
        layers.append(np.full(len(block.kind), k, dtype=np.int64))
        lines.append(block.line)
        positions.append(block.positions)
        quats.append(block.quat_wxyz)
        previous = (exit_, axis, block.quat_wxyz[-1])
    kind, layer, line = np.concatenate(kinds), np.concatenate(layers), np.concatenate(lines)
    pos = np.concatenate(positions)
    seg = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    scan = KINDS.index("scan")
    scanning = (kind[1:] == scan) & (kind[:-1] == scan) & (line[1:] == line[:-1]) & (layer[1:] == layer[:-1])
    n = len(viewpoints.lines)
    return ScanPath(
        kind=kind, layer=layer, line=line, positions=pos, quat_wxyz=np.concatenate(quats),
        order=tuple(range(n)), variants=(0,) * n,
        scan_length_mm=float(seg[scanning].sum()), transit_length_mm=float(seg[~scanning].sum()),
    )  # fmt: skip


# ------------------------------------------------------------------------------------ planners

#: Every planner by its ``--method`` name; :data:`METHODS` lists the keys in this order.
STRATEGIES: dict[str, Strategy] = {
    "article": ARTICLE,
    "article-rect": Strategy(
        name="article-rect", divide=ARTICLE.divide, frame=fit_layer,
        lines=lambda f, p: place_lines(f, p.scan_width_mm, p.standoff_mm), path=ARTICLE.path,
    ),
    "article-unordered": Strategy(
        name="article-unordered", divide=ARTICLE.divide, frame=fit_layer, lines=ARTICLE.lines,
        path=lambda vp, p, z, obstacle: path_in_index_order(vp, p.clearance_mm, z, obstacle),
    ),
    "kmeans": Strategy(
        name="kmeans", divide=lambda mesh, p: kmeans_segment(mesh, p.theta_t_deg, p.scan_all),
        frame=axis_aligned_frame, lines=lambda f, p: kmeans_lines(f, p.scan_width_mm, p.standoff_mm),
        path=ARTICLE.path,
    ),
    "box": Strategy(
        name="box", divide=ARTICLE.divide, frame=oriented_box_frame,
        lines=lambda f, p: box_lines(f, p.scan_width_mm, p.standoff_mm), path=ARTICLE.path,
    ),
    "views": Strategy(
        name="views", divide=ARTICLE.divide, frame=fit_layer, lines=ARTICLE.lines, path=ARTICLE.path,
        whole=plan_views,
    ),
}  # fmt: skip
METHODS = tuple(STRATEGIES)
#: The planner of the CLI, the browser and the bench unless one is named: the best on the whole suite
#: (issue 9: >= 99 % of the visible area on the machined parts, paths no longer than the article's on
#: the benchmark patches; docs/benchmarks.md). ``article`` is the article's method, exactly.
DEFAULT_METHOD = "views"


def plan(part: Part, params: ScanParams | None = None, method: str = DEFAULT_METHOD, pipeline: Pipeline | None = None) -> Plan:
    """Plan ``part`` with one of :data:`METHODS` (default :data:`DEFAULT_METHOD`): the one call of the
    CLI, the browser and the bench.

    ``pipeline`` keeps stage results between calls (the browser's: a slider move re-runs only the
    stages it changes); without it every stage runs afresh. ``timings_ms`` per stage and ``total``.
    """
    strategy = STRATEGIES.get(method)
    if strategy is None:
        raise ParameterError(f"unknown planning method {method!r}: choose one of {', '.join(METHODS)}")
    return (pipeline or Pipeline(entries_per_stage=1)).run(part, params or ScanParams(), strategy)
