"""A simulated 2-D laser line scanner: the fan of every scan pose cast against the part with embree.

The model (scanner frame, mm; frames.py):

- The laser source is the scanner origin. The fan lies in the scanner's X-Z plane: ray k leaves at
  angle ``a_k`` from +Z, direction ``(sin a_k, 0, cos a_k)``, with ``points`` rays (640) spread
  evenly over the fan angle ``2 atan(w / 2H)`` (unless ``fan_deg`` is given), so the line is exactly
  w wide at z = H.
- Only the first hit of a ray counts (a surface behind another is occluded). A hit is a measured
  point when its depth ``z_s`` lies in the depth of field ``[H - h/2, H + h/2]`` and its direction
  angle is within ``max_angle_deg``.
- Direction angle (decision): as the article defines it, the angle between the scanner axis (-Sz,
  the laser's mean direction) and the outward normal of the facet hit, by default limited by the
  plan's theta_T. That is what the planner guarantees for every facet of a region, so a fully
  exported program measures its own regions; the facets of one region seen from another region's
  lines are rejected beyond theta_T. ``angle_reference="ray"`` measures the angle between the
  individual ray and the normal instead (the physical incidence angle: up to half the fan angle,
  11.8 deg at w = 100, H = 240, more than the axis angle at the fan's edges).
- Back faces (the underside of an open surface) are never measured (their angle exceeds 90 deg).
- Camera-side occlusion of triangulation (optional, off by default): with ``camera_mm`` set to the
  camera's position in the scanner frame (e.g. ``(0, 80, 0)``: beside the laser, across the line),
  a lit point is measured only if the segment from it to the camera is free of the part and the
  facet faces the camera. Without it, the sensor is an ideal coaxial one.
- Noise (optional, off by default): Gaussian noise on ``z_s`` with ``noise_z_um`` standard deviation
  (the article's scanner resolves 12 um); x_s stays exact.

Each profile is reported as the sensor gives it: 640 (x_s, z_s) values in the scanner frame, NaN
where the ray gives no point, with a status code per ray saying why.

Ray casting: embree (embreex) picks the triangle each ray hits first, in float32; the hit point
itself is the exact ray-plane intersection with that triangle in float64, so a noise-free point
lies on the CAD surface to round-off (1e-9 mm), not to float32's 1e-5. All rays of many profiles
go to embree in one call (batches of about a million rays). Without embreex the slow pure-numpy
intersector of trimesh is used (same results, far slower).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from workbench.errors import ParameterError
from workbench.plan.visibility import RayCaster, has_embree  # noqa: F401  (sim's API)
from workbench.progress import Progress, no_progress

#: Status of a ray: a measured point, or why not.
MEASURED, MISS, DEPTH, ANGLE, CAMERA = 0, 1, 2, 3, 4
STATUS_NAMES = ("measured", "miss", "depth", "angle", "camera")

#: Rays per embree call: small enough for the numpy work around it to stay in cache.
BATCH_RAYS = 1 << 18


@dataclass(frozen=True)
class LineScanner:
    """The simulated sensor. Lengths mm, angles deg.

    width_mm (w), standoff_mm (H), depth_of_field_mm (h): as ScanParams; points: rays a profile;
    fan_deg: full fan angle (None: 2 atan(w / 2H)); max_angle_deg: direction-angle limit;
    angle_reference: "axis" (scanner axis vs facet normal, the article's) or "ray";
    noise_z_um: standard deviation of Gaussian noise on z_s (0: none);
    camera_mm: camera position in the scanner frame for triangulation occlusion (None: off).
    """

    width_mm: float = 100.0
    standoff_mm: float = 240.0
    depth_of_field_mm: float = 100.0
    points: int = 640
    fan_deg: float | None = None
    max_angle_deg: float = 30.0
    angle_reference: str = "axis"
    noise_z_um: float = 0.0
    camera_mm: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        checks = [
            (self.width_mm > 0, f"scan width must be > 0 mm, got {self.width_mm:g}"),
            (self.standoff_mm > 0, f"best distance must be > 0 mm, got {self.standoff_mm:g}"),
            (0 < self.depth_of_field_mm < 2 * self.standoff_mm,
             f"depth of field must be in (0, 2H) mm, got {self.depth_of_field_mm:g}"),
            (isinstance(self.points, int | np.integer) and self.points >= 2,
             f"a profile needs at least 2 points, got {self.points!r}"),
            (self.fan_deg is None or 0 < float(self.fan_deg) < 179,
             f"fan angle must be between 0 and 179 degrees, got {self.fan_deg!r}"),
            (0 < self.max_angle_deg <= 90, f"direction-angle limit must be in (0, 90] deg, got {self.max_angle_deg:g}"),
            (self.angle_reference in ("axis", "ray"), f"angle_reference must be 'axis' or 'ray', got {self.angle_reference!r}"),
            (math.isfinite(self.noise_z_um) and self.noise_z_um >= 0, f"noise must be >= 0 um, got {self.noise_z_um:g}"),
        ]  # fmt: skip
        for ok, message in checks:
            if not ok:
                raise ParameterError(message)
        if self.camera_mm is not None:
            cam = tuple(float(c) for c in self.camera_mm)
            if len(cam) != 3 or not all(math.isfinite(c) for c in cam):
                raise ParameterError(f"camera position must be 3 finite numbers (mm), got {self.camera_mm!r}")
            object.__setattr__(self, "camera_mm", cam)

    @classmethod
    def from_params(cls, params, **overrides) -> LineScanner:
        """The scanner of a plan's ScanParams (w, H, h; the direction-angle limit is theta_T)."""
        base = cls(
            width_mm=params.scan_width_mm,
            standoff_mm=params.standoff_mm,
            depth_of_field_mm=params.depth_of_field_mm,
            max_angle_deg=params.theta_t_deg,
        )
        overrides = {k: v for k, v in overrides.items() if v is not None}
        return replace(base, **overrides) if overrides else base

    @property
    def fan_angle_deg(self) -> float:
        """Full fan angle (deg): ``fan_deg``, else 2 atan(w / 2H)."""
        if self.fan_deg is not None:
            return float(self.fan_deg)
        return math.degrees(2.0 * math.atan(self.width_mm / (2.0 * self.standoff_mm)))

    @property
    def window_mm(self) -> tuple[float, float]:
        """Depth of field: the z_s range measured, [H - h/2, H + h/2]."""
        half = self.depth_of_field_mm / 2.0
        return self.standoff_mm - half, self.standoff_mm + half

    @property
    def ray_angles_rad(self) -> np.ndarray:
        """(points,) ray angles (rad) from the scanner axis, evenly across the fan."""
        half = math.radians(self.fan_angle_deg) / 2.0
        return np.linspace(-half, half, int(self.points))

    @property
    def directions(self) -> np.ndarray:
        """(points, 3) unit ray directions in the scanner frame."""
        a = self.ray_angles_rad
        return np.stack([np.sin(a), np.zeros_like(a), np.cos(a)], axis=1)

    def line_width_mm(self, z_mm: float) -> float:
        """Width of the laser line at depth z (mm)."""
        return 2.0 * z_mm * math.tan(math.radians(self.fan_angle_deg) / 2.0)

    def as_dict(self) -> dict:
        """The scanner as a JSON-ready dict (mm, deg)."""
        return {
            "width_mm": self.width_mm,
            "standoff_mm": self.standoff_mm,
            "depth_of_field_mm": self.depth_of_field_mm,
            "window_mm": list(self.window_mm),
            "points_per_profile": int(self.points),
            "fan_deg": round(self.fan_angle_deg, 6),
            "max_angle_deg": self.max_angle_deg,
            "angle_reference": self.angle_reference,
            "noise_z_um": self.noise_z_um,
            "camera_mm": list(self.camera_mm) if self.camera_mm is not None else None,
        }


@dataclass(frozen=True, eq=False)
class ScanResult:
    """Every simulated profile, as the sensor reports it. P profiles of N rays.

    T_part_scanner: (P, 4, 4) the scanner pose of each profile (part frame, mm).
    pose_index: (P,) the program row of each profile (or 0..P-1 for bare poses).
    x_mm, z_mm: (P, N) the point in the scanner frame (y_s = 0), NaN where there is none.
    facet: (P, N) the facet the ray hit first (-1: nothing); status: (P, N) MEASURED, MISS, DEPTH,
    ANGLE or CAMERA. stats: rays, seconds, rays per second of the ray casting.
    """

    scanner: LineScanner
    T_part_scanner: np.ndarray
    pose_index: np.ndarray
    x_mm: np.ndarray
    z_mm: np.ndarray
    facet: np.ndarray
    status: np.ndarray
    stats: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for a in (self.T_part_scanner, self.pose_index, self.x_mm, self.z_mm, self.facet, self.status):
            a.setflags(write=False)

    @property
    def profiles(self) -> int:
        """Number of profiles P."""
        return int(len(self.pose_index))

    @property
    def valid(self) -> np.ndarray:
        """(P, N) bool, the ray measured a point."""
        return self.status == MEASURED

    @property
    def point_count(self) -> int:
        """Number of measured points."""
        return int(np.count_nonzero(self.valid))

    def counts(self) -> dict[str, int]:
        """{status name: number of rays}."""
        c = np.bincount(self.status.ravel(), minlength=len(STATUS_NAMES))
        return {name: int(c[k]) for k, name in enumerate(STATUS_NAMES)}

    def points_per_profile(self) -> np.ndarray:
        """(P,) measured points of each profile."""
        return np.count_nonzero(self.valid, axis=1)

    def points_scanner(self) -> tuple[np.ndarray, np.ndarray]:
        """Measured points (M, 3) in their scanner frame (x_s, 0, z_s) and their profile (M,)."""
        prof, ray = np.nonzero(self.valid)
        pts = np.zeros((len(prof), 3))
        pts[:, 0] = self.x_mm[prof, ray]
        pts[:, 2] = self.z_mm[prof, ray]
        return pts, prof

    def points_through(self, T_frame_scanner: np.ndarray) -> np.ndarray:
        """Measured points (M, 3) mapped by one pose per profile (P, 4, 4) (``points_scanner`` order).

        Works in the (P, N) layout: p = o + x_s X + z_s Z per profile, with no per-point matrix.
        """
        T = np.asarray(T_frame_scanner, dtype=float).reshape(self.profiles, 4, 4)
        ok = self.valid
        out = np.empty((int(ok.sum()), 3))
        x, z = self.x_mm, self.z_mm
        for k in range(3):
            full = T[:, k, 3][:, None] + T[:, k, 0][:, None] * x + T[:, k, 2][:, None] * z
            out[:, k] = full[ok]
        return out

    def points_part(self) -> np.ndarray:
        """Measured points (M, 3) in the part frame through the planned scanner poses."""
        return self.points_through(self.T_part_scanner)

    def measured_facets(self) -> np.ndarray:
        """(M,) the facet of each measured point (order of ``points_scanner``)."""
        return self.facet[self.valid]


def simulate_scans(
    mesh,
    T_part_scanner: np.ndarray,
    scanner: LineScanner | None = None,
    pose_index: np.ndarray | None = None,
    seed: int | None = 0,
    batch_rays: int = BATCH_RAYS,
    progress: Progress = no_progress,
) -> ScanResult:
    """Cast the fan of every scan pose ``T_part_scanner`` (P, 4, 4) against ``mesh`` (part frame).

    ``mesh``: a RayCaster, or anything :meth:`RayCaster.of` takes. ``seed`` drives the noise;
    ``progress(fraction, label)`` hears how many poses are done (:mod:`workbench.progress`).
    """
    scanner = scanner or LineScanner()
    caster = RayCaster.of(mesh)
    T = np.asarray(T_part_scanner, dtype=np.float64).reshape(-1, 4, 4)
    P, N = len(T), int(scanner.points)
    pose_index = np.arange(P) if pose_index is None else np.asarray(pose_index, dtype=np.int64)
    if len(pose_index) != P:
        raise ParameterError(f"pose_index has {len(pose_index)} entries for {P} poses")
    dirs_s = scanner.directions
    a = scanner.ray_angles_rad
    sin_a, cos_a = np.sin(a), np.cos(a)
    lo, hi = scanner.window_mm
    cos_limit = math.cos(math.radians(scanner.max_angle_deg))
    x = np.full((P, N), np.nan)
    z = np.full((P, N), np.nan)
    facet = np.full((P, N), -1, dtype=np.int32)
    status = np.full((P, N), MISS, dtype=np.int8)
    cam = None if scanner.camera_mm is None else np.asarray(scanner.camera_mm)
    t_start = time.perf_counter()
    cast0, rays0 = caster.cast_s, caster.rays_cast
    per = max(1, int(batch_rays) // N)
    d32 = dirs_s.astype(np.float32)
    centre = caster.centre
    for s in range(0, P, per):
        progress(s / max(P, 1), f"simulating {P:,} profiles")
        sl = slice(s, min(P, s + per))
        Tc = T[sl]
        R, o = Tc[:, :3, :3], Tc[:, :3, 3]
        p = len(Tc)
        # embree: float32 rays relative to the mesh centre, only to pick the triangle.
        d = np.matmul(d32[None], R.astype(np.float32).transpose(0, 2, 1))  # (p, N, 3): R d_s (matmul: fast)
        origins = np.repeat((o - centre).astype(np.float32), N, axis=0)
        tri = caster.ids32(origins, d.reshape(-1, 3)).reshape(p, N)
        hit = tri >= 0
        f = np.where(hit, tri, 0)
        n = caster.normals[f]  # (p, N, 3) float64
        # Exact float64 ray-plane intersection, in the scanner frame's terms: with the normal's
        # scanner-frame components (ns_x, ns_z), n . d = ns_x sin a + ns_z cos a (d_s has no y).
        proj = np.matmul(n, np.stack([R[:, :, 0], R[:, :, 2], o], axis=2))  # (p, N, 3): n.X_s, n.Z_s, n.o
        ns_x, ns_z, n_o = proj[..., 0], proj[..., 1], proj[..., 2]
        denom = ns_x * sin_a + ns_z * cos_a
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (caster.plane_d[f] - n_o) / denom
        hit &= np.isfinite(t) & (t > 0) & (np.abs(denom) > 1e-12)
        st = np.where(hit, MEASURED, MISS).astype(np.int8)
        xs = t * sin_a
        zs = t * cos_a
        cosang = -ns_z if scanner.angle_reference == "axis" else -denom
        bad_angle = hit & (cosang < cos_limit - 1e-12)
        bad_depth = hit & ~bad_angle & ((zs < lo) | (zs > hi))
        st[bad_angle] = ANGLE
        st[bad_depth] = DEPTH
        if cam is not None:
            ok = st == MEASURED
            if ok.any():
                pi, ri = np.nonzero(ok)
                ray = R[pi] @ dirs_s[ri][:, :, None]
                p_hit = o[pi] + t[pi, ri, None] * ray[:, :, 0]
                c = o[pi] + np.einsum("nij,j->ni", R[pi], cam)
                faces_cam = np.einsum("ij,ij->i", n[pi, ri], c - p_hit) > 0
                blocked = caster.blocked(p_hit, c, own_facet=tri[pi, ri])
                occl = ~faces_cam | blocked
                st[pi[occl], ri[occl]] = CAMERA
        m = st == MEASURED
        x[sl] = np.where(m, xs, np.nan)
        z[sl] = np.where(m, zs, np.nan)
        facet[sl] = np.where(hit, tri, -1)
        status[sl] = st
    if scanner.noise_z_um > 0:
        rng = np.random.default_rng(seed)
        m = status == MEASURED
        z[m] += rng.normal(0.0, scanner.noise_z_um * 1e-3, int(m.sum()))
    total_s = time.perf_counter() - t_start
    cast_s = caster.cast_s - cast0
    rays = caster.rays_cast - rays0
    stats = {
        "rays": int(rays),
        "backend": caster.backend,
        "cast_s": cast_s,
        "total_s": total_s,
        "rays_per_s": rays / cast_s if cast_s > 0 else float("inf"),
        "rays_per_s_end_to_end": rays / total_s if total_s > 0 else float("inf"),
    }
    return ScanResult(
        scanner=scanner,
        T_part_scanner=T.copy(),
        pose_index=pose_index.copy(),
        x_mm=x,
        z_mm=z,
        facet=facet,
        status=status,
        stats=stats,
    )


def scan_rows(program) -> np.ndarray:
    """Program rows where the scanner takes a profile: exported scan poses with the trigger on."""
    return np.flatnonzero(np.asarray(program.exported, bool) & (np.asarray(program.trigger) == 1))


def simulate_program(
    program,
    mesh,
    scanner: LineScanner | None = None,
    params=None,
    seed: int | None = 0,
    rows: np.ndarray | None = None,
    progress: Progress = no_progress,
) -> ScanResult:
    """Simulate a RobotProgram: a profile at every exported scan pose, at the planned pose
    (``program.T_part_scanner``; the robot's joints come in at the assembly, eq. 25).

    ``mesh`` is the surface scanned (the plan's refined mesh, or a changed part to test the
    deviation); ``scanner`` defaults to :meth:`LineScanner.from_params` of ``params``.
    """
    if scanner is None:
        scanner = LineScanner.from_params(params) if params is not None else LineScanner()
    rows = scan_rows(program) if rows is None else np.asarray(rows, dtype=np.int64)
    return simulate_scans(mesh, program.T_part_scanner[rows], scanner, pose_index=rows, seed=seed, progress=progress)
