"""The scanner's own housing against the part: scan poses no robot can ever run.

A scan pose puts the laser source at the viewpoint; the scanner's housing, a box fixed in the
scanner frame behind the source, then occupies space in the part frame. Where that box meets the
part (a horizontal view of a tray's inner wall from inside the tray, a view down into a pocket
narrower than the housing), the pose is impossible in every cell whatever the robot, so the
planner leaves the line out itself instead of counting its coverage.

- The housing (edge lengths and its centre pose in the scanner frame) is the scanner's fact: a
  cell file's ``scanner.housing`` section, the entry the robot cell loads (``Cell.scanner_housing``).
  A plan reads it from ``ScanParams.scanner_housing`` (:func:`params_housing`; the CLI and the
  browser set it from a cell whose scanner is not the shipped one), else the shipped cell file's
  (:func:`shipped_housing`): one source of truth either way.
- The test is exact box-triangle intersection (python-fcl: the part's triangles as one BVH built
  once per part, one box per pose), with no clearance: a housing that merely comes close is the
  robot stage's matter (its collision clearance), not an impossibility.
- Limit: the part is a surface, so a housing wholly inside a closed solid without touching a
  triangle is not found (a scan pose is H from the surface, the housing behind it, so it cannot be).

Units: mm, poses 4x4 T_part_scanner (the scanner frame in the part frame).
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from workbench.frames import make_pose, pose_from_xyz_rpy_deg

#: The reason a line is left out when its housing meets the part.
HOUSING_REASON = "the scanner housing meets the part"


@dataclass(frozen=True)
class ScannerHousing:
    """The scanner housing box: edge lengths ``size_mm`` (3,) along scanner x, y, z and its centre
    ``T_scanner_housing`` (4, 4) mm seen from the scanner frame."""

    size_mm: np.ndarray
    T_scanner_housing: np.ndarray

    def __post_init__(self) -> None:
        for name in ("size_mm", "T_scanner_housing"):
            a = np.array(getattr(self, name), dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def key(self) -> tuple:
        """A hashable key (cache keys)."""
        return (*self.size_mm.tolist(), *self.T_scanner_housing.ravel().tolist())

    def as_numbers(self) -> tuple[float, ...]:
        """The 9 numbers of ``ScanParams.scanner_housing``: size x, y, z, centre x, y, z (mm), rx, ry, rz (deg)."""
        from scipy.spatial.transform import Rotation

        rpy = Rotation.from_matrix(self.T_scanner_housing[:3, :3]).as_euler("xyz", degrees=True)
        return tuple(round(float(v), 9) for v in (*self.size_mm, *self.T_scanner_housing[:3, 3], *rpy))

    @classmethod
    def of_numbers(cls, numbers: tuple[float, ...]) -> ScannerHousing:
        """The housing of ``ScanParams.scanner_housing``'s 9 numbers (see :meth:`as_numbers`)."""
        n = np.asarray(numbers, dtype=float)
        return cls(n[:3], pose_from_xyz_rpy_deg(n[3:6], n[6:9]))


def params_housing(params) -> ScannerHousing:
    """The housing a plan keeps off the part: ``params.scanner_housing`` (ScanParams), else the shipped one."""
    numbers = getattr(params, "scanner_housing", ())
    return ScannerHousing.of_numbers(numbers) if numbers else shipped_housing()


def housing_numbers_for(housing: ScannerHousing) -> tuple[float, ...]:
    """``ScanParams.scanner_housing`` for a cell's ``housing``: empty when it is the shipped scanner's."""
    return () if np.allclose(housing.key, shipped_housing().key, atol=1e-9) else housing.as_numbers()


@lru_cache(maxsize=1)
def shipped_housing() -> ScannerHousing:
    """The shipped scanner's housing, from the default cell file's ``scanner.housing`` entry."""
    import yaml

    from workbench.resources import default_cell_path

    doc = yaml.safe_load(default_cell_path().read_text())
    node = doc["scanner"]["housing"]
    pose = node["T_scanner_housing"]
    xyz = [float(pose.get(k, 0.0)) for k in ("x", "y", "z")]
    rpy = [float(pose.get(k, 0.0)) for k in ("rx", "ry", "rz")]
    return ScannerHousing(np.array(node["size"], dtype=float), pose_from_xyz_rpy_deg(np.array(xyz), np.array(rpy)))


class HousingCheck:
    """The part's triangles as an fcl BVH and a housing box tested at scanner poses. The BVH is built
    on the first pose the bounding-box prefilter leaves open, once: a part no pose comes near (a
    patch scanned from above) never pays for it."""

    def __init__(self, vertices_mm: np.ndarray, faces: np.ndarray, housing: ScannerHousing) -> None:
        import fcl

        self._v = np.ascontiguousarray(np.asarray(vertices_mm, dtype=float))
        self._f = np.ascontiguousarray(np.asarray(faces, dtype=np.int64))
        self._fcl = fcl
        self._part = None
        self._box = fcl.Box(*(float(x) for x in housing.size_mm))
        self.housing = housing
        self._lo, self._hi = self._v.min(axis=0), self._v.max(axis=0)
        self._lock = threading.Lock()

    def _part_object(self):
        """The part's fcl collision object (BVH of its triangles), built on first use (under ``_lock``)."""
        if self._part is None:
            model = self._fcl.BVHModel()
            model.beginModel(len(self._v), len(self._f))
            model.addSubModel(self._v, self._f)
            model.endModel()
            self._part = self._fcl.CollisionObject(model, self._fcl.Transform())
        return self._part

    def contacts(self, T_part_scanner: np.ndarray) -> np.ndarray:
        """(n,) bool: the housing at scanner poses (n, 4, 4) mm intersects a triangle of the part."""
        T = np.asarray(T_part_scanner, dtype=float).reshape(-1, 4, 4) @ self.housing.T_scanner_housing
        out = np.zeros(len(T), dtype=bool)
        if not len(T):
            return out
        # Prefilter: the box's bounding sphere against the part's bounding box (vectorised).
        radius = 0.5 * float(np.linalg.norm(self.housing.size_mm))
        centre = T[:, :3, 3]
        gap = np.maximum(np.maximum(self._lo - centre, centre - self._hi), 0.0)
        near = np.flatnonzero(np.linalg.norm(gap, axis=1) <= radius)
        if not len(near):
            return out
        fcl = self._fcl
        request = fcl.CollisionRequest()
        with self._lock:  # the fcl objects are shared; their transforms are set per test
            part = self._part_object()
            box = fcl.CollisionObject(self._box, fcl.Transform())
            for i in near:
                box.setTransform(fcl.Transform(T[i, :3, :3], T[i, :3, 3]))
                out[i] = fcl.collide(box, part, request, fcl.CollisionResult()) > 0
        return out


_CHECKS: OrderedDict[tuple, tuple[object, HousingCheck]] = OrderedDict()
_CHECKS_LOCK = threading.Lock()


def housing_check(surface, housing: ScannerHousing | None = None, keep: int = 2) -> HousingCheck:
    """The :class:`HousingCheck` of ``surface`` (anything with ``vertices`` (n, 3) mm and ``faces``
    (m, 3): a Part, a RefinedMesh) and ``housing`` (default the shipped scanner's), built once and
    kept for the last ``keep`` (by identity: the surface is held, so its id stays its own)."""
    housing = housing or shipped_housing()
    key = (id(surface), housing.key)
    with _CHECKS_LOCK:
        hit = _CHECKS.get(key)
        if hit is not None and hit[0] is surface:
            _CHECKS.move_to_end(key)
            return hit[1]
    check = HousingCheck(surface.vertices, surface.faces, housing)
    with _CHECKS_LOCK:
        _CHECKS[key] = (surface, check)
        while len(_CHECKS) > keep:
            _CHECKS.popitem(last=False)
    return check


@dataclass(frozen=True)
class HousingReport:
    """Lines the housing check left out: records (region, layer, line, offset_mm, plane_start_mm,
    plane_end_mm, poses, contact_poses, reason), ``layer`` the layer's index in its region, ``line``
    its number in the layer as laid out, ``offset_mm`` its position across the layer's rectangle;
    over all lines ``poses_checked`` and the check's time ``ms`` (in plan.json's ``timings_ms.housing``,
    part of the viewpoints stage's time)."""

    left_out: tuple[dict, ...] = ()
    poses_checked: int = 0
    ms: float = 0.0
    housing: ScannerHousing | None = field(default=None, compare=False)

    def as_dict(self) -> dict:
        """The plan.json ``housing`` section."""
        h = self.housing or shipped_housing()
        return {
            "size_mm": h.size_mm.tolist(),
            "T_scanner_housing": h.T_scanner_housing.tolist(),
            "poses_checked": self.poses_checked,
            "lines_left_out": len(self.left_out),
            "left_out": [dict(r) for r in self.left_out],
        }


def line_contacts(check: HousingCheck, viewpoints) -> list[np.ndarray]:
    """Per layer of ``viewpoints`` (:class:`~workbench.plan.lines.Viewpoints`), (lines,) how many of
    each line's poses (every pose the scanner runs, trigger on or off) put the housing into the part."""
    R = np.array([ll.frame.R_part_scanner for ll in viewpoints.lines]).reshape(-1, 3, 3)
    hits = check.contacts(make_pose(R[viewpoints.layer], viewpoints.positions))
    cum = np.concatenate([[0], np.cumsum(hits, dtype=np.int64)])
    return [cum[first + count] - cum[first] for first, count in zip(viewpoints.line_first, viewpoints.line_count, strict=True)]


def leave_out_contacts(part, viewpoints, resample, layers, housing: ScannerHousing | None = None):
    """The lines of ``viewpoints`` whose housing meets ``part`` at some pose, left out.

    ``resample(lines) -> Viewpoints`` lays the viewpoints of a tuple of LayerLines the way the
    planner does (so the kept lines keep their poses); ``layers`` (:class:`~workbench.plan.layers.Layers`,
    one layer per ``viewpoints.lines``). Returns (viewpoints, layers, :class:`HousingReport`); a layer
    that keeps no line is dropped from both.
    """
    from dataclasses import replace

    start = time.perf_counter()
    check = housing_check(part, housing)
    per_line = line_contacts(check, viewpoints)
    records, kept_lines, kept_layers = [], [], []
    for k, (ll, hits) in enumerate(zip(viewpoints.lines, per_line, strict=True)):
        ok = hits == 0
        layer = ll.frame.layer
        records += [
            {"region": int(layer.region), "layer": int(layer.index), "line": int(i),
             "offset_mm": round(float(ll.offsets_mm[i]), 4), "plane_start_mm": np.round(ll.starts[i], 4).tolist(),
             "plane_end_mm": np.round(ll.ends[i], 4).tolist(), "poses": int(viewpoints.line_count[k][i]),
             "contact_poses": int(hits[i]), "reason": HOUSING_REASON}
            for i in np.flatnonzero(~ok)
        ]  # fmt: skip
        if ok.any():
            kept_layers.append(k)
            kept_lines.append(ll if ok.all() else replace(
                ll, offsets_mm=ll.offsets_mm[ok].copy(), starts=ll.starts[ok].copy(), ends=ll.ends[ok].copy()))  # fmt: skip
    checked = viewpoints.count
    if records and not kept_lines:
        from workbench.errors import PlanError

        raise PlanError(
            f"every one of the {len(records)} scan lines would put the scanner housing into the part "
            "(no robot can run them): use a larger best distance (standoff) or scan the part's outside only"
        )
    if records:
        viewpoints = resample(tuple(kept_lines))
    if len(kept_layers) < len(layers.layers):
        layers = replace(layers, layers=tuple(layers.layers[k] for k in kept_layers))
    report = HousingReport(tuple(records), int(checked), (time.perf_counter() - start) * 1e3, check.housing)
    return viewpoints, layers, report
