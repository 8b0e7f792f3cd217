"""What the browser draws for a plan, as plain numpy arrays (no viser here, so it is testable).

Nothing in this module plans anything: it reads a :class:`~workbench.plan.pipeline.Plan` and turns
its frozen results into batched display primitives (one array per scene node: line segments
(N, 2, 3), point clouds (N, 3), coloured triangles (F, 3, 3)) plus display-only decorations
(arrowheads, dashes, the laser fan); the animation timelines are in :mod:`workbench.ui.timeline`. Everything is in millimetres in the
part frame (+Z up).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.frames import matrix_from_quat_wxyz, quat_wxyz_from_matrix, scanner_rotation, unit
from workbench.plan.path import KINDS
from workbench.plan.pipeline import Plan
from workbench.ui.session import COLOUR_MODES

#: A fixed, distinguishable palette (Tableau 10 without its grey, then the light variants).
PALETTE: tuple[tuple[int, int, int], ...] = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (188, 189, 34),
    (23, 190, 207),
    (174, 199, 232),
    (255, 187, 120),
    (152, 223, 138),
    (255, 152, 150),
    (197, 176, 213),
)
EXCLUDED_GREY = (150, 150, 150)
MOVE_COLOUR = (170, 170, 185)  # light: moves recede behind the scan lines
VIEWPOINT_COLOUR = (40, 40, 40)  # legend swatch: markers are a dark shade of their line's colour
LASER_COLOUR = (255, 30, 30)
WINDOW_COLOUR = (255, 150, 150)
HIGHLIGHT_COLOUR = (255, 215, 0)

#: Above this many facets the part is drawn with its own (unrefined) facets, labelled by majority.
DISPLAY_FACET_LIMIT = 300_000
#: At most this many viewpoint markers are sent; beyond it every k-th viewpoint is shown.
DISPLAY_VIEWPOINT_LIMIT = 100_000
#: Display-only speed of approach/retract/transit moves for the animation (the robot stage will
#: give real timing): mm/s.
TRANSIT_SPEED_MM_S = 250.0
#: Face-type mode: the roles of ``workbench.cad.faces.classify_faces`` drawn over the type colours.
HOLE_WALL_COLOUR = (120, 0, 30)  # dark crimson: a hole wall the fan cannot see to its bottom
BLEND_COLOUR = (0, 200, 200)  # teal: a fillet, round or conical chamfer
KIND_SCAN = KINDS.index("scan")


def ordinal(n: int) -> str:
    """1st, 2nd, 3rd, 4th, ..., 11th, 12th, 13th, 21st."""
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"


def palette_colour(index: int) -> tuple[int, int, int]:
    """The palette's RGB colour of ``index`` (the palette repeats)."""
    return PALETTE[index % len(PALETTE)]


def palette_array(indices: np.ndarray) -> np.ndarray:
    """(n, 3) uint8 colours for integer ids; negative ids are excluded (grey)."""
    indices = np.asarray(indices, dtype=np.int64)
    table = np.array(PALETTE, dtype=np.uint8)
    out = table[np.mod(indices, len(PALETTE))]
    out[indices < 0] = EXCLUDED_GREY
    return out


def hex_colour(rgb: tuple[int, int, int] | np.ndarray) -> str:
    """``#rrggbb`` of an RGB triple (0..255)."""
    r, g, b = (int(c) for c in rgb)
    return f"#{r:02x}{g:02x}{b:02x}"


def srgb_to_linear_u8(colours: np.ndarray) -> np.ndarray:
    """sRGB colours (uint8) as linear values (uint8): glTF vertex colours are linear, so a mesh
    sent through GLB shows the palette's colours only after this (three.js re-encodes to sRGB)."""
    c = np.asarray(colours, dtype=float) / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return np.round(lin * 255.0).astype(np.uint8)


def darker(colours: np.ndarray, factor: float = 0.7) -> np.ndarray:
    """RGB colours (n, 3) uint8 scaled by ``factor``."""
    return (np.asarray(colours, dtype=float) * factor).astype(np.uint8)


# ------------------------------------------------------------------------------------------ part mesh


@dataclass(frozen=True)
class ColouredMesh:
    """Triangles (F, 3, 3) mm with one colour (F, 3) uint8 each, and the legend rows."""

    triangles: np.ndarray
    colours: np.ndarray
    legend: tuple[tuple[str, tuple[int, int, int]], ...]
    note: str = ""


def layer_colour_ids(plan: Plan) -> np.ndarray:
    """Palette id of each layer (its index in the plan's layer tuple)."""
    return np.arange(len(plan.layers.layers))


#: Colour and legend words of each reason the ``views`` planner gives for surface no kept line
#: measures (``views_report.Unscanned.reason``): drawn over the region colours.
UNSCANNED_COLOURS: dict[str, tuple[tuple[int, int, int], str]] = {
    "occluded": ((40, 40, 40), "not scannable: no admissible view sees it (occluded within theta_T)"),
    "housing": ((110, 0, 0), "not scannable: seen only where the scanner's tool meets the part"),
    "left_out": ((0, 0, 128), "left out: visible, the target met without it"),
}


def _with_unscanned(plan: Plan, colours: np.ndarray, legend: tuple) -> tuple[np.ndarray, tuple]:
    """``colours`` (F, 3) of the refined facets with the ``views`` planner's unscanned features in
    their reason's colour, and their legend rows first (other planners: unchanged)."""
    completion = getattr(plan, "completion", None)
    if completion is None or not completion.unscanned:
        return colours, legend
    colours = colours.copy()
    for u in completion.unscanned:
        colours[u.facets] = UNSCANNED_COLOURS[u.reason][0]
    reasons = dict.fromkeys(u.reason for u in completion.unscanned)
    return colours, tuple((UNSCANNED_COLOURS[r][1], UNSCANNED_COLOURS[r][0]) for r in reasons) + legend


def coloured_mesh(plan: Plan, colour_by: str = "region") -> ColouredMesh:
    """The part coloured by region (refined facets), by depth layer (layer pieces), excluded grey,
    or by B-rep face type (``face_type_mesh``; by region for a part without B-rep faces)."""
    if colour_by not in COLOUR_MODES:
        raise ValueError(f"colour_by must be one of {COLOUR_MODES}, got {colour_by!r}")
    if colour_by == "face":
        if plan.part.brep is not None:
            return face_type_mesh(plan)
        colour_by = "region"
    mesh, seg = plan.mesh, plan.segmentation
    layers = plan.layers.layers
    note = ""
    if colour_by == "region":
        legend = tuple((f"region {r}", palette_colour(r)) for r in range(seg.region_count))
        facet_id = np.asarray(seg.label)
    else:
        legend = tuple(
            (f"layer {k}: region {layer.region}, depth layer {layer.index}", palette_colour(k))
            for k, layer in enumerate(layers)
        )
        pieces = sum(len(layer.triangles) for layer in layers)
        excluded = np.flatnonzero(seg.label < 0)
        if pieces + len(excluded) <= DISPLAY_FACET_LIMIT:
            tris = [layer.triangles for layer in layers] + [mesh.triangles[excluded]]
            ids = [np.full(len(layer.triangles), k) for k, layer in enumerate(layers)] + [
                np.full(len(excluded), -1)
            ]
            return ColouredMesh(np.concatenate(tris), palette_array(np.concatenate(ids)), legend)
        facet_id = np.full(mesh.facet_count, -1, dtype=np.int64)
        for k, layer in enumerate(layers):
            facet_id[layer.parent] = k
    colours, legend = _with_unscanned(plan, palette_array(facet_id), legend)
    if mesh.facet_count <= DISPLAY_FACET_LIMIT:
        return ColouredMesh(mesh.triangles, colours, legend)
    # Too many refined facets to send: colour the part's own facets by one refined child each.
    part = plan.part
    first_child = np.full(part.facet_count, -1, dtype=np.int64)
    order = np.arange(len(mesh.parent))[::-1]
    first_child[mesh.parent[order]] = order
    part_colours = np.where((first_child >= 0)[:, None], colours[np.maximum(first_child, 0)], EXCLUDED_GREY)
    note = f"drawn with the part's {part.facet_count:,} facets (the refined mesh has {mesh.facet_count:,})"
    return ColouredMesh(part.vertices[part.faces], part_colours.astype(np.uint8), legend, note)


def _faces(n: int, kind: str = "") -> str:
    """'1 face', '3 faces', '1 cylinder face'."""
    return f"{int(n)} {kind + ' ' if kind else ''}face{'' if int(n) == 1 else 's'}"


def face_type_mesh(plan: Plan) -> ColouredMesh:
    """The part's own triangles by their B-rep face's type (``cad.brep.FACE_TYPE_RGB``), hole walls
    and blends (``cad.faces.classify_faces`` under the plan's parameters) in their own colours;
    legend rows for the types and roles present, with face counts. Needs ``plan.part.brep``."""
    from workbench.cad.faces import (
        BLEND,
        FACE_TYPE_RGB,
        FACE_TYPES,
        HOLE_WALL,
        FaceRules,
        classify_faces,
        face_geometry,
        face_type_colours,
    )

    part = plan.part
    brep = part.brep
    if brep is None:
        raise ValueError(f"{part.name} has no B-rep faces (read from a mesh file): colour it by region")
    role = classify_faces(face_geometry(part.vertices, part.faces, brep), brep, FaceRules.from_params(plan.params))
    colours = face_type_colours(part).copy()
    triangle_role = role[np.asarray(brep.face_id)]
    colours[triangle_role == HOLE_WALL] = HOLE_WALL_COLOUR
    colours[triangle_role == BLEND] = BLEND_COLOUR
    used = np.unique(np.asarray(brep.face_id))  # faces that kept triangles through cleaning
    types, roles = np.asarray(brep.types)[used], role[used]
    marked = (roles == HOLE_WALL) | (roles == BLEND)
    legend = [(f"{FACE_TYPES[t]} ({_faces(n)})", tuple(int(c) for c in FACE_TYPE_RGB[t]))
              for t, n in zip(*np.unique(types[~marked], return_counts=True), strict=True)]  # fmt: skip
    for code, colour, what in ((HOLE_WALL, HOLE_WALL_COLOUR, "hole wall: too deep to see to its bottom"),
                               (BLEND, BLEND_COLOUR, "blend: fillet, round or chamfer")):  # fmt: skip
        n = int(np.count_nonzero(roles == code))
        if n:
            kinds = ", ".join(sorted({FACE_TYPES[t] for t in types[roles == code]}))
            legend.append((f"{what} ({_faces(n, kinds)})", colour))
    return ColouredMesh(part.vertices[part.faces], colours, tuple(legend))


# ------------------------------------------------------------------------------------------ axes, rectangles


@dataclass(frozen=True)
class Arrows:
    """Region axes: shafts (R, 2, 3), colours (R, 3), cone bases (R, 3), cone wxyz (R, 4), sizes."""

    shafts: np.ndarray
    colours: np.ndarray
    tips: np.ndarray
    wxyz: np.ndarray
    length_mm: float
    cone_radius_mm: float
    cone_height_mm: float


def region_axes(plan: Plan) -> Arrows:
    """An arrow per region from its area-weighted centroid along its scanner axis (outward normal)."""
    mesh, seg = plan.mesh, plan.segmentation
    extent = float(np.max(plan.part.extents_mm)) if plan.part.facet_count else 100.0
    length = float(np.clip(0.25 * extent, 40.0, 400.0))
    centroids = mesh.triangles.mean(axis=1)
    r = seg.region_count
    starts = np.zeros((r, 3))
    for k in range(r):
        facets = seg.facets_of(k)
        w = mesh.areas[facets]
        starts[k] = (centroids[facets] * w[:, None]).sum(axis=0) / max(float(w.sum()), 1e-12)
    axes = np.asarray(seg.axes, dtype=float).reshape(-1, 3)
    ends = starts + length * axes
    helper = np.where(np.abs(axes[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    rotations = np.array([scanner_rotation(a, h) for a, h in zip(axes, helper, strict=True)]).reshape(-1, 3, 3)
    wxyz = quat_wxyz_from_matrix(rotations) if r else np.zeros((0, 4))
    return Arrows(
        shafts=np.stack([starts, ends], axis=1),
        colours=darker(palette_array(np.arange(r)), 0.8),
        tips=ends,
        wxyz=wxyz,
        length_mm=length,
        cone_radius_mm=0.07 * length,
        cone_height_mm=0.2 * length,
    )


def rectangle_outlines(plan: Plan, colour_by: str = "region") -> tuple[np.ndarray, np.ndarray]:
    """Each layer's bounding rectangle on its projection plane: segments (4L, 2, 3), colours (4L, 3)."""
    if not plan.frames:
        return np.zeros((0, 2, 3)), np.zeros((0, 3), dtype=np.uint8)
    corners = np.array([f.corners_mm for f in plan.frames])  # (L, 4, 3)
    segs = np.stack([corners, np.roll(corners, -1, axis=1)], axis=2).reshape(-1, 2, 3)
    ids = _layer_ids(plan, colour_by)
    return segs, darker(palette_array(np.repeat(ids, 4)), 0.85)


def _layer_ids(plan: Plan, colour_by: str) -> np.ndarray:
    if colour_by == "layer":
        return layer_colour_ids(plan)
    return np.array([layer.region for layer in plan.layers.layers], dtype=np.int64)


# ------------------------------------------------------------------------------------------ path


def scanning_mask(plan: Plan) -> np.ndarray:
    """(P-1,) True where segment i -> i+1 of the path is a scan (same layer, same line, both scan)."""
    p = plan.path
    return (p.kind[1:] == KIND_SCAN) & (p.kind[:-1] == KIND_SCAN) & (p.line[1:] == p.line[:-1]) & (
        p.layer[1:] == p.layer[:-1]
    )


@dataclass(frozen=True)
class ScanLines:
    """Scan runs merged into straight pieces.

    segments: (S, 2, 3) mm; start_index: (S,) path index of each piece's first pose;
    run: (S,) which scan run (consecutive scan poses of one line) each piece belongs to;
    run_start, run_end: (n_runs,) first and last path index of each run.
    """

    segments: np.ndarray
    start_index: np.ndarray
    run: np.ndarray
    run_start: np.ndarray
    run_end: np.ndarray


def scan_lines(plan: Plan, turn_tol_deg: float = 0.5) -> ScanLines:
    """The scan runs of the path as polylines, collinear viewpoints merged (a line is one segment)."""
    pos = np.asarray(plan.path.positions, dtype=float)
    n = len(pos)
    if n < 2:
        e = np.zeros(0, dtype=np.int64)
        return ScanLines(np.zeros((0, 2, 3)), e, e, e, e)
    s = scanning_mask(plan)
    d = unit(np.diff(pos, axis=0))
    before = np.concatenate([[False], s])  # segment into vertex i is a scan
    after = np.concatenate([s, [False]])  # segment out of vertex i is a scan
    turn = np.zeros(n, dtype=bool)
    cos_tol = np.cos(np.radians(turn_tol_deg))
    turn[1:-1] = before[1:-1] & after[1:-1] & (np.sum(d[:-1] * d[1:], axis=1) < cos_tol)
    keep = (after & ~before) | (before & ~after) | turn
    kept = np.flatnonzero(keep)
    starts = kept[:-1][after[kept[:-1]]]
    ends = kept[1:][after[kept[:-1]]]
    run_start = np.flatnonzero(after & ~before)
    run_end = np.flatnonzero(before & ~after)
    run = np.searchsorted(run_start, starts, side="right") - 1
    return ScanLines(
        segments=np.stack([pos[starts], pos[ends]], axis=1),
        start_index=starts,
        run=run,
        run_start=run_start,
        run_end=run_end,
    )


def scan_line_colours(plan: Plan, lines: ScanLines, colour_by: str = "region") -> np.ndarray:
    """The colour (n, 3) uint8 of each scan piece: its layer's or region's, darkened."""
    ids = _layer_ids(plan, colour_by)[np.asarray(plan.path.layer)[lines.start_index]]
    return darker(palette_array(ids), 0.75)


def direction_marks(plan: Plan, lines: ScanLines, colours: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Small arrowheads (two segments each) along each scan piece, pointing the way it is run.

    The wings spread along the scanner's X axis (the laser line), so they face a viewer above the
    scanner. One mark per 300 mm of line, 1 to 5 a piece.
    """
    segs = lines.segments
    if len(segs) == 0:
        return np.zeros((0, 2, 3)), np.zeros((0, 3), dtype=np.uint8)
    vec = segs[:, 1] - segs[:, 0]
    length = np.linalg.norm(vec, axis=1)
    direction = unit(vec)
    x_axis = matrix_from_quat_wxyz(np.asarray(plan.path.quat_wxyz)[lines.start_index])[:, :, 0]
    size = float(np.clip(0.2 * plan.params.scan_width_mm, 6.0, 40.0))
    count = np.clip(np.round(length / 300.0), 1, 5).astype(np.int64)
    piece = np.repeat(np.arange(len(segs)), count)
    k = np.arange(len(piece)) - np.repeat(np.cumsum(count) - count, count)
    frac = (k + 0.5) / count[piece]
    tip = segs[piece, 0] + (frac * length[piece])[:, None] * direction[piece] + 0.5 * size * direction[piece]
    back = tip - size * direction[piece]
    half = 0.5 * size * x_axis[piece]
    wings = np.concatenate([np.stack([back + half, tip], 1), np.stack([back - half, tip], 1)])
    return wings, np.concatenate([colours[piece], colours[piece]])


def viewpoint_markers(plan: Plan, limit: int = DISPLAY_VIEWPOINT_LIMIT) -> tuple[np.ndarray, int]:
    """Scanner origins of the scan poses (path order), every ``stride``-th above the limit."""
    pos = np.asarray(plan.path.positions)[np.asarray(plan.path.kind) == KIND_SCAN]
    stride = max(1, int(np.ceil(len(pos) / limit))) if limit > 0 else 1
    return pos[::stride], stride


def viewpoint_colours(plan: Plan, stride: int = 1, colour_by: str = "region") -> np.ndarray:
    """Viewpoint marker colours (V', 3): a dark shade of their line's colour."""
    layer = np.asarray(plan.path.layer)[np.asarray(plan.path.kind) == KIND_SCAN][::stride]
    return darker(palette_array(_layer_ids(plan, colour_by)[layer]), 0.45)


def move_dashes(plan: Plan, dash_mm: float = 12.0, gap_mm: float = 8.0, limit: int = 60_000) -> np.ndarray:
    """Approach, retract, transit and line-to-line moves as dashed segments (D, 2, 3)."""
    pos = np.asarray(plan.path.positions, dtype=float)
    if len(pos) < 2:
        return np.zeros((0, 2, 3))
    moving = ~scanning_mask(plan)
    a, b = pos[:-1][moving], pos[1:][moving]
    length = np.linalg.norm(b - a, axis=1)
    keep = length > 1e-9
    a, b, length = a[keep], b[keep], length[keep]
    period = dash_mm + gap_mm
    total = float(np.sum(np.maximum(1.0, np.floor(length / period))))
    if total > limit:  # longer dashes rather than too many segments
        period *= total / limit
        dash_mm *= total / limit
    count = np.maximum(1, np.floor(length / period)).astype(np.int64)
    seg = np.repeat(np.arange(len(a)), count)
    k = np.arange(len(seg)) - np.repeat(np.cumsum(count) - count, count)
    t0 = k / count[seg]
    fraction = np.where(length[seg] < period, 1.0, dash_mm / period)  # short moves are drawn solid
    t1 = t0 + fraction / count[seg]
    d = (b - a)[seg]
    return np.stack([a[seg] + t0[:, None] * d, a[seg] + t1[:, None] * d], axis=1)


def laser_fan(scan_width_mm: float, standoff_mm: float, depth_of_field_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """The laser fan in the scanner frame (origin at the source, +Z along the laser, +X the line).

    Segments (7, 2, 3) and colours (7, 3): the two fan edges from the origin to the line ends at
    z = H, the line (w wide at H), then pale: the measuring window's near and far lines at
    H -/+ h/2 and the fan's continuation from H to the far line.
    """
    w2, h = 0.5 * scan_width_mm, standoff_mm
    near, far = standoff_mm - 0.5 * depth_of_field_mm, standoff_mm + 0.5 * depth_of_field_mm
    o = np.zeros(3)
    left, right = np.array([-w2, 0.0, h]), np.array([w2, 0.0, h])
    near_l, near_r = left * near / h, right * near / h
    far_l, far_r = left * far / h, right * far / h
    segs = np.array(
        [[o, left], [o, right], [left, right], [near_l, near_r], [far_l, far_r], [left, far_l], [right, far_r]],
        dtype=float,
    )
    colours = np.array([LASER_COLOUR] * 3 + [WINDOW_COLOUR] * 4, dtype=np.uint8)
    return segs, colours


# ------------------------------------------------------------------------------------------ robot


PROBLEM_COLOUR = (255, 0, 255)  # magenta: apart from the red laser fan


def region_boundary(plan: Plan, region: int) -> np.ndarray:
    """The outline of one region on the refined mesh: its edges used by one of its facets only,
    as segments (E, 2, 3) mm (for highlighting the current region)."""
    seg, mesh = plan.segmentation, plan.mesh
    if not 0 <= region < seg.region_count:
        return np.zeros((0, 2, 3))
    faces = np.asarray(mesh.faces)[seg.facets_of(region)]
    if len(faces) == 0:
        return np.zeros((0, 2, 3))
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1).astype(np.int64)
    n = int(edges.max()) + 1
    keys, count = np.unique(edges[:, 0] * n + edges[:, 1], return_counts=True)  # 1-D: much faster than axis=0
    single = keys[count == 1]
    outline = np.stack([single // n, single % n], axis=1)
    return np.asarray(mesh.vertices, dtype=float)[outline]


def problem_rows(program) -> np.ndarray:
    """Program rows that are unreachable, in collision, or reached by a colliding move."""
    return np.flatnonzero(~program.reachable | program.in_collision | program.motion_collision)


def problem_marks(program, size_mm: float = 10.0, limit: int = 30_000, elsewhere: frozenset = frozenset()) -> np.ndarray:
    """Red marks of the problem poses in the part frame: a 3-D cross at each (every k-th above
    ``limit``) and a segment between neighbouring problem poses of one scan line. (S, 2, 3) mm.

    ``elsewhere``: (layer, line) of the scan lines another set-up runs; their poses (and the moves of
    a layer that has such a line) are no problem of this set-up and are not marked."""
    rows = problem_rows(program)
    if elsewhere and len(rows):
        keys = np.array(sorted(elsewhere), dtype=np.int64).reshape(-1, 2)
        layer, line = np.asarray(program.layer)[rows], np.asarray(program.line)[rows]
        done = np.isin(layer * (1 << 32) + line, keys[:, 0] * (1 << 32) + keys[:, 1])
        done |= (line < 0) & np.isin(layer, keys[:, 0])  # approach, retract, transit rows of such a layer
        rows = rows[~done]
    if len(rows) == 0:
        return np.zeros((0, 2, 3))
    pos = np.asarray(program.T_part_scanner, dtype=float)[:, :3, 3]
    stride = max(1, int(np.ceil(len(rows) / limit)))
    marked = rows[::stride]
    h = 0.5 * size_mm
    axes = np.eye(3) * h
    p = pos[marked]
    crosses = np.stack([p[:, None, :] - axes[None], p[:, None, :] + axes[None]], axis=2).reshape(-1, 2, 3)
    kind, line, layer = program.kind, program.line, program.layer
    a, b = rows[:-1], rows[1:]
    joined = (b == a + 1) & (kind[a] == KIND_SCAN) & (kind[b] == KIND_SCAN) & (line[a] == line[b]) & (
        layer[a] == layer[b]
    )
    links = np.stack([pos[a[joined]], pos[b[joined]]], axis=1)
    return np.concatenate([crosses, links]) if len(links) else crosses


# ------------------------------------------------------------------------------------------ coverage

#: Colour of each coverage reason (``workbench.sim.coverage.REASONS`` order): measured, then why not.
COVERAGE_COLOURS: dict[str, tuple[int, int, int]] = {
    "measured": (44, 160, 44),
    "occluded": (117, 62, 168),
    "sampling": (255, 127, 14),
    "unreachable": (214, 39, 40),
    "depth": (31, 119, 180),
    "angle": (23, 190, 207),
    "not_swept": (227, 119, 194),
}
CLOUD_COLOUR = (200, 200, 205)  # light grey: the coverage colours beneath stay readable
#: At most this many simulated points are sent to the browser (every k-th beyond it).
DISPLAY_CLOUD_LIMIT = 200_000


def coverage_facet_codes(coverage) -> np.ndarray:
    """Display code of each refined facet: index into REASONS (0 measured), -1 not scannable.

    A facet shows as measured when at least half of its area was measured, else by the main reason
    of its unmeasured area (``Coverage.facet_reason``)."""
    reason = np.asarray(coverage.facet_reason, dtype=np.int64).copy()
    fraction = np.asarray(coverage.facet_fraction, dtype=float)
    scannable = reason >= 0
    measured = scannable & (np.nan_to_num(fraction, nan=0.0) >= 0.5)
    reason[measured] = 0
    return reason


def coverage_mesh(plan: Plan, coverage) -> ColouredMesh:
    """The part coloured by coverage: measured green, unmeasured by reason, not scannable grey."""
    from workbench.sim.coverage import REASONS

    code = coverage_facet_codes(coverage)
    table = np.array([COVERAGE_COLOURS[r] for r in REASONS] + [EXCLUDED_GREY], dtype=np.uint8)
    colours = table[np.where(code >= 0, code, len(REASONS))]
    legend = tuple(
        ("measured (at least half of the facet)" if r == "measured" else f"not measured: {r.replace('_', ' ')}",
         COVERAGE_COLOURS[r])
        for r in REASONS
    )
    mesh = plan.mesh
    if mesh.facet_count <= DISPLAY_FACET_LIMIT:
        return ColouredMesh(mesh.triangles, colours, legend)
    part = plan.part
    first_child = np.full(part.facet_count, -1, dtype=np.int64)
    order = np.arange(len(mesh.parent))[::-1]
    first_child[mesh.parent[order]] = order
    part_colours = np.where((first_child >= 0)[:, None], colours[np.maximum(first_child, 0)], np.uint8(150))
    note = f"drawn with the part's {part.facet_count:,} facets (the refined mesh has {mesh.facet_count:,})"
    return ColouredMesh(part.vertices[part.faces], part_colours.astype(np.uint8), legend, note)


def subsample_cloud(points: np.ndarray, limit: int = DISPLAY_CLOUD_LIMIT) -> tuple[np.ndarray, int]:
    """Every k-th point so that at most ``limit`` remain: (points float32, k)."""
    points = np.asarray(points)
    stride = max(1, int(np.ceil(len(points) / max(limit, 1))))
    return np.ascontiguousarray(points[::stride], dtype=np.float32), stride


#: Reach score colours: 0 (no scan line reachable) to 1 (every line), red through yellow to green.
SCORE_COLOURS = np.array([(214, 39, 40), (255, 200, 40), (44, 160, 44)], dtype=float)


def score_colours(score: np.ndarray) -> np.ndarray:
    """(n, 3) uint8 colours of scores (n,) in [0, 1] (the placement's reachability map)."""
    s = np.clip(np.nan_to_num(np.asarray(score, dtype=float), nan=0.0), 0.0, 1.0) * (len(SCORE_COLOURS) - 1)
    k = np.minimum(np.floor(s).astype(int), len(SCORE_COLOURS) - 2)
    f = (s - k)[:, None]
    return np.round(SCORE_COLOURS[k] * (1.0 - f) + SCORE_COLOURS[k + 1] * f).astype(np.uint8)
