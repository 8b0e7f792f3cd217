"""Geometry for the planner's tool check (``plan/housing.py``): segments whose crossing by a triangle
witnesses a contact with a tool shape (:class:`~workbench.plan.housing.ToolShape`: ``kind`` "box",
edge lengths; "cylinder", radius and length along +Z; in its own frame), and the crossing test.
Units: mm.
"""

from __future__ import annotations

import numpy as np


def witness_segments(shape, offset_mm: float) -> np.ndarray:
    """(s, 2, 3) segments (ends, mm, the shape's frame) every point of which is inside the shape or,
    for a box, ``offset_mm`` outside one of its faces (over the face): a triangle crossing one comes
    within ``offset_mm`` of the shape. A box: its 4 diagonals and 3 axes (inset by 1e-6 of its size)
    and, with an offset, 4 segments over each face; a cylinder: its axis and 6 diameters."""
    s = np.asarray(shape.size_mm, dtype=float)
    inset = 1.0 - 1e-6
    if shape.kind == "box":
        h = 0.5 * s
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
        corner = signs * h * inset
        axes = np.eye(3) * h * inset
        segs = [(corner[i], corner[7 - i]) for i in range(4)] + [(-axes[a], axes[a]) for a in range(3)]
        if offset_mm > 0:
            for a in range(3):
                b, c = [x for x in range(3) if x != a]
                for side in (-1.0, 1.0):
                    for pb, pc in ((1, 1), (1, -1), (1, 0), (0, 1)):
                        p = np.zeros(3)
                        p[a], p[b], p[c] = side * (h[a] + offset_mm), pb * h[b], pc * h[c]
                        q = p.copy()
                        q[b], q[c] = -p[b], -p[c]
                        segs.append((p, q))
        return np.array(segs)
    r, half = s[0] * inset, 0.5 * s[1] * inset
    segs = [(np.array([0.0, 0.0, -half]), np.array([0.0, 0.0, half]))]
    for z in (-half, half):
        for angle in (0.0, np.pi / 3, 2 * np.pi / 3):
            d = np.array([np.cos(angle) * r, np.sin(angle) * r, 0.0])
            segs.append((d + [0.0, 0.0, z], -d + [0.0, 0.0, z]))
    return np.array(segs)


def crossed(caster, v: np.ndarray, f: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(m,) bool: a triangle of the mesh (v, f) crosses the open segment a -> b (m, 3) mm: embree's
    first hit along it, checked in float64 (inside the segment and the triangle; a miss stays False)."""
    d = b - a
    length = np.linalg.norm(d, axis=1)
    tri, t = caster.first_hits(a, d / np.maximum(length, 1e-12)[:, None])
    hit = np.flatnonzero((tri >= 0) & np.isfinite(t) & (t > 0.0) & (t < length))
    out = np.zeros(len(a), dtype=bool)
    if len(hit):
        p = a[hit] + (t[hit] / length[hit])[:, None] * d[hit]
        c0, c1, c2 = (v[f[tri[hit], j]] for j in range(3))
        n = np.cross(c1 - c0, c2 - c0)
        inside = np.ones(len(hit), dtype=bool)
        for x, y in ((c0, c1), (c1, c2), (c2, c0)):
            inside &= np.einsum("ij,ij->i", np.cross(y - x, p - x), n) > 0.0
        out[hit[inside]] = True
    return out

