"""Part location (the article's eq. 24): T_base_part from measured corners by a rigid fit.

MEASURED.csv holds points in the robot base frame (e.g. the part's corners, scanned and turned
into base coordinates by eq. 24), REFERENCE.csv the same points in the part (CAD) frame; both
with columns ``name,x_mm,y_mm,z_mm``, matched by name. The rigid transform that maps the reference
onto the measured points in the least-squares sense is Kabsch's / Umeyama's without scale (SVD of
the cross-covariance, with the reflection fixed). Fewer than 3 matched points, or points on one
line (the rotation about that line is then free), are refused with a clear message.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from workbench.errors import WorkbenchError
from workbench.frames import make_pose
from workbench.sim.table import read_named_rows


class LocateError(WorkbenchError):
    """The measured and reference points cannot give the part's placement."""


def read_points(path: str | Path) -> dict[str, np.ndarray]:
    """``name,x_mm,y_mm,z_mm`` rows -> {name: (3,) mm}; duplicate or missing names refused."""
    rows = read_named_rows(
        path, ("name", "x_mm", "y_mm", "z_mm"), LocateError, "point file", "the header must be name,x_mm,y_mm,z_mm"
    )
    out: dict[str, np.ndarray] = {}
    for k, name, xyz in rows:
        if name in out:
            raise LocateError(f"{path} line {k}: point {name!r} appears twice; names must be unique")
        out[name] = xyz
    return out


@dataclass(frozen=True, eq=False)
class Location:
    """T_base_part (4x4 mm) with the residual of every matched point (mm)."""

    T_base_part: np.ndarray
    names: tuple[str, ...]
    residuals_mm: np.ndarray
    unmatched: tuple[str, ...]

    @property
    def rms_mm(self) -> float:
        """RMS of the residuals (mm)."""
        return float(np.sqrt(np.mean(self.residuals_mm**2)))

    def placement(self) -> str:
        """The ``--placement x,y,z,rx,ry,rz`` text (mm, fixed-axis x-y-z degrees) of the fit."""
        from scipy.spatial.transform import Rotation

        T = self.T_base_part
        r = Rotation.from_matrix(T[:3, :3]).as_euler("xyz", degrees=True)
        return ",".join(f"{v:.6f}" for v in (*T[:3, 3], *r))

    def as_dict(self) -> dict:
        """The location as a JSON-ready dict (mm)."""
        return {
            "T_base_part": np.round(self.T_base_part, 9).tolist(),
            "units": "mm",
            "placement": self.placement(),
            "residuals_mm": {n: round(float(r), 6) for n, r in zip(self.names, self.residuals_mm, strict=True)},
            "rms_mm": round(self.rms_mm, 6),
            "max_mm": round(float(self.residuals_mm.max()), 6),
            "points": len(self.names),
            "unmatched": list(self.unmatched),
        }


def rigid_fit(reference: np.ndarray, measured: np.ndarray) -> np.ndarray:
    """T (4, 4) minimising sum |T @ reference_i - measured_i|^2 (no scale), reference/measured (n, 3)."""
    ref = np.asarray(reference, dtype=float)
    mea = np.asarray(measured, dtype=float)
    if len(ref) < 3:
        raise LocateError(f"need at least 3 matched points for a rigid fit, got {len(ref)}")
    cr, cm = ref.mean(axis=0), mea.mean(axis=0)
    a, b = ref - cr, mea - cm
    sv = np.linalg.svd(a, compute_uv=False)
    off_line = float(np.sqrt(np.sum(sv[1:] ** 2) / len(ref)))  # RMS distance from the best line
    if off_line <= max(1e-3 * float(np.ptp(ref, axis=0).max()), 1e-9):
        raise LocateError(
            f"the reference points lie on one line (RMS {off_line:.3g} mm off it): the rotation about it is "
            "undetermined; use at least 3 points not on a line (e.g. three corners of the part)"
        )
    U, _, Vt = np.linalg.svd(b.T @ a)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt)) or 1.0])
    R = U @ D @ Vt
    return make_pose(R, cm - R @ cr)


def locate(measured: dict[str, np.ndarray], reference: dict[str, np.ndarray]) -> Location:
    """Match by name, fit, and report residuals."""
    names = [n for n in reference if n in measured]
    unmatched = tuple(sorted(set(reference) ^ set(measured)))
    if len(names) < 3:
        raise LocateError(
            f"only {len(names)} point name(s) appear in both files ({', '.join(names) or 'none'}); a rigid fit needs at "
            f"least 3 matched, non-collinear points" + (f"; unmatched: {', '.join(unmatched)}" if unmatched else "")
        )
    ref = np.array([reference[n] for n in names])
    mea = np.array([measured[n] for n in names])
    T = rigid_fit(ref, mea)
    res = np.linalg.norm(ref @ T[:3, :3].T + T[:3, 3] - mea, axis=1)
    return Location(T_base_part=T, names=tuple(names), residuals_mm=res, unmatched=unmatched)


def locate_files(measured: str | Path, reference: str | Path, out: str | Path | None = None) -> Location:
    """Locate from MEASURED.csv and REFERENCE.csv; write the JSON to ``out`` when given."""
    loc = locate(read_points(measured), read_points(reference))
    if out is not None:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(json.dumps(loc.as_dict(), indent=1) + "\n")
    return loc
