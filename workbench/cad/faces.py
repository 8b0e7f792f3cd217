"""What the planner can use of a part's B-rep faces (``cad.brep.BrepFaces``): each face measured on
the mesh, the classification (hole walls, blends, view seeds) and display colours by face type.

Pure numpy: nothing here needs OpenCASCADE.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from workbench.cad.brep import (  # noqa: F401  (FACE_TYPES and the codes are part of this API)
    BSPLINE,
    CONE,
    CYLINDER,
    FACE_TYPE_RGB,
    FACE_TYPES,
    OTHER,
    PLANE,
    SPHERE,
    TORUS,
    BrepFaces,
)

#: A cylinder or cone turning further than this round its axis is a hole (or boss) wall, a slot's
#: half-round end included, not a blend: fillets turn 90 deg or less between their two faces.
BLEND_MAX_SPAN_DEG = 150.0

#: Roles of ``classify_faces``.
ROLES = ("view_seed", "hole_wall", "blend", "small_feature")
VIEW_SEED, HOLE_WALL, BLEND, SMALL_FEATURE = range(len(ROLES))


def _readonly(*arrays: np.ndarray) -> None:
    for a in arrays:
        a.setflags(write=False)


# --------------------------------------------------------------------------------- face geometry


@dataclass(frozen=True, eq=False)
class FaceGeometry:
    """What the tessellation says about each face (all (F,) unless named).

    area_mm2; size_mm: the diagonal of the face's bounding box; depth_mm: extent along the axis
    (cylinder, cone; NaN otherwise); centre_mm (F, 3): for those, the axis point at the middle of
    that extent (else the bounding-box centre); span_deg: angle the face turns around its axis (cylinder, cone);
    concave: the outward normal points towards the axis (a hole wall, an inside fillet);
    neighbours: tuple of arrays, the faces sharing a mesh edge with each face.
    """

    area_mm2: np.ndarray
    size_mm: np.ndarray
    depth_mm: np.ndarray
    centre_mm: np.ndarray
    span_deg: np.ndarray
    concave: np.ndarray
    neighbours: tuple[np.ndarray, ...]


def face_geometry(vertices: np.ndarray, faces: np.ndarray, brep: BrepFaces) -> FaceGeometry:
    """Areas, sizes, depths, angular spans, concavity and neighbours of the faces of a mesh."""
    from workbench.part import edge_topology, facet_areas, facet_normals

    F = brep.face_count
    fid = np.asarray(brep.face_id)
    tri = vertices[faces]
    area = facet_areas(tri)
    normals = facet_normals(tri)
    centroid = tri.mean(axis=1)
    face_area = np.bincount(fid, weights=area, minlength=F)
    lo = np.full((F, 3), np.inf)
    hi = np.full((F, 3), -np.inf)
    corners = tri.reshape(-1, 3)
    owner = np.repeat(fid, 3)
    np.minimum.at(lo, owner, corners)
    np.maximum.at(hi, owner, corners)
    size = np.where(np.isfinite(lo).all(axis=1), np.linalg.norm(hi - lo, axis=1), 0.0)

    axial = np.isin(brep.types, (CYLINDER, CONE, TORUS))
    depth = np.full(F, np.nan)
    centre = np.where(np.isfinite(lo), 0.5 * (lo + hi), np.nan)
    span = np.full(F, np.nan)
    concave = np.zeros(F, dtype=bool)
    ax = np.nan_to_num(brep.axis[fid])
    org = np.nan_to_num(brep.origin[fid])
    rel = centroid - org
    along = np.einsum("ij,ij->i", rel, ax)
    radial = rel - along[:, None] * ax
    outward = np.einsum("ij,ij->i", normals, radial) * area
    vote = np.bincount(fid, weights=outward, minlength=F)
    concave[axial] = vote[axial] < 0
    for f in np.flatnonzero(np.isin(brep.types, (CYLINDER, CONE))):
        mine = fid == f
        if not mine.any():
            continue
        heights = ((tri[mine] - brep.origin[f]) @ brep.axis[f]).ravel()
        depth[f] = float(np.ptp(heights))
        centre[f] = brep.origin[f] + 0.5 * (heights.min() + heights.max()) * brep.axis[f]
        span[f] = _angular_span_deg(radial[mine], brep.axis[f])
    # Face adjacency across mesh edges whose two triangles belong to different faces.
    topo = edge_topology(faces)
    edge_of = topo.face_edges.ravel()
    tri_of = np.repeat(np.arange(len(faces)), 3)
    order = np.argsort(edge_of, kind="stable")
    e = edge_of[order]
    same = np.flatnonzero(e[1:] == e[:-1])
    fa, fb = fid[tri_of[order[same]]], fid[tri_of[order[same + 1]]]
    cross = fa != fb
    pairs = np.unique(np.stack([np.concatenate([fa[cross], fb[cross]]), np.concatenate([fb[cross], fa[cross]])], 1),
                      axis=0)  # fmt: skip
    starts = np.searchsorted(pairs[:, 0], np.arange(F + 1)) if len(pairs) else np.zeros(F + 1, dtype=np.int64)
    neighbours = tuple(pairs[starts[f] : starts[f + 1], 1].copy() for f in range(F))
    result = FaceGeometry(face_area, size, depth, centre, span, concave, neighbours)
    _readonly(face_area, size, depth, centre, span, concave)
    return result


def _angular_span_deg(radial: np.ndarray, axis: np.ndarray) -> float:
    """Angle (deg) covered by radial vectors (k, 3) around ``axis``: 360 minus the largest gap."""
    a = np.asarray(axis, dtype=float)
    ref = np.cross(a, [1.0, 0.0, 0.0])
    if np.linalg.norm(ref) < 1e-6:
        ref = np.cross(a, [0.0, 1.0, 0.0])
    ref /= np.linalg.norm(ref)
    other = np.cross(a, ref)
    phi = np.sort(np.arctan2(radial @ other, radial @ ref))
    if len(phi) < 2:
        return 0.0
    gaps = np.diff(np.concatenate([phi, phi[:1] + 2 * math.pi]))
    return float(np.degrees(2 * math.pi - gaps.max()))


# ---------------------------------------------------------------------------------- classification


@dataclass(frozen=True)
class FaceRules:
    """Thresholds of ``classify_faces`` (mm, deg), derived from the scan parameters.

    visible_depth_per_radius = 2 tan(theta_T): a ray must meet a hole wall within theta_T of the
    wall's normal, i.e. at least 90 - theta_T from the hole axis; entering through the opening (2 r
    across) it descends at most 2 r tan(theta_T) before it meets the far wall. It must also stay in
    the depth window, so it descends at most (H + h/2) sin(theta_T). A concave cylinder deeper than
    min(2 r tan theta_T, (H + h/2) sin theta_T) cannot be seen to its bottom: a hole wall.
    A hole wall is a concave cylinder turning more than BLEND_MAX_SPAN_DEG round its axis (a slot's
    half-round end counts) that is deeper than that.
    blend_arc_mm = w: a curved face (cylinder, cone, torus, sphere, B-spline) whose arc across its
    curvature (r x span) is shorter than one scan line's width, that lies between two or more faces
    and turns at most BLEND_MAX_SPAN_DEG round its axis, is a blend (fillet, round, conical chamfer).
    small_feature_mm = w / 2: any other face smaller than that (its bounding diagonal) is a small
    feature; everything else seeds views (planes and cylinders above the blend size).
    """

    theta_t_deg: float
    standoff_mm: float
    depth_of_field_mm: float
    scan_width_mm: float

    @classmethod
    def from_params(cls, params) -> FaceRules:
        """The rules of a plan's ScanParams (theta_T, H, h, w)."""
        return cls(params.theta_t_deg, params.standoff_mm, params.depth_of_field_mm, params.scan_width_mm)

    @property
    def visible_depth_per_radius(self) -> float:
        """Deepest visible point of a hole per mm of its radius: 2 tan(theta_T)."""
        return 2.0 * math.tan(math.radians(self.theta_t_deg))

    @property
    def max_visible_depth_mm(self) -> float:
        """Deepest visible point of any hole (mm): (H + h/2) sin(theta_T)."""
        return (self.standoff_mm + 0.5 * self.depth_of_field_mm) * math.sin(math.radians(self.theta_t_deg))

    def min_visible_radius_mm(self, depth_mm: np.ndarray) -> np.ndarray:
        """Smallest radius (mm) of a hole whose wall the fan sees to ``depth_mm`` below the rim:
        depth / (2 tan theta_T); NaN where the depth exceeds (H + h/2) sin theta_T (no radius)."""
        d = np.asarray(depth_mm, float)
        with np.errstate(invalid="ignore"):
            return np.where(d <= self.max_visible_depth_mm, d / self.visible_depth_per_radius, np.nan)

    def visible_depth_mm(self, radius_mm: np.ndarray) -> np.ndarray:
        """Deepest point (mm below the rim) of a hole of radius r the fan can reach."""
        return np.minimum(self.visible_depth_per_radius * np.asarray(radius_mm, float), self.max_visible_depth_mm)

    @property
    def blend_arc_mm(self) -> float:
        """Arc (mm) across its curvature below which a curved face can be a blend: w."""
        return self.scan_width_mm

    @property
    def small_feature_mm(self) -> float:
        """Bounding diagonal (mm) below which a face is a small feature: w / 2."""
        return 0.5 * self.scan_width_mm


def classify_faces(geometry: FaceGeometry, brep: BrepFaces, rules: FaceRules) -> np.ndarray:
    """(F,) role of every face, indexing ROLES (view_seed, hole_wall, blend, small_feature)."""
    t = np.asarray(brep.types)
    F = len(t)
    role = np.full(F, VIEW_SEED, dtype=np.int8)
    n_neighbours = np.array([len(n) for n in geometry.neighbours], dtype=np.int64)
    r = np.asarray(brep.radius, float)
    curvature_r = np.where(t == TORUS, brep.minor_radius, r)
    # A B-spline's radius is not known: its smaller bounding size stands in for the arc.
    span = np.where(np.isfinite(geometry.span_deg), geometry.span_deg, 90.0)
    arc = np.where(np.isfinite(curvature_r), curvature_r * np.radians(span), geometry.size_mm)
    arc = np.where(t == BSPLINE, np.minimum(arc, geometry.area_mm2 / np.maximum(geometry.size_mm, 1e-9)), arc)
    curved = t != PLANE
    partial = ~(np.isfinite(geometry.span_deg) & (geometry.span_deg > BLEND_MAX_SPAN_DEG))
    blend = curved & partial & (arc < rules.blend_arc_mm) & (n_neighbours >= 2)
    hole = (t == CYLINDER) & geometry.concave & np.isfinite(geometry.depth_mm) & ~partial
    hole &= geometry.depth_mm > rules.visible_depth_mm(np.nan_to_num(r))
    small = geometry.size_mm < rules.small_feature_mm
    role[small] = SMALL_FEATURE
    role[blend] = BLEND
    role[hole] = HOLE_WALL
    return role


def face_type_colours(part, mesh=None) -> np.ndarray:
    """(m, 3) uint8 RGB per triangle of ``part`` (or per refined facet of ``mesh``, a RefinedMesh of
    it) by its B-rep face type (FACE_TYPE_RGB); a part without B-rep faces (a mesh file) is all the
    ``other`` colour."""
    brep = getattr(part, "brep", None)
    count = part.facet_count if mesh is None else mesh.facet_count
    if brep is None:
        return np.repeat(FACE_TYPE_RGB[OTHER][None], count, axis=0)
    face_id = np.asarray(brep.face_id) if mesh is None else refined_face_ids(part, mesh)
    return FACE_TYPE_RGB[brep.types[face_id]]


def refined_face_ids(part, mesh) -> np.ndarray | None:
    """(m',) the B-rep face of every refined facet (its parent's face), or None for a mesh part."""
    brep = getattr(part, "brep", None)
    return None if brep is None else np.asarray(brep.face_id)[np.asarray(mesh.parent)]
