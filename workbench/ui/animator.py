"""The animator: the path's timelines (the plan's, then the robot program's), the time slider, the
pose shown at a time (robot joints, scanner node, highlights, the pose line) and the play loop."""

from __future__ import annotations

import logging
import threading
import time

import numpy as np

from workbench.frames import make_pose, matrix_from_quat_wxyz, quat_wxyz_from_matrix
from workbench.plan.pipeline import Plan
from workbench.ui import draw
from workbench.ui.controls import Controls, Quiet
from workbench.ui.panels import pose_text
from workbench.ui.scene import HOUSING_COLOUR, HOUSING_PROBLEM_COLOUR, SceneDrawer
from workbench.ui.timeline import RobotPose, RobotTimeline, Timeline

log = logging.getLogger("workbench.ui")

#: Poses sent a second while playing (robot joints, scanner with its fan, highlights: one atomic update each).
ANIMATION_FPS = 30.0


class Animator:
    """Moves the scanner (and the robot) along the path shown; ``start()`` runs the play loop.

    The plan's :class:`~workbench.ui.timeline.Timeline` drives the scanner until the robot wave
    delivers a :class:`~workbench.ui.timeline.RobotTimeline`; then the robot's joints do. Errors of the
    play loop are appended to ``errors``."""

    def __init__(self, scene: SceneDrawer, controls: Controls, quiet: Quiet, errors: list[str]) -> None:
        self.scene = scene
        self.controls = controls
        self.quiet = quiet
        self.errors = errors
        self.timeline: Timeline | None = None
        self.timeline_plan: Plan | None = None
        self.robot_timeline: RobotTimeline | None = None
        self.highlight_run = -2
        self.highlight_region: tuple[object, int] | None = None
        self.housing_red = False
        self.poses_sent = 0  # show_pose updates sent (read by the tests to measure the frame rate)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._play, name="workbench-animation", daemon=True)

    # -- timelines

    def set_path(self, plan: Plan) -> Timeline:
        """A new path: its timeline, fresh highlights, the time slider's range; returns the timeline."""
        self.timeline = Timeline(plan)
        self.timeline_plan = plan
        self.highlight_run = -2
        self.highlight_region = None
        self._set_time_range(self.timeline.duration_s)
        return self.timeline

    def set_robot_program(self, plan: Plan, program: object) -> None:
        """The robot wave's program for ``plan``: the joints' timeline takes over (under the scene lock)."""
        lines = self.timeline.lines if self.timeline_plan is plan and self.timeline is not None else None
        robot = self.scene.display_robot
        self.robot_timeline = RobotTimeline(plan, program, robot.velocity_limits, lines)
        self._set_time_range(self.robot_timeline.duration_s)
        self.show_pose()

    def clear_robot(self) -> None:
        """The robot program no longer fits (new plan or placement): back to the plan's timeline."""
        if self.robot_timeline is not None:
            self.robot_timeline = None
            if self.timeline is not None:
                self._set_time_range(self.timeline.duration_s)

    def active_timeline(self) -> Timeline | RobotTimeline | None:
        """The robot's timeline when there is one, else the plan's (None before the first plan)."""
        return self.robot_timeline if self.robot_timeline is not None else self.timeline

    def _set_time_range(self, duration_s: float) -> None:
        c = self.controls
        duration = max(duration_s, 0.01)
        t = min(float(c.time.value), duration)
        with self.quiet():
            top = round(duration + 0.005, 2)
            if c.time.max != top:
                c.time.max = top
            c.time.value = round(t, 2)

    # -- the pose

    def show_pose(self, t: float | None = None) -> None:
        """Put the robot, the scanner and the highlights at time ``t`` (s; default: the time slider's)."""
        scene = self.scene
        t = float(self.controls.time.value) if t is None else t
        with scene.lock:
            robot_tl = self.robot_timeline
            tl = self.active_timeline()
            plan = self.timeline_plan
            if tl is None or plan is None:
                return
            pose = tl.pose_at(t)
            with scene.state.lock:
                T_part = scene.state.part_pose()
            T_scanner_part = make_pose(matrix_from_quat_wxyz(pose.wxyz), pose.position)
            held, q = False, None
            if robot_tl is not None and isinstance(pose, RobotPose):
                held, q = pose.held or pose.q is None, pose.q
            if q is not None and not held:
                T_scanner = scene.display_robot.fk(q) @ np.asarray(scene.cell.T_flange_scanner, dtype=float)
            else:  # the scanner where the plan wants it (the robot, if any, holds its last reachable joints)
                T_scanner = T_part @ T_scanner_part
            with scene.server.atomic():  # the joints, the scanner (its fan) and the highlights in one update
                if q is not None:
                    scene.set_robot_q(q)
                scene.scanner.position = tuple(T_scanner[:3, 3])
                scene.scanner.wxyz = tuple(quat_wxyz_from_matrix(T_scanner[:3, :3]))
                if held != self.housing_red:
                    self.housing_red = held
                    scene.housing.color = HOUSING_PROBLEM_COLOUR if held else HOUSING_COLOUR
                if pose.run != self.highlight_run:
                    self.highlight_run = pose.run
                    scene.segments("/part/current_line", tl.run_segments(pose.run), draw.HIGHLIGHT_COLOUR, 6.0)
                layers = plan.layers.layers
                region = layers[pose.layer].region if 0 <= pose.layer < len(layers) else -1
                key = (plan.segmentation, region)
                last = self.highlight_region
                if last is None or last[0] is not key[0] or last[1] != region:
                    self.highlight_region = key
                    scene.segments("/part/current_region", draw.region_boundary(plan, region), draw.HIGHLIGHT_COLOUR, 4.0)
                if self.controls.follow_scanner.value:
                    scene.follow_scanner(T_scanner, plan)
            self.poses_sent += 1
            text = pose_text(pose, region, t, tl.duration_s, held=held,
                             robot_running=scene.robot_enabled and robot_tl is None)
            if self.controls.pose_info.content != text:
                self.controls.pose_info.content = text

    # -- the play loop

    def start(self) -> None:
        """Start the play loop (a daemon thread stepping the time slider at ANIMATION_FPS)."""
        self._thread.start()

    def stop(self) -> None:
        """Stop the play loop (waits for it unless called from it)."""
        self._stop.set()
        if threading.current_thread() is not self._thread and self._thread.is_alive():
            self._thread.join(2.0)

    def _play(self) -> None:
        period = 1.0 / ANIMATION_FPS
        last = next_due = time.perf_counter()
        while True:  # a fixed schedule: a late step is made up (up to 3 behind), so the rate holds
            next_due = max(next_due + period, time.perf_counter() - 3 * period)
            if self._stop.wait(max(0.0, next_due - time.perf_counter())):
                break
            now = time.perf_counter()
            dt, last = now - last, now
            try:
                c = self.controls
                tl = self.active_timeline()
                if not c.play.value or tl is None or tl.duration_s <= 0:
                    continue
                t = float(c.time.value) + dt * float(c.speed.value)
                if t > tl.duration_s:
                    t = 0.0
                c.time.value = round(t, 2)  # its callback moves the robot and the scanner
            except Exception as exc:  # never let the animation thread die silently
                log.exception("animation step failed")
                self.errors.append(f"animation: {type(exc).__name__}: {exc}")
                self._stop.wait(1.0)
