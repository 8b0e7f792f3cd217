"""Write the benchmark surface patches as binary STL files next to this script.

Usage: ``python parts/make_parts.py``.  Writes ``airfoil.stl``, ``rotary.stl`` and
``freeform.stl`` (millimetres, normals up) and prints facets, extents, theta_max and depth
spread of each; then the machined-parts suite (closed solids) into ``machined/``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import trimesh

HERE = Path(__file__).resolve().parent
if str(HERE.parent) not in sys.path:  # run from a checkout without installing the package
    sys.path.insert(0, str(HERE.parent))

from workbench.benchparts import (  # noqa: E402
    BENCHMARK_PARTS,
    depth_spread_mm,
    face_normals,
    max_deviation_from_mean_deg,
    theta_max_deg,
    to_trimesh,
)
from workbench.machined import MACHINED_PARTS  # noqa: E402


def main() -> None:
    """Generate, write and summarise every benchmark part."""
    for name in BENCHMARK_PARTS:
        mesh = to_trimesh(name)
        path = HERE / f"{name}.stl"
        mesh.export(path, file_type="stl")
        v, f = mesh.vertices, mesh.faces
        ext = " x ".join(f"{e:.1f}" for e in mesh.extents)
        print(
            f"{name:9s} facets {len(f):5d}  extents {ext} mm  "
            f"theta_max {theta_max_deg(face_normals(v, f)):.3f} deg  "
            f"depth spread {depth_spread_mm(v, f):.2f} mm  "
            f"max dev. from mean normal {max_deviation_from_mean_deg(v, f):.2f} deg  "
            f"({path.stat().st_size / 1024:.0f} KiB)"
        )
    (HERE / "machined").mkdir(exist_ok=True)
    for name, make in MACHINED_PARTS.items():
        mesh = trimesh.Trimesh(*make(), process=False)
        path = HERE / "machined" / f"{name}.stl"
        mesh.export(path, file_type="stl")
        ext = " x ".join(f"{e:.1f}" for e in mesh.extents)
        print(f"{name:15s} facets {len(mesh.faces):5d}  extents {ext} mm  ({path.stat().st_size / 1024:.0f} KiB)")


if __name__ == "__main__":
    main()
