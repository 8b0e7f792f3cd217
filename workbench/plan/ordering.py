"""Order the layers and pick each one's serpentine variant: a generalised TSP over layer corners.

Each layer is entered at one of its four corners, which fixes its exit (``variant_corners``). The
transit from an exit p to an entry q (``transit_costs``, the length of ``path.transit_polyline``) is

    cost(p, q) = 2 c + up_p + up_q + |high_p - high_q|,

with c the clearance, ``high`` the retract point r (corner + c * axis) raised to the safe height and
``up`` that rise (0 when already above), or ``2 c + |r_p - r_q|`` when the straight move between the
retract points is free of the part (``plan/clearance.py``; no part given: never), or ``|p - q|``
when the two layers share their axis (``SAME_AXIS_DEG``) and the straight move between the
viewpoints is free (no retract and approach: ``pair_transits``). The open tour has free ends. ``transit_costs`` tests every pair it is given; the ``OrderingProblem`` of the heuristic
tests the pairs of each corner with its ``DIRECT_CANDIDATES`` nearest corners (both ways) and
prices the others via the safe height (an upper bound: ``path.build_path`` tests the transits of
the tour it lays, so its lengths are at most the heuristic's). Solvers:

- up to ``EXACT_LIMIT`` layers: Held-Karp dynamic programming over subsets, corner as state (exact);
- beyond: ``heuristic_order``, near-linear in the number of layers n:
  1. construction: nearest neighbour over the corners (candidates by a k-d tree of ``high``); from
     ``CURVE_FROM`` layers a Hilbert curve through the layers' centres (numpy, no Python loop);
  2. Viterbi: the exact best variants for that order (O(16 n));
  3. local search with neighbour lists (``ordering_search.NEIGHBOURS`` nearest layers) and
     don't-look bits: 2-opt (a segment reversal swaps each reversed layer's entry and exit, so the
     variants stay valid) and Or-opt (a run of 1-2 layers moved next to a neighbour, either way
     round; a single layer also tries its other pairing of corners), until no move improves or
     the work budget (moves evaluated, so the result stays deterministic) is spent; from
     ``ordering_search.LEAN_FROM`` layers a leaner search (0.3 % longer tours, a third less time);
  4. Viterbi again; 3-4 repeat (``ROUNDS`` at most) while they gain, a later local search
     starting from the layers whose variant Viterbi changed.
  Below ``START_WORK`` / 2 layers, 1-4 run from several start layers and the shortest is kept.
  Measured (bench/ordering.py): 5,000 layers in about 0.6 s; a few % of OR-Tools' routing solver.
  ``heuristic_steps`` returns the tour after each step, so every step can be shown to earn its place.
- ``order_layers(..., polished=True)`` (the ``views`` planner's kept path, up to
  ``ordering_search.POLISH_LIMIT`` layers): the heuristic's tour then improved by the best of all
  2-opt and Or-opt moves, each with its best variants, while one gains (``ordering_search.polish``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.spatial import cKDTree

from workbench.plan.clearance import TURN_BLOCKED, PartClearance
from workbench.plan.ordering_search import (
    CORNER_CANDIDATES,
    corner_candidates,
    curve_order,
    local_search,
    nearest_neighbour,
    neighbour_lists,
    polish,
)

EXACT_LIMIT = 8
#: Most entries of the transit matrix an instance with straight transits forms (4n + 1 <= 2049
#: corners, 34 MB); beyond, those are looked up by key.
MATRIX_LIMIT = 2049**2
#: Rounds of local search + Viterbi while they gain.
ROUNDS = 2
#: Small instances run the heuristic from several start layers: at most MAX_STARTS, START_WORK // n.
MAX_STARTS = 8
START_WORK = 400
#: From this many layers on the construction follows a Hilbert curve (``curve_order``, numpy) instead
#: of the nearest neighbour (a Python loop over the corners): its tour starts about 2 % longer and
#: ends as short after the local search (5,000 random layers), in a tenth of the time.
CURVE_FROM = 2000
#: Nearest corners each corner keeps there (for the neighbour lists only; as short tours as with
#: ``CORNER_CANDIDATES``, 5,000 random layers, in less time).
CURVE_CANDIDATES = 10
#: Nearest corners whose straight transits each corner's are tested to, up to ``DIRECT_WIDE_LIMIT``
#: layers (beyond, ``CORNER_CANDIDATES``): a one-line layer's four corners are two points, so 16
#: corners reach about 4 layers only, and the heuristic priced the transits to the next ones via the
#: safe height (plate_holes.STL: a 2.5 % longer tour; a test of four times the pairs).
DIRECT_CANDIDATES = 64
DIRECT_WIDE_LIMIT = 500
_EPS = 1e-9


def variant_corners(n_lines: int) -> np.ndarray:
    """(4, 2) (entry corner, exit corner) of the four serpentine variants of an n-line layer.

    Corners: 0 = start of line 0, 1 = end of line 0, 2 = start of line n-1, 3 = end of line n-1.
    Variant v: bit 1 = lines in reverse order, bit 0 = first line run backwards.
    """
    last_same = (n_lines - 1) % 2 == 0  # the last line runs the same way as the first
    table = []
    for v in range(4):
        reverse, backwards = bool(v & 2), bool(v & 1)
        first_start, first_end, last_start, last_end = (2, 3, 0, 1) if reverse else (0, 1, 2, 3)
        entry = first_end if backwards else first_start
        last_runs_forward = last_same != backwards
        exit_ = last_end if last_runs_forward else last_start
        table.append((entry, exit_))
    return np.array(table, dtype=np.int64)


#: Consecutive layers whose axes differ by at most this (deg) run straight from one's last viewpoint
#: to the next one's first, without retract and approach, where that segment is free of the part.
SAME_AXIS_DEG = 10.0
#: Consecutive layers whose axes differ by more, up to this (deg), also run straight between the
#: viewpoints where the obstacle knows the scanner's body (``PartClearance.body``) and the move keeps
#: it the clearance from the part (``PartClearance.turn_free``): turning on the way (SKIP), or in
#: place at the exit (TURN_AT_EXIT) or at the entry (TURN_AT_ENTRY), the move itself without turning.
TURN_SKIP_DEG = 90.0
#: How a transit runs (``pair_transits``): straight between the viewpoints (SKIP; TURN_AT_EXIT and
#: TURN_AT_ENTRY turn the scanner in place first or last), straight between the retract points
#: (DIRECT), via the safe height (LIFT).
SKIP, DIRECT, LIFT, TURN_AT_EXIT, TURN_AT_ENTRY = 0, 1, 2, 3, 4
#: The kinds of transit that run straight between the viewpoints (no retract and approach).
STRAIGHT = (SKIP, TURN_AT_EXIT, TURN_AT_ENTRY)


def pair_transits(
    a: np.ndarray,
    axis_a: np.ndarray,
    b: np.ndarray,
    axis_b: np.ndarray,
    clearance_mm: float,
    safe_z_mm: float,
    obstacle: PartClearance | None = None,
    skip: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """(length (m,) mm, how (m,) in SKIP/DIRECT/LIFT) of the transits from exit viewpoints a (m, 3)
    to entry viewpoints b (m, 3) mm, axes axis_a, axis_b (m, 3) or (3,), retract and approach included.

    SKIP: |a - b| (same axis, the segment a -> b free of the part); DIRECT: 2 c + |r_a - r_b| between
    the retract points r = viewpoint + c * axis (both above the safe height, or the segment free);
    LIFT: 2 c + the rises to the safe height + the crossing there. ``obstacle``: the part's
    ``clearance.PartClearance`` (None: no segment is tested, so no SKIP and DIRECT only above);
    ``skip``: False keeps every retract and approach (no SKIP).
    """
    a = np.asarray(a, dtype=float).reshape(-1, 3)
    b = np.asarray(b, dtype=float).reshape(-1, 3)
    axis_a = np.broadcast_to(np.asarray(axis_a, dtype=float), a.shape)
    axis_b = np.broadcast_to(np.asarray(axis_b, dtype=float), b.shape)
    c = float(clearance_mm)
    r_a, r_b = a + c * axis_a, b + c * axis_b
    high_a, high_b = r_a.copy(), r_b.copy()
    high_a[:, 2] = np.maximum(r_a[:, 2], safe_z_mm)
    high_b[:, 2] = np.maximum(r_b[:, 2], safe_z_mm)
    length = 2.0 * c + (high_a[:, 2] - r_a[:, 2]) + (high_b[:, 2] - r_b[:, 2])
    length += np.linalg.norm(high_a - high_b, axis=1)
    how = np.full(len(a), LIFT, dtype=np.int64)
    how[(r_a[:, 2] >= safe_z_mm) & (r_b[:, 2] >= safe_z_mm)] = DIRECT  # (the lifted length is the direct one)
    if obstacle is None or not len(a):
        return length, how
    ask = np.flatnonzero(how == LIFT)
    if len(ask):
        ask = ask[obstacle.free(r_a[ask], r_b[ask])]
        how[ask] = DIRECT
        length[ask] = 2.0 * c + np.linalg.norm(r_a[ask] - r_b[ask], axis=1)
    cos_ab = (axis_a * axis_b).sum(axis=1)
    same = np.flatnonzero(cos_ab >= np.cos(np.radians(SAME_AXIS_DEG)))
    if skip and len(same):
        same = same[obstacle.free(a[same], b[same])]
        how[same] = SKIP
        length[same] = np.linalg.norm(a[same] - b[same], axis=1)
    if skip and getattr(obstacle, "body", ()):
        turn = np.flatnonzero((how != SKIP) & (cos_ab >= np.cos(np.radians(TURN_SKIP_DEG))))
        straight = np.linalg.norm(a[turn] - b[turn], axis=1)
        turn, straight = turn[straight < length[turn]], straight[straight < length[turn]]  # (only where shorter)
        way = obstacle.turn_free(a[turn], axis_a[turn], b[turn], axis_b[turn])
        ok = way != TURN_BLOCKED
        how[turn[ok]] = np.array([SKIP, TURN_AT_EXIT, TURN_AT_ENTRY])[way[ok]]
        length[turn[ok]] = straight[ok]
    return length, how


def transit_costs(
    a: np.ndarray,
    axis_a: np.ndarray,
    b: np.ndarray,
    axis_b: np.ndarray,
    clearance_mm: float,
    safe_z_mm: float,
    obstacle: PartClearance | None = None,
) -> np.ndarray:
    """Transit lengths (n, k) from every point a (n, 3) to every b (k, 3), as ``path.build_path`` lays
    them (``pair_transits``); axes (n, 3) / (k, 3) or (3,)."""
    a = np.asarray(a, dtype=float).reshape(-1, 3)
    b = np.asarray(b, dtype=float).reshape(-1, 3)
    axis_a = np.broadcast_to(np.asarray(axis_a, dtype=float), a.shape)
    axis_b = np.broadcast_to(np.asarray(axis_b, dtype=float), b.shape)
    if obstacle is None:  # every transit via the safe height (or direct above it): the same sums, broadcast
        c = float(clearance_mm)
        r_a, r_b = a + c * axis_a, b + c * axis_b
        high_a, high_b = r_a.copy(), r_b.copy()
        high_a[:, 2] = np.maximum(r_a[:, 2], safe_z_mm)
        high_b[:, 2] = np.maximum(r_b[:, 2], safe_z_mm)
        up_a, up_b = high_a[:, 2] - r_a[:, 2], high_b[:, 2] - r_b[:, 2]
        out = np.empty((len(a), len(b)))
        rows = max(1, 2**20 // max(len(b), 1))  # blocks of rows of bounded memory
        for s in range(0, len(a), rows):
            block = (2.0 * c + up_a[s : s + rows, None]) + up_b[None, :]
            block += np.linalg.norm(high_a[s : s + rows, None, :] - high_b[None, :, :], axis=2)
            out[s : s + rows] = block
        return out
    i, j = np.divmod(np.arange(len(a) * len(b)), len(b))
    length, _ = pair_transits(a[i], axis_a[i], b[j], axis_b[j], clearance_mm, safe_z_mm, obstacle)
    return length.reshape(len(a), len(b))


@dataclass(frozen=True)
class OrderingProblem:
    """The ordering instance without an n x n matrix: 4 corner points per layer.

    high: (4n, 3) mm retract points raised to the safe height; up: (4n,) mm rise to it;
    entry, exit_: (n, 4) corner point ids (4 * layer + corner) of each variant; reverse: (n, 4) the
    variant with entry and exit swapped; base_mm: 2 x clearance. Point ids index high and up.
    direct_keys: (S,) sorted ``p * (4n + 1) + q`` of the (exit p, entry q) pairs that go straight
    (``pair_transits``: SKIP, or DIRECT where the way via the safe height rises); direct_mm: (S,)
    their transit. Empty without a part.
    """

    high: np.ndarray
    up: np.ndarray
    entry: np.ndarray
    exit_: np.ndarray
    reverse: np.ndarray
    base_mm: float
    direct_keys: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    direct_mm: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def n(self) -> int:
        """Number of layers n."""
        return len(self.entry)

    @cached_property
    def point_lists(self) -> tuple[list[tuple[float, float, float]], list[float]]:
        """``high`` as tuples and ``up`` as floats, with a last dummy point (for scalar arithmetic)."""
        return [tuple(h) for h in self.high.tolist()] + [(0.0, 0.0, 0.0)], self.up.tolist() + [0.0]

    @cached_property
    def direct_lookup(self) -> dict[int, float]:
        """``direct_keys`` -> ``direct_mm`` as a dict (scalar look-ups)."""
        return dict(zip(self.direct_keys.tolist(), self.direct_mm.tolist(), strict=True))

    def direct_index(self, p: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(found, index into direct_mm) of the pairs p -> q (broadcast); index valid where found."""
        key = np.asarray(p, dtype=np.int64) * (4 * self.n + 1) + np.asarray(q, dtype=np.int64)
        at = np.minimum(np.searchsorted(self.direct_keys, key), len(self.direct_keys) - 1)
        return self.direct_keys[at] == key, at

    @cached_property
    def transit_matrix(self) -> np.ndarray | None:
        """(4n + 1, 4n + 1) transit (mm) between point ids, the last a dummy (0 to and from it), when
        some transits go straight and it holds at most ``MATRIX_LIMIT`` entries (else None)."""
        stride = 4 * self.n + 1
        if not len(self.direct_keys) or stride**2 > MATRIX_LIMIT:
            return None
        high = np.vstack([self.high, np.zeros((1, 3))])
        up = np.append(self.up + self.base_mm / 2.0, -np.inf)
        m = up[:, None] + up[None, :] + np.linalg.norm(high[:, None, :] - high[None, :, :], axis=2)
        np.maximum(m, 0.0, out=m)
        m[self.direct_keys // stride, self.direct_keys % stride] = self.direct_mm
        m.setflags(write=False)
        return m

    def cost(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Transit (mm) from exit points p to entry points q, elementwise (broadcast)."""
        if self.transit_matrix is not None:
            return self.transit_matrix[p, q]
        lifted = self.base_mm + self.up[p] + self.up[q] + np.linalg.norm(self.high[p] - self.high[q], axis=-1)
        if not len(self.direct_keys):
            return lifted
        found, at = self.direct_index(p, q)
        return np.where(found, self.direct_mm[at], lifted)

    def tour_cost(self, order: np.ndarray, variants: np.ndarray) -> float:
        """Summed transit (mm) of the open tour visiting ``order`` with ``variants``."""
        order, variants = np.asarray(order), np.asarray(variants)
        if len(order) < 2:
            return 0.0
        x = self.exit_[order[:-1], variants[:-1]]
        e = self.entry[order[1:], variants[1:]]
        return float(self.cost(x, e).sum())


def _direct_pairs(
    corners: np.ndarray, axes: np.ndarray, high: np.ndarray, clearance_mm: float, safe_z_mm: float,
    obstacle: PartClearance,
) -> tuple[np.ndarray, np.ndarray]:
    """(keys, mm) of the pairs among each corner and its nearest corners (both ways, other layers)
    whose transit is shorter than via the safe height (``pair_transits``: straight; see
    ``OrderingProblem``). corners, axes: (4n, 3) viewpoints and their layers' axes."""
    m = len(corners)
    k = min((DIRECT_CANDIDATES if m <= 4 * DIRECT_WIDE_LIMIT else CORNER_CANDIDATES) + 1, m)
    _, hit = cKDTree(high).query(high, k=k)
    hit = np.asarray(hit).reshape(m, -1)
    p = np.repeat(np.arange(m), hit.shape[1])
    q = hit.ravel()
    p, q = np.concatenate([p, q]), np.concatenate([q, p])
    keys = np.unique(p * (m + 1) + q)
    keys = keys[keys // (m + 1) // 4 != keys % (m + 1) // 4]
    p, q = keys // (m + 1), keys % (m + 1)
    # Each distinct (point, axis) pair tested once: a one-line layer's corners are two points twice.
    _, point = np.unique(np.hstack([corners, axes]), axis=0, return_inverse=True)
    pairs, pair = np.unique(point.ravel()[p] * m + point.ravel()[q], return_inverse=True)
    one = np.zeros(len(pairs), dtype=np.int64)
    one[pair.ravel()] = np.arange(len(p))  # (an occurrence of each: the same points and axes)
    a, b = p[one], q[one]
    length, how = pair_transits(corners[a], axes[a], corners[b], axes[b], clearance_mm, safe_z_mm, obstacle)
    length, how = length[pair.ravel()], how[pair.ravel()]
    shorter = np.isin(how, STRAIGHT)
    shorter |= (how == DIRECT) & ((high[p, 2] > corners[p, 2] + clearance_mm * axes[p, 2])
                                  | (high[q, 2] > corners[q, 2] + clearance_mm * axes[q, 2]))  # fmt: skip
    return keys[shorter], length[shorter]


def ordering_problem(
    corners: np.ndarray,
    axes: np.ndarray,
    n_lines: np.ndarray,
    clearance_mm: float,
    safe_z_mm: float,
    obstacle: PartClearance | None = None,
) -> OrderingProblem:
    """The instance for layers with corners (n, 4, 3) mm, axes (n, 3) and line counts (n,);
    ``obstacle``: the part (direct transits where free), None: every transit via the safe height."""
    n = len(corners)
    retract = corners.reshape(-1, 3) + clearance_mm * np.repeat(
        np.asarray(axes, dtype=float).reshape(-1, 3), 4, axis=0
    )
    up = np.maximum(safe_z_mm - retract[:, 2], 0.0)
    high = retract.copy()
    high[:, 2] = np.maximum(retract[:, 2], safe_z_mm)
    tables = {int(k): variant_corners(int(k)) for k in np.unique(n_lines)}
    table = np.stack([tables[int(k)] for k in n_lines]) if n else np.zeros((0, 4, 2), dtype=np.int64)
    entry = table[:, :, 0] + 4 * np.arange(n)[:, None]
    exit_ = table[:, :, 1] + 4 * np.arange(n)[:, None]
    # reverse[l, v] = w with entry[l, w] == exit_[l, v] (and then exit_[l, w] == entry[l, v])
    match = (table[:, None, :, 0] == table[:, :, None, 1]) & (table[:, None, :, 1] == table[:, :, None, 0])
    reverse = np.argmax(match, axis=2)
    keys, direct = np.zeros(0, dtype=np.int64), np.zeros(0)
    if obstacle is not None and n > 1:
        point_axes = np.repeat(np.asarray(axes, dtype=float).reshape(-1, 3), 4, axis=0)
        keys, direct = _direct_pairs(corners.reshape(-1, 3), point_axes, high, clearance_mm, safe_z_mm, obstacle)
    for a in (high, up, entry, exit_, reverse, keys, direct):
        a.setflags(write=False)
    return OrderingProblem(
        high=high, up=up, entry=entry, exit_=exit_, reverse=reverse, base_mm=2.0 * clearance_mm,
        direct_keys=keys, direct_mm=direct,
    )


# -------------------------------------------------------------------------------------- exact


def _held_karp(cost: np.ndarray, entry: np.ndarray, exit_: np.ndarray) -> tuple[list[int], list[int]]:
    """Exact open tour over n layers x 4 variants. cost: (4n, 4n) corner-to-corner transit."""
    n = len(entry)
    full = 1 << n
    inf = np.inf
    # trans[p, v, q, w]: exit of (p, v) to entry of (q, w)
    trans = cost[exit_[:, :, None, None], entry[None, None, :, :]]
    dp = np.full((full, n, 4), inf)
    back = np.full((full, n, 4, 2), -1, dtype=np.int64)
    for p in range(n):
        dp[1 << p, p, :] = 0.0
    for mask in range(1, full):
        members = [p for p in range(n) if mask >> p & 1]
        if len(members) < 2:
            continue
        for q in members:
            prev = mask ^ (1 << q)
            prev_members = [p for p in range(n) if prev >> p & 1]
            cand = dp[prev, prev_members, :][:, :, None] + trans[prev_members, :, q, :]  # (k, 4, 4)
            flat = cand.reshape(-1, 4)
            best = np.argmin(flat, axis=0)
            dp[mask, q, :] = flat[best, np.arange(4)]
            back[mask, q, :, 0] = np.array(prev_members)[best // 4]
            back[mask, q, :, 1] = best % 4
    last = dp[full - 1].reshape(-1)
    k = int(np.argmin(last))
    p, v = divmod(k, 4)
    order, variants, mask = [], [], full - 1
    while p >= 0:
        order.append(p)
        variants.append(v)
        pp, vv = back[mask, p, v]
        mask ^= 1 << p
        p, v = int(pp), int(vv)
    return order[::-1], variants[::-1]


def held_karp(problem: OrderingProblem) -> tuple[list[int], list[int]]:
    """Exact (order, variants) by Held-Karp; O(2^n n^2) time and memory: small n only."""
    if problem.n > 16:
        raise ValueError(f"Held-Karp over {problem.n} layers would not finish; use heuristic_order")
    pts = np.arange(4 * problem.n)
    cost = problem.cost(pts[:, None], pts[None, :])
    return _held_karp(cost, problem.entry, problem.exit_)


def viterbi(problem: OrderingProblem, order: np.ndarray) -> np.ndarray:
    """The best variant (n,) of each layer for a fixed ``order`` (exact dynamic programming)."""
    order = np.asarray(order)
    if len(order) < 2:
        return np.zeros(len(order), dtype=np.int64)
    x = problem.exit_[order[:-1]]  # (n-1, 4)
    e = problem.entry[order[1:]]
    step_cost = problem.cost(x[:, :, None], e[:, None, :])  # (n-1, 4, 4) all steps at once
    # The recursion is sequential and has 4 states: plain floats beat numpy calls per step.
    # acc[w]: cheapest tour so far ending in variant w; back[t][w]: its previous variant (first minimum).
    # (Written out over the 4 x 4 states: the same sums and comparisons as the loops, in that order.)
    a0 = a1 = a2 = a3 = 0.0
    back = []
    for r0, r1, r2, r3 in step_cost.tolist():
        prev = []
        out = []
        for w in range(4):
            best, p = a0 + r0[w], 0
            value = a1 + r1[w]
            if value < best:
                best, p = value, 1
            value = a2 + r2[w]
            if value < best:
                best, p = value, 2
            value = a3 + r3[w]
            if value < best:
                best, p = value, 3
            out.append(best)
            prev.append(p)
        a0, a1, a2, a3 = out
        back.append(prev)
    acc = [a0, a1, a2, a3]
    variants = [min(range(4), key=acc.__getitem__)]
    for t in range(len(order) - 2, -1, -1):
        variants.append(back[t][variants[-1]])
    return np.array(variants[::-1], dtype=np.int64)


# ---------------------------------------------------------------------------------- heuristic


def _chain(
    problem: OrderingProblem,
    start: int,
    candidates: np.ndarray,
    nbrs: np.ndarray,
    max_evaluations: int | None,
) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """The steps from the nearest-neighbour tour that starts at layer ``start``."""
    if problem.n >= CURVE_FROM:
        order = curve_order(problem)
        steps = [("hilbert curve", order, np.zeros(problem.n, dtype=np.int64))]
    else:
        order, variants = nearest_neighbour(problem, start=start, candidates=candidates)
        steps = [("nearest neighbour", order, variants)]
    variants = viterbi(problem, order)
    steps.append(("viterbi", order, variants))
    best = problem.tour_cost(order, variants)
    look = None  # the first local search looks at every layer, later ones where Viterbi changed a variant
    for _ in range(ROUNDS):
        order, variants = local_search(problem, order, variants, nbrs, max_evaluations, start=look)
        steps.append(("2-opt + or-opt", order, variants))
        new_variants = viterbi(problem, order)
        steps.append(("viterbi", order, new_variants))
        changed = np.flatnonzero(new_variants != variants)
        variants = new_variants
        cost = problem.tour_cost(order, variants)
        if cost > best - _EPS or len(changed) == 0:
            break
        best = cost
        look = np.zeros(problem.n, dtype=bool)
        near = np.clip(np.concatenate([changed - 1, changed, changed + 1]), 0, problem.n - 1)
        look[order[near]] = True
    return steps


def heuristic_steps(
    problem: OrderingProblem, max_evaluations: int | None = None
) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(step name, order, variants) after each step of the heuristic, the last being its result.

    Small instances run the chain from ``min(MAX_STARTS, START_WORK // n)`` start layers spread over
    the layer ids (the first is layer 0) and keep the shortest; its steps are returned.
    """
    many = problem.n >= CURVE_FROM  # (no nearest neighbour: the candidates only make the neighbour lists)
    # Up to DIRECT_WIDE_LIMIT layers the nearest corners the straight transits were tested to (the
    # cheap moves the construction and the local search may take; plate_holes: 6.2 -> 1.3 % from OR-Tools).
    wide = problem.n <= DIRECT_WIDE_LIMIT
    candidates = corner_candidates(problem, CURVE_CANDIDATES if many else DIRECT_CANDIDATES if wide else CORNER_CANDIDATES)
    nbrs = neighbour_lists(problem, candidates=candidates)
    n_starts = max(1, min(MAX_STARTS, START_WORK // max(problem.n, 1)))
    starts = np.unique(np.linspace(0, problem.n - 1, n_starts).astype(np.int64))
    chains = [_chain(problem, int(s), candidates, nbrs, max_evaluations) for s in starts]
    costs = [problem.tour_cost(*chain[-1][1:]) for chain in chains]
    return chains[int(np.argmin(costs))]


def heuristic_order(
    problem: OrderingProblem, max_evaluations: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(order, variants) by construction + local search + Viterbi (see the module docstring)."""
    _, order, variants = heuristic_steps(problem, max_evaluations)[-1]
    return order, variants


def order_layers(
    corners: np.ndarray,
    axes: np.ndarray,
    n_lines: np.ndarray,
    clearance_mm: float,
    safe_z_mm: float,
    obstacle: PartClearance | None = None,
    polished: bool = False,
) -> tuple[list[int], list[int]]:
    """Order layers and pick variants. corners: (n, 4, 3); axes: (n, 3); obstacle: the part (direct
    transits where free; None: none); ``polished``: the heuristic's tour then ``ordering_search.polish``ed.
    Returns (order, variants)."""
    n = len(corners)
    if n == 1:
        return [0], [0]
    if n <= EXACT_LIMIT:
        points = corners.reshape(-1, 3)
        point_axes = np.repeat(axes, 4, axis=0)
        # The moves between two layers only (the tour makes none within one): transit_costs' entries.
        ids = np.arange(4 * n)
        i, j = np.nonzero(ids[:, None] // 4 != ids[None, :] // 4)
        cost = np.full((4 * n, 4 * n), np.inf)
        cost[i, j], _ = pair_transits(
            points[i], point_axes[i], points[j], point_axes[j], clearance_mm, safe_z_mm, obstacle
        )
        table = np.stack([variant_corners(int(k)) for k in n_lines])  # (n, 4, 2)
        entry = table[:, :, 0] + 4 * np.arange(n)[:, None]
        exit_ = table[:, :, 1] + 4 * np.arange(n)[:, None]
        return _held_karp(cost, entry, exit_)
    problem = ordering_problem(corners, axes, n_lines, clearance_mm, safe_z_mm, obstacle)
    order, variants = heuristic_order(problem)
    if polished:
        order, variants = polish(problem, order, variants, viterbi)
    return [int(k) for k in order], [int(v) for v in variants]
