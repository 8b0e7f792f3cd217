"""Camera presets (no viser): where to put the camera for the part view and for following the
scanner. World frame = robot base frame, mm, +Z up. Each returns (position (3,), look_at (3,))."""

from __future__ import annotations

import numpy as np

#: Elevation of the part view above the horizontal (deg) and its turn off the base-to-part line.
PART_VIEW_ELEVATION_DEG = 38.0
PART_VIEW_TURN_DEG = 35.0


def away_from_robot(part_centre: np.ndarray, robot_base: np.ndarray | None = None,
                    elevation_deg: float = PART_VIEW_ELEVATION_DEG, turn_deg: float = PART_VIEW_TURN_DEG) -> np.ndarray:
    """Unit direction (3,) from the part towards the camera, on the part's far side from the robot:
    the robot base's horizontal direction to the part, turned by ``turn_deg`` about +Z and raised
    by ``elevation_deg``, so the arm (which reaches in from the base) stays behind the part."""
    base = np.zeros(3) if robot_base is None else np.asarray(robot_base, dtype=float)
    h = (np.asarray(part_centre, dtype=float) - base)[:2]
    n = float(np.linalg.norm(h))
    h = h / n if n > 1e-6 else np.array([1.0, 0.0])
    a = np.radians(turn_deg)
    h = np.array([np.cos(a) * h[0] - np.sin(a) * h[1], np.sin(a) * h[0] + np.cos(a) * h[1]])
    e = np.radians(elevation_deg)
    return np.array([np.cos(e) * h[0], np.cos(e) * h[1], np.sin(e)])


def part_view(points: np.ndarray, robot_base: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The part unobstructed: ``points`` (n, 3) (the part and its path, world) framed from the
    side away from the robot, a little left of the middle (the control panel is on the right)."""
    pts = np.asarray(points, dtype=float)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = 0.5 * (lo + hi)
    radius = max(float(np.linalg.norm(hi - lo)), 100.0)
    d = away_from_robot(centre, robot_base)
    right = np.cross(-d, [0.0, 0.0, 1.0])
    right /= max(float(np.linalg.norm(right)), 1e-9)
    target = centre + 0.15 * radius * right
    return target + 1.1 * radius * d, target


def follow_view(T_world_scanner: np.ndarray, standoff_mm: float, scan_width_mm: float,
                part_centre: np.ndarray, robot_base: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Following the scanner: looking at the laser line (``standoff_mm`` along the scanner's +Z)
    from a fixed direction away from the robot, close enough to see the line and the fan."""
    T = np.asarray(T_world_scanner, dtype=float)
    target = T[:3, 3] + standoff_mm * T[:3, 2]
    distance = max(4.0 * scan_width_mm, 2.0 * standoff_mm, 400.0)
    return target + distance * away_from_robot(part_centre, robot_base), target
