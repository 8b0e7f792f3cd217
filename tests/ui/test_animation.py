"""Smooth animation: at least 30 poses a second while playing, the fan and the highlights in the
same update as the joints; camera presets (the part view away from the robot, follow the scanner)."""

from __future__ import annotations

import time

import numpy as np

from workbench.ui.animator import ANIMATION_FPS
from workbench.ui.camera import away_from_robot, follow_view, part_view


def test_play_sends_at_least_30_poses_a_second(make_app):
    app = make_app("rotary")
    assert ANIMATION_FPS >= 30.0
    c = app.controls
    c.speed.value = 1.0
    c.play.value = True
    time.sleep(0.5)
    n0, t0 = app.animator.poses_sent, time.perf_counter()
    time.sleep(3.0)
    rate = (app.animator.poses_sent - n0) / (time.perf_counter() - t0)
    c.play.value = False
    assert rate >= 0.9 * ANIMATION_FPS, f"{rate:.1f} poses/s"


def test_part_view_looks_from_the_side_away_from_the_robot():
    part = np.array([[1500.0, 400.0, 700.0], [1900.0, 800.0, 900.0]])
    position, centre = part_view(part)
    assert np.linalg.norm(centre - [1700.0, 600.0, 800.0]) < 0.2 * np.linalg.norm(part[1] - part[0])
    # The camera is farther from the robot base (the origin) than the part, and above it.
    assert np.linalg.norm(position[:2]) > np.linalg.norm(centre[:2]) + 200.0
    assert position[2] > centre[2]
    d = away_from_robot(centre)
    assert abs(np.linalg.norm(d) - 1.0) < 1e-9


def test_follow_view_looks_at_the_laser_line():
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # the laser (+Z) points down
    T[:3, 3] = [1600.0, 200.0, 1300.0]
    position, target = follow_view(T, standoff_mm=300.0, scan_width_mm=100.0, part_centre=np.array([1600.0, 200, 900]))
    assert np.allclose(target, [1600.0, 200.0, 1000.0])
    assert 500.0 < np.linalg.norm(position - target) < 2000.0


def test_follow_the_scanner_moves_the_camera_with_the_pose(make_app):
    app = make_app("rotary")
    c = app.controls
    c.follow_scanner.value = True
    seen = []
    real = app.scene.follow_scanner

    def spy(T, plan):
        seen.append(np.asarray(T)[:3, 3].copy())
        real(T, plan)

    app.scene.follow_scanner = spy
    for t in (1.0, 6.0):
        c.time.value = t
    c.follow_scanner.value = False
    c.time.value = 8.0
    assert len(seen) == 2 and np.linalg.norm(seen[1] - seen[0]) > 10.0
