"""The scanner's own housing against the part: scan poses no robot can ever run.

A scan pose puts the laser source at the viewpoint; the scanner's housing, a box fixed in the
scanner frame behind the source, then occupies space in the part frame. Where that box meets the
part (a horizontal view of a tray's inner wall from inside the tray, a view down into a pocket
narrower than the housing), the pose is impossible in every cell whatever the robot, so the
planner leaves the line out itself instead of counting its coverage.

- The housing (edge lengths and its centre pose in the scanner frame) is the scanner's fact: a
  cell file's ``scanner.housing`` section, the entry the robot cell loads. With it ride the cell's
  tool shapes (bracket, cable: ``scanner.tool_shapes``, mounted on the flange, so fixed in the
  scanner frame too) and the cell's collision clearance, which the robot check keeps every one of
  them from the part: a line whose bracket or cable meets the part runs at no placement either.
  A plan reads all of it from ``ScanParams.scanner_housing`` (:func:`params_housing`; the CLI and
  the browser set it from a cell whose tool is not the shipped one, ``Cell.scanner_housing`` =
  :func:`housing_of_cell`), else the shipped cell file's (:func:`shipped_housing`).
- The test is the robot check's (python-fcl: the part's triangles as one BVH built once per part,
  each shape grown by the clearance collided first, the exact distance where that touches), with
  :data:`POSE_MARGIN_MM` on top of the clearance: conservative, so a pose the planner keeps the
  robot check never rejects for the tool against the part (the table, the riser and the arm are
  the placement's matter).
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

from workbench.frames import make_pose, pose_from_xyz_rpy_deg, row_norms
from workbench.plan.tool_geometry import crossed, witness_segments
from workbench.plan.visibility import RayCaster, has_embree

#: The reason a line is left out when its housing (or the tool riding with it) meets the part.
HOUSING_REASON = "the scanner housing meets the part (or its bracket or cable comes within the cell's clearance)"
#: Added to the cell's clearance in the planner's check: the robot runs the IK's pose, within this of
#: the planned one, so a pose the planner passes keeps the robot check's clearance too (mm).
POSE_MARGIN_MM = 0.5
_KINDS = ("box", "cylinder")


@dataclass(frozen=True)
class ToolShape:
    """A shape riding with the scanner (a cell's tool shape: bracket, cable): ``kind`` "box" (``size_mm``
    edge lengths x, y, z) or "cylinder" (``size_mm`` = radius, length along its +Z, 0), centre
    ``T_scanner_shape`` (4, 4) mm seen from the scanner frame."""

    kind: str
    size_mm: np.ndarray
    T_scanner_shape: np.ndarray

    def __post_init__(self) -> None:
        for name in ("size_mm", "T_scanner_shape"):
            a = np.array(getattr(self, name), dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    def numbers(self) -> tuple[float, ...]:
        """10 numbers: kind (0 box, 1 cylinder), size (3), centre x, y, z (mm), rx, ry, rz (deg)."""
        return (float(_KINDS.index(self.kind)), *_pose_numbers(self.size_mm, self.T_scanner_shape))


def _pose_numbers(size_mm: np.ndarray, T: np.ndarray) -> tuple[float, ...]:
    from scipy.spatial.transform import Rotation

    rpy = Rotation.from_matrix(T[:3, :3]).as_euler("xyz", degrees=True)
    return tuple(round(float(v), 9) for v in (*size_mm, *T[:3, 3], *rpy))


@dataclass(frozen=True)
class ScannerHousing:
    """The scanner housing box: edge lengths ``size_mm`` (3,) along scanner x, y, z and its centre
    ``T_scanner_housing`` (4, 4) mm seen from the scanner frame; with the ``shapes`` riding with it on
    the flange (bracket, cable; :class:`ToolShape`) and the cell's ``clearance_mm``, the distance the
    robot check keeps every one of them from the part (0: touching only)."""

    size_mm: np.ndarray
    T_scanner_housing: np.ndarray
    shapes: tuple[ToolShape, ...] = ()
    clearance_mm: float = 0.0

    def __post_init__(self) -> None:
        for name in ("size_mm", "T_scanner_housing"):
            a = np.array(getattr(self, name), dtype=float)
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "shapes", tuple(self.shapes))
        object.__setattr__(self, "clearance_mm", float(self.clearance_mm))

    @property
    def key(self) -> tuple:
        """A hashable key (cache keys)."""
        return (*self.size_mm.tolist(), *self.T_scanner_housing.ravel().tolist(), self.clearance_mm,
                *(v for s in self.shapes for v in (s.kind, *s.size_mm.tolist(), *s.T_scanner_shape.ravel().tolist())))

    def all_shapes(self) -> tuple[ToolShape, ...]:
        """The housing box first, then the tool shapes."""
        return (ToolShape("box", self.size_mm, self.T_scanner_housing), *self.shapes)

    def as_numbers(self) -> tuple[float, ...]:
        """``ScanParams.scanner_housing``'s numbers: size x, y, z, centre x, y, z (mm), rx, ry, rz (deg) of
        the housing; then, with tool shapes or a clearance, the clearance (mm) and 10 numbers per shape
        (:meth:`ToolShape.numbers`)."""
        head = _pose_numbers(self.size_mm, self.T_scanner_housing)
        if not self.shapes and not self.clearance_mm:
            return head
        return (*head, round(self.clearance_mm, 9), *(v for s in self.shapes for v in s.numbers()))

    @classmethod
    def of_numbers(cls, numbers: tuple[float, ...]) -> ScannerHousing:
        """The housing of ``ScanParams.scanner_housing``'s numbers (see :meth:`as_numbers`)."""
        n = np.asarray(numbers, dtype=float)
        shapes = tuple(ToolShape(_KINDS[int(round(s[0]))], s[1:4], pose_from_xyz_rpy_deg(s[4:7], s[7:10]))
                       for s in n[10:].reshape(-1, 10))  # fmt: skip
        return cls(n[:3], pose_from_xyz_rpy_deg(n[3:6], n[6:9]), shapes, float(n[9]) if len(n) > 9 else 0.0)


def housing_of_cell(cell) -> ScannerHousing:
    """The housing a robot cell's check keeps off the part (a :class:`~workbench.robot.cell.Cell`): its
    scanner housing, its tool shapes (mounted on the flange) seen from the scanner frame, its clearance."""
    T_scanner_flange = np.linalg.inv(np.asarray(cell.T_flange_scanner, dtype=float))
    shapes = tuple(ToolShape(s.kind, s.size, T_scanner_flange @ s.T_frame_shape) for s in cell.tool_shapes)
    return ScannerHousing(cell.scanner_housing_size_mm, cell.T_scanner_housing, shapes, cell.clearance_mm)


def params_housing(params) -> ScannerHousing:
    """The housing a plan keeps off the part: ``params.scanner_housing`` (ScanParams), else the shipped one."""
    numbers = getattr(params, "scanner_housing", ())
    return ScannerHousing.of_numbers(numbers) if numbers else shipped_housing()


def housing_numbers_for(housing: ScannerHousing) -> tuple[float, ...]:
    """``ScanParams.scanner_housing`` for a cell's ``housing``: empty when it is the shipped scanner's."""
    shipped = shipped_housing()
    same = len(housing.key) == len(shipped.key) and all(
        (a == b) if isinstance(a, str) or isinstance(b, str) else abs(a - b) <= 1e-9
        for a, b in zip(housing.key, shipped.key, strict=True))  # fmt: skip
    return () if same else housing.as_numbers()


@lru_cache(maxsize=1)
def shipped_housing() -> ScannerHousing:
    """The shipped scanner's housing with its tool shapes and the cell's clearance, from the default
    cell file (its ``scanner.housing``, ``scanner.T_flange_scanner``, ``scanner.tool_shapes`` and
    ``collision.clearance_mm`` entries; read here so that a plan needs no robot library; a test holds
    it equal to :func:`housing_of_cell` of the loaded cell)."""
    import yaml

    from workbench.resources import default_cell_path

    def pose(node) -> np.ndarray:
        node = node or {}
        return pose_from_xyz_rpy_deg(np.array([float(node.get(k, 0.0)) for k in ("x", "y", "z")]),
                                     np.array([float(node.get(k, 0.0)) for k in ("rx", "ry", "rz")]))  # fmt: skip

    doc = yaml.load(default_cell_path().read_text(), Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))  # (libyaml's: faster)
    scanner = doc["scanner"]
    T_scanner_flange = np.linalg.inv(pose(scanner["T_flange_scanner"]))
    shapes = []
    for node in scanner.get("tool_shapes") or ():
        if "box" in node:
            kind, size = "box", np.array(node["box"], dtype=float)
        else:
            kind, size = "cylinder", np.array([node["cylinder"]["radius"], node["cylinder"]["length"], 0.0], dtype=float)
        shapes.append(ToolShape(kind, size, T_scanner_flange @ pose(node.get("T_flange_shape"))))
    clearance = float((doc.get("collision") or {}).get("clearance_mm", 10.0))
    node = scanner["housing"]
    return ScannerHousing(np.array(node["size"], dtype=float), pose(node["T_scanner_housing"]), tuple(shapes), clearance)


def _grown(fcl, shape: ToolShape, by_mm: float):
    """fcl geometry of ``shape`` grown by ``by_mm`` on every side (it holds every point that near it)."""
    s = np.asarray(shape.size_mm, dtype=float)
    if shape.kind == "box":
        return fcl.Box(*(float(x) + 2.0 * by_mm for x in s))
    return fcl.Cylinder(float(s[0]) + by_mm, float(s[1]) + 2.0 * by_mm)


def _half_diagonal(shape: ToolShape, by_mm: float) -> float:
    """Radius (mm) of the sphere about the shape's centre that holds it grown by ``by_mm``."""
    s = np.asarray(shape.size_mm, dtype=float)
    if shape.kind == "box":
        return 0.5 * float(np.linalg.norm(s + 2.0 * by_mm))
    return float(np.hypot(s[0] + by_mm, 0.5 * s[1] + by_mm))


#: A part of more triangles than this is split into chunks of about :data:`CHUNK_SIZE` (:class:`HousingCheck`).
CHUNK_TRIANGLES = 20_000
CHUNK_SIZE = 2_000


def _box_meets_aabb(centre: np.ndarray, R: np.ndarray, half: np.ndarray, centre_b: np.ndarray,
                    half_b: np.ndarray) -> np.ndarray:  # fmt: skip
    """(m,) oriented boxes (centres (m, 3) mm, rotations (m, 3, 3), half extents (m, 3)) may meet
    axis-aligned boxes (centres, half extents (m, 3)): no face axis of either separates them (the
    edge-pair axes are not tested, so a few apart pairs pass: conservative)."""
    d = centre - centre_b
    A = np.abs(R) + 1e-9
    apart = np.any(np.abs(d) > half_b + np.einsum("mij,mj->mi", A, half), axis=1)
    apart |= np.any(np.abs(np.einsum("mji,mj->mi", R, d)) > half + np.einsum("mji,mj->mi", A, half_b), axis=1)
    return ~apart


def _half_box(shape: ToolShape, by_mm: float) -> np.ndarray:
    """(3,) half extents (mm) of the box in the shape's frame that holds it grown by ``by_mm``."""
    s = np.asarray(shape.size_mm, dtype=float)
    if shape.kind == "box":
        return 0.5 * s + by_mm
    return np.array([s[0], s[0], 0.5 * s[1]]) + by_mm


#: Contacts witnessed by rays first on chunked parts (:meth:`HousingCheck._witnessed`).
WITNESS = True


class HousingCheck:
    """The part's triangles as fcl BVHs and the housing's shapes (housing box, bracket, cable)
    tested at scanner poses: a pose fails when a shape comes nearer the part than the housing's
    clearance (plus :data:`POSE_MARGIN_MM`), the robot check's rule (exact distance; each shape
    grown by that distance and collided first, so poses clear of it need no distance; along a line
    of one orientation an exact distance settles the poses nearer than its margin to the limit).

    The BVHs are built on first need and kept: a part of up to :data:`CHUNK_TRIANGLES` triangles is
    one BVH, a larger one is split into chunks (its triangles by centroid in cubes of
    :data:`CHUNK_SIZE` triangles' share of its bounding box) and a pose tests only the chunks its shapes' bounding
    spheres reach, so only the chunks some tested pose comes near are ever built (the tool seldom
    comes near most of a dense part). The distance to the part is the least over its chunks, so the
    answer is the same either way. A part no pose comes near (a patch scanned from above) pays for
    no BVH."""

    def __init__(self, vertices_mm: np.ndarray, faces: np.ndarray, housing: ScannerHousing) -> None:
        import fcl

        self._v = np.ascontiguousarray(np.asarray(vertices_mm, dtype=float))
        self._f = np.ascontiguousarray(np.asarray(faces, dtype=np.int64))
        self._fcl = fcl
        self.housing = housing
        shapes = housing.all_shapes()
        self.limit_mm = housing.clearance_mm + POSE_MARGIN_MM if housing.clearance_mm > 0 else 0.0
        self._T_shapes = np.stack([s.T_scanner_shape for s in shapes])  # (k, 4, 4)
        self._exact = [_grown(fcl, s, 0.0) for s in shapes]
        self._grown = [_grown(fcl, s, self.limit_mm) for s in shapes]
        self._radius = np.array([_half_diagonal(s, self.limit_mm) for s in shapes])  # (k,) mm
        self._half = np.array([_half_box(s, self.limit_mm) for s in shapes])  # (k, 3) mm
        self._lo, self._hi = self._v.min(axis=0), self._v.max(axis=0)
        self._chunk_faces: list[np.ndarray] | None = None  # with _chunk_lo, _chunk_hi: on the first near pose
        self._objects: dict[int, object] = {}  # chunk -> its fcl collision object, once built
        self._caster = None  # the witness rays' caster (chunked parts), on first need
        self._lock = threading.Lock()

    def _chunks(self) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
        """The triangles' chunks: face indices per chunk, each chunk's bounding box lo, hi (c, 3) mm."""
        m = len(self._f)
        if m <= CHUNK_TRIANGLES:
            return [np.arange(m)], self._lo[None], self._hi[None]
        a, b, c = (self._v.take(self._f[:, j], axis=0) for j in range(3))  # the corners (m, 3) each
        span = np.maximum(self._hi - self._lo, 1e-9)
        side = max(float(np.prod(span) * CHUNK_SIZE / m) ** (1.0 / 3.0), 1e-9)
        dims = np.floor(span / side).astype(np.int64) + 1
        centroid = (a + b + c) / 3.0  # (the mean over the corners, summed in the same order)
        cell = np.minimum(np.floor((centroid - self._lo) / side).astype(np.int64), dims - 1)
        cell_id = cell[:, 0] + dims[0] * (cell[:, 1] + dims[1] * cell[:, 2])
        order = np.argsort(cell_id, kind="stable")
        starts = np.r_[0, np.flatnonzero(np.diff(cell_id[order])) + 1]
        lo = np.minimum.reduceat(np.minimum(np.minimum(a, b), c)[order], starts, axis=0)
        hi = np.maximum.reduceat(np.maximum(np.maximum(a, b), c)[order], starts, axis=0)
        return np.split(order, starts[1:]), lo, hi

    def _chunk_object(self, c: int):
        """Chunk ``c``'s fcl collision object (BVH of its triangles), built on first use (under ``_lock``)."""
        obj = self._objects.get(c)
        if obj is None:
            faces = self._f[self._chunk_faces[c]]
            used, local = np.unique(faces, return_inverse=True)
            model = self._fcl.BVHModel()
            model.beginModel(len(used), len(faces))
            model.addSubModel(np.ascontiguousarray(self._v[used]), np.ascontiguousarray(local.reshape(-1, 3)))
            model.endModel()
            obj = self._objects[c] = self._fcl.CollisionObject(model, self._fcl.Transform())
        return obj

    def _chunks_reached(self, T: np.ndarray, near: np.ndarray) -> np.ndarray:
        """(n, k, c) bool: at scanner poses ``T`` (n, 4, 4) the bounding box of shape k grown by the
        limit overlaps chunk c's bounding box (separating axes), where ``near`` (n, k) lets it."""
        n, k, c = len(T), len(self._T_shapes), len(self._chunk_lo)
        out = np.zeros((n, k, c), dtype=bool)
        nn, kk = np.nonzero(near)
        if not len(nn):
            return out
        centre_c, half_c = 0.5 * (self._chunk_lo + self._chunk_hi), 0.5 * (self._chunk_hi - self._chunk_lo)
        for b in range(0, len(nn), max(1, 2**18 // c)):  # blocks of (pairs, chunks) of bounded memory
            pn, pk = nn[b:b + 2**18 // c], kk[b:b + 2**18 // c]
            S = T[pn] @ self._T_shapes[pk]  # the shapes' frames
            # The bounding spheres against the chunks' boxes first, then the boxes themselves.
            p = S[:, None, :3, 3]
            gap = np.maximum(np.maximum(self._chunk_lo[None] - p, p - self._chunk_hi[None]), 0.0)
            rows, cols = np.nonzero(np.einsum("mcj,mcj->mc", gap, gap) <= self._radius[pk][:, None] ** 2)
            if len(rows):
                hit = _box_meets_aabb(S[rows, :3, 3], S[rows, :3, :3], self._half[pk][rows], centre_c[cols],
                                      half_c[cols])  # fmt: skip
                rows, cols = rows[hit], cols[hit]
            out[pn[rows], pk[rows], cols] = True
        return out

    @property
    def chunks_built(self) -> int:
        """How many chunks' BVHs have been built so far."""
        return len(self._objects)

    def contacts(self, T_part_scanner: np.ndarray, groups: np.ndarray | None = None) -> np.ndarray:
        """(n,) bool: at scanner poses (n, 4, 4) mm a shape of the housing comes nearer a triangle of
        the part than the limit (``limit_mm``; touching when the housing has no clearance).
        ``groups`` (n,) int >= 0 (e.g. the line of each pose): only a group's first contact is wanted,
        the poses after it in that group are not tested (False)."""
        T = np.asarray(T_part_scanner, dtype=float).reshape(-1, 4, 4)
        out = np.zeros(len(T), dtype=bool)
        if not len(T):
            return out
        # Prefilter: each shape's bounding sphere against the part's bounding box (vectorised).
        # (n, k, 3): R p summed as einsum sums it, in a quarter of its time
        R, p = T[:, None, :3, :3], self._T_shapes[None, :, None, :3, 3]
        centre = R[..., 0] * p[..., 0] + R[..., 1] * p[..., 1] + R[..., 2] * p[..., 2] + T[:, None, :3, 3]
        gap = np.maximum(np.maximum(self._lo - centre, centre - self._hi), 0.0)
        near = row_norms(gap.reshape(-1, 3)).reshape(gap.shape[:2]) <= self._radius
        near_any = near[:, 0].copy()
        for k in range(1, near.shape[1]):  # (the few shapes one by one: a reduction over so short an axis is slow)
            near_any |= near[:, k]
        poses = np.flatnonzero(near_any)
        if not len(poses):
            return out
        fcl, limit = self._fcl, self.limit_mm
        request, drequest = fcl.CollisionRequest(), fcl.DistanceRequest()
        with self._lock:
            if self._chunk_faces is None:
                self._chunk_faces, self._chunk_lo, self._chunk_hi = self._chunks()
        reaches = self._chunks_reached(T[poses], near[poses])  # (p, k, c): the chunks each grown shape's box meets
        # Distance certificates: (shape, chunk) -> (rotation, position, distance) of the last exact
        # distance; a pose of the same rotation moved by less than |distance - limit| has its answer.
        certificates: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, float]] = {}
        with self._lock:  # the fcl objects are shared; their transforms are set per test
            grown = [fcl.CollisionObject(g, fcl.Transform()) for g in self._grown]
            exact = [fcl.CollisionObject(g, fcl.Transform()) for g in self._exact]
            done = None if groups is None else np.zeros(int(np.max(groups, initial=-1)) + 1, dtype=bool)
            active = reaches.any(axis=2)  # (p, k): the shapes whose grown box meets some chunk
            # Every pose's answer wanted (not a group's first): the witnessed ones need no fcl test.
            witnessed = self._witnessed(T[poses], active) if groups is None else np.zeros(len(poses), dtype=bool)
            out[poses[witnessed]] = True
            for j in np.flatnonzero(active.any(axis=1) & ~witnessed):
                i = poses[j]
                if done is not None and done[groups[i]]:
                    continue
                for k in np.flatnonzero(active[j]):
                    S = T[i] @ self._T_shapes[k]
                    placed = fcl.Transform(S[:3, :3], S[:3, 3])
                    grown[k].setTransform(placed)
                    exact[k].setTransform(placed)
                    for c in np.flatnonzero(reaches[j, k]):
                        known = certificates.get((k, c))
                        if known is not None and np.array_equal(known[0], S[:3, :3]):
                            moved = float(np.linalg.norm(S[:3, 3] - known[1]))
                            if moved < abs(known[2] - limit):  # the distance changes by at most the move
                                if known[2] >= limit:
                                    continue
                                out[i] = True
                                break
                        part = self._chunk_object(int(c))
                        if not fcl.collide(grown[k], part, request, fcl.CollisionResult()):
                            continue  # apart by more than the limit
                        if limit > 0:
                            touching = fcl.collide(exact[k], part, request, fcl.CollisionResult()) > 0
                            d = 0.0 if touching else fcl.distance(exact[k], part, drequest, fcl.DistanceResult())
                            certificates[(k, c)] = (S[:3, :3].copy(), S[:3, 3].copy(), d)
                            if d >= limit:
                                continue
                        out[i] = True
                        break
                    if out[i]:
                        if done is not None:
                            done[groups[i]] = True
                        break
        return out

    def _witnessed(self, T: np.ndarray, active: np.ndarray) -> np.ndarray:
        """(n,) bool: at poses ``T`` (n, 4, 4) some shape ``active`` (n, k) certainly comes within the
        limit: a triangle crosses a segment inside the shape, or one on the outside of a box's face nearer
        it than the limit (``tool_geometry.witness_segments``; rays cast by embree, each crossing checked in
        float64). Only on chunked parts (where the fcl test would build BVHs) with embree; else all False.
        (Not for grouped tests: most of their poses are clear, so the rays cost more than they spare.)"""
        found = np.zeros(len(T), dtype=bool)
        if len(self._f) <= CHUNK_TRIANGLES or not active.any() or not WITNESS or not has_embree():
            return found
        self._caster = self._caster or RayCaster(self._v, self._f)
        for k, shape in enumerate(self.housing.all_shapes()):
            rows = np.flatnonzero(active[:, k] & ~found)
            if not len(rows):
                continue
            seg = witness_segments(shape, 0.99 * self.limit_mm)  # (s, 2, 3) in the shape's frame
            S = T[rows] @ self._T_shapes[k]
            a = (np.einsum("nij,sj->nsi", S[:, :3, :3], seg[:, 0]) + S[:, None, :3, 3]).reshape(-1, 3)
            b = (np.einsum("nij,sj->nsi", S[:, :3, :3], seg[:, 1]) + S[:, None, :3, 3]).reshape(-1, 3)
            found[rows[crossed(self._caster, self._v, self._f, a, b).reshape(len(rows), -1).any(axis=1)]] = True
        return found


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
            "tool_shapes": [{"kind": t.kind, "size_mm": t.size_mm.tolist(), "T_scanner_shape": t.T_scanner_shape.tolist()}
                            for t in h.shapes],
            "clearance_mm": h.clearance_mm,
            "poses_checked": self.poses_checked,
            "lines_left_out": len(self.left_out),
            "left_out": [dict(r) for r in self.left_out],
        }


def line_contacts(check: HousingCheck, viewpoints, any_only: bool = False) -> list[np.ndarray]:
    """Per layer of ``viewpoints`` (:class:`~workbench.plan.lines.Viewpoints`), (lines,) how many of
    each line's poses (every pose the scanner runs, trigger on or off) put the housing into the part
    (``any_only``: 1 for a line with some such pose, its other poses untested; 0 otherwise)."""
    R = np.array([ll.frame.R_part_scanner for ll in viewpoints.lines]).reshape(-1, 3, 3)
    groups = None
    if any_only:
        groups = np.zeros(len(viewpoints.positions), dtype=np.int64)
        g = 0
        for first, count in zip(viewpoints.line_first, viewpoints.line_count, strict=True):
            for f, c in zip(first, count, strict=True):
                groups[f:f + c] = g
                g += 1
    hits = check.contacts(make_pose(R[viewpoints.layer], viewpoints.positions), groups)
    cum = np.concatenate([[0], np.cumsum(hits, dtype=np.int64)])
    return [cum[first + count] - cum[first] for first, count in zip(viewpoints.line_first, viewpoints.line_count, strict=True)]


#: A scanner turned 180 deg about its laser axis (T_scanner_turned): the fan, symmetric about the
#: axis, sees the same; the bracket and the cable are on the other side.
TURNED = np.diag([-1.0, -1.0, 1.0])


def fitting_lines(check: HousingCheck, ll, seen: list, sample) -> tuple[list, list]:
    """A candidate layer's lines (``ll``, :class:`~workbench.plan.lines.LayerLines`) as the tool lets
    them measure: ``seen`` (per line what it measures) emptied where the tool meets the part at some
    pose, and ``[(turned, seen_turned)]`` (or ``[]``): the layer turned 180 deg about the laser axis
    (:data:`TURNED`) with what those lines measure turned where the turned tool fits.
    ``sample(lines) -> Viewpoints`` lays the poses the planner's way."""
    from dataclasses import replace

    empty = np.zeros(0, dtype=np.int64)
    contact = line_contacts(check, sample((ll,)), any_only=True)[0] > 0
    kept = [empty if c else s for s, c in zip(seen, contact, strict=True)]
    if not contact.any():
        return kept, []
    turned = replace(ll, frame=replace(ll.frame, R_part_scanner=ll.frame.R_part_scanner @ TURNED))
    fits = contact & (line_contacts(check, sample((turned,)), any_only=True)[0] == 0)
    if not fits.any():
        return kept, []
    return kept, [(turned, [s if f else empty for s, f in zip(seen, fits, strict=True)])]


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
            "or its bracket or cable within the cell's clearance of it (no robot can run them): use a larger best distance (standoff) or scan the part's outside only"
        )
    if records:
        viewpoints = resample(tuple(kept_lines))
    if len(kept_layers) < len(layers.layers):
        layers = replace(layers, layers=tuple(layers.layers[k] for k in kept_layers))
    report = HousingReport(tuple(records), int(checked), (time.perf_counter() - start) * 1e3, check.housing)
    return viewpoints, layers, report
