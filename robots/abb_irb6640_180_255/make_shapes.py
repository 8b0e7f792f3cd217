"""Write the primitive link shapes of the IRB 6640-180/2.55 URDF (run by hand, output deterministic).

    python3 robots/abb_irb6640_180_255/make_shapes.py

The 2.55 and the 2.80 arms share every link but the forearm, which is 0.250 m shorter on the
2.55 (joint 5 at x = 1.142 m instead of 1.392 m; docs/robot-facts.md). This script cuts the
convex collision hulls of the 2.80 cell (../abb_irb6640_185_280/collision/, see its NOTICE) into
slabs and writes each slab's enclosing primitive into the <visual> and <collision> elements of
link_2, link_4 and link_6 of irb6640_180_255.urdf:

- link_2 (lower arm): slabs along z, each slab's bounding box; the top, around joint 3, in thinner
  slabs, those above LINK_2_SPLIT_Z also cut in three along x (the forearm passes over and beside
  them, and their edges are chamfered).
- link_4 (forearm): the round, tapered tube over the elbow (x < CUT) as slabs along x, each a
  cylinder about the x axis (joint 4) of the slab's largest radius, so joint 4 turns it onto
  itself; beyond, where the tube flattens into the wrist fork, slab boxes; the fork's rounded end
  as a cylinder about joint 5 (axis y). The 2.55 forearm is the 2.80
  forearm with the tube cut at x = CUT and the part beyond moved back by SHORTER.
- link_6 (flange): one cylinder about x enclosing the flange hull.

Every primitive encloses the hull slab it stands for (bounds and radii of the exact slab of the
convex hull), so the shapes are never smaller than the 2.80 hulls. The other links keep their
bounding boxes (docs/robot-facts.md).
"""

from __future__ import annotations

import re
from itertools import pairwise
from pathlib import Path

import numpy as np
import trimesh

HERE = Path(__file__).resolve().parent
HULLS = HERE.parent / "abb_irb6640_185_280" / "collision"
URDF = HERE / "irb6640_180_255.urdf"
SHORTER = 0.250  # m, the 2.80 forearm minus the 2.55 forearm (joint 5 x)
CUT = 0.450  # m, 2.55 forearm x where the 2.80 tube is cut
JOINT_5_X = 1.142  # m, the 2.55 joint 5 in link_4
#: slab edges along z of link_2 (m)
LINK_2_Z = (-0.197, 0.25, 0.5, 0.7, 0.8, 0.9, 1.0, 1.1, 1.175, 1.243)
#: link_2 slabs from this z up (m) are also cut along x at LINK_2_X (its chamfered edges face the forearm)
LINK_2_SPLIT_Z = 0.7
LINK_2_X = (-0.12, 0.12)
#: slab edges along x of the 2.55 forearm tube over the elbow (m), cylinders about x
LINK_4_TUBE_X = (-0.276, -0.15, 0.0, 0.15, 0.3, CUT)
#: slab edges along x of the 2.55 forearm from the cut to joint 5 (m), boxes
LINK_4_FORK_X = (CUT, 0.75, 0.95, 1.05, JOINT_5_X)
PI_2 = "1.5707963267948966"


def _cut(mesh: trimesh.Trimesh, axis: int, lo: float, hi: float) -> trimesh.Trimesh:
    """The convex mesh cut to lo <= x_axis <= hi (closed)."""
    n = np.zeros(3)
    n[axis] = 1.0
    part = trimesh.intersections.slice_mesh_plane(mesh, n, n * lo, cap=True)
    return trimesh.intersections.slice_mesh_plane(part, -n, n * hi, cap=True)


def _slab(mesh: trimesh.Trimesh, axis: int, lo: float, hi: float) -> np.ndarray:
    """Vertices (k, 3) of the convex mesh cut to lo <= x_axis <= hi (its extreme points)."""
    return np.asarray(_cut(mesh, axis, lo, hi).vertices)


def _box(lo: np.ndarray, hi: np.ndarray, note: str) -> tuple[str, str, str]:
    c, s = (lo + hi) / 2.0, hi - lo
    return (f'<origin xyz="{c[0]:.4f} {c[1]:.4f} {c[2]:.4f}" rpy="0 0 0"/>',
            f'<box size="{s[0]:.4f} {s[1]:.4f} {s[2]:.4f}"/>', note)  # fmt: skip


def _cylinder(centre: np.ndarray, rpy: str, radius: float, length: float, note: str) -> tuple[str, str, str]:
    return (f'<origin xyz="{centre[0]:.4f} {centre[1]:.4f} {centre[2]:.4f}" rpy="{rpy}"/>',
            f'<cylinder radius="{radius:.4f}" length="{length:.4f}"/>', note)  # fmt: skip


def link_2_shapes() -> list[tuple[str, str, str]]:
    hull = trimesh.load(HULLS / "link_2.stl", force="mesh")
    out = []
    for lo, hi in pairwise(LINK_2_Z):
        v = _slab(hull, 2, lo, hi)
        if lo < LINK_2_SPLIT_Z:
            out.append(_box(v.min(axis=0), v.max(axis=0), f"z {lo:.3f} .. {hi:.3f}"))
            continue
        slab = trimesh.convex.convex_hull(v)
        edges = (-1.0, *LINK_2_X, 1.0)
        for x0, x1 in pairwise(edges):
            w = _slab(slab, 0, x0, x1)
            if len(w) == 0:
                continue  # the slab is narrower than the cut
            note = f"z {lo:.3f} .. {hi:.3f}, x {w[:, 0].min():.3f} .. {w[:, 0].max():.3f}"
            out.append(_box(w.min(axis=0), w.max(axis=0), note))
    return out


def link_4_shapes() -> list[tuple[str, str, str]]:
    hull = trimesh.load(HULLS / "link_4.stl", force="mesh")
    out = []

    def source(lo: float, hi: float) -> np.ndarray:
        """Slab of the 2.55 forearm from lo to hi (m): the 2.80 slab, shifted past the cut."""
        if lo >= CUT:
            return _slab(hull, 0, lo + SHORTER, hi + SHORTER) - [SHORTER, 0.0, 0.0]
        return _slab(hull, 0, lo, hi)

    for lo, hi in pairwise(LINK_4_TUBE_X):
        v = source(lo, hi)
        r = float(np.max(np.hypot(v[:, 1], v[:, 2])))
        out.append(_cylinder(np.array([(lo + hi) / 2.0, 0.0, 0.0]), f"0 {PI_2} 0", r, hi - lo,
                             f"tube x {lo:.3f} .. {hi:.3f}, about joint 4"))  # fmt: skip
    for lo, hi in pairwise(LINK_4_FORK_X):
        v = source(lo, hi)
        out.append(_box(v.min(axis=0), v.max(axis=0), f"tube and wrist fork x {lo:.3f} .. {hi:.3f}"))
    v = source(JOINT_5_X, JOINT_5_X + 0.2) - [JOINT_5_X, 0.0, 0.0]
    r = float(np.max(np.hypot(v[:, 0], v[:, 2])))
    y0, y1 = float(v[:, 1].min()), float(v[:, 1].max())
    out.append(_cylinder(np.array([JOINT_5_X, (y0 + y1) / 2.0, 0.0]), f"{PI_2} 0 0", r, y1 - y0,
                         "rounded fork end, about joint 5"))  # fmt: skip
    return out


def link_6_shapes() -> list[tuple[str, str, str]]:
    v = np.asarray(trimesh.load(HULLS / "link_6.stl", force="mesh").vertices)
    r = float(np.max(np.hypot(v[:, 1], v[:, 2])))
    x0, x1 = float(v[:, 0].min()), float(v[:, 0].max())
    return [_cylinder(np.array([(x0 + x1) / 2.0, 0.0, 0.0]), f"0 {PI_2} 0", r, x1 - x0, "flange disc, about joint 6")]


def link_xml(shapes: list[tuple[str, str, str]], material: str) -> str:
    lines = []
    for origin, geometry, note in shapes:
        lines.append(f"    <!-- {note} -->")
        lines.append(f'    <visual>{origin}<geometry>{geometry}</geometry><material name="{material}"/></visual>')
        lines.append(f"    <collision>{origin}<geometry>{geometry}</geometry></collision>")
    return "\n".join(lines)


def main() -> None:
    text = URDF.read_text()
    for name, shapes, material in (
        ("link_2", link_2_shapes(), "abb_orange"),
        ("link_4", link_4_shapes(), "abb_orange"),
        ("link_6", link_6_shapes(), "abb_grey"),
    ):
        body = link_xml(shapes, material)
        text, n = re.subn(rf'(<link name="{name}">\n).*?(\n  </link>)', lambda m, body=body: m.group(1) + body + m.group(2),
                          text, flags=re.S)  # fmt: skip
        if n != 1:
            raise SystemExit(f"{URDF}: no single <link name=\"{name}\"> element")
    URDF.write_text(text)
    print(f"wrote {URDF}")


if __name__ == "__main__":
    main()
