"""Region division (the article's steps 1-3) and the scanner axis of each region (eq. 14)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from workbench.errors import PlanError
from workbench.frames import angle_between_deg, distinct_ints, unit
from workbench.part import RefinedMesh, fixture_facets
from workbench.plan.identity_cache import IdentityLRU
from workbench.plan.normal_pairs import NEAR_OPPOSITE as NEAR_OPPOSITE
from workbench.plan.normal_pairs import UnmarkedByClass, axis_of_sum, farthest_class_pair, mean_axis
from workbench.plan.normal_pairs import farthest_normal_pair as farthest_normal_pair
from workbench.plan.normal_pairs import near_opposite_pairs as near_opposite_pairs


@dataclass(frozen=True)
class Segmentation:
    """Regions of the scannable facets.

    label: (m,) region id per refined facet, -1 for excluded (fixture) facets.
    axes: (r, 3) unit outward mean normal per region (the scanner looks along -axis).
    seeds: (r,) the seed facet each region grew from.
    theta_max_deg: largest angle between two scannable facet normals (step 1, first round).
    rounds: how many times step 1 ran.
    merged: how many regions the merge of neighbours (beyond the article) absorbed.
    """

    label: np.ndarray
    axes: np.ndarray
    seeds: np.ndarray
    theta_max_deg: float
    rounds: int
    excluded: int
    merged: int = 0

    def __post_init__(self) -> None:
        for a in (self.label, self.axes, self.seeds):
            a.setflags(write=False)

    @property
    def region_count(self) -> int:
        """Number of regions."""
        return int(len(self.axes))

    def facets_of(self, region: int) -> np.ndarray:
        """Indices of the refined facets labelled ``region``."""
        return np.flatnonzero(self.label == region)


def facet_angles_deg(mesh: RefinedMesh, facets: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Angles (k,) deg between the normals of ``facets`` (k,) and one unit ``direction`` (3,).

    Equal to ``angle_between_deg(mesh.normals[facets], direction)``; when the facets outnumber the
    part's distinct normals it computes one angle per distinct normal and gathers them.
    """
    distinct, classes = mesh.normal_classes
    if len(facets) <= len(distinct):
        return angle_between_deg(mesh.normals[facets], direction)
    return angle_between_deg(distinct, direction)[classes[facets]]


#: Dot products farther than this from cos(limit) decide ``angle <= limit`` without the angle: the
#: angle's round-off (about 1e-13 deg) is far below the angle change this margin stands for (> 5e-5 deg).
_DOT_MARGIN = 1e-6


def facets_within_deg(
    mesh: RefinedMesh, facets: np.ndarray, direction: np.ndarray, limit_deg: float,
    facet_classes: np.ndarray | None = None,
) -> np.ndarray:  # fmt: skip
    """Mask (k,): ``facet_angles_deg(mesh, facets, direction) <= limit_deg``, bit for bit.

    Decided on the dot products with the unit ``direction`` (one product per distinct normal, or per
    facet when they are fewer); only the normals within ``_DOT_MARGIN`` of the limit's cosine (and any
    normal or direction not of unit length) have their angle computed. ``facet_classes``: the normal
    classes of ``facets`` when the caller has them.
    """
    distinct, classes = mesh.normal_classes
    if facet_classes is None:
        facet_classes = classes[facets]
    per_class = len(facets) > len(distinct)
    vectors = distinct if per_class else mesh.normals[facets]
    if abs(float(np.dot(direction, direction)) - 1.0) > 1e-12:
        ok = angle_between_deg(vectors, direction) <= limit_deg
    else:
        cos_limit = math.cos(math.radians(limit_deg))
        dot = vectors @ direction
        ok = dot > cos_limit + _DOT_MARGIN
        exact = (dot >= cos_limit - _DOT_MARGIN) & ~ok
        exact |= ~(mesh.unit_normal_classes if per_class else mesh.unit_normal_classes[facet_classes])
        if exact.any():
            ok[exact] = angle_between_deg(vectors[exact], direction) <= limit_deg
    return ok[facet_classes] if per_class else ok


#: Per mesh, what a theta_T change does not alter (by the identity of the graph, array or mesh it
#: comes from, not held): the neighbour table, the near-opposite normal pairs, the first farthest pair.
_TABLES = IdentityLRU(4)
_NEAR_OPPOSITE = IdentityLRU(4)
_FIRST_PAIR = IdentityLRU(4)


def neighbour_table(adjacency: sparse.csr_matrix) -> np.ndarray:
    """(m, d) int32: each facet's neighbours (its row of ``adjacency``), padded with m to the largest
    degree d, so a subset's edges are one gather; kept for the last 4 graphs (by identity)."""
    hit = _TABLES.get((adjacency,))
    if hit is not None:
        return hit
    indptr, indices, m = adjacency.indptr, adjacency.indices, adjacency.shape[0]
    degree = np.diff(indptr)
    table = np.full((m, int(degree.max(initial=0))), m, dtype=np.int32)
    table[np.repeat(np.arange(m), degree), np.arange(len(indices)) - np.repeat(indptr[:-1], degree)] = indices
    table.setflags(write=False)
    return _TABLES.put((adjacency,), table)


def _near_opposite_of(distinct: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`near_opposite_pairs` of a mesh's distinct normals, kept for the last 4 arrays (by
    identity), so a theta_T change does not measure them again."""
    hit = _NEAR_OPPOSITE.get((distinct,))
    return hit if hit is not None else _NEAR_OPPOSITE.put((distinct,), near_opposite_pairs(distinct))


def _first_pair_of(mesh: RefinedMesh, scan_all: bool, compute) -> tuple[int, int, float]:
    """The first round's farthest pair (``compute()``: every scannable facet unmarked, so it depends on
    the mesh and ``scan_all`` only), kept for the last 4 meshes (by identity), so a theta_T change
    does not search it again."""
    hit = _FIRST_PAIR.get((mesh,), (scan_all,))
    return hit if hit is not None else _FIRST_PAIR.put((mesh,), compute(), (scan_all,))


def induced_subgraph(mesh: RefinedMesh, members: np.ndarray) -> sparse.csr_matrix:
    """The graph (k, k) ``mesh.adjacency[members][:, members]`` among distinct ``members`` (k,).

    One gather of the members' rows of :func:`neighbour_table` (scipy's slicing costs two passes
    and a sort); the same edges, float64 weights (csgraph's type, so it is not converted).
    """
    n, k = mesh.facet_count, len(members)
    local = np.full(n + 1, -1, dtype=np.int32)  # (n: the table's padding, no facet)
    local[members] = np.arange(k, dtype=np.int32)
    column = local[neighbour_table(mesh.adjacency)[members]]
    keep = column >= 0
    degree = np.zeros(k, dtype=np.int32)
    for c in range(keep.shape[1]):  # the table's few columns (a row reduction over 3 is slow)
        degree += keep[:, c]
    indptr = np.zeros(k + 1, dtype=np.int32)
    np.cumsum(degree, out=indptr[1:])
    column = column[keep]
    return sparse.csr_matrix((np.ones(len(column)), column, indptr), shape=(k, k))


def _component_with(mesh: RefinedMesh, members: np.ndarray, seed: int) -> np.ndarray:
    """Facets of ``members`` connected to ``seed`` within the subgraph induced by ``members``.

    If the seed is not a member, the largest connected piece of ``members`` is returned.
    """
    if len(members) == 0:
        return members
    sub = induced_subgraph(mesh, members)
    where = np.flatnonzero(members == seed)
    if len(where):
        return members[_reached(sub, int(where[0]))]
    _, comp = csgraph.connected_components(sub, directed=False)
    return members[comp == np.argmax(np.bincount(comp))]


def _reached(graph: sparse.csr_matrix, start: int) -> np.ndarray:
    """Mask (k,) of the nodes of the symmetric ``graph`` (k, k) connected to node ``start`` (breadth first)."""
    mask = np.zeros(graph.shape[0], dtype=bool)
    mask[csgraph.breadth_first_order(graph, start, directed=True, return_predecessors=False)] = True
    return mask


def trim_region(
    mesh: RefinedMesh, facets: np.ndarray, seed: int, theta_t_deg: float, connected: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Step 3: keep the facets within theta_T of the region's mean normal, as one connected patch.

    Repeats (mean, drop, keep the seed's patch) until nothing changes, so at the end every facet is
    within theta_T of the mean normal of exactly the facets kept. The set only shrinks, so this ends;
    if it would end empty, the region is the seed alone (its own mean normal). When the normals cancel
    (no mean direction) the seed's normal stands in for that round. ``connected``: the facets are
    known to form one patch with the seed. Returns (facets, axis).
    """
    current = facets
    while len(current):
        axis = mean_axis(mesh.normals[current], mesh.areas[current])
        if not axis.any():
            axis = mesh.normals[seed].copy()
        ok = facets_within_deg(mesh, current, axis, theta_t_deg)
        if connected and ok.all():  # one patch, nothing dropped: the seed's patch is all of it
            return current, axis
        kept = _component_with(mesh, current[ok], seed)
        if len(kept) == len(current):
            return current, axis
        current = kept
        connected = True  # the seed's patch
    return np.array([seed]), mesh.normals[seed].copy()


def _grow_pair(
    mesh: RefinedMesh, pool: np.ndarray, seed_i: int, seed_j: int, theta_t_deg: float,
    pool_classes: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, bool]:  # fmt: skip
    """Step 2: grow both seeds through the neighbourhood rings over unmarked facets.

    A facet joins a seed's region when its normal is within 2 theta_T of the seed's normal and it is
    reached ring by ring through such facets. Facets both seeds can reach go to the one that reaches
    them in fewer rings (ties: the nearer normal). Returns the two regions' facet indices and whether
    each is known to be one patch with its seed (no facet was admissible to both: each region is
    all its seed reached).
    """
    limit = 2.0 * theta_t_deg
    normal_i, normal_j = mesh.normals[seed_i], mesh.normals[seed_j]
    pool_classes = mesh.normal_classes[1][pool] if pool_classes is None else pool_classes
    ok_i = facets_within_deg(mesh, pool, normal_i, limit, pool_classes)
    ok_j = facets_within_deg(mesh, pool, normal_j, limit, pool_classes)
    # Ring counts only decide the facets both seeds admit; without such (opposite seeds, as on most
    # rounds) reaching a facet at all is what counts, and a breadth-first visit is cheaper.
    rings = bool((ok_i & ok_j).any())

    def rings_from(seed: int, ok: np.ndarray) -> np.ndarray:
        """Rings (admissible facets,) from the seed over its admissible facets (inf: not reached)."""
        admissible = pool[ok]
        sub = induced_subgraph(mesh, admissible)
        start = int(np.searchsorted(admissible, seed))
        return csgraph.dijkstra(sub, indices=start, unweighted=True)

    if not rings:  # each seed's region is what it reaches
        reached = []
        for seed, ok in ((seed_i, ok_i), (seed_j, ok_j)):
            admissible = pool[ok]
            sub = induced_subgraph(mesh, admissible)
            reached.append(admissible[_reached(sub, int(np.searchsorted(admissible, seed)))])
        return reached[0], reached[1], True
    ring_i, ring_j = rings_from(seed_i, ok_i), rings_from(seed_j, ok_j)
    either = ok_i | ok_j
    candidates = pool[either]  # the sorted union of both admissible sets
    dist_i = np.full(len(pool), np.inf)
    dist_j = np.full(len(pool), np.inf)
    dist_i[ok_i] = ring_i
    dist_j[ok_j] = ring_j
    dist_i, dist_j = dist_i[either], dist_j[either]
    # Reached by both in as many rings: the nearer normal (angles of those facets only).
    tie = np.isfinite(dist_i) & (dist_i == dist_j)
    nearer_i = np.zeros(len(candidates), dtype=bool)
    if tie.any():
        tied = candidates[tie]
        nearer_i[tie] = facet_angles_deg(mesh, tied, normal_i) <= facet_angles_deg(mesh, tied, normal_j)
    to_i = np.isfinite(dist_i) & ((dist_i < dist_j) | nearer_i)
    to_j = np.isfinite(dist_j) & ~to_i
    return candidates[to_i], candidates[to_j], False


def _largest_angle_deg(vectors: np.ndarray, unit_length: np.ndarray, axis: np.ndarray) -> float:
    """``angle_between_deg(vectors, axis).max()`` for normals ``vectors`` (k, 3) (``unit_length`` (k,):
    which are of unit length) and a unit ``axis``: the angle is computed only for the normals whose
    dot product with the axis is within ``_DOT_MARGIN`` of the smallest (and those not of unit length)."""
    dot = vectors @ axis
    exact = (dot <= dot.min() + _DOT_MARGIN) | ~unit_length
    return float(angle_between_deg(vectors[exact], axis).max())


def merge_neighbours(
    mesh: RefinedMesh, label: np.ndarray, seeds: np.ndarray, theta_t_deg: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Beyond the article: merge neighbouring regions while their union stays within theta_T.

    The greedy division leaves small regions next to large ones (strips trimmed off a grown region
    that no seed took back), each costing its own approach, lines and retract. Two regions that share
    an edge merge when every facet of the union is within theta_T of the union's area-weighted mean
    normal, so the division's invariant holds for the result. Merges go smallest region first (its
    best partner: the smallest resulting angle), until no pair qualifies. ``label`` is (m,) with -1
    for excluded facets. Returns (label, axes (r, 3), seeds (r,), regions absorbed), region ids
    renumbered in order of their first id.
    """
    n = int(label.max()) + 1
    labelled = np.flatnonzero(label >= 0)
    order = labelled[np.argsort(label[labelled], kind="stable")]
    members = np.split(order, np.cumsum(np.bincount(label[labelled], minlength=n))[:-1])
    weighted = mesh.normals[labelled] * mesh.areas[labelled, None]
    sums = list(
        np.stack([np.bincount(label[labelled], weighted[:, c], minlength=n) for c in range(3)], axis=1)
    )
    areas = np.bincount(label[labelled], mesh.areas[labelled], minlength=n)
    adj = mesh.adjacency.tocoo()
    a, b = label[adj.row], label[adj.col]
    keep = (a >= 0) & (b >= 0) & (a < b)
    neighbours: list[set[int]] = [set() for _ in range(n)]
    for i, j in set(zip(a[keep].tolist(), b[keep].tolist(), strict=True)):
        neighbours[i].add(j)
        neighbours[j].add(i)
    alive = np.ones(n, dtype=bool)
    seed_of = np.asarray(seeds, dtype=np.int64).copy()
    distinct, classes = mesh.normal_classes
    kinds = [distinct_ints(classes[f]) for f in members]  # each region's distinct normals (class ids)
    normals_of = [(distinct[k], mesh.unit_normal_classes[k]) for k in kinds]  # and those normals

    # A pair's union angle stays valid until one of the two regions changes (each merge drops them).
    cache: dict[tuple[int, int], float] = {}
    # If every normal of a region is within theta_T (< 90 deg) of the union's axis, so is the region's
    # own mean axis: regions whose axes are more than 2 theta_T apart never qualify (inf, not measured).
    far_cos = math.cos(math.radians(2.0 * theta_t_deg + 1e-6)) - 1e-9 if theta_t_deg < 89.0 else -np.inf

    def union_angle(i: int, j: int) -> float:
        key = (min(i, j), max(i, j))
        if key not in cache:
            (a0, a1, a2), (b0, b1, b2) = sums[i].tolist(), sums[j].tolist()
            length_a, length_b = math.hypot(a0, a1, a2), math.hypot(b0, b1, b2)
            if length_a > 0 and length_b > 0 and (a0 * b0 + a1 * b1 + a2 * b2) < far_cos * length_a * length_b:
                cache[key] = np.inf
                return cache[key]
            axis = axis_of_sum(sums[i] + sums[j], float(areas[i] + areas[j]))
            if not axis.any():  # opposite regions (two halves of a hole's wall): no union axis
                cache[key] = np.inf
                return cache[key]
            cache[key] = max(_largest_angle_deg(*normals_of[i], axis), _largest_angle_deg(*normals_of[j], axis))
        return cache[key]

    absorbed = 0
    while True:
        best = None
        for r in np.argsort(areas + np.where(alive, 0.0, np.inf), kind="stable"):
            if not alive[r]:
                break
            options = sorted((union_angle(r, q), q) for q in neighbours[r])
            ok = [(ang, q) for ang, q in options if ang <= theta_t_deg]
            if ok:
                best = (int(r), ok[0][1])
                break
        if best is None:
            break
        small, big = best
        if areas[small] > areas[big] or (areas[small] == areas[big] and small < big):
            small, big = big, small
        keep_id, gone = min(small, big), max(small, big)
        members[keep_id] = distinct_ints(np.concatenate([members[small], members[big]]))
        kinds[keep_id] = distinct_ints(np.concatenate([kinds[small], kinds[big]]))
        normals_of[keep_id] = (distinct[kinds[keep_id]], mesh.unit_normal_classes[kinds[keep_id]])
        sums[keep_id] = sums[small] + sums[big]
        seed_of[keep_id] = seed_of[big]
        areas[keep_id] = areas[small] + areas[big]
        alive[gone] = False
        areas[gone] = 0.0
        for q in neighbours[gone]:
            neighbours[q].discard(gone)
            if q != keep_id:
                neighbours[q].add(keep_id)
                neighbours[keep_id].add(q)
        neighbours[keep_id].discard(gone)
        neighbours[keep_id].discard(keep_id)
        neighbours[gone] = set()
        for key in [k for k in cache if keep_id in k or gone in k]:
            del cache[key]
        absorbed += 1
    ids = np.flatnonzero(alive)
    new_label = np.full_like(label, -1)
    for k, r in enumerate(ids):
        new_label[members[r]] = k
    axes = np.array([unit(sums[r]) for r in ids], dtype=float).reshape(-1, 3)
    return new_label, axes, seed_of[ids], absorbed


def excluded_facets(mesh: RefinedMesh, scan_all: bool = False) -> np.ndarray:
    """Mask (m,) of the facets no planner scans: those facing the fixture, none with ``scan_all``.

    Raises PlanError ("nothing to scan") when every facet is excluded.
    """
    excluded = np.zeros(mesh.facet_count, dtype=bool) if scan_all else fixture_facets(mesh.normals)
    if excluded.all():
        raise PlanError(
            f"nothing to scan: all {mesh.facet_count} facets face more than 10 deg downwards (they rest on the "
            "fixture); check the part's orientation (+Z up) or use --scan-all"
        )
    return excluded


def segment(mesh: RefinedMesh, theta_t_deg: float, scan_all: bool = False) -> Segmentation:
    """Divide the scannable facets into regions, each within theta_T of its mean normal.

    Loop (the article's steps 1-3) over the unmarked facets: find the two with the largest normal
    angle; if it is below 2 theta_T, every remaining connected patch is a candidate region; else grow
    the two seeds (step 2). Each candidate is trimmed to theta_T of its mean normal (step 3); trimmed
    facets go back to the pool. Every round marks at least one facet, so it ends. Then neighbouring
    regions whose union stays within theta_T merge (:func:`merge_neighbours`, beyond the article).
    """
    m = mesh.facet_count
    excluded = excluded_facets(mesh, scan_all)
    label = np.full(m, -1, dtype=np.int64)
    unmarked = ~excluded
    axes: list[np.ndarray] = []
    seeds: list[int] = []
    rounds = 0
    theta_max = 0.0
    distinct, classes = mesh.normal_classes
    near_opposite = _near_opposite_of(distinct)
    unmarked_of = UnmarkedByClass(classes, unmarked)
    while unmarked.any():
        pool = np.flatnonzero(unmarked)
        pool_classes = classes[pool]
        if len(pool) == 1:
            i = j = int(pool[0])
            theta = 0.0
        else:  # i, j: facet ids (the classes' first unmarked facets)
            def pair() -> tuple[int, int, float]:
                return farthest_class_pair(
                    unmarked_of.count, unmarked_of.first, distinct, mesh.opposite_classes, near_opposite
                )

            i, j, theta = _first_pair_of(mesh, scan_all, pair) if rounds == 0 else pair()
        if rounds == 0:
            theta_max = theta
        rounds += 1
        candidates: list[tuple[np.ndarray, int, bool]] = []
        if theta < 2.0 * theta_t_deg:
            sub = induced_subgraph(mesh, pool)
            n_comp, comp = csgraph.connected_components(sub, directed=False)
            order = np.argsort(comp, kind="stable")
            splits = np.flatnonzero(np.diff(comp[order])) + 1
            for members in np.split(pool[order], splits):
                # Seed: the member whose normal is nearest the patch's mean normal.
                axis = mean_axis(mesh.normals[members], mesh.areas[members])
                # (ties within round-off go to the smallest index, so a moved part seeds alike)
                closeness = mesh.normals[members] @ axis
                seed = int(members[closeness >= closeness.max() - 1e-12].min())
                candidates.append((members, seed, True))  # a connected component
        else:
            seed_i, seed_j = i, j
            region_i, region_j, whole = _grow_pair(mesh, pool, seed_i, seed_j, theta_t_deg, pool_classes)
            candidates = [(region_i, seed_i, whole), (region_j, seed_j, whole)]
        for members, seed, connected in candidates:
            facets, axis = trim_region(mesh, members, seed, theta_t_deg, connected)
            label[facets] = len(axes)
            unmarked[facets] = False
            unmarked_of.mark(facets)
            axes.append(axis)
            seeds.append(seed)
    label, merged_axes, merged_seeds, absorbed = merge_neighbours(
        mesh, label, np.array(seeds, dtype=np.int64), theta_t_deg
    )
    return Segmentation(
        label=label,
        axes=merged_axes,
        seeds=merged_seeds,
        theta_max_deg=theta_max,
        rounds=rounds,
        excluded=int(excluded.sum()),
        merged=absorbed,
    )


def direction_angle_ok(mesh: RefinedMesh, seg: Segmentation, theta_t_deg: float) -> bool:
    """Check: every labelled facet within theta_T of its region's axis (small tolerance)."""
    labelled = seg.label >= 0
    ang = angle_between_deg(mesh.normals[labelled], seg.axes[seg.label[labelled]])
    return bool(np.all(ang <= theta_t_deg + 1e-9)) and math.isfinite(float(ang.max(initial=0.0)))
