"""Beyond the article: order the layer paths and pick each one's entry, with approach and retract.

Each layer is scanned as a serpentine of its lines with the scanner orientation fixed. It can be
entered at any of four corners (first or last line, either end), which fixes its exit. The transit
between the exit of one layer and the entry of the next runs: retract back along the layer's axis
by the clearance, rise straight up to a safe height (the part's top + clearance) unless already
above it, cross, descend, approach along the next axis. Above the safe height no part geometry can
be in the way, which is what makes the straight crossing safe for the scanner origin; the whole
robot is checked later by the collision stage.

The order and the corners minimise the summed transit length: exactly (Held-Karp dynamic
programming over subsets with the corner as state) for up to ``EXACT_LIMIT`` layers; beyond that, a
nearest-neighbour tour improved by 2-opt (segment reversal swaps each reversed layer's entry and
exit, so corners stay valid) alternated with an exact Viterbi pass over the corners of the order.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from workbench.frames import quat_wxyz_from_matrix
from workbench.plan.lines import Viewpoints

EXACT_LIMIT = 8
KINDS = ("approach", "scan", "retract", "transit")


def variant_corners(n_lines: int) -> np.ndarray:
    """(4, 2) (entry corner, exit corner) of the four serpentine variants of an n-line layer.

    Corners: 0 = start of line 0, 1 = end of line 0, 2 = start of line n-1, 3 = end of line n-1.
    Variant v: bit 1 = lines in reverse order, bit 0 = first line run backwards.
    """
    last_same = (n_lines - 1) % 2 == 0  # the last line runs the same way as the first
    table = []
    for v in range(4):
        reverse, backwards = bool(v & 2), bool(v & 1)
        first_start, first_end, last_start, last_end = (2, 3, 0, 1) if reverse else (0, 1, 2, 3)
        entry = first_end if backwards else first_start
        last_runs_forward = last_same != backwards
        exit_ = last_end if last_runs_forward else last_start
        table.append((entry, exit_))
    return np.array(table, dtype=np.int64)


def transit_polyline(
    p: np.ndarray, axis_p: np.ndarray, q: np.ndarray, axis_q: np.ndarray, clearance_mm: float, safe_z_mm: float
) -> list[np.ndarray]:
    """Waypoints from viewpoint p to viewpoint q: retract, [rise], [descend], approach (p, q excluded)."""
    r_p = p + clearance_mm * axis_p
    r_q = q + clearance_mm * axis_q
    points = [r_p]
    if r_p[2] < safe_z_mm or r_q[2] < safe_z_mm:
        points.append(np.array([r_p[0], r_p[1], max(r_p[2], safe_z_mm)]))
        points.append(np.array([r_q[0], r_q[1], max(r_q[2], safe_z_mm)]))
    points.append(r_q)
    return points


def transit_costs(
    a: np.ndarray, axis_a: np.ndarray, b: np.ndarray, axis_b: np.ndarray, clearance_mm: float, safe_z_mm: float
) -> np.ndarray:
    """Transit lengths (n, k) between points a (n, 3) and b (k, 3), as ``transit_polyline`` runs."""
    r_a = a + clearance_mm * axis_a
    r_b = b + clearance_mm * axis_b
    lift = (r_a[:, None, 2] < safe_z_mm) | (r_b[None, :, 2] < safe_z_mm)
    direct = np.linalg.norm(r_a[:, None, :] - r_b[None, :, :], axis=2)
    up_a = np.maximum(safe_z_mm - r_a[:, 2], 0.0)
    up_b = np.maximum(safe_z_mm - r_b[:, 2], 0.0)
    high_a = r_a.copy()
    high_a[:, 2] = np.maximum(r_a[:, 2], safe_z_mm)
    high_b = r_b.copy()
    high_b[:, 2] = np.maximum(r_b[:, 2], safe_z_mm)
    across = np.linalg.norm(high_a[:, None, :] - high_b[None, :, :], axis=2)
    lifted = up_a[:, None] + across + up_b[None, :]
    return 2.0 * clearance_mm + np.where(lift, lifted, direct)


def _held_karp(cost: np.ndarray, entry: np.ndarray, exit_: np.ndarray) -> tuple[list[int], list[int]]:
    """Exact open tour over n layers x 4 variants. cost: (4n, 4n) corner-to-corner transit."""
    n = len(entry)
    full = 1 << n
    inf = np.inf
    # trans[p, v, q, w]: exit of (p, v) to entry of (q, w)
    trans = cost[exit_[:, :, None, None], entry[None, None, :, :]]
    dp = np.full((full, n, 4), inf)
    back = np.full((full, n, 4, 2), -1, dtype=np.int64)
    for p in range(n):
        dp[1 << p, p, :] = 0.0
    for mask in range(1, full):
        members = [p for p in range(n) if mask >> p & 1]
        if len(members) < 2:
            continue
        for q in members:
            prev = mask ^ (1 << q)
            prev_members = [p for p in range(n) if prev >> p & 1]
            cand = dp[prev, prev_members, :][:, :, None] + trans[prev_members, :, q, :]  # (k, 4, 4)
            flat = cand.reshape(-1, 4)
            best = np.argmin(flat, axis=0)
            dp[mask, q, :] = flat[best, np.arange(4)]
            back[mask, q, :, 0] = np.array(prev_members)[best // 4]
            back[mask, q, :, 1] = best % 4
    last = dp[full - 1].reshape(-1)
    k = int(np.argmin(last))
    p, v = divmod(k, 4)
    order, variants, mask = [], [], full - 1
    while p >= 0:
        order.append(p)
        variants.append(v)
        pp, vv = back[mask, p, v]
        mask ^= 1 << p
        p, v = int(pp), int(vv)
    return order[::-1], variants[::-1]


def _viterbi(cost: np.ndarray, entry: np.ndarray, exit_: np.ndarray, order: list[int]) -> list[int]:
    """Best variant of each layer for a fixed order (exact)."""
    acc = np.zeros(4)
    back = []
    for a, b in itertools.pairwise(order):
        step = acc[:, None] + cost[exit_[a][:, None], entry[b][None, :]]
        back.append(np.argmin(step, axis=0))
        acc = step.min(axis=0)
    v = int(np.argmin(acc))
    variants = [v]
    for choice in reversed(back):
        v = int(choice[v])
        variants.append(v)
    return variants[::-1]


def _two_opt(cost: np.ndarray, e: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """Improve an open tour given by entry/exit corner ids (e, x) by segment reversals."""
    n = len(e)
    improved_any = False
    for _ in range(10 * n):
        # Reverse positions i..j: the segment is entered at old x[j] and left at old e[i].
        before = np.concatenate([[-1], x[:-1]])  # exit preceding position i
        after = np.concatenate([e[1:], [-1]])  # entry following position j
        def g(a: np.ndarray, b: np.ndarray) -> np.ndarray:
            return np.where((a >= 0) & (b >= 0), cost[np.maximum(a, 0), np.maximum(b, 0)], 0.0)
        bi, xj, aj, ei = before[:, None], x[None, :], after[None, :], e[:, None]
        delta = g(bi, xj) + g(ei, aj) - g(bi, ei) - g(xj, aj)
        delta = np.triu(delta, k=1)
        i, j = np.unravel_index(int(np.argmin(delta)), delta.shape)
        if delta[i, j] >= -1e-9:
            break
        e[i : j + 1], x[i : j + 1] = x[i : j + 1][::-1].copy(), e[i : j + 1][::-1].copy()
        improved_any = True
    return e, x, improved_any


def order_layers(
    corners: np.ndarray, axes: np.ndarray, n_lines: np.ndarray, clearance_mm: float, safe_z_mm: float
) -> tuple[list[int], list[int]]:
    """Order layers and pick variants. corners: (n, 4, 3); axes: (n, 3). Returns (order, variants)."""
    n = len(corners)
    if n == 1:
        return [0], [0]
    points = corners.reshape(-1, 3)
    point_axes = np.repeat(axes, 4, axis=0)
    cost = transit_costs(points, point_axes, points, point_axes, clearance_mm, safe_z_mm)
    table = np.stack([variant_corners(int(k)) for k in n_lines])  # (n, 4, 2)
    entry = table[:, :, 0] + 4 * np.arange(n)[:, None]
    exit_ = table[:, :, 1] + 4 * np.arange(n)[:, None]
    if n <= EXACT_LIMIT:
        return _held_karp(cost, entry, exit_)
    # Nearest neighbour from layer 0, variant 0.
    order, variants = [0], [0]
    left = set(range(1, n))
    while left:
        cand = np.array(sorted(left))
        c = cost[exit_[order[-1], variants[-1]], entry[cand]]  # (k, 4)
        k, v = np.unravel_index(int(np.argmin(c)), c.shape)
        order.append(int(cand[k]))
        variants.append(int(v))
        left.remove(int(cand[k]))
    for _ in range(5):
        variants = _viterbi(cost, entry, exit_, order)
        e = np.array([entry[p, v] for p, v in zip(order, variants, strict=True)])
        x = np.array([exit_[p, v] for p, v in zip(order, variants, strict=True)])
        e, x, improved = _two_opt(cost, e, x)
        order = [int(k) // 4 for k in e]
        # Recover each layer's variant from its (entry, exit) corners.
        variants = [
            int(np.flatnonzero((entry[p] == ei) & (exit_[p] == xi))[0]) for p, ei, xi in zip(order, e, x, strict=True)
        ]
        if not improved:
            break
    return order, _viterbi(cost, entry, exit_, order)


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
        return self.scan_length_mm + self.transit_length_mm


def build_path(viewpoints: Viewpoints, clearance_mm: float, safe_z_mm: float) -> ScanPath:
    """Stage: order the layers, lay out every pose of the program and measure its lengths."""
    lines = viewpoints.lines
    n = len(lines)
    corners = np.zeros((n, 4, 3))
    pos = viewpoints.positions
    for k in range(n):
        first, count = viewpoints.line_first[k], viewpoints.line_count[k]
        corners[k] = [pos[first[0]], pos[first[0] + count[0] - 1], pos[first[-1]], pos[first[-1] + count[-1] - 1]]
    axes = np.array([ll.frame.layer.axis for ll in lines]).reshape(-1, 3)
    order, variants = order_layers(corners, axes, np.array([ll.count for ll in lines]), clearance_mm, safe_z_mm)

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

    previous: tuple[np.ndarray, np.ndarray, int] | None = None
    for k, v in zip(order, variants, strict=True):
        ll = lines[k]
        axis = ll.frame.layer.axis
        first, count = viewpoints.line_first[k], viewpoints.line_count[k]
        run_order = np.arange(ll.count)[::-1] if v & 2 else np.arange(ll.count)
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
        scan = np.concatenate(scan_blocks)
        entry, exit_ = scan[0], scan[-1]
        if previous is not None:
            waypoints = transit_polyline(previous[0], previous[1], entry, axis, clearance_mm, safe_z_mm)
            # The first waypoint is the previous layer's retract, the last this layer's approach;
            # the rise keeps the previous orientation, the descent takes the new one.
            if len(waypoints) > 2:
                emit(KINDS.index("transit"), k, -1, waypoints[1], pose_of=previous[2])
                emit(KINDS.index("transit"), k, -1, waypoints[2])
        emit(KINDS.index("approach"), k, -1, entry + clearance_mm * axis)
        emit(KINDS.index("scan"), k, np.concatenate(scan_lines), scan, trigger=np.concatenate(scan_trigger))
        emit(KINDS.index("retract"), k, -1, exit_ + clearance_mm * axis)
        previous = (exit_, axis, k)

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
