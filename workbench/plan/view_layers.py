"""A view's depth layers, split at long gaps on their planes (beyond the article; the ``views``
planner, step 3: :func:`split_gap_mm` says which gaps are long), and the kept lines' layers
(:func:`kept_lines`)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy import ndimage

from workbench.params import ScanParams
from workbench.part import RefinedMesh
from workbench.plan.layers import Layer, build_layers
from workbench.plan.lines import LayerLines
from workbench.plan.rectangles import plane_basis
from workbench.plan.segment import Segmentation


def split_at_gaps(layer: Layer, gap_mm: float) -> list[Layer]:
    """The layer's pieces in groups whose gaps on the plane are shorter than ``gap_mm``.

    Pieces are rasterised by their bounding boxes on a grid of ``gap_mm / 2`` cells; groups are the
    8-connected components (two pieces with free space of more than ``gap_mm`` between them never
    touch neighbouring cells). One layer per group, largest first.
    """
    basis = plane_basis(layer.axis)
    uv = (layer.triangles.reshape(-1, 3) @ basis.T).reshape(len(layer.triangles), 3, 2)
    cell = max(gap_mm / 2.0, 1e-6)
    lo = uv.min(axis=(0, 1))
    c_lo = np.floor((uv.min(axis=1) - lo) / cell).astype(np.int64)
    c_hi = np.floor((uv.max(axis=1) - lo) / cell).astype(np.int64)
    shape = tuple(int(x) for x in c_hi.max(axis=0) + 1)
    if shape[0] * shape[1] > 4_000_000 or (shape[0] <= 2 and shape[1] <= 2):
        return [layer]
    grid = np.zeros(shape, dtype=bool)
    span = c_hi - c_lo
    for di in range(int(span[:, 0].max()) + 1):
        for dj in range(int(span[:, 1].max()) + 1):
            ok = (span[:, 0] >= di) & (span[:, 1] >= dj)
            grid[c_lo[ok, 0] + di, c_lo[ok, 1] + dj] = True
    labels, count = ndimage.label(grid, structure=np.ones((3, 3), dtype=bool))
    if count <= 1:
        return [layer]
    group = labels[c_lo[:, 0], c_lo[:, 1]] - 1
    out = []
    for g in np.argsort(-np.bincount(group, minlength=count), kind="stable"):
        sel = group == g
        if sel.any():
            out.append(replace(layer, triangles=np.ascontiguousarray(layer.triangles[sel]),
                               parent=np.ascontiguousarray(layer.parent[sel])))  # fmt: skip
    return out


def near_width_mm(params: ScanParams) -> float:
    """The fan's width at the near edge of the depth window (mm)."""
    return params.scan_width_mm * (params.standoff_mm - params.depth_of_field_mm / 2.0) / params.standoff_mm


def split_gap_mm(params: ScanParams) -> float:
    """Gaps on a layer's plane longer than this split it (see the module)."""
    return 2.0 * params.clearance_mm + near_width_mm(params)


def view_layers(mesh: RefinedMesh, facets_per_view: list[np.ndarray], axes: np.ndarray, params: ScanParams) -> list[Layer]:
    """Depth layers of each view's facets (its axis), split at long gaps; ``region`` = the view."""
    m = mesh.facet_count
    out: list[Layer] = []
    for v, facets in enumerate(facets_per_view):
        if not len(facets):
            continue
        label = np.full(m, -1, dtype=np.int64)
        label[facets] = 0
        one = Segmentation(label=label, axes=axes[v : v + 1].copy(), seeds=np.array([int(facets[0])]),
                           theta_max_deg=0.0, rounds=0, excluded=0)  # fmt: skip
        for layer in build_layers(mesh, one, params.depth_of_field_mm).layers:
            out += [replace(piece, region=v) for piece in split_at_gaps(layer, split_gap_mm(params))]
    return out


def kept_lines(lls: list[LayerLines], kept: list) -> tuple[tuple[LayerLines, ...], list[int]]:
    """The kept candidates' lines per layer, regions renumbered in view order and layers 0.. within
    each (in view, layer order), and the views they use (ids of ``lls``' regions, sorted)."""
    keep: dict[int, list[int]] = {}
    for c in kept:
        keep.setdefault(c.layer, []).append(c.line)
    used_views = sorted({lls[j].frame.layer.region for j in keep})
    new_id = {v: k for k, v in enumerate(used_views)}
    out_lines = []
    per_region: dict[int, int] = {}
    for j in sorted(keep, key=lambda j: (new_id[lls[j].frame.layer.region], lls[j].frame.layer.index, j)):
        ll = lls[j]
        sel = np.array(sorted(keep[j]))
        region = new_id[ll.frame.layer.region]
        per_region[region] = per_region.get(region, -1) + 1
        layer = replace(ll.frame.layer, region=region, index=per_region[region])
        out_lines.append(replace(ll, frame=replace(ll.frame, layer=layer), offsets_mm=ll.offsets_mm[sel].copy(),
                                 starts=ll.starts[sel].copy(), ends=ll.ends[sel].copy()))  # fmt: skip
    return tuple(out_lines), used_views
