"""Cycle time of a robot program: trapezoidal joint moves, scan segments at the scan speed, and the
joint speeds the scan lines need."""

from __future__ import annotations

import numpy as np

from workbench.robot.blocks import MOVE_SCAN
from workbench.robot.options import RobotOptions


def move_time_s(dq: np.ndarray, velocity: np.ndarray, ramp_s: float = 0.5) -> float:
    """Time (s) of a joint move dq (rad) from rest to rest with a trapezoidal profile per joint.

    Each joint accelerates at ``velocity / ramp_s`` up to its velocity limit (rad/s) and
    decelerates the same way (a triangle when the move is too short to reach the limit); the
    slowest joint sets the time (the others are slowed to finish with it).
    """
    d = np.abs(np.asarray(dq, dtype=float))
    v = np.asarray(velocity, dtype=float)
    if d.size == 0 or not np.any(d > 0):
        return 0.0
    if ramp_s <= 0:
        return float(np.max(d / v))
    a = v / ramp_s
    t = np.where(d >= v * ramp_s, d / v + ramp_s, 2.0 * np.sqrt(d / a))
    return float(np.max(t))


def cycle_times(
    T: np.ndarray, q: np.ndarray, move: np.ndarray, exported: np.ndarray, vmax: np.ndarray,
    scan_speed_mm_s: float, opt: RobotOptions,
) -> tuple[float, float, int]:  # fmt: skip
    """(scan s, transit s, number of transit moves) over the exported poses in order.

    ``T`` (n, 4, 4) mm, ``q`` (n, 6) rad, ``move`` (n,) move types, ``exported`` (n,) bool,
    ``vmax`` (6,) rad/s. Scan moves at the scan speed; the others :func:`move_time_s`, never
    faster than their chord at the transit speed.
    """
    e = np.flatnonzero(exported)
    scan_s = transit_s = 0.0
    n_moves = 0
    for a, b in zip(e[:-1], e[1:], strict=True):
        if move[b] == MOVE_SCAN:
            scan_s += float(np.linalg.norm(T[b, :3, 3] - T[a, :3, 3])) / scan_speed_mm_s
        else:
            chord = float(np.linalg.norm(T[b, :3, 3] - T[a, :3, 3]))
            transit_s += max(move_time_s(q[b] - q[a], vmax, opt.ramp_s), chord / opt.transit_speed_mm_s)
            n_moves += 1
    return scan_s, transit_s, n_moves


#: The cycle-time breakdown's parts (``RobotProgram.timing["breakdown_s"]``), in the panel's order.
BREAKDOWN = ("scan", "moves between lines", "line ends", "from home")


def time_breakdown(
    T: np.ndarray, q: np.ndarray, move: np.ndarray, kind: np.ndarray, exported: np.ndarray, vmax: np.ndarray,
    scan_speed_mm_s: float, opt: RobotOptions, q_home: np.ndarray,
) -> dict[str, float]:  # fmt: skip
    """The cycle time by :data:`BREAKDOWN` part, s: along the scan lines; the moves between lines
    (into a transit pose, or from a retract to the next approach); the line ends (approach and
    retract); from the home joints to the first exported pose (not in ``cycle_s``).

    The scan, between-lines and line-end parts sum to :func:`cycle_times`'s scan + transit.
    ``kind`` (n,) indexes ``workbench.plan.path.KINDS`` (approach, scan, retract, transit).
    """
    approach, retract, transit = 0, 2, 3
    e = np.flatnonzero(exported)
    out = dict.fromkeys(BREAKDOWN, 0.0)
    for a, b in zip(e[:-1], e[1:], strict=True):
        chord = float(np.linalg.norm(T[b, :3, 3] - T[a, :3, 3]))
        if move[b] == MOVE_SCAN:
            out["scan"] += chord / scan_speed_mm_s
            continue
        t = max(move_time_s(q[b] - q[a], vmax, opt.ramp_s), chord / opt.transit_speed_mm_s)
        between = kind[b] == transit or (kind[a] in (retract, transit) and kind[b] == approach)
        out["moves between lines" if between else "line ends"] += t
    if len(e):
        out["from home"] = move_time_s(q[e[0]] - q_home, vmax, opt.ramp_s)
    return {k: round(v, 3) for k, v in out.items()}


def scan_speed_warning(
    T: np.ndarray, q: np.ndarray, move: np.ndarray, exported: np.ndarray, vmax: np.ndarray, scan_speed_mm_s: float
) -> str | None:
    """A warning when some joint needs more than its speed limit along the exported scan lines."""
    s_idx = np.flatnonzero(exported & (move == MOVE_SCAN))
    if not len(s_idx):
        return None
    prev = s_idx - 1
    dt = np.linalg.norm(T[s_idx, :3, 3] - T[prev, :3, 3], axis=1) / scan_speed_mm_s
    rate = np.abs(q[s_idx] - q[prev]) / np.maximum(dt, 1e-12)[:, None] / vmax
    worst = rate.max(axis=0)
    if not np.any(worst > 1.0):
        return None
    j = int(np.argmax(worst))
    return (
        f"scan lines need joint {j + 1} at up to {worst[j] * 100:.0f}% of its speed limit at "
        f"{scan_speed_mm_s:g} mm/s: the controller will slow those lines down"
    )


def timing_report(scan_s: float, transit_s: float, scan_speed_mm_s: float, opt: RobotOptions) -> dict:
    """``RobotProgram.timing``: scan_s, transit_s, cycle_s (rounded to ms) and the assumptions."""
    return {
        "scan_s": round(scan_s, 3),
        "transit_s": round(transit_s, 3),
        "cycle_s": round(scan_s + transit_s, 3),
        "acceleration_assumption": (
            f"trapezoidal joint-space profile per move from rest to rest: each joint at most its URDF "
            f"velocity limit, accelerating at velocity / {opt.ramp_s:g} s (robot-facts.md; ABB does not "
            f"publish accelerations); the slowest joint sets the move time, and no move is faster than "
            f"its straight-line TCP distance at {opt.transit_speed_mm_s:g} mm/s; scan segments at "
            f"step x rate = {scan_speed_mm_s:g} mm/s; zone blending, fine-point settling and moves from/to a "
            f"home pose are not included"
        ),
        "ramp_s": opt.ramp_s,
        "transit_speed_mm_s": opt.transit_speed_mm_s,
        "scan_speed_mm_s": scan_speed_mm_s,
    }
