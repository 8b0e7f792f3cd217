"""STEP and IGES input through OpenCASCADE (the ``cadquery-ocp`` binding, extra ``workbench[cad]``).

The file's length unit is read from the file (STEP: the representation's LENGTH_UNIT; IGES: the
global section's unit flag); OpenCASCADE converts the geometry to millimetres on transfer. Each
B-rep face is tessellated with a chordal (linear) deflection ``tolerance_mm`` and an angular
deflection, and every triangle keeps the face it came from, with the face's surface type and
parameters (``workbench.cad.brep.BrepFaces``).
"""

from __future__ import annotations

import math
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from workbench.cad.brep import BSPLINE, CONE, CYLINDER, OTHER, PLANE, SPHERE, TORUS, BrepFaces
from workbench.errors import PartError

#: STEP application protocols whose part geometry the reader takes (FILE_SCHEMA names, prefixes).
STEP_SCHEMAS = ("CONFIG_CONTROL_DESIGN", "AUTOMOTIVE_DESIGN", "AP203", "AP214", "AP242")

#: Angular deflection of the tessellation (deg): a facet normal is within half of it of the surface.
ANGULAR_DEFLECTION_DEG = 10.0

#: OpenCASCADE's unit names -> the workbench's unit names (Part.units).
FILE_UNIT_NAMES = {"millimetre": "mm", "millimeter": "mm", "mm": "mm", "inch": "in", "in": "in", "metre": "m",
                   "meter": "m", "m": "m"}  # fmt: skip

#: Up to this many boundary loops on any one face (its outer loop and its holes) a part is meshed
#: with OpenCASCADE's default triangulator (Watson), the one the kernel's own STL export uses
#: (build123d's ``export_stl``, CadQuery, FreeCAD): the STEP as read and the STL that kernel writes
#: of the same B-rep are then the same triangles. Above it, with the Delabella triangulator: Watson's
#: time grows fast with the holes in one face (a plate with 144 holes in its top: 4.3 s against
#: 0.7 s), so such a part is read fast but its diagonals differ from such an STL's (a warning says so).
DEFAULT_MESHER_MAX_LOOPS = 16

INSTALL_HINT = "install workbench[cad] (pip install 'workbench[cad]', which brings cadquery-ocp)"


def default_tolerance_mm(scan_width_mm: float, step_mm: float) -> float:
    """Chordal tolerance of the tessellation: min(step, w / 200), mm.

    The scanner resolves the surface at about the step along a line and at w / 640 across it; a
    chord error below both the step and w / 200 keeps the tessellation error under the spacing of
    the measured points, so the plan (and the simulated coverage) does not see the facets.
    """
    return float(min(step_mm, scan_width_mm / 200.0))


def _ocp():
    try:
        import OCP  # noqa: F401
    except ImportError:
        raise PartError(f"reading STEP/IGES needs OpenCASCADE: {INSTALL_HINT}") from None
    from OCP.Message import Message, Message_Gravity

    for printer in Message.DefaultMessenger_s().Printers():
        printer.SetTraceLevel(Message_Gravity.Message_Fail)


def _step_schema(data: bytes) -> str | None:
    head = data[:20000].decode("latin-1", errors="replace")
    m = re.search(r"FILE_SCHEMA\s*\(\s*\(\s*'([^']*)'", head, re.IGNORECASE)
    return m.group(1) if m else None


def _check_step_text(data: bytes, label: str) -> None:
    head = data[:200].lstrip().decode("latin-1", errors="replace").upper()
    if not head.startswith("ISO-10303-21"):
        raise PartError(f"{label} is not a STEP file (it does not start with ISO-10303-21): export it again as STEP")
    schema = _step_schema(data)
    if schema is None:
        raise PartError(f"{label}: the STEP header names no FILE_SCHEMA; the file is corrupt: export it again")
    if not schema.upper().startswith(STEP_SCHEMAS):
        raise PartError(
            f"{label}: STEP schema {schema!r} is not one for part geometry that the reader takes "
            "(AP203, AP214, AP242): export the part as STEP AP214 or AP242"
        )


def _file_unit(reader) -> str:
    """The length unit the file states (STEP: its LENGTH_UNITs; IGES: the global section's)."""
    if hasattr(reader, "IGESModel"):
        name = reader.IGESModel().GlobalSection().UnitName()
        return name.ToCString() if name is not None else "unknown"
    from OCP.OCP.collections import Sequence_TCollection_AsciiString as Names

    length, angle, solid = Names(), Names(), Names()
    reader.FileUnits(length, angle, solid)
    names = sorted({n.ToCString() for n in length})
    return ",".join(names) if names else "unknown"


def _read_shape(path: Path, kind: str, label: str):
    """(shape, file length unit, solid names or None) of a STEP/IGES file, geometry in mm."""
    from OCP.IFSelect import IFSelect_RetDone
    from OCP.IGESControl import IGESControl_Reader
    from OCP.Interface import Interface_Static
    from OCP.STEPControl import STEPControl_Reader

    Interface_Static.SetCVal_s("xstep.cascade.unit", "MM")
    reader = STEPControl_Reader() if kind == "step" else IGESControl_Reader()
    if hasattr(reader, "SetSystemLengthUnit"):
        reader.SetSystemLengthUnit(1.0)
    status = reader.ReadFile(str(path))
    if status != IFSelect_RetDone:
        raise PartError(f"{label} could not be read as {kind.upper()} ({status.name}): the file is corrupt or "
                        "truncated: export it again")  # fmt: skip
    unit = _file_unit(reader)
    if reader.NbRootsForTransfer() == 0:
        raise PartError(f"{label} holds no shape to transfer (no solid, shell or face): export the part again")
    reader.TransferRoots()
    if reader.NbShapes() == 0:
        raise PartError(f"{label}: no shape could be transferred from the file: it is corrupt or holds no geometry")
    shape = reader.OneShape()
    names = _solid_names(reader, shape) if kind == "step" else None
    return shape, unit, names


def _solid_names(reader, shape) -> list[str]:
    """Names of the solids of ``shape`` (in explorer order) from their STEP entities ('' if none)."""
    from OCP.TopAbs import TopAbs_SOLID
    from OCP.TopExp import TopExp_Explorer

    tr = reader.WS().TransferReader()
    names = []
    exp = TopExp_Explorer(shape, TopAbs_SOLID)
    while exp.More():
        name = ""
        try:
            ent = tr.EntityFromShapeResult(exp.Current(), 1)
            if ent is not None and hasattr(ent, "Name") and ent.Name() is not None:
                name = ent.Name().ToCString()
        except Exception:  # a name is a convenience; an entity without one is fine
            name = ""
        names.append(name)
        exp.Next()
    return names


def _subshapes(shape, kind) -> list:
    from OCP.TopExp import TopExp_Explorer

    out, exp = [], TopExp_Explorer(shape, kind)
    while exp.More():
        out.append(exp.Current())
        exp.Next()
    return out


def _pick_solids(solids: list, names: list[str], solid: str | int | None, label: str) -> tuple[list, list[str]]:
    """The solids to plan: all (solid None), or the one named or indexed (1-based in messages)."""
    listing = ", ".join(f"{k}:{n or '(unnamed)'}" for k, n in enumerate(names))
    if solid is None or solid == "":
        return list(range(len(solids))), []
    text = str(solid)
    if text.lstrip("-").isdigit():
        k = int(text)
        if not 0 <= k < len(solids):
            raise PartError(f"{label}: --solid {k} does not exist; the file has {len(solids)} solids ({listing})")
        return [k], []
    hits = [k for k, n in enumerate(names) if n == text] or [k for k, n in enumerate(names) if n.lower() == text.lower()]
    if not hits:
        raise PartError(f"{label}: no solid named {text!r}; the solids are {listing}: give --solid NAME or INDEX")
    return hits[:1], ([f"{len(hits)} solids are named {text!r}: planned the first (index {hits[0]})"]
                      if len(hits) > 1 else [])  # fmt: skip


def _xyz(p) -> tuple:
    return (p.X(), p.Y(), p.Z())


def _analytic(kind: int, surface) -> tuple[int, tuple, tuple, float, float, float]:
    """(type, origin, axis, radius, minor radius, half angle deg) of a gp_ surface of type ``kind``."""
    nan = math.nan
    if kind == PLANE:
        ax = surface.Axis()
        return PLANE, _xyz(ax.Location()), _xyz(ax.Direction()), nan, nan, nan
    if kind == CYLINDER:
        ax = surface.Axis()
        return CYLINDER, _xyz(ax.Location()), _xyz(ax.Direction()), surface.Radius(), nan, nan
    if kind == CONE:
        ax = surface.Axis()
        return CONE, _xyz(ax.Location()), _xyz(ax.Direction()), surface.RefRadius(), nan, math.degrees(surface.SemiAngle())
    if kind == SPHERE:
        return SPHERE, _xyz(surface.Location()), (nan,) * 3, surface.Radius(), nan, nan
    ax = surface.Axis()
    return TORUS, _xyz(ax.Location()), _xyz(ax.Direction()), surface.MajorRadius(), surface.MinorRadius(), nan


def _face_parameters(face, tolerance_mm: float) -> tuple[int, tuple, tuple, float, float, float, bool]:
    """(type, origin, axis, radius, minor radius, half angle deg, recognised) of a B-rep face.

    The adaptor's surface is already placed by the face's location (part frame). A face whose
    surface is not analytic in the file (IGES writes cylinders as surfaces of
    revolution, some CAD systems write B-splines) is tested with OpenCASCADE's canonical
    recognition at a tenth of the tessellation tolerance and typed by what it is.
    """
    from OCP.BRepAdaptor import BRepAdaptor_Surface
    from OCP.GeomAbs import GeomAbs_SurfaceType as T

    s = BRepAdaptor_Surface(face, True)
    kind = s.GetType()
    analytic = {T.GeomAbs_Plane: (PLANE, s.Plane), T.GeomAbs_Cylinder: (CYLINDER, s.Cylinder),
                T.GeomAbs_Cone: (CONE, s.Cone), T.GeomAbs_Sphere: (SPHERE, s.Sphere), T.GeomAbs_Torus: (TORUS, s.Torus)}  # fmt: skip
    if kind in analytic:
        code, get = analytic[kind]
        return _analytic(code, get()) + (False,)
    from OCP.gp import gp_Cone, gp_Cylinder, gp_Pln, gp_Sphere
    from OCP.ShapeAnalysis import ShapeAnalysis_CanonicalRecognition

    recognise = ShapeAnalysis_CanonicalRecognition(face)
    tol = 0.1 * tolerance_mm
    for code, test, gp in ((PLANE, recognise.IsPlane, gp_Pln), (CYLINDER, recognise.IsCylinder, gp_Cylinder),
                           (CONE, recognise.IsCone, gp_Cone), (SPHERE, recognise.IsSphere, gp_Sphere)):  # fmt: skip
        surface = gp()
        try:
            if test(tol, surface):  # its placement is refitted to the face's nodes (``_place``)
                return _analytic(code, surface) + (True,)
        except Exception:  # recognition is best effort: the face keeps its file type
            break
    nan = math.nan
    spline = kind in (T.GeomAbs_BSplineSurface, T.GeomAbs_BezierSurface)
    return (BSPLINE if spline else OTHER), (nan,) * 3, (nan,) * 3, nan, nan, nan, False


def _place(kind: int, nodes: np.ndarray, origin: tuple, axis: tuple) -> tuple[tuple, tuple]:
    """Origin (and plane normal) of a recognised surface fitted to its face's nodes (k, 3) mm.

    Canonical recognition returns the surface in the face's local frame; the nodes are in the part
    frame, so the placement is taken from them: a plane through their centroid with their best-fit
    normal, an axis through the least-squares centre of their projection (cylinder, cone), a
    least-squares sphere centre.
    """
    centre = nodes.mean(axis=0)
    rel = nodes - centre
    if kind == PLANE:
        normal = np.linalg.svd(rel, full_matrices=False)[2][-1]
        return tuple(centre), tuple(normal if normal @ np.asarray(axis) >= 0 else -normal)
    if kind == SPHERE:
        A = np.hstack([2 * rel, np.ones((len(rel), 1))])
        sol = np.linalg.lstsq(A, (rel**2).sum(axis=1), rcond=None)[0]
        return tuple(centre + sol[:3]), axis
    a = np.asarray(axis, dtype=float)
    u = np.cross(a, [1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.cross(a, [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(a, u)
    xy = np.stack([rel @ u, rel @ v], axis=1)
    A = np.hstack([2 * xy, np.ones((len(xy), 1))])
    c = np.linalg.lstsq(A, (xy**2).sum(axis=1), rcond=None)[0]
    if kind == CONE:  # the reference radius is at the origin's height: keep the file's height
        h = (np.asarray(origin) - centre) @ a if np.all(np.isfinite(origin)) else 0.0
        return tuple(centre + c[0] * u + c[1] * v + h * a), axis
    return tuple(centre + c[0] * u + c[1] * v), axis


def _sew(shape, tolerance_mm: float):
    """Faces of a surface model sewn into shells (and solids where they close)."""
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeSolid, BRepBuilderAPI_Sewing
    from OCP.TopAbs import TopAbs_SHELL
    from OCP.TopoDS import TopoDS

    sewing = BRepBuilderAPI_Sewing(max(1e-3, 0.1 * tolerance_mm))
    sewing.Add(shape)
    sewing.Perform()
    sewn = sewing.SewedShape()
    shells = _subshapes(sewn, TopAbs_SHELL)
    if len(shells) == 1 and shells[0].Closed():
        maker = BRepBuilderAPI_MakeSolid(TopoDS.Shell(shells[0]) if hasattr(TopoDS, "Shell") else TopoDS.Shell_s(shells[0]))
        if maker.IsDone():
            return maker.Solid()
    return sewn


def _mesh_parameters(tolerance_mm: float, angular_deflection_deg: float, default_mesher: bool = True):
    """BRepMesh parameters: chordal ``tolerance_mm``, angular ``angular_deflection_deg`` (the reader's
    ANGULAR_DEFLECTION_DEG; it, not the chord, sets the triangles of every curved face below ~130 mm
    radius at the default 0.5 mm, as it does build123d's STL export), in parallel, with the default
    (Watson) triangulator, or with Delabella when not ``default_mesher`` (DEFAULT_MESHER_MAX_LOOPS)."""
    from OCP.IMeshTools import IMeshTools_MeshAlgoType, IMeshTools_Parameters

    p = IMeshTools_Parameters()
    p.Deflection = float(tolerance_mm)
    p.Angle = math.radians(angular_deflection_deg)
    p.Relative = False
    p.InParallel = True
    algo = IMeshTools_MeshAlgoType
    p.MeshAlgo = algo.IMeshTools_MeshAlgoType_Watson if default_mesher else algo.IMeshTools_MeshAlgoType_Delabella
    return p


def tessellate(shapes: list, solid_index: list[int], tolerance_mm: float,
               angular_deflection_deg: float = ANGULAR_DEFLECTION_DEG) -> tuple[np.ndarray, np.ndarray, dict]:
    """(vertices (n, 3) mm, triangles (m, 3), face arrays) of the faces of ``shapes``.

    Faces are meshed with OpenCASCADE's BRepMesh (``_mesh_parameters``; Watson up to
    DEFAULT_MESHER_MAX_LOOPS loops on a face, else Delabella: ``info["mesher"]``); a reversed face's
    triangles are flipped so they wind outward.
    """
    from OCP.BRep import BRep_Tool
    from OCP.BRepMesh import BRepMesh_IncrementalMesh
    from OCP.TopAbs import TopAbs_FACE, TopAbs_REVERSED, TopAbs_WIRE
    from OCP.TopLoc import TopLoc_Location
    from OCP.TopoDS import TopoDS

    verts, tris, fids = [], [], []
    info: dict[str, list] = {k: [] for k in ("types", "origin", "axis", "radius", "minor", "half", "solid")}
    offset = 0
    loops = max((len(_subshapes(face, TopAbs_WIRE)) for shape in shapes for face in _subshapes(shape, TopAbs_FACE)),
                default=0)  # fmt: skip
    default_mesher = loops <= DEFAULT_MESHER_MAX_LOOPS
    for shape, owner in zip(shapes, solid_index, strict=True):
        BRepMesh_IncrementalMesh(shape, _mesh_parameters(tolerance_mm, angular_deflection_deg, default_mesher))
        for face_shape in _subshapes(shape, TopAbs_FACE):
            face = TopoDS.Face(face_shape) if hasattr(TopoDS, "Face") else TopoDS.Face_s(face_shape)
            loc = TopLoc_Location()
            poly = BRep_Tool.Triangulation_s(face, loc)
            if poly is None or poly.NbTriangles() == 0:
                continue
            nodes = np.array([poly.Node(i).Coord() for i in range(1, poly.NbNodes() + 1)])
            if not loc.IsIdentity():  # the face is placed by a location: apply it to its nodes
                T = loc.Transformation()
                R = np.array([[T.Value(r, c) for c in (1, 2, 3)] for r in (1, 2, 3)])
                nodes = nodes @ R.T + np.array([T.Value(r, 4) for r in (1, 2, 3)])
            tri = np.array([poly.Triangle(i).Get() for i in range(1, poly.NbTriangles() + 1)], dtype=np.int64) - 1
            if face.Orientation() == TopAbs_REVERSED:
                tri = tri[:, ::-1]
            kind, origin, axis, radius, minor, half, recognised = _face_parameters(face, tolerance_mm)
            if recognised and len(nodes) >= 4 and kind in (PLANE, CYLINDER, CONE, SPHERE):
                origin, axis = _place(kind, nodes, origin, axis)
            fid = len(info["types"])
            for key, value in zip(info, (kind, origin, axis, radius, minor, half, owner), strict=True):
                info[key].append(value)
            verts.append(nodes)
            tris.append(tri + offset)
            fids.append(np.full(len(tri), fid, dtype=np.int64))
            offset += len(nodes)
    info["mesher"] = "Watson" if default_mesher else "Delabella"
    if not tris:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), info
    info["face_id"] = np.concatenate(fids)
    return np.vstack(verts), np.vstack(tris), info


@dataclass(frozen=True, eq=False)
class CadMesh:
    """A tessellated STEP/IGES file: vertices (n, 3) mm, triangles (m, 3), their B-rep faces, the
    reader's warnings and the file's unit as ``Part.units`` names it (mm, in, m or the file's name)."""

    vertices: np.ndarray
    triangles: np.ndarray
    brep: BrepFaces
    warnings: tuple[str, ...]
    units: str


def read_cad_bytes(
    data: bytes,
    file_type: str,
    name: str,
    source: str | None = None,
    tolerance_mm: float | None = None,
    solid: str | int | None = None,
    angular_deflection_deg: float = ANGULAR_DEFLECTION_DEG,
) -> CadMesh:
    """Read STEP/IGES content (``file_type`` step, stp, iges, igs) into a tessellated CadMesh in mm.

    ``tolerance_mm``: chordal deflection (default ``default_tolerance_mm`` of the default scan
    parameters). ``solid``: only that solid (name or 0-based index); by default every solid of the
    file, together as one part. ``angular_deflection_deg``: the mesher's angular deflection
    (finer for a reference surface, ``workbench.bench.step.reference_part``). Raises PartError for every bad input. ``workbench.part.load_part``
    and ``part_from_bytes`` call this and clean the result into a Part (``Part.brep``).
    """
    from workbench.params import ScanParams

    label = source or name
    kind = "step" if file_type.lower().lstrip(".") in ("step", "stp") else "iges"
    if len(data) == 0:
        raise PartError(f"{label} is empty (0 bytes): export the part again from CAD")
    if tolerance_mm is None:
        d = ScanParams()
        tolerance_mm = default_tolerance_mm(d.scan_width_mm, d.step_mm)
    if not (isinstance(tolerance_mm, int | float) and math.isfinite(tolerance_mm) and tolerance_mm > 0):
        raise PartError(f"--tolerance must be a positive length in mm, got {tolerance_mm!r}")
    if kind == "step":
        _check_step_text(data, label)
    _ocp()
    from OCP.TopAbs import TopAbs_FACE, TopAbs_SHELL, TopAbs_SOLID

    with tempfile.TemporaryDirectory(prefix="workbench-cad-") as tmp:
        path = Path(tmp) / f"part.{kind}"
        path.write_bytes(data)
        shape, unit, names = _read_shape(path, kind, label)
    solids = _subshapes(shape, TopAbs_SOLID)
    warnings: list[str] = []
    if not solids and kind == "iges" and _subshapes(shape, TopAbs_FACE):
        shape = _sew(shape, float(tolerance_mm))
        solids = _subshapes(shape, TopAbs_SOLID)
        if solids:
            warnings.append("the IGES file holds faces, not a solid: they were sewn into a closed solid")
    if not solids:
        n_faces = len(_subshapes(shape, TopAbs_FACE))
        n_shells = len(_subshapes(shape, TopAbs_SHELL))
        if kind == "step" or n_faces == 0:
            raise PartError(
                f"{label} holds no solid ({n_shells} shells, {n_faces} faces): export the part as a solid "
                "body (STEP AP214/AP242 solid), or give a mesh file (.stl)"
            )
        if solid is not None:
            raise PartError(f"{label} holds no solids, only {n_faces} faces: drop --solid")
        shapes, owners = [shape], [0]
        warnings.append(f"the IGES file holds no solid: planned its {n_faces} faces as a surface")
        chosen_names: list[str] = []
    else:
        names = names if names and len(names) == len(solids) else [""] * len(solids)
        chosen, notes = _pick_solids(solids, names, solid, label)
        warnings += notes
        shapes, owners = [solids[k] for k in chosen], chosen
        chosen_names = [names[k] for k in chosen]
        if len(solids) > 1 and solid is None:
            listing = ", ".join(f"{k}:{n or '(unnamed)'}" for k, n in enumerate(names))
            warnings.append(f"{len(solids)} solids ({listing}) planned together: give --solid NAME|INDEX for one")
    vertices, triangles, info = tessellate(shapes, owners, float(tolerance_mm), float(angular_deflection_deg))
    # To single precision, as an STL stores them: the STEP and the STL a kernel writes of one B-rep
    # are then the same vertices bit for bit, and the ~1e-12 mm noise of the unit conversion (an
    # inch file states 12 digits) is gone, so mm and inch files give the same plan.
    vertices = vertices.astype(np.float32).astype(float)
    if info.get("mesher") == "Delabella":
        warnings.append("a face with more than 16 holes: tessellated with the Delabella triangulator (fast on many "
                        "holes); an STL exported by OpenCASCADE has other diagonals")  # fmt: skip
    if len(triangles) == 0:
        raise PartError(f"{label}: its faces could not be tessellated (no triangles): the B-rep is broken")
    brep = BrepFaces(
        face_id=info["face_id"],
        types=np.asarray(info["types"], dtype=np.int8),
        origin=np.asarray(info["origin"], dtype=float).reshape(-1, 3),
        axis=np.asarray(info["axis"], dtype=float).reshape(-1, 3),
        radius=np.asarray(info["radius"], dtype=float),
        minor_radius=np.asarray(info["minor"], dtype=float),
        half_angle_deg=np.asarray(info["half"], dtype=float),
        solid=np.asarray(info["solid"], dtype=np.int64),
        source_format=kind.upper(),
        file_unit=unit,
        tolerance_mm=float(tolerance_mm),
        solid_count=len(solids),
        solid_names=tuple(chosen_names),
    )
    units = FILE_UNIT_NAMES.get(unit.lower(), unit)
    return CadMesh(vertices, triangles, brep, tuple(warnings), units)
