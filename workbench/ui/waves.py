"""The workbench's background waves (no viser), each on its own :class:`LatestWorker`:

* geometry: plan a request (the pipeline with its stage cache, or a comparison planner), its
  progress from the planner's checkpoints (:mod:`workbench.progress`); a newer request that plans
  otherwise, or :meth:`Waves.cancel_plan`, stops it at its next checkpoint (the last good plan stays);
* robot: the robot stages (IK, collisions with path repairs, timing) of a published plan at the
  current placement, cancelled when a newer plan or placement makes it useless;
* simulation: the scanner's profiles of the robot program against the part, the coverage and the
  cloud assembled through the joints.

A wave computes; what to do with its result (draw it, or drop it as stale) is the app's callbacks'
job, called on the wave's thread: ``on_plan(gen, plan, request)``, ``on_refused()``,
``on_robot(request, program, error, elapsed_s, drawing_started)``, ``on_sim(sim_generation, result)``.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from workbench.errors import WorkbenchError
from workbench.params import ScanParams
from workbench.plan.alternatives import plan
from workbench.plan.pipeline import Pipeline, Plan
from workbench.progress import Cancelled, Progress, listening, no_progress
from workbench.robot.cell import Cell
from workbench.robot.errors import RobotCancelled
from workbench.ui import draw
from workbench.ui.state import STAGES, AppState, PlanRequest, RobotRequest, RobotStage, SimRequest, SimResult
from workbench.ui.worker import LatestWorker

log = logging.getLogger("workbench.ui")
#: The progress bar is redrawn at most this often (s).
PROGRESS_INTERVAL_S = 0.1
WAVE_LABELS = {"plan": "planning", "robot": "robot stages", "sim": "simulating the scan"}
#: What the page says about an unexpected error (its traceback goes to the server log).
INTERNAL_ERROR_TEXT = "could not plan this setting; the last good plan is kept; details in the server log"
#: What the page says after the Cancel button stopped planning.
CANCELLED_TEXT = "the last good plan stays shown (its settings are in the summary below); change a setting to plan again"


class Waves:
    """The three workers and their jobs over one :class:`AppState`.

    ``robot_stage`` defaults to :func:`workbench.robot.program.run_robot_stages` in ``cell`` with
    the robot wave's own RobotModel. Unexpected exceptions are appended to ``errors``."""

    def __init__(
        self, state: AppState, cell: Cell, *, robot_enabled: bool, robot_stage: RobotStage | None,
        errors: list[str],
        on_plan: Callable[[int, Plan, PlanRequest], None],
        on_refused: Callable[[], None],
        on_robot: Callable[[RobotRequest, Any, str | None, float, float], None],
        on_sim: Callable[[int, SimResult], None],
    ) -> None:
        from workbench.robot.kinematics import RobotModel

        self.state = state
        self.cell = cell
        self.robot_enabled = robot_enabled
        self.errors = errors
        self._on_plan, self._on_refused, self._on_robot, self._on_sim = on_plan, on_refused, on_robot, on_sim
        self._on_place: Callable[[RobotRequest, Any, str | None, float], None] | None = None
        self._on_place_progress: Callable[[float, str], None] = lambda fraction, text: None
        self.custom_robot_stage = robot_stage is not None
        self._pipeline = Pipeline()
        # One RobotModel per thread that uses one (pinocchio data is not thread-safe).
        self._robot_model = RobotModel.from_cell(cell) if robot_enabled else None
        self._robot_stage: RobotStage = robot_stage or self._default_robot_stage
        self._sim_robot: Any | None = None
        self._lock = threading.Lock()
        self.plan_worker = LatestWorker("plan", self._plan_job)
        self.robot_worker = LatestWorker("robot", self._robot_job)
        self.sim_worker = LatestWorker("sim", self._sim_job)
        #: called (throttled) when a wave's progress (``state.progress``) changes
        self.on_progress: Callable[[], None] = lambda: None
        self._robot_progress: Progress = no_progress
        self._progress_shown = 0.0
        #: plans of this generation and older stop at their next checkpoint (the Cancel button)
        self._cancelled_upto = 0

    def _progress(self, wave: str, first: str = "") -> Progress:
        """The Progress listener of ``wave`` ("plan", "robot", "sim"): into ``state.progress``, then
        redrawn; it starts at 0 with ``first`` (default: the wave's name)."""

        def listen(fraction: float, label: str) -> None:
            with self.state.lock:
                self.state.progress[wave] = (float(fraction), label)
            now = time.perf_counter()
            if now - self._progress_shown >= PROGRESS_INTERVAL_S:
                self._progress_shown = now
                self.on_progress()

        listen(0.0, first or WAVE_LABELS[wave])
        return listen

    def _progress_done(self, wave: str) -> None:
        with self.state.lock:
            self.state.progress.pop(wave, None)

    # -- control

    def set_placement_callbacks(self, on_place: Callable[[RobotRequest, Any, str | None, float], None],
                                on_progress: Callable[[float, str], None]) -> None:  # fmt: skip
        """Where the placement search's result ``(request, PlacementResult | None, error, elapsed_s)``
        and progress ``(fraction, text; fraction < 0: stopped)`` go (both on the robot wave's thread)."""
        self._on_place, self._on_place_progress = on_place, on_progress

    def submit_plan(self, request: PlanRequest) -> int:
        """Queue a re-plan (the latest request wins); returns its generation."""
        return self.plan_worker.submit(request)

    def cancel_plan(self) -> bool:
        """Stop planning: the waiting request is dropped, the running plan stops at its next
        checkpoint, and the last good plan stays (with :data:`CANCELLED_TEXT`). False when
        nothing was being planned."""
        state = self.state
        with state.lock:  # (requests are submitted under it: none slips in between)
            dropped = self.plan_worker.drop_waiting()
            running, newest = self.plan_worker.running(), self.plan_worker.generation
            if not dropped and (running is None or running <= max(state.plan_generation, state.error_generation)):
                return False
            with self._lock:
                self._cancelled_upto = newest
            state.record_refusal(newest, CANCELLED_TEXT, cancelled=True)
        log.info("planning cancelled (generation %d)", newest)
        return True

    def plan_superseded(self, generation: int) -> bool:
        """True when a plan newer than ``generation`` is on its way (submitted, not refused or cancelled)."""
        with self.state.lock:
            settled = self.state.error_generation >= self.plan_worker.generation
        return self.plan_worker.is_stale(generation) and not settled

    def submit_robot(self, job: str = STAGES, start: np.ndarray | None = None) -> None:
        """Queue a robot-wave ``job`` (default: the robot stages) of the state's plan at its placement
        (nothing without robot or plan); a placement search starts from ``start`` (4, 4 mm; default:
        the placement shown). A placement search needs the default robot stage (not a
        ``robot_stage`` hook) and a placement callback; otherwise the robot stages run."""
        if not self.robot_enabled:
            return
        if job != STAGES and (self.custom_robot_stage or self._on_place is None):
            job = STAGES
        state = self.state
        with state.lock:
            plan = state.plan
            if plan is None:
                return
            request = RobotRequest(
                state.plan_generation, plan, state.placement_generation, state.placement, time.perf_counter(), job,
                None if start is None else np.array(start, dtype=float),
            )
        self.robot_worker.submit(request)

    def submit_sim(self, request: SimRequest) -> None:
        """Queue the simulation of a robot program."""
        self.sim_worker.submit(request)

    def shown_is_current(self) -> bool:
        """True when the plan shown is that of the latest request (nothing being planned).
        Call under the state's lock."""
        return (
            self.state.plan is not None
            and not self.plan_worker.busy()
            and self.state.plan_generation == self.plan_worker.generation
        )

    def shown_stays(self) -> bool:
        """True when nothing is being planned: the plan shown stays (the latest request's, or the last
        good one after a refusal or a cancel). Call under the state's lock."""
        state = self.state
        settled = max(state.plan_generation, state.error_generation) >= self.plan_worker.generation
        return state.plan is not None and not self.plan_worker.busy() and settled

    def sim_stale(self, sim_generation: int, plan_generation: int, placement_generation: int) -> bool:
        """True when a newer plan, placement or simulation request makes a simulation useless."""
        outdated = self.state.is_outdated(plan_generation, placement_generation)
        return outdated or self.sim_worker.is_stale(sim_generation)

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Wait until every wave is idle (nothing running or waiting); False on timeout (s)."""
        deadline = time.monotonic() + timeout
        workers = (self.plan_worker, self.robot_worker, self.sim_worker)
        while True:
            if deadline - time.monotonic() <= 0:
                return False
            for w in workers:
                if not w.wait_idle(max(0.0, deadline - time.monotonic())):
                    return False
            if not any(w.busy() for w in workers):
                return True

    def stop(self) -> None:
        """Stop the three workers."""
        self.plan_worker.stop()
        self.robot_worker.stop()
        self.sim_worker.stop()

    # -- the geometry wave

    def _stop_plan(self, gen: int, req: PlanRequest) -> bool:
        """True when plan ``gen`` of ``req`` is useless: cancelled, or a newer request waits that
        plans otherwise (one that plans the same, e.g. another profile rate, lets it finish)."""
        with self._lock:
            if gen <= self._cancelled_upto:
                return True
        waiting = self.plan_worker.waiting_request()
        return waiting is not None and waiting[0] > gen and not waiting[1].plans_as(req)

    def _plan_job(self, gen: int, req: PlanRequest) -> None:
        say = self._progress("plan", f"{req.method}: starting")

        def checkpoint(fraction: float, label: str) -> None:
            if self._stop_plan(gen, req):
                raise Cancelled(f"plan {gen} stopped")
            say(fraction, label)

        try:
            try:
                params = ScanParams(**req.values)
                with listening(checkpoint):
                    result = plan(req.part, params, req.method, pipeline=self._pipeline)
            finally:
                self._progress_done("plan")
            with self._lock:
                if gen <= self._cancelled_upto:
                    raise Cancelled(f"plan {gen} finished after it was cancelled")
            self._on_plan(gen, result, req)
        except Cancelled as exc:
            log.info("%s", exc)
            self.on_progress()
        except WorkbenchError as exc:
            self.state.record_refusal(gen, str(exc))
            log.info("plan %d refused: %s", gen, exc)
            self._on_refused()
        except Exception as exc:
            log.exception("planning failed")
            self.errors.append(f"{type(exc).__name__}: {exc}")
            self.state.record_refusal(gen, INTERNAL_ERROR_TEXT, internal=True)
            self._on_refused()

    # -- the robot wave

    def _default_robot_stage(self, plan: Plan, T_base_part: np.ndarray, cancelled: Callable[[], bool]) -> Any:
        from workbench.robot.program import run_robot_stages

        return run_robot_stages(plan, self.cell, self._robot_model, T_base_part=T_base_part, cancelled=cancelled,
                                progress=self._robot_progress)

    def _robot_job(self, rgen: int, req: RobotRequest) -> None:
        gen, pgen = req.plan_generation, req.placement_generation

        def cancelled() -> bool:
            outdated = self.state.is_outdated(gen, pgen)
            return outdated or self.plan_superseded(gen) or self.robot_worker.is_stale(rgen)

        if cancelled():
            return  # a newer plan or placement is on its way and brings its own robot wave
        if req.job != STAGES:
            self._place_job(req, cancelled)
            return
        start = time.perf_counter()
        program, error = None, None
        self._robot_progress = self._progress("robot")
        try:
            program = self._robot_stage(req.plan, req.placement.T_base_part, cancelled)
        except RobotCancelled:
            self._progress_done("robot")
            return  # superseded: the newer request's wave draws its own results
        except WorkbenchError as exc:
            error = str(exc)
        except Exception as exc:
            log.exception("robot stages failed")
            self.errors.append(f"robot stages: {type(exc).__name__}: {exc}")
            error = "unexpected error in the robot stages; details in the server log"
        elapsed = time.perf_counter() - start
        self._progress_done("robot")
        self._on_robot(req, program, error, elapsed, time.perf_counter())

    def _place_job(self, req: RobotRequest, cancelled: Callable[[], bool]) -> None:
        """The automatic placement (robot/placement.py) from the placement shown, with progress."""
        from workbench.robot.placement import PlacementSettings, auto_place
        from workbench.ui.state import PLACE_ADVICE, PLACE_NEW_PART

        start = time.perf_counter()
        result, error, program = None, None, None
        if req.job == PLACE_ADVICE:  # from the user placement's program, run (as workbench plan --placement)
            with self.state.lock:
                current = self.state.current_robot_result()
            program = None if current is None else current.program
            if program is None:
                return
        # the command line's settings: several set-ups (the part moved) when one placement cannot run every line
        settings = PlacementSettings(keep_complete_start=req.job == PLACE_NEW_PART)
        try:
            result = auto_place(req.plan, self.cell, self._robot_model, settings=settings,
                                start=req.placement.T_base_part if req.start is None else req.start,
                                start_program=program, progress=self._on_place_progress,
                                cancelled=cancelled)  # fmt: skip
        except RobotCancelled:
            self._on_place_progress(-1.0, "")
            return
        except WorkbenchError as exc:
            error = str(exc)
        except Exception as exc:
            log.exception("placement search failed")
            self.errors.append(f"placement search: {type(exc).__name__}: {exc}")
            error = f"internal error {type(exc).__name__}: {exc}"
        assert self._on_place is not None
        self._on_place(req, result, error, time.perf_counter() - start)

    # -- the simulation wave

    def _caster(self, mesh: Any) -> Any:
        """The RayCaster of the refined mesh (the shared cache: the robot stages' occlusion check
        builds the same one, and re-simulating is cheap)."""
        from workbench.plan.visibility import cached_caster

        return cached_caster(mesh)

    def _assemble_cloud(self, scan: Any, program: Any) -> tuple[np.ndarray | None, int, int, str]:
        """The simulated cloud in the base frame through the robot's joints, subsampled for display:
        (points (n, 3) mm or None, points assembled, display stride, why there is none)."""
        from workbench.robot.kinematics import RobotModel
        from workbench.sim.assemble import CloudError, assemble_program

        if self._sim_robot is None:  # the simulation thread's own model (pinocchio data is per thread)
            self._sim_robot = RobotModel.from_cell(self.cell)
        try:
            cloud = assemble_program(scan, program, self._sim_robot)
        except CloudError as exc:
            return None, 0, 1, str(exc)
        points, stride = draw.subsample_cloud(cloud.points)
        return points, len(cloud), stride, ""

    def _sim_job(self, sgen: int, req: SimRequest) -> None:
        """Every set-up's profiles (set-up 1: ``req.program``), the coverage of them all together (as
        ``workbench simulate``, :mod:`workbench.sim.setups`) and each set-up's cloud at its placement."""

        def stale() -> bool:
            return self.sim_stale(sgen, req.plan_generation, req.placement_generation)

        start = time.perf_counter()
        coverage, clouds, rows, error, profiles = None, [], [], None, 0
        try:
            if not stale():
                from workbench.sim.coverage import measure_coverage
                from workbench.sim.scanner import LineScanner, simulate_program
                from workbench.sim.setups import setup_scans, simulate_setups

                caster = self._caster(req.plan.mesh)
                scanner = LineScanner.from_params(req.plan.params)
                n = max(len(req.setups), 1)
                say = self._progress("sim")
                scan = simulate_program(req.program, caster, scanner,
                                        progress=lambda f, text: say(f / n, text))  # fmt: skip
                scans, programs = [scan], [req.program]
                if n > 1 and not stale():
                    scans = setup_scans(req.setups, scan, caster, scanner,
                                        progress=lambda f, text: say((1 + f * (n - 1)) / n, text))  # fmt: skip
                    programs = [u.program for u in req.setups]
                profiles = sum(s.profiles for s in scans)
                if not stale():
                    coverage = measure_coverage(req.plan, scan, req.program, caster=caster)
                    if n > 1:
                        coverage, rows = simulate_setups(req.plan, req.setups, scan, coverage, caster, scanner,
                                                         scans=scans)  # fmt: skip
                for s, p in zip(scans, programs, strict=True):
                    if stale():
                        break
                    clouds.append(self._assemble_cloud(s, p))
        except WorkbenchError as exc:
            error = str(exc)
        except Exception as exc:
            log.exception("simulation failed")
            self.errors.append(f"simulation: {type(exc).__name__}: {exc}")
            error = "unexpected error in the simulation; details in the server log"
        elapsed = time.perf_counter() - start
        self._progress_done("sim")
        k = req.setup if req.setup < len(clouds) else 0
        cloud, n_points, stride, note = clouds[k] if clouds else (None, 0, 1, "")
        result = SimResult(req.plan_generation, req.placement_generation, coverage, cloud, n_points, stride, note,
                           profiles, error, elapsed, k, tuple(clouds) if len(clouds) > 1 else (), tuple(rows))
        self._on_sim(sgen, result)
