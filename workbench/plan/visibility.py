"""Visibility in the planning core: first hits of rays (embree), surface samples, and what a scan line sees.

One model of the sensor for the planner and the simulator (``workbench.sim`` re-exports these):

- the fan lies in the scanner's X-Z plane, half-angle ``atan(w / 2H)`` (the line is w wide at z = H);
- a point is measured by a line when the laser plane of one of its poses passes within half a step
  of it, it lies inside the fan, its depth z_s is in the window ``[H - h/2, H + h/2]``, its facet is
  within the direction-angle limit of the scanner axis (theta_T), and the segment from the laser
  source to it is free of the part (:meth:`RayCaster.blocked`).

:func:`sweep_line` is the geometric part of that test (no ray), used per scan line by the simulator's
coverage reasons and by the planner's coverage-driven completion (``workbench.plan.cover``).
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from workbench.errors import ParameterError
from workbench.frames import row_norms

#: Cap on the surface samples; the spacing grows to stay below it.
MAX_SAMPLES = 400_000


def has_embree() -> bool:
    """True when the embree backend (embreex) can be imported."""
    try:
        import embreex  # noqa: F401
    except ImportError:
        return False
    return True


class RayCaster:
    """First hits of rays on a triangle mesh (mm): embree picks the triangle, float64 the point.

    ``first_hits(origins, directions)`` -> (facet (n,) int64, -1 on a miss; t (n,) float64 ray
    parameter of the hit along the unit direction, NaN on a miss or a ray parallel to the facet).
    """

    def __init__(
        self, vertices: np.ndarray, faces: np.ndarray, use_embree: bool | None = None, normals: np.ndarray | None = None
    ) -> None:
        """``normals``: the facets' ``facet_normals`` (m, 3) where the caller has them (a RefinedMesh's)."""
        from workbench.part import facet_normals

        self.vertices = np.ascontiguousarray(vertices, dtype=np.float64)
        self.faces = np.ascontiguousarray(faces, dtype=np.int64)
        if self.faces.ndim != 2 or self.faces.shape[1] != 3 or len(self.faces) == 0:
            raise ParameterError("the mesh to scan holds no triangles")
        self.normals = facet_normals(self.vertices[self.faces]) if normals is None else np.asarray(normals, dtype=float)
        self.plane_d = np.einsum("ij,ij->i", self.normals, self.vertices[self.faces[:, 0]])
        lo, hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
        self.centre = 0.5 * (lo + hi)
        self.size_mm = float(np.linalg.norm(hi - lo)) or 1.0  # (hi - lo: np.ptp)
        self.extent_mm = float((hi - lo).max())  # the largest of the box's edges
        use_embree = has_embree() if use_embree is None else use_embree
        self.backend = "embree" if use_embree else "numpy"
        self.cast_s = 0.0
        self.rays_cast = 0
        if use_embree:
            from embreex import rtcore_scene
            from embreex.mesh_construction import TriangleMesh

            self._scene = rtcore_scene.EmbreeScene()
            vertices, indices = _embree_rows((self.vertices - self.centre).astype(np.float32), self.faces.astype(np.int32))
            TriangleMesh(scene=self._scene, vertices=vertices, indices=indices)
        else:
            import trimesh
            from trimesh.ray.ray_triangle import RayMeshIntersector

            self._slow = RayMeshIntersector(trimesh.Trimesh(self.vertices, self.faces, process=False))

    @classmethod
    def of(cls, mesh) -> RayCaster:
        """A caster of anything with ``vertices`` and ``faces`` (Part, RefinedMesh, Trimesh), a
        (vertices, faces) tuple, or a RayCaster (returned as is)."""
        if isinstance(mesh, RayCaster):
            return mesh
        if isinstance(mesh, tuple):
            return cls(*mesh)
        return cls(np.asarray(mesh.vertices), np.asarray(mesh.faces))

    def _ids(self, origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        if self.backend == "embree":
            ids = self._scene.run(
                np.ascontiguousarray(origins - self.centre, dtype=np.float32),
                np.ascontiguousarray(directions, dtype=np.float32),
            )
        else:
            ids = self._slow.intersects_first(origins, directions)
        self.cast_s += time.perf_counter() - t0
        self.rays_cast += len(origins)
        return np.asarray(ids, dtype=np.int64)

    def ids32(self, origins_centred: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """Facet ids (n,) of float32 rays whose origins are already relative to ``centre``."""
        if self.backend != "embree":
            return self._ids(np.asarray(origins_centred, np.float64) + self.centre, directions)
        t0 = time.perf_counter()
        ids = self._scene.run(
            np.ascontiguousarray(origins_centred, dtype=np.float32), np.ascontiguousarray(directions, dtype=np.float32)
        )
        self.cast_s += time.perf_counter() - t0
        self.rays_cast += len(origins_centred)
        return np.asarray(ids, dtype=np.int64)

    def first_hits(self, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """First hits of rays (origins, unit directions (n, 3)): facet (n,) int64 (-1: miss), t (n,) mm."""
        origins = np.asarray(origins, dtype=np.float64)
        directions = np.asarray(directions, dtype=np.float64)
        tri = self._ids(origins, directions)
        t = np.full(len(tri), np.nan)
        hit = np.flatnonzero(tri >= 0)
        if len(hit):
            facet = tri[hit]
            n = self.normals[facet]
            denom = np.einsum("ij,ij->i", n, directions[hit])
            num = self.plane_d[facet] - np.einsum("ij,ij->i", n, origins[hit])
            ok = np.abs(denom) > 1e-12
            t[hit[ok]] = num[ok] / denom[ok]
        return tri, t

    def blocked(self, origins: np.ndarray, targets: np.ndarray, own_facet: np.ndarray | None = None) -> np.ndarray:
        """(n,) the segment from each origin to its target crosses the mesh (ends excluded by 0.01 mm
        and, when given, hits of ``own_facet`` ignored)."""
        origins = np.asarray(origins, dtype=np.float64)
        vec = np.asarray(targets, dtype=np.float64) - origins
        dist = row_norms(vec)
        d = vec / np.maximum(dist, 1e-12)[:, None]
        eps = max(1e-2, 1e-6 * self.size_mm)
        tri, t = self.first_hits(origins + eps * d, d)
        out = (tri >= 0) & np.isfinite(t) & (t > 0) & (t < dist - 2 * eps)
        if own_facet is not None:
            out &= tri != np.asarray(own_facet)
        return out


def _embree_rows(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``embreex.TriangleMesh``'s vertices (n, 3) float32 and faces (m, 3) int32 as object arrays of
    the same numbers: (n, 3) of Python floats, (m,) of tuples of ints. It copies them element by
    element through Python indexing, which then fetches an object instead of making a NumPy scalar
    (a row view and three scalars per face): the build takes half the time, on the same values."""
    rows = np.empty(vertices.shape, dtype=object)
    rows[...] = vertices.astype(np.float64)  # (float32 to float64 is exact)
    corners = np.arange(len(vertices)).astype(object)[faces.T]  # (3, m): each index one object, shared
    return rows, np.fromiter(zip(corners[0], corners[1], corners[2], strict=True), dtype=object, count=len(faces))


_CASTERS: OrderedDict[int, tuple[object, RayCaster]] = OrderedDict()  # id(mesh) -> (mesh, its caster)
_CASTERS_LOCK = threading.Lock()


def cached_caster(mesh, keep: int = 2) -> RayCaster:
    """The RayCaster of ``mesh`` (anything :meth:`RayCaster.of` takes), built once and kept for the
    last ``keep`` meshes (by identity: the mesh is held, so its id stays its own)."""
    if isinstance(mesh, RayCaster):
        return mesh
    with _CASTERS_LOCK:
        hit = _CASTERS.get(id(mesh))
    if hit is not None and hit[0] is mesh:
        return hit[1]
    caster = RayCaster.of(mesh)
    with _CASTERS_LOCK:
        _CASTERS[id(mesh)] = (mesh, caster)
        _CASTERS.move_to_end(id(mesh))
        while len(_CASTERS) > keep:
            _CASTERS.popitem(last=False)
    return caster


@dataclass(frozen=True, eq=False)
class SurfaceSamples:
    """Area-uniform points on a set of facets: points (S, 3), facet (S,), weight (S,) mm^2; ``pooled``
    (2, m) int64 or None: the facets pooled without a sample of their own (row 0) and the facet whose
    sample stands for each (row 1; :func:`sample_surface`'s ``pool_small``)."""

    points: np.ndarray
    facet: np.ndarray
    weight: np.ndarray
    spacing_mm: float
    pooled: np.ndarray | None = None


def sample_surface(
    vertices: np.ndarray, faces: np.ndarray, facets: np.ndarray | None = None, spacing_mm: float = 2.0,
    seed: int = 0, max_samples: int = MAX_SAMPLES, min_per_facet: int = 1, pool_small: bool = False,
    normals: np.ndarray | None = None, areas: np.ndarray | None = None,
) -> SurfaceSamples:  # fmt: skip
    """``max(min_per_facet, round(area / spacing^2))`` uniform random points on each facet.

    ``normals``, ``areas``: all the faces' ``facet_normals`` (m, 3) and ``facet_areas`` (m,) mm^2,
    where the caller has them (a RefinedMesh's).

    ``pool_small``: the facets whose share rounds to no sample are pooled instead (:func:`pooled_facets`):
    one sample per run of about one cell (spacing^2) of their area, on the run's first facet and weighted
    by the run's area, so the samples follow the area, not the facet count; the run's other facets get none.
    """
    from workbench.part import facet_areas

    faces = np.asarray(faces)
    facets = np.arange(len(faces)) if facets is None else np.asarray(facets, dtype=np.int64)
    tri = np.asarray(vertices, dtype=float)[faces[facets]]
    area = facet_areas(tri) if areas is None else np.asarray(areas, dtype=float)[facets]
    total = float(area.sum())
    spacing = float(spacing_mm)
    if total / spacing**2 > max_samples:
        spacing = math.sqrt(total / max_samples)
    count = np.maximum(0 if pool_small else min_per_facet, np.round(area / spacing**2)).astype(np.int64)
    weight = area / np.maximum(count, 1)
    pooled = None
    if pool_small:
        small = np.flatnonzero(count == 0)
        first, run_area, run = pooled_facets(tri[small], area[small], spacing**2,
                                             None if normals is None else np.asarray(normals)[facets[small]])  # fmt: skip
        count[small[first]], weight[small[first]] = 1, run_area
        bare = np.ones(len(small), dtype=bool)
        bare[first] = False
        pooled = np.stack([facets[small[bare]], facets[small[first[run[bare]]]]])
    owner = np.repeat(np.arange(len(facets)), count)
    rng = np.random.default_rng(seed)
    u, v = rng.random(len(owner)), rng.random(len(owner))
    flip = u + v > 1.0
    u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
    t = tri[owner]
    pts = t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])
    return SurfaceSamples(points=pts, facet=facets[owner], weight=weight[owner], spacing_mm=spacing,
                          pooled=pooled)  # fmt: skip


def _spread_bits(x: np.ndarray) -> np.ndarray:
    """The low 21 bits of ``x`` (uint64) two zero bits apart (a Morton code's one coordinate)."""
    x = x & np.uint64(0x1FFFFF)
    for shift, mask in ((32, 0x1F00000000FFFF), (16, 0x1F0000FF0000FF), (8, 0x100F00F00F00F00F),
                        (4, 0x10C30C30C30C30C3), (2, 0x1249249249249249)):  # fmt: skip
        x = (x | (x << np.uint64(shift))) & np.uint64(mask)
    return x


def pooled_facets(
    tri: np.ndarray, area: np.ndarray, cell_mm2: float, normals: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Runs of small facets (triangles (m, 3, 3) mm, areas (m,) mm^2, ``facet_normals`` (m, 3) of them
    computed when not given) of about ``cell_mm2`` of area each:
    (first (r,) the facet that opens each run, run_area (r,) mm^2 the run's area, summing to the total,
    run (m,) each facet's run).

    The facets are ordered by the direction of their normal (54 bins: the dominant axis and its sign,
    3 x 3 over the other two components) and then along a Morton curve over cubes of sqrt(cell_mm2), so
    a run is a patch of near facets of like normals: a run opens at each direction bin, at a jump of
    over two cells' sides between consecutive facets, and where the area since the last of those passes
    a whole number of cells.
    """
    if not len(area):
        return np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0, dtype=np.int64)
    from workbench.part import facet_normals

    n = facet_normals(tri) if normals is None else normals
    a = np.abs(n)  # (argmax along rows of three, the first of equals, written out: faster)
    dominant = np.where((a[:, 0] >= a[:, 1]) & (a[:, 0] >= a[:, 2]), 0, np.where(a[:, 1] >= a[:, 2], 1, 2))
    rows = np.arange(len(n))
    side = np.sign(n[rows, dominant]) > 0
    others = np.stack([n[rows, (dominant + 1) % 3], n[rows, (dominant + 2) % 3]], axis=1)
    others /= np.maximum(np.abs(n[rows, dominant]), 1e-12)[:, None]
    sub = np.clip(np.floor((others + 1.0) * 1.5), 0, 2).astype(np.int64)
    direction = (dominant * 2 + side) * 9 + sub[:, 0] * 3 + sub[:, 1]
    centroid = (tri[:, 0] + tri[:, 1] + tri[:, 2]) / 3  # (tri.mean(axis=1), the same sums: faster)
    cells = np.floor((centroid - centroid.min(axis=0)) / math.sqrt(cell_mm2)).astype(np.uint64)
    morton = _spread_bits(cells[:, 0]) | (_spread_bits(cells[:, 1]) << np.uint64(1))
    morton |= _spread_bits(cells[:, 2]) << np.uint64(2)
    order = np.lexsort((morton, direction))  # (stable: ties in facet order)
    # Pieces of the order: a new one at each direction bin and each jump of over two cells between
    # consecutive centroids; within a piece a run opens at each whole cell of area before the facet.
    jump = np.linalg.norm(np.diff(centroid[order], axis=0), axis=1) > 2.0 * math.sqrt(cell_mm2)
    piece = np.cumsum(np.r_[True, (np.diff(direction[order]) != 0) | jump]) - 1
    before = np.concatenate([[0.0], np.cumsum(area[order])[:-1]])
    start = before[np.r_[0, np.flatnonzero(np.diff(piece)) + 1]][piece]
    cell = np.floor((before - start) / cell_mm2)
    opens = np.flatnonzero(np.r_[True, (cell[1:] != cell[:-1]) | (piece[1:] != piece[:-1])])
    run = np.empty(len(area), dtype=np.int64)
    opening = np.zeros(len(area), dtype=bool)
    opening[opens] = True
    run[order] = np.cumsum(opening) - 1
    return order[opens], np.add.reduceat(area[order], opens), run


@dataclass(frozen=True)
class SensorModel:
    """The numbers of the sweep test: depth window (mm), tan of the fan's half-angle, cos of the
    direction-angle limit, the scan step (mm) and the angle reference ("axis" or "ray")."""

    window_mm: tuple[float, float]
    tan_half_fan: float
    cos_limit: float
    step_mm: float
    angle_reference: str = "axis"

    @classmethod
    def of_params(cls, params) -> SensorModel:
        """The model of ScanParams (w, H, h, theta_T, step): the simulator's default LineScanner's."""
        half = params.depth_of_field_mm / 2.0
        return cls(
            window_mm=(params.standoff_mm - half, params.standoff_mm + half),
            tan_half_fan=params.scan_width_mm / (2.0 * params.standoff_mm),
            cos_limit=math.cos(math.radians(params.theta_t_deg)),
            step_mm=float(params.step_mm),
        )


@dataclass(frozen=True, eq=False)
class Sweep:
    """Per point, the pose of one line nearest its laser plane and the three tests.

    pose: (n,) index into the line's poses; along_mm: (n,) |distance| of the point from that
    pose's laser plane; swept: inside the fan and between the line's profiles; depth_ok, angle_ok.
    """

    pose: np.ndarray
    along_mm: np.ndarray
    swept: np.ndarray
    depth_ok: np.ndarray
    angle_ok: np.ndarray

    @property
    def ok(self) -> np.ndarray:
        """Measured unless occluded."""
        return self.swept & self.depth_ok & self.angle_ok


def sweep_line(points: np.ndarray, normals: np.ndarray, T_poses: np.ndarray, model: SensorModel) -> Sweep:
    """The sweep test of points (n, 3) with unit normals (n, 3) against one scan line: its poses
    T_poses (P, 4, 4) (one orientation, moving along the scanner's Y), part frame, mm.

    The pose whose laser plane passes nearest each point is found by a sorted search along Y.
    """
    T = np.asarray(T_poses, dtype=float)
    Y = T[0, :3, 1]
    keys = T[:, :3, 3] @ Y
    order = np.argsort(keys, kind="stable")
    keys_sorted = keys[order]
    cy = points @ Y
    j = np.clip(np.searchsorted(keys_sorted, cy), 1, max(len(keys_sorted) - 1, 1))
    j_lo = np.clip(j - 1, 0, len(keys_sorted) - 1)
    j_hi = np.clip(j, 0, len(keys_sorted) - 1)
    pick = np.where(np.abs(cy - keys_sorted[j_lo]) <= np.abs(cy - keys_sorted[j_hi]), j_lo, j_hi)
    pose = order[pick]
    Tp = T[pose]
    rel = points - Tp[:, :3, 3]
    cs = np.einsum("nji,nj->ni", Tp[:, :3, :3], rel)  # R^T (c - o)
    tol_y = model.step_mm / 2.0 + 1e-6
    swept = (np.abs(cs[:, 1]) <= tol_y) & (cs[:, 2] > 0) & (np.abs(cs[:, 0]) <= cs[:, 2] * model.tan_half_fan + 1e-9)
    lo, hi = model.window_mm
    depth_ok = (cs[:, 2] >= lo) & (cs[:, 2] <= hi)
    if model.angle_reference == "axis":
        cosang = -np.einsum("ij,ij->i", normals, Tp[:, :3, 2])
    else:
        ray = rel / np.maximum(np.linalg.norm(rel, axis=1), 1e-12)[:, None]
        cosang = -np.einsum("ij,ij->i", normals, ray)
    angle_ok = cosang >= model.cos_limit - 1e-12
    return Sweep(pose=pose, along_mm=np.abs(cs[:, 1]), swept=swept, depth_ok=depth_ok, angle_ok=angle_ok)


def tilted_axes(axis: np.ndarray, limit_deg: float, tilts=(0.5, 0.85), azimuths: int = 8) -> np.ndarray:
    """Candidate view axes about ``axis`` (K, 3): itself first, then tilted by ``tilts`` x the angle
    limit towards ``azimuths`` directions (unit rows)."""
    from workbench.plan.rectangles import plane_basis

    axis = np.asarray(axis, dtype=float)
    u, v = plane_basis(axis)
    # (the angles' cosines and sines one by one, as scalars: then the products are the same bits)
    t = [np.radians(f * limit_deg) for f in tilts]
    phi = [2.0 * np.pi * k / azimuths for k in range(azimuths)]
    ring = np.array([np.cos(p) for p in phi])[:, None] * u + np.array([np.sin(p) for p in phi])[:, None] * v
    cos_t, sin_t = np.array([np.cos(x) for x in t])[:, None, None], np.array([np.sin(x) for x in t])[:, None, None]
    tilted = cos_t * axis + sin_t * ring  # (tilts, azimuths, 3)
    out = np.concatenate([axis[None], tilted.reshape(-1, 3)])
    return out / np.linalg.norm(out, axis=1, keepdims=True)
