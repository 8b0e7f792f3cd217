"""Convert ROS-Industrial's IRB 6640-185/2.80 meshes into this cell's assets (run once, by hand).

    python3 robots/abb_irb6640_185_280/make_meshes.py ../shared/robots-real/abb_irb6640_185_280

- ``visual/<link>.glb``: the Collada visual meshes (metres, link frames), every sub-mesh decimated by
  quadric edge collapse (fast-simplification) to about ``VISUAL_FACES`` triangles (more where
  that would lose surface), its Collada colour kept as face colours. link_1 has no visual mesh in the source: its collision mesh stands in.
- ``collision/<link>.stl``: the convex hull of each collision mesh (metres, link frames), the shape
  the collision checker (python-fcl) uses.

Needs trimesh, pycollada (Collada reader) and fast-simplification. The output is deterministic.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import trimesh

LINKS = ("base_link", "link_1", "link_2", "link_3", "link_4", "link_5", "link_6", "cylinder_link", "piston_link")
VISUAL_FACES = 2500  # triangles per sub-mesh at most (a link's main body)
LINK_1_RGBA = (188, 89, 41, 255)  # the Collada ABB orange of the other links


def _decimate(mesh: trimesh.Trimesh, faces: int) -> trimesh.Trimesh:
    """Quadric decimation to ``faces`` triangles, more when that loses shape: the target grows until
    the surface area stays within 3 % and the bounding box within 2 mm of the original."""
    mesh = mesh.copy()
    mesh.merge_vertices()
    while len(mesh.faces) > faces:
        simple = mesh.simplify_quadric_decimation(face_count=faces)
        if abs(simple.area - mesh.area) <= 0.03 * mesh.area and np.abs(simple.bounds - mesh.bounds).max() <= 0.002:
            mesh = simple
            break
        faces = int(faces * 1.5)
    mesh.remove_unreferenced_vertices()
    return mesh


def visual_mesh(source: Path, link: str) -> trimesh.Trimesh:
    """One coloured, decimated mesh of a link (metres, link frame)."""
    dae = source / "visual" / f"{link}.dae"
    if not dae.is_file():
        hull = trimesh.load(source / "collision" / f"{link}.stl", force="mesh")
        hull = _decimate(hull, VISUAL_FACES)
        hull.visual.face_colors = np.tile(LINK_1_RGBA, (len(hull.faces), 1))
        return hull
    scene = trimesh.load(dae, force="scene")
    parts = []
    for name in scene.graph.nodes_geometry:
        T, geom_name = scene.graph[name]
        geom = scene.geometry[geom_name]
        colour = np.asarray(geom.visual.material.main_color, dtype=np.uint8)
        simple = trimesh.Trimesh(geom.vertices, geom.faces, process=False)
        simple.apply_transform(T)
        share = max(60, int(VISUAL_FACES * len(geom.faces) / max(len(g.faces) for g in scene.geometry.values())))
        simple = _decimate(simple, share)
        simple.visual.face_colors = np.tile(colour, (len(simple.faces), 1))
        parts.append(simple)
    return trimesh.util.concatenate(parts)


def collision_hull(source: Path, link: str) -> trimesh.Trimesh:
    """The convex hull of a link's collision mesh (metres, link frame)."""
    return trimesh.load(source / "collision" / f"{link}.stl", force="mesh").convex_hull


def main(source: Path, target: Path) -> None:
    for link in LINKS:
        vis = visual_mesh(source, link)
        vis.export(target / "visual" / f"{link}.glb")
        hull = collision_hull(source, link)
        hull.export(target / "collision" / f"{link}.stl")
        print(f"{link}: visual {len(vis.faces)} faces, hull {len(hull.faces)} faces")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        raise SystemExit(__doc__)
    main(Path(sys.argv[1]), Path(__file__).resolve().parent)
