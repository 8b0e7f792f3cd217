"""Region division (the article's steps 1-3) and the scanner axis of each region (eq. 14)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from workbench.errors import PlanError
from workbench.frames import angle_between_deg, distinct_rows, unit
from workbench.part import RefinedMesh, fixture_facets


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


#: Two unit normals whose sum is at most this long are opposite (180 deg apart up to round-off).
NEAR_OPPOSITE = 1e-9


#: A direction no two distinct normals of a part are likely to share a projection on (unit length).
_PROBE = np.array([0.5773502691896258, 0.6172133998483676, 0.5345224838248488])


def near_opposite_pairs(distinct: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every pair of rows a, b of ``distinct`` (u, 3) with |-n_a - n_b| <= NEAR_OPPOSITE: (a (q,), b (q,),
    that length (q,), measured as :func:`farthest_normal_pair` measures it).

    Such a pair's projections on a fixed direction sum to within NEAR_OPPOSITE (plus round-off), so
    the candidates for each row are a range of the sorted projections; only those are measured.
    """
    projection = distinct @ _PROBE
    order = np.argsort(projection, kind="stable")
    ordered = projection[order]
    slack = 2 * NEAR_OPPOSITE + 1e-12
    lo = np.searchsorted(ordered, -projection - slack, side="left")
    hi = np.searchsorted(ordered, -projection + slack, side="right")
    count = hi - lo
    a = np.repeat(np.arange(len(distinct)), count)
    b = order[np.repeat(lo - (np.cumsum(count) - count), count) + np.arange(int(count.sum()))]
    diff = -distinct[a] - distinct[b]
    length = np.sqrt(np.einsum("pk,pk->p", diff, diff))
    close = length <= NEAR_OPPOSITE
    pairs = (a[close], b[close].astype(np.int64), length[close])
    for array in pairs:
        array.setflags(write=False)
    return pairs


def farthest_normal_pair(
    normals: np.ndarray | None,
    classes: np.ndarray | None = None,
    opposite: np.ndarray | None = None,
    distinct: np.ndarray | None = None,
    near_opposite: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> tuple[int, int, float]:
    """The two normals (rows of (k, 3) unit vectors) with the largest angle, exactly.

    The partner of n that maximises the angle is the normal nearest to -n, so one k-d tree query per
    normal finds the pair in O(k log k) rather than O(k^2). A first guess by alternating farthest
    points bounds the search radius, so each query stops as soon as it cannot beat the guess. The
    search runs over the distinct normals only (a flat face repeats one normal over many facets);
    ``classes`` (k,) labels rows with equal normals (``frames.distinct_rows``), computed when omitted;
    with ``distinct`` (c, 3), the normal of each class, ``normals`` is not needed (None).
    ``opposite`` (c,) optionally maps each class to the class of its exact negation (-1: none), so an
    exactly opposite pair (180 deg, common on machined parts) is known without the search.
    ``near_opposite`` (with ``opposite``): the class pairs (a, b, distance) whose normals n_a, n_b have
    |-n_a - n_b| <= ``NEAR_OPPOSITE`` (:func:`near_opposite_pairs`), which settles the ties at
    180 deg without a k-d tree per call.
    Returns (i, j, angle_deg), the smallest row indices among the pairs tied for the largest angle.
    """
    if classes is None:
        distinct, classes = distinct_rows(normals)
    if len(classes) == 1:
        return 0, 0, 0.0
    # first: the smallest row of each distinct normal; counts: its rows
    counts = np.bincount(classes)
    first = np.full(len(counts), len(classes), dtype=np.int64)
    np.minimum.at(first, classes, np.arange(len(classes)))
    if distinct is None:
        present = np.flatnonzero(counts)
        distinct = np.zeros((len(counts), 3))
        distinct[present] = normals[first[present]]
    return _farthest_class_pair(counts, first, distinct, opposite, near_opposite)


def _farthest_class_pair(
    counts: np.ndarray,
    first: np.ndarray,
    distinct: np.ndarray,
    opposite: np.ndarray | None = None,
    near_opposite: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> tuple[int, int, float]:
    """:func:`farthest_normal_pair` over normal classes: ``counts`` (c,) rows of each class (0: absent),
    ``first`` (c,) its smallest row (any increasing numbering of the rows: the pair is returned in
    it), ``distinct`` (c, 3) its normal. Returns (i, j, angle_deg) as ``farthest_normal_pair`` does."""
    # reps: the normals present; first, weight: their smallest rows and row counts
    present = np.flatnonzero(counts)
    first, weight = first[present], counts[present]
    reps = distinct[present]
    a = int(np.argmin(reps @ _mean_axis(reps, weight.astype(float))))
    best_i, best_j, best = a, a, np.inf
    for _ in range(4):
        b = int(np.argmin(reps @ reps[a]))
        gap = float(np.linalg.norm(reps[a] + reps[b]))
        if gap < best:
            best_i, best_j, best = a, b, gap
        a = b
    bound = best * (1 + 1e-9) + 1e-12
    # exactly opposite normals (reps indices): nothing beats 180 deg, only the ties are left to find
    opposed = np.array([best_i, best_j]) if best == 0.0 else np.zeros(0, dtype=np.int64)
    if opposite is not None:
        where = np.full(len(opposite) + 1, -1, dtype=np.int64)  # class -> reps index (last: "none")
        where[present] = np.arange(len(present))
        opposed = np.concatenate([opposed, np.flatnonzero(where[opposite[present]] >= 0)])  # (a set)
    if len(opposed):
        near = None
        if near_opposite is not None and opposite is not None:
            a_rep, b_rep = where[near_opposite[0]], where[near_opposite[1]]
            both = (a_rep >= 0) & (b_rep >= 0)
            near = (a_rep[both], near_opposite[2][both])
        return _antipodal_pair(reps, first, bound, opposed, near)
    tree = cKDTree(reps, balanced_tree=False, compact_nodes=False)
    dist, _ = tree.query(-reps, k=1, distance_upper_bound=bound)
    k = int(np.argmin(dist))
    if np.isfinite(dist[k]) and dist[k] < best:
        best = float(dist[k])
    # Several pairs often share the largest angle (a flat face at each extreme); round-off alone
    # would pick one. Take the smallest row indices among the tied pairs, so the seeds (and the
    # plan) do not change when the part is moved.
    tied = np.flatnonzero(dist <= best + 1e-9)
    if len(tied) == 0:
        return _ordered_pair(reps, first, best_i, best_j)
    at_i = _first_row(first, tied)
    return _ordered_pair(
        reps, first, at_i, _first_row(first, tree.query_ball_point(-reps[at_i], best + 1e-9))
    )


def _first_row(first: np.ndarray, candidates) -> int:
    """The one of ``candidates`` (indices into reps) on the smallest row."""
    candidates = np.asarray(candidates, dtype=np.int64)
    return int(candidates[np.argmin(first[candidates])])


def _ordered_pair(reps: np.ndarray, first: np.ndarray, a: int, b: int) -> tuple[int, int, float]:
    """(smaller row, larger row, angle deg) of the distinct normals a and b (indices into reps)."""
    if first[a] > first[b]:
        a, b = b, a
    return int(first[a]), int(first[b]), float(angle_between_deg(reps[a], reps[b]))


def _antipodal_pair(
    reps: np.ndarray,
    first: np.ndarray,
    bound: float,
    opposed: np.ndarray,
    near: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[int, int, float]:
    """``farthest_normal_pair`` when some of the distinct normals ``reps`` (u, 3) are exactly opposite.

    ``opposed``: indices into reps of normals whose exact negation is among them (their nearest
    -normal is at distance 0); ``first`` (u,): each normal's smallest row. The same tie rule as the
    k-d tree search with the largest angle at 180 deg: the smallest row whose nearest -normal lies
    strictly within ``bound`` and within 1e-9, then its smallest partner within 1e-9. Only the normals
    on rows before the first opposed one can win the tie, so only those are searched. ``near``:
    (rep index a, distance) of every pair of reps with |-reps[a] - reps[b]| <= NEAR_OPPOSITE, which
    decides the same ties without the search (a rep's nearest -normal is within the bound and
    NEAR_OPPOSITE exactly when one of its pairs is).
    """
    at = _first_row(first, opposed)
    if near is not None:
        a_rep, distance = near
        tied = a_rep[(first[a_rep] < first[at]) & (distance < bound) & (distance <= NEAR_OPPOSITE)]
        if len(tied):
            at = _first_row(first, tied)
        return _antipodal_partner(reps, first, at)
    earlier = np.flatnonzero(first < first[at])
    if len(earlier):
        if len(earlier) * len(reps) <= 200_000:  # a small brute force (a few MB)
            diff = -reps[earlier][:, None, :] - reps[None, :, :]
            near = np.sqrt(np.einsum("qpk,qpk->qp", diff, diff).min(axis=1))
        else:
            tree = cKDTree(reps, balanced_tree=False, compact_nodes=False)
            near, _ = tree.query(-reps[earlier], k=1, distance_upper_bound=bound)
        tied = earlier[(near < bound) & (near <= NEAR_OPPOSITE)]
        if len(tied):
            at = _first_row(first, tied)
    return _antipodal_partner(reps, first, at)


def _antipodal_partner(reps: np.ndarray, first: np.ndarray, at: int) -> tuple[int, int, float]:
    """(rows, angle) of rep ``at`` and its opposite rep on the smallest row (within NEAR_OPPOSITE)."""
    diff = -reps[at] - reps
    partners = np.flatnonzero(np.sqrt(np.einsum("pk,pk->p", diff, diff)) <= NEAR_OPPOSITE)
    return _ordered_pair(reps, first, at, _first_row(first, partners))


#: A summed normal shorter than this fraction of the summed area is no direction: the normals cancel
#: (the whole wall of a round hole, a closed tube), so no axis sees the set and none is made up.
DEGENERATE_MEAN = 1e-9


def _axis_of_sum(weighted_sum: np.ndarray, area: float) -> np.ndarray:
    """Unit axis (3,) of an area-weighted normal sum, or zeros when it is degenerate."""
    length = float(np.linalg.norm(weighted_sum))
    return weighted_sum / length if length > DEGENERATE_MEAN * area else np.zeros(3)


def _mean_axis(normals: np.ndarray, areas: np.ndarray) -> np.ndarray:
    """Area-weighted mean unit normal (3,) of (k, 3) normals; zeros when they cancel."""
    return _axis_of_sum(np.sum(normals * areas[:, None], axis=0), float(np.sum(areas)))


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


#: Subsets of at most this fraction of the facets gather their own rows (cheaper than scipy's slicing).
_GATHER_FRACTION = 0.1


def induced_subgraph(adjacency: sparse.csr_matrix, members: np.ndarray) -> sparse.csr_matrix:
    """The graph (k, k) ``adjacency[members][:, members]`` among distinct ``members`` (k,).

    A small subset gathers its members' rows itself (scipy's slicing costs a pass over the whole
    graph); the graph is the same, with float64 weights (csgraph's type, so it is not converted).
    """
    n, k = adjacency.shape[0], len(members)
    if k > _GATHER_FRACTION * n:
        return adjacency[members][:, members].astype(np.float64)
    local = np.full(n, -1, dtype=np.int32)
    local[members] = np.arange(k, dtype=np.int32)
    start = adjacency.indptr[members]
    count = adjacency.indptr[members + 1] - start
    offset = np.cumsum(count) - count
    column = local[adjacency.indices[np.repeat(start - offset, count) + np.arange(int(count.sum()))]]
    keep = column >= 0
    indptr = np.zeros(k + 1, dtype=np.int32)
    np.cumsum(np.bincount(np.repeat(np.arange(k), count)[keep], minlength=k), out=indptr[1:])
    column = column[keep]
    return sparse.csr_matrix((np.ones(len(column)), column, indptr), shape=(k, k))


def _component_with(adjacency: sparse.csr_matrix, members: np.ndarray, seed: int) -> np.ndarray:
    """Facets of ``members`` connected to ``seed`` within the subgraph induced by ``members``.

    If the seed is not a member, the largest connected piece of ``members`` is returned.
    """
    if len(members) == 0:
        return members
    sub = induced_subgraph(adjacency, members)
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
        axis = _mean_axis(mesh.normals[current], mesh.areas[current])
        if not axis.any():
            axis = mesh.normals[seed].copy()
        ok = facets_within_deg(mesh, current, axis, theta_t_deg)
        if connected and ok.all():  # one patch, nothing dropped: the seed's patch is all of it
            return current, axis
        kept = _component_with(mesh.adjacency, current[ok], seed)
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
        sub = induced_subgraph(mesh.adjacency, admissible)
        start = int(np.searchsorted(admissible, seed))
        return csgraph.dijkstra(sub, indices=start, unweighted=True)

    if not rings:  # each seed's region is what it reaches
        reached = []
        for seed, ok in ((seed_i, ok_i), (seed_j, ok_j)):
            admissible = pool[ok]
            sub = induced_subgraph(mesh.adjacency, admissible)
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
    kinds = [np.unique(classes[f]) for f in members]  # each region's distinct normals (class ids)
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
            axis = _axis_of_sum(sums[i] + sums[j], float(areas[i] + areas[j]))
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
        members[keep_id] = np.union1d(members[small], members[big])
        kinds[keep_id] = np.union1d(kinds[small], kinds[big])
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


class _UnmarkedByClass:
    """Per normal class, how many facets are unmarked (``count`` (u,)) and the smallest of them
    (``first`` (u,), m when none), kept up to date as facets are marked: each round then costs the
    classes, not the facets (the farthest pair runs over classes)."""

    def __init__(self, classes: np.ndarray, unmarked: np.ndarray) -> None:
        m = len(classes)
        self._classes, self._unmarked = classes, unmarked  # (the caller's mask, updated in place)
        self._by_class = np.argsort(classes, kind="stable")  # facets of class 0, then 1, ... ascending
        sizes = np.bincount(classes)
        self._start = np.cumsum(sizes) - sizes
        self._size = sizes
        self.count = np.bincount(classes[unmarked], minlength=len(sizes))
        self.first = np.minimum.reduceat(np.where(unmarked[self._by_class], self._by_class, m), self._start)

    def mark(self, facets: np.ndarray) -> None:
        """Facets (k,) just marked (already False in the mask)."""
        marked = np.bincount(self._classes[facets], minlength=len(self.count))
        self.count -= marked
        touched = np.flatnonzero(marked)
        self.first[touched[self.count[touched] == 0]] = len(self._classes)  # none left
        touched = touched[self.count[touched] > 0]
        stale = touched[~self._unmarked[self.first[touched]]]  # their first facet went
        if len(stale) == 0:
            return
        size = self._size[stale]
        rows = np.repeat(self._start[stale] - (np.cumsum(size) - size), size) + np.arange(int(size.sum()))
        members = self._by_class[rows]
        keys = np.where(self._unmarked[members], members, len(self._classes))
        self.first[stale] = np.minimum.reduceat(keys, np.cumsum(size) - size)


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
    near_opposite = near_opposite_pairs(distinct)
    unmarked_of = _UnmarkedByClass(classes, unmarked)
    while unmarked.any():
        pool = np.flatnonzero(unmarked)
        pool_classes = classes[pool]
        if len(pool) == 1:
            i = j = int(pool[0])
            theta = 0.0
        else:  # i, j: facet ids (the classes' first unmarked facets)
            i, j, theta = _farthest_class_pair(
                unmarked_of.count, unmarked_of.first, distinct, mesh.opposite_classes, near_opposite
            )
        if rounds == 0:
            theta_max = theta
        rounds += 1
        candidates: list[tuple[np.ndarray, int, bool]] = []
        if theta < 2.0 * theta_t_deg:
            sub = induced_subgraph(mesh.adjacency, pool)
            n_comp, comp = csgraph.connected_components(sub, directed=False)
            order = np.argsort(comp, kind="stable")
            splits = np.flatnonzero(np.diff(comp[order])) + 1
            for members in np.split(pool[order], splits):
                # Seed: the member whose normal is nearest the patch's mean normal.
                axis = _mean_axis(mesh.normals[members], mesh.areas[members])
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
