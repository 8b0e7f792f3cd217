"""The robot cell as the browser shows it (no viser here): the part placement and a URDF in mm.

The scene is in millimetres with the robot base at the world origin (+Z up), the units of the
planning core and of every cell pose. The URDF is in metres, and ``ViserUrdf(scale=...)`` scales the
meshes but not the offsets of visual origins, so :func:`urdf_in_mm` scales the URDF model itself
(joint origins, visual and collision origins, primitive sizes, mesh scales) before building its scene
graph; the robot is then drawn with scale 1.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from workbench.frames import MM_PER_M, make_pose

#: Placement controls: (name, label, min, max, step).
PLACEMENT_FIELDS: tuple[tuple[str, str, float, float, float], ...] = (
    ("x_mm", "Part x (mm)", -5000.0, 5000.0, 10.0),
    ("y_mm", "Part y (mm)", -5000.0, 5000.0, 10.0),
    ("z_mm", "Part z (mm)", -2000.0, 4000.0, 10.0),
    ("rz_deg", "Part rotation about Z (deg)", -180.0, 180.0, 1.0),
)


def _rz(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class Placement:
    """The part frame in the robot base frame: a position (mm) and a rotation about the vertical
    (deg), on top of the tilt of the cell's default placement (its rotation without the yaw)."""

    x_mm: float
    y_mm: float
    z_mm: float
    rz_deg: float
    tilt: tuple[tuple[float, ...], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))

    @classmethod
    def from_pose(cls, T: np.ndarray) -> Placement:
        """The placement of pose T_base_part (4x4, mm): its translation and its rotation about Z."""
        T = np.asarray(T, dtype=float)
        R = T[:3, :3]
        rz = math.degrees(math.atan2(R[1, 0], R[0, 0]))
        tilt = _rz(-rz) @ R
        return cls(
            float(T[0, 3]), float(T[1, 3]), float(T[2, 3]), round(rz, 9),
            tuple(tuple(float(v) for v in row) for row in tilt),
        )

    def with_values(self, values: dict[str, float]) -> Placement:
        """This placement with x_mm, y_mm, z_mm and rz_deg from ``values`` (the tilt stays)."""
        return Placement(
            float(values["x_mm"]), float(values["y_mm"]), float(values["z_mm"]), float(values["rz_deg"]), self.tilt
        )

    def values(self) -> dict[str, float]:
        """x_mm, y_mm, z_mm (mm) and rz_deg (deg), as the controls show them."""
        return {"x_mm": self.x_mm, "y_mm": self.y_mm, "z_mm": self.z_mm, "rz_deg": self.rz_deg}

    @property
    def T_base_part(self) -> np.ndarray:
        """4x4, mm."""
        return make_pose(_rz(self.rz_deg) @ np.asarray(self.tilt), [self.x_mm, self.y_mm, self.z_mm])

    def label(self) -> str:
        """The placement in words, for the panels."""
        return f"x {self.x_mm:g}, y {self.y_mm:g}, z {self.z_mm:g} mm, rotated {self.rz_deg:g} deg about Z"


def _scaled_origin(T: np.ndarray | None, s: float) -> np.ndarray | None:
    if T is None:
        return None
    T = np.array(T, dtype=float)
    T[:3, 3] *= s
    return T


def _scale_geometry(geometry: Any, s: float) -> None:
    if geometry is None:
        return
    if geometry.box is not None:
        geometry.box.size = np.asarray(geometry.box.size, dtype=float) * s
    if geometry.cylinder is not None:
        geometry.cylinder.radius *= s
        geometry.cylinder.length *= s
    if geometry.sphere is not None:
        geometry.sphere.radius *= s
    if geometry.mesh is not None:
        scale = geometry.mesh.scale
        geometry.mesh.scale = s if scale is None else np.asarray(scale, dtype=float) * s


def urdf_in_mm(urdf_path: str | Path) -> Any:
    """The URDF as a yourdfpy model scaled from metres to millimetres (visual scene graph built).

    Actuated-joint order is yourdfpy's (``actuated_joint_names``); map configurations by name.
    Raises whatever yourdfpy raises for a file it cannot read (the app reports it).
    """
    import yourdfpy

    path = Path(urdf_path)
    handler = partial(yourdfpy.filename_handler_magic, dir=path.parent)
    parsed = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False, filename_handler=handler)
    robot = copy.deepcopy(parsed.robot)
    s = MM_PER_M
    for joint in robot.joints:
        joint.origin = _scaled_origin(joint.origin, s)
        if joint.type == "prismatic" and joint.limit is not None:
            for attr in ("lower", "upper", "velocity"):
                v = getattr(joint.limit, attr)
                if v is not None:
                    setattr(joint.limit, attr, v * s)
    for link in robot.links:
        for item in [*link.visuals, *link.collisions]:
            item.origin = _scaled_origin(item.origin, s)
            _scale_geometry(item.geometry, s)
    urdf = yourdfpy.URDF(robot=robot, build_scene_graph=True, load_meshes=True, filename_handler=handler)
    for geometry in urdf.scene.geometry.values():
        matte(geometry)
    return urdf


def matte(mesh: Any) -> Any:
    """Give a trimesh mesh an explicit non-metallic PBR material (in place; returns it).

    A GLB without a material is drawn with glTF's default, fully metallic, which is black wherever
    no environment map reflects (the workbench draws without one: software WebGL is much faster).
    Face or vertex colours stay (exported as COLOR_0); a single-coloured mesh (a URDF link) gets its
    colour as the base colour instead."""
    from trimesh.visual.material import PBRMaterial

    visual = mesh.visual
    colours = getattr(visual, "face_colors", None) if getattr(visual, "kind", None) in ("face", "vertex") else None
    if colours is not None and len(colours) and np.all(colours == colours[0]):
        import trimesh

        rgba = tuple(float(c) / 255.0 for c in colours[0])
        mesh.visual = trimesh.visual.TextureVisuals(
            material=PBRMaterial(baseColorFactor=rgba, metallicFactor=0.0, roughnessFactor=0.7)
        )
    else:
        visual.material = PBRMaterial(metallicFactor=0.0, roughnessFactor=0.8)
    return mesh


def joint_order(urdf_names: tuple[str, ...] | list[str], model_names: tuple[str, ...]) -> np.ndarray:
    """Indices into a RobotModel joint vector for each of the URDF's actuated joints (yourdfpy
    order). Raises ValueError if the two do not name the same joints."""
    urdf_names = tuple(urdf_names)
    if sorted(urdf_names) != sorted(model_names):
        raise ValueError(
            f"the URDF's actuated joints {', '.join(urdf_names)} are not the robot model's "
            f"{', '.join(model_names)}"
        )
    return np.array([model_names.index(n) for n in urdf_names], dtype=np.int64)
