"""The farthest pair of facet normals (the region division's step 1) and the area-weighted mean axis.

Split from :mod:`workbench.plan.segment`, which uses them once per round: the pair search runs over
the part's distinct normals (:class:`UnmarkedByClass` keeps, per normal class, the facets not yet in
a region), exactly opposite normals settled without a k-d tree.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from workbench.frames import angle_between_deg, distinct_rows, unit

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
    return farthest_class_pair(counts, first, distinct, opposite, near_opposite)


def farthest_class_pair(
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
    a = int(np.argmin(reps @ mean_axis(reps, weight.astype(float))))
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


def axis_of_sum(weighted_sum: np.ndarray, area: float) -> np.ndarray:
    """Unit axis (3,) of an area-weighted normal sum, or zeros when it is degenerate."""
    length = float(np.linalg.norm(weighted_sum))
    return weighted_sum / length if length > DEGENERATE_MEAN * area else np.zeros(3)


def mean_axis(normals: np.ndarray, areas: np.ndarray) -> np.ndarray:
    """Area-weighted mean unit normal (3,) of (k, 3) normals; zeros when they cancel."""
    return axis_of_sum(np.sum(normals * areas[:, None], axis=0), float(np.sum(areas)))


class UnmarkedByClass:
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


def region_normals(mesh, facets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(the distinct normals of ``facets`` of ``mesh`` (a RefinedMesh) rounded to 1e-9, -0.0 read as 0.0,
    in lexicographic order, unit (d, 3); their areas (d,) mm^2 summed in facet order): the views' grouping's
    ``_unique_normals`` of the facets' normals and areas, bit for bit, rounding only the mesh's distinct
    normals among them (``normal_classes``: rows equal bit for bit round alike)."""
    distinct, classes = mesh.normal_classes
    of_facet = classes[facets]
    present = np.flatnonzero(np.bincount(of_facet, minlength=len(distinct)))
    r = np.round(distinct[present], 9) + 0.0
    order = np.lexsort((r[:, 2], r[:, 1], r[:, 0]))
    ordered = r[order]
    first = np.ones(len(r), dtype=bool)
    first[1:] = np.any(ordered[1:] != ordered[:-1], axis=1)
    group = np.zeros(len(distinct), dtype=np.int64)
    group[present[order]] = np.cumsum(first) - 1
    return unit(ordered[first]), np.bincount(group[of_facet], weights=mesh.areas[facets], minlength=int(first.sum()))
