"""The cheap tests of the placement search (:mod:`workbench.robot.placement`): candidate placements
on the table, the closed-form reach of sampled scan poses and their collisions.

Lengths mm, poses 4x4 (``T_a_b``), angles deg outside and rad inside.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from workbench.frames import invert_pose, make_pose
from workbench.plan.pipeline import Plan
from workbench.robot.blocks import layer_blocks
from workbench.robot.cell import Cell
from workbench.robot.kinematics import RobotModel
from workbench.robot.solver import RZ180

# ------------------------------------------------------------------------------------ geometry


def _rz(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def yaw_deg(T_base_part: np.ndarray) -> float:
    """The rotation about the base's vertical of a placement (deg)."""
    R = np.asarray(T_base_part, dtype=float)[:3, :3]
    return math.degrees(math.atan2(R[1, 0], R[0, 0]))


def placement_pose(start: np.ndarray, x_mm: float, y_mm: float, rz_deg: float, riser_mm: float = 0.0) -> np.ndarray:
    """``start`` (4, 4 mm) moved to (x, y) and turned to ``rz_deg`` about the vertical, lifted by
    ``riser_mm`` (the part on a riser of that height, :mod:`workbench.robot.riser`); its tilt (the
    rotation without the yaw) is kept."""
    start = np.asarray(start, dtype=float)
    tilt = _rz(-yaw_deg(start)) @ start[:3, :3]
    return make_pose(_rz(rz_deg) @ tilt, [x_mm, y_mm, start[2, 3] + riser_mm])


def _footprint(vertices: np.ndarray, tilt: np.ndarray) -> np.ndarray:
    """(k, 2) convex hull of the part's vertices (tilted) seen from above, in the part's xy (mm)."""
    from scipy.spatial import ConvexHull

    xy = (np.asarray(vertices, dtype=float) @ tilt.T)[:, :2]
    try:
        return xy[ConvexHull(xy).vertices]
    except Exception:  # degenerate (a line): every point
        return xy


def table_grid(cell: Cell, start: np.ndarray, vertices: np.ndarray, grid_mm: float, rz_step_deg: float):
    """Grid axes (u, v in the table frame), rotations, and every fitting candidate as
    (iu, iv, ir, x, y, rz) rows, with the table pose."""
    T_bt = np.asarray(cell.T_base_table, dtype=float)
    half = np.asarray(cell.table_size_mm, dtype=float)[:2] / 2.0
    g = float(grid_mm)
    u = np.arange(-math.floor(half[0] / g), math.floor(half[0] / g) + 1) * g
    v = np.arange(-math.floor(half[1] / g), math.floor(half[1] / g) + 1) * g
    rz0 = yaw_deg(start)
    n_rot = max(1, round(360.0 / rz_step_deg))
    rz = np.array([((rz0 + k * 360.0 / n_rot + 180.0) % 360.0) - 180.0 for k in range(n_rot)])
    tilt = _rz(-rz0) @ np.asarray(start, dtype=float)[:3, :3]
    hull = _footprint(vertices, tilt)
    table_yaw = yaw_deg(T_bt)
    rows = []
    for ir, r in enumerate(rz):
        pts = hull @ _rz(r - table_yaw)[:2, :2].T  # footprint in table axes around the part origin
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        for iv, vv in enumerate(v):
            for iu, uu in enumerate(u):
                if uu + lo[0] < -half[0] - 1e-6 or uu + hi[0] > half[0] + 1e-6:
                    continue
                if vv + lo[1] < -half[1] - 1e-6 or vv + hi[1] > half[1] + 1e-6:
                    continue
                p = T_bt @ np.array([uu, vv, 0.0, 1.0])
                rows.append((iu, iv, ir, p[0], p[1], r))
    return u, v, rz, rows, T_bt


# ------------------------------------------------------------------------------------ cheap tests


def reach_configurations(F: np.ndarray, robot: RobotModel) -> tuple[np.ndarray | None, np.ndarray]:
    """The arm configurations of flange targets ``F`` (n, 4, 4) mm inside the joint limits.

    Returns ``(q (n, k, 6) rad or None, valid (n, k))``: with the closed form
    (:meth:`RobotModel.solve_all`, vectorised OPW) the k = 8 configurations (NaN where not valid);
    otherwise only the reach sphere of the arm (k = 1, q None). This is the only IK call of the
    cheap tests, so a faster closed form speeds the whole search.
    """
    F = np.asarray(F, dtype=float).reshape(-1, 4, 4)
    if robot.closed_form is None:
        m = robot.model
        reach = sum(float(np.linalg.norm(m.jointPlacements[i].translation)) for i in range(2, m.njoints))
        reach = (reach + float(np.linalg.norm(m.frames[robot.tool_id].placement.translation))) * 1000.0
        origin = m.jointPlacements[1].translation * 1000.0
        return None, (np.linalg.norm(F[:, :3, 3] - origin, axis=1) <= reach)[:, None]
    return robot.solve_all(F)


@dataclass
class Samples:
    """Sample scanner poses of every scan line: ``T`` (2N, 4, 4) part frame, the N planned then the
    N turned 180 deg; ``line`` (N,) line number (sorted), ``starts`` (L,) first sample of each line,
    ``area`` (L,) the surface a line scans (mm²: its layer's area shared by the layer's lines in
    proportion to their poses), ``keys`` the lines' (plan layer, line) as the program numbers them."""

    T: np.ndarray
    line: np.ndarray
    starts: np.ndarray
    area: np.ndarray
    keys: tuple[tuple[int, int], ...]

    @property
    def n_lines(self) -> int:
        """Number of lines L."""
        return len(self.starts)


def line_samples(plan: Plan, per_line: int) -> Samples:
    """Poses spread evenly along every scan line of ``plan`` (``per_line``, at least 2)."""
    from workbench.frames import matrix_from_quat_wxyz

    path = plan.path
    T_nom = make_pose(matrix_from_quat_wxyz(path.quat_wxyz), path.positions)
    idx, line, area, keys = [], [], [], []
    layers = plan.layers.layers
    for b in layer_blocks(path):
        total = max(sum(len(r) for r in b.lines), 1)
        for t in range(len(b.lines)):
            rows = b.lines[t]
            pick = np.unique(np.round(np.linspace(0, len(rows) - 1, max(2, per_line))).astype(int))
            idx.append(rows[pick])
            line.append(np.full(len(pick), len(line)))
            area.append(layers[b.layer].area_mm2 * len(rows) / total)
            keys.append((int(b.layer), int(path.line[rows[0]])))
    idx_a = np.concatenate(idx) if idx else np.zeros(0, dtype=int)
    line_a = np.concatenate(line) if line else np.zeros(0, dtype=int)
    T = T_nom[idx_a]
    starts = np.flatnonzero(np.r_[True, np.diff(line_a) != 0]) if len(line_a) else np.zeros(0, dtype=int)
    return Samples(np.concatenate([T, T @ RZ180]), line_a, starts, np.asarray(area, dtype=float), tuple(keys))


def line_scores(pose_ok: np.ndarray, smp: Samples) -> tuple[np.ndarray, float]:
    """pose_ok (2, N): per line (L,) True when all samples are ok in one orientation; and the
    fraction of the scanned area those lines scan."""
    if smp.n_lines == 0:
        return np.zeros(0, dtype=bool), 1.0
    line_ok = np.logical_and.reduceat(pose_ok, smp.starts, axis=1).any(axis=0)  # (L,)
    return line_ok, float((smp.area * line_ok).sum() / max(smp.area.sum(), 1e-9))


def tool_points(cell: Cell) -> np.ndarray:
    """(k, 3) mm, tool0 frame: the flange origin and the corners of the scanner housing and of every
    box-shaped tool shape; any of them inside the table means the tool meets the table."""
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    boxes = [(np.asarray(cell.T_flange_housing, dtype=float), np.asarray(cell.scanner_housing_size_mm) / 2.0)]
    boxes += [(np.asarray(t.T_frame_shape, dtype=float), np.asarray(t.size) / 2.0)
              for t in getattr(cell, "tool_shapes", ()) if t.kind == "box"]  # fmt: skip
    pts = [np.zeros((1, 3))] + [(signs * half) @ T[:3, :3].T + T[:3, 3] for T, half in boxes]
    return np.concatenate(pts)


def _in_table(F: np.ndarray, pts: np.ndarray, cell: Cell) -> np.ndarray:
    """(n,) some tool point ``pts`` (k, 3) at flange poses F (n, 4, 4) lies inside the table box."""
    T_tb = invert_pose(np.asarray(cell.T_base_table, dtype=float))
    G = T_tb @ F  # flange in the table frame
    return _points_in_box(G, pts, np.asarray(cell.table_size_mm, dtype=float) / 2.0)


def _points_in_box(G: np.ndarray, pts: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(n,) some point ``pts`` (k, 3) carried by the poses ``G`` (n, 4, 4) lies strictly inside the
    box of half extents ``half`` (3,) centred at the origin of G's frame (batched matmul: many
    times faster than the einsum of the same product)."""
    X = np.abs(G[:, :3, :3] @ pts.T + G[:, :3, 3:4])  # (n, 3, k)
    return np.all(X < half[None, :, None], axis=1).any(axis=1)


def reach_matrix(Ts: np.ndarray, smp: Samples, cell: Cell, robot: RobotModel,
                 check: Callable[[], None]) -> np.ndarray:  # fmt: skip
    """(C, L) the line's samples all have an arm configuration inside the joint limits and no tool
    point (:func:`tool_points`) inside the table (a sure collision), in one of the two orientations,
    at each placement Ts (C, 4, 4)."""
    return reach_matrices(Ts, smp, cell, robot, check)[1]


def reach_matrices(Ts: np.ndarray, smp: Samples, cell: Cell, robot: RobotModel, check: Callable[[], None],
                   risers: np.ndarray | None = None, boxes: dict | None = None) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """(C, L) twice: in reach of the arm (closed form, joint limits) in one orientation, and the
    same with no tool point inside the table (:func:`reach_matrix`) nor inside the riser the part
    stands on: ``risers`` (C,) mm per placement, ``boxes`` {height: (T_part_box (4, 4), half (3,))}
    the riser's box in the part frame (:func:`workbench.robot.riser.part_frame_box`)."""
    T_sf = invert_pose(np.asarray(cell.T_flange_scanner, dtype=float))
    local = smp.T @ T_sf  # (2N, 4, 4): flange in the part frame
    n = len(local)
    out = np.zeros((len(Ts), smp.n_lines), dtype=bool)
    arm = out.copy()
    if smp.n_lines == 0:
        return arm, out
    pts = tool_points(cell)
    heights = np.zeros(len(Ts)) if risers is None else np.asarray(risers, dtype=float)
    in_riser = {h: np.zeros(n, dtype=bool) for h in np.unique(heights)}  # (2N,) per riser height
    for h, box in (boxes or {}).items():
        if box is not None and h in in_riser:
            T_box, half = box  # the tool points in the riser box's frame
            in_riser[h] = _points_in_box(invert_pose(np.asarray(T_box, dtype=float)) @ local, pts, np.asarray(half))
    batch = max(1, 60_000 // max(n, 1))
    for a in range(0, len(Ts), batch):
        check()
        F = (Ts[a : a + batch, None] @ local[None]).reshape(-1, 4, 4)  # (b 2N, 4, 4)
        _, valid = reach_configurations(F, robot)
        ik = valid.any(axis=1)
        clear = (~_in_table(F, pts, cell)).reshape(-1, n) & ~np.stack([in_riser[h] for h in heights[a: a + batch]])
        for ok, dest in ((ik, arm), (ik & clear.ravel(), out)):
            ok = ok.reshape(-1, 2, n // 2)
            dest[a : a + len(ok)] = np.logical_and.reduceat(ok, smp.starts, axis=2).any(axis=1)
    return arm, out


def subset(smp: Samples, lines: np.ndarray) -> Samples:
    """The samples of the lines ``lines`` (L,) bool only, renumbered."""
    keep = np.asarray(lines, dtype=bool)
    rows = keep[smp.line]
    n = len(smp.line)
    line = np.cumsum(keep)[smp.line[rows]] - 1
    starts = np.flatnonzero(np.r_[True, np.diff(line) != 0]) if len(line) else np.zeros(0, dtype=int)
    return Samples(np.concatenate([smp.T[:n][rows], smp.T[n:][rows]]), line, starts, smp.area[keep],
                   tuple(k for k, m in zip(smp.keys, keep, strict=True) if m))  # fmt: skip


def tool_blocked_lines(smp: Samples, cell: Cell, world) -> np.ndarray:
    """(L,) in both orientations some sample's scanner, bracket or cable meets the part: the tool
    is fixed to the flange and the part frame moves with the part, so no placement clears it."""
    F = world._T_base_part @ smp.T @ invert_pose(np.asarray(cell.T_flange_scanner, dtype=float))
    clear = world.tool_clear_of_part(F).reshape(2, -1)
    if smp.n_lines == 0:
        return np.zeros(0, dtype=bool)
    return ~np.logical_and.reduceat(clear, smp.starts, axis=1).any(axis=0)


def view_words(smp: Samples, line: int, T_base_part: np.ndarray, table_top_mm: float) -> str:
    """How line ``line`` is seen, in words (the laser direction and the scanner's height above the
    table top at the part's height and tilt), for the reason a line is out of reach everywhere."""
    T = np.asarray(T_base_part, dtype=float) @ smp.T[: len(smp.line)][smp.line == line]
    up = float(T[:, 2, 2].mean())  # laser direction's vertical component (+1: looking up)
    low = float(T[:, 2, 3].min()) - table_top_mm
    tilt = math.degrees(math.acos(float(np.clip(-up, -1.0, 1.0))))
    if low < 0:
        return f"the scanner would be {-low:.0f} mm below the table top (laser {tilt:.0f} deg from straight down)"
    if up > 0.05:
        return f"the laser points upward ({tilt:.0f} deg from straight down), the scanner {low:.0f} mm above the table top"
    return f"laser {tilt:.0f} deg from straight down, the scanner {low:.0f} mm above the table top"


#: :func:`free_lines` checks up to this many (pose, configuration) pairs of an orientation in one call
#: (the same answers: a line is free when each sample has some free configuration; fewer, larger calls).
ONE_CALL_CONFIGURATIONS = 256


def free_lines(T: np.ndarray, smp: Samples, cell: Cell, robot: RobotModel, world,
               only: np.ndarray | None = None, riser_mm: float = 0.0) -> tuple[np.ndarray, float]:  # fmt: skip
    """(L,) the line's samples are reachable and collision-free at placement T (4, 4) in one
    orientation (the part on the riser ``riser_mm``, in the collision world), and the fraction of
    the area those lines scan; ``only`` (L,) bool checks just those lines (the others come out False;
    only their samples are solved and checked).

    Cheapest first: a pose whose tool lies in the table is never checked, nor the other samples of
    a line one of whose samples has no configuration left; the configurations are checked one at a
    time, each only on the poses no earlier one cleared (up to :data:`ONE_CALL_CONFIGURATIONS` of
    them all in one check: the same answers in fewer calls)."""
    if only is not None:
        only = np.asarray(only, dtype=bool)
        line_ok = np.zeros(smp.n_lines, dtype=bool)
        if only.any():
            line_ok[only] = free_lines(T, subset(smp, only), cell, robot, world, riser_mm=riser_mm)[0]
        else:
            world.set_part_pose(T, riser_mm)  # the part meets the table or a fixture there: CellError still
        return line_ok, float((smp.area * line_ok).sum() / max(smp.area.sum(), 1e-9)) if smp.n_lines else 1.0
    world.set_part_pose(T, riser_mm)
    F = T @ smp.T @ invert_pose(np.asarray(cell.T_flange_scanner, dtype=float))
    q, valid = reach_configurations(F, robot)
    n = len(F) // 2
    valid = valid & ~_in_table(F, tool_points(cell), cell)[:, None]
    free = np.zeros(len(F), dtype=bool)
    if q is None:  # no closed form: reach only
        free = valid[:, 0]
    elif smp.n_lines:
        for flip in (0, 1):
            rows = np.arange(flip * n, (flip + 1) * n)
            if flip == 1:  # only the lines the planned orientation leaves with a problem
                line_ok, _ = line_scores(free.reshape(2, n), smp)
                rows = rows[~line_ok[smp.line]]
            left = valid[rows].copy()  # (r, 8) configurations not yet checked
            base = rows - flip * n  # sample index within the orientation
            if np.count_nonzero(left) <= ONE_CALL_CONFIGURATIONS:  # few: every configuration in one check
                hope = np.zeros(n, dtype=bool)
                hope[base] = left.any(axis=1)
                r, k = np.nonzero(left & np.logical_and.reduceat(hope, smp.starts)[smp.line[base]][:, None])
                if len(r):
                    free[rows[r[~world.check_poses(q[rows[r], k]).in_collision]]] = True
                continue
            for k in range(valid.shape[1]):
                hope = np.zeros(n, dtype=bool)  # cleared, or a configuration left to check
                hope[base] = free[rows] | left.any(axis=1)
                possible = np.logical_and.reduceat(hope, smp.starts)  # (L,)
                ask = left[:, k] & ~free[rows] & possible[smp.line[base]]
                if ask.any():
                    free[rows[ask]] = ~world.check_poses(q[rows[ask], k]).in_collision
                left[:, k] = False
    line_ok, pose_frac = line_scores(free.reshape(2, n), smp)
    return line_ok, pose_frac


def line_fractions(ok: np.ndarray, smp: Samples) -> tuple[np.ndarray, np.ndarray]:
    """(C,) fraction of the lines ``ok`` (C, L) and of the area they scan."""
    if smp.n_lines == 0:
        return np.ones(len(ok)), np.ones(len(ok))
    return ok.mean(axis=1), (ok @ smp.area) / max(float(smp.area.sum()), 1e-9)


def reach_fractions(Ts: np.ndarray, variants: list[Samples], cell: Cell, robot: RobotModel, check) -> np.ndarray:
    """(C, 2) fraction of the lines in reach (closed form) in some variant, and of their area."""
    ok = np.logical_or.reduce([reach_matrix(Ts, v, cell, robot, check) for v in variants])
    return np.column_stack(line_fractions(ok, variants[0]))
