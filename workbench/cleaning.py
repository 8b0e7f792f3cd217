"""Steps of ``workbench.part.part_from_arrays``: the checks of its input arrays and the canonical
order of vertices and facets (the winding fix, which needs the edge topology, is in ``part``)."""

from __future__ import annotations

import math
import numbers

import numpy as np

from workbench.errors import PartError
from workbench.frames import unit_scale_mm

#: Grid of the canonical coordinates, relative to the part's size: far above the ~1e-13 round-off
#: of a rigid motion, far below any feature (50 nm on a 500 mm part).
CANONICAL_GRID = 1e-7


def canonical_coordinates(vertices: np.ndarray) -> np.ndarray:
    """(n, 3) the vertices in the part's own frame, rounded to CANONICAL_GRID of its size (in grid units).

    The frame: origin at the vertices' mean, +z kept (the fixture is below the part), +x along the
    major principal axis of the vertices' x-y spread (height-weighted where that is round), signed
    by an odd moment along it. It moves
    with the part under translations and rotations about z, so an order by it does too (where the
    part has a major axis and is not symmetric end to end, as machined parts mostly are; a
    symmetric part's order, and so its plan's tie-breaks, may then depend on how it stands).
    """
    d = vertices - vertices.mean(axis=0)
    xy = d[:, :2]
    # The major axis: of the x-y spread, or, where that is round (a square plate), of the spread
    # weighted by height (the first of them whose two principal values clearly differ).
    for weight in (np.ones(len(d)), d[:, 2] ** 2, np.abs(d[:, 2])):
        values, vectors = np.linalg.eigh((xy * weight[:, None]).T @ xy)
        if values[1] - values[0] > 1e-6 * max(abs(values[1]), 1e-300):
            break
    major = vectors[:, 1]
    along = xy @ major
    # The sign: the first of these odd moments along the axis that is clearly not zero (a part
    # symmetric along its axis has no third moment; its height or width still tells the ends apart).
    for weight in (along * along, d[:, 2], d[:, 2] ** 2, (xy @ np.array([-major[1], major[0]])) ** 2):
        moment, scale = float(np.sum(along * weight)), float(np.sum(np.abs(along * weight)))
        if abs(moment) > 1e-9 * scale:
            if moment < 0.0:
                major, along = -major, -along
            break
    across = xy @ np.array([-major[1], major[0]])
    grid = CANONICAL_GRID * max(float(np.ptp(vertices, axis=0).max(initial=0.0)), 1e-300)
    return np.round(np.stack([along, across, d[:, 2]], axis=1) / grid)


def canonical_order(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The same triangles in one order whatever the input order (and wherever the part stands):
    vertices sorted by their ``canonical_coordinates`` (x, then y, then z), each facet rotated so
    its smallest vertex index comes first (its winding kept), facets sorted by their vertex indices.

    Returns (vertices (n, 3), faces (m, 3) int64, order (m,): input row of each output facet).
    """
    key = canonical_coordinates(vertices) if len(vertices) else np.zeros((0, 3))
    vertex_order = np.lexsort((key[:, 2], key[:, 1], key[:, 0]))
    rank = np.empty(len(vertices), dtype=np.int64)
    rank[vertex_order] = np.arange(len(vertices))
    faces = rank[np.asarray(faces, dtype=np.int64)]
    first = np.argmin(faces, axis=1)
    faces = np.take_along_axis(faces, (first[:, None] + np.arange(3)) % 3, axis=1)
    n = max(len(vertices), 1)
    if n < 2**21:  # rows as one int64 key: one argsort, 5x faster than a lexsort of three columns
        order = np.argsort((faces[:, 0] * n + faces[:, 1]) * n + faces[:, 2], kind="stable")
    else:
        order = np.lexsort((faces[:, 2], faces[:, 1], faces[:, 0]))
    return vertices[vertex_order], faces[order], order


def validated_arrays(vertices, faces, label: str, units: str, scale: float, brep=None) -> tuple[np.ndarray, np.ndarray, float]:
    """Check a mesh given as arrays (``workbench.part.part_from_arrays``'s input): numeric (n, 3)
    vertices, all finite, (m, 3) whole vertex indices in range, a B-rep face per triangle, a known
    unit and a positive scale. Returns (vertices float, faces int64, mm per unit); raises
    PartError saying what is wrong."""
    try:
        to_mm = unit_scale_mm(units)
    except ValueError as exc:
        raise PartError(str(exc)) from None
    if isinstance(scale, bool) or not isinstance(scale, numbers.Real) or not (math.isfinite(scale) and scale > 0):
        raise PartError(f"scale must be a positive number, got {scale!r}")
    try:
        vertices = np.asarray(vertices, dtype=float)
        faces = np.asarray(faces)
    except (TypeError, ValueError) as exc:
        raise PartError(f"{label}: vertices and faces must be numeric arrays ({exc})") from None
    if faces.size and not np.issubdtype(faces.dtype, np.integer):
        if not (np.issubdtype(faces.dtype, np.floating) and np.all(np.mod(faces, 1) == 0)):
            raise PartError(f"{label}: facet vertex indices must be whole numbers; the file is corrupt")
        faces = faces.astype(np.int64)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
        raise PartError(f"{label}: expected (n, 3) vertices and (m, 3) triangle faces")
    if len(faces) == 0:
        raise PartError(f"{label} holds no facets")
    if brep is not None and len(brep.face_id) != len(faces):
        raise PartError(f"{label}: {len(brep.face_id)} B-rep face ids for {len(faces)} triangles")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise PartError(f"{label}: facets refer to vertices that do not exist; the file is corrupt")
    bad = ~np.isfinite(vertices).all(axis=1)
    if bad.any():
        raise PartError(
            f"{label}: {int(bad.sum())} vertices are NaN or infinite; the file is corrupt: export it again"
        )
    return vertices, faces.astype(np.int64), to_mm
