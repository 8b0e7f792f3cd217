"""The workbench's GUI controls: one slider table keyed by the ScanParams field, the typed handles
built from it, and the thread-local "quiet" flag that lets code set values without callbacks acting."""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import viser
from viser._gui_handles import GuiProgressBarHandle

from workbench.frames import UNIT_TO_MM
from workbench.params import ScanParams
from workbench.part import CAD_SUFFIXES, MESH_SUFFIXES, SUPPORTED_SUFFIXES
from workbench.plan.alternatives import DEFAULT_METHOD, METHODS
from workbench.ui.cellscene import PLACEMENT_FIELDS
from workbench.ui.panels import COVERAGE_PLOT_EMPTY, CYCLE_PLOT_EMPTY, ROBOT_NOT_RUN, ROBOT_RUNNING
from workbench.ui.regions import CLICK_MODES
from workbench.ui.session import COLOUR_MODES, Session, SessionError


@dataclass(frozen=True)
class SliderSpec:
    """A parameter slider: its ``control`` (attribute of :class:`Controls`), label, ScanParams
    ``field`` and range (``lo``..``hi`` in ``step``, the field's unit)."""

    control: str
    label: str
    field: str
    lo: float
    hi: float
    step: float


#: The parameter sliders by ScanParams field, in panel order.
SLIDERS: dict[str, SliderSpec] = {
    s.field: s
    for s in (
        SliderSpec("theta_t", "theta_T (deg)", "theta_t_deg", 5.0, 85.0, 1.0),
        SliderSpec("width", "Scan width w (mm)", "scan_width_mm", 10.0, 300.0, 1.0),
        SliderSpec("depth", "Depth of field h (mm)", "depth_of_field_mm", 10.0, 400.0, 1.0),
        SliderSpec("standoff", "Best distance H (mm)", "standoff_mm", 50.0, 1000.0, 1.0),
        SliderSpec("step", "Scan step (mm)", "step_mm", 0.1, 20.0, 0.1),
        SliderSpec("min_area", "Minimum region area (mm²)", "min_region_mm2", 0.0, 20_000.0, 50.0),
    )
}
RATE_RANGE = (1.0, 100_000.0)
#: Placement field -> the Controls attribute of its handle.
PLACEMENT_CONTROLS = {"x_mm": "place_x", "y_mm": "place_y", "z_mm": "place_z", "rz_deg": "place_rz"}
EXPORTS = ("mod", "csv", "json", "zip")
#: What the part upload accepts: every file type the reader takes (meshes, STEP and IGES).
UPLOAD_ACCEPT = ",".join(SUPPORTED_SUFFIXES)
#: The label of the face-type mode: offered only while the part has B-rep faces (STEP, IGES).
FACE_TYPE_CHOICE = "B-rep face type"
#: The colour modes of the Display folder's dropdown: its label -> the mode (session.COLOUR_MODES).
COLOUR_CHOICES = dict(zip(("region", "depth layer", FACE_TYPE_CHOICE), COLOUR_MODES, strict=True))


@dataclass(frozen=True)
class Controls:
    """The GUI handles of the workbench, by folder."""

    # Part
    part: viser.GuiDropdownHandle
    units: viser.GuiDropdownHandle
    upload: viser.GuiUploadButtonHandle
    part_info: viser.GuiMarkdownHandle
    # Scanner and method (the slider attributes are SLIDERS' ``control`` names)
    theta_t: viser.GuiSliderHandle
    width: viser.GuiSliderHandle
    depth: viser.GuiSliderHandle
    standoff: viser.GuiSliderHandle
    step: viser.GuiSliderHandle
    min_area: viser.GuiSliderHandle
    rate: viser.GuiNumberHandle
    method: viser.GuiDropdownHandle
    # Regions
    click_mode: viser.GuiDropdownHandle
    skip_unreachable: viser.GuiButtonHandle
    clear_choice: viser.GuiButtonHandle
    choice_info: viser.GuiMarkdownHandle
    # Plan
    status: viser.GuiMarkdownHandle
    progress: GuiProgressBarHandle
    cancel_plan: viser.GuiButtonHandle
    summary: viser.GuiMarkdownHandle
    # Plots
    plot_coverage: Any
    plot_cycle: Any
    # Placement in the cell
    place_x: viser.GuiNumberHandle
    place_y: viser.GuiNumberHandle
    place_z: viser.GuiNumberHandle
    place_rz: viser.GuiSliderHandle
    place_reset: viser.GuiButtonHandle
    place_auto: viser.GuiButtonHandle
    place_progress: GuiProgressBarHandle
    place_status: viser.GuiMarkdownHandle
    place_setup: viser.GuiDropdownHandle  # the set-up shown (visible with two or more)
    placement_info: viser.GuiMarkdownHandle
    # Display
    colour_mode: viser.GuiDropdownHandle
    legend: viser.GuiMarkdownHandle
    show_axes: viser.GuiCheckboxHandle
    show_rectangles: viser.GuiCheckboxHandle
    show_lines: viser.GuiCheckboxHandle
    show_viewpoints: viser.GuiCheckboxHandle
    show_moves: viser.GuiCheckboxHandle
    show_robot: viser.GuiCheckboxHandle
    show_cell: viser.GuiCheckboxHandle
    rich_render: viser.GuiCheckboxHandle
    view_cell: viser.GuiButtonHandle
    view_part: viser.GuiButtonHandle
    follow_scanner: viser.GuiCheckboxHandle
    # Animation
    play: viser.GuiCheckboxHandle
    speed: viser.GuiSliderHandle
    time: viser.GuiSliderHandle
    pose_info: viser.GuiMarkdownHandle
    # Simulation
    simulate: viser.GuiButtonHandle
    show_coverage: viser.GuiCheckboxHandle
    show_cloud: viser.GuiCheckboxHandle
    sim_info: viser.GuiMarkdownHandle
    # Accept and export
    accept: viser.GuiButtonHandle
    accept_info: viser.GuiMarkdownHandle
    export_mod: viser.GuiButtonHandle
    export_csv: viser.GuiButtonHandle
    export_json: viser.GuiButtonHandle
    export_zip: viser.GuiButtonHandle
    save_demo: viser.GuiButtonHandle
    # Session
    save_session: viser.GuiButtonHandle
    load_session: viser.GuiUploadButtonHandle
    # Robot
    robot_info: viser.GuiMarkdownHandle

    def slider(self, field: str) -> viser.GuiSliderHandle:
        """The slider of ScanParams field ``field``."""
        return getattr(self, SLIDERS[field].control)

    def placement(self, field: str) -> viser.GuiNumberHandle | viser.GuiSliderHandle:
        """The handle of placement field ``field`` (x_mm, y_mm, z_mm, rz_deg)."""
        return getattr(self, PLACEMENT_CONTROLS[field])

    def export_button(self, what: str) -> viser.GuiButtonHandle:
        """The download button of export ``what`` (mod, csv, json, zip)."""
        return getattr(self, f"export_{what}")

    def colour_by(self) -> str:
        """'region', 'layer' or 'face': how the panel asks the part to be coloured."""
        return COLOUR_CHOICES.get(str(self.colour_mode.value), "region")

    def offer_face_types(self, available: bool) -> None:
        """Offer the face-type colouring only for a part with B-rep faces (a mesh file has none):
        without them the mode falls back to region. Call inside ``quiet()``."""
        options = colour_options(available)
        if tuple(self.colour_mode.options) != options:
            self.colour_mode.options = options  # viser resets a value no longer offered to the first

    def set_colour_by(self, mode: str, faces_available: bool) -> None:
        """Show colour mode ``mode`` ('region', 'layer', 'face'; 'face' only with B-rep faces, else
        'region'). Call inside ``quiet()``."""
        self.offer_face_types(faces_available)
        label = next((k for k, v in COLOUR_CHOICES.items() if v == mode), "region")
        self.colour_mode.value = label if label in self.colour_mode.options else "region"

    def scan_values(self) -> dict[str, float]:
        """The ScanParams values the panel shows now (sliders and the profile rate)."""
        values = {field: float(self.slider(field).value) for field in SLIDERS}
        values["rate_hz"] = float(self.rate.value)
        return values


def colour_options(faces_available: bool) -> tuple[str, ...]:
    """The colour dropdown's labels: the face-type mode only when the part has B-rep faces."""
    return tuple(k for k in COLOUR_CHOICES if faces_available or k != FACE_TYPE_CHOICE)


def check_session(s: Session) -> Session:
    """``s`` if its values fit the sliders, the placement ranges and ScanParams; else SessionError."""
    for spec in SLIDERS.values():
        v = s.params[spec.field]
        if not spec.lo <= v <= spec.hi:
            raise SessionError(f"{spec.label} = {v:g} in the session is outside the slider range "
                               f"{spec.lo:g}..{spec.hi:g}")
    ScanParams(**s.params)  # a parameter set the planner refuses is refused here, with its reason
    if s.placement is not None:
        for field, label, lo, hi, _ in PLACEMENT_FIELDS:
            v = s.placement[field]
            if not lo <= v <= hi:
                raise SessionError(f"{label} = {v:g} in the session is outside the range {lo:g}..{hi:g}")
    return s


def _plot(gui: viser.GuiApi, title: str, x_label: str, y_label: str, y_range: tuple[float, float] | None,
          colour: tuple[int, int, int]) -> Any:
    """A uPlot dot chart (bundled with viser's client: no network) of one series over integer x."""
    stroke = "#{:02x}{:02x}{:02x}".format(*colour)
    y_scale: dict[str, Any] = {"auto": y_range is None}
    if y_range is not None:
        y_scale["range"] = list(y_range)
    return gui.add_uplot(
        (np.zeros(0), np.zeros(0)),
        ({"label": x_label}, {"label": y_label, "stroke": stroke, "width": 0,
                              "points": {"show": True, "size": 9, "fill": stroke, "stroke": stroke}}),
        title=title, scales={"x": {"time": False, "auto": True}, "y": y_scale},
        axes=({"label": x_label}, {"label": y_label}), legend={"show": False}, aspect=1.6,
    )


def build_controls(
    gui: viser.GuiApi, *, part_options: tuple[str, ...], part_label: str, units: str, max_upload_mb: float,
    placement: dict[str, float], robot_enabled: bool, face_types: bool = False, method: str = DEFAULT_METHOD,
) -> Controls:
    """Add every folder and control to ``gui`` (no callbacks yet) and return their handles.
    ``face_types``: the first part has B-rep faces (the face-type colouring is offered); ``method``:
    the planner chosen first."""
    d = ScanParams()
    h: dict[str, Any] = {}
    with gui.add_folder("Legend"):  # first, so the page opens on it
        h["legend"] = gui.add_markdown("")
    with gui.add_folder("Plots"):
        h["plot_cycle"] = _plot(gui, CYCLE_PLOT_EMPTY, "0 scan · 1 moves · 2 ends · 3 home", "s",
                                None, (31, 119, 180))
        h["plot_coverage"] = _plot(gui, COVERAGE_PLOT_EMPTY, "region", "measured %", (0.0, 100.0), (44, 160, 44))
    with gui.add_folder("Part"):
        h["part"] = gui.add_dropdown("Part", part_options, initial_value=part_label)
        h["units"] = gui.add_dropdown("Units (uploads)", tuple(UNIT_TO_MM), initial_value=units,
                                      hint="length unit of uploaded files")
        h["upload"] = gui.add_upload_button(f"Upload STL, STEP or IGES (max {max_upload_mb:g} MB)",
                                            mime_type=UPLOAD_ACCEPT, icon=viser.Icon.UPLOAD,
                                            hint="meshes: " + ", ".join(MESH_SUFFIXES) + "; CAD (units from the "
                                            "file, B-rep faces kept): " + ", ".join(CAD_SUFFIXES))
        h["part_info"] = gui.add_markdown("")
    with gui.add_folder("Scanner and method"):
        for s in list(SLIDERS.values())[:-1]:
            h[s.control] = gui.add_slider(s.label, min=s.lo, max=s.hi, step=s.step,
                                          initial_value=float(getattr(d, s.field)))
        h["rate"] = gui.add_number("Profile rate (Hz)", float(d.rate_hz), min=RATE_RANGE[0], max=RATE_RANGE[1], step=1.0)
        h["method"] = gui.add_dropdown("Method", METHODS, initial_value=method,
                                       hint="views (default): views across patches, coverage-driven completion; "
                                       "article: the article's method; the others for comparison")
    with gui.add_folder("Plan"):
        h["status"] = gui.add_markdown("**Status:** starting...")
        h["progress"] = gui.add_progress_bar(100.0, animated=True, visible=False)
        h["cancel_plan"] = gui.add_button("Cancel planning", icon=viser.Icon.X, visible=False,
                                          hint="stop the plan being made; the plan shown stays")
        h["summary"] = gui.add_markdown("*no plan yet*")
    with gui.add_folder("Regions"):
        s = SLIDERS["min_region_mm2"]
        h[s.control] = gui.add_slider(s.label, min=s.lo, max=s.hi, step=s.step, initial_value=d.min_region_mm2,
                                      hint="regions smaller than this are not scanned")
        h["click_mode"] = gui.add_dropdown("A click on the part", CLICK_MODES, initial_value=CLICK_MODES[0])
        h["skip_unreachable"] = gui.add_button("Skip what is out of reach", icon=viser.Icon.CUT,
                                               disabled=not robot_enabled,
                                               hint="leave out every region with a scan pose the robot cannot reach")
        h["clear_choice"] = gui.add_button("Scan every region", icon=viser.Icon.RESTORE)
        h["choice_info"] = gui.add_markdown("")
    with gui.add_folder("Placement in the cell"):
        for field, label, lo, hi, step in PLACEMENT_FIELDS[:3]:
            h[PLACEMENT_CONTROLS[field]] = gui.add_number(label, placement[field], min=lo, max=hi, step=step)
        _, label, lo, hi, step = PLACEMENT_FIELDS[3]
        h["place_rz"] = gui.add_slider(label, min=lo, max=hi, step=step, initial_value=placement["rz_deg"])
        h["place_reset"] = gui.add_button("Cell default placement", icon=viser.Icon.RESTORE)
        h["place_auto"] = gui.add_button("Place automatically", icon=viser.Icon.WAND, disabled=not robot_enabled,
                                         hint="search the table for the placement where every scan line is "
                                         "reachable and collision-free, then the shortest cycle")  # fmt: skip
        h["place_progress"] = gui.add_progress_bar(0.0, animated=True, visible=False)
        h["place_status"] = gui.add_markdown("")
        h["place_setup"] = gui.add_dropdown("Set-up", ("set-up 1",), initial_value="set-up 1", visible=False,
                                            hint="the part moves between set-ups: show one, its placement and "
                                            "program")  # fmt: skip
        h["placement_info"] = gui.add_markdown("")
    with gui.add_folder("Display"):
        h["colour_mode"] = gui.add_dropdown("Colour the part by", colour_options(face_types), initial_value="region",
                                            hint="B-rep face type: offered for parts read from STEP or IGES "
                                            "(a mesh file such as STL has no faces)")  # fmt: skip
        h["show_axes"] = gui.add_checkbox("Region axes", True)
        h["show_rectangles"] = gui.add_checkbox("Layer rectangles", True)
        h["show_lines"] = gui.add_checkbox("Scan lines", True)
        h["show_viewpoints"] = gui.add_checkbox("Viewpoints", True)
        h["show_moves"] = gui.add_checkbox("Approach/retract/transit", True)
        h["show_robot"] = gui.add_checkbox("Robot", True, disabled=not robot_enabled)
        h["show_cell"] = gui.add_checkbox("Table and floor", True)
        h["rich_render"] = gui.add_checkbox("Shadows and reflections", False,
                                            hint="off: much faster without a GPU (software WebGL)")
        h["view_cell"] = gui.add_button("View the cell", icon=viser.Icon.CAMERA)
        h["view_part"] = gui.add_button("View the part", icon=viser.Icon.ZOOM_IN,
                                        hint="from the side away from the robot: the arm does not hide the part")
        h["follow_scanner"] = gui.add_checkbox("Camera follows the scanner", False)
    with gui.add_folder("Animation"):
        h["play"] = gui.add_checkbox("Play", False)
        h["speed"] = gui.add_slider("Speed (x)", min=0.1, max=20.0, step=0.1, initial_value=1.0)
        h["time"] = gui.add_slider("Time (s)", min=0.0, max=1.0, step=0.01, initial_value=0.0)
        h["pose_info"] = gui.add_markdown("")
    with gui.add_folder("Simulation"):
        h["simulate"] = gui.add_button("Simulate scan", icon=viser.Icon.PLAYER_PLAY,
                                       hint="cast the laser of every exported scan pose against the part")
        h["show_coverage"] = gui.add_checkbox("Colour by coverage", True)
        h["show_cloud"] = gui.add_checkbox("Simulated cloud", True)
        h["sim_info"] = gui.add_markdown("*not simulated*")
    with gui.add_folder("Accept and export"):
        h["accept"] = gui.add_button("Accept plan", icon=viser.Icon.CHECK)
        h["accept_info"] = gui.add_markdown("*not accepted*")
        h["export_mod"] = gui.add_button("Download program.mod", disabled=True, icon=viser.Icon.DOWNLOAD)
        h["export_csv"] = gui.add_button("Download program.csv", disabled=True, icon=viser.Icon.DOWNLOAD)
        h["export_json"] = gui.add_button("Download plan.json", disabled=True, icon=viser.Icon.DOWNLOAD)
        h["export_zip"] = gui.add_button("Download all (.zip)", disabled=True, icon=viser.Icon.FILE_ZIP)
        h["save_demo"] = gui.add_button("Save demo (offline HTML)", icon=viser.Icon.MOVIE,
                                        hint="one HTML file that plays this plan in the cell without a server")
    with gui.add_folder("Session", expand_by_default=False):
        h["save_session"] = gui.add_button("Save session", icon=viser.Icon.DEVICE_FLOPPY)
        h["load_session"] = gui.add_upload_button("Load session", mime_type=".json", icon=viser.Icon.FOLDER_OPEN)
    with gui.add_folder("Robot", expand_by_default=False):
        h["robot_info"] = gui.add_markdown(f"*{ROBOT_RUNNING if robot_enabled else ROBOT_NOT_RUN}*")
    return Controls(**h)


class Quiet:
    """A per-thread flag: inside ``with quiet():`` GUI values set from code do not trigger callbacks."""

    def __init__(self) -> None:
        self._tls = threading.local()

    @contextlib.contextmanager
    def __call__(self) -> Iterator[None]:
        previous = getattr(self._tls, "quiet", False)
        self._tls.quiet = True
        try:
            yield
        finally:
            self._tls.quiet = previous

    @property
    def active(self) -> bool:
        """True inside ``with quiet():`` on this thread."""
        return bool(getattr(self._tls, "quiet", False))
