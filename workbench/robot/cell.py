"""The robot cell: which robot, which tool frame, the scanner on the flange, the part and the table.

The cell lives in a YAML file (lengths in mm, angles in degrees) so that a calibrated hand-eye
transform or another part placement replaces the defaults without code changes. ``load_cell``
turns it into a frozen :class:`Cell` with 4x4 poses in millimetres (``T_a_b``, ``p_a = T_a_b @ p_b``).

Pose entries in the YAML are mappings ``{x, y, z, rx, ry, rz}`` (mm, deg; fixed-axis rotations about
x, then y, then z, as :func:`workbench.frames.pose_from_xyz_rpy_deg`); missing keys are 0.
Instead of ``scanner.T_flange_scanner`` the cell may name ``scanner.T_flange_scanner_file``: the
RESULT.json of ``workbench calibrate`` (path relative to the cell file), whose 4x4
``T_flange_scanner`` is then used.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from workbench.frames import make_pose, pose_from_xyz_rpy_deg
from workbench.plan.housing import ScannerHousing, housing_of_cell
from workbench.resources import cell_path as shipped_cell_path
from workbench.resources import default_cell_path, robots_dir
from workbench.robot.errors import CellError
from workbench.robot.opw import OpwParameters

#: The folder of the shipped cells (:func:`workbench.resources.robots_dir`: installed with the package).
ROBOTS_DIR = robots_dir()
#: The cell file of our ABB IRB 6640-185/2.80 with the real link shapes (the default of :func:`load_cell`).
DEFAULT_CELL_PATH = default_cell_path()
#: The second cell: the IRB 6640-180/2.55 of the seed article, links as boxes.
IRB6640_255_CELL_PATH = shipped_cell_path("abb_irb6640_180_255")
#: Clearance kept between any two checked objects when the cell file does not say (mm).
DEFAULT_CLEARANCE_MM = 10.0

_POSE_KEYS = ("x", "y", "z", "rx", "ry", "rz")


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Shape:
    """A box or cylinder of the cell (tool bracket, cable, fixture), lengths in mm.

    Attributes:
        name: collision object name (e.g. "bracket").
        kind: "box" (``size`` = edge lengths x, y, z) or "cylinder" (``size`` = radius, length
            along its +Z, 0).
        size: (3,) mm.
        T_frame_shape: the shape's centre seen from the frame it hangs on (tool0 for tool shapes,
            the robot base for fixtures), 4x4 mm.
    """

    name: str
    kind: str
    size: np.ndarray
    T_frame_shape: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "size", _frozen(self.size))
        object.__setattr__(self, "T_frame_shape", _frozen(self.T_frame_shape))


@dataclass(frozen=True, eq=False)
class Cell:
    """A robot cell read from a cell file. Lengths in mm, poses 4x4 in mm.

    Attributes:
        name: the robot's name, e.g. "ABB IRB 6640-180/2.55".
        urdf_path: absolute path of the robot's URDF (metres inside, as URDF requires).
        tool_frame: URDF frame of the flange (tool0).
        T_flange_scanner: scanner frame seen from the tool frame (hand-eye), 4x4 mm.
        T_base_part: part frame seen from the robot base, 4x4 mm.
        scanner_housing_size_mm: housing box edge lengths along scanner-frame x, y, z (mm).
        T_scanner_housing: the housing box centre seen from the scanner frame, 4x4 mm.
        table_size_mm: table box edge lengths (mm), in the table-box frame.
        T_base_table: the table box centre seen from the robot base, 4x4 mm.
        scanner_name: the scanner's name (informative).
        allowed_collisions: pairs of link names the collision checker never tests (optional).
        opw: closed-form kinematic parameters of the arm (metres, rad), or None (optional).
        source: the YAML file this cell was read from (None when built in code).
        q_home: (6,) the home joints (rad) every program starts and ends at, or None.
        cable_wrap: per joint name the (lower, upper) limits (rad) the tool cable allows, inside the
            URDF limits; the robot model narrows its joint limits to them.
        clearance_mm: distance every checked pair must keep; closer counts as a collision.
        tool_shapes: bracket, cable ... mounted on the tool frame (collision geometry).
        fixtures: static boxes in the robot base frame (``T_frame_shape`` = T_base_fixture).
        trigger_lag_ms: ``scanner.trigger_lag_ms``, how late the scanner's gate sees the trigger
            output change (ms, optional, default 0); the RAPID trigger distances make up for it.
        risers_mm: ``risers.heights_mm``, the riser heights the cell has (mm, sorted, 0 = the part
            on the table top); the automatic placement chooses one per set-up. Default (0,).
        riser_margin_mm: ``risers.margin_mm``, how far a riser's top reaches beyond the part's
            footprint (its xy bounding box) on every side (mm, default 0).
        riser_mm: the riser the part stands on in this cell (mm, 0 = none): a block under the part's
            footprint from the table top to the part's lowest point, in the collision model
            (:mod:`workbench.robot.riser`). Set by the placement (``cell.replace(riser_mm=...)``),
            never read from the file.
    """

    name: str
    urdf_path: Path
    tool_frame: str
    T_flange_scanner: np.ndarray
    T_base_part: np.ndarray
    scanner_housing_size_mm: np.ndarray
    T_scanner_housing: np.ndarray
    table_size_mm: np.ndarray
    T_base_table: np.ndarray
    scanner_name: str = ""
    allowed_collisions: tuple[tuple[str, str], ...] = ()
    opw: OpwParameters | None = None
    source: Path | None = None
    q_home: np.ndarray | None = None
    cable_wrap: tuple[tuple[str, float, float], ...] = ()
    clearance_mm: float = DEFAULT_CLEARANCE_MM
    tool_shapes: tuple[Shape, ...] = ()
    fixtures: tuple[Shape, ...] = ()
    trigger_lag_ms: float = 0.0
    risers_mm: tuple[float, ...] = (0.0,)
    riser_margin_mm: float = 0.0
    riser_mm: float = 0.0

    def __post_init__(self) -> None:
        for f in (
            "T_flange_scanner",
            "T_base_part",
            "scanner_housing_size_mm",
            "T_scanner_housing",
            "table_size_mm",
            "T_base_table",
        ):
            object.__setattr__(self, f, _frozen(getattr(self, f)))
        object.__setattr__(self, "urdf_path", Path(self.urdf_path))
        if self.q_home is not None:
            object.__setattr__(self, "q_home", _frozen(self.q_home))

    @property
    def scanner_housing(self) -> ScannerHousing:
        """The housing box, the tool shapes and the clearance as the planner's check takes them
        (:func:`workbench.plan.housing.housing_of_cell`)."""
        return housing_of_cell(self)

    @property
    def T_flange_housing(self) -> np.ndarray:
        """The housing box centre seen from the tool frame (4x4, mm)."""
        return self.T_flange_scanner @ self.T_scanner_housing

    def replace(self, **changes: Any) -> Cell:
        """A copy with some fields changed, e.g. ``cell.replace(T_base_part=T)``."""
        return dataclasses.replace(self, **changes)


# ----------------------------------------------------------------------------------------------
# parsing helpers: every failure names the file and the entry


class _Reader:
    def __init__(self, path: Path) -> None:
        self.path = path

    def fail(self, where: str, what: str) -> CellError:
        """A CellError naming the file and the entry ``where``."""
        return CellError(f"cell file {self.path}: {where}: {what}")

    def mapping(self, node: Any, where: str) -> dict:
        """``node`` if it is a mapping, else a CellError."""
        if not isinstance(node, dict):
            raise self.fail(where, f"expected a mapping (key: value entries), got {type(node).__name__}")
        return node

    def get(self, node: dict, key: str, where: str) -> Any:
        """``node[key]``; a CellError when it is missing or null."""
        if key not in node or node[key] is None:
            raise self.fail(f"{where}.{key}" if where else key, "missing required entry")
        return node[key]

    def string(self, node: dict, key: str, where: str) -> str:
        """``node[key]`` as a stripped, non-empty text."""
        value = self.get(node, key, where)
        if not isinstance(value, str) or not value.strip():
            raise self.fail(f"{where}.{key}", f"expected a non-empty text, got {value!r}")
        return value.strip()

    def number(self, value: Any, where: str) -> float:
        """``value`` as a finite float (a bool is refused)."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(where, f"expected a number, got {value!r}")
        if not np.isfinite(value):
            raise self.fail(where, f"expected a finite number, got {value!r}")
        return float(value)

    def vec3(self, node: dict, key: str, where: str, positive: bool = False) -> np.ndarray:
        """``node[key]`` as (3,) mm, every entry > 0 when ``positive``."""
        value = self.get(node, key, where)
        here = f"{where}.{key}"
        if not isinstance(value, list | tuple) or len(value) != 3:
            raise self.fail(here, f"expected a list of 3 numbers [x, y, z] in mm, got {value!r}")
        v = np.array([self.number(x, f"{here}[{i}]") for i, x in enumerate(value)])
        if positive and np.any(v <= 0):
            raise self.fail(here, f"every size must be > 0 mm, got {value!r}")
        return v

    def pose(self, node: dict, key: str, where: str) -> np.ndarray:
        """``node[key]`` {x, y, z (mm), rx, ry, rz (deg), missing ones 0} as a (4, 4) pose."""
        here = f"{where}.{key}"
        value = self.mapping(self.get(node, key, where), here)
        unknown = sorted(set(map(str, value)) - set(_POSE_KEYS))
        if unknown:
            raise self.fail(
                here, f"unknown pose key(s) {', '.join(unknown)}: use x, y, z (mm), rx, ry, rz (deg)"
            )
        xyz = [self.number(value.get(k, 0.0), f"{here}.{k}") for k in ("x", "y", "z")]
        rpy = [self.number(value.get(k, 0.0), f"{here}.{k}") for k in ("rx", "ry", "rz")]
        return pose_from_xyz_rpy_deg(np.array(xyz), np.array(rpy))


def _shape(r: _Reader, node: Any, where: str, frame_key: str) -> Shape:
    """``{name, box: [x, y, z]} | {name, cylinder: {radius, length}}`` plus a pose under frame_key."""
    node = r.mapping(node, where)
    name = r.string(node, "name", where)
    if ("box" in node) == ("cylinder" in node):
        raise r.fail(where, "give exactly one of box: [x, y, z] (mm) or cylinder: {radius, length} (mm)")
    if "box" in node:
        kind, size = "box", r.vec3(node, "box", where, positive=True)
    else:
        cyl = r.mapping(node["cylinder"], f"{where}.cylinder")
        radius = r.number(r.get(cyl, "radius", f"{where}.cylinder"), f"{where}.cylinder.radius")
        length = r.number(r.get(cyl, "length", f"{where}.cylinder"), f"{where}.cylinder.length")
        if radius <= 0 or length <= 0:
            raise r.fail(f"{where}.cylinder", f"radius and length must be > 0 mm, got {radius}, {length}")
        kind, size = "cylinder", np.array([radius, length, 0.0])
    return Shape(name, kind, size, r.pose(node, frame_key, where))


def _shapes(r: _Reader, node: Any, where: str, frame_key: str, reserved: set[str]) -> tuple[Shape, ...]:
    if node is None:
        return ()
    if not isinstance(node, list):
        raise r.fail(where, f"expected a list of shapes, got {node!r}")
    shapes = tuple(_shape(r, s, f"{where}[{i}]", frame_key) for i, s in enumerate(node))
    names = [s.name for s in shapes]
    clash = sorted({n for n in names if names.count(n) > 1 or n in reserved})
    if clash:
        raise r.fail(where, f"shape name(s) {', '.join(clash)} used twice or taken by a link or cell object")
    return shapes


def _joint_limits_deg(r: _Reader, robot: dict, urdf_path: Path) -> tuple[np.ndarray | None, tuple]:
    """``robot.home`` (6 joint angles, deg) and ``robot.cable_wrap`` ({joint: [lo, hi]} deg), checked
    against the URDF's joints and limits."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(urdf_path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise r.fail("robot.urdf", f"{urdf_path} cannot be read: {exc}") from None
    parent_of = {j.find("child").get("link"): j.find("parent").get("link") for j in root.findall("joint")}

    def depth(link: str) -> int:
        n = 0
        while link in parent_of and n < 1000:
            link, n = parent_of[link], n + 1
        return n

    limits = {}
    movable = [j for j in root.findall("joint") if j.get("type") in ("revolute", "prismatic") and j.find("mimic") is None]
    for j in sorted(movable, key=lambda j: depth(j.find("child").get("link"))):  # chain order, base first
        lim = j.find("limit")
        limits[j.get("name")] = (float(lim.get("lower", "nan")), float(lim.get("upper", "nan"))) if lim is not None else (
            -np.inf, np.inf)
    names = list(limits)
    home = None
    if robot.get("home") is not None:
        value = robot["home"]
        if not isinstance(value, list) or len(value) != len(names):
            raise r.fail("robot.home", f"expected {len(names)} joint angles in degrees ({', '.join(names)})")
        home = np.radians([r.number(v, f"robot.home[{i}]") for i, v in enumerate(value)])
        for name, q in zip(names, home, strict=True):
            lo, hi = limits[name]
            if not lo - 1e-9 <= q <= hi + 1e-9:
                raise r.fail("robot.home", f"{name} = {np.degrees(q):g} deg is outside its limits "
                             f"{np.degrees(lo):.1f} .. {np.degrees(hi):.1f} deg")
    wrap = []
    node = robot.get("cable_wrap")
    if node is not None:
        node = r.mapping(node, "robot.cable_wrap")
        for name, value in node.items():
            here = f"robot.cable_wrap.{name}"
            if name not in limits:
                raise r.fail(here, f"no joint {name!r} in the URDF (joints: {', '.join(names)})")
            if not isinstance(value, list) or len(value) != 2:
                raise r.fail(here, f"expected [lower, upper] in degrees, got {value!r}")
            lo, hi = (np.radians(r.number(v, f"{here}[{i}]")) for i, v in enumerate(value))
            ulo, uhi = limits[name]
            if not (ulo - 1e-9 <= lo < hi <= uhi + 1e-9):
                raise r.fail(here, f"[{value[0]}, {value[1]}] deg must be increasing and inside the URDF limits "
                             f"{np.degrees(ulo):.1f} .. {np.degrees(uhi):.1f} deg")
            wrap.append((str(name), float(lo), float(hi)))
        if home is not None:
            for name, lo, hi in wrap:
                q = home[names.index(name)]
                if not lo - 1e-9 <= q <= hi + 1e-9:
                    raise r.fail("robot.home", f"{name} = {np.degrees(q):g} deg is outside its cable-wrap limits")
    return home, tuple(wrap)


def _hand_eye_file(r: _Reader, cell_path: Path, value: Any) -> np.ndarray:
    """``scanner.T_flange_scanner_file``: the RESULT.json of ``workbench calibrate`` (its
    ``T_flange_scanner``, a 4x4 matrix in mm), the path relative to the cell file."""
    import json

    where = "scanner.T_flange_scanner_file"
    if not isinstance(value, str) or not value.strip():
        raise r.fail(where, f"expected the path of a calibration result (RESULT.json), got {value!r}")
    file = (cell_path.parent / value.strip()).resolve()
    try:
        doc = json.loads(file.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise r.fail(where, f"{file} does not exist (paths are relative to the cell file)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise r.fail(where, f"{file} is not a readable JSON file: {exc}") from None
    try:
        T = np.array(doc["T_flange_scanner"], dtype=float)
    except (KeyError, TypeError, ValueError):
        raise r.fail(where, f"{file} holds no T_flange_scanner 4x4 matrix (write it with `workbench calibrate`)") from None
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise r.fail(where, f"{file}: T_flange_scanner must be a 4x4 matrix of finite numbers (mm)")
    R = T[:3, :3]
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9) or not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or (
        np.linalg.det(R) < 0
    ):
        raise r.fail(where, f"{file}: T_flange_scanner is not a rigid transform (rotation and translation in mm)")
    return make_pose(R, T[:3, 3])


def _risers(r: _Reader, node: Any) -> tuple[tuple[float, ...], float]:
    """``risers: {heights_mm: [0, 150, 300], margin_mm: 0}``: the riser heights (mm, sorted,
    distinct, each in 0..2000) and the margin of their top around the part's footprint (mm, 0..500)."""
    if node is None:
        return (0.0,), 0.0
    node = r.mapping(node, "risers")
    unknown = sorted(set(map(str, node)) - {"heights_mm", "margin_mm"})
    if unknown:
        raise r.fail("risers", f"unknown key(s) {', '.join(unknown)}: use heights_mm (list, mm) and margin_mm (mm)")
    value = r.get(node, "heights_mm", "risers")
    if not isinstance(value, list) or not value:
        raise r.fail("risers.heights_mm", f"expected a non-empty list of heights in mm, e.g. [0, 150, 300], got {value!r}")
    heights = [r.number(v, f"risers.heights_mm[{i}]") for i, v in enumerate(value)]
    if any(not 0.0 <= h <= 2000.0 for h in heights) or len(set(heights)) != len(heights):
        raise r.fail("risers.heights_mm", f"heights must be distinct and within 0..2000 mm, got {value!r}")
    margin = r.number(node.get("margin_mm", 0.0), "risers.margin_mm")
    if not 0.0 <= margin <= 500.0:
        raise r.fail("risers.margin_mm", f"must be within 0..500 mm, got {margin:g}")
    return tuple(sorted(heights)), margin


def bundled_cells() -> dict[str, Path]:
    """The cells that ship with the project, by name (their folder under ``robots/``)."""
    return {p.parent.name: p for p in sorted(ROBOTS_DIR.glob("*/cell.yaml"))}


def cell_path(name_or_path: str | Path | None) -> Path:
    """The cell file for ``--cell``: None is the default cell, a bundled cell's name (e.g.
    ``abb_irb6640_180_255``) its file, anything else a path."""
    if name_or_path is None:
        return DEFAULT_CELL_PATH
    return bundled_cells().get(str(name_or_path), Path(name_or_path))


def load_cell(path: str | Path | None = None) -> Cell:
    """Read a cell file (YAML, mm and degrees); the default is our IRB 6640-185/2.80 cell. ``path``
    may also name a bundled cell (:func:`cell_path`).

    Raises :class:`~workbench.robot.errors.CellError` (a ``WorkbenchError``) naming the file and
    the entry when the file is missing, is not valid YAML, lacks an entry or holds a wrong value.
    """
    path = cell_path(path)
    r = _Reader(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise CellError(f"cell file {path} does not exist") from None
    except OSError as exc:
        raise CellError(f"cell file {path} cannot be read: {exc}") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise CellError(f"cell file {path} is not valid YAML{at}: {problem}") from None
    if doc is None:
        raise CellError(f"cell file {path} is empty")
    doc = r.mapping(doc, "top level")

    robot = r.mapping(r.get(doc, "robot", ""), "robot")
    name = r.string(robot, "name", "robot")
    urdf_rel = r.string(robot, "urdf", "robot")
    tool_frame = r.string(robot, "tool_frame", "robot")
    urdf_path = (path.parent / urdf_rel).resolve()
    allowed = robot.get("allowed_collisions") or []
    if not isinstance(allowed, list) or not all(
        isinstance(p, list) and len(p) == 2 and all(isinstance(x, str) for x in p) for p in allowed
    ):
        raise r.fail("robot.allowed_collisions", f"expected a list of [link, link] pairs, got {allowed!r}")
    if not urdf_path.is_file():
        raise r.fail(
            "robot.urdf", f"URDF file {urdf_path} does not exist (paths are relative to the cell file)"
        )

    opw = None
    if robot.get("opw") is not None:
        node = r.mapping(robot["opw"], "robot.opw")
        lengths = {
            k: r.number(r.get(node, k, "robot.opw"), f"robot.opw.{k}") / 1000.0
            for k in ("a1", "a2", "b", "c1", "c2", "c3", "c4")
        }
        offsets = node.get("offsets", [0.0] * 6)
        signs = node.get("signs", [1] * 6)
        if not isinstance(offsets, list) or len(offsets) != 6:
            raise r.fail("robot.opw.offsets", f"expected 6 joint offsets in degrees, got {offsets!r}")
        if not isinstance(signs, list) or len(signs) != 6 or any(x not in (1, -1) for x in signs):
            raise r.fail("robot.opw.signs", f"expected 6 signs, each 1 or -1, got {signs!r}")
        opw = OpwParameters(
            **lengths,
            offsets=tuple(np.radians(r.number(x, f"robot.opw.offsets[{i}]")) for i, x in enumerate(offsets)),
            signs=tuple(int(x) for x in signs),
        )

    scanner = r.mapping(r.get(doc, "scanner", ""), "scanner")
    scanner_name = scanner.get("name") or ""
    if not isinstance(scanner_name, str):
        raise r.fail("scanner.name", f"expected a text, got {scanner_name!r}")
    trigger_lag_ms = 0.0
    if scanner.get("trigger_lag_ms") is not None:
        trigger_lag_ms = r.number(scanner["trigger_lag_ms"], "scanner.trigger_lag_ms")
        if not 0.0 <= trigger_lag_ms <= 500.0:
            raise r.fail("scanner.trigger_lag_ms", f"must be within 0..500 ms, got {trigger_lag_ms:g}")
    if scanner.get("T_flange_scanner_file") is not None:
        if scanner.get("T_flange_scanner") is not None:
            raise r.fail(
                "scanner", "give either T_flange_scanner or T_flange_scanner_file (a calibration result), not both"
            )
        T_flange_scanner = _hand_eye_file(r, path, scanner["T_flange_scanner_file"])
    else:
        T_flange_scanner = r.pose(scanner, "T_flange_scanner", "scanner")
    housing = r.mapping(r.get(scanner, "housing", "scanner"), "scanner.housing")
    housing_size = r.vec3(housing, "size", "scanner.housing", positive=True)
    T_scanner_housing = r.pose(housing, "T_scanner_housing", "scanner.housing")

    part = r.mapping(r.get(doc, "part", ""), "part")
    T_base_part = r.pose(part, "T_base_part", "part")

    table = r.mapping(r.get(doc, "table", ""), "table")
    table_size = r.vec3(table, "size", "table", positive=True)
    table_centre = r.vec3(table, "centre", "table")
    table_rz = r.number(table.get("rz", 0.0), "table.rz")
    c, s = np.cos(np.radians(table_rz)), np.sin(np.radians(table_rz))
    T_base_table = make_pose(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), table_centre)

    q_home, cable_wrap = _joint_limits_deg(r, robot, urdf_path)
    clearance = DEFAULT_CLEARANCE_MM
    if doc.get("collision") is not None:
        node = r.mapping(doc["collision"], "collision")
        if node.get("clearance_mm") is not None:
            clearance = r.number(node["clearance_mm"], "collision.clearance_mm")
            if clearance < 0:
                raise r.fail("collision.clearance_mm", f"must be >= 0 mm, got {clearance:g}")
    risers, riser_margin = _risers(r, doc.get("risers"))
    reserved = {"scanner", "part", "table", "riser"}
    tool_shapes = _shapes(r, scanner.get("tool_shapes"), "scanner.tool_shapes", "T_flange_shape", reserved)
    reserved |= {s.name for s in tool_shapes}
    fixtures = _shapes(r, doc.get("fixtures"), "fixtures", "T_base_fixture", reserved)

    return Cell(
        name=name,
        urdf_path=urdf_path,
        tool_frame=tool_frame,
        T_flange_scanner=T_flange_scanner,
        T_base_part=T_base_part,
        scanner_housing_size_mm=housing_size,
        T_scanner_housing=T_scanner_housing,
        table_size_mm=table_size,
        T_base_table=T_base_table,
        scanner_name=scanner_name.strip(),
        allowed_collisions=tuple((a, b) for a, b in allowed),
        opw=opw,
        source=path.resolve(),
        q_home=q_home,
        cable_wrap=cable_wrap,
        clearance_mm=clearance,
        tool_shapes=tool_shapes,
        fixtures=fixtures,
        trigger_lag_ms=trigger_lag_ms,
        risers_mm=risers,
        riser_margin_mm=riser_margin,
    )


def placement_from_string(text: str) -> np.ndarray:
    """``--placement x,y,z,rx,ry,rz`` (mm, deg) -> T_base_part (4x4, mm).

    The six numbers are the part frame's origin in the robot base frame (mm) and its fixed-axis
    rotations about base x, then y, then z (degrees), as the poses of the cell file. Separators are
    commas (spaces around them are ignored). Raises :class:`~workbench.robot.errors.CellError`
    (a ``WorkbenchError``: exit code 2 at the command line) with a readable message otherwise.
    """
    usage = "use --placement x,y,z,rx,ry,rz: six numbers, mm then degrees, e.g. 1600,0,600,0,0,90"
    if not isinstance(text, str) or not text.strip():
        raise CellError(f"empty part placement: {usage}")
    fields = [f.strip() for f in text.strip().split(",")]
    if len(fields) != 6:
        raise CellError(f"part placement {text!r} has {len(fields)} value(s), not 6: {usage}")
    values = []
    for name, f in zip(_POSE_KEYS, fields, strict=True):
        try:
            v = float(f)
        except ValueError:
            raise CellError(f"part placement {text!r}: {name} = {f!r} is not a number; {usage}") from None
        if not np.isfinite(v):
            raise CellError(f"part placement {text!r}: {name} = {f!r} is not finite; {usage}")
        values.append(v)
    return pose_from_xyz_rpy_deg(np.array(values[:3]), np.array(values[3:]))


def cell_for_urdf(urdf_path: str | Path, tool_frame: str = "tool0", base: Cell | None = None) -> Cell:
    """A cell for another robot (``--robot PATH --tool-frame NAME``): its URDF and tool frame with
    the scanner, table and part placement of ``base`` (default: our IRB 6640 cell file).

    The robot's name is the URDF's ``<robot name=...>``; no OPW parameters (no closed-form seeds,
    no ABB confdata, so no RAPID export), no extra allowed collision pairs, no home position and no
    cable-wrap limits (they belong to the base cell's robot).
    """
    import xml.etree.ElementTree as ET

    path = Path(urdf_path).expanduser().resolve()
    if not path.is_file():
        raise CellError(f"robot URDF {path} does not exist")
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise CellError(f"robot URDF {path} cannot be read: {exc}") from None
    if root.tag != "robot":
        raise CellError(f"robot URDF {path}: the top element is <{root.tag}>, not <robot>")
    if not tool_frame or not isinstance(tool_frame, str):
        raise CellError("the tool frame name must be a non-empty text (--tool-frame NAME)")
    base = base if base is not None else load_cell()
    return base.replace(
        name=root.get("name") or path.stem,
        urdf_path=path,
        tool_frame=tool_frame,
        allowed_collisions=(),
        opw=None,
        source=None,
        q_home=None,
        cable_wrap=(),
    )
