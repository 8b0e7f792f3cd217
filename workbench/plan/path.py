"""Beyond the article: order the layer paths and pick each one's entry, with approach and retract.

Each layer is scanned as a serpentine of its lines with the scanner orientation fixed. It can be
entered at any of four corners (first or last line, either end), which fixes its exit. The transit
between the exit of one layer and the entry of the next (the scanner origin's path) runs:

- when the next layer has the same axis (within ``ordering.SAME_AXIS_DEG``) and the straight
  segment between the two viewpoints keeps the clearance c from the part: straight there (the
  orientation turning to the next layer's on the way), no retract and approach; with the scanner's
  body known (``clearance.PartClearance.body``) also between layers of other axes (up to
  ``ordering.TURN_SKIP_DEG``) where the body keeps c: turning on the way, or in place at the exit
  or at the entry (one transit pose there, the move itself in one orientation);
- else retract back along the layer's axis by the clearance c;
- then, when the straight segment from that retract point to the next layer's approach point (its
  entry + c * its axis) stays at least c away from the part (``plan/clearance.py``, conservative),
  or both lie above the safe height (the part's top + c): straight there;
- else rise straight up to the safe height (unless already above), cross, descend;
- approach along the next axis.

Without a part (``obstacle=None``) every transit goes via the safe height. The whole robot is
checked later by the collision stage, which detours through a safe height where a move collides.

The order and the corners minimise the summed transit length (``plan/ordering.py``: exact for a
few layers, a near-linear heuristic beyond).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.frames import quat_wxyz_from_matrix
from workbench.plan.clearance import PartClearance
from workbench.plan.lines import Viewpoints
from workbench.plan.ordering import (  # EXACT_LIMIT, transit_costs, variant_corners: also from their old home
    EXACT_LIMIT,  # noqa: F401
    LIFT,
    STRAIGHT,
    TURN_AT_ENTRY,
    TURN_AT_EXIT,
    order_layers,
    pair_transits,
    transit_costs,  # noqa: F401
    variant_corners,  # noqa: F401
)

KINDS = ("approach", "scan", "retract", "transit")


def transit_polyline(
    p: np.ndarray,
    axis_p: np.ndarray,
    q: np.ndarray,
    axis_q: np.ndarray,
    clearance_mm: float,
    safe_z_mm: float,
    obstacle: PartClearance | None = None,
) -> list[np.ndarray]:
    """Waypoints from viewpoint p to viewpoint q: retract, [rise], [descend], approach (p, q excluded),
    every layer keeping its retract and approach (``build_path`` also goes straight from p to q
    where ``ordering.pair_transits`` says SKIP).

    ``obstacle``: the part (a free straight move between the retract points goes direct). Its length
    is ``ordering.pair_transits(..., skip=False)``.
    """
    _, how = pair_transits(p, axis_p, q, axis_q, clearance_mm, safe_z_mm, obstacle, skip=False)
    r_p = p + clearance_mm * axis_p
    r_q = q + clearance_mm * axis_q
    points = [r_p]
    if how[0] == LIFT:
        points.append(np.array([r_p[0], r_p[1], max(r_p[2], safe_z_mm)]))
        points.append(np.array([r_q[0], r_q[1], max(r_q[2], safe_z_mm)]))
    points.append(r_q)
    return points


@dataclass(frozen=True)
class ScanPath:
    """The whole program's poses in path order (scanner frame in the part frame).

    kind: (P,) index into KINDS; layer: (P,) layer index (into the plan's layer tuple), the one the
    pose belongs to or leads to; line: (P,) line number in run order within the layer, -1 off-line;
    positions: (P, 3) mm; quat_wxyz: (P, 4); order: layer indices in run order; variants: their corners.
    trigger: (P,) bool, the laser is on (scan poses whose viewpoint has the trigger on; None: every
        scan pose). gated_length_mm: the part of the scan length run with the trigger off (gaps).
    """

    kind: np.ndarray
    layer: np.ndarray
    line: np.ndarray
    positions: np.ndarray
    quat_wxyz: np.ndarray
    order: tuple[int, ...]
    variants: tuple[int, ...]
    scan_length_mm: float
    transit_length_mm: float
    trigger: np.ndarray | None = None
    gated_length_mm: float = 0.0

    def __post_init__(self) -> None:
        if self.trigger is None:
            object.__setattr__(self, "trigger", np.asarray(self.kind) == KINDS.index("scan"))
        for a in (self.kind, self.layer, self.line, self.positions, self.quat_wxyz, self.trigger):
            a.setflags(write=False)

    @property
    def path_length_mm(self) -> float:
        """Scan plus transit length (mm)."""
        return self.scan_length_mm + self.transit_length_mm


def build_path(
    viewpoints: Viewpoints, clearance_mm: float, safe_z_mm: float, obstacle: PartClearance | None = None,
    polished: bool = False,
) -> ScanPath:  # fmt: skip
    """Stage: order the layers, lay out every pose of the program and measure its lengths.

    ``obstacle``: the part (``clearance.clearance_of(part, clearance_mm)``): direct transits where free;
    ``polished``: the order polished after the heuristic (``ordering.order_layers``).
    """
    lines = viewpoints.lines
    n = len(lines)
    corners = np.zeros((n, 4, 3))
    pos = viewpoints.positions
    for k in range(n):
        first, count = viewpoints.line_first[k], viewpoints.line_count[k]
        corners[k] = [pos[first[0]], pos[first[0] + count[0] - 1], pos[first[-1]], pos[first[-1] + count[-1] - 1]]
    axes = np.array([ll.frame.layer.axis for ll in lines]).reshape(-1, 3)
    order, variants = order_layers(
        corners, axes, np.array([ll.count for ll in lines]), clearance_mm, safe_z_mm, obstacle, polished
    )

    kinds, layer_ids, line_ids, blocks, rotations, triggers = [], [], [], [], [], []

    def emit(
        kind: int, layer: int, line: np.ndarray | int, pts: np.ndarray, pose_of: int | None = None,
        trigger: np.ndarray | None = None,
    ) -> None:  # fmt: skip
        """Append poses; ``pose_of`` is the layer whose orientation they take (default ``layer``);
        ``trigger`` the laser per pose (default: on for scan poses only)."""
        pts = np.atleast_2d(pts)
        on = np.full(len(pts), kind == KINDS.index("scan")) if trigger is None else np.asarray(trigger, bool)
        triggers.append(on)
        kinds.append(np.full(len(pts), kind, dtype=np.int64))
        layer_ids.append(np.full(len(pts), layer, dtype=np.int64))
        line_ids.append(np.broadcast_to(np.asarray(line, dtype=np.int64), (len(pts),)).copy())
        blocks.append(pts)
        rotations.append(np.full(len(pts), layer if pose_of is None else pose_of, dtype=np.int64))

    # Each layer's run (lines in serpentine order), then how the tour's transits go, all at once.
    runs = []
    for k, v in zip(order, variants, strict=True):
        first, count = viewpoints.line_first[k], viewpoints.line_count[k]
        run_order = np.arange(lines[k].count)[::-1] if v & 2 else np.arange(lines[k].count)
        backwards = bool(v & 1)
        scan_blocks, scan_lines, scan_trigger = [], [], []
        for t, li in enumerate(run_order):
            pts = viewpoints.positions[first[li] : first[li] + count[li]]
            on = viewpoints.trigger[first[li] : first[li] + count[li]]
            if (t % 2 == 1) != backwards:
                pts, on = pts[::-1], on[::-1]
            scan_blocks.append(pts)
            scan_lines.append(np.full(len(pts), t, dtype=np.int64))
            scan_trigger.append(on)
        runs.append((np.concatenate(scan_blocks), np.concatenate(scan_lines), np.concatenate(scan_trigger)))
    exits = np.array([run[0][-1] for run in runs[:-1]]).reshape(-1, 3)
    entries = np.array([run[0][0] for run in runs[1:]]).reshape(-1, 3)
    _, how = pair_transits(
        exits, axes[list(order[:-1])], entries, axes[list(order[1:])], clearance_mm, safe_z_mm, obstacle
    )

    for t, (k, (scan, scan_line, scan_trigger)) in enumerate(zip(order, runs, strict=True)):
        axis = lines[k].frame.layer.axis
        if t > 0 and how[t - 1] == LIFT:  # rise (the previous orientation), cross, descend (this one)
            r_p, r_q = runs[t - 1][0][-1] + clearance_mm * axes[order[t - 1]], scan[0] + clearance_mm * axis
            rise = np.array([r_p[0], r_p[1], max(r_p[2], safe_z_mm)])
            emit(KINDS.index("transit"), k, -1, rise, pose_of=order[t - 1])
            emit(KINDS.index("transit"), k, -1, np.array([r_q[0], r_q[1], max(r_q[2], safe_z_mm)]))
        if t > 0 and how[t - 1] == TURN_AT_EXIT:  # turned in place at the previous exit, then straight
            emit(KINDS.index("transit"), k, -1, runs[t - 1][0][-1])
        if t > 0 and how[t - 1] == TURN_AT_ENTRY:  # straight in the previous orientation, turned here
            emit(KINDS.index("transit"), k, -1, scan[0], pose_of=order[t - 1])
        if t == 0 or how[t - 1] not in STRAIGHT:
            emit(KINDS.index("approach"), k, -1, scan[0] + clearance_mm * axis)
        emit(KINDS.index("scan"), k, scan_line, scan, trigger=scan_trigger)
        if t == len(order) - 1 or how[t] not in STRAIGHT:
            emit(KINDS.index("retract"), k, -1, scan[-1] + clearance_mm * axis)

    kind = np.concatenate(kinds)
    positions = np.concatenate(blocks)
    layer = np.concatenate(layer_ids)
    line = np.concatenate(line_ids)
    layer_quats = quat_wxyz_from_matrix(np.array([ll.frame.R_part_scanner for ll in lines]).reshape(-1, 3, 3))
    quats = layer_quats[np.concatenate(rotations)]
    seg = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    scanning = (kind[1:] == 1) & (kind[:-1] == 1) & (line[1:] == line[:-1]) & (layer[1:] == layer[:-1])
    trigger = np.concatenate(triggers)
    gated = scanning & ~(trigger[1:] & trigger[:-1])
    return ScanPath(
        kind=kind,
        layer=layer,
        line=line,
        positions=positions,
        quat_wxyz=quats,
        order=tuple(order),
        variants=tuple(variants),
        scan_length_mm=float(seg[scanning].sum()),
        transit_length_mm=float(seg[~scanning].sum()),
        trigger=trigger,
        gated_length_mm=float(seg[gated].sum()),
    )
