"""The machined-parts suite as CAD models (build123d, extra ``workbench[cad-models]``): real holes,
slots, pockets, bosses, fillets and chamfers, 250-520 mm, written as STEP (mm or inch), IGES and
STL from the same B-rep, generated in code (nothing committed).

``MACHINED_STEP_PARTS`` names the models; ``machined_model(name)`` builds one (a build123d Part);
``write_machined(name, folder)`` writes its files; ``cad_bytes(shape, ...)`` writes any B-rep.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from pathlib import Path

from workbench.errors import PartError

#: STL export of the suite: build123d's ``export_stl`` deflection (the reader's default chordal
#: tolerance in mm, which build123d passes to OpenCASCADE as *relative*: 0.5 of each edge's size)
#: and the reader's angular deflection. At these part sizes the 10 deg angle sets every vertex of
#: both meshes (it is the finer bound on every curved face below ~130 mm radius). The suite's STL is
#: exported from the B-rep of its STEP file as read back (``stl`` in ``write_machined``: an engineer
#: given the STEP who exports an STL with an OpenCASCADE tool): the STEP as the reader tessellates
#: it and that STL are the same triangles. An STL of the model before the STEP round trip
#: (``stl-native``) has the same vertices but other diagonals on some faces: writing and reading
#: STEP re-parametrises the faces' boundaries, and the mesher follows the parametrisation.
STL_TOLERANCE_MM = 0.5


def _bd():
    try:
        import build123d
    except ImportError:
        raise PartError("the CAD machined suite needs build123d: pip install 'workbench[cad-models]'") from None
    return build123d


def plate_with_holes() -> object:
    """400 x 250 x 20 mm plate: six through holes (two counterbored), two slots, chamfered top edges."""
    bd = _bd()
    with bd.BuildPart() as p:
        bd.Box(400, 250, 20)
        bd.chamfer(p.edges().group_by(bd.Axis.Z)[-1], 2)
        top = p.faces().sort_by(bd.Axis.Z)[-1]
        with bd.BuildSketch(top):
            with bd.Locations((-120, 60), (120, 60), (-120, -60), (120, -60)):
                bd.Circle(9)
            with bd.Locations((0, 70), (0, -70)):
                bd.SlotCenterToCenter(90, 18)
        bd.extrude(amount=-20, mode=bd.Mode.SUBTRACT)
        with bd.Locations(bd.Plane(top)):
            with bd.Locations((-40, 0), (40, 0)):
                bd.CounterBoreHole(radius=7, counter_bore_radius=13, counter_bore_depth=8)
    return p.part


def pocketed_block() -> object:
    """300 x 220 x 80 mm block: a 180 x 120 x 40 mm pocket with 10 mm corners and a 5 mm floor
    fillet, a round 60 mm pocket, rounded vertical edges."""
    bd = _bd()
    with bd.BuildPart() as p:
        bd.Box(300, 220, 80)
        bd.fillet(p.edges().filter_by(bd.Axis.Z), 12)
        top = p.faces().sort_by(bd.Axis.Z)[-1]
        with bd.BuildSketch(top):
            with bd.Locations((-30, 0)):
                bd.RectangleRounded(180, 120, 10)
        bd.extrude(amount=-40, mode=bd.Mode.SUBTRACT)
        floor = p.faces().filter_by(bd.Axis.Z).sort_by(bd.Axis.Z)[1]
        bd.fillet(floor.edges(), 5)
        with bd.BuildSketch(top):
            with bd.Locations((105, 0)):
                bd.Circle(30)
        bd.extrude(amount=-25, mode=bd.Mode.SUBTRACT)
    return p.part


def flanged_bracket() -> object:
    """320 x 160 mm L-bracket, 200 mm upright, 20 mm walls: a 15 mm fillet in the bend, chamfered
    flange ends, four holes in the flange and two in the upright."""
    bd = _bd()
    with bd.BuildPart() as p:
        with bd.Locations((0, 0, 10)):
            bd.Box(320, 160, 20)
        with bd.Locations((0, -70, 110)):
            bd.Box(320, 20, 200)
        bend = p.edges().filter_by(bd.Axis.X).group_by(bd.Axis.Z)[1].sort_by(bd.Axis.Y)[0:1]
        inner = [e for e in p.edges().filter_by(bd.Axis.X) if abs(e.center().Z - 20) < 1e-6 and abs(e.center().Y + 60) < 1e-6]
        bd.fillet(inner or bend, 15)
        ends = [e for e in p.edges().filter_by(bd.Axis.Z) if abs(e.center().Y - 80) < 1e-6]
        bd.chamfer(ends, 8)
        with bd.Locations((-110, 30, 20), (110, 30, 20), (-40, 30, 20), (40, 30, 20)):
            bd.Hole(8, 20)
        side = bd.Plane.XZ.offset(60)
        with bd.Locations(side):
            with bd.Locations((-90, 130), (90, 130)):
                bd.Hole(10, 20)
    return p.part


def housing_with_bosses() -> object:
    """360 x 260 x 120 mm housing, hollow from below (10 mm walls), rounded corners, four bosses on
    top (20 mm radius, 25 mm high) with 6 mm holes, a central 50 mm bore."""
    bd = _bd()
    with bd.BuildPart() as p:
        with bd.Locations((0, 0, 60)):
            bd.Box(360, 260, 120)
        bd.fillet(p.edges().filter_by(bd.Axis.Z), 20)
        bottom = p.faces().sort_by(bd.Axis.Z)[0]
        bd.offset(amount=-10, openings=bottom)
        with bd.Locations((-130, -85, 120), (130, -85, 120), (-130, 85, 120), (130, 85, 120)):
            bd.Cylinder(20, 25, align=(bd.Align.CENTER, bd.Align.CENTER, bd.Align.MIN))
        tops = p.faces().filter_by(bd.GeomType.PLANE).sort_by(bd.Axis.Z)[-4:]
        for face in tops:
            with bd.Locations(bd.Plane(face)):
                bd.Hole(6, 25)
        with bd.Locations((0, 0, 120)):
            bd.Hole(25, 10)
    return p.part


def tray() -> object:
    """520 x 340 x 60 mm tray: 8 mm walls, 12 mm inside corners and floor blend, 6 mm outer rounds."""
    bd = _bd()
    with bd.BuildPart() as p:
        with bd.Locations((0, 0, 30)):
            bd.Box(520, 340, 60)
        bd.fillet(p.edges().filter_by(bd.Axis.Z), 20)
        top = p.faces().sort_by(bd.Axis.Z)[-1]
        with bd.BuildSketch(top):
            bd.RectangleRounded(504, 324, 12)
        bd.extrude(amount=-52, mode=bd.Mode.SUBTRACT)
        floor = p.faces().filter_by(bd.Axis.Z).sort_by(bd.Axis.Z)[1]
        bd.fillet(floor.edges(), 12)
        bd.fillet(p.faces().sort_by(bd.Axis.Z)[-1].outer_wire().edges(), 3)
    return p.part


def perforated_plate(holes_per_side: int) -> object:
    """400 x 400 x 20 mm plate with a square grid of 8 mm through holes, rounded corners: a face
    count that grows with the grid (4 + 2 + 1 per hole, about), for load-time scaling."""
    bd = _bd()
    n = int(holes_per_side)
    pitch = 360.0 / max(n, 1)
    with bd.BuildPart() as p:
        bd.Box(400, 400, 20)
        bd.fillet(p.edges().filter_by(bd.Axis.Z), 10)
        with bd.BuildSketch(p.faces().sort_by(bd.Axis.Z)[-1]):
            with bd.GridLocations(pitch, pitch, n, n):
                bd.Circle(4)
        bd.extrude(amount=-20, mode=bd.Mode.SUBTRACT)
    return p.part


MACHINED_STEP_PARTS: dict[str, Callable[[], object]] = {
    "plate_holes": plate_with_holes,
    "pocketed_block": pocketed_block,
    "flanged_bracket": flanged_bracket,
    "housing_bosses": housing_with_bosses,
    "tray": tray,
}


def machined_model(name: str):
    """The build123d Part of the suite's model ``name``."""
    if name not in MACHINED_STEP_PARTS:
        raise PartError(f"no machined CAD model {name!r}: use one of {', '.join(MACHINED_STEP_PARTS)}")
    return MACHINED_STEP_PARTS[name]()


def cad_bytes(shape, kind: str = "step", unit: str = "MM", iges_solids: bool = True) -> bytes:
    """A B-rep (build123d shape or TopoDS_Shape, mm) as STEP (``unit`` MM, INCH, M) or IGES file
    content; the unit is the one the file states, the geometry converted to it. ``iges_solids``:
    IGES as solids (MSBO, entity 186), else as loose trimmed surfaces (as many CAD systems write it)."""
    from OCP.IGESControl import IGESControl_Writer
    from OCP.Interface import Interface_Static
    from OCP.STEPControl import STEPControl_AsIs, STEPControl_Writer

    from workbench.cad.reader import _ocp

    _ocp()
    topo = getattr(shape, "wrapped", shape)
    with tempfile.TemporaryDirectory(prefix="workbench-cad-") as tmp:
        path = Path(tmp) / f"part.{kind}"
        if kind == "step":
            writer = STEPControl_Writer()
            Interface_Static.SetCVal_s("write.step.unit", unit)
            try:
                writer.Transfer(topo, STEPControl_AsIs)
                writer.Write(str(path))
            finally:
                Interface_Static.SetCVal_s("write.step.unit", "MM")
        else:
            mode = int(bool(iges_solids))
            Interface_Static.SetIVal_s("write.iges.brep.mode", mode)
            writer = IGESControl_Writer({"MM": "MM", "INCH": "IN", "M": "M"}[unit], mode)
            writer.AddShape(topo)
            writer.ComputeModel()
            writer.Write(str(path))
        return path.read_bytes()


def stl_bytes(shape, tolerance_mm: float = STL_TOLERANCE_MM) -> bytes:
    """A B-rep (build123d shape or TopoDS_Shape) as binary STL, tessellated by build123d at ``tolerance_mm``."""
    import math

    bd = _bd()
    from workbench.cad.reader import ANGULAR_DEFLECTION_DEG

    if not hasattr(shape, "wrapped"):
        shape = bd.Solid(shape) if shape.ShapeType().name == "TopAbs_SOLID" else bd.Compound(shape)
    with tempfile.TemporaryDirectory(prefix="workbench-cad-") as tmp:
        path = Path(tmp) / "part.stl"
        bd.export_stl(shape, str(path), tolerance=tolerance_mm, angular_tolerance=math.radians(ANGULAR_DEFLECTION_DEG))
        return path.read_bytes()


def step_shape(data: bytes):
    """The B-rep (TopoDS_Shape, mm) of STEP file content, as ``workbench.cad.reader`` reads it."""
    from workbench.cad.reader import _ocp, _read_shape

    _ocp()
    with tempfile.TemporaryDirectory(prefix="workbench-cad-") as tmp:
        path = Path(tmp) / "part.step"
        path.write_bytes(data)
        return _read_shape(path, "step", "STEP")[0]


def write_machined(name: str, folder: str | Path, formats: tuple[str, ...] = ("step", "stl")) -> dict[str, Path]:
    """Write model ``name`` as ``folder/name.step`` (mm), ``name_inch.step``, ``name.igs``,
    ``name.stl`` (from the STEP's B-rep), ``name_native.stl`` (from the model) for the formats asked
    (step, step-inch, iges, stl, stl-native); returns {format: path}."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    model = machined_model(name)
    step = cad_bytes(model, "step", "MM")
    makers = {
        "step": (f"{name}.step", lambda: step),
        "step-inch": (f"{name}_inch.step", lambda: cad_bytes(model, "step", "INCH")),
        "iges": (f"{name}.igs", lambda: cad_bytes(model, "iges", "MM")),
        "stl": (f"{name}.stl", lambda: stl_bytes(step_shape(step))),
        "stl-native": (f"{name}_native.stl", lambda: stl_bytes(model)),
    }
    out = {}
    for fmt in formats:
        file_name, make = makers[fmt]
        out[fmt] = folder / file_name
        out[fmt].write_bytes(make())
    return out
