"""Coverage: the area fraction of the scannable surface that at least one simulated profile measured.

How it is measured
- The scannable surface is every refined facet of the plan that is not fixture-facing (the facets
  with a region label). It is sampled area-uniformly: each facet gets ``max(1, round(area /
  spacing^2))`` points at uniformly random barycentric positions (seeded, so reproducible), each
  standing for ``area / count`` mm^2. The spacing defaults to 2 mm (coarser when the part would
  need more than ``MAX_SAMPLES``).
- A sample is measured when a measured point (in the part frame, through the planned poses) lies
  within the footprint radius r of it. r = 0.75 x the larger of the scan step and the spacing of
  the rays at the far end of the depth window, divided by cos(direction-angle limit): the spacing
  of the profiles on a surface tilted by up to that angle. Inside a swept strip every sample then
  has a point within r; at the strip's edges coverage reaches r beyond the last point (< 1 mm).
- Coverage is the measured samples' area over the scannable area, overall and per region;
  per facet, the measured fraction of its samples.

Why an area is unmeasured (per unmeasured sample, then the facet takes its samples' majority):
each scan line of the program (exported or not) is a run of poses with one orientation moving
along its Y; the pose whose laser plane passes nearest the sample is found by a sorted search per
line. The sample is *swept* by a line when that plane passes within half a step of it (it lies
between two of the line's profiles, not beyond its ends) and inside the fan. Then, in this order:

- ``occluded``: an exported line sweeps it inside the depth window and within the angle limit, but
  the ray from the laser to it is blocked by the part (or, with the camera modelled, the camera's
  view is);
- ``sampling``: as above and the ray is free: it fell between the rays (rare; thin slivers);
- ``unreachable``: only a line that was not exported (the robot could not run it) would measure it;
- ``depth``: swept, within the angle limit, but outside the depth window [H - h/2, H + h/2];
- ``angle``: swept, but beyond the direction-angle limit;
- ``not_swept``: no line's laser passes over it (between lines or beyond their ends).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from workbench.plan.visibility import (  # noqa: F401  (sim's API: samples live in the core)
    MAX_SAMPLES,
    SensorModel,
    SurfaceSamples,
    sample_surface,
    sweep_line,
)
from workbench.sim.scanner import LineScanner, RayCaster, ScanResult

REASONS = ("measured", "occluded", "sampling", "unreachable", "depth", "angle", "not_swept")
MEASURED, OCCLUDED, SAMPLING, UNREACHABLE, DEPTH, ANGLE, NOT_SWEPT = range(len(REASONS))
NOT_SCANNABLE = -1


SCAN_KIND = 1  # KINDS.index("scan")


def footprint_radius_mm(scanner: LineScanner, step_mm: float) -> float:
    """The radius within which a measured point counts a sample as measured (see the module)."""
    lo, hi = scanner.window_mm
    ray_spacing = hi * math.radians(scanner.fan_angle_deg) / max(scanner.points - 1, 1)
    return 0.75 * max(step_mm, ray_spacing) / math.cos(math.radians(min(scanner.max_angle_deg, 60.0)))


@dataclass(frozen=True, eq=False)
class Coverage:
    """Measured area of the scannable surface.

    overall: measured fraction of the scannable area; per_region: dicts (region, area_mm2,
    measured_mm2, fraction); facet_fraction: (m,) measured fraction of each facet's samples (NaN:
    not scannable); facet_reason: (m,) index into REASONS of each facet's main reason for its
    unmeasured samples (MEASURED when it has none; -1: not scannable); facet_unmeasured_mm2: (m,);
    by_reason_mm2: unmeasured area per reason.
    """

    overall: float
    scannable_area_mm2: float
    measured_area_mm2: float
    per_region: tuple[dict, ...]
    facet_fraction: np.ndarray
    facet_reason: np.ndarray
    facet_unmeasured_mm2: np.ndarray
    facet_region: np.ndarray
    by_reason_mm2: dict
    samples: int
    spacing_mm: float
    footprint_mm: float
    stats: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for a in (self.facet_fraction, self.facet_reason, self.facet_unmeasured_mm2, self.facet_region):
            a.setflags(write=False)

    def unmeasured_facets(self, min_unmeasured: float = 1e-9) -> np.ndarray:
        """Facets with some unmeasured area (indices, largest unmeasured area first)."""
        f = np.flatnonzero(self.facet_unmeasured_mm2 > min_unmeasured)
        return f[np.argsort(-self.facet_unmeasured_mm2[f], kind="stable")]

    def unmeasured_records(self, limit: int | None = None) -> list[dict]:
        f = self.unmeasured_facets()
        if limit is not None:
            f = f[:limit]
        return [
            {
                "facet": int(i),
                "region": int(self.facet_region[i]),
                "unmeasured_mm2": round(float(self.facet_unmeasured_mm2[i]), 3),
                "measured_fraction": round(float(self.facet_fraction[i]), 4),
                "reason": REASONS[int(self.facet_reason[i])],
            }
            for i in f
        ]

    def as_dict(self, facet_limit: int | None = 2000, per_facet: bool = True) -> dict:
        out = {
            "overall": round(self.overall, 6),
            "scannable_area_mm2": round(self.scannable_area_mm2, 2),
            "measured_area_mm2": round(self.measured_area_mm2, 2),
            "per_region": [dict(r) for r in self.per_region],
            "unmeasured_by_reason_mm2": {k: round(v, 2) for k, v in self.by_reason_mm2.items()},
            "unmeasured_facet_count": int(len(self.unmeasured_facets())),
            "unmeasured_facets": self.unmeasured_records(facet_limit),
            "method": (
                f"area-uniform samples every ~{self.spacing_mm:.3g} mm ({self.samples} samples) on the scannable "
                f"refined facets; a sample is measured if a measured point lies within {self.footprint_mm:.3g} mm"
            ),
            "reasons": list(REASONS),
        }
        if per_facet:
            out["facet_measured_fraction"] = [None if not np.isfinite(v) else round(float(v), 3) for v in self.facet_fraction]
            out["facet_reason"] = [int(v) for v in self.facet_reason]
        return out


def scan_runs(program) -> list[tuple[np.ndarray, bool]]:
    """The program's scan lines as (rows, exported): consecutive scan rows of one layer and line."""
    kind = np.asarray(program.kind)
    rows = np.flatnonzero((kind == SCAN_KIND) & (np.asarray(program.trigger) == 1))
    if not len(rows):
        return []
    key = np.stack([program.layer[rows], program.line[rows]], axis=1)
    cut = np.flatnonzero(np.any(np.diff(key, axis=0) != 0, axis=1) | (np.diff(rows) > 1)) + 1
    runs = []
    for r in np.split(rows, cut):
        exported = np.asarray(program.exported)[r]
        if exported.all() or not exported.any():
            runs.append((r, bool(exported.all())))
        else:  # mixed (never expected: lines are exported whole): split
            for part in np.split(r, np.flatnonzero(np.diff(exported.astype(int)) != 0) + 1):
                runs.append((part, bool(program.exported[part[0]])))
    return runs


def classify_unmeasured(
    points: np.ndarray, normals: np.ndarray, facets: np.ndarray, program, scanner: LineScanner,
    step_mm: float, footprint_mm: float, caster: RayCaster,
) -> np.ndarray:  # fmt: skip
    """The reason (index into REASONS) each unmeasured sample point was not measured."""
    U = len(points)
    if U == 0:
        return np.zeros(0, dtype=np.int8)
    model = SensorModel(
        window_mm=scanner.window_mm,
        tan_half_fan=math.tan(math.radians(scanner.fan_angle_deg) / 2.0),
        cos_limit=math.cos(math.radians(scanner.max_angle_deg)),
        step_mm=step_mm,
        angle_reference=scanner.angle_reference,
    )
    T_all = np.asarray(program.T_part_scanner)
    flags = {k: np.zeros(U, dtype=bool) for k in ("ok", "ok_unexported", "depth", "angle", "depth_u", "angle_u")}
    best_dy = np.full(U, np.inf)
    best_pose = np.full(U, -1, dtype=np.int64)
    for rows, exported in scan_runs(program):
        sw = sweep_line(points, normals, T_all[rows], model)
        pose = rows[sw.pose]
        swept, depth_ok, angle_ok = sw.swept, sw.depth_ok, sw.angle_ok
        ok = sw.ok
        if exported:
            better = ok & (sw.along_mm < best_dy)
            best_dy[better] = sw.along_mm[better]
            best_pose[better] = pose[better]
            flags["ok"] |= ok
            flags["depth"] |= swept & angle_ok & ~depth_ok
            flags["angle"] |= swept & ~angle_ok
        else:
            flags["ok_unexported"] |= ok
            flags["depth_u"] |= swept & angle_ok & ~depth_ok
            flags["angle_u"] |= swept & ~angle_ok
    reason = np.full(U, NOT_SWEPT, dtype=np.int8)
    reason[flags["angle_u"]] = ANGLE
    reason[flags["depth_u"]] = DEPTH
    reason[flags["angle"]] = ANGLE
    reason[flags["depth"]] = DEPTH
    reason[flags["ok_unexported"]] = UNREACHABLE
    cand = np.flatnonzero(flags["ok"])
    if len(cand):
        Tp = T_all[best_pose[cand]]
        c = points[cand]
        blocked = caster.blocked(Tp[:, :3, 3], c, own_facet=facets[cand])
        if scanner.camera_mm is not None:
            cam = Tp[:, :3, 3] + np.einsum("nij,j->ni", Tp[:, :3, :3], np.asarray(scanner.camera_mm))
            faces_cam = np.einsum("ij,ij->i", normals[cand], cam - c) > 0
            blocked |= ~faces_cam | caster.blocked(c, cam, own_facet=facets[cand])
        reason[cand] = np.where(blocked, OCCLUDED, SAMPLING)
    return reason


def measure_coverage(
    plan, scan: ScanResult, program, mesh=None, spacing_mm: float = 2.0, footprint_mm: float | None = None,
    seed: int = 0, caster: RayCaster | None = None,
) -> Coverage:  # fmt: skip
    """Coverage of ``plan``'s scannable facets by the profiles ``scan`` of ``program``.

    ``mesh`` is the surface that was scanned (default the plan's refined mesh; a changed part with
    the same faces keeps the plan's region labels); ``caster`` a RayCaster of it (built if None).
    """
    import time

    from scipy.spatial import cKDTree

    t0 = time.perf_counter()
    mesh = plan.mesh if mesh is None else mesh
    vertices, faces = np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces)
    m = len(faces)
    label = np.asarray(plan.segmentation.label) if len(plan.segmentation.label) == m else np.zeros(m, dtype=np.int64)
    in_scope = label >= 0
    completion = getattr(plan, "completion", None)  # the views planner: facets it reports unscanned count too
    if completion is not None and len(label) == len(plan.mesh.faces):
        for feature in completion.unscanned:
            in_scope[feature.facets] = True
    scannable = np.flatnonzero(in_scope)
    scanner = scan.scanner
    step = float(plan.params.step_mm)
    r = footprint_radius_mm(scanner, step) if footprint_mm is None else float(footprint_mm)
    samples = sample_surface(vertices, faces, scannable, spacing_mm=spacing_mm, seed=seed)
    pts = scan.points_part()
    if len(pts):
        tree = cKDTree(pts, balanced_tree=False, compact_nodes=False)
        dist, _ = tree.query(samples.points, k=1, distance_upper_bound=r)
        measured = np.isfinite(dist)
    else:
        measured = np.zeros(len(samples.points), dtype=bool)
    t1 = time.perf_counter()
    caster = caster if caster is not None else RayCaster(vertices, faces)
    from workbench.part import facet_normals

    normals = facet_normals(vertices[faces])
    un = np.flatnonzero(~measured)
    reason = np.full(len(samples.points), MEASURED, dtype=np.int8)
    reason[un] = classify_unmeasured(
        samples.points[un], normals[samples.facet[un]], samples.facet[un], program, scanner, step, r, caster
    )
    t2 = time.perf_counter()

    w = samples.weight
    f = samples.facet
    area_f = np.bincount(f, weights=w, minlength=m)
    meas_f = np.bincount(f, weights=w * measured, minlength=m)
    fraction = np.full(m, np.nan)
    fraction[scannable] = meas_f[scannable] / np.maximum(area_f[scannable], 1e-300)
    unmeasured_f = area_f - meas_f
    # Main reason per facet: the reason of most of its unmeasured area.
    K = len(REASONS)
    per = np.bincount(f * K + reason, weights=w * (~measured), minlength=m * K).reshape(m, K)
    facet_reason = np.where(unmeasured_f > 0, np.argmax(per, axis=1), MEASURED).astype(np.int8)
    facet_reason[~in_scope] = NOT_SCANNABLE
    by_reason = {REASONS[k]: float(per[:, k].sum()) for k in range(1, K)}
    total = float(w.sum())
    meas = float((w * measured).sum())
    regions = []
    labelled = np.flatnonzero(label >= 0)
    n_regions = int(label.max()) + 1 if len(labelled) else 0
    area_r = np.bincount(label[labelled], weights=area_f[labelled], minlength=n_regions)
    meas_r = np.bincount(label[labelled], weights=meas_f[labelled], minlength=n_regions)
    for k in range(n_regions):
        if area_r[k] <= 0:
            continue
        regions.append({
            "region": k, "area_mm2": round(float(area_r[k]), 2), "measured_mm2": round(float(meas_r[k]), 2),
            "fraction": round(float(meas_r[k] / area_r[k]), 6),
        })  # fmt: skip
    return Coverage(
        overall=meas / total if total > 0 else 0.0,
        scannable_area_mm2=total,
        measured_area_mm2=meas,
        per_region=tuple(regions),
        facet_fraction=fraction,
        facet_reason=facet_reason,
        facet_unmeasured_mm2=np.where(in_scope, unmeasured_f, 0.0),
        facet_region=label.copy(),
        by_reason_mm2=by_reason,
        samples=int(len(samples.points)),
        spacing_mm=samples.spacing_mm,
        footprint_mm=r,
        stats={"measure_s": t1 - t0, "classify_s": t2 - t1},
    )
