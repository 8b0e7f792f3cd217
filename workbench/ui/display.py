"""The display of the waves' results: a plan, a robot program, a simulated scan or a new placement
is stored in the state if it is still current and drawn (scene, animator, panels) in one atomic
scene update. Called on the waves' threads; ``lock`` order: the scene's, then the state's."""

from __future__ import annotations

import contextlib
import time
from collections import deque
from typing import Any

import numpy as np
import viser

from workbench.part import Part
from workbench.plan.pipeline import Plan
from workbench.ui import panels
from workbench.ui.animator import Animator
from workbench.ui.cellscene import Placement
from workbench.ui.controls import Controls
from workbench.ui.presenter import Presenter
from workbench.ui.scene import SceneDrawer
from workbench.ui.state import (
    PLACE_ADVICE,
    PLACE_NEW_PART,
    PLACE_SEARCH,
    STAGES,
    AppState,
    PlanRequest,
    RobotRequest,
    RobotResult,
    SimResult,
)
from workbench.ui.waves import Waves

_nothing = contextlib.nullcontext

#: How many generations the latency records keep.
RECORDS_KEPT = 1000


class Display:
    """Shows what the waves deliver, dropping what a newer plan or placement made stale.

    Latency records (perf_counter() s): ``publish_times`` (plan generation -> scene update sent),
    ``latencies_ms`` (request -> scene update sent, ms), ``robot_times`` (plan generation ->
    (robot wave submitted, result drawing started, done)). ``frame_pending``: frame the camera on
    the next plan of the current part."""

    def __init__(self, server: viser.ViserServer, state: AppState, waves: Waves, scene: SceneDrawer,
                 animator: Animator, presenter: Presenter, controls: Controls, robot_enabled: bool,
                 quiet: Any = None, notify: Any = None) -> None:
        self.server = server
        self.state = state
        self.waves = waves
        self.scene = scene
        self.animator = animator
        self.presenter = presenter
        self.controls = controls
        self.robot_enabled = robot_enabled
        self.quiet = quiet  # controls.Quiet: set control values without their callbacks acting
        self.notify = notify or (lambda client, title, body, error=True: None)  # (client, title, body, error)
        waves.set_placement_callbacks(self.show_placement, self.show_place_progress)
        waves.on_progress = presenter.render_status
        self.frame_pending = True
        self.latencies_ms: deque[float] = deque(maxlen=RECORDS_KEPT)
        self.publish_times: dict[int, float] = {}
        self.robot_times: dict[int, tuple[float, float, float]] = {}

    def _current_part(self) -> Part:
        with self.state.lock:
            return self.state.part

    def show_plan(self, gen: int, plan: Plan, req: PlanRequest) -> None:
        """A plan from the geometry wave: show it if it is the newest, then start its robot wave."""
        state, scene = self.state, self.scene
        with scene.lock:
            with state.lock:
                if gen <= state.plan_generation:
                    return  # a newer plan is already shown
            start = time.perf_counter()
            with state.lock:
                if state.plan is not None and state.plan.part.key != plan.part.key:
                    scene.draw_reach_map(None)  # the map was another part's
                state.plan, state.plan_generation = plan, gen
                state.clear_acceptance()
            self._clear_robot()
            scene.clear_sim()
            with self.server.atomic():
                note = scene.draw_nodes(plan, self.controls.colour_by(), self.animator.set_path)
                scene.scanner.visible = True
                self.animator.show_pose()
            self.controls.summary.content = self.presenter.summary(plan, note)
            self.offer_setups()
            self.presenter.render_accept()
            self.presenter.render_sim_info()
            self.presenter.render_choice()
            self.presenter.render_plots()
            if self.frame_pending and plan.part is self._current_part():
                self.frame_pending = False
                scene.frame_camera(scene.cell_points(plan.part.vertices))
            self.server.flush()
            done = time.perf_counter()
            self.presenter.publish_ms = (done - start) * 1000.0
            self.latencies_ms.append((done - req.submitted) * 1000.0)
            self.publish_times[gen] = done
            if len(self.publish_times) > RECORDS_KEPT:
                self.publish_times.pop(next(iter(self.publish_times)))
        self.waves.submit_robot(*self._robot_job())
        self.presenter.render_status()

    def after_refusal(self) -> None:
        """The last good plan stays; if its robot wave was skipped (a newer request was waiting), run it."""
        with self.state.lock:
            missing = self.robot_enabled and self.state.plan is not None and self.state.current_robot_result() is None
        if missing and not self.waves.robot_worker.busy():
            self.waves.submit_robot(*self._robot_job())
        self.presenter.render_status()
        self.presenter.render_accept()

    def cancel_plan(self, client: viser.ClientHandle | None = None) -> bool:
        """Stop the plan being made (:meth:`Waves.cancel_plan`); the last good plan stays, and its robot
        stages run again if the cancelled plan had stopped them. False when nothing was being planned."""
        cancelled = self.waves.cancel_plan()
        if cancelled:
            self.notify(client, "Planning cancelled", "The last good plan stays shown.", False)
        self.after_refusal()
        return cancelled

    def show_robot(self, req: RobotRequest, program: Any, error: str | None, elapsed_s: float, drawing: float) -> None:
        """The robot wave's program: store and draw it if its plan and placement are still shown."""
        state, scene = self.state, self.scene
        gen, pgen = req.plan_generation, req.placement_generation
        with scene.lock:
            with state.lock:
                if gen != state.plan_generation or pgen != state.placement_generation:
                    return
                result = RobotResult(gen, pgen, req.placement, program, error, elapsed_s)
                state.robot_result, state.shown_setup = result, 0
            with self.server.atomic():
                if program is not None:
                    scene.draw_problems(req.plan, program)
                    self.animator.set_robot_program(req.plan, program)
                self.controls.summary.content = self.presenter.summary(req.plan, scene.stride_note)
                self.controls.robot_info.content = self.presenter.robot_info(result)
            self.offer_setups()
            self.presenter.render_placement_info()
            self.presenter.render_plots()
            self.presenter.render_accept()
            self.presenter.render_status()
            self.server.flush()
        self.robot_times[gen] = (req.submitted, drawing, time.perf_counter())
        if len(self.robot_times) > RECORDS_KEPT:
            self.robot_times.pop(next(iter(self.robot_times)))
        partial = program is not None and program.counts["lines_exported"] < program.counts["lines"]
        with state.lock:
            user = state.auto_placed is None and not state.place_pending
        if partial and user and not self.waves.custom_robot_stage:  # what the automatic placement would do
            self.waves.submit_robot(PLACE_ADVICE)

    def _show_advice(self, req: RobotRequest, result: Any, error: str | None) -> None:
        """The advice search's result for the user placement shown (the part stays): plan.json's
        ``advice`` and ``automatic`` (as ``workbench plan --placement``) and the advice in words."""
        from workbench.robot.placement import advice

        state = self.state
        self.controls.place_progress.visible = False
        with state.lock:
            state.placement_progress = None
            state.progress.pop("robot", None)
            current = state.current_robot_result()
            if (req.plan_generation, req.placement_generation) != (state.plan_generation, state.placement_generation) \
                    or current is None or current.program is None:  # fmt: skip
                return
            text = None if result is None else advice(current.program, result, "press Place automatically")
            if result is not None:
                state.placement_advice = (req.plan_generation, req.placement_generation,
                                          {"advice": text, "automatic": result.report()})  # fmt: skip
        self.controls.place_status.content = (
            f"Automatic placement search failed: {error}" if result is None
            else f"Your placement is kept: {text}." if text is not None
            else "Your placement is kept; the automatic placement finds none that exports more.")  # fmt: skip
        self.presenter.render_status()

    def show_sim(self, sgen: int, result: SimResult) -> None:
        """The simulation wave's result: store and draw it unless a newer plan or placement came."""
        state, scene = self.state, self.scene
        with scene.lock:
            with state.lock:
                stale = self.waves.sim_stale(sgen, result.plan_generation, result.placement_generation)
                publish = not stale and (result.coverage is not None or result.error is not None)
                if publish:
                    state.sim_result = result
                state.sim_running = self.waves.sim_worker.waiting()
                plan = state.plan
            if publish and plan is not None:
                with self.server.atomic():
                    scene.draw_sim_result(plan)
                    self.controls.summary.content = self.presenter.summary(plan, scene.stride_note)
            self.presenter.render_sim_info()
            self.presenter.render_plots()
            self.presenter.render_status()
            self.server.flush()

    def _robot_job(self) -> tuple[str, np.ndarray | None]:
        """The robot-wave job of the plan shown and its search's start: a new part is placed
        automatically (again on a newer plan, until a search delivers or the user places the part);
        a part the automatic placement placed is placed again on each newer plan, from the same start
        (the command line's placement and set-ups for the new lines; a part it placed before a new one
        came: the new one from that start too); a part the user placed gets the robot stages."""
        with self.state.lock:
            state = self.state
            auto = state.auto_placed
            if state.place_pending and state.plan is not None and state.plan.part is state.part:
                return PLACE_NEW_PART, None if auto is None else auto[1]
            return (STAGES, None) if auto is None else auto

    def place_automatically(self, client: viser.ClientHandle | None = None) -> bool:
        """The "Place automatically" button: queue the placement search (:data:`PLACE_SEARCH`) of
        the plan shown; False (and a notification) when there is no current plan or no robot."""
        with self.state.lock:
            ready = self.state.plan is not None and self.waves.shown_stays()
        if not (ready and self.robot_enabled):
            self.notify(client, "Not placed", "Place automatically when the plan is shown (and the robot is on).")
            return False
        self.show_place_progress(0.0, "placement: starting")
        self.waves.submit_robot(PLACE_SEARCH)
        return True

    def show_place_progress(self, fraction: float, text: str) -> None:
        """The placement search's progress (``fraction`` < 0: it stopped) in the Placement folder."""
        with self.state.lock:
            self.state.placement_progress = None if fraction < 0 else (fraction, text)
            if fraction < 0:  # the status line's progress too (the search is the robot wave's job)
                self.state.progress.pop("robot", None)
            else:
                self.state.progress["robot"] = (float(np.clip(fraction, 0.0, 1.0)), text)
        bar = self.controls.place_progress
        if fraction < 0:
            bar.visible = False
            self.presenter.render_status()
            return
        bar.value = float(np.clip(100.0 * fraction, 0.0, 100.0))
        bar.visible = True
        self.controls.place_status.content = f"*{text}*"
        self.presenter.render_status()

    def show_placement(self, req: RobotRequest, result: Any, error: str | None, elapsed_s: float) -> None:
        """The automatic placement's result: move the part there with its robot program (no second
        run of the robot stages) and draw the reachability map, if plan and placement are still shown."""
        if req.job == PLACE_ADVICE:
            self._show_advice(req, result, error)
            return
        state, scene = self.state, self.scene
        gen, pgen = req.plan_generation, req.placement_generation
        self.controls.place_progress.visible = False
        with scene.lock:
            with state.lock:
                state.placement_progress = None
                state.progress.pop("robot", None)
                if gen != state.plan_generation or pgen != state.placement_generation:
                    return
                state.place_pending = False
                if result is None:
                    state.robot_result = RobotResult(gen, pgen, req.placement, None, error, elapsed_s)
                else:
                    placement = Placement.from_pose(result.T_base_part)
                    if placement.values() == state.placement.values():
                        placement = state.placement
                    else:
                        state.placement = placement
                        state.placement_generation += 1
                    state.clear_acceptance()
                    state.placement_search, state.placement_search_generation = result, state.placement_generation
                    state.auto_placed = (req.job, req.placement.T_base_part if req.start is None else req.start)
                    state.robot_result = RobotResult(gen, state.placement_generation, placement, result.program,
                                                     None, elapsed_s, tuple(result.setups))  # fmt: skip
                state.shown_setup = 0
                robot = state.robot_result
            if result is not None:
                with self.quiet() if self.quiet is not None else _nothing():
                    for field, v in state.placement.values().items():
                        self.controls.placement(field).value = round(v, 3)
            with self.server.atomic():
                scene.move_part_node()
                scene.clear_sim()
                if robot.program is not None:
                    scene.draw_mesh(req.plan, self.controls.colour_by(), None)
                    scene.draw_problems(req.plan, robot.program)
                    self.animator.set_robot_program(req.plan, robot.program)
                if result is not None:
                    scene.draw_reach_map(result.reach_map)
                self.controls.summary.content = self.presenter.summary(req.plan, scene.stride_note)
                self.controls.robot_info.content = self.presenter.robot_info(robot)
                self.animator.show_pose()
            self.controls.place_status.content = (f"Automatic placement: {result.reason}." if result is not None
                                                  else f"Automatic placement failed: {error}")  # fmt: skip
            self.offer_setups()
            self.presenter.render_placement_info()
            self.presenter.render_plots()  # the cycle-time plot of the program the search ran
            self.presenter.render_accept()
            self.presenter.render_sim_info()
            self.presenter.render_status()
            self.server.flush()
        self.robot_times[gen] = (req.submitted, req.submitted + elapsed_s, time.perf_counter())

    def offer_setups(self) -> None:
        """The set-up selector: an option per set-up of the robot result shown, visible with two or more."""
        with self.state.lock:
            setups, k = self.state.current_setups(), self.state.setup_index()
        options = tuple(panels.setup_option(u.number, u.label, len(u.lines)) for u in setups) or ("set-up 1",)
        d = self.controls.place_setup
        with self.quiet() if self.quiet is not None else _nothing():
            if tuple(d.options) != options:
                d.options = options
            if d.value != options[k]:
                d.value = options[k]
        if d.visible != (len(setups) > 1):
            d.visible = len(setups) > 1

    def show_setup(self, index: int) -> bool:
        """Show set-up ``index`` (0: set-up 1) of the robot result shown: the part at its placement,
        its program animated, its problems, summary and Robot folder (the placement, the acceptance
        and the export stay: they hold every set-up). False when there is no such set-up."""
        state, scene = self.state, self.scene
        with scene.lock:
            with state.lock:
                if not 0 <= index < max(len(state.current_setups()), 1) or state.current_robot_result() is None:
                    return False
                state.shown_setup = index
                plan, shown = state.plan, state.shown_robot_result()
            with self.server.atomic():
                scene.move_part_node()
                scene.draw_sim_result(plan)  # the coverage of every set-up, the cloud of the one shown
                if shown.program is not None:
                    scene.draw_problems(plan, shown.program)
                    self.animator.set_robot_program(plan, shown.program)
                self.controls.summary.content = self.presenter.summary(plan, scene.stride_note)
                self.controls.robot_info.content = self.presenter.robot_info(shown)
                self.animator.show_pose()
            self.offer_setups()
            self.presenter.render_placement_info()
            self.presenter.render_sim_info()
            self.presenter.render_plots()
            self.server.flush()
        return True

    def move_part(self, placement: Placement, submit: bool = True) -> None:
        """A new placement: move the part node, drop the robot results, re-run the robot stages."""
        state, scene = self.state, self.scene
        with scene.lock:
            with state.lock:
                if placement == state.placement:
                    return
                state.place_pending = False  # a placement given by the user is kept
                state.auto_placed = None
                state.placement = placement
                state.placement_generation += 1
                state.clear_acceptance()
                plan = state.plan
            with self.server.atomic():
                scene.move_part_node()
                self._clear_robot()
                scene.clear_sim()
                if plan is not None:
                    scene.draw_mesh(plan, self.controls.colour_by(), None)
                    self.controls.summary.content = self.presenter.summary(plan, scene.stride_note)
                self.controls.robot_info.content = self.presenter.robot_info(None)
                self.animator.show_pose()
            self.offer_setups()
            self.presenter.render_placement_info()
            self.presenter.render_accept()
            self.presenter.render_sim_info()
            self.presenter.render_plots()
            self.server.flush()
        if submit:
            self.waves.submit_robot()
        self.presenter.render_status()

    def _clear_robot(self) -> None:
        """The robot results no longer fit (new plan or placement): no red marks, no joint timeline."""
        self.scene.remove("/part/problems")
        self.animator.clear_robot()

    def redraw_colours(self) -> None:
        """Redraw the plan's nodes in the colouring the panel asks for."""
        with self.scene.lock:
            plan = self.state.plan
            if plan is None:
                return
            with self.server.atomic():
                self.scene.draw_nodes(plan, self.controls.colour_by(), self.animator.set_path)
            self.server.flush()
