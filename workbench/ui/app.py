"""The browser workbench: a thin viser layer over the planning pipeline and the robot stages.

``serve()`` starts a viser server on a part (default: the airfoil) in the robot cell (default: the
IRB 6640 cell file) and prints its URL. :class:`WorkbenchApp` wires the pieces of ``workbench.ui``
together and gives them callbacks:

* :mod:`~workbench.ui.state` holds what is shown with generation counters (a result is shown only
  while its generations are current); :mod:`~workbench.ui.waves` runs the geometry wave (latest
  values win), the robot wave (and the automatic placement) and, on request, the simulation wave;
* :mod:`~workbench.ui.library` reads parts; :mod:`~workbench.ui.controls` builds the GUI handles,
  :mod:`~workbench.ui.scene` draws, :mod:`~workbench.ui.animator` moves the scanner and the robot.

The UI never computes plan geometry; export is :func:`workbench.export.outputs.program_files` (the
CLI's files). Scene and GUI are global on the server: every tab shows and changes one state (a
reload reconnects to it) unless :mod:`~workbench.ui.roles` runs the presenter mode; notifications
and downloads go to the client that asked.
"""

from __future__ import annotations

import functools
import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import viser

from workbench.errors import PartError, WorkbenchError
from workbench.export.downloads import zip_files
from workbench.export.outputs import program_files
from workbench.frames import UNIT_TO_MM
from workbench.part import Part
from workbench.plan.alternatives import DEFAULT_METHOD
from workbench.plan.pipeline import Plan
from workbench.robot.cell import Cell, load_cell
from workbench.robot.solver import reach_bound_mm
from workbench.ui.animator import Animator
from workbench.ui.cellscene import PLACEMENT_FIELDS, Placement
from workbench.ui.controls import EXPORTS, SLIDERS, Controls, Quiet, build_controls, check_session
from workbench.ui.display import Display
from workbench.ui.library import BENCH_NAMES, MAX_UPLOAD_MB, PartLibrary, UploadRefused
from workbench.ui.picker import RegionPicker
from workbench.ui.presenter import Presenter
from workbench.ui.record import save_demo
from workbench.ui.regions import RegionChoiceState
from workbench.ui.roles import install_roles
from workbench.ui.scene import SceneDrawer
from workbench.ui.session import UI_PARAMS, PartRef, Session, session_from_json, session_to_json
from workbench.ui.state import AppState, Notice, PlanRequest, RobotResult, RobotStage, SimRequest, SimResult
from workbench.ui.waves import Waves

log = logging.getLogger("workbench.ui")

__all__ = ["WorkbenchApp", "serve"]


class WorkbenchApp:
    """The workbench on one viser server; constructible in-process for tests.

    GUI handles are in ``controls`` (:class:`~workbench.ui.controls.Controls`:
    ``controls.theta_t.value = 40`` re-plans, ``controls.place_x.value = 1800`` re-runs the robot
    stages only). The current plan is ``plan`` (the last good one) and its robot program ``program``
    (None while the robot wave runs); the accepted pair is ``accepted_plan``/``accepted_program``;
    the status line text is ``status_text`` and the last planning error ``last_error``.
    ``notifications``/``downloads`` record what was sent to clients (also when no client exists, as
    in-process). ``errors`` collects unexpected exceptions (there should be none).

    ``robot=False``: the geometry only (no robot wave, no robot drawn; export: the core's program.csv
    and plan.json). ``cell``: default :func:`workbench.robot.cell.load_cell`; ``method``: the first planner.
    """

    def __init__(
        self,
        part_spec: str | None = None,
        host: str = "127.0.0.1",
        port: int = 8080,
        units: str = "mm",
        *,
        max_upload_mb: float = MAX_UPLOAD_MB,
        robot: bool = True,
        cell: Cell | None = None,
        robot_stage: RobotStage | None = None,
        verbose: bool = False,
        present: bool = False,
        presenter_key: str | None = None, method: str = DEFAULT_METHOD,
    ) -> None:
        if units not in UNIT_TO_MM:
            raise PartError(f"unknown length unit {units!r}: use one of {', '.join(UNIT_TO_MM)}")
        from workbench.robot.kinematics import RobotModel

        self.max_upload_mb = float(max_upload_mb)
        self.cell: Cell = cell if cell is not None else load_cell()
        self.robot_enabled = bool(robot)
        self.default_placement = Placement.from_pose(self.cell.T_base_part)
        self.library = PartLibrary(max_upload_mb)
        part, ref = self.library.initial(part_spec, units)
        self.state = AppState(part, ref, self.default_placement)
        self._quiet = Quiet()
        self.notifications: deque[Notice] = deque(maxlen=200)
        self.downloads: deque[tuple[str, bytes]] = deque(maxlen=20)
        self.errors: list[str] = []

        self._ready = threading.Event()  # callbacks do nothing until the app is built
        # Workers first: a browser may connect (and move a slider) as soon as the server runs.
        self.waves = Waves(
            self.state, self.cell, robot_enabled=self.robot_enabled, robot_stage=robot_stage, errors=self.errors,
            on_plan=lambda *a: self.display.show_plan(*a), on_refused=lambda: self.display.after_refusal(),
            on_robot=lambda *a: self.display.show_robot(*a), on_sim=lambda *a: self.display.show_sim(*a))
        self.server = viser.ViserServer(host=host, port=port, label="Scan-path workbench", verbose=verbose)
        self.host, self.port = host, self.server.get_port()
        self._connected = threading.Event()
        self.server.on_client_connect(lambda client: self._connected.set())
        self.server.initial_camera.near = 10.0
        self.server.initial_camera.far = 200_000.0
        self.server.scene.set_up_direction("+z")
        self.controls: Controls = build_controls(
            self.server.gui, part_options=self.library.options(), part_label=ref.label, units=units,
            max_upload_mb=self.max_upload_mb, placement=self.default_placement.values(),
            robot_enabled=self.robot_enabled, face_types=part.brep is not None, method=method,
        )
        self._wire(self.controls)
        self.roles = install_roles(self.server, self.controls, present, presenter_key)
        self.scene = SceneDrawer(self.server, self.cell, RobotModel.from_cell(self.cell), self.state,
                                 self.controls, self.robot_enabled)
        self.animator = Animator(self.scene, self.controls, self._quiet, self.errors)
        self.picker = RegionPicker(self.state, self.controls, self._quiet, self.request_replan, self._notify,
                                   self.roles.is_presenter)
        self.scene.on_part_click = self._guard(self.picker.on_click)
        self.presenter = Presenter(self.state, self.controls, self.waves.plan_worker, self.cell, self.default_placement,
                                   self.scene.display_robot.joint_names, self.scene.robot_note, self.robot_enabled)
        self.display = Display(self.server, self.state, self.waves, self.scene, self.animator, self.presenter,
                               self.controls, self.robot_enabled, self._quiet, self._notify)
        #: Latency records (see :class:`~workbench.ui.display.Display`), read by the browser benchmark.
        self.latencies_ms, self.publish_times, self.robot_times = (
            self.display.latencies_ms, self.display.publish_times, self.display.robot_times)
        self.scene.frame_camera(self.scene.cell_points(part.vertices))
        self.presenter.reach_mm = reach_bound_mm(self.scene.display_robot) if self.robot_enabled else None
        self.presenter.render_part_info()
        self.presenter.render_placement_info()
        self.animator.start()
        self._ready.set()
        self.request_replan("start")

    # ------------------------------------------------------------------------------ public API

    @property
    def url(self) -> str:
        """The address to open in a browser."""
        host = "localhost" if self.host in ("0.0.0.0", "::") else self.host
        return f"http://{host}:{self.port}"

    @property
    def part(self) -> Part:
        """The current part."""
        with self.state.lock:
            return self.state.part

    @property
    def part_ref(self) -> PartRef:
        """Where the current part came from."""
        with self.state.lock:
            return self.state.part_ref

    @property
    def placement(self) -> Placement:
        """The part's placement in the cell (T_base_part, mm)."""
        with self.state.lock:
            return self.state.placement

    @property
    def plan(self) -> Plan | None:
        """The plan shown (the last good one), or None before the first."""
        return self.state.plan

    @property
    def plan_generation(self) -> int:
        """The generation of the plan shown."""
        return self.state.plan_generation

    @property
    def accepted_plan(self) -> Plan | None:
        """The accepted plan (None: nothing accepted, or a change cleared it)."""
        return self.state.accepted_plan

    @property
    def accepted_program(self) -> Any | None:
        """The accepted plan's RobotProgram (None without the robot or when nothing is accepted)."""
        return self.state.accepted_program

    @property
    def last_error(self) -> str | None:
        """The newest planning refusal's message."""
        return self.state.last_error

    @property
    def status_text(self) -> str:
        """The status line last shown (markdown)."""
        return self.presenter.status_text

    @property
    def robot_result(self) -> RobotResult | None:
        """The robot wave's result for the plan and placement shown (None while it runs)."""
        with self.state.lock:
            return self.state.current_robot_result()

    @property
    def program(self) -> Any | None:
        """The RobotProgram of the plan and placement shown (None while the robot wave runs)."""
        result = self.robot_result
        return None if result is None else result.program

    @property
    def sim_result(self) -> SimResult | None:
        """The simulated scan of the plan and placement shown (None: not simulated, or stale)."""
        with self.state.lock:
            return self.state.current_sim_result()

    @property
    def coverage(self) -> Any | None:
        """The Coverage shown (``workbench.sim.coverage.Coverage``), or None."""
        r = self.sim_result
        return None if r is None else r.coverage

    @property
    def export_files(self) -> tuple[dict[str, str], list[str]] | None:
        """(files, notes) of the accepted plan: exactly ``program_files(accepted_plan, accepted_program)``."""
        with self.state.lock:
            return self.state.export_files

    @property
    def _handles(self) -> dict[str, Any]:  # the scene's nodes by name (read by the browser tests)
        return self.scene.handles

    @property
    def _timeline(self) -> Any | None:  # the plan's timeline (read by the browser tests)
        return self.animator.timeline

    def simulate(self, client: viser.ClientHandle | None = None) -> bool:
        """Simulate the scan of the plan shown with its robot program (off the callback thread), every
        set-up at its placement: coverage colours on the part and the coverage in the summary (of all
        set-ups together, as ``workbench simulate``), the simulated cloud of the set-up shown. False
        (and a notification) when there is nothing to simulate yet."""
        state = self.state
        with state.lock:
            plan = state.plan
            current = self.waves.shown_stays()  # (after a refusal or a cancel too: the plan shown stays)
            result, setup = state.current_robot_result(), state.setup_index()  # every set-up; the one shown's cloud
            gen, pgen = state.plan_generation, state.placement_generation
        why = None
        if plan is None or not current:
            why = "the plan is still being made; simulate when it is shown"
        elif not self.robot_enabled:
            why = "the simulation runs the robot program, and the robot stages are off"
        elif result is None:
            why = "the robot stages are still running; simulate when they finish"
        elif result.program is None:
            why = f"the robot stages failed ({result.error}): there is no program to simulate"
        if why is not None:
            self._notify(client, "Not simulated", why)
            return False
        with state.lock:
            state.sim_running = True
            setups = state.current_setups()
            self.waves.submit_sim(SimRequest(gen, plan, pgen, result.program, time.perf_counter(), setup, setups))
        self.presenter.render_sim_info()
        self.presenter.render_status()
        return True

    def set_placement(self, client: viser.ClientHandle | None = None, **values: float) -> None:
        """Move the part in the cell (x_mm, y_mm, z_mm, rz_deg; the rest stay) through the
        placement controls: the robot stages re-run, the geometry does not."""
        unknown = set(values) - {f for f, *_ in PLACEMENT_FIELDS}
        if unknown:
            raise ValueError(f"unknown placement field(s) {', '.join(sorted(unknown))}")
        with self._quiet():
            for field, v in values.items():
                self.controls.placement(field).value = float(v)
        self._on_placement(client)

    def show_setup(self, number: int) -> bool:
        """Show set-up ``number`` (1-based) of the automatic placement shown, as its selector does:
        the part at that set-up's placement with its program; False when there is no such set-up."""
        return self.display.show_setup(int(number) - 1)

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Wait until every wave is idle (planning, robot stages, simulation; nothing waiting);
        False on timeout (s)."""
        return self.waves.wait_idle(timeout)

    def wait_connected(self, timeout: float = 30.0) -> bool:
        """Wait until a browser has registered with the server (its WebGL client is running)."""
        return self._connected.wait(timeout)

    def current_values(self) -> dict[str, Any]:
        """The ScanParams values the panel shows now (with the region choice)."""
        from workbench.plan.housing import housing_numbers_for

        housing = housing_numbers_for(self.cell.scanner_housing)  # a custom cell's scanner (empty: shipped)
        return {**self.controls.scan_values(), **self.picker.values(), "scanner_housing": housing}

    def request_replan(self, reason: str = "") -> int:
        """Snapshot the controls and the part and queue a re-plan; returns its generation."""
        with self.state.lock:
            request = PlanRequest(part=self.state.part, part_ref=self.state.part_ref, values=self.current_values(),
                                  submitted=time.perf_counter(), reason=reason, method=str(self.controls.method.value))
            gen = self.waves.submit_plan(request)
        self.presenter.render_status()
        self.presenter.render_accept()
        return gen

    def cancel_plan(self, client: viser.ClientHandle | None = None) -> bool:
        """The Cancel button: stop the plan being made; the last good plan stays. False: nothing was planned."""
        return self.display.cancel_plan(client)

    def stop(self) -> None:
        """Stop the animation, the workers and the server (frees the port)."""
        self.animator.stop()
        self.roles.stop()
        self.waves.stop()
        self.server.stop()

    # -- parts

    def select_benchmark(self, name: str, client: viser.ClientHandle | None = None) -> bool:
        """Switch to the benchmark part ``name`` and plan; False (and a notification) if unknown."""
        if name not in BENCH_NAMES:
            self._notify(client, "Unknown part", f"{name!r} is not a benchmark part: {', '.join(BENCH_NAMES)}")
            return False
        self._set_part(self.library.benchmark(name), PartRef("benchmark", name), client)
        return True

    def load_upload(self, name: str, content: bytes, client: viser.ClientHandle | None = None) -> bool:
        """An uploaded mesh or CAD file: check, parse in the panel's units, plan. False (and a
        notification) if it is refused; the current part and plan stay."""
        try:
            part, ref = self.library.upload(name, content, str(self.controls.units.value))
        except UploadRefused as exc:
            self._notify(client, "Upload refused", str(exc))
            return False
        self._set_part(part, ref, client)
        self._notify(client, "Part loaded", f"{name}: {part.facet_count:,} facets; planning.", error=False)
        return True

    # -- accept, export, session

    def accept(self, client: viser.ClientHandle | None = None) -> bool:
        """Accept the plan shown, if it is the plan of the current controls and its robot wave has
        finished; computes the export files (program_files: the CLI's files) and enables export."""
        state = self.state
        with state.lock:
            plan = state.plan
            current = self.waves.shown_is_current()
            result = state.current_robot_result()
        if plan is None or not current:
            why = state.last_error if state.error_generation > state.plan_generation else "planning is still running"
            self._notify(client, "Not accepted", f"The plan shown is not the plan of the current settings: {why}.")
            return False
        if self.robot_enabled and result is None:
            self._notify(client, "Not accepted", "The robot stages are still running; accept when they finish.")
            return False
        program = None if result is None else result.program
        files, notes = program_files(plan, program, placement=None if program is None else state.placement_record(),
                                     setups=(result.setups or None) if program is not None else None)  # fmt: skip
        if result is not None and result.error:
            notes.insert(0, f"robot stages failed ({result.error}): the core's program.csv and plan.json only")
        with state.lock:
            stale = state.plan is not plan or (self.robot_enabled and state.current_robot_result() is not result)
            if not stale:
                state.accepted_plan, state.accepted_program = plan, program
                state.export_files = (files, notes)
        if stale:
            self._notify(client, "Not accepted", "The plan or the placement changed meanwhile; accept again.")
            return False
        self.presenter.render_accept()
        extra = (" " + " ".join(notes)) if notes else ""
        self._notify(client, "Plan accepted", f"Export below: {', '.join(files)}.{extra}", error=False)
        return True

    def export(self, what: str, client: viser.ClientHandle | None = None) -> bytes | None:
        """Download a file of the accepted plan: 'mod' (program.mod; a split program's modules as
        one zip), 'csv' (program.csv), 'json' (plan.json) or 'zip' (every file in one zip)."""
        if what not in EXPORTS:
            raise ValueError(f"unknown export {what!r}")
        with self.state.lock:
            plan, export = self.state.accepted_plan, self.state.export_files
        if plan is None or export is None:
            self._notify(client, "Nothing to export", "Accept a plan first (any change clears the acceptance).")
            return None
        files, notes = export
        if what == "csv":
            name, data = "program.csv", files["program.csv"].encode()
        elif what == "json":
            name, data = "plan.json", files["plan.json"].encode()
        elif what == "zip":
            name, data = f"{plan.part.name}_program.zip", zip_files(files)
        else:
            modules = {k: v for k, v in files.items() if k.endswith(".mod")}
            if not modules:
                self._notify(client, "No RAPID program", " ".join(notes) or "no RAPID program was written")
                return None
            if list(modules) == ["program.mod"]:
                name, data = "program.mod", modules["program.mod"].encode()
            else:
                name, data = "program_mod.zip", zip_files(modules)
        self._download(client, name, data)
        return data

    def session(self) -> Session:
        """The current part, parameters, units, colouring, placement and method as a Session."""
        with self.state.lock:
            ref = self.state.part_ref
            placement = self.state.placement.values()
        return Session(
            part=ref,
            params={k: v for k, v in self.current_values().items() if k in UI_PARAMS},
            units=str(self.controls.units.value),
            colour_by=self.controls.colour_by(),
            placement=placement,
            method=str(self.controls.method.value), part_bytes=self.library.content_of(ref),
        )

    def save_session(self, client: viser.ClientHandle | None = None) -> bytes:
        """Download the session file (JSON bytes, also returned)."""
        data = session_to_json(self.session()).encode()
        self._download(client, "workbench-session.json", data)
        return data

    def load_session(self, content: bytes | str, client: viser.ClientHandle | None = None) -> bool:
        """Apply a session file: part, parameters, units. False (and a notification) if refused;
        then nothing changes."""
        try:
            s = check_session(session_from_json(content))
            part = self.library.resolve(s.part, s.part_bytes)
        except WorkbenchError as exc:
            self._notify(client, "Session not loaded", str(exc))
            return False
        c = self.controls
        with self._quiet():
            for field in SLIDERS:
                c.slider(field).value = s.params[field]
            c.rate.value = s.params["rate_hz"]
            c.units.value = s.units
            c.method.value = s.method
            c.set_colour_by(s.colour_by, part.brep is not None)
            if s.placement is not None:
                for field, v in s.placement.items():
                    c.placement(field).value = v
        if s.placement is not None:
            self.display.move_part(self.placement.with_values(s.placement), submit=False)
        self._set_part(part, s.part, client, replan=False, place=s.placement is None)
        with self.state.lock:
            self.state.region_choice = RegionChoiceState(s.params["skip_facets"], s.params["only_facets"])
        self.display.redraw_colours()
        self.request_replan("session")
        self._notify(client, "Session loaded", f"{s.part.label}; planning.", error=False)
        return True

    # ------------------------------------------------------------------------------ callbacks

    def _wire(self, c: Controls) -> None:
        """Connect every control to its action; each is guarded (errors become notifications)."""
        g = self._guard
        for spec in SLIDERS.values():
            c.slider(spec.field).on_update(g(lambda e, n=spec.control: self.request_replan(n)))
        c.rate.on_update(g(lambda e: self.request_replan("rate")))
        c.method.on_update(g(lambda e: self.request_replan("method")))
        c.cancel_plan.on_click(g(lambda e: self.cancel_plan(e.client)))
        c.skip_unreachable.on_click(g(lambda e: self.picker.skip_unreachable(e.client)))
        c.clear_choice.on_click(g(lambda e: self.picker.clear()))
        c.part.on_update(g(self._on_part_choice))
        c.units.on_update(g(lambda e: self._reload_in_units(str(c.units.value), e.client)))
        c.upload.on_upload(g(lambda e: self.load_upload(e.target.value.name, e.target.value.content, e.client)))
        c.colour_mode.on_update(g(lambda e: self.display.redraw_colours()))
        for flag in (c.show_axes, c.show_rectangles, c.show_lines, c.show_viewpoints, c.show_moves,
                     c.show_robot, c.show_cell, c.show_cloud):
            flag.on_update(g(lambda e: self.scene.apply_visibility()))
        for field, *_ in PLACEMENT_FIELDS:
            c.placement(field).on_update(g(lambda e: self._on_placement(e.client)))
        c.place_reset.on_click(g(lambda e: self.set_placement(e.client, **self.default_placement.values())))
        c.place_auto.on_click(g(lambda e: self.display.place_automatically(e.client)))
        c.place_setup.on_update(g(lambda e: self.display.show_setup(list(c.place_setup.options).index(c.place_setup.value))))
        c.view_cell.on_click(g(lambda e: self.scene.frame_camera(self.scene.cell_points(self.part.vertices), e.client)))
        c.view_part.on_click(g(lambda e: self.scene.frame_camera(self.scene.part_points(), e.client, part=True)))
        c.time.on_update(g(lambda e: self.animator.show_pose(float(c.time.value))))
        c.follow_scanner.on_update(g(lambda e: self.animator.show_pose()))
        c.accept.on_click(g(lambda e: self.accept(e.client)))
        c.simulate.on_click(g(lambda e: self.simulate(e.client)))
        c.show_coverage.on_update(g(lambda e: self.display.redraw_colours()))
        c.rich_render.on_update(g(lambda e: self.scene.apply_rendering(bool(c.rich_render.value))))
        for what in EXPORTS:
            c.export_button(what).on_click(g(lambda e, w=what: self.export(w, e.client)))
        c.save_session.on_click(g(lambda e: self.save_session(e.client)))
        c.save_demo.on_click(g(lambda e: self._download(e.client, *save_demo(self.state, self.cell,
                                                                              self.robot_enabled, e.client))))
        c.load_session.on_upload(g(lambda e: self.load_session(e.target.value.content, e.client)))

    def _guard(self, fn: Callable[[Any], Any]) -> Callable[[Any], None]:
        @functools.wraps(fn)
        def wrapped(event: Any) -> None:
            if self._quiet.active or not self._ready.is_set():
                return
            try:
                fn(event)
            except WorkbenchError as exc:
                self._notify(getattr(event, "client", None), "Not possible", str(exc))
            except Exception as exc:
                log.exception("workbench UI callback failed")
                self.errors.append(f"{type(exc).__name__}: {exc}")
                self._notify(getattr(event, "client", None), "Not done",
                             "an unexpected error stopped this; details in the server log")

        return wrapped

    def _on_placement(self, client: viser.ClientHandle | None = None) -> None:
        values = {field: float(self.controls.placement(field).value) for field, *_ in PLACEMENT_FIELDS}
        for field, label, lo, hi, _ in PLACEMENT_FIELDS:
            if not lo <= values[field] <= hi:
                self._notify(client, "Placement not applied", f"{label} must be within {lo:g}..{hi:g}")
                return
        self.display.move_part(self.placement.with_values(values), submit=True)

    def _on_part_choice(self, event: Any) -> None:
        label = str(self.controls.part.value)
        if label in BENCH_NAMES:
            if self.part_ref != PartRef("benchmark", label):
                self.select_benchmark(label, event.client)
            return
        ref = self.library.option(label)
        if ref is None or ref == self.part_ref:
            return
        ref = PartRef(ref.kind, ref.name, ref.sha1, str(self.controls.units.value), ref.path)
        self._set_part(self.library.resolve(ref), ref, event.client)

    def _set_part(self, part: Part, ref: PartRef, client: viser.ClientHandle | None, replan=True, place=True):
        changed = self.state.set_part(part, ref, place)  # place: automatically, on its first plan
        options = self.library.remember(ref)
        with self._quiet():
            dropdown = self.controls.part
            if tuple(dropdown.options) != options:
                dropdown.options = options
            dropdown.value = ref.label
            self.controls.offer_face_types(part.brep is not None)  # a mesh part has no B-rep faces
        self.presenter.render_part_info()
        if changed:
            self.display.frame_pending = True
            self.scene.frame_camera(self.scene.cell_points(part.vertices))
        if replan:
            self.request_replan("part")

    def _reload_in_units(self, units: str, client: viser.ClientHandle | None) -> None:
        ref = self.part_ref
        if ref.kind == "benchmark" or ref.units == units:
            return
        try:
            part = self.library.in_units(ref, units)
        except WorkbenchError as exc:
            self._notify(client, "Units not applied", str(exc))
            return
        self._set_part(part, PartRef(ref.kind, ref.name, ref.sha1, units, ref.path), client)

    def _notify(self, client: viser.ClientHandle | None, title: str, body: str, error: bool = True) -> None:
        self.notifications.append(Notice(title, body, error, None if client is None else client.client_id))
        (log.warning if error else log.info)("%s: %s", title, body)
        if client is not None:
            client.add_notification(
                title, body, color="red" if error else "green",
                auto_close_seconds=None if error else 4.0, with_close_button=True,
            )

    def _download(self, client: viser.ClientHandle | None, name: str, data: bytes) -> None:
        self.downloads.append((name, data))
        if client is not None:
            client.send_file_download(name, data, save_immediately=True)


def serve(part_spec: str | None = None, host: str = "127.0.0.1", port: int = 8080, units: str = "mm",
          block: bool = True, present: bool = False, *, cell: Cell | None = None, robot: bool = True) -> WorkbenchApp:  # fmt: skip
    """Start the workbench on ``part_spec`` (a mesh file or a benchmark name; default the airfoil)
    in ``cell`` (default: the IRB 6640 cell file) and print its URL (the real port: a busy one is
    bumped). ``present``: presenter mode, its key printed. ``robot=False`` draws the cell but runs no
    robot stages. With ``block`` it runs until Ctrl+C. Raises PartError/WorkbenchError for a bad part
    (the CLI turns it into exit code 2)."""
    app = WorkbenchApp(part_spec, host=host, port=port, units=units, present=present, cell=cell, robot=robot)
    print(f"workbench: serving {app.part.name} at {app.url}  (Ctrl+C to stop)", flush=True)
    if present:
        print(f"workbench: presenter mode: the first tab presents; presenter key {app.roles.key}", flush=True)
    if not block:
        return app
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        print("workbench: stopping", flush=True)
    finally:
        app.stop()
    return app
