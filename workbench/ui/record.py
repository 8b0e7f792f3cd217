"""The offline demo: a recording of the plan in the cell as ONE self-contained HTML file.

The recording is made on a private viser server that no browser joins: the scene is drawn by the
workbench's own :class:`~workbench.ui.scene.SceneDrawer` and :class:`~workbench.ui.animator.Animator`
while viser's scene serializer (``server.get_scene_serializer()``) records every message with the
time between them. ``StateSerializer.as_html()`` then puts the recording (zstd, base64) into the
client build's single ``index.html``, which plays it with no server and no network.

What plays, in order: the part with its regions appearing one by one (each with its axis), the
depth layers (the part recoloured by layer) with each layer's rectangle and scan lines, the moves;
then the robot running the whole program (``DEMO_FPS`` recorded poses a second) with the laser fan
and the current line and region highlighted, while the simulated cloud builds up line by line; then
the coverage colours. A title and the key figures are scene labels (the control panel is not
recorded). Lengths in mm, the scene in the robot base frame.
"""

from __future__ import annotations

import contextlib
import io
import logging
import socket
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
import viser

from workbench.errors import WorkbenchError
from workbench.export.report import plan_totals
from workbench.frames import transform_points
from workbench.plan.pipeline import Plan
from workbench.robot.cell import Cell
from workbench.ui import camera, draw
from workbench.ui.animator import Animator
from workbench.ui.cellscene import Placement, matte
from workbench.ui.controls import Quiet, build_controls
from workbench.ui.scene import SceneDrawer
from workbench.ui.session import PartRef
from workbench.ui.state import AppState

log = logging.getLogger("workbench.ui")

#: Recorded poses per second of playback.
DEMO_FPS = 30.0
#: The robot phase lasts the program's cycle time, sped up when longer than this (s).
ROBOT_PHASE_MAX_S = 45.0
#: At most this many simulated points are recorded (every k-th beyond it).
DEMO_CLOUD_LIMIT = 120_000
#: The cloud appears in at most this many pieces (one node each) while the robot scans.
CLOUD_PIECES = 60
#: Time given to the regions and to the layers before the robot starts (s, at most).
REGIONS_PHASE_S = 5.0
LAYERS_PHASE_S = 6.0
#: Above this many refined facets the part is not recoloured by layer (each colouring is a copy of
#: the mesh in the file).
LAYER_RECOLOUR_FACETS = 100_000
#: Camera distance of the demo in part-and-path diagonals.
DEMO_CAMERA_DISTANCE = 1.5


class DemoError(WorkbenchError):
    """The demo cannot be recorded (what is wrong, what to do)."""


@dataclass(frozen=True)
class DemoScan:
    """The simulated scan shown in the demo: coverage (``workbench.sim.coverage.Coverage``) and the
    display cloud (base frame, mm, (M, 3) float32) with the program row of each point (M,)."""

    coverage: Any | None
    points: np.ndarray
    rows: np.ndarray
    note: str = ""


@dataclass(frozen=True)
class Demo:
    """A recorded demo: the HTML text and what it holds (playback seconds, recorded frames along
    the program (the robot's, or the scanner's without a robot), their rate, cloud points)."""

    html: str
    duration_s: float
    robot_frames: int
    fps: float
    cloud_points: int
    figures: tuple[str, ...]

    @property
    def size_bytes(self) -> int:
        """Size of the HTML file in bytes (UTF-8; it is ASCII)."""
        return len(self.html.encode())

    def write(self, path: str | Path) -> Path:
        """Write the HTML file; returns its path."""
        p = Path(path)
        if p.parent and not p.parent.exists():
            p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(self.html, encoding="utf-8")
        return p


def simulate_for_demo(plan: Plan, program: Any, cell: Cell, limit: int = DEMO_CLOUD_LIMIT) -> DemoScan:
    """Simulate ``program`` (the scanner against the refined part), measure the coverage and
    assemble the cloud through the robot's joints; every k-th point beyond ``limit``."""
    from workbench.robot.kinematics import RobotModel
    from workbench.sim.assemble import CloudError, assemble_program
    from workbench.sim.coverage import measure_coverage
    from workbench.sim.scanner import RayCaster, simulate_program

    caster = RayCaster.of(plan.mesh)
    scan = simulate_program(program, caster, params=plan.params)
    coverage = measure_coverage(plan, scan, program, caster=caster)
    try:
        cloud = assemble_program(scan, program, RobotModel.from_cell(cell))
    except CloudError as exc:
        return DemoScan(coverage, np.zeros((0, 3), np.float32), np.zeros(0, np.int64), str(exc))
    points, stride = draw.subsample_cloud(cloud.points, limit)
    rows = np.asarray(scan.pose_index, dtype=np.int64)[np.asarray(cloud.profile)[::stride]]
    return DemoScan(coverage, points, rows)


def demo_figures(plan: Plan, program: Any | None, scan: DemoScan | None) -> tuple[str, ...]:
    """The key figures as label lines: regions, layers and lines, path, cycle time, coverage."""
    t = plan_totals(plan)
    lines = [
        f"{t['regions']} regions, {t['layers']} layers, {t['lines']} scan lines",
        f"path {t['path_length_mm'] / 1000.0:.2f} m (scan {t['scan_length_mm'] / 1000.0:.2f} m)",
    ]
    if program is not None:
        tm = program.timing
        lines.append(f"cycle time {tm['cycle_s']:.1f} s (scan {tm['scan_s']:.1f} s + moves {tm['transit_s']:.1f} s), "
                     f"{100.0 * program.reachable_fraction:.1f}% of poses reached")
    else:
        lines.append(f"scan time {t['scan_time_s']:.1f} s (robot stages off: no cycle time)")
    if scan is not None and scan.coverage is not None:
        lines.append(f"coverage {100.0 * scan.coverage.overall:.1f}% of the scannable area (simulated)")
    return tuple(lines)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class _Recorder:
    """Draws the demo on a private server and advances the recording clock."""

    def __init__(self, plan: Plan, program: Any | None, cell: Cell, placement: Placement) -> None:
        from workbench.robot.kinematics import RobotModel

        self.plan, self.program = plan, program
        with contextlib.redirect_stdout(io.StringIO()):  # viser prints a banner: not for a recording
            self.server = viser.ViserServer(host="127.0.0.1", port=_free_port(), label="Scan-path demo",
                                            verbose=False)
        self.server.scene.set_up_direction("+z")
        self.server.initial_camera.near = 10.0
        self.server.initial_camera.far = 200_000.0
        robot = program is not None
        self.state = AppState(plan.part, PartRef("file", plan.part.name), placement)
        self.state.plan = plan
        controls = build_controls(self.server.gui, part_options=(plan.part.name,), part_label=plan.part.name,
                                  units="mm", max_upload_mb=1.0, placement=placement.values(), robot_enabled=robot)
        self.errors: list[str] = []
        self.scene = SceneDrawer(self.server, cell, RobotModel.from_cell(cell), self.state, controls, robot)
        self.animator = Animator(self.scene, controls, Quiet(), self.errors)
        self.T_part = placement.T_base_part
        self.clock = 0.0
        self.serializer: Any = None

    def start(self) -> tuple[np.ndarray, np.ndarray]:
        """Set the camera and start recording (the static cell is the recording's first state).

        The camera looks at the part and its path from the side away from the robot (the arm
        behind the part, in view), far enough for the scanner's moves; returns (position, look_at)."""
        pts = transform_points(self.T_part, np.vstack([self.plan.part.vertices, self.plan.path.positions]))
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        look_at = 0.5 * (lo + hi)
        radius = max(float(np.linalg.norm(hi - lo)), 100.0)
        position = look_at + DEMO_CAMERA_DISTANCE * radius * camera.away_from_robot(look_at)
        cam = self.server.initial_camera
        cam.position, cam.look_at, cam.up = tuple(position), tuple(look_at), (0.0, 0.0, 1.0)
        self.serializer = self.server.get_scene_serializer()
        return position, look_at

    def sleep(self, seconds: float) -> None:
        """Advance the recording by ``seconds`` (s), after sending pending scene updates."""
        self.server.flush()
        self.serializer.insert_sleep(seconds)
        self.clock += seconds

    def label(self, name: str, text: str, position: np.ndarray, scale: float = 1.0) -> None:
        """A screen-sized text label at ``position`` (world, mm); an existing one gets the new text."""
        old = self.scene.handles.get(name)
        if old is not None:
            if old.text != text:
                old.text = text
            return
        self.scene.handles[name] = self.server.scene.add_label(
            name, text, position=tuple(float(v) for v in position), font_screen_scale=scale, anchor="top-left",
        )

    def mesh(self, name: str, triangles: np.ndarray, colour: tuple[int, int, int]) -> None:
        """Add (or replace) node ``name``: triangles (n, 3, 3) mm, matte, one sRGB colour."""
        tris = np.asarray(triangles, dtype=np.float64)
        mesh = trimesh.Trimesh(vertices=tris.reshape(-1, 3), faces=np.arange(3 * len(tris)).reshape(-1, 3),
                               process=False)
        rgba = np.array([*draw.srgb_to_linear_u8(np.array([colour]))[0], 255], dtype=np.uint8)
        mesh.visual.face_colors = np.repeat(rgba[None], len(tris), axis=0)
        matte(mesh)
        self.scene.handles[name] = self.server.scene.add_mesh_trimesh(name, mesh, cast_shadow=False,
                                                                      receive_shadow=False)

    def stop(self) -> None:
        """Stop the recording's server (its output silenced)."""
        with contextlib.redirect_stdout(io.StringIO()):
            self.server.stop()


def _label_anchor(position: np.ndarray, look_at: np.ndarray) -> tuple[np.ndarray, float]:
    """World point for the labels' top-left corner: up and to the left of the view's centre, in
    the plane through the camera's target; and the scale (mm) to step the label lines down."""
    view = look_at - position
    distance = float(np.linalg.norm(view))
    forward = view / max(distance, 1e-9)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= max(float(np.linalg.norm(right)), 1e-9)
    up = np.cross(right, forward)
    return look_at - 0.62 * distance * right + 0.36 * distance * up, distance


def record_demo(plan: Plan, program: Any | None, cell: Cell, *, scan: DemoScan | None = None,
                simulate: bool = True, title: str | None = None) -> Demo:
    """Record the demo of ``plan`` with its robot ``program`` (None: the scanner alone, no
    simulation) in ``cell`` at the program's placement (else the cell's). ``scan``: a simulation
    already made (else one is run when ``simulate`` and there is a program)."""
    if plan.path is None or len(plan.path.positions) == 0:
        raise DemoError("the plan has no path to show: plan a part with at least one scan line")
    T_base_part = np.asarray(program.T_base_part if program is not None else cell.T_base_part, dtype=float)
    if scan is None and simulate and program is not None:
        scan = simulate_for_demo(plan, program, cell)
    rec = _Recorder(plan, program, cell, Placement.from_pose(T_base_part))
    try:
        return _play(rec, plan, program, scan, title)
    finally:
        rec.stop()


def _play(rec: _Recorder, plan: Plan, program: Any | None, scan: DemoScan | None, title: str | None) -> Demo:
    scene, server = rec.scene, rec.server
    figures = demo_figures(plan, program, scan)
    anchor, distance = _label_anchor(*rec.start())
    title = title or f"{plan.part.name}: scan path ({plan.method} method)"
    rec.label("/demo/title", title, anchor, 1.4)
    rec.label("/demo/figures", "\n".join(figures), anchor - [0.0, 0.0, 0.06 * distance], 0.9)
    phase_at = anchor - [0.0, 0.0, 0.22 * distance]
    seg, mesh = plan.segmentation, plan.mesh

    # 1. The regions, one by one, each with its axis.
    arrows = draw.region_axes(plan)
    with server.atomic():
        rec.label("/demo/phase", f"regions (theta_T {plan.params.theta_t_deg:g} deg)", phase_at)
        excluded = np.flatnonzero(np.asarray(seg.label) < 0)
        if len(excluded) and mesh.facet_count <= draw.DISPLAY_FACET_LIMIT:
            rec.mesh("/part/regions/excluded", mesh.triangles[excluded], draw.EXCLUDED_GREY)
    rec.sleep(0.8)
    per_region = min(0.8, REGIONS_PHASE_S / max(seg.region_count, 1))
    if mesh.facet_count <= draw.DISPLAY_FACET_LIMIT:
        for r in range(seg.region_count):
            with server.atomic():
                rec.mesh(f"/part/regions/{r}", mesh.triangles[seg.facets_of(r)], draw.palette_colour(r))
                scene.segments(f"/part/axes/{r}", arrows.shafts[r : r + 1], arrows.colours[r : r + 1], 4.0)
                rec.label("/demo/phase", f"region {r + 1} of {seg.region_count} (theta_T "
                          f"{plan.params.theta_t_deg:g} deg)", phase_at)
            rec.sleep(per_region)
    else:
        with server.atomic():
            scene.draw_mesh(plan, "region")
            scene.segments("/part/axes/all", arrows.shafts, arrows.colours, 4.0)
        rec.sleep(REGIONS_PHASE_S)

    # 2. The depth layers: the part by layer, each layer's rectangle and scan lines.
    lines = draw.scan_lines(plan)
    line_layer = np.asarray(plan.path.layer)[lines.start_index]
    rects, rect_cols = draw.rectangle_outlines(plan, "layer")
    line_cols = draw.scan_line_colours(plan, lines, "layer")
    n_layers = len(plan.layers.layers)
    if mesh.facet_count <= LAYER_RECOLOUR_FACETS:  # above: the region colours stay (one mesh copy less)
        with server.atomic():
            for r in range(seg.region_count):
                scene.remove(f"/part/regions/{r}")
            scene.remove("/part/regions/excluded")
            scene.draw_mesh(plan, "layer")
    per_layer = min(1.0, LAYERS_PHASE_S / max(n_layers, 1))
    for k, layer in enumerate(plan.layers.layers):
        with server.atomic():
            scene.segments(f"/part/rectangles/{k}", rects[4 * k : 4 * k + 4], rect_cols[4 * k : 4 * k + 4], 2.5)
            mine = line_layer == k
            scene.segments(f"/part/lines/{k}", lines.segments[mine], line_cols[mine], 3.0)
            rec.label("/demo/phase", f"layer {k + 1} of {n_layers} (region {layer.region}): its rectangle and "
                      f"{int(mine.sum())} scan pieces", phase_at)
        rec.sleep(per_layer)
    with server.atomic():
        scene.segments("/part/moves", draw.move_dashes(plan), draw.MOVE_COLOUR, 1.5)
        rec.label("/demo/phase", "the path: scan lines and the moves between them (dashed)", phase_at)
    rec.sleep(1.5)

    # 3. The robot runs the program; the cloud builds up behind the scanner.
    p = plan.params
    fan, fan_cols = draw.laser_fan(p.scan_width_mm, p.standoff_mm, p.depth_of_field_mm)
    with server.atomic():
        scene.segments("/scanner/fan", fan, fan_cols, 2.0)
        rec.animator.set_path(plan)
        if program is not None:
            scene.draw_problems(plan, program)
            rec.animator.set_robot_program(plan, program)
        scene.scanner.visible = True
        rec.animator.show_pose(0.0)
    timeline = rec.animator.active_timeline()
    duration = timeline.duration_s
    speed = max(1.0, duration / ROBOT_PHASE_MAX_S)
    frames = int(np.ceil(duration / speed * DEMO_FPS)) + 1
    points = scan.points if scan is not None else np.zeros((0, 3), np.float32)
    order = np.argsort(scan.rows, kind="stable") if scan is not None else np.zeros(0, np.int64)
    sorted_rows = scan.rows[order] if scan is not None else np.zeros(0, np.int64)
    piece_size = max(1, int(np.ceil(len(points) / CLOUD_PIECES)))
    shown, piece = 0, 0
    clouds: list[Any] = []
    what = "the robot runs the program" if program is not None else "the scanner along the path (no robot)"
    for f in range(frames):
        t = min(f * speed / DEMO_FPS, duration)
        pose = timeline.pose_at(t)
        row = getattr(pose, "row", pose.index)
        with server.atomic():
            rec.animator.show_pose(t)
            upto = int(np.searchsorted(sorted_rows, row, side="right"))
            if upto - shown >= piece_size or (f == frames - 1 and upto > shown):
                upto = len(points) if f == frames - 1 else upto
                clouds.append(server.scene.add_point_cloud(
                    f"/cloud/{piece}", points=points[order[shown:upto]], colors=draw.CLOUD_COLOUR,
                    point_size=float(np.clip(p.step_mm, 0.8, 3.0)), point_shape="circle", precision="float32",
                ))
                shown, piece = upto, piece + 1
            speed_note = f" ({speed:.1f}x)" if speed > 1.0 else ""
            rec.label("/demo/phase", f"{what}: {t:5.1f} s of {duration:.1f} s{speed_note}", phase_at)
        rec.sleep(1.0 / DEMO_FPS)

    # 4. The coverage colours.
    if scan is not None and scan.coverage is not None:
        with server.atomic():
            for r in range(seg.region_count):  # still there when the part was not recoloured by layer
                scene.remove(f"/part/regions/{r}")
            scene.remove("/part/regions/excluded")
            scene.draw_mesh(plan, "region", scan.coverage)
            rec.label("/demo/phase", f"simulated coverage {100.0 * scan.coverage.overall:.1f}%: green measured; "
                      "other colours: why not", phase_at)
        rec.sleep(1.0)
        with server.atomic():
            for handle in clouds:
                handle.visible = False
            for k in range(n_layers):
                scene.remove(f"/part/lines/{k}")
            scene.remove("/part/moves")
        rec.sleep(5.0)
    else:
        rec.sleep(2.0)
    if rec.errors:
        raise RuntimeError(f"the demo recording failed: {rec.errors[0]}")
    html = rec.serializer.as_html()
    return Demo(html, rec.clock, frames, DEMO_FPS, int(len(points)), figures)


def record_demo_file(plan: Plan, program: Any | None, cell: Cell, out: str | Path, **kw: Any) -> tuple[Demo, Path]:
    """Record the demo and write it to ``out`` (an .html file); returns (demo, path)."""
    start = time.perf_counter()
    demo = record_demo(plan, program, cell, **kw)
    path = demo.write(out)
    log.info("demo recorded in %.1f s: %s (%.1f MB)", time.perf_counter() - start, path, demo.size_bytes / 1e6)
    return demo, path


def check_demo_path(out: str | Path) -> None:
    """Refuse an output name that is not an .html file (before any work is done)."""
    if not str(out).lower().endswith((".html", ".htm")):
        raise DemoError(f"--out {out}: the demo is an HTML file; give a name ending in .html")


def record_cli(plan: Plan, program: Any | None, cell: Cell | None, out: str | Path, simulate: bool = True) -> str:
    """``workbench record``: record and write the demo; returns the line to print (file, size,
    playback time, recorded frame rate). Without a robot (``cell`` None) the default cell's table
    and placement are drawn around the scanner."""
    check_demo_path(out)
    if cell is None:
        from workbench.robot.cell import load_cell

        cell = load_cell()
    start = time.perf_counter()
    demo, path = record_demo_file(plan, program, cell, out, simulate=simulate)
    return (f"wrote {path}: {demo.size_bytes / 1e6:.1f} MB, plays {demo.duration_s:.0f} s "
            f"({demo.robot_frames} frames along the program at {demo.fps:g} frames/s, {demo.cloud_points:,} cloud points; "
            f"recorded in {time.perf_counter() - start:.0f} s). Open it in a browser: no server or network needed.")


def save_demo(state: AppState, cell: Cell, robot_enabled: bool = True,
              client: viser.ClientHandle | None = None) -> tuple[str, bytes]:
    """The page's "Save demo": (file name, HTML bytes) of the plan shown with its robot program
    (simulated afresh: the page's cloud is a display subsample without program rows); ``client``
    sees a notification while it records. Raises DemoError while the plan or its robot stages are
    not ready."""
    with state.lock:
        plan, result = state.plan, state.current_robot_result()
    if plan is None:
        raise DemoError("there is no plan yet: save the demo when the plan is shown")
    if robot_enabled and result is None:
        raise DemoError("the robot stages are still running: save the demo when they finish")
    program = None if result is None else result.program
    note = None if client is None else client.add_notification(
        "Recording the demo", "Simulating the scan and recording every frame (some seconds)...", loading=True,
        with_close_button=False, auto_close_seconds=None)
    try:
        demo = record_demo(plan, program, cell)
    finally:
        if note is not None:
            note.remove()
    return f"{plan.part.name}-demo.html", demo.html.encode()
