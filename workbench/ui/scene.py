"""The scene drawer: the viser nodes of the cell, the part and its plan, the robot, the simulated
cloud; camera framing; colours. It draws what ``workbench.ui.draw`` computes and what the state holds.

The scene is in millimetres with the robot base at the world origin; the part and everything
planned on it hang under the frame node ``/part`` at T_base_part.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Any

import numpy as np
import trimesh
import viser

from workbench.frames import quat_wxyz_from_matrix, transform_points
from workbench.plan.pipeline import Plan
from workbench.robot.cell import Cell
from workbench.robot.riser import riser_box
from workbench.ui import camera, draw
from workbench.ui.cellscene import joint_order, matte, urdf_in_mm
from workbench.ui.controls import Controls
from workbench.ui.panels import legend_text
from workbench.ui.state import AppState
from workbench.ui.timeline import Timeline

log = logging.getLogger("workbench.ui")

TABLE_COLOUR = (196, 178, 150)
RISER_COLOUR = (168, 150, 124)
HOUSING_COLOUR = (70, 72, 82)
HOUSING_PROBLEM_COLOUR = (220, 30, 30)
BRACKET_COLOUR = (120, 122, 130)
CABLE_COLOUR = (30, 30, 34)
#: Camera direction (world, from the target towards the camera) of the cell view.
CELL_VIEW = np.array([1350.0, -1650.0, 800.0]) / np.linalg.norm([1350.0, -1650.0, 800.0])


def _right_of(d: np.ndarray) -> np.ndarray:
    """The horizontal unit vector to the right of a camera looking along -d."""
    side = np.cross(-d, [0.0, 0.0, 1.0])
    return side / max(float(np.linalg.norm(side)), 1e-9)


def _same_item(a: Any, b: Any) -> bool:
    if isinstance(a, str | int | float | bool) and isinstance(b, str | int | float | bool):
        return a == b
    return a is b


class SceneDrawer:
    """The scene nodes of one server; every node is (re)sent only when what it shows changed.

    ``lock`` serialises drawing (waves, colour toggles, animation). ``handles`` maps node names to
    their viser handles; ``display_robot`` is the drawing thread's RobotModel (pinocchio data is not
    thread-safe)."""

    def __init__(self, server: viser.ViserServer, cell: Cell, display_robot: Any, state: AppState,
                 controls: Controls, robot_enabled: bool) -> None:
        self.server = server
        self.cell = cell
        self.display_robot = display_robot
        self.state = state
        self.controls = controls
        self.robot_enabled = robot_enabled
        self.lock = threading.RLock()
        self.handles: dict[str, Any] = {}
        self.sent_mesh: draw.ColouredMesh | None = None
        self.stride_note = ""
        self.robot_note = ""
        self.urdf_vis: Any | None = None
        self.robot_root: Any | None = None
        self.shown_q: np.ndarray | None = None
        self._urdf_order: np.ndarray | None = None
        self._drawn: dict[str, tuple] = {}
        self._lines: Any | None = None  # the scan lines of the path drawn (Timeline.lines)
        self._cell_part_rows: int | None = None
        #: called with viser's click event on the part mesh (the region tools), or None
        self.on_part_click: Callable[[Any], None] | None = None
        self._build_static()

    # -- the static scene

    def apply_rendering(self, rich: bool) -> None:
        """Shadows and the environment map, or neither: software WebGL (no GPU) renders several
        times faster without them, which keeps a browser on such a machine responsive."""
        scene = self.server.scene
        scene.configure_default_lights(True, cast_shadow=rich)
        scene.configure_environment_map("warehouse" if rich else None)
        # Without the environment map the faces away from the default lights go black: a cheap
        # hemisphere light (sky white, ground grey) takes its place.
        old = self.handles.pop("/lights/hemisphere", None)
        if old is not None:
            old.remove()
        if not rich:
            self.handles["/lights/hemisphere"] = scene.add_light_hemisphere(
                "/lights/hemisphere", sky_color=(255, 255, 255), ground_color=(120, 120, 130), intensity=1.6,
            )

    def _build_static(self) -> None:
        scene = self.server.scene
        cell = self.cell
        self.apply_rendering(False)
        scene.add_grid("/cell/floor", width=8000.0, height=8000.0, cell_size=250.0, section_size=1000.0,
                       position=(1000.0, 0.0, 0.0), fade_distance=40_000.0, plane="xy",
                       cell_color=(215, 215, 215), section_color=(165, 165, 165), shadow_opacity=0.2)
        Tt = np.asarray(cell.T_base_table, dtype=float)
        self.handles["/cell/table"] = scene.add_box(
            "/cell/table", color=TABLE_COLOUR, dimensions=tuple(cell.table_size_mm),
            position=tuple(Tt[:3, 3]), wxyz=tuple(quat_wxyz_from_matrix(Tt[:3, :3])), cast_shadow=False,
        )
        self.part_node = scene.add_frame("/part", axes_length=80.0, axes_radius=2.5, origin_radius=5.0)
        self.move_part_node()
        # The scanner: a frame placed from the robot's FK (or on the path while the robot wave runs),
        # its housing box, the cell's bracket and cable (its tool shapes), and the laser fan.
        self.scanner = scene.add_frame("/scanner", axes_length=40.0, axes_radius=2.0, origin_radius=4.0, visible=False)
        Th = np.asarray(cell.T_scanner_housing, dtype=float)
        self.housing = scene.add_box(
            "/scanner/housing", color=HOUSING_COLOUR, dimensions=tuple(cell.scanner_housing_size_mm),
            position=tuple(Th[:3, 3]), wxyz=tuple(quat_wxyz_from_matrix(Th[:3, :3])),
        )
        T_scanner_flange = np.linalg.inv(np.asarray(cell.T_flange_scanner, dtype=float))
        for shape in cell.tool_shapes:  # the bracket and cable the collision checks use, as they are
            T = T_scanner_flange @ np.asarray(shape.T_frame_shape, dtype=float)
            where = {"position": tuple(T[:3, 3]), "wxyz": tuple(quat_wxyz_from_matrix(T[:3, :3]))}
            if shape.kind == "box":
                scene.add_box(f"/scanner/{shape.name}", color=BRACKET_COLOUR, dimensions=tuple(shape.size), **where)
            else:
                scene.add_cylinder(f"/scanner/{shape.name}", radius=float(shape.size[0]), height=float(shape.size[1]),
                                   color=CABLE_COLOUR, radial_segments=16, **where)  # fmt: skip
        flange = T_scanner_flange[:3, 3]  # in the scanner frame
        centre = Th[:3, 3]
        span = centre - flange
        length = float(np.linalg.norm(span))
        if not cell.tool_shapes and length > 1.0:  # no bracket in the cell: a bar from the flange
            z = span / length
            helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
            x = np.cross(helper, z)
            x /= np.linalg.norm(x)
            R = np.column_stack([x, np.cross(z, x), z])
            scene.add_box("/scanner/bracket", color=BRACKET_COLOUR, dimensions=(45.0, 45.0, length),
                          position=tuple(0.5 * (flange + centre)), wxyz=tuple(quat_wxyz_from_matrix(R)))
        if self.robot_enabled:
            self._build_robot()

    def _build_robot(self) -> None:
        from viser.extras import ViserUrdf

        try:
            urdf = urdf_in_mm(self.cell.urdf_path)
            order = joint_order(urdf.actuated_joint_names, self.display_robot.joint_names)
        except Exception as exc:  # the robot stages still run; only the drawing is missing
            self.robot_note = f"the robot cannot be drawn ({type(exc).__name__}: {exc})"
            log.warning("%s", self.robot_note)
            return
        self.robot_root = self.server.scene.add_frame("/robot", show_axes=False)
        self.urdf_vis = ViserUrdf(self.server, urdf, root_node_name="/robot")
        self._urdf_order = order
        q0 = np.clip(np.zeros(self.display_robot.nq), self.display_robot.lower, self.display_robot.upper)
        self.set_robot_q(q0)

    def set_robot_q(self, q: np.ndarray) -> None:
        """Show joints q (RobotModel order, rad) on the URDF; skipped if unchanged."""
        if self.urdf_vis is None or self._urdf_order is None:
            return
        q = np.asarray(q, dtype=float)
        if self.shown_q is not None and np.array_equal(q, self.shown_q):
            return
        self.shown_q = q.copy()
        self.urdf_vis.update_cfg(q[self._urdf_order])

    def move_part_node(self) -> None:
        """Put the ``/part`` frame where the state shows the part (its placement, or the set-up shown's)."""
        with self.state.lock:
            T = self.state.part_pose()
        self.part_node.position = tuple(T[:3, 3])
        self.part_node.wxyz = tuple(quat_wxyz_from_matrix(T[:3, :3]))
        self.draw_riser()

    def draw_riser(self) -> None:
        """The riser block under the part shown (the set-up shown's; none on the table top)."""
        with self.state.lock:
            T, riser_mm, part = self.state.part_pose(), self.state.shown_riser_mm(), self.state.part
        old = self.handles.pop("/cell/riser", None)
        if old is not None:
            old.remove()
        box = None if riser_mm <= 0.0 or part is None else riser_box(self.cell, part.vertices, T, riser_mm)
        if box is None:
            return
        T_base_riser, size = box
        self.handles["/cell/riser"] = self.server.scene.add_box(
            "/cell/riser", color=RISER_COLOUR, dimensions=tuple(float(v) for v in size),
            position=tuple(T_base_riser[:3, 3]), wxyz=tuple(quat_wxyz_from_matrix(T_base_riser[:3, :3])),
            cast_shadow=False, visible=bool(self.controls.show_cell.value),
        )

    # -- camera

    def part_points(self) -> np.ndarray:
        """The part and its path in the world frame ((n, 3), mm)."""
        with self.state.lock:
            plan, part, T = self.state.plan, self.state.part, self.state.part_pose()
        pts = part.vertices if plan is None else np.vstack([plan.part.vertices, plan.path.positions])
        return transform_points(T, pts)

    def cell_points(self, part_vertices: np.ndarray) -> np.ndarray:
        """What the cell view frames (world, (n, 3), mm): the part at its placement first (its
        vertices are the first ``len(part_vertices)`` rows), then the table's corners and, with the
        robot, its frames at the zero pose."""
        cell = self.cell
        with self.state.lock:
            T = self.state.part_pose()
        pts = [transform_points(T, part_vertices)]
        half = 0.5 * np.asarray(cell.table_size_mm, dtype=float)
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
        pts.append(transform_points(np.asarray(cell.T_base_table, dtype=float), corners))
        if self.robot_enabled:
            pts.append(self._robot_points())
        self._cell_part_rows = len(part_vertices)
        return np.vstack(pts)

    def _robot_points(self) -> np.ndarray:
        robot = self.display_robot
        q0 = np.clip(np.zeros(robot.nq), robot.lower, robot.upper)
        names = [f.name for f in robot.model.frames]
        return robot.frame_poses_many(q0[None], names)[0][:, :3, 3]

    def frame_camera(self, points: np.ndarray, client: viser.ClientHandle | None = None, part: bool = False) -> None:
        """Point the camera at ``points`` (world, (n, 3), mm); also the initial camera of new clients
        (except for the part view, which one client asks for).

        The cell view looks from the front right and above at the part, with the robot beside it;
        the part view (``part``) frames the part and its path from its far side from the robot,
        so the arm does not hide it (:func:`~workbench.ui.camera.part_view`)."""
        if part:
            position, centre = camera.part_view(points)
        else:
            n_part = self._cell_part_rows if self._cell_part_rows is not None else len(points)
            part_pts, rest = points[:n_part], points[n_part:]
            lo, hi = points.min(axis=0), points.max(axis=0)
            span = max(float(np.linalg.norm(hi - lo)), 100.0)
            part_c = 0.5 * (part_pts.min(axis=0) + part_pts.max(axis=0))
            other_c = 0.5 * (rest.min(axis=0) + rest.max(axis=0)) if len(rest) else part_c
            centre = 0.75 * part_c + 0.25 * other_c + 0.05 * span * _right_of(CELL_VIEW) + [0.0, 0.0, 0.05 * span]
            position = centre + 0.8 * span * CELL_VIEW
            cam = self.server.initial_camera
            cam.position = tuple(position)
            cam.look_at = tuple(centre)
            cam.up = (0.0, 0.0, 1.0)
        clients = [client] if client is not None else list(self.server.get_clients().values())
        for cl in clients:
            cl.camera.position = tuple(position)
            cl.camera.look_at = tuple(centre)

    def follow_scanner(self, T_scanner: np.ndarray, plan: Plan) -> None:
        """Every client's camera on the laser line of the scanner at ``T_scanner`` (world, 4x4)."""
        with self.state.lock:
            centre = self.state.part_pose()[:3, 3]
        position, target = camera.follow_view(T_scanner, plan.params.standoff_mm, plan.params.scan_width_mm, centre)
        for cl in self.server.get_clients().values():
            with cl.atomic():
                cl.camera.position = tuple(position)
                cl.camera.look_at = tuple(target)

    # -- nodes

    def segments(self, name: str, segs: np.ndarray, colours: np.ndarray | tuple, thickness: float,
                 visible: bool = True, **kw: Any) -> None:
        """Line segments ((n, 2, 3), mm) as node ``name`` (removed when there are none)."""
        if len(segs) == 0:
            self.remove(name)
            return
        self.handles.pop(name, None)
        colours = np.asarray(colours, dtype=np.uint8)
        if colours.ndim == 2:
            colours = np.repeat(colours[:, None, :], 2, axis=1)
        self.handles[name] = self.server.scene.add_line_segments(
            name, points=np.asarray(segs, dtype=np.float32), colors=colours, thickness=thickness,
            thickness_units="screen", visible=visible, **kw,
        )

    def remove(self, name: str) -> None:
        """Remove node ``name`` if it is drawn."""
        old = self.handles.pop(name, None)
        if old is not None:
            old.remove()

    def _changed(self, name: str, key: tuple) -> bool:
        old = self._drawn.get(name)
        same = old is not None and len(old) == len(key) and all(map(_same_item, old, key))
        if not same:
            self._drawn[name] = key
        return not same

    def shown_coverage(self) -> Any | None:
        """The Coverage to colour the part by (None: not simulated, stale, or switched off)."""
        with self.state.lock:
            r = self.state.current_sim_result()
        if r is None or r.coverage is None or not self.controls.show_coverage.value:
            return None
        return r.coverage

    def draw_nodes(self, plan: Plan, mode: str, on_new_path: Callable[[Plan], Timeline]) -> str:
        """Every plan node, each only if what it shows changed (the cache hands back the same objects).

        ``on_new_path(plan)`` is called when the path changed and returns its timeline. Returns a
        display note for the summary."""
        c = self.controls
        scene = self.server.scene
        with self.state.lock:
            shown = self.state.plan is plan
        self.draw_mesh(plan, mode, self.shown_coverage() if shown else None)
        mode = "layer" if mode == "layer" else "region"  # rectangles and lines: by face type, their region's colour
        if self._changed("axes", (plan.segmentation, plan.mesh)):
            arrows = draw.region_axes(plan)
            self.segments("/part/axes", arrows.shafts, arrows.colours, 3.0, c.show_axes.value)
            self.remove("/part/axis_tips")
            if len(arrows.tips):
                cone = trimesh.creation.cone(radius=arrows.cone_radius_mm, height=arrows.cone_height_mm, sections=16)
                self.handles["/part/axis_tips"] = scene.add_batched_meshes_simple(
                    "/part/axis_tips", vertices=np.asarray(cone.vertices, np.float32),
                    faces=np.asarray(cone.faces, np.uint32), batched_wxyzs=arrows.wxyz,
                    batched_positions=arrows.tips, batched_colors=arrows.colours,
                    visible=c.show_axes.value, lod="off",
                )
        if self._changed("rects", (plan.frames, mode)):
            segs, cols = draw.rectangle_outlines(plan, mode)
            self.segments("/part/rectangles", segs, cols, 2.0, c.show_rectangles.value)
        if self._changed("path", (plan.path,)):
            self._lines = on_new_path(plan).lines
            self.segments("/part/moves", draw.move_dashes(plan), draw.MOVE_COLOUR, 1.5, c.show_moves.value)
        if self._changed("path_colours", (plan.path, mode)) and self._lines is not None:
            lines = self._lines
            cols = draw.scan_line_colours(plan, lines, mode)
            self.segments("/part/lines", lines.segments, cols, 3.0, c.show_lines.value)
            marks, mark_cols = draw.direction_marks(plan, lines, cols)
            self.segments("/part/direction_marks", marks, mark_cols, 2.5, c.show_lines.value)
            points, stride = draw.viewpoint_markers(plan)
            self.remove("/part/viewpoints")
            if len(points):
                self.handles["/part/viewpoints"] = scene.add_point_cloud(
                    "/part/viewpoints", points=np.asarray(points, np.float32),
                    colors=draw.viewpoint_colours(plan, stride, mode),
                    point_size=float(np.clip(0.8 * plan.params.step_mm, 1.0, 4.0)), point_shape="circle",
                    precision="float32", visible=c.show_viewpoints.value,
                )
            self.stride_note = (
                f"display: every {draw.ordinal(stride)} of {plan.viewpoints.count:,} viewpoints shown" if stride > 1 else ""
            )
        p = plan.params
        if self._changed("fan", (p.scan_width_mm, p.standoff_mm, p.depth_of_field_mm)):
            segs, cols = draw.laser_fan(p.scan_width_mm, p.standoff_mm, p.depth_of_field_mm)
            self.segments("/scanner/fan", segs, cols, 2.0)
        return self.stride_note

    def draw_mesh(self, plan: Plan, mode: str, coverage: Any | None = None) -> None:
        """The part by region, layer or B-rep face type (``mode``; a part without faces by region), or
        by ``coverage`` when given; updates the legend."""
        if mode == "face" and plan.part.brep is None:
            mode = "region"
        shown = "coverage" if coverage is not None else mode
        p = plan.params  # the face roles (hole walls, blends) follow theta_T, H, h and w
        rules = (p.theta_t_deg, p.standoff_mm, p.depth_of_field_mm, p.scan_width_mm) if shown == "face" else ()
        key = (plan.mesh, plan.segmentation, plan.layers, shown, coverage if coverage is not None else 0, *rules)
        if not self._changed("mesh", key):
            return
        cm = draw.coverage_mesh(plan, coverage) if coverage is not None else draw.coloured_mesh(plan, mode)
        self.controls.legend.content = legend_text(cm, shown)
        last = self.sent_mesh
        if last is not None and np.array_equal(last.triangles, cm.triangles) and np.array_equal(last.colours, cm.colours):
            return  # same picture (e.g. theta_T moved but the regions did not change): do not resend
        self.sent_mesh = cm
        tris = np.asarray(cm.triangles, dtype=np.float64)
        mesh = trimesh.Trimesh(
            vertices=tris.reshape(-1, 3), faces=np.arange(3 * len(tris)).reshape(-1, 3), process=False
        )
        colours = draw.srgb_to_linear_u8(cm.colours)
        mesh.visual.face_colors = np.concatenate([colours, np.full((len(tris), 1), 255, np.uint8)], axis=1)
        matte(mesh)
        handle = self.server.scene.add_mesh_trimesh("/part/mesh", mesh, cast_shadow=False, receive_shadow=False)
        if self.on_part_click is not None:
            handle.on_click(self.on_part_click)
        self.handles["/part/mesh"] = handle

    def draw_problems(self, plan: Plan, program: Any) -> None:
        """The robot program's unreachable or colliding poses as red marks (under ``lock``); with set-ups,
        not those of the lines another set-up runs (the program shown is the set-up shown's)."""
        with self.state.lock:
            setups, k = self.state.current_setups(), self.state.setup_index()
        elsewhere = frozenset().union(*(u.lines for i, u in enumerate(setups) if i != k))
        size = float(np.clip(0.12 * plan.params.scan_width_mm, 6.0, 30.0))
        marks = draw.problem_marks(program, size, elsewhere=elsewhere)
        self.segments("/part/problems", marks, draw.PROBLEM_COLOUR, 4.0)

    def draw_sim_result(self, plan: Plan) -> None:
        """The coverage colours and the simulated cloud of the state's current scan (under ``lock``)."""
        with self.state.lock:
            r = self.state.current_sim_result()
        self.remove("/cloud")
        if r is not None and r.cloud is not None and len(r.cloud):
            self.handles["/cloud"] = self.server.scene.add_point_cloud(
                "/cloud", points=r.cloud, colors=draw.CLOUD_COLOUR,
                point_size=float(np.clip(plan.params.step_mm, 0.8, 3.0)), point_shape="circle",
                precision="float32", visible=bool(self.controls.show_cloud.value),
            )
        self.draw_mesh(plan, self.controls.colour_by(), self.shown_coverage())

    def draw_reach_map(self, reach_map: Any | None) -> None:
        """The placement search's reachability map (:class:`~workbench.robot.placement.ReachMap`) as
        coloured tiles on the table top, red (no scan line reachable) to green (all); removed for None."""
        self.remove("/cell/reach_map")
        if reach_map is None:
            return
        pts = reach_map.points()
        if not len(pts):
            return
        top = float(np.asarray(self.cell.T_base_table)[2, 3] + 0.5 * self.cell.table_size_mm[2]) + 2.0
        xyz = np.column_stack([pts[:, :2], np.full(len(pts), top)]).astype(np.float32)
        self.handles["/cell/reach_map"] = self.server.scene.add_point_cloud(
            "/cell/reach_map", points=xyz, colors=draw.score_colours(pts[:, 2]),
            point_size=float(0.6 * abs(reach_map.u_mm[1] - reach_map.u_mm[0])) if len(reach_map.u_mm) > 1 else 40.0,
            point_shape="square", precision="float32", visible=bool(self.controls.show_cell.value),
        )

    def clear_sim(self) -> None:
        """A new plan or placement: the simulated scan no longer fits (under ``lock``)."""
        with self.state.lock:
            self.state.sim_result = None
        self.remove("/cloud")

    def apply_visibility(self) -> None:
        """Show or hide the nodes as the Display and Simulation checkboxes say."""
        c = self.controls
        flags = {
            "/part/axes": c.show_axes, "/part/axis_tips": c.show_axes, "/part/rectangles": c.show_rectangles,
            "/part/lines": c.show_lines, "/part/direction_marks": c.show_lines,
            "/part/viewpoints": c.show_viewpoints, "/part/moves": c.show_moves, "/cell/table": c.show_cell,
            "/cell/reach_map": c.show_cell, "/cell/riser": c.show_cell,
            "/cloud": c.show_cloud,
        }
        with self.lock:
            for name, flag in flags.items():
                h = self.handles.get(name)
                if h is not None:
                    h.visible = bool(flag.value)
            if self.urdf_vis is not None and self.robot_root is not None:
                self.robot_root.visible = bool(c.show_robot.value)
