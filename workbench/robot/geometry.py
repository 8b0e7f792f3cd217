"""fcl geometry of the robot cell: the URDF's collision elements and the cell's boxes and cylinders.

Units: the API is in millimetres; the fcl objects are in metres inside (the collision world's
convention). A convex mesh becomes an fcl ``Convex`` (fast exact distances), any other mesh a
``BVHModel``.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import fcl
import numpy as np

from workbench.frames import MM_PER_M, pose_from_xyz_rpy_deg
from workbench.robot.errors import RobotError


@dataclass(frozen=True, eq=False)
class CollisionResult:
    """Result of :meth:`CollisionWorld.check_poses`.

    Attributes:
        in_collision: (n,) bool.
        pairs: per pose, the colliding pairs of object names (only the first found unless the
            check ran with ``all_pairs=True``).
    """

    in_collision: np.ndarray
    pairs: tuple[tuple[tuple[str, str], ...], ...]

    def __len__(self) -> int:
        return len(self.in_collision)


@dataclass(frozen=True, eq=False)
class MotionCheck:
    """Result of :meth:`CollisionWorld.check_motion` / :meth:`CollisionWorld.check_path`.

    Attributes:
        in_collision: some interpolated pose collides.
        first_index: index of the first colliding pose in ``q`` (None when free).
        first_segment: the path segment (i -> i+1) holding it (0 for a single motion).
        pairs: the colliding pairs at that pose.
        q: (m, nq) the interpolated joint vectors of the path.
        checked: how many of them were checked (in order: the check stops at the first collision).
    """

    in_collision: bool
    first_index: int | None
    first_segment: int | None
    pairs: tuple[tuple[str, str], ...]
    q: np.ndarray = field(repr=False)
    checked: int = 0


def fcl_transform(T_mm: np.ndarray) -> fcl.Transform:
    """An fcl transform (metres) of a 4x4 pose in mm."""
    return fcl.Transform(np.ascontiguousarray(T_mm[:3, :3]), T_mm[:3, 3] / MM_PER_M)


def box_geometry(size_mm: np.ndarray) -> fcl.Box:
    """An fcl box of edge lengths (3,) mm."""
    s = np.asarray(size_mm, dtype=float) / MM_PER_M
    return fcl.Box(float(s[0]), float(s[1]), float(s[2]))


def convex_geometry(vertices_mm: np.ndarray, faces: np.ndarray) -> fcl.Convex:
    """An fcl convex shape of a convex triangle mesh (vertices (n, 3) mm, faces (m, 3))."""
    v = np.ascontiguousarray(np.asarray(vertices_mm, dtype=float) / MM_PER_M)
    f = np.asarray(faces, dtype=np.int64)
    flat = np.hstack([np.full((len(f), 1), 3, dtype=np.int64), f]).ravel()
    return fcl.Convex(v, len(f), flat)


def shape_geometry(kind: str, size_mm: np.ndarray) -> tuple[object, np.ndarray]:
    """fcl geometry and bounding-box half extents (mm) of a cell Shape (box or cylinder)."""
    if kind == "box":
        return box_geometry(size_mm), np.asarray(size_mm, dtype=float) / 2.0
    r, h = float(size_mm[0]), float(size_mm[1])
    return fcl.Cylinder(r / MM_PER_M, h / MM_PER_M), np.array([r, r, h / 2.0])


def bvh_geometry(vertices_mm: np.ndarray, faces: np.ndarray) -> fcl.BVHModel:
    """An fcl triangle-mesh model (vertices (n, 3) mm, faces (m, 3))."""
    v = np.ascontiguousarray(np.asarray(vertices_mm, dtype=float) / MM_PER_M)
    f = np.ascontiguousarray(np.asarray(faces, dtype=np.int64))
    m = fcl.BVHModel()
    m.beginModel(len(v), len(f))
    m.addSubModel(v, f)
    m.endModel()
    return m


def _floats(text: str | None, n: int, default: float = 0.0) -> np.ndarray:
    if not text:
        return np.full(n, default)
    vals = [float(x) for x in text.split()]
    if len(vals) != n:
        raise RobotError(f"URDF value {text!r} should hold {n} numbers")
    return np.array(vals)


def _resolve_mesh(filename: str, urdf_path: Path) -> Path | None:
    """A mesh file of the URDF: relative to the URDF, or package://pkg/rest searched upwards."""
    if filename.startswith("file://"):
        p = Path(filename[7:])
        return p if p.is_file() else None
    if filename.startswith("package://"):
        rest = filename[len("package://") :]
        parts = rest.split("/", 1)
        tail = parts[1] if len(parts) == 2 else parts[0]
        for base in [urdf_path.parent, *urdf_path.parents]:
            for cand in (base / rest, base / tail):
                if cand.is_file():
                    return cand
        return None
    p = (urdf_path.parent / filename).resolve()
    return p if p.is_file() else None


def urdf_collision_geometry(
    urdf_path: Path,
) -> tuple[
    list[tuple[str, str, object, np.ndarray, np.ndarray, np.ndarray]], list[tuple[str, str, str]], list[str]
]:
    """Collision elements of a URDF.

    Returns ``(geoms, joints, skipped)``: geoms as (link, name, fcl geometry, T_link_geom mm,
    bbox centre mm, bbox half extents mm); joints as (parent, child, type); skipped names the
    elements that could not be turned into fcl geometry (e.g. a mesh file not found).
    """
    try:
        root = ET.parse(urdf_path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise RobotError(f"URDF file {urdf_path} cannot be read: {exc}") from None
    geoms = []
    skipped = []
    for link in root.findall("link"):
        lname = link.get("name")
        for k, col in enumerate(link.findall("collision")):
            name = lname if k == 0 else f"{lname}[{k}]"
            org = col.find("origin")
            xyz = _floats(org.get("xyz") if org is not None else None, 3) * MM_PER_M
            rpy = _floats(org.get("rpy") if org is not None else None, 3)
            T = pose_from_xyz_rpy_deg(xyz, np.degrees(rpy))
            g = col.find("geometry")
            shape = None if g is None else next(iter(g), None)
            if shape is None:
                skipped.append(f"{name}: no geometry")
                continue
            if shape.tag == "box":
                size = _floats(shape.get("size"), 3) * MM_PER_M
                geoms.append((lname, name, box_geometry(size), T, np.zeros(3), size / 2.0))
            elif shape.tag == "cylinder":
                r = float(shape.get("radius")) * MM_PER_M
                h = float(shape.get("length")) * MM_PER_M
                geoms.append(
                    (
                        lname,
                        name,
                        fcl.Cylinder(r / MM_PER_M, h / MM_PER_M),
                        T,
                        np.zeros(3),
                        np.array([r, r, h / 2.0]),
                    )
                )
            elif shape.tag == "sphere":
                r = float(shape.get("radius")) * MM_PER_M
                geoms.append((lname, name, fcl.Sphere(r / MM_PER_M), T, np.zeros(3), np.full(3, r)))
            elif shape.tag == "mesh":
                path = _resolve_mesh(shape.get("filename", ""), urdf_path)
                if path is None:
                    skipped.append(f"{name}: mesh {shape.get('filename')} not found")
                    continue
                try:
                    import trimesh

                    mesh = trimesh.load(path, force="mesh")
                except Exception as exc:  # noqa: BLE001 - any loader failure only skips the element
                    skipped.append(f"{name}: mesh {path} unreadable ({exc})")
                    continue
                scale = _floats(shape.get("scale"), 3, default=1.0)
                v = np.asarray(mesh.vertices, dtype=float) * scale * MM_PER_M
                lo, hi = v.min(axis=0), v.max(axis=0)
                geom = convex_geometry(v, mesh.faces) if mesh.is_convex else bvh_geometry(v, mesh.faces)
                geoms.append((lname, name, geom, T, (lo + hi) / 2.0, (hi - lo) / 2.0))
            else:
                skipped.append(f"{name}: unsupported geometry {shape.tag}")
    joints = []
    for j in root.findall("joint"):
        p, c = j.find("parent"), j.find("child")
        if p is not None and c is not None:
            joints.append((p.get("link"), c.get("link"), j.get("type", "fixed")))
    return geoms, joints, skipped


_GEOMETRY_CACHE: dict[tuple, tuple] = {}


def cached_urdf_collision_geometry(urdf_path: Path) -> tuple[list, list, list]:
    """:func:`urdf_collision_geometry`, read once per file version (path, modification time, size;
    the last four files): fcl geometry is immutable and shared between collision worlds (each
    places its own collision objects); the arrays are read-only."""
    st = urdf_path.stat()
    key = (str(urdf_path.resolve()), st.st_mtime_ns, st.st_size)
    if key not in _GEOMETRY_CACHE:
        geoms, joints, skipped = urdf_collision_geometry(urdf_path)
        for g in geoms:
            for a in g[3:]:
                a.setflags(write=False)
        while len(_GEOMETRY_CACHE) >= 4:
            del _GEOMETRY_CACHE[next(iter(_GEOMETRY_CACHE))]
        _GEOMETRY_CACHE[key] = (geoms, joints, skipped)
    return _GEOMETRY_CACHE[key]


def obb_overlap(ca: np.ndarray, Ra: np.ndarray, ea: np.ndarray, cb: np.ndarray, Rb: np.ndarray,
                 eb: np.ndarray) -> np.ndarray:  # fmt: skip
    """(m,) oriented boxes a and b overlap (separating-axis test, 15 axes): centres (m, 3) mm,
    rotations (m, 3, 3), half extents (m, 3) mm. Boxes that do not overlap are apart. The axes in
    three rounds (a's, b's, the nine cross products), each only on the pairs no earlier one separated."""
    RaT = np.swapaxes(Ra, 1, 2)
    Rab = RaT @ Rb  # b's axes in a's frame
    t = (RaT @ (cb - ca)[:, :, None])[:, :, 0]  # b's centre in a's frame
    A = np.abs(Rab) + 1e-9
    out = ~np.any(np.abs(t) > ea + (A @ eb[:, :, None])[:, :, 0], axis=1)  # a's axes
    k = np.flatnonzero(out)
    t, Rab, A, ea, eb = t[k], Rab[k], A[k], ea[k], eb[k]
    keep = ~np.any(np.abs((t[:, None, :] @ Rab)[:, 0]) > (ea[:, None, :] @ A)[:, 0] + eb, axis=1)  # b's
    out[k[~keep]] = False
    k, t, Rab, A, ea, eb = k[keep], t[keep], Rab[keep], A[keep], ea[keep], eb[keep]
    n1, n2 = [1, 2, 0], [2, 0, 1]  # the axes a_i x b_j, all nine at once: (m, i, j)
    ra = ea[:, n1, None] * A[:, n2, :] + ea[:, n2, None] * A[:, n1, :]
    rb = eb[:, None, n1] * A[:, :, n2] + eb[:, None, n2] * A[:, :, n1]
    gap = np.abs(t[:, n2, None] * Rab[:, n1, :] - t[:, n1, None] * Rab[:, n2, :])
    out[k[np.any(gap > ra + rb, axis=(1, 2))]] = False
    return out


def corner_groups(n_frames: int, idx: np.ndarray, pts: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Link frames grouped by their number of bounding-box corners: (frame indices (g,), corners
    (g, 3, k) mm in each frame) per group, from each corner's frame index ``idx`` (K,) and point
    ``pts`` (K, 3); no frame's corners padded to the largest count."""
    counts = np.bincount(idx, minlength=n_frames)
    return [(np.flatnonzero(counts == k), np.stack([pts[idx == f].T for f in np.flatnonzero(counts == k)]))
            for k in np.unique(counts[counts > 0])]  # fmt: skip


def corner_travel_mm(F: np.ndarray, groups: list[tuple[np.ndarray, np.ndarray]], ends: np.ndarray) -> list[float]:
    """The largest corner displacement (mm) between consecutive samples of each path: ``F``
    (sum m_i, frames, 4, 4) mm the link frames of the paths one after another, ``ends`` (paths,)
    where each ends in F, ``groups`` :func:`corner_groups`."""
    ends = np.asarray(ends, dtype=np.int64)
    starts = np.r_[0, ends[:-1]]
    d2 = np.zeros(len(F))  # d2[i]: the largest squared corner step from sample i to i + 1 of its path
    for fi, C in groups:
        G = F[:, fi]
        X = G[..., :3, :3] @ C[None] + G[..., :3, 3:4]  # (sum m_i, g, 3, k): the group's corners
        S = np.diff(X, axis=0)
        np.maximum(d2[:-1], np.max(np.sum(S * S, axis=2), axis=(1, 2)), out=d2[:-1])
    d2[ends - 1] = 0.0  # the step from a path's last sample to the next path's first is no step
    travel = np.maximum.reduceat(d2, starts) if len(ends) else d2[:0]
    return [float(np.sqrt(t)) for t in travel]


def hull_object(vertices_mm: np.ndarray, T_base_mesh: np.ndarray) -> fcl.CollisionObject | None:
    """The convex hull of a static mesh as an fcl object at its pose (None when the points span no
    volume): anything the clearance away from the hull is that far from the mesh."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(vertices_mm)
    except (QhullError, ValueError):
        return None
    used, faces = np.unique(hull.simplices, return_inverse=True)
    faces = faces.reshape(-1, 3)
    return fcl.CollisionObject(convex_geometry(vertices_mm[used], faces), fcl_transform(T_base_mesh))
