"""Deviation from CAD: align a cloud to the part by ICP and report signed deviations.

- Closest points: the part is covered with area-uniform samples (at least 4 a facet, every ~1 mm;
  a scipy cKDTree over them); for each cloud point the facets of its ``k`` nearest samples are the
  candidates, and the exact closest point on each candidate triangle (Ericson's region test,
  vectorised) decides. The signed deviation is the distance to that closest point, positive on
  the side the facet's outward normal points to (material missing below the CAD is negative).
- ICP (point-to-plane, written here with numpy): start from ``T_base_part`` (the cloud is in the
  robot base frame), then iterate on a fixed random subsample of the cloud: closest points and
  their facet normals, a damped Gauss-Newton step on the 6 rigid parameters (rotation about the
  subsample's centroid), until the step is below 1e-9 rad and 1e-7 mm. The damping keeps
  directions the surface cannot fix (sliding along a plane) where T_base_part put them.
  ``robust=True`` (default) uses Tukey weights with the cut at max(4.685 x 1.4826 x median |d|,
  0.5 mm), so a region that really is off (a dent, a wrong region) does not pull the fit; with
  ``robust=False`` it is a plain least-squares best fit (like an inspection package's best fit).
- Statistics of the signed deviation d over the cloud (all points up to ``max_points``, a seeded
  random subset beyond): mean, std, mean |d|, RMS, min, max, max |d|, 95th percentile of |d|; per
  facet the mean signed deviation of the points whose closest point lies on it, and colours for a
  map (blue -limit .. green 0 .. red +limit; grey: no point). ``Deviation.write_map`` writes the
  colour map as a PLY of the points coloured by their deviation (``workbench compare --map``,
  ``deviation.ply`` of ``workbench simulate``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from workbench.errors import WorkbenchError
from workbench.frames import invert_pose, make_pose, rotation_angle_deg, transform_points


class DeviationError(WorkbenchError):
    """The cloud cannot be compared with the part (no points near it, bad input)."""


def closest_point_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Closest points (n, 3) on triangles (a, b, c) to points p, all (n, 3) (Ericson 5.1.5)."""
    ab, ac, ap = b - a, c - a, p - a
    d1 = np.einsum("ij,ij->i", ab, ap)
    d2 = np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3 = np.einsum("ij,ij->i", ab, bp)
    d4 = np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5 = np.einsum("ij,ij->i", ab, cp)
    d6 = np.einsum("ij,ij->i", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v = np.where(denom != 0, vb / denom, 0.0)
        w = np.where(denom != 0, vc / denom, 0.0)
        out = a + ab * v[:, None] + ac * w[:, None]
        done = np.zeros(len(p), dtype=bool)

        def put(mask: np.ndarray, value: np.ndarray) -> None:
            nonlocal done
            m = mask & ~done
            out[m] = value[m]
            done |= m

        put((d1 <= 0) & (d2 <= 0), a)
        put((d3 >= 0) & (d4 <= d3), b)
        t_ab = np.where(d1 - d3 != 0, d1 / (d1 - d3), 0.0)
        put((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + ab * t_ab[:, None])
        put((d6 >= 0) & (d5 <= d6), c)
        t_ac = np.where(d2 - d6 != 0, d2 / (d2 - d6), 0.0)
        put((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + ac * t_ac[:, None])
        e43, e56 = d4 - d3, d5 - d6
        t_bc = np.where(e43 + e56 != 0, e43 / (e43 + e56), 0.0)
        put((va <= 0) & (e43 >= 0) & (e56 >= 0), b + (c - b) * t_bc[:, None])
    return out


class SurfaceIndex:
    """Closest points and signed distances to a triangle mesh (mm), for many query points."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, spacing_mm: float = 1.0, seed: int = 0) -> None:
        from scipy.spatial import cKDTree

        from workbench.part import facet_normals
        from workbench.sim.coverage import sample_surface

        self.vertices = np.asarray(vertices, dtype=float)
        self.faces = np.asarray(faces, dtype=np.int64)
        self.triangles = self.vertices[self.faces]
        self.normals = facet_normals(self.triangles)
        s = sample_surface(self.vertices, self.faces, spacing_mm=spacing_mm, seed=seed, min_per_facet=4,
                           max_samples=2_000_000)  # fmt: skip
        centroids = self.triangles.mean(axis=1)
        self.sample_points = np.vstack([centroids, s.points])
        self.sample_facet = np.concatenate([np.arange(len(self.faces)), s.facet])
        self.tree = cKDTree(self.sample_points, balanced_tree=False, compact_nodes=False)
        self.neighbours = _edge_neighbours(self.faces)
        self.vertex_faces = _vertex_faces(self.faces, len(self.vertices))

    def closest(self, points: np.ndarray, k: int = 3, chunk: int = 100_000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(closest points (n, 3), facet (n,), signed distance (n,)) of query points (n, 3).

        Candidates: the facets of the ``k`` nearest samples and the edge neighbours of the nearest
        one. A point whose best closest point lies on an edge or a vertex of its facet (the sign
        that the true facet may lie beyond it) is tried again against every facet around the
        facet's three vertices, twice: a descent over the mesh that ends on the facet holding the
        closest point.
        """
        points = np.asarray(points, dtype=float)
        n = len(points)
        q_all = np.empty((n, 3))
        f_all = np.empty(n, dtype=np.int64)
        d_all = np.empty(n)
        k = min(k, len(self.sample_points))
        for s in range(0, n, chunk):
            p = points[s : s + chunk]
            _, idx = self.tree.query(p, k=k)
            near = self.sample_facet[idx.reshape(len(p), -1)]  # (c, k)
            cand = np.concatenate([near, self.neighbours[near[:, 0]]], axis=1)
            best_d2 = np.full(len(p), np.inf)
            best_q = np.zeros((len(p), 3))
            best_f = np.zeros(len(p), dtype=np.int64)
            rows = np.arange(len(p))
            self._improve(p, rows, cand, best_d2, best_q, best_f)
            for _ in range(2):
                rows = np.flatnonzero(self._on_boundary(best_q, best_f))
                if not len(rows):
                    break
                ring = self.vertex_faces[self.faces[best_f[rows]]].reshape(len(rows), -1)
                self._improve(p, rows, ring, best_d2, best_q, best_f)
            side = np.einsum("ij,ij->i", p - best_q, self.normals[best_f])
            q_all[s : s + chunk] = best_q
            f_all[s : s + chunk] = best_f
            d_all[s : s + chunk] = np.where(side < 0, -1.0, 1.0) * np.sqrt(best_d2)
        return q_all, f_all, d_all

    def _improve(self, p, rows, cand, best_d2, best_q, best_f) -> None:
        """Try candidate facets cand (len(rows), c) (-1: none) for points p[rows]; keep the nearest."""
        # Distinct candidates only: sort each row and drop repeats.
        cand = np.sort(cand, axis=1)
        dup = np.zeros(cand.shape, dtype=bool)
        dup[:, 1:] = cand[:, 1:] == cand[:, :-1]
        cand = np.where(dup, -1, cand)
        rr, cc = np.nonzero(cand >= 0)
        if not len(rr):
            return
        f = cand[rr, cc]
        pts = p[rows[rr]]
        t = self.triangles[f]
        q = closest_point_on_triangles(pts, t[:, 0], t[:, 1], t[:, 2])
        d2 = np.einsum("ij,ij->i", pts - q, pts - q)
        # Per row, the candidate with the least d2: sort by (row, d2) and take each row's first.
        order = np.lexsort((d2, rr))
        first = np.ones(len(order), dtype=bool)
        first[1:] = rr[order][1:] != rr[order][:-1]
        win = order[first]
        target = rows[rr[win]]
        better = d2[win] < best_d2[target]
        target, win = target[better], win[better]
        best_d2[target], best_q[target], best_f[target] = d2[win], q[win], f[win]

    def _on_boundary(self, q: np.ndarray, f: np.ndarray) -> np.ndarray:
        """(n,) the point q lies on an edge or a vertex of facet f (a barycentric coordinate ~0)."""
        t = self.triangles[f]
        e1, e2, r = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0], q - t[:, 0]
        a11 = np.einsum("ij,ij->i", e1, e1)
        a12 = np.einsum("ij,ij->i", e1, e2)
        a22 = np.einsum("ij,ij->i", e2, e2)
        b1 = np.einsum("ij,ij->i", e1, r)
        b2 = np.einsum("ij,ij->i", e2, r)
        det = a11 * a22 - a12 * a12
        with np.errstate(divide="ignore", invalid="ignore"):
            v = (a22 * b1 - a12 * b2) / det
            w = (a11 * b2 - a12 * b1) / det
        u = 1.0 - v - w
        return np.minimum(np.minimum(u, v), w) < 1e-9


def _edge_neighbours(faces: np.ndarray) -> np.ndarray:
    """(m, 3) facets sharing an edge with each facet (-1 padded; the first 3 on non-manifold edges)."""
    from workbench.part import face_adjacency

    adj = face_adjacency(faces).tocsr()
    m = len(faces)
    out = np.full((m, 3), -1, dtype=np.int64)
    counts = np.diff(adj.indptr)
    pos = np.arange(len(adj.indices)) - np.repeat(adj.indptr[:-1], counts)
    keep = pos < 3
    out[np.repeat(np.arange(m), counts)[keep], pos[keep]] = adj.indices[keep]
    return out


def _vertex_faces(faces: np.ndarray, n_vertices: int, cap: int = 24) -> np.ndarray:
    """(n_vertices, cap) facets around each vertex (-1 padded; at most ``cap`` kept)."""
    vid = faces.ravel()
    fid = np.repeat(np.arange(len(faces)), 3)
    order = np.argsort(vid, kind="stable")
    vid, fid = vid[order], fid[order]
    start = np.searchsorted(vid, np.arange(n_vertices))
    pos = np.arange(len(vid)) - start[vid]
    keep = pos < cap
    out = np.full((n_vertices, cap), -1, dtype=np.int64)
    out[vid[keep], pos[keep]] = fid[keep]
    return out


def _rotvec_matrix(w: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(w).as_matrix()


def icp(
    points: np.ndarray, index: SurfaceIndex, T_init: np.ndarray | None = None, max_iter: int = 60,
    sample: int = 20_000, robust: bool = True, min_cut_mm: float = 0.5, seed: int = 0,
) -> tuple[np.ndarray, dict]:  # fmt: skip
    """Point-to-plane ICP of ``points`` (cloud frame) onto ``index`` (part frame).

    Returns T_part_cloud (4, 4) (the fitted pose of the cloud frame in the part frame, starting from
    ``T_init``) and a dict of iterations, RMS before / after (on the subsample) and convergence.
    """
    points = np.asarray(points, dtype=float)
    T = np.eye(4) if T_init is None else np.asarray(T_init, dtype=float).copy()
    rng = np.random.default_rng(seed)
    sub = points if len(points) <= sample else points[rng.choice(len(points), sample, replace=False)]
    info = {"iterations": 0, "converged": False, "subsample": int(len(sub))}
    rms0 = None
    for it in range(max_iter):
        p = transform_points(T, sub)
        q, f, d = index.closest(p)
        n = index.normals[f]
        r = np.einsum("ij,ij->i", p - q, n)
        if rms0 is None:
            rms0 = float(np.sqrt(np.mean(d**2)))
            size = float(np.linalg.norm(np.ptp(index.vertices, axis=0)))
            if float(np.median(np.abs(d))) > 0.25 * size:
                raise DeviationError(
                    f"the cloud does not lie near the part (its points are {np.median(np.abs(d)):.0f} mm from the "
                    f"surface, the part is {size:.0f} mm across): check the placement T_base_part (--placement) "
                    "and the units of the part and the cloud"
                )
        if robust:
            cut = max(4.685 * 1.4826 * float(np.median(np.abs(d))), min_cut_mm)
            u = np.abs(d) / cut
            w = np.where(u < 1.0, (1.0 - u**2) ** 2, 0.0)
        else:
            w = np.ones(len(d))
        if w.sum() < 6:
            raise DeviationError(
                "the cloud does not lie near the part (fewer than 6 points within reach of the fit): check the "
                "placement T_base_part (--placement) and the units"
            )
        mu = np.average(p, axis=0, weights=w)
        pc = p - mu
        J = np.hstack([np.cross(pc, n), n])
        A = (J * w[:, None]).T @ J
        g = (J * w[:, None]).T @ r
        lam = 1e-9 * max(float(np.trace(A)), 1e-12)
        x = -np.linalg.solve(A + lam * np.eye(6), g)
        Rs = _rotvec_matrix(x[:3])
        step = make_pose(Rs, mu + x[3:] - Rs @ mu)
        T = step @ T
        info["iterations"] = it + 1
        if np.linalg.norm(x[:3]) < 1e-9 and np.linalg.norm(x[3:]) < 1e-7:
            info["converged"] = True
            break
    p = transform_points(T, sub)
    _, _, d = index.closest(p, k=4)
    info["rms_before_mm"] = rms0
    info["rms_after_mm"] = float(np.sqrt(np.mean(d**2)))
    return T, info


def deviation_colours(values: np.ndarray, limit_mm: float) -> np.ndarray:
    """(n, 3) uint8 colours: blue (-limit) - cyan - green (0) - yellow - red (+limit); NaN grey."""
    v = np.asarray(values, dtype=float)
    stops = np.array([[0, 0, 255], [0, 200, 255], [0, 200, 0], [255, 220, 0], [255, 0, 0]], dtype=float)
    t = np.clip((np.nan_to_num(v) / max(limit_mm, 1e-12) + 1.0) / 2.0, 0.0, 1.0) * (len(stops) - 1)
    i = np.minimum(np.floor(t).astype(int), len(stops) - 2)
    frac = (t - i)[:, None]
    rgb = stops[i] * (1 - frac) + stops[i + 1] * frac
    rgb[~np.isfinite(v)] = (160, 160, 160)
    return np.round(rgb).astype(np.uint8)


@dataclass(frozen=True, eq=False)
class Deviation:
    """The cloud aligned to the part and its signed deviation (mm).

    T_base_part_initial / T_base_part_fit: the placement before and after ICP (4x4 mm);
    correction_mm / correction_deg: how far ICP moved it; stats: the statistics; distances (n,) and
    point_facet (n,) of the points used; facet_mean_mm (m,) NaN where no point; facet_count (m,).
    """

    T_base_part_initial: np.ndarray
    T_base_part_fit: np.ndarray
    correction_mm: float
    correction_deg: float
    stats: dict
    distances: np.ndarray
    point_facet: np.ndarray
    facet_mean_mm: np.ndarray
    facet_count: np.ndarray
    icp: dict = field(default_factory=dict)
    used: np.ndarray | None = None  # (n,) index into the compared cloud of each point of ``distances``

    def point_colours(self, limit_mm: float | None = None) -> np.ndarray:
        """(n, 3) uint8 colours of the points used (order of ``distances``)."""
        return deviation_colours(self.distances, self.colour_limit_mm if limit_mm is None else limit_mm)

    def write_map(self, path, points_base: np.ndarray, limit_mm: float | None = None):
        """The colour map as a PLY: the cloud's points used (base frame, mm) coloured by their signed
        deviation (blue -limit, green 0, red +limit; default limit the 95th percentile of |d|)."""
        from workbench.sim.assemble import write_ply

        pts = np.asarray(points_base, dtype=float).reshape(-1, 3)
        if self.used is not None:
            pts = pts[self.used]
        return write_ply(path, pts, self.point_colours(limit_mm))

    def facet_colours(self, limit_mm: float | None = None) -> np.ndarray:
        """(m, 3) uint8 colours of the facets' mean deviation (grey: no point)."""
        limit = self.colour_limit_mm if limit_mm is None else limit_mm
        return deviation_colours(self.facet_mean_mm, limit)

    @property
    def colour_limit_mm(self) -> float:
        """The default colour range: the 95th percentile of |d|, at least 0.05 mm."""
        return max(float(self.stats.get("p95_abs_mm", 0.0)), 0.05)

    def as_dict(self, per_facet: bool = True) -> dict:
        """The deviation as a JSON-ready dict (per-facet means when ``per_facet``)."""
        out = {
            "stats": {k: (round(v, 6) if isinstance(v, float) else v) for k, v in self.stats.items()},
            "T_base_part_initial": np.round(self.T_base_part_initial, 6).tolist(),
            "T_base_part_fit": np.round(self.T_base_part_fit, 6).tolist(),
            "icp_correction_mm": round(self.correction_mm, 6),
            "icp_correction_deg": round(self.correction_deg, 6),
            "icp": {k: (round(v, 6) if isinstance(v, float) else v) for k, v in self.icp.items()},
            "colour_limit_mm": round(self.colour_limit_mm, 4),
            "colour_scale": "blue -limit, cyan, green 0, yellow, red +limit; grey no point",
        }
        if per_facet:
            out["facet_mean_mm"] = [None if not np.isfinite(v) else round(float(v), 4) for v in self.facet_mean_mm]
        return out


def deviation_stats(d: np.ndarray) -> dict:
    """Statistics (mm) of signed deviations d (n,): mean, std, rms, min, max, |d| mean, max, p95."""
    d = np.asarray(d, dtype=float)
    if not len(d):
        return {"count": 0}
    a = np.abs(d)
    return {
        "count": int(len(d)),
        "mean_mm": float(d.mean()),
        "std_mm": float(d.std()),
        "mean_abs_mm": float(a.mean()),
        "rms_mm": float(np.sqrt(np.mean(d**2))),
        "min_mm": float(d.min()),
        "max_mm": float(d.max()),
        "max_abs_mm": float(a.max()),
        "p95_abs_mm": float(np.percentile(a, 95)),
    }


def compare_cloud(
    points_base: np.ndarray, vertices: np.ndarray, faces: np.ndarray, T_base_part: np.ndarray | None = None,
    refine: bool = True, robust: bool = True, max_points: int = 250_000, seed: int = 0,
    index: SurfaceIndex | None = None,
) -> Deviation:  # fmt: skip
    """Align a cloud in the base frame to the part (vertices, faces in the part frame) and measure it.

    ``T_base_part`` is the starting placement (identity: the cloud is in the part frame);
    ``refine=False`` skips ICP (the deviation at the placement as given).
    """
    points_base = np.asarray(points_base, dtype=float).reshape(-1, 3)
    if len(points_base) == 0:
        raise DeviationError("the cloud holds no points: nothing to compare")
    T0 = np.eye(4) if T_base_part is None else np.asarray(T_base_part, dtype=float)
    index = index if index is not None else SurfaceIndex(vertices, faces)
    T_part_base = invert_pose(T0)
    info: dict = {}
    if refine:
        T_part_base, info = icp(points_base, index, T_part_base, robust=robust, seed=seed)
    T_fit = invert_pose(T_part_base)
    rng = np.random.default_rng(seed)
    used = np.arange(len(points_base)) if len(points_base) <= max_points else np.sort(
        rng.choice(len(points_base), max_points, replace=False))  # fmt: skip
    _, f, d = index.closest(transform_points(T_part_base, points_base[used]))
    m = len(index.faces)
    count = np.bincount(f, minlength=m)
    total = np.bincount(f, weights=d, minlength=m)
    with np.errstate(invalid="ignore", divide="ignore"):
        facet_mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
    stats = deviation_stats(d)
    stats["points_in_cloud"] = int(len(points_base))
    centre = index.vertices.mean(axis=0, keepdims=True)  # the part's centre moved by the fit
    moved = transform_points(T_fit, centre) - transform_points(T0, centre)
    return Deviation(
        T_base_part_initial=T0.copy(),
        T_base_part_fit=T_fit,
        correction_mm=float(np.linalg.norm(moved)),
        correction_deg=float(rotation_angle_deg(T_fit[:3, :3], T0[:3, :3])),
        stats=stats,
        distances=d,
        point_facet=f,
        facet_mean_mm=facet_mean,
        facet_count=count,
        icp=info,
        used=used,
    )
