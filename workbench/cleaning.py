"""Mesh cleaning steps of ``workbench.part.part_from_arrays``: the canonical order of vertices and
facets, and the consistent (outward) winding."""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from workbench.part import _edge_face_pairs, edge_topology


def canonical_order(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The same triangles in one order whatever the input order: vertices sorted by (x, y, z), each
    facet rotated so its smallest vertex index comes first (its winding kept), facets sorted.

    Returns (vertices (n, 3), faces (m, 3) int64, order (m,): input row of each output facet).
    """
    vertex_order = np.lexsort((vertices[:, 2], vertices[:, 1], vertices[:, 0]))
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
