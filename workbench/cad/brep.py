"""The B-rep faces of a tessellated part: face id per triangle, face types and parameters.

Imports nothing of the workbench: ``part`` keeps a ``BrepFaces`` and ``cad.reader`` makes one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

#: Face types; ``BrepFaces.types`` indexes this tuple. ``bspline`` holds B-spline and Bezier
#: surfaces, ``other`` surfaces of revolution/extrusion and offsets.
FACE_TYPES = ("plane", "cylinder", "cone", "sphere", "torus", "bspline", "other")
PLANE, CYLINDER, CONE, SPHERE, TORUS, BSPLINE, OTHER = range(len(FACE_TYPES))

#: Display colour (RGB) per face type, for the browser's colour-by-face-type mode.
FACE_TYPE_RGB = np.array(
    [
        (170, 180, 195),  # plane: grey-blue
        (230, 120, 40),  # cylinder: orange
        (200, 60, 160),  # cone: magenta
        (60, 170, 90),  # sphere: green
        (70, 120, 220),  # torus: blue
        (220, 200, 40),  # bspline: yellow
        (120, 90, 60),  # other: brown
    ],
    dtype=np.uint8,
)

def _readonly(*arrays: np.ndarray) -> None:
    for a in arrays:
        a.setflags(write=False)


@dataclass(frozen=True, eq=False)
class BrepFaces:
    """The B-rep face of every triangle of a Part, and each face's surface type and parameters.

    face_id (m,) int: face of triangle k, indexing the per-face arrays (F faces, 0..F-1).
    types (F,) int8: index into FACE_TYPES.
    origin (F, 3) mm: plane point, axis point (cylinder, cone, torus), sphere centre; NaN otherwise.
    axis (F, 3): plane outward normal, axis direction of cylinder/cone/torus; NaN otherwise.
    radius (F,) mm: cylinder/sphere radius, cone reference radius, torus major radius; NaN otherwise.
    minor_radius (F,) mm: torus tube radius; NaN otherwise.
    half_angle_deg (F,): cone half angle; NaN otherwise.
    solid (F,) int: index of the solid (in file order) the face belongs to.
    source_format: "STEP" or "IGES"; file_unit: the file's length unit as it states it;
    tolerance_mm: chordal deflection of the tessellation; solid_count: solids in the file;
    solid_names: names of the planned solids ('' when unnamed).
    """

    face_id: np.ndarray
    types: np.ndarray
    origin: np.ndarray
    axis: np.ndarray
    radius: np.ndarray
    minor_radius: np.ndarray
    half_angle_deg: np.ndarray
    solid: np.ndarray
    source_format: str = ""
    file_unit: str = ""
    tolerance_mm: float = math.nan
    solid_count: int = 0
    solid_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        _readonly(self.face_id, self.types, self.origin, self.axis, self.radius, self.minor_radius,
                  self.half_angle_deg, self.solid)  # fmt: skip

    @property
    def face_count(self) -> int:
        return int(len(self.types))

    def triangle_types(self) -> np.ndarray:
        """(m,) the face type of every triangle."""
        return self.types[self.face_id]

    def select(self, triangles: np.ndarray) -> BrepFaces:
        """The same faces for a subset/reordering of the triangles (index array or mask)."""
        return replace(self, face_id=np.asarray(self.face_id[triangles]).copy())

    def digest_bytes(self) -> bytes:
        """Content bytes for a Part's cache key."""
        parts = (self.face_id, self.types, self.origin, self.axis, self.radius, self.minor_radius, self.solid)
        return b"".join(np.ascontiguousarray(a).tobytes() for a in parts)
