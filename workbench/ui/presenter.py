"""The presenter: writes the panels' text (from :mod:`workbench.ui.panels`) and the accept and
export buttons' state into the GUI handles, from the current :class:`~workbench.ui.state.AppState`."""

from __future__ import annotations

import threading
from typing import Any

import numpy as np

from workbench.plan.pipeline import Plan
from workbench.robot.cell import Cell
from workbench.ui import panels
from workbench.ui.cellscene import Placement
from workbench.ui.controls import Controls
from workbench.ui.regions import choice_text
from workbench.ui.state import AppState, RobotResult
from workbench.ui.worker import LatestWorker


class Presenter:
    """Renders every panel of ``controls`` from ``state``; each call shows the state of that moment.

    ``plan_worker`` tells whether a newer plan is on its way; ``publish_ms`` is the last scene
    update's time (ms, set by the app); ``status_text`` is the status line last shown."""

    def __init__(self, state: AppState, controls: Controls, plan_worker: LatestWorker, cell: Cell,
                 default_placement: Placement, joint_names: tuple[str, ...] | list[str], robot_note: str,
                 robot_enabled: bool) -> None:
        self.state = state
        self.controls = controls
        self.plan_worker = plan_worker
        self.cell = cell
        self.default_placement = default_placement
        self.joint_names = joint_names
        self.robot_note = robot_note
        self.robot_enabled = robot_enabled
        self.publish_ms = 0.0
        #: the robot's reach (mm) for the units hint, None without a robot
        self.reach_mm: float | None = None
        self.status_text = ""
        self._status_lock = threading.Lock()

    def render_choice(self) -> None:
        """The Regions folder's line: what the region choice leaves out."""
        with self.state.lock:
            plan, choice = self.state.plan, self.state.region_choice
        area = 0.0 if plan is None else plan.params.min_region_mm2
        self.controls.choice_info.content = choice_text(plan, choice, area)

    def summary(self, plan: Plan, note: str = "") -> str:
        """The summary of ``plan`` with its robot and simulation results when it is the plan shown."""
        with self.state.lock:
            shown = self.state.plan is plan
            result = self.state.shown_robot_result() if shown else None
            sim = self.state.current_sim_result() if shown else None
            setups, k = self.setups_lines() if shown else [], self.state.setup_index()
        return panels.summary_text(plan, note, robot_enabled=self.robot_enabled, robot_result=result, sim=sim,
                                   setups=setups, shown_setup=k)

    def setups_lines(self) -> list[str]:
        """The command line's lines on the set-ups of the result shown (workbench plan's summary);
        [] for one set-up."""
        from workbench.export.summary import setups_lines

        with self.state.lock:
            return setups_lines(self.state.placement_record() or {}) if self.state.current_setups() else []

    def robot_info(self, result: RobotResult | None) -> str:
        """The Robot folder's text for ``result`` (None: the robot wave is running)."""
        return panels.robot_info_text(self.cell, self.joint_names, robot_note=self.robot_note,
                                      robot_enabled=self.robot_enabled, result=result)

    def render_part_info(self) -> None:
        """The Part folder's line."""
        with self.state.lock:
            part, ref = self.state.part, self.state.part_ref
        width = float(self.controls.width.value)
        self.controls.part_info.content = panels.part_info_text(part, ref, width, self.reach_mm)

    def render_placement_info(self) -> None:
        """The Placement folder's line."""
        with self.state.lock:
            placement, k = self.state.placement, self.state.setup_index()
            setups = self.setups_lines()
        text = panels.placement_info_text(placement, self.default_placement, self.cell)
        if setups:
            text += ("\n\nThe part moves between set-ups (Set-up shows one):\n\n"
                     + "\n".join(f"- {panels.setups_bullet(line, k)}" for line in setups))
        if self.controls.placement_info.content != text:
            self.controls.placement_info.content = text

    def render_plots(self) -> None:
        """The coverage-per-region and cycle-time plots of the plan shown (empty while not known)."""
        with self.state.lock:
            plan, robot, sim = self.state.plan, self.state.shown_robot_result(), self.state.current_sim_result()
        for handle, (data, title) in ((self.controls.plot_coverage, panels.coverage_plot(plan, sim)),
                                      (self.controls.plot_cycle, panels.cycle_plot(robot, self.robot_enabled))):
            old = handle.data
            same = len(old) == len(data) and all(np.array_equal(a, b) for a, b in zip(old, data, strict=True))
            if handle.title != title or not same:
                handle.data, handle.title = data, title

    def render_sim_info(self) -> None:
        """The Simulation folder's text."""
        with self.state.lock:
            text = panels.sim_info_text(self.state.current_sim_result(), self.state.sim_running)
        if self.controls.sim_info.content != text:
            self.controls.sim_info.content = text

    def render_status(self) -> None:
        """Status line, progress bar and Cancel button (atomic: the last call is right). While a plan
        is being made the bar shows its planner's progress, else that of a running wave."""
        state, c = self.state, self.controls
        with self._status_lock:
            with state.lock:
                running = self.plan_worker.running()
                pending = self.plan_worker.waiting() or (
                    running is not None and running > max(state.plan_generation, state.error_generation)
                )
                plan = state.plan
                result = state.current_robot_result()
                robot_busy = self.robot_enabled and result is None and plan is not None
                text = panels.status_text(
                    plan, pending=pending, error=state.last_error,
                    error_newer=state.error_generation > state.plan_generation, robot_busy=robot_busy,
                    robot_result=result, sim_busy=state.sim_running, publish_ms=self.publish_ms,
                    cancelled=state.plan_cancelled,
                )
                busy = bool(pending or robot_busy or state.sim_running)
                waves = dict(state.progress)
                planning = waves.pop("plan", None)  # (a cancelled plan's until it reaches its checkpoint)
            if pending and planning is not None:  # the planner's checkpoints: how far, which stage
                fraction, label = planning
                text += f" ({label}: {100 * fraction:.0f}%)"
                value, animated = 100.0 * fraction, False
            elif waves and not pending:  # a wave that says how far it is: its fraction on the bar
                fraction, label = min(waves.values())
                text += f" ({label}: {100 * fraction:.0f}%)"
                value, animated = 100.0 * fraction, False
            else:
                value, animated = 100.0, True
            self.status_text = text
            if c.status.content != text:
                c.status.content = text
            if c.progress.value != value or c.progress.animated != animated:
                c.progress.value, c.progress.animated = value, animated
            if c.progress.visible != busy:
                c.progress.visible = busy
            if c.cancel_plan.visible != pending:
                c.cancel_plan.visible = pending

    def render_accept(self) -> None:
        """Accept button, export buttons and the acceptance line."""
        state = self.state
        with state.lock:
            plan = state.plan
            result = state.current_robot_result()
            accepted = (
                state.accepted_plan is not None
                and state.accepted_plan is plan
                and (not self.robot_enabled or (result is not None and state.accepted_program is result.program))
            )
            export = state.export_files if accepted else None
            pending = max(state.plan_generation, state.error_generation) < self.plan_worker.generation
            refused = not pending and state.error_generation > state.plan_generation
            cancelled = refused and state.plan_cancelled
            robot_running = self.robot_enabled and result is None
        c = self.controls
        ready = plan is not None and not pending and not refused and not robot_running
        files, notes = export if export is not None else (None, [])
        modules = [k for k in files if k.endswith(".mod")] if files is not None else []
        text = panels.accept_text(files, notes, planning=plan is None or pending, refused=refused,
                                  robot_running=robot_running, cancelled=cancelled)
        mod_label = f"Download RAPID: {len(modules)} modules (.zip)" if len(modules) > 1 else "Download program.mod"
        updates: list[tuple[Any, str, Any]] = [
            (c.accept, "disabled", not ready),
            (c.export_mod, "disabled", not (files is not None and modules)),
            (c.export_mod, "label", mod_label),
            (c.export_csv, "disabled", not accepted),
            (c.export_json, "disabled", not accepted),
            (c.export_zip, "disabled", not accepted),
            (c.accept_info, "content", text),
        ]
        for handle, attr, value in updates:
            if getattr(handle, attr) != value:
                setattr(handle, attr, value)
