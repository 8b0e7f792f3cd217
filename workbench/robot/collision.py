"""Collision checking of the robot cell with python-fcl.

The world holds
- every robot link's collision geometry from the URDF (boxes, cylinders, spheres; meshes when the
  file can be found: a convex mesh becomes an fcl ``Convex``, any other a ``BVHModel``), moving
  with the link (mimic-joint links such as a balancer included),
- the tool: the scanner housing box (``T_flange_scanner @ T_scanner_housing``) and the cell's tool
  shapes (bracket, cable), fixed to the tool frame,
- the part mesh (an fcl ``BVHModel`` of its triangles, vertices in mm in the part frame, placed at
  ``T_base_part``), the table box and the cell's fixtures (static), and the riser the part stands
  on (``riser_mm`` > 0, :mod:`workbench.robot.riser`: a box from the table top to the part's lowest
  point under its footprint; it moves with the part, and is not checked against the part).

A link may have several collision elements (its shapes ``link``, ``link[1]``, ...); pairs, allowed
pairs and results name the link. Checked pairs: robot link vs robot link except links on the same
rigid body or joined by one joint (parent and child) and the cell file's ``allowed_collisions``; every tool object vs every link but
the one it is mounted on; every link and tool object vs the part, the table and the fixtures. The
tool objects are not checked against each other, nor the static objects (a part that intersects
the table or a fixture is refused when it is placed).

Clearance: a pair whose distance is below ``clearance_mm`` (the cell file's, 10 mm by default)
counts as a collision, so a check says "at least the clearance apart", not merely "not touching".

Units: the API is in millimetres (poses 4x4 mm, vertices mm) and radians; the fcl objects are in
metres inside. For speed, the fcl objects are built once and only their transforms are updated; a
vectorised box and sphere prefilter (grown by the clearance) leaves the few plausible pairs, and of
those, distance certificates from earlier exact tests (:mod:`.coherence`) settle most along a path.

Motions: :meth:`CollisionWorld.interpolate` samples a joint-space motion so that no point of any
moving object travels more than ``max_step_mm`` between samples (measured by FK of every
object's bounding-box corners), so a check with clearance c misses nothing closer than
c - max_step_mm / 2 along the way.

Limits: the part is a surface (triangles), so a link that went completely through a thin patch
without touching a triangle is not reported (the table under it is).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import fcl
import numpy as np

from workbench.frames import MM_PER_M
from workbench.robot.coherence import PairCertificates, bounds_test, touching_test
from workbench.robot.errors import CellError, RobotError
from workbench.robot.geometry import (  # noqa: F401  (CollisionResult, MotionCheck: the checks' results)
    CollisionResult,
    MotionCheck,
    box_geometry,
    bvh_geometry,
    cached_urdf_collision_geometry,
    corner_groups,
    corner_travel_mm,
    fcl_transform,
    hull_object,
    obb_overlap,
    shape_geometry,
)
from workbench.robot.kinematics import RobotModel

SCANNER = "scanner"
PART = "part"
TABLE = "table"
#: Largest travel (mm) of any point of the robot or tool between two checked poses of a motion.
DEFAULT_MAX_STEP_MM = 4.0


@dataclass
class _Obj:
    name: str
    obj: fcl.CollisionObject
    link: str | None  # robot link it moves with; None = static (pose in base frame)
    T_link_geom: np.ndarray  # mm; for static objects T_base_geom
    centre: np.ndarray  # bounding-box centre in the geometry frame (mm)
    half: np.ndarray  # bounding-box half extents (mm)
    label: str = ""  # name in pairs and allowed pairs: the link for a URDF shape, else ``name``
    bound: fcl.CollisionObject | None = None  # static mesh: its convex hull (a cheap bound), same pose
    mesh: bool = False  # a triangle mesh (BVH): the exact distance to it is slow

    def __post_init__(self) -> None:
        self.label = self.label or self.name

    @property
    def radius(self) -> float:
        """Bounding-sphere radius (mm): half the box diagonal."""
        return float(np.linalg.norm(self.half))


class CollisionWorld:
    """The robot, tool, part, table and fixtures as fcl objects; collision checks of joint vectors.

    Args:
        robot: the kinematic model (its URDF supplies the link collision geometry).
        cell: supplies the tool (scanner housing via ``T_flange_scanner``, bracket, cable), the
            table, the fixtures, the allowed pairs, the clearance and the default part placement.
            Without a cell only the robot (self-collision) is checked.
        part_vertices_mm, part_faces: the part's triangle mesh in the part frame (mm), optional.
        T_base_part: part placement (4x4 mm); default ``cell.T_base_part``.
        clearance_mm: distance every checked pair must keep (default: the cell's, else 0).
        allowed_pairs: extra pairs of names never checked (added to ``cell.allowed_collisions``).
        riser_mm: the riser under the part (mm, 0 = none; default ``cell.riser_mm``).

    Raises :class:`~workbench.robot.errors.CellError` when the part intersects the table or a
    fixture (see :meth:`set_part`).
    """

    def __init__(
        self,
        robot: RobotModel,
        cell=None,
        *,
        part_vertices_mm: np.ndarray | None = None,
        part_faces: np.ndarray | None = None,
        T_base_part: np.ndarray | None = None,
        clearance_mm: float | None = None,
        allowed_pairs: tuple[tuple[str, str], ...] | list[tuple[str, str]] = (),
        riser_mm: float | None = None,
    ) -> None:
        if robot.urdf_path is None:
            raise RobotError("the robot model has no URDF path to read collision geometry from")
        self.robot = robot
        self.cell = cell
        if clearance_mm is None:
            clearance_mm = float(getattr(cell, "clearance_mm", 0.0)) if cell is not None else 0.0
        if not np.isfinite(clearance_mm) or clearance_mm < 0:
            raise RobotError(f"the clearance must be a number >= 0 mm, got {clearance_mm!r}")
        self.clearance_mm = float(clearance_mm)
        geoms, joints, skipped = cached_urdf_collision_geometry(Path(robot.urdf_path))
        self.skipped_geometry: tuple[str, ...] = tuple(skipped)

        # rigid bodies: links joined by fixed joints; adjacent bodies: joined by one movable joint
        # (mimic joints count as movable: a balancer link is adjacent to its own parent only)
        body = {}
        for p, c, _ in joints:
            body.setdefault(p, p)
            body.setdefault(c, c)

        def find(x: str) -> str:
            while body[x] != x:
                x = body[x]
            return x

        mimic = set(getattr(robot, "mimic", {}))
        for p, c, t in joints:
            if t == "fixed" and c not in mimic:
                body[find(c)] = find(p)
        adjacent = set()
        for p, c, t in joints:
            if t != "fixed" or c in mimic:
                adjacent.add(frozenset((find(p), find(c))))
        self._body_of = {k: find(k) for k in body}
        self._parent_of = {c: p for p, c, _ in joints}

        self._objs: list[_Obj] = []
        for lname, name, geom, T, centre, half in geoms:  # a link of several shapes: link, link[1], ...
            mesh = isinstance(geom, fcl.BVHModel)
            self._objs.append(_Obj(name, fcl.CollisionObject(geom, fcl.Transform()), lname, T, centre, half, lname,
                                   mesh=mesh))  # fmt: skip
        self._link_names = sorted({o.link for o in self._objs if o.link is not None})
        if not self._link_names:
            raise RobotError(f"URDF {robot.urdf_path} has no usable collision geometry")

        tool_body = self._body_of.get(robot.tool_frame, robot.tool_frame)
        self.tool_objects: tuple[str, ...] = ()
        self.static_objects: tuple[str, ...] = ()
        if cell is not None:
            size = np.asarray(cell.scanner_housing_size_mm, dtype=float)
            tool = [(SCANNER, box_geometry(size), np.asarray(cell.T_flange_housing), size / 2.0)]
            for s in getattr(cell, "tool_shapes", ()):
                geom, half = shape_geometry(s.kind, s.size)
                tool.append((s.name, geom, np.asarray(s.T_frame_shape), half))
            for name, geom, T, half in tool:
                self._objs.append(
                    _Obj(name, fcl.CollisionObject(geom, fcl.Transform()), robot.tool_frame, T, np.zeros(3), half)
                )
            static = [(TABLE, box_geometry(cell.table_size_mm), np.asarray(cell.T_base_table), cell.table_size_mm / 2.0)]
            for s in getattr(cell, "fixtures", ()):
                geom, half = shape_geometry(s.kind, s.size)
                static.append((s.name, geom, np.asarray(s.T_frame_shape), half))
            for name, geom, T, half in static:
                self._objs.append(
                    _Obj(name, fcl.CollisionObject(geom, fcl_transform(T)), None, T, np.zeros(3), np.asarray(half))
                )
            self.tool_objects = tuple(n for n, *_ in tool)
            self.static_objects = tuple(n for n, *_ in static)
        self._part_index: int | None = None
        self.riser_mm = float(getattr(cell, "riser_mm", 0.0) if riser_mm is None else riser_mm)
        self._riser_index: int | None = None  # the riser's object, after the part's
        self._T_base_part = np.asarray(
            T_base_part if T_base_part is not None else (cell.T_base_part if cell is not None else np.eye(4)),
            dtype=float,
        )

        # link frames whose poses the FK must supply
        self._frames = sorted({o.link for o in self._objs if o.link is not None})
        self._frame_index = {f: i for i, f in enumerate(self._frames)}
        allowed = {frozenset(p) for p in allowed_pairs}
        if cell is not None:
            allowed |= {frozenset(p) for p in getattr(cell, "allowed_collisions", ())}
        self._allowed = allowed
        self._tool_body = tool_body
        self._adjacent = adjacent
        self._corners = self._corner_points()
        self._corner_groups = corner_groups(len(self._corners[0]), *self._corners[1:])
        if part_vertices_mm is not None:
            self.set_part(part_vertices_mm, part_faces, self._T_base_part)
        self._build_pairs()

    # ------------------------------------------------------------------ set-up
    def set_part(
        self, vertices_mm: np.ndarray, faces: np.ndarray, T_base_part: np.ndarray | None = None
    ) -> None:
        """Replace the part mesh (vertices mm in the part frame, faces (m, 3) int).

        Raises CellError when the placed part intersects the table or a fixture."""
        v = np.asarray(vertices_mm, dtype=float)
        f = np.asarray(faces)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
            raise RobotError("the part mesh needs vertices (n, 3) and triangle faces (m, 3)")
        T = self._T_base_part if T_base_part is None else np.asarray(T_base_part, dtype=float)
        lo, hi = v.min(axis=0), v.max(axis=0)
        obj = _Obj(
            PART,
            fcl.CollisionObject(bvh_geometry(v, f), fcl_transform(T)),
            None,
            T.copy(),
            (lo + hi) / 2.0,
            np.maximum((hi - lo) / 2.0, 1e-6),
            bound=hull_object(v, T),
            mesh=True,
        )
        self._refuse_part_in_obstacles(obj, v)
        self._T_base_part = T.copy()
        self._part_vertices = v
        if self._part_index is None:
            self._objs.append(obj)
            self._part_index = len(self._objs) - 1
        else:
            self._objs[self._part_index] = obj
        self._place_riser()
        if hasattr(self, "_pairs"):
            self._build_pairs()

    def set_part_pose(self, T_base_part: np.ndarray, riser_mm: float | None = None) -> None:
        """Move the part (4x4 mm), on the riser ``riser_mm`` (mm, 0 = none; default: the one it is on).
        Raises CellError when it would intersect the table or a fixture."""
        if self._part_index is None:
            raise RobotError("no part mesh in the collision world: call set_part first")
        o = self._objs[self._part_index]
        T = np.asarray(T_base_part, dtype=float).copy()
        old = o.T_link_geom
        o.T_link_geom = T
        o.obj.setTransform(fcl_transform(T))
        if o.bound is not None:
            o.bound.setTransform(fcl_transform(T))
        try:
            self._refuse_part_in_obstacles(o, self._part_vertices)
        except CellError:
            o.T_link_geom = old
            o.obj.setTransform(fcl_transform(old))
            if o.bound is not None:
                o.bound.setTransform(fcl_transform(old))
            raise
        self._T_base_part = T.copy()
        self.riser_mm = self.riser_mm if riser_mm is None else float(riser_mm)
        self._place_riser()
        self._build_pairs()

    def _place_riser(self) -> None:
        """The riser's object under the part where it is now (none at ``riser_mm`` 0)."""
        from workbench.robot.riser import RISER, riser_box

        box = None if self.cell is None else riser_box(self.cell, self._part_vertices, self._T_base_part, self.riser_mm)
        if box is None:
            if self._riser_index is not None:
                self._objs.pop(self._riser_index)
                self._riser_index = None
            return
        T, size = box
        obj = _Obj(RISER, fcl.CollisionObject(box_geometry(size), fcl_transform(T)), None, T, np.zeros(3), size / 2.0)
        if self._riser_index is None:
            self._objs.append(obj)
            self._riser_index = len(self._objs) - 1
        else:
            self._objs[self._riser_index] = obj

    def part_obstacles(self, part: _Obj | None = None) -> tuple[str, ...]:
        """Names of the static objects (table, fixtures) the placed part intersects (touching counts)."""
        part = part if part is not None else (self._objs[self._part_index] if self._part_index is not None else None)
        if part is None:
            return ()
        req = fcl.CollisionRequest(num_max_contacts=1, enable_contact=False)
        return tuple(
            o.name
            for o in self._objs
            if o.name in self.static_objects and fcl.collide(part.obj, o.obj, req, fcl.CollisionResult()) > 0
        )

    def _refuse_part_in_obstacles(self, part: _Obj, vertices_mm: np.ndarray) -> None:
        hit = self.part_obstacles(part)
        if not hit:
            return
        T = part.T_link_geom
        z_low = float(np.min(vertices_mm @ T[:3, :3].T[:, 2] + T[2, 3]))
        where = f"at x {T[0, 3]:.0f}, y {T[1, 3]:.0f}, z {T[2, 3]:.0f} mm"
        detail = ""
        if TABLE in hit and self.cell is not None:
            top = float(self.cell.T_base_table[2, 3] + self.cell.table_size_mm[2] / 2.0)
            detail = f" (its lowest point is at z = {z_low:.1f} mm, the table top at z = {top:.1f} mm)"
        raise CellError(
            f"the part placed {where} intersects the {' and the '.join(hit)}{detail}: move the part clear "
            "of them (--placement x,y,z,rx,ry,rz, the part placement in the cell file or the browser's "
            "placement controls)"
        )

    @property
    def object_names(self) -> tuple[str, ...]:
        """Names of all collision objects."""
        return tuple(o.name for o in self._objs)

    @property
    def checked_pairs(self) -> tuple[tuple[str, str], ...]:
        """The (name, name) pairs a check tests (a link of several shapes by its link name, once)."""
        return tuple(dict.fromkeys((self._objs[a].label, self._objs[b].label) for a, b in self._pairs))

    def _skip(self, a: _Obj, b: _Obj) -> bool:
        if frozenset((a.label, b.label)) in self._allowed or frozenset((a.name, b.name)) in self._allowed:
            return True
        if a.link is None and b.link is None:
            return True  # static vs static
        if a.link is None or b.link is None:
            return False  # robot / scanner vs environment
        ba, bb = self._body_of.get(a.link, a.link), self._body_of.get(b.link, b.link)
        if ba == bb:
            return True
        if a.name in self.tool_objects or b.name in self.tool_objects:
            return False  # the tool is only exempt from the body it is mounted on
        return frozenset((ba, bb)) in self._adjacent

    def _build_pairs(self) -> None:
        pairs = []
        for i in range(len(self._objs)):
            for j in range(i + 1, len(self._objs)):
                if not self._skip(self._objs[i], self._objs[j]):
                    pairs.append((i, j))
        self._pairs = pairs
        self._pa = np.array([p[0] for p in pairs], dtype=int)
        self._pb = np.array([p[1] for p in pairs], dtype=int)
        self._moving = np.array([o.link is not None for o in self._objs])
        self._obj_frame = np.array([self._frame_index.get(o.link, -1) if o.link else -1 for o in self._objs])
        self._T_local = np.array([o.T_link_geom for o in self._objs])
        self._centre = np.array([o.centre for o in self._objs])
        self._half = np.array([o.half for o in self._objs])
        rad = np.linalg.norm(self._half, axis=1)
        self._sphere_reach = rad[self._pa] + rad[self._pb] + self.clearance_mm + 1e-6  # (pairs,) mm
        self._req = fcl.CollisionRequest(num_max_contacts=1, enable_contact=False)
        self._dreq = fcl.DistanceRequest(enable_nearest_points=False)
        self._certificates = PairCertificates(self._pa, self._pb, self._centre, self._half, self.clearance_mm)
        self._tool_certificates: dict[float, PairCertificates] = {}  # tool_in_obstacles' by its clearance

    def _corner_points(self) -> tuple[list[str], np.ndarray, np.ndarray]:
        """The 8 bounding-box corners of every moving object in its link frame: (frames, point
        frame index (k,), points (k, 3) mm). A rigid motion moves no point of a box farther than
        its farthest corner (the displacement is affine in the point), so these corners bound
        every point's travel between two poses."""
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
        frames = sorted({o.link for o in self._objs if o.link is not None})
        idx, pts = [], []
        for o in self._objs:
            if o.link is None:
                continue
            c = signs * o.half + o.centre
            pts.append(c @ o.T_link_geom[:3, :3].T + o.T_link_geom[:3, 3])
            idx.append(np.full(len(c), frames.index(o.link)))
        return frames, np.concatenate(idx), np.concatenate(pts)

    def max_travel_mm(self, Q: np.ndarray) -> float:
        """The largest distance (mm) any point of the robot or tool moves between consecutive joint
        vectors of Q (m, nq): the largest corner displacement of every object's bounding box."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        return self._travel_and_frames([Q])[0][0] if len(Q) >= 2 else 0.0

    def _travel_and_frames(self, samples: list[np.ndarray]) -> tuple[list[float], list[np.ndarray]]:
        """:meth:`max_travel_mm` of each of several joint paths (m_i >= 2, nq), in one forward kinematics,
        and their link frames (m_i, frames, 4, 4) mm."""
        F = self.robot.frame_poses_many(np.concatenate(samples), self._corners[0])  # (sum m_i, frames, 4, 4)
        ends = np.cumsum([len(D) for D in samples])
        return corner_travel_mm(F, self._corner_groups, ends), np.split(F, ends[:-1])

    # ------------------------------------------------------------------ checks
    def _object_poses(self, Q: np.ndarray) -> np.ndarray:
        """(n, n_objects, 4, 4) world poses (mm) of every object's geometry frame at joints Q (n, nq)."""
        return self._frame_object_poses(self.robot.frame_poses_many(Q, self._frames))

    def _frame_object_poses(self, F: np.ndarray) -> np.ndarray:
        """:meth:`_object_poses` from the link frames ``F`` (n, frames, 4, 4) mm (``_frames``)."""
        P = np.empty((len(F), len(self._objs), 4, 4))
        mv = self._moving
        P[:, ~mv] = self._T_local[~mv]
        P[:, mv] = F[:, self._obj_frame[mv]] @ self._T_local[mv]
        return P

    def check_poses(self, Q: np.ndarray, *, all_pairs: bool = False,
                    joint_poses: np.ndarray | None = None) -> CollisionResult:  # fmt: skip
        """Collision state of joint vectors Q (n, nq) rad: a checked pair closer than the
        clearance (or touching, with clearance 0) collides. ``all_pairs=False`` stops at the first colliding pair of a pose (fast); ``True`` lists all;
        ``joint_poses``: the robot's joint frames at Q when the caller has them (from the IK)."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        return self._check(self.robot.frame_poses_many(Q, self._frames, joint_poses), all_pairs)

    def _check(self, F: np.ndarray, all_pairs: bool = False, first_hit: bool = False) -> CollisionResult:
        """:meth:`check_poses` of the poses whose link frames are ``F`` (n, frames, 4, 4) mm;
        ``first_hit``: stop at the first pose that collides (the later ones count as free)."""
        n = len(F)
        if not self._pairs:
            return CollisionResult(np.zeros(n, dtype=bool), tuple(() for _ in range(n)))
        P = self._frame_object_poses(F)
        R = P[..., :3, :3]
        centre = (R @ self._centre[:, :, None])[..., 0] + P[..., :3, 3]  # (n, o, 3)
        ext = (np.abs(R) @ self._half[:, :, None])[..., 0]  # world AABB half extents
        pa, pb = self._pa, self._pb
        c = self.clearance_mm
        gap = centre[:, pa] - centre[:, pb]
        reach = ext[:, pa] + ext[:, pb]
        reach += c  # grown by the clearance in place: fewer temporaries
        reach += 1e-6
        cand = np.all(np.abs(gap) <= reach, axis=2)
        kk, pp = np.nonzero(cand)  # the bounding spheres (of the pairs the boxes leave) must overlap too
        far = np.linalg.norm(gap[kk, pp], axis=1) > self._sphere_reach[pp]
        cand[kk[far], pp[far]] = False
        kk, pp = kk[~far], pp[~far]  # the oriented boxes, the first grown by the clearance, must overlap
        if len(kk):
            a_, b_ = pa[pp], pb[pp]
            cand[kk, pp] = obb_overlap(centre[kk, a_], R[kk, a_], self._half[a_] + c + 1e-6,
                                        centre[kk, b_], R[kk, b_], self._half[b_])  # fmt: skip

        objs, pa_l, pb_l = self._objs, self._pa.tolist(), self._pb.tolist()
        rot = np.ascontiguousarray(R)
        pos = np.ascontiguousarray(P[..., :3, 3] / MM_PER_M)
        bounds = self._pair_bounds()
        moving = self._moving.tolist()

        def exact(k: int, p: int) -> tuple[bool, float, float]:
            a, b = pa_l[p], pb_l[p]
            for o in (a, b):
                if moving[o]:
                    objs[o].obj.setRotation(rot[k, o])
                    objs[o].obj.setTranslation(pos[k, o])
            return bounds(objs[a], objs[b])

        kk, pp = np.nonzero(cand)
        t = P[..., :3, 3]
        cert = self._certificates
        mo, fo = cert.mover[pp], cert.frame[pp]  # each pair's mover and other object
        X = cert.corners_in_frame(pp, R[kk, mo], t[kk, mo], R[kk, fo], t[kk, fo])
        hits = cert.run(kk, pp, X, all_pairs, exact, first_hit)
        hit = np.zeros(n, dtype=bool)
        found = {k: [(objs[pa_l[p]].label, objs[pb_l[p]].label) for p in ps] for k, ps in hits.items()}
        pairs_out: list[tuple[tuple[str, str], ...]] = [() for _ in range(n)]
        for k, f in found.items():
            hit[k] = True
            pairs_out[k] = tuple(dict.fromkeys(f))  # one entry per pair of links / objects
        return CollisionResult(hit, tuple(pairs_out))

    def _touching(self, clearance_mm: float | None = None):
        """f(a, b) -> the objects (:class:`_Obj`, placed) are closer than the clearance (default the
        world's; touching with clearance 0): :func:`~workbench.robot.coherence.touching_test`."""
        return touching_test(self.clearance_mm if clearance_mm is None else float(clearance_mm), self._req, self._dreq)

    def _pair_bounds(self, clearance_mm: float | None = None):
        """f(a, b) -> (touching, distance bounds mm): :func:`~workbench.robot.coherence.bounds_test`."""
        return bounds_test(self.clearance_mm if clearance_mm is None else float(clearance_mm), self._req, self._dreq)

    def interpolate(self, q_a: np.ndarray, q_b: np.ndarray, max_step_mm: float = DEFAULT_MAX_STEP_MM) -> np.ndarray:
        """Joint-space straight line from q_a to q_b, sampled so that no point of any link or tool
        object moves more than ``max_step_mm`` between consecutive samples (measured by forward
        kinematics of every object's box corners; no joint steps more than 5 deg, so a sample
        step's chord is its arc within 0.1 %): (m, nq), both ends included."""
        return self._sample_segments(np.asarray(q_a, float)[None], np.asarray(q_b, float)[None], max_step_mm)[0]

    def _sample_segments(self, A: np.ndarray, B: np.ndarray, max_step_mm: float,
                         frames: list | None = None) -> list[np.ndarray]:  # fmt: skip
        """:meth:`interpolate` of every segment A[i] -> B[i] (m, nq): each refinement of all the
        segments still too coarse in one forward kinematics. ``frames``, when given, receives each
        segment's link frames (m_i, frames, 4, 4) mm."""
        if not max_step_mm > 0:
            raise RobotError("max_step_mm must be > 0")
        step = np.max(np.abs(B - A), axis=1) if len(A) else np.zeros(0)
        n = [max(1, math.ceil(float(d) / math.radians(5.0) - 1e-12)) for d in step]
        parts: list = [None] * len(A)
        links: list = [None] * len(A)
        todo = list(range(len(A)))
        while todo:
            samples = [A[i][None] + np.linspace(0.0, 1.0, n[i] + 1)[:, None] * (B[i] - A[i])[None] for i in todo]
            again = []
            for i, D, travel, F in zip(todo, samples, *self._travel_and_frames(samples), strict=True):
                if travel <= max_step_mm or n[i] > 1_000_000:
                    parts[i], links[i] = D, F
                else:
                    n[i] = math.ceil(n[i] * travel / max_step_mm * 1.02) + 1
                    again.append(i)
            todo = again
        if frames is not None:
            frames[:] = links
        return parts

    def check_motion(self, q_a: np.ndarray, q_b: np.ndarray, max_step_mm: float = DEFAULT_MAX_STEP_MM) -> MotionCheck:
        """Check the joint-space straight motion q_a -> q_b (see :meth:`interpolate`)."""
        return self.check_path(np.stack([np.asarray(q_a, float), np.asarray(q_b, float)]), max_step_mm)

    def check_path(self, Q: np.ndarray, max_step_mm: float = DEFAULT_MAX_STEP_MM) -> MotionCheck:
        """Check a joint path (m, nq), every segment densified by :meth:`interpolate`."""
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        links: list[np.ndarray] = []
        parts = self._sample_segments(Q[:-1], Q[1:], max_step_mm, links)  # Q[0], then each segment without its start
        D = np.concatenate([Q[:1]] + [P[1:] for P in parts])
        F = np.concatenate([links[0][:1] if links else self.robot.frame_poses_many(Q[:1], self._frames)]
                           + [L[1:] for L in links])  # fmt: skip
        S = np.concatenate([np.zeros(1, dtype=int)] + [np.full(len(P) - 1, i) for i, P in enumerate(parts)])
        start, size = 0, 64
        while start < len(D):  # in order, growing chunks: a colliding path stops at its first hit
            res = self._check(F[start : start + size], first_hit=True)
            idx = np.flatnonzero(res.in_collision)
            if len(idx):
                k = start + int(idx[0])
                return MotionCheck(True, k, int(S[k]), res.pairs[int(idx[0])], D, k + 1)
            start, size = start + size, size * 2
        return MotionCheck(False, None, None, (), D, len(D))

    def tool_clear_of_part(self, T_base_flange: np.ndarray) -> np.ndarray:
        """(n,) the tool shapes (scanner housing, bracket, cable) at flange poses ``T_base_flange``
        (n, 4, 4) mm keep the clearance from the part; the arm is not placed (no IK needed). The
        tool rides on the flange, so this holds for every robot configuration of each pose."""
        F = np.asarray(T_base_flange, dtype=float).reshape(-1, 4, 4)
        ok = np.ones(len(F), dtype=bool)
        if self._part_index is None:
            return ok
        part = self._objs[self._part_index]
        tools = [o for o in self._objs if o.name in self.tool_objects]
        touching = self._touching()
        P = part.T_link_geom
        reach = np.linalg.norm(part.half) + max((np.linalg.norm(o.half) + np.linalg.norm(o.T_link_geom[:3, 3])
                                                 for o in tools), default=0.0) + self.clearance_mm  # fmt: skip
        near = np.linalg.norm(F[:, :3, 3] - (P[:3, :3] @ part.centre + P[:3, 3]), axis=1) <= reach
        for k in np.flatnonzero(near):
            for o in tools:
                T = F[k] @ o.T_link_geom
                o.obj.setRotation(np.ascontiguousarray(T[:3, :3]))
                o.obj.setTranslation(np.ascontiguousarray(T[:3, 3] / MM_PER_M))
                if touching(o, part):
                    ok[k] = False
                    break
        return ok

    def tool_in_obstacles(self, T_base_flange: np.ndarray, margin_mm: float = 1.0) -> np.ndarray:
        """(n,) at flange poses ``T_base_flange`` (n, 4, 4) mm some tool shape (scanner housing,
        bracket, cable) is nearer than the clearance less ``margin_mm`` to a static object it is
        checked against (the part, the table, a fixture): the tool rides on the flange, so every
        arm configuration reaching the pose collides (the margin covers the IK's pose error)."""
        F = np.asarray(T_base_flange, dtype=float).reshape(-1, 4, 4)
        out = np.zeros(len(F), dtype=bool)
        limit = self.clearance_mm - margin_mm
        objs = self._objs
        tools = set(self.tool_objects)
        pairs = [(t, s) for a, b in self._pairs for t, s in ((a, b), (b, a))
                 if objs[t].name in tools and objs[s].link is None]  # fmt: skip
        if limit <= 0 or not pairs or not len(F):
            return out
        n, ts, ss = len(F), np.array([t for t, _ in pairs]), np.array([s for _, s in pairs])
        G = F[:, None] @ self._T_local[ts][None]  # (n, pairs, 4, 4): the tool shapes' frames
        S = self._T_local[ss]  # (pairs, 4, 4): the static objects'
        centre = np.einsum("npij,pj->npi", G[..., :3, :3], self._centre[ts]) + G[..., :3, 3]
        c_static = np.einsum("pij,pj->pi", S[:, :3, :3], self._centre[ss]) + S[:, :3, 3]
        shape = (n, len(pairs))
        cand = obb_overlap(centre.reshape(-1, 3), G[..., :3, :3].reshape(-1, 3, 3),
                           np.broadcast_to(self._half[ts] + limit + 1e-6, shape + (3,)).reshape(-1, 3),
                           np.broadcast_to(c_static, shape + (3,)).reshape(-1, 3),
                           np.broadcast_to(S[:, :3, :3], shape + (3, 3)).reshape(-1, 3, 3),
                           np.broadcast_to(self._half[ss], shape + (3,)).reshape(-1, 3)).reshape(shape)  # fmt: skip
        certs = self._tool_certificates.get(limit)
        if certs is None:
            certs = self._tool_certificates[limit] = PairCertificates(ts, ss, self._centre, self._half, limit)
        kk, jj = np.nonzero(cand)
        X = certs.relative_corners(jj, G[kk, jj, :3, :3], G[kk, jj, :3, 3], S[jj, :3, :3], S[jj, :3, 3])
        bounds = self._pair_bounds(limit)
        rot = np.ascontiguousarray(G[..., :3, :3])
        pos = np.ascontiguousarray(G[..., :3, 3] / MM_PER_M)

        def exact(k: int, j: int) -> tuple[bool, float, float]:
            o = objs[ts[j]]
            o.obj.setRotation(rot[k, j])
            o.obj.setTranslation(pos[k, j])
            return bounds(o, objs[ss[j]])

        out[list(certs.run(kk, jj, X, False, exact))] = True
        return out
