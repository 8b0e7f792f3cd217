"""Projection plane (eqs. 18-19), convex hull and minimum-area enclosing rectangle per layer."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import ConvexHull, QhullError

try:  # Qhull itself, without the outputs ConvexHull adds (simplices, areas): half its cost on small sets
    from scipy.spatial._qhull import _Qhull
except ImportError:  # pragma: no cover - another scipy layout: ConvexHull, the same Qhull run
    _Qhull = None

from workbench.frames import scanner_rotation, unit
from workbench.plan.layers import Layer


@dataclass(frozen=True)
class Rectangle2D:
    """A rectangle in plane coordinates: centre (2,), long-side unit direction (2,), sizes in mm."""

    centre: np.ndarray
    long_dir: np.ndarray
    length_mm: float
    width_mm: float

    def __post_init__(self) -> None:
        for a in (self.centre, self.long_dir):
            a.setflags(write=False)

    @property
    def area_mm2(self) -> float:
        """Area (mm^2)."""
        return self.length_mm * self.width_mm

    @property
    def corners(self) -> np.ndarray:
        """(4, 2) corners, counter-clockwise."""
        u = self.long_dir * self.length_mm / 2
        v = np.array([-self.long_dir[1], self.long_dir[0]]) * self.width_mm / 2
        return self.centre + np.array([-u - v, u - v, u + v, -u + v])


#: Point sets at least this large are first thinned to the points the hull can have (below: Qhull alone):
#: repeated points go from this size, points inside the polygon of extremes from ``_INSIDE_FROM``.
_THIN_FROM = 64
_INSIDE_FROM = 1000
#: From this size, when its first this many points hold ``_INSIDE_FROM`` distinct ones, the inside points go first.
_SORT_AFTER_FROM = 8192


def _first_of_each(points: np.ndarray) -> np.ndarray:
    """The points (n, 2) without repeats: the first of each, in their order."""
    _, first = np.unique(np.ascontiguousarray(points).view(np.complex128).ravel(), return_index=True)
    return points[np.sort(first)]


def _hull_candidates(points: np.ndarray) -> np.ndarray | None:
    """Indices of the points (n, 2) not strictly inside the polygon of the extremes along x, y, x + y
    and x - y (Akl-Toussaint): no hull vertex lies strictly inside, so the hull of these points is the
    hull of all, and Qhull meets them in the same order. None when that polygon has no area.

    A point is dropped only when it lies inside every edge by more than 1e-9 of the squared extent, so
    round-off never drops a point on the boundary.
    """
    x, y = points[:, 0], points[:, 1]
    s, d = x + y, x - y
    # The extremes in counter-clockwise order of their directions (the polygon is convex).
    corners = points[[np.argmin(y), np.argmax(d), np.argmax(x), np.argmax(s),
                      np.argmax(y), np.argmin(d), np.argmin(x), np.argmin(s)]]  # fmt: skip
    edges = np.roll(corners, -1, axis=0) - corners
    real = np.any(edges != 0.0, axis=1)
    corners, edges = corners[real], edges[real]
    extent = float(max(x.max() - x.min(), y.max() - y.min()))
    area2 = float(np.sum(corners[:, 0] * np.roll(corners[:, 1], -1) - np.roll(corners[:, 0], -1) * corners[:, 1]))
    if len(corners) < 3 or not area2 > 1e-9 * extent * extent:
        return None
    inside = np.ones(len(points), dtype=bool)
    margin = 1e-9 * extent * extent
    for (ax, ay), (ex, ey) in zip(corners, edges, strict=True):
        inside &= ex * (y - ay) - ey * (x - ax) > margin
    return np.flatnonzero(~inside)


def _hull_vertices(points: np.ndarray) -> np.ndarray:
    """``ConvexHull(points).vertices`` (h,) of points (n, 2): the same Qhull run (options "Qt", then
    triangulated, its 2-D extremes in counter-clockwise order), without ConvexHull's other outputs."""
    if _Qhull is None:  # pragma: no cover
        return ConvexHull(points).vertices
    qhull = _Qhull(b"i", np.ascontiguousarray(points, dtype=np.double), b"", required_options=b"Qt")
    try:
        qhull.triangulate()
        return qhull.get_extremes_2d()
    finally:
        qhull.close()


def convex_hull_2d(points: np.ndarray, thin: bool = True) -> np.ndarray:
    """Counter-clockwise hull vertices (h, 2) of points (n, 2) (Qhull); collinear sets give 2 ends.

    Large sets are thinned first: the first of each repeated point is kept (a layer's pieces share
    their corners), then the points inside the polygon of extremes go (:func:`_hull_candidates`).
    Neither can be a hull vertex, and the rest keep their order, so the hull and its vertex order are
    Qhull's on all the points. ``thin=False``: points known distinct and in convex position (a hull's
    vertices), which thinning would keep all of: straight to Qhull.
    """
    points = np.asarray(points, dtype=float)
    try:
        candidates = points
        if thin and len(points) >= _SORT_AFTER_FROM and len(_first_of_each(points[:_SORT_AFTER_FROM])) >= _INSIDE_FROM:
            # At least _INSIDE_FROM distinct points, so the inside ones go too: dropped first (the polygon
            # of extremes is the same), they leave far fewer points to sort; the same points, in order.
            keep = _hull_candidates(points)
            candidates = _first_of_each(points if keep is None else points[keep])
        elif thin:
            if len(points) >= _THIN_FROM:
                candidates = _first_of_each(points)
            if len(candidates) >= _INSIDE_FROM:
                keep = _hull_candidates(candidates)
                candidates = candidates if keep is None else candidates[keep]
        return candidates[_hull_vertices(candidates)]
    except (QhullError, ValueError):
        # All points on a line (or one point): the hull is the segment between the extremes.
        centred = points - points.mean(axis=0)
        direction = np.linalg.svd(centred, full_matrices=False)[2][0] if len(points) > 1 else np.array([1.0, 0.0])
        t = centred @ direction
        return points[[int(np.argmin(t)), int(np.argmax(t))]]


def min_area_rectangle(points: np.ndarray) -> Rectangle2D:
    """Exact minimum-area rectangle enclosing points (n, 2), by rotating calipers.

    One rectangle side lies on a hull edge (Freeman & Shapira). For each hull edge the three other
    supporting vertices (farthest along the edge both ways and farthest from it) are found by binary
    search in the sorted edge angles, as the calipers would find them: O(h log h) for h hull vertices.
    The long side is reported as ``long_dir``.
    """
    return _hull_rectangles([convex_hull_2d(points)])[0]


def _segment_rectangle(hull: np.ndarray) -> Rectangle2D:
    """The rectangle of a hull with fewer than 3 vertices (a segment or a point): width 0."""
    a, b = hull[0], hull[-1]
    span = float(np.linalg.norm(b - a))
    direction = (b - a) / span if span > 0 else np.array([1.0, 0.0])
    return Rectangle2D(centre=(a + b) / 2, long_dir=direction, length_mm=span, width_mm=0.0)


def _hull_rectangles(hulls: list[np.ndarray]) -> list[Rectangle2D]:
    """:func:`min_area_rectangle` of each of ``hulls`` (each (h, 2), counter-clockwise, as
    :func:`convex_hull_2d` gives it), all hulls in one pass: the per-hull arrays are laid end to end
    (edges, angles, projections) or padded to the longest hull (the unwrapped angles, the best edge),
    every value computed by the same operations as for one hull alone (the same bits)."""
    out: list[Rectangle2D | None] = [None] * len(hulls)
    full = [k for k, hull in enumerate(hulls) if len(hull) >= 3]
    for k, hull in enumerate(hulls):
        if len(hull) < 3:
            out[k] = _segment_rectangle(hull)
    if not full:
        return out  # type: ignore[return-value]
    count = len(full)
    size = np.array([len(hulls[k]) for k in full], dtype=np.int64)
    points = np.concatenate([np.asarray(hulls[k], dtype=float) for k in full])
    first = np.cumsum(size) - size
    following = np.arange(len(points)) + 1  # each vertex's next one (np.roll(hull, -1) per hull)
    following[first + size - 1] = first
    edges = points[following] - points
    keep = np.linalg.norm(edges, axis=1) > 0
    points, edges = points[keep], edges[keep]
    group = np.repeat(np.arange(count), size)[keep]
    size = np.bincount(group, minlength=count)
    first = np.cumsum(size) - size
    # Unwrapped edge angles per hull: rows padded with their last angle (no jump, nothing added).
    widest = int(size.max())
    column = np.arange(widest)
    padded = (first[:, None] + np.minimum(column[None, :], size[:, None] - 1)).ravel()
    local = np.arange(len(points)) - first[group]
    angle = np.unwrap(np.arctan2(edges[:, 1], edges[:, 0])[padded].reshape(count, widest), axis=1)[group, local]
    a0 = angle[first][group]

    def support(query: np.ndarray) -> np.ndarray:
        """Query angles (N,) to the direction ``query - pi/2`` of each hull's edges."""
        return a0 + np.mod(query - a0, 2 * np.pi)

    # The hull vertex extreme in each direction: binary search in its own hull's sorted angles.
    queries = np.stack([support(angle + np.pi / 2), support(angle + 3 * np.pi / 2), support(angle + np.pi)])
    extreme = np.empty(queries.shape, dtype=np.int64)
    for lo, n in zip(first.tolist(), size.tolist(), strict=True):
        extreme[:, lo : lo + n] = lo + np.searchsorted(angle[lo : lo + n], queries[:, lo : lo + n], side="left") % n
    i_max, i_min, i_far = extreme  # extremes along +d, -d and +n
    d = edges / np.linalg.norm(edges, axis=1)[:, None]
    n = np.stack([-d[:, 1], d[:, 0]], axis=1)  # inward normal of a counter-clockwise hull
    proj_max = np.einsum("ij,ij->i", points[i_max], d)
    proj_min = np.einsum("ij,ij->i", points[i_min], d)
    base = np.einsum("ij,ij->i", points, n)
    far = np.einsum("ij,ij->i", points[i_far], n)
    length = proj_max - proj_min
    width = far - base
    area = np.full((count, widest), np.inf)
    area[group, local] = length * width
    best = first + np.argmin(area, axis=1)
    along, across = d[best], n[best]
    centre = along * (proj_max[best] + proj_min[best])[:, None] / 2 + across * (base[best] + far[best])[:, None] / 2
    for g, k in enumerate(full):
        b = int(best[g])
        L, W = float(length[b]), float(width[b])
        direction = along[g]
        if W > L:
            direction, L, W = across[g], W, L
        out[k] = Rectangle2D(centre=centre[g].copy(), long_dir=direction.copy(), length_mm=L, width_mm=W)
    return out  # type: ignore[return-value]


@dataclass(frozen=True)
class LayerFrame:
    """A layer's projection plane, hull, rectangle and scanner orientation (eq. 20).

    origin: (3,) O_j on the axis line at the window's middle height (part frame, mm).
    basis: (2, 3) in-plane unit vectors (u, v); plane coordinates are (p . u, p . v).
    hull: (h, 2) convex hull of the projected pieces.
    rect: the rectangle the lines are laid in, ``long_dir`` the motion. The rectangles stage sets it
        to the minimum-area rectangle; the lines stage may turn it (:meth:`turned`).
    R_part_scanner: (3, 3) columns X (across the lines), Y (rect.long_dir: motion), Z = -axis.
    min_rect: the minimum-area rectangle (the article's), whatever ``rect`` is.
    """

    layer: Layer
    origin: np.ndarray
    basis: np.ndarray
    hull: np.ndarray
    rect: Rectangle2D
    R_part_scanner: np.ndarray
    min_rect: Rectangle2D

    def __post_init__(self) -> None:
        for a in (self.origin, self.basis, self.hull, self.R_part_scanner):
            a.setflags(write=False)

    def to_part(self, uv: np.ndarray) -> np.ndarray:
        """Plane coordinates (n, 2) to points (n, 3) on Pi_j in the part frame."""
        return self.origin + np.asarray(uv) @ self.basis

    @property
    def corners_mm(self) -> np.ndarray:
        """(4, 3) rectangle corners on Pi_j in the part frame."""
        return self.to_part(self.rect.corners)

    def turned(self, motion_dir: np.ndarray) -> LayerFrame:
        """This frame with the hull's bounding rectangle whose ``long_dir`` is ``motion_dir`` (2,)
        (the motion, not necessarily the longer side) and the scanner turned to match."""
        d = np.asarray(motion_dir, dtype=float) / np.linalg.norm(motion_dir)
        n = np.array([-d[1], d[0]])
        s, t = self.hull @ d, self.hull @ n
        rect = Rectangle2D(
            centre=d * (s.max() + s.min()) / 2 + n * (t.max() + t.min()) / 2,
            long_dir=d,
            length_mm=float(s.max() - s.min()),
            width_mm=float(t.max() - t.min()),
        )
        R = scanner_rotation(-self.layer.axis, d @ self.basis)
        return replace(self, rect=rect, R_part_scanner=R)


def plane_basis(axis: np.ndarray) -> np.ndarray:
    """(2, 3) orthonormal in-plane vectors (u, v) with u x v = axis."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = unit(_cross3(helper, axis))
    v = _cross3(axis, u)
    return np.stack([u, v])


def _cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of two 3-vectors (the same products and differences, without its per-call work)."""
    a0, a1, a2 = (float(x) for x in a)
    b0, b1, b2 = (float(x) for x in b)
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def fit_layer(layer: Layer) -> LayerFrame:
    """Project a layer on its plane, take the hull and the minimum rectangle, orient the scanner."""
    return fit_layers((layer,))[0]


def fit_layers(layers: Sequence[Layer]) -> tuple[LayerFrame, ...]:
    """:func:`fit_layer` of every layer (the rectangles in one pass, :func:`_hull_rectangles`)."""
    bases = [plane_basis(layer.axis) for layer in layers]
    hulls = [convex_hull_2d(layer.triangles.reshape(-1, 3) @ basis.T) for layer, basis in zip(layers, bases, strict=True)]
    # the hull's hull is itself: Qhull over a few points only (its vertex order is Qhull's)
    rects = _hull_rectangles([convex_hull_2d(hull, thin=False) for hull in hulls])
    frames = []
    for layer, basis, hull, rect in zip(layers, bases, hulls, rects, strict=True):
        axis = layer.axis
        R = scanner_rotation(-axis, rect.long_dir @ basis)
        frames.append(LayerFrame(layer=layer, origin=axis * layer.mid_height_mm, basis=basis, hull=hull, rect=rect,
                                 R_part_scanner=R, min_rect=rect))  # fmt: skip
    return tuple(frames)


def frame_layers(frame: Callable[[Layer], LayerFrame], layers: Sequence[Layer]) -> tuple[LayerFrame, ...]:
    """Stage: ``frame`` of every layer; the article's :func:`fit_layer` runs as :func:`fit_layers`."""
    return fit_layers(layers) if frame is fit_layer else tuple(frame(layer) for layer in layers)
