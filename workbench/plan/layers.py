"""Depth layers (eqs. 15-17): a region's facets cut into windows the depth of field can hold."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from workbench.part import RefinedMesh, facet_areas
from workbench.plan.segment import Segmentation

#: Slack (mm) on depth-window checks: float round-off of cut points, nothing more.
DEPTH_TOL_MM = 1e-6


@dataclass(frozen=True)
class Layer:
    """One depth layer of one region: the facet pieces inside its depth window.

    region, index: which region and which layer of it (0 = farthest from the scanner).
    axis: (3,) the region's outward mean normal; heights are measured along it (mm).
    window_mm: (lo, hi) heights along the axis that bound this layer; hi - lo <= h.
    triangles: (p, 3, 3) facet pieces in mm, cut at the window boundaries where needed.
    parent: (p,) refined facet each piece comes from.
    """

    region: int
    index: int
    axis: np.ndarray
    window_mm: tuple[float, float]
    triangles: np.ndarray
    parent: np.ndarray

    def __post_init__(self) -> None:
        for a in (self.axis, self.triangles, self.parent):
            a.setflags(write=False)

    @property
    def mid_height_mm(self) -> float:
        """Height of the projection plane Pi_j: the middle of the window."""
        return 0.5 * (self.window_mm[0] + self.window_mm[1])

    @property
    def area_mm2(self) -> float:
        """Total area of the layer's pieces (mm^2)."""
        return float(facet_areas(self.triangles).sum())

    @cached_property
    def occupied_mm(self) -> tuple[float, float]:
        """Lowest and highest height the layer's pieces actually reach (computed once)."""
        h = self.triangles @ self.axis
        return float(h.min()), float(h.max())


@dataclass(frozen=True)
class Layers:
    """All layers, region by region, and the per-region depth spread Delta_H (mm)."""

    layers: tuple[Layer, ...]
    depth_spread_mm: np.ndarray
    split_facets: int  # refined facets cut into pieces at layer boundaries

    def of_region(self, region: int) -> list[Layer]:
        """The layers of ``region``."""
        return [layer for layer in self.layers if layer.region == region]


def layer_count(depth_spread_mm: float, depth_of_field_mm: float) -> int:
    """Eq. (17): one layer if Delta_H <= h, else floor(Delta_H / h) + 1."""
    if depth_spread_mm <= depth_of_field_mm:
        return 1
    return int(math.floor(depth_spread_mm / depth_of_field_mm)) + 1


def split_triangles_at_height(
    triangles: np.ndarray, parent: np.ndarray, axis: np.ndarray, height: float
) -> tuple[np.ndarray, np.ndarray]:
    """Cut the triangles (p, 3, 3) that straddle the plane ``x . axis = height`` into pieces.

    A triangle with one vertex alone on one side gives three pieces (one on that side, two on the
    other); one with a vertex on the plane gives two. Winding is kept. Returns (triangles, parent).
    """
    d = triangles @ axis - height
    tol = DEPTH_TOL_MM * 1e-3
    sign = np.where(d > tol, 1, np.where(d < -tol, -1, 0))
    straddle = (sign.max(axis=1) > 0) & (sign.min(axis=1) < 0)
    if not straddle.any():
        return triangles, parent
    keep_t, keep_p = triangles[~straddle], parent[~straddle]
    t, s, dd, par = triangles[straddle], sign[straddle], d[straddle], parent[straddle]
    on_plane = (s == 0).any(axis=1)
    # Vertex to rotate to position 0: the one on the plane, or the one alone on its side.
    lone_sign = -np.sign(s.sum(axis=1))  # (+,+,-) -> the negative one is alone
    lone = np.where(on_plane, np.argmax(s == 0, axis=1), np.argmax(s == lone_sign[:, None], axis=1))
    idx = (lone[:, None] + np.arange(3)) % 3
    t = np.take_along_axis(t, idx[:, :, None], axis=1)
    dd = np.take_along_axis(dd, idx, axis=1)
    v0, v1, v2 = t[:, 0], t[:, 1], t[:, 2]

    def cut(a: np.ndarray, b: np.ndarray, da: np.ndarray, db: np.ndarray) -> np.ndarray:
        f = (da / (da - db))[:, None]
        return a + f * (b - a)

    pieces, owners = [keep_t], [keep_p]
    c = on_plane
    if c.any():
        p12 = cut(v1[c], v2[c], dd[c, 1], dd[c, 2])
        pieces += [np.stack([v0[c], v1[c], p12], 1), np.stack([v0[c], p12, v2[c]], 1)]
        owners += [par[c]] * 2
    c = ~on_plane
    if c.any():
        p01 = cut(v0[c], v1[c], dd[c, 0], dd[c, 1])
        p02 = cut(v0[c], v2[c], dd[c, 0], dd[c, 2])
        pieces += [
            np.stack([v0[c], p01, p02], 1),
            np.stack([p01, v1[c], v2[c]], 1),
            np.stack([p01, v2[c], p02], 1),
        ]
        owners += [par[c]] * 3
    return np.concatenate(pieces), np.concatenate(owners)


def build_layers(mesh: RefinedMesh, seg: Segmentation, depth_of_field_mm: float) -> Layers:
    """Eqs. (15)-(17) per region, with facets cut at the layer boundaries.

    The region's spread Delta_H along its axis is split into k equal windows (each <= h); a facet
    crossing a boundary is cut there, so every piece lies inside its layer's window.
    """
    layers: list[Layer] = []
    spreads = np.zeros(seg.region_count)
    split_facets = 0
    order = np.argsort(seg.label, kind="stable")
    bounds = np.searchsorted(seg.label[order], np.arange(seg.region_count + 1))
    for region in range(seg.region_count):
        facets = order[bounds[region] : bounds[region + 1]]
        axis = seg.axes[region]
        tri = mesh.vertices[mesh.faces[facets]]
        heights = tri @ axis
        lo, hi = float(heights.min()), float(heights.max())
        spreads[region] = hi - lo
        k = layer_count(hi - lo, depth_of_field_mm)
        edges = np.linspace(lo, hi, k + 1)
        if k == 1:  # one window: nothing to cut or sort
            layers.append(Layer(region=region, index=0, axis=axis.copy(), window_mm=(float(edges[0]), float(edges[1])),
                                triangles=tri, parent=facets))  # fmt: skip
            continue
        parent = facets
        for boundary in edges[1:-1]:
            tri, parent = split_triangles_at_height(tri, parent, axis, float(boundary))
        split_facets += int(np.count_nonzero(np.bincount(parent - parent.min()) > 1))
        centre = (tri @ axis).mean(axis=1)
        which = np.clip(np.searchsorted(edges, centre, side="right") - 1, 0, k - 1)
        for index in range(k):
            sel = which == index
            if not sel.any():
                continue
            # Index 0 is the layer farthest from the scanner (lowest along the outward axis).
            layers.append(
                Layer(
                    region=region,
                    index=index,
                    axis=axis.copy(),
                    window_mm=(float(edges[index]), float(edges[index + 1])),
                    triangles=np.ascontiguousarray(tri[sel]),
                    parent=np.ascontiguousarray(parent[sel]),
                )
            )
    spreads.setflags(write=False)
    return Layers(layers=tuple(layers), depth_spread_mm=spreads, split_facets=split_facets)
