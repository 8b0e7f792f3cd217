"""Deterministic machined parts for the planner: plates, pockets, fillets, chamfers, thin walls.

Each builder makes a closed (watertight) solid in millimetres with manifold3d's exact booleans and
returns it as the benchmark parts do: vertices (n, 3) float64 mm and faces (m, 3) int64, the part
resting on z = 0 and centred in x and y. The parts are what a machine shop sends a scanning cell:

===============  ===================================================================  =============
part             features                                                             size (mm)
===============  ===================================================================  =============
plate_holes      5 mm plate, through holes (3 sizes, a bolt circle), stadium slots    355 x 355 x 5
pocket_block     chamfered block, pockets with corner radii, an island, a step        300 x 200 x 60
flanged_bracket  L bracket with inner fillet, rounded and chamfered edges, gussets   260 x 160 x 180
housing          open box with rounded corners, bosses with bores, ribs, lugs        380 x 240 x 90
thin_tray        2.5 mm walls and floor, a divider, a lip flange                     420 x 300 x 40
u_channel        U profile with inner fillets, a row of holes, side slots            500 x 140 x 90
===============  ===================================================================  =============

Circles are cut into chords of at most :data:`CHORD_MM` (at least :data:`MIN_SEGMENTS` per circle),
so the facet counts are a few thousand; :func:`housing` takes a finer chord for a dense variant.

May import: numpy and manifold3d only (a part generator, like :mod:`workbench.benchparts`); the
catalogue (:mod:`workbench.catalog`) registers :data:`MACHINED_PARTS`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import manifold3d as mf
import numpy as np

Mesh = tuple[np.ndarray, np.ndarray]

#: Longest chord (mm) of a circle or fillet arc, and the fewest segments of a full circle.
CHORD_MM = 1.0
MIN_SEGMENTS = 16


def _segments(radius_mm: float, chord_mm: float = CHORD_MM) -> int:
    """Segments of a full circle of ``radius_mm`` so no chord exceeds ``chord_mm`` (a multiple of 4)."""
    n = max(MIN_SEGMENTS, math.ceil(2 * math.pi * radius_mm / chord_mm))
    return int(4 * math.ceil(n / 4))


# ------------------------------------------------------------------------------------- 2-D profiles


def _rounded_polygon(
    corners: Sequence[Sequence[float]], round_mm: Sequence[float], chord_mm: float = CHORD_MM
) -> np.ndarray:
    """(k, 2) counter-clockwise contour of the polygon ``corners`` (c, 2) with each corner dressed.

    ``round_mm[i]`` > 0 rounds corner i with a fillet of that radius, < 0 cuts a 45-degree-style
    chamfer of leg ``-round_mm[i]`` (equal legs along both edges), 0 leaves it sharp.
    """
    p = np.asarray(corners, dtype=np.float64)
    q = np.roll(p, -1, axis=0)
    if (p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]).sum() < 0:  # clockwise: reverse, keep the radii paired
        p = p[::-1]
        round_mm = list(round_mm)[::-1]
    out: list[np.ndarray] = []
    n = len(p)
    for i in range(n):
        corner, r = p[i], float(round_mm[i])
        u = p[i - 1] - corner
        v = p[(i + 1) % n] - corner
        u, v = u / np.linalg.norm(u), v / np.linalg.norm(v)
        if r == 0:
            out.append(corner[None])
        elif r < 0:
            out.append(np.stack([corner + u * -r, corner + v * -r]))
        else:
            half = 0.5 * math.acos(float(np.clip(u @ v, -1.0, 1.0)))
            tangent = r / math.tan(half)
            bisector = (u + v) / np.linalg.norm(u + v)
            centre = corner + bisector * (r / math.sin(half))
            a, b = corner + u * tangent - centre, corner + v * tangent - centre
            a0, a1 = math.atan2(a[1], a[0]), math.atan2(b[1], b[0])
            sweep = (a1 - a0 + math.pi) % (2 * math.pi) - math.pi  # the short way round
            k = max(2, math.ceil(abs(sweep) * r / chord_mm))
            t = a0 + sweep * np.linspace(0.0, 1.0, k + 1)
            out.append(centre + r * np.stack([np.cos(t), np.sin(t)], axis=1))
    return np.concatenate(out)


def _rounded_rect(
    length_x: float, length_y: float, radius: float, chord_mm: float = CHORD_MM
) -> mf.CrossSection:
    """Rectangle centred on the origin with all four corners rounded by ``radius`` (mm)."""
    hx, hy = length_x / 2, length_y / 2
    corners = [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]
    return mf.CrossSection(_rounded_polygon(corners, [radius] * 4, chord_mm))


def _slot(length: float, width: float, angle_deg: float = 0.0) -> mf.CrossSection:
    """Stadium slot centred on the origin: ``length`` end to end, ``width`` across, along +x turned."""
    r = width / 2
    contour = _rounded_polygon(
        [(-length / 2, -r), (length / 2, -r), (length / 2, r), (-length / 2, r)], [r * 0.999] * 4
    )
    return mf.CrossSection(contour).rotate(angle_deg)


def _profile_solid(contour: np.ndarray, length: float, axis: str) -> mf.Manifold:
    """Extrude the (k, 2) ``contour`` by ``length`` along ``axis``; the contour's (u, v) map as below.

    axis "z": (u, v) -> (x, y); axis "x": (u, v) -> (y, z), extruded over x in [0, length].
    """
    solid = mf.Manifold.extrude(mf.CrossSection(contour), length)
    if axis == "z":
        return solid
    if axis == "x":  # (x, y, z) -> (z, x, y): rotate the extrusion axis onto +x
        return solid.transform(np.array([[0.0, 0, 1, 0], [1, 0, 0, 0], [0, 1, 0, 0]]))
    raise ValueError(f"axis must be 'x' or 'z', got {axis!r}")


def _prism(section: mf.CrossSection, z0: float, z1: float) -> mf.Manifold:
    """Extrude the plan-view ``section`` from height ``z0`` to ``z1`` (mm)."""
    return mf.Manifold.extrude(section, z1 - z0).translate((0.0, 0.0, z0))


def _cylinder(
    x: float, y: float, radius: float, z0: float, z1: float, chord_mm: float = CHORD_MM
) -> mf.Manifold:
    """Vertical cylinder at (x, y) from ``z0`` to ``z1``."""
    return mf.Manifold.cylinder(z1 - z0, radius, quality=_segments(radius, chord_mm)).translate((x, y, z0))


def _union(solids: Sequence[mf.Manifold]) -> mf.Manifold:
    return mf.Manifold.batch_boolean(list(solids), mf.OpType.Add)


def _to_mesh(solid: mf.Manifold) -> Mesh:
    """Vertices (n, 3) float64 mm and faces (m, 3) int64 of ``solid``, centred in x, y on z = 0."""
    if solid.status() != mf.Error.NoError or solid.is_empty():
        raise RuntimeError(f"machined part construction failed: {solid.status()}")
    mesh = solid.to_mesh64()
    vertices = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
    faces = np.asarray(mesh.tri_verts, dtype=np.int64)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    vertices = vertices - np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    return np.ascontiguousarray(vertices), np.ascontiguousarray(faces)


# ------------------------------------------------------------------------------------------ parts


def plate_holes() -> Mesh:
    """A 355 x 355 x 5 mm plate with rounded corners, through holes of three sizes and slots."""
    side, thick = 355.0, 5.0
    plate = _prism(_rounded_rect(side, side, 12.0), 0.0, thick)
    cuts = [_cylinder(0.0, 0.0, 40.0, -1, thick + 1)]  # central bore
    for k in range(8):  # bolt circle
        a = 2 * math.pi * k / 8
        cuts.append(_cylinder(90 * math.cos(a), 90 * math.sin(a), 5.5, -1, thick + 1))
    for sx in (-1, 1):
        for sy in (-1, 1):
            cuts.append(_cylinder(sx * 155.0, sy * 155.0, 7.0, -1, thick + 1))  # mounting holes
    for i in range(9):  # a row of small holes along one edge
        cuts.append(_cylinder(-120.0 + 30.0 * i, -150.0, 3.0, -1, thick + 1))
    for x, y, angle in ((0.0, 140.0, 0.0), (140.0, 0.0, 90.0), (-140.0, 0.0, 90.0), (95.0, 95.0, 45.0)):
        cuts.append(_prism(_slot(70.0, 14.0, angle).translate((x, y)), -1, thick + 1))
    return _to_mesh(plate - _union(cuts))


def pocket_block() -> Mesh:
    """A 300 x 200 x 60 mm block with chamfered top edges, pockets, an island, a step and holes."""
    lx, ly, lz, chamfer = 300.0, 200.0, 60.0, 3.0
    block = mf.Manifold.batch_hull(
        [
            mf.Manifold.cube((lx, ly, lz - chamfer)),
            mf.Manifold.cube((lx - 2 * chamfer, ly - 2 * chamfer, lz)).translate((chamfer, chamfer, 0.0)),
        ]
    ).translate((-lx / 2, -ly / 2, 0.0))
    cuts = [
        _prism(_rounded_rect(110.0, 80.0, 10.0).translate((-70.0, 30.0)), lz - 25.0, lz + 1),  # deep pocket
        _prism(
            _rounded_rect(90.0, 90.0, 8.0).translate((70.0, 30.0)), lz - 15.0, lz + 1
        ),  # pocket with island
        _prism(_rounded_rect(200.0, 40.0, 6.0).translate((0.0, -60.0)), lz - 8.0, lz + 1),  # shallow step
        _prism(
            _rounded_rect(120.0, 20.0, 4.0).translate((0.0, -60.0)), lz - 20.0, lz + 1
        ),  # groove in the step
    ]
    for sx in (-1, 1):
        for sy in (-1, 1):
            cuts.append(_cylinder(sx * 130.0, sy * 80.0, 7.0, -1, lz + 1))  # through holes
            cuts.append(_cylinder(sx * 130.0, sy * 80.0, 11.0, lz - 8.0, lz + 1))  # counterbores
    island = _cylinder(70.0, 30.0, 18.0, lz - 15.0, lz - 4.0)
    return _to_mesh(block - _union(cuts) + island)


def flanged_bracket() -> Mesh:
    """An L bracket 260 mm long: base and web with an inner fillet, dressed edges, two gussets, holes."""
    length, base, height, t = 260.0, 160.0, 180.0, 14.0
    # L profile in (y, z): corners counter-clockwise from the heel
    corners = [(0.0, 0.0), (base, 0.0), (base, t), (t, t), (t, height), (0.0, height)]
    dress = [6.0, -3.0, -3.0, 12.0, -3.0, -3.0]  # heel rounded, ends chamfered, inner fillet r 12
    bracket = _profile_solid(_rounded_polygon(corners, dress), length, "x")
    gusset_corners = [(t - 1.0, t - 1.0), (t + 110.0, t - 1.0), (t - 1.0, t + 120.0)]
    gusset_profile = _rounded_polygon(gusset_corners, [0.0, -4.0, -4.0])
    gussets = [_profile_solid(gusset_profile, 12.0, "x").translate((x, 0.0, 0.0)) for x in (40.0, 208.0)]
    cuts = []
    for x in (25.0, 100.0, 160.0, 235.0):  # base holes (vertical)
        cuts.append(_cylinder(x, 110.0, 7.0, -1, t + 1))
    web_hole = mf.Manifold.cylinder(t + 2, 9.0, quality=_segments(9.0))
    for x, z in ((90.0, 120.0), (170.0, 120.0), (130.0, 70.0)):  # web holes (along y)
        cuts.append(web_hole.rotate((-90.0, 0.0, 0.0)).translate((x, -1.0, z)))
    cuts.append(_prism(_slot(60.0, 16.0).translate((130.0, 60.0)), -1, t + 1))  # adjustment slot in the base
    return _to_mesh(_union([bracket, *gussets]) - _union(cuts))


def housing(chord_mm: float = CHORD_MM) -> Mesh:
    """An open housing 380 x 240 x 90 mm (with its lugs): rounded box, 6 mm walls, bosses with bores, ribs, lugs.

    ``chord_mm`` sets the tessellation of every round (smaller: more facets, the same shape).
    """
    lx, ly, lz, wall, floor = 320.0, 240.0, 90.0, 6.0, 8.0
    outer = _prism(_rounded_rect(lx, ly, 20.0, chord_mm), 0.0, lz)
    cavity = _prism(_rounded_rect(lx - 2 * wall, ly - 2 * wall, 20.0 - wall, chord_mm), floor, lz + 1)
    shell = outer - cavity
    adds = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            x, y = sx * (lx / 2 - 24.0), sy * (ly / 2 - 24.0)
            adds.append(_cylinder(x, y, 12.0, floor - 1, lz - 10.0, chord_mm))  # boss
    for y in (-40.0, 40.0):  # ribs along x, between the bosses
        adds.append(
            mf.Manifold.cube((lx - 2 * wall - 2, 4.0, 30.0)).translate(
                (-(lx - 2 * wall - 2) / 2, y - 2, floor - 1)
            )
        )
    adds.append(
        mf.Manifold.cube((4.0, ly - 2 * wall - 2, 30.0)).translate(
            (-2.0, -(ly - 2 * wall - 2) / 2, floor - 1)
        )
    )
    for sx in (-1, 1):  # mounting lugs on the short sides
        lug = _prism(
            _rounded_rect(40.0, 60.0, 10.0, chord_mm).translate((sx * (lx / 2 + 10.0), 0.0)), 0.0, 12.0
        )
        adds.append(lug)
    body = _union([shell, *adds])
    cuts = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            cuts.append(
                _cylinder(sx * (lx / 2 - 24.0), sy * (ly / 2 - 24.0), 4.0, lz - 60.0, lz, chord_mm)
            )  # bores
        cuts.append(_cylinder(sx * (lx / 2 + 14.0), 0.0, 7.0, -1, 13.0, chord_mm))  # lug holes
    return _to_mesh(body - _union(cuts))


def thin_tray() -> Mesh:
    """A thin-walled tray 420 x 300 x 40 mm: 2.5 mm walls and floor, a divider, an outward lip."""
    lx, ly, lz, wall = 400.0, 280.0, 40.0, 2.5
    outer = _prism(_rounded_rect(lx, ly, 15.0), 0.0, lz)
    cavity = _prism(_rounded_rect(lx - 2 * wall, ly - 2 * wall, 15.0 - wall), wall, lz + 1)
    lip = _prism(_rounded_rect(lx + 20.0, ly + 20.0, 25.0), lz - wall, lz) - _prism(
        _rounded_rect(lx - 2, ly - 2, 14.0), lz - wall - 1, lz + 1
    )
    divider = mf.Manifold.cube((wall, ly - 2 * wall + 0.2, lz - 10.0 - wall)).translate(
        (-wall / 2, -(ly - 2 * wall + 0.2) / 2, wall - 0.1)
    )
    return _to_mesh(_union([outer - cavity, lip, divider]))


def u_channel() -> Mesh:
    """A U-channel 500 mm long, 140 wide, 90 high: 8 mm walls, 10 mm base, inner fillets, holes, slots."""
    length, width, height, wall, base = 500.0, 140.0, 90.0, 8.0, 10.0
    corners = [
        (0.0, 0.0),
        (width, 0.0),
        (width, height),
        (width - wall, height),
        (width - wall, base),
        (wall, base),
        (wall, height),
        (0.0, height),
    ]
    dress = [5.0, 5.0, -1.5, -1.5, 8.0, 8.0, -1.5, -1.5]
    channel = _profile_solid(_rounded_polygon(corners, dress), length, "x")
    cuts = [_cylinder(50.0 + 100.0 * i, width / 2, 6.0, -1, base + 1) for i in range(5)]
    side_slot = _prism(_slot(80.0, 20.0), 0.0, width + 2).rotate((-90.0, 0.0, 0.0))
    for x in (125.0, 375.0):
        cuts.append(side_slot.translate((x, -1.0, 50.0)))
    return _to_mesh(channel - _union(cuts))


#: The machined-parts suite: name -> builder returning (vertices (n, 3) mm, faces (m, 3)).
MACHINED_PARTS: dict[str, Callable[[], Mesh]] = {
    "plate_holes": plate_holes,
    "pocket_block": pocket_block,
    "flanged_bracket": flanged_bracket,
    "housing": housing,
    "thin_tray": thin_tray,
    "u_channel": u_channel,
}

#: Chord (mm) that makes :func:`housing` a dense variant of about 84,000 facets (the scaling case).
DENSE_HOUSING_CHORD_MM = 0.038


def dense_housing() -> Mesh:
    """The housing tessellated finely (about 84k facets): the large machined part of the timings."""
    return housing(DENSE_HOUSING_CHORD_MM)
