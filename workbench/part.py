"""Part input: load, validate, clean, orient, scale; refinement; facet adjacency and neighbourhoods.

Everything here is in millimetres in the part frame (+Z up: the fixture is below the part).
"""

from __future__ import annotations

import hashlib
import io
import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import trimesh
from scipy import sparse
from scipy.sparse import csgraph

from workbench.cleaning import canonical_order, validated_arrays
from workbench.errors import PartError
from workbench.frames import distinct_rows, row_keys, unit

if TYPE_CHECKING:
    from workbench.cad.brep import BrepFaces

MESH_SUFFIXES = (".stl", ".obj", ".ply", ".off")
#: CAD files (B-rep), read through OpenCASCADE (extra ``workbench[cad]``): workbench.cad.reader.
CAD_SUFFIXES = (".step", ".stp", ".iges", ".igs")
SUPPORTED_SUFFIXES = MESH_SUFFIXES + CAD_SUFFIXES

#: Refuse to refine into more facets than this: the plan would not fit a desk machine.
MAX_REFINED_FACETS = 6_000_000

#: A facet facing further down than this below the horizontal rests on the fixture.
FIXTURE_ANGLE_DEG = 10.0


def _readonly(*arrays: np.ndarray) -> None:
    for a in arrays:
        a.setflags(write=False)


@dataclass(frozen=True)
class MeshReport:
    """What loading and cleaning found and did; counts are facets unless named otherwise."""

    input_facets: int
    degenerate_dropped: int
    duplicate_dropped: int
    winding_flipped: int
    watertight: bool
    components: int
    open_edges: int
    nonmanifold_edges: int
    warnings: tuple[str, ...] = ()


@dataclass(frozen=True)
class Part:
    """A cleaned triangle mesh in mm with consistent, outward (or file-majority) winding.

    vertices: (n, 3) float mm; faces: (m, 3) int64. ``key`` identifies the content for caching.
    ``brep``: for a part read from STEP/IGES, the B-rep face of every triangle with the faces'
    types and parameters (``workbench.cad.brep.BrepFaces``); None for a mesh file.
    Vertices and facets are in a canonical order (``canonical_order``): the same triangles in any
    order give the same Part. ``source_facet`` (m,) int64: the index in the file's (or arrays')
    facets of each facet, for the facet indices engineers give (``ScanParams.skip_facets``).
    """

    name: str
    source: str | None
    units: str
    scale: float
    vertices: np.ndarray
    faces: np.ndarray
    report: MeshReport
    key: str = field(repr=False)
    brep: BrepFaces | None = field(default=None, repr=False, compare=False)
    source_facet: np.ndarray | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.source_facet is None:
            object.__setattr__(self, "source_facet", np.arange(len(self.faces), dtype=np.int64))
        _readonly(self.vertices, self.faces, self.source_facet)

    @property
    def source_facet_count(self) -> int:
        """Facets of the input file (before cleaning): the range of ``source_facet``."""
        return int(self.report.input_facets)

    def part_facets(self, source_facets) -> np.ndarray:
        """Part facet indices (sorted) of input-file facets ``source_facets``; dropped ones have none."""
        wanted = np.asarray(source_facets, dtype=np.int64).ravel()
        return np.flatnonzero(np.isin(self.source_facet, wanted))

    def file_facets(self, part_facets) -> np.ndarray:
        """Input-file facet indices of Part facets ``part_facets`` (the inverse of ``part_facets``)."""
        return self.source_facet[np.asarray(part_facets, dtype=np.int64)]

    @property
    def facet_count(self) -> int:
        """Number of facets m."""
        return int(len(self.faces))

    @property
    def area_mm2(self) -> float:
        """Total facet area (mm^2)."""
        return float(facet_areas(self.vertices[self.faces]).sum())

    @property
    def extents_mm(self) -> np.ndarray:
        """(3,) bounding-box size along x, y, z (mm)."""
        return np.ptp(self.vertices, axis=0)


# ----------------------------------------------------------------------------------- geometry helpers


def facet_areas(triangles: np.ndarray) -> np.ndarray:
    """Areas (m,) of triangles (m, 3, 3)."""
    return 0.5 * np.linalg.norm(np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]), axis=1)


def facet_normals(triangles: np.ndarray) -> np.ndarray:
    """Unit normals (m, 3) of triangles (m, 3, 3) by the right-hand rule on their winding."""
    return unit(np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]))


@dataclass(frozen=True)
class EdgeTopology:
    """Undirected edges of a face array and which faces use them.

    edges: (e, 2) vertex ids (sorted); face_edges: (m, 3) edge id of face edge k = (v_k, v_k+1);
    counts: (e,) faces per edge.
    """

    edges: np.ndarray
    face_edges: np.ndarray
    counts: np.ndarray


def edge_topology(faces: np.ndarray) -> EdgeTopology:
    """Unique undirected edges of ``faces`` (m, 3) and the face-to-edge map, vectorised."""
    directed = np.stack([faces, np.roll(faces, -1, axis=1)], axis=2).reshape(-1, 2)
    lo = np.minimum(directed[:, 0], directed[:, 1]).astype(np.int64)  # (faster than min(axis=1))
    hi = np.maximum(directed[:, 0], directed[:, 1]).astype(np.int64)
    n_vertices = int(hi.max()) + 1 if len(hi) else 1
    codes, inverse, counts = np.unique(lo * n_vertices + hi, return_inverse=True, return_counts=True)
    edges = np.stack([codes // n_vertices, codes % n_vertices], axis=1)
    return EdgeTopology(edges=edges, face_edges=inverse.reshape(-1, 3), counts=counts)


def _edge_face_pairs(faces: np.ndarray, topo: EdgeTopology) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs of faces sharing an edge: (face_a, face_b, same_direction).

    Manifold edges give their one pair; an edge shared by more than two faces links them in a chain.
    ``same_direction`` is True when both faces run the shared edge the same way (inconsistent winding).
    """
    m = len(faces)
    edge_of = topo.face_edges.ravel()
    face_of = np.repeat(np.arange(m), 3)
    forward = (faces < np.roll(faces, -1, axis=1)).ravel()
    order = np.argsort(edge_of, kind="stable")
    e_sorted = edge_of[order]
    consecutive = np.nonzero(e_sorted[1:] == e_sorted[:-1])[0]
    a, b = order[consecutive], order[consecutive + 1]
    return face_of[a], face_of[b], forward[a] == forward[b]


def face_adjacency(faces: np.ndarray, topo: EdgeTopology | None = None) -> sparse.csr_matrix:
    """Symmetric (m, m) boolean CSR matrix of facets adjacent across a shared edge."""
    topo = edge_topology(faces) if topo is None else topo
    fa, fb, _ = _edge_face_pairs(faces, topo)
    m = len(faces)
    data = np.ones(2 * len(fa), dtype=bool)
    adj = sparse.csr_matrix((data, (np.concatenate([fa, fb]), np.concatenate([fb, fa]))), shape=(m, m))
    adj.sum_duplicates()
    return adj


def neighbourhood_rings(adjacency: sparse.csr_matrix, seed: int, order: int) -> list[np.ndarray]:
    """The article's n-order neighbourhood of facet ``seed``, ring by ring.

    Returns ``order + 1`` arrays: ring 0 is the seed itself, ring k the facets first reached in k
    steps across shared edges (breadth-first, computed by scipy's unweighted shortest paths).
    """
    dist = csgraph.dijkstra(adjacency, indices=seed, unweighted=True, limit=order + 0.5)
    rings = []
    for k in range(order + 1):
        rings.append(np.flatnonzero(dist == k))
    return rings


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


# ----------------------------------------------------------------------------------------- loading


def load_part(
    path: str | Path, units: str = "mm", scale: float = 1.0, tolerance_mm: float | None = None,
    solid: str | int | None = None,
) -> Part:  # fmt: skip
    """Read a mesh file (STL binary/ASCII, OBJ, PLY, OFF) or a CAD file (STEP, IGES) into a Part in mm.

    CAD files take their units from the file (``units`` is ignored; ``scale`` still applies) and
    are tessellated with the chordal ``tolerance_mm``; ``solid`` picks one solid of an assembly
    (see ``workbench.cad.reader.read_cad_bytes``). Raises PartError with a message that says what
    is wrong and what to do.
    """
    path = Path(path)
    if not path.exists():
        raise PartError(f"part file {path} not found: check the path")
    if path.is_dir():
        raise PartError(f"{path} is a folder, not a part file: give an .stl, .obj, .ply or .step file")
    suffix = path.suffix.lower()
    if suffix not in SUPPORTED_SUFFIXES:
        raise PartError(
            f"{path.name}: unsupported file type {suffix or '(none)'}; give one of {', '.join(SUPPORTED_SUFFIXES)}"
        )
    data = path.read_bytes()
    return part_from_bytes(data, suffix[1:], name=path.stem, source=str(path), units=units, scale=scale,
                           tolerance_mm=tolerance_mm, solid=solid)  # fmt: skip


def part_from_bytes(
    data: bytes, file_type: str, name: str, source: str | None = None, units: str = "mm", scale: float = 1.0,
    tolerance_mm: float | None = None, solid: str | int | None = None,
) -> Part:  # fmt: skip
    """Parse part file content (as from a file or a browser upload) into a cleaned Part.

    Mesh types go through trimesh; STEP/IGES (``file_type`` step, stp, iges, igs) through
    ``workbench.cad.reader`` with ``tolerance_mm`` and ``solid`` (ignored for meshes).
    """
    label = source or name
    if len(data) == 0:
        raise PartError(f"{label} is empty (0 bytes): export the part again from CAD")
    if f".{file_type.lower().lstrip('.')}" in CAD_SUFFIXES:
        from workbench.cad.reader import read_cad_bytes

        cad = read_cad_bytes(data, file_type, name=name, source=source, tolerance_mm=tolerance_mm, solid=solid)
        return part_from_arrays(cad.vertices, cad.triangles, name=name, source=source, units="mm", scale=scale,
                                brep=cad.brep, extra_warnings=cad.warnings, units_label=cad.units)  # fmt: skip
    try:
        loaded = trimesh.load(io.BytesIO(data), file_type=file_type, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for a bad file
        raise PartError(f"{label} could not be read as {file_type.upper()}: {exc}. Is it really a mesh file?") from None
    vertices = np.asarray(getattr(loaded, "vertices", np.zeros((0, 3))), dtype=float)
    faces = np.asarray(getattr(loaded, "faces", np.zeros((0, 3))), dtype=np.int64)
    if faces.ndim != 2 or len(faces) == 0:
        raise PartError(f"{label} holds no facets: it is empty or not a triangle mesh; export the part again")
    return part_from_arrays(vertices, faces, name=name, source=source, units=units, scale=scale)


def part_from_arrays(
    vertices: np.ndarray,
    faces: np.ndarray,
    name: str,
    source: str | None = None,
    units: str = "mm",
    scale: float = 1.0,
    brep: BrepFaces | None = None,
    extra_warnings: tuple[str, ...] = (),
    units_label: str | None = None,
) -> Part:
    """Validate, scale to mm, clean and orient a triangle mesh given as arrays.

    ``brep``: B-rep faces of the input triangles (face_id per row of ``faces``); the Part keeps
    those of the triangles that survive cleaning. ``units_label`` is recorded as ``Part.units``
    instead of ``units`` (a CAD file's own unit, its geometry already in mm).
    """
    label = source or name
    vertices, faces, to_mm = validated_arrays(vertices, faces, label, units, scale, brep)
    input_facets = int(len(faces))
    vertices = vertices * (to_mm * float(scale))

    mesh = trimesh.Trimesh(vertices, faces.astype(np.int64), process=False, validate=False)
    mesh.merge_vertices(merge_tex=True, merge_norm=True)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    vertices = np.asarray(mesh.vertices, dtype=float)
    vertices, faces, kept = canonical_order(vertices, faces)  # kept: input triangle of each face

    # Degenerate: repeated vertex or area below a tolerance relative to the part size.
    size = float(np.linalg.norm(np.ptp(vertices, axis=0))) or 1.0
    tri = vertices[faces]
    area = facet_areas(tri)
    repeated = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])
    degenerate = repeated | (area <= 1e-12 * size**2) | ~np.isfinite(area)
    faces = faces[~degenerate]
    kept = kept[~degenerate]
    degenerate_dropped = int(degenerate.sum())
    if len(faces):
        _, first = np.unique(np.sort(faces, axis=1), axis=0, return_index=True)
        keep = np.zeros(len(faces), dtype=bool)
        keep[first] = True
        duplicate_dropped = int((~keep).sum())
        faces = faces[np.sort(first)]
        kept = kept[np.sort(first)]
    else:
        duplicate_dropped = 0
    if len(faces) == 0:
        raise PartError(
            f"{label}: no facets left after dropping {degenerate_dropped} degenerate ones "
            "(zero area or repeated vertices); the mesh is broken: export it again"
        )
    used, faces = np.unique(faces, return_inverse=True)
    faces = faces.reshape(-1, 3).astype(np.int64)
    vertices = vertices[used]
    if len(kept) < input_facets or len(used) < len(mesh.vertices):  # the frame of what is left
        vertices, faces, order = canonical_order(vertices, faces)
        kept = kept[order]

    faces, flipped, orientable = fix_winding(faces, vertices)
    if flipped:  # a flipped facet starts at another corner: back to the canonical order
        vertices, faces, order = canonical_order(vertices, faces)
        kept = kept[order]
    topo = edge_topology(faces)
    open_edges = int(np.count_nonzero(topo.counts == 1))
    nonmanifold = int(np.count_nonzero(topo.counts > 2))
    adjacency = face_adjacency(faces, topo)
    n_components, _ = csgraph.connected_components(adjacency, directed=False)

    warnings = list(extra_warnings)
    if degenerate_dropped:
        warnings.append(f"dropped {degenerate_dropped} degenerate facets")
    if duplicate_dropped:
        warnings.append(f"dropped {duplicate_dropped} duplicate facets")
    if flipped:
        warnings.append(f"flipped {flipped} facets to make the winding consistent")
    if not orientable:
        warnings.append("some patches are non-orientable: their normals are as in the file")
    if nonmanifold:
        warnings.append(f"{nonmanifold} non-manifold edges (shared by more than two facets); planned anyway")
    if open_edges and n_components == len(faces):
        warnings.append("the mesh is a triangle soup (no facet shares an edge); planned anyway, facet by facet")
    elif open_edges:
        warnings.append(f"the mesh is open ({open_edges} boundary edges); planned as a surface")
    extent = float(np.ptp(vertices, axis=0).max())
    if extent < 1.0:
        warnings.append(f"the part is only {extent:.3g} mm across: are the units right (--units m or in)?")
    elif extent > 20_000.0:
        warnings.append(f"the part is {extent / 1000:.3g} m across: are the units right (--units mm)?")

    digest = hashlib.sha1()
    digest.update(np.ascontiguousarray(vertices).tobytes())
    digest.update(np.ascontiguousarray(faces).tobytes())
    digest.update(np.ascontiguousarray(kept).tobytes())  # the file's facet indices (skip_facets) differ
    if brep is not None:
        brep = brep.select(kept)
        digest.update(brep.digest_bytes())
    report = MeshReport(
        input_facets=input_facets,
        degenerate_dropped=degenerate_dropped,
        duplicate_dropped=duplicate_dropped,
        winding_flipped=flipped,
        watertight=open_edges == 0 and nonmanifold == 0,
        components=int(n_components),
        open_edges=open_edges,
        nonmanifold_edges=nonmanifold,
        warnings=tuple(warnings),
    )
    return Part(
        name=name, source=source, units=units if units_label is None else units_label, scale=float(scale),
        vertices=vertices, faces=faces, report=report, key=digest.hexdigest(), brep=brep, source_facet=kept,
    )  # fmt: skip


# -------------------------------------------------------------------------------------- refinement


def estimate_refined_facets(vertices: np.ndarray, faces: np.ndarray, max_edge_mm: float) -> int:
    """Rough facet count after refining to ``max_edge_mm`` (each long edge halved until short)."""
    tri = vertices[faces]
    longest = np.linalg.norm(tri - np.roll(tri, -1, axis=1), axis=2).max(axis=1)
    halvings = np.ceil(np.log2(np.maximum(longest / max_edge_mm, 1.0) + 1e-12)).clip(0, 60)
    return int(np.sum(np.minimum(4.0**halvings, 1e12)))


def _edge_lengths(vertices: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Lengths (e,) of edges (e, 2) (vertex ids), ``norm(d, axis=1)`` written out."""
    d = vertices[edges[:, 0]] - vertices[edges[:, 1]]
    return np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])


def subdivide_to_edge(
    vertices: np.ndarray, faces: np.ndarray, max_edge_mm: float, max_rounds: int = 64
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Midpoint subdivision until every edge is shorter than ``max_edge_mm`` (``_subdivide``).
    Returns (vertices, faces, parent facet index (m',), rounds)."""
    return _subdivide(vertices, faces, max_edge_mm, max_rounds)


def _subdivide(
    vertices: np.ndarray, faces: np.ndarray, max_edge_mm: float, max_rounds: int = 64, topo: EdgeTopology | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Midpoint subdivision until every edge is shorter than ``max_edge_mm``.

    Every edge at least as long as the limit is split at its midpoint, globally, so neighbours split
    the same edge and the mesh stays conforming (no T-junctions, adjacency intact). Each face is then
    re-triangulated by how many of its edges were split (1: two triangles, 2: three, 3: four).
    trimesh's subdivide_to_size leaves T-junctions between refined and unrefined facets, which would
    break the edge adjacency the region growing needs; hence this.

    ``topo``: the edge topology of ``faces``, when the caller has it. After the first round only the
    faces the last round made are measured (the others keep their short edges; a long edge has only
    new faces on it). Returns (vertices, faces, parent facet index (m',), rounds).
    """
    parent, rounds, settled = np.arange(len(faces)), 0, 0
    topo = edge_topology(faces) if topo is None else topo
    while True:
        active = faces[settled:]
        local = topo if rounds == 0 else edge_topology(active)
        long_edge = _edge_lengths(vertices, local.edges) >= max_edge_mm
        if not long_edge.any():
            return vertices, faces, parent, rounds
        if rounds >= max_rounds:
            raise PartError(f"refinement did not converge after {max_rounds} rounds; the mesh is degenerate")
        rounds += 1
        mid_id = np.full(len(local.edges), -1, dtype=np.int64)
        mid_id[long_edge] = len(vertices) + np.arange(int(long_edge.sum()))
        midpoints = 0.5 * (vertices[local.edges[long_edge, 0]] + vertices[local.edges[long_edge, 1]])
        vertices = np.vstack([vertices, midpoints])
        split = long_edge[local.face_edges]  # (a, 3): edge k = (v_k, v_k+1)
        n_split = split.sum(axis=1)
        active_parent = parent[settled:]
        # Rotate each face so its pattern is canonical: for 1 split, edge 0 split; for 2, edge 2 kept.
        shift = np.zeros(len(active), dtype=np.int64)
        one, two, kept = n_split == 1, n_split == 2, n_split == 0
        shift[one] = np.argmax(split[one], axis=1)
        shift[two] = (np.argmin(split[two], axis=1) + 1) % 3
        idx = (shift[:, None] + np.arange(3)) % 3
        v0, v1, v2 = np.take_along_axis(active, idx, axis=1).T
        m0, m1, m2 = np.take_along_axis(mid_id[local.face_edges], idx, axis=1).T
        tri = lambda s, *corners: np.stack([c[s] for c in corners], 1)  # noqa: E731 (the faces of mask s)
        new_faces = [faces[:settled], active[kept], tri(one, v0, m0, v2), tri(one, m0, v1, v2)]
        new_parent = [parent[:settled], active_parent[kept]] + [active_parent[one]] * 2
        # Edges 0 and 1 split: corner triangle at v1, then the quad v0-m0-m1-v2 cut on its shorter diagonal.
        diag_a, diag_b = vertices[v0[two]] - vertices[m1[two]], vertices[m0[two]] - vertices[v2[two]]
        use_a = (np.linalg.norm(diag_a, axis=1) <= np.linalg.norm(diag_b, axis=1))[:, None]
        new_faces += [tri(two, m0, v1, m1), np.where(use_a, tri(two, v0, m0, m1), tri(two, v0, m0, v2))]
        new_faces += [np.where(use_a, tri(two, v0, m1, v2), tri(two, m0, m1, v2))]
        new_parent += [active_parent[two]] * 3
        s = n_split == 3
        new_faces += [tri(s, v0, m0, m2), tri(s, m0, v1, m1), tri(s, m2, m1, v2), tri(s, m0, m1, m2)]
        new_parent += [active_parent[s]] * 4
        settled += int(kept.sum())
        faces, parent = np.concatenate(new_faces).astype(np.int64), np.concatenate(new_parent)


def _refined_adjacency(faces: np.ndarray) -> sparse.csr_matrix:
    """``face_adjacency(faces)`` from one stable sort of the face edges by vertex pair (the order
    ``edge_topology`` then ``_edge_face_pairs`` give them), not two."""
    following, m = np.roll(faces, -1, axis=1), len(faces)  # face edge k = (v_k, v_k+1)
    lo, hi = np.minimum(faces, following).astype(np.int64).ravel(), np.maximum(faces, following).ravel()
    codes = lo * (int(hi.max(initial=0)) + 1) + hi
    order = np.argsort(codes, kind="stable")
    same = np.flatnonzero(codes[order[1:]] == codes[order[:-1]])
    fa, fb = order[same] // 3, order[same + 1] // 3
    adj = sparse.csr_matrix((np.ones(2 * len(fa), dtype=bool), (np.r_[fa, fb], np.r_[fb, fa])), shape=(m, m))
    adj.sum_duplicates()
    return adj


@dataclass(frozen=True)
class RefinedMesh:
    """The part refined for planning, with per-facet geometry and topology.

    vertices (n, 3) mm, faces (m, 3), normals (m, 3) unit outward, areas (m,) mm^2,
    parent (m,) index of the Part facet each came from, adjacency (m, m) CSR across shared edges.
    face_id (m,): the B-rep face of each facet (its parent's, ``Part.brep``), None for a mesh part.
    """

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    areas: np.ndarray
    parent: np.ndarray
    adjacency: sparse.csr_matrix
    max_edge_mm: float
    rounds: int
    face_id: np.ndarray | None = None

    def __post_init__(self) -> None:
        extra = () if self.face_id is None else (self.face_id,)
        _readonly(self.vertices, self.faces, self.normals, self.areas, self.parent, *extra,
                  self.adjacency.data, self.adjacency.indices, self.adjacency.indptr)

    @property
    def facet_count(self) -> int:
        """Number of refined facets m."""
        return int(len(self.faces))

    @property
    def triangles(self) -> np.ndarray:
        """(m, 3, 3) facet corners (mm)."""
        return self.vertices[self.faces]

    @cached_property
    def normal_classes(self) -> tuple[np.ndarray, np.ndarray]:
        """(distinct normals (u, 3), class (m,) of each facet): rows of ``normals`` equal bit for bit
        share a class, so per-normal work (angles, the farthest pair) runs once per flat face."""
        return distinct_rows(self.normals)

    @cached_property
    def opposite_classes(self) -> np.ndarray:
        """(u,) the class of the exact negation of each distinct normal (``normal_classes``), -1 if none."""
        keys, negated = row_keys(self.normal_classes[0]), row_keys(-self.normal_classes[0])  # keys: sorted
        at = np.searchsorted(keys, negated).clip(0, max(len(keys) - 1, 0))
        opposite = np.where(keys[at] == negated, at, -1).astype(np.int64)
        opposite.setflags(write=False)
        return opposite

    @cached_property
    def unit_normal_classes(self) -> np.ndarray:
        """(u,) whether each distinct normal (``normal_classes``) has unit length (within 1e-12)."""
        distinct = self.normal_classes[0]
        (unit_length := np.abs(np.einsum("ij,ij->i", distinct, distinct) - 1.0) <= 1e-12).setflags(write=False)
        return unit_length


def refine(part: Part, scan_width_mm: float) -> RefinedMesh:
    """Refine ``part`` so every edge is shorter than the scan width, and build its adjacency."""
    topo = edge_topology(part.faces)
    # No facet is halved more often than the longest edge (+ round-off) needs: estimate over that bound.
    longest = float(_edge_lengths(part.vertices, topo.edges).max(initial=0.0)) * (1.0 + 1e-9)
    bound = part.facet_count * 4.0 ** min(math.ceil(math.log2(max(longest / scan_width_mm, 1.0) + 1e-12)), 60)
    estimate = estimate_refined_facets(part.vertices, part.faces, scan_width_mm) if bound > MAX_REFINED_FACETS else 0
    if estimate > MAX_REFINED_FACETS:
        raise PartError(
            f"refining {part.name} to edges under the scan width {scan_width_mm:g} mm would make about "
            f"{estimate:,} facets (limit {MAX_REFINED_FACETS:,}); the part is "
            f"{part.extents_mm.max():.0f} mm across: check --units / --scale or use a larger scan width"
        )
    vertices, faces, parent, rounds = _subdivide(part.vertices, part.faces, scan_width_mm, topo=topo)
    tri = vertices[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # once for facet_normals and facet_areas
    length = np.linalg.norm(cross, axis=-1, keepdims=True)
    return RefinedMesh(
        vertices=vertices,
        faces=faces,
        normals=np.divide(cross, length, out=np.zeros_like(cross), where=length > 0),
        areas=0.5 * length[:, 0],
        parent=parent,
        adjacency=face_adjacency(faces, topo) if rounds == 0 else _refined_adjacency(faces),
        max_edge_mm=float(scan_width_mm),
        rounds=rounds,
        face_id=None if part.brep is None else np.asarray(part.brep.face_id)[parent],
    )


def fixture_facets(normals: np.ndarray) -> np.ndarray:
    """Mask (m,) of facets facing more than 10 deg below the horizontal (they rest on the fixture)."""
    return normals[:, 2] < -math.sin(math.radians(FIXTURE_ANGLE_DEG))
