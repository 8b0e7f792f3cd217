"""Mesh cleaning steps of ``workbench.part.part_from_arrays``: the canonical order of vertices and
facets, and the consistent (outward) winding."""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from workbench.part import _edge_face_pairs, edge_topology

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


def fix_winding(faces: np.ndarray, vertices: np.ndarray) -> tuple[np.ndarray, int, bool]:
    """Make the winding consistent within each connected patch, and outward where it can.

    Orientation of every facet is solved at once on a doubled graph: each facet has two states
    (kept, flipped); a consistent neighbour links equal states, an inconsistent one opposite states.
    Within a patch, the state class holding the larger facet count (of the file's own winding) wins,
    so an open surface keeps the orientation most of its facets had in the file. A closed patch is
    then turned outward (positive signed volume). trimesh's own fix_winding walks the faces in
    Python, too slow for the million-facet parts we plan; this is the same result, vectorised.

    Returns (faces, facets flipped, all patches orientable).
    """
    m = len(faces)
    topo = edge_topology(faces)
    fa, fb, same = _edge_face_pairs(faces, topo)
    # Doubled graph: node f (kept) and f + m (flipped).
    rows = np.concatenate([np.where(same, fa, fa), np.where(same, fa + m, fa + m)])
    cols = np.concatenate([np.where(same, fb + m, fb), np.where(same, fb, fb + m)])
    graph = sparse.csr_matrix((np.ones(len(rows), dtype=bool), (rows, cols)), shape=(2 * m, 2 * m))
    _, label = csgraph.connected_components(graph, directed=False)
    kept_label, flipped_label = label[:m], label[m:]
    orientable = bool(np.all(kept_label != flipped_label))
    # Patch id: the smaller of the two labels a facet can have, shared by all facets of the patch.
    patch = np.minimum(kept_label, flipped_label)
    # For each patch choose the label class most facets already sit in (their kept state).
    votes = np.bincount(kept_label, minlength=2 * m)
    chosen_is_low = votes[patch] >= votes[np.maximum(kept_label, flipped_label)]
    chosen = np.where(chosen_is_low, patch, np.maximum(kept_label, flipped_label))
    flip = kept_label != chosen
    flip &= kept_label != flipped_label  # a non-orientable patch is left as the file has it
    new_faces = faces.copy()
    new_faces[flip] = new_faces[flip][:, ::-1]
    # Closed patches outward: signed volume per patch of the closed ones.
    topo_new = edge_topology(new_faces)
    tri = vertices[new_faces]
    signed_vol = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])) / 6.0
    _, patch_compact = np.unique(patch, return_inverse=True)
    n_patch = patch_compact.max() + 1 if m else 0
    open_face = (topo_new.counts[topo_new.face_edges] != 2).any(axis=1)
    patch_open = np.bincount(patch_compact, weights=open_face, minlength=n_patch) > 0
    patch_vol = np.bincount(patch_compact, weights=signed_vol, minlength=n_patch)
    invert_patch = (~patch_open) & (patch_vol < 0)
    invert = invert_patch[patch_compact]
    new_faces[invert] = new_faces[invert][:, ::-1]
    flipped = int(np.count_nonzero(flip ^ invert))
    return new_faces, flipped, orientable
