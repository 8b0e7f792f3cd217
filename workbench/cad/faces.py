"""B-rep faces carried on a tessellated part: per-triangle face ids, face types and parameters,
the classification the planner uses (hole walls, blends, view seeds) and display colours.

Pure numpy: nothing here needs OpenCASCADE, so a saved part's faces can be read without it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

#: Face types; ``BrepFaces.types`` indexes this tuple. ``bspline`` holds B-spline and Bezier
#: surfaces, ``other`` surfaces of revolution/extrusion and offsets.
FACE_TYPES = ("plane", "cylinder", "cone", "sphere", "torus", "bspline", "other")
PLANE, CYLINDER, CONE, SPHERE, TORUS, BSPLINE, OTHER = range(len(FACE_TYPES))

#: Display colour (RGB) per face type, for the browser's colour-by-face-type mode.
FACE_TYPE_RGB = np.array(
    [
        (170, 180, 195),  # plane: grey-blue
        (230, 120, 40),  # cylinder: orange
        (200, 60, 160),  # cone: magenta
        (60, 170, 90),  # sphere: green
        (70, 120, 220),  # torus: blue
        (220, 200, 40),  # bspline: yellow
        (120, 90, 60),  # other: brown
    ],
    dtype=np.uint8,
)

#: Roles of ``classify_faces``.
#: A cylinder or cone turning further than this round its axis is a hole (or boss) wall, a slot's
#: half-round end included, not a blend: fillets turn 90 deg or less between their two faces.
BLEND_MAX_SPAN_DEG = 150.0

ROLES = ("view_seed", "hole_wall", "blend", "small_feature")
VIEW_SEED, HOLE_WALL, BLEND, SMALL_FEATURE = range(len(ROLES))


def _readonly(*arrays: np.ndarray) -> None:
    for a in arrays:
        a.setflags(write=False)


@dataclass(frozen=True, eq=False)
class BrepFaces:
    """The B-rep face of every triangle of a Part, and each face's surface type and parameters.

    face_id (m,) int: face of triangle k, indexing the per-face arrays (F faces, 0..F-1).
    types (F,) int8: index into FACE_TYPES.
    origin (F, 3) mm: plane point, axis point (cylinder, cone, torus), sphere centre; NaN otherwise.
    axis (F, 3): plane outward normal, axis direction of cylinder/cone/torus; NaN otherwise.
    radius (F,) mm: cylinder/sphere radius, cone reference radius, torus major radius; NaN otherwise.
    minor_radius (F,) mm: torus tube radius; NaN otherwise.
    half_angle_deg (F,): cone half angle; NaN otherwise.
    solid (F,) int: index of the solid (in file order) the face belongs to.
    source_format: "STEP" or "IGES"; file_unit: the file's length unit as it states it;
    tolerance_mm: chordal deflection of the tessellation; solid_count: solids in the file;
    solid_names: names of the planned solids ('' when unnamed).
    """

    face_id: np.ndarray
    types: np.ndarray
    origin: np.ndarray
    axis: np.ndarray
    radius: np.ndarray
    minor_radius: np.ndarray
    half_angle_deg: np.ndarray
    solid: np.ndarray
    source_format: str = ""
    file_unit: str = ""
    tolerance_mm: float = math.nan
    solid_count: int = 0
    solid_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        _readonly(self.face_id, self.types, self.origin, self.axis, self.radius, self.minor_radius,
                  self.half_angle_deg, self.solid)  # fmt: skip

    @property
    def face_count(self) -> int:
        return int(len(self.types))

    def triangle_types(self) -> np.ndarray:
        """(m,) the face type of every triangle."""
        return self.types[self.face_id]

    def select(self, triangles: np.ndarray) -> BrepFaces:
        """The same faces for a subset/reordering of the triangles (index array or mask)."""
        return replace(self, face_id=np.asarray(self.face_id[triangles]).copy())

    def digest_bytes(self) -> bytes:
        """Content bytes for a Part's cache key."""
        parts = (self.face_id, self.types, self.origin, self.axis, self.radius, self.minor_radius, self.solid)
        return b"".join(np.ascontiguousarray(a).tobytes() for a in parts)


# --------------------------------------------------------------------------------- face geometry


@dataclass(frozen=True, eq=False)
class FaceGeometry:
    """What the tessellation says about each face (all (F,) unless named).

    area_mm2; size_mm: the diagonal of the face's bounding box; depth_mm: extent along the axis
    (cylinder, cone; NaN otherwise); span_deg: angle the face turns around its axis (cylinder, cone);
    concave: the outward normal points towards the axis (a hole wall, an inside fillet);
    neighbours: tuple of arrays, the faces sharing a mesh edge with each face.
    """

    area_mm2: np.ndarray
    size_mm: np.ndarray
    depth_mm: np.ndarray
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
    result = FaceGeometry(face_area, size, depth, span, concave, neighbours)
    _readonly(face_area, size, depth, span, concave)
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
        return cls(params.theta_t_deg, params.standoff_mm, params.depth_of_field_mm, params.scan_width_mm)

    @property
    def visible_depth_per_radius(self) -> float:
        return 2.0 * math.tan(math.radians(self.theta_t_deg))

    @property
    def max_visible_depth_mm(self) -> float:
        return (self.standoff_mm + 0.5 * self.depth_of_field_mm) * math.sin(math.radians(self.theta_t_deg))

    def visible_depth_mm(self, radius_mm: np.ndarray) -> np.ndarray:
        """Deepest point (mm below the rim) of a hole of radius r the fan can reach."""
        return np.minimum(self.visible_depth_per_radius * np.asarray(radius_mm, float), self.max_visible_depth_mm)

    @property
    def blend_arc_mm(self) -> float:
        return self.scan_width_mm

    @property
    def small_feature_mm(self) -> float:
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


def face_type_colours(part) -> np.ndarray:
    """(m, 3) uint8 RGB per triangle of ``part`` by its B-rep face type (FACE_TYPE_RGB); a part
    without B-rep faces (a mesh file) is all the ``other`` colour."""
    brep = getattr(part, "brep", None)
    if brep is None:
        return np.repeat(FACE_TYPE_RGB[OTHER][None], part.facet_count, axis=0)
    return FACE_TYPE_RGB[brep.triangle_types()]


def refined_face_ids(part, mesh) -> np.ndarray | None:
    """(m',) the B-rep face of every refined facet (its parent's face), or None for a mesh part."""
    brep = getattr(part, "brep", None)
    return None if brep is None else np.asarray(brep.face_id)[np.asarray(mesh.parent)]
