"""The heuristic of the layer ordering: nearest-neighbour construction and local search.

Both work on an ``OrderingProblem`` (``plan/ordering.py``) without forming an n x n matrix:

- ``curve_order``: the layers along a Hilbert curve (the construction for many layers);
- ``nearest_neighbour``: from layer 0 always to the cheapest entry corner left among the nearest
  (each corner's ``CORNER_CANDIDATES`` nearest by one k-d tree query for all; a tree over the
  corners left when those are used up, rebuilt as half of it is used): O(n log n). Exactly greedy
  when no transit rises; with rises, greedy among the nearest in distance.
- ``local_search``: 2-opt and Or-opt over neighbour lists with don't-look bits, in rounds. A round
  evaluates the moves of every layer whose bit is clear at once (numpy) and keeps each layer's best;
  those are applied best first, each re-checked on the current tour (exact gain > 1e-9 mm) just
  before, so the tour only gets shorter. 2-opt reverses a run (each reversed layer swaps entry and
  exit, so its variant stays valid); Or-opt carries a run of 1-2 layers next to a neighbour, either
  way round, and a single layer tries all four variants (its other pairing of corners too).
  The tour is kept as arrays of the entry and exit point of each position (a reversal swaps and
  mirrors two slices; the variants are read back from the entry points at the end).
  The work (moves evaluated) is bounded by ``WORK_PER_LAYER`` per layer: deterministic and linear.

Transits that go straight (the problem's ``direct_keys``, pairs of nearby corners free of the part)
are priced as such in both, by a sorted-key look-up (numpy) or a dict (scalar).
"""

from __future__ import annotations

import functools
import math
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial import cKDTree

if TYPE_CHECKING:
    from collections.abc import Callable

    from workbench.plan.ordering import OrderingProblem

#: Layers in each layer's neighbour list (nearest by corner distance).
NEIGHBOURS = 8
#: Nearest corners each corner keeps (candidates of the construction and of the neighbour lists).
CORNER_CANDIDATES = 16
#: Longest run of layers an Or-opt move carries (3 gains 0.2 % on 5,000 layers for 40 % more time).
OR_OPT_MAX = 2
#: Local-search work budget: moves evaluated per layer (keeps the worst case linear and deterministic).
WORK_PER_LAYER = 3000
_EPS = 1e-9
#: From this many layers on the local search is lean: a move whose layer or partner already took part
#: in a move this round is not re-checked but looked at again next round (most such re-checks fail),
#: and Or-opt tries the gaps after each neighbour only (not also before it: a third fewer moves
#: evaluated). 5,000 random layers: about a third less time for 0.3 % longer tours. Below, every
#: move is re-checked and both gaps are tried.
LEAN_FROM = 1000
#: Float32 ranking noise (mm) below which a batch-evaluated gain is not worth re-checking.
_RANK_EPS = 1e-3
#: Move codes: 2-opt joining exits, 2-opt joining entries, Or-opt.
_JOIN_EXITS, _JOIN_ENTRIES, _CARRY = 0, 1, 2
#: Gap partners that are not layers: the front of the tour and its end.
_FRONT, _BACK = -1, -2


def transit_matrix32(problem: OrderingProblem) -> np.ndarray | None:
    """``problem.transit_matrix`` in float32 (as ``_Tour.cost`` ranks moves), cached; None without it."""
    cached = problem.__dict__.get("_transit_matrix32")
    if cached is None and problem.transit_matrix is not None:
        cached = problem.transit_matrix.astype(np.float32)
        problem.__dict__["_transit_matrix32"] = cached  # (a frozen dataclass: as functools.cached_property does)
    return cached


def corner_candidates(problem: OrderingProblem, k: int = CORNER_CANDIDATES) -> np.ndarray:
    """(4n, k) nearest other corner points of every corner point (by ``high`` distance, k-d tree)."""
    k = min(k + 1, len(problem.high))
    _, hit = cKDTree(problem.high).query(problem.high, k=k)
    return np.asarray(hit).reshape(len(problem.high), -1)[:, 1:]


def nearest_neighbour(
    problem: OrderingProblem, start: int = 0, candidates: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Greedy tour from layer ``start`` (variant 0): always the cheapest next entry corner."""
    n = problem.n
    cand = (corner_candidates(problem) if candidates is None else candidates).tolist()
    high, up = problem.high, problem.up
    high_l, up_l = problem.point_lists
    variant_of_entry = np.empty(4 * n, dtype=np.int64)
    variant_of_entry[problem.entry.ravel()] = np.tile(np.arange(4), n)
    variant_of_entry = variant_of_entry.tolist()
    exit_l = problem.exit_.tolist()
    alive = [True] * (4 * n)
    alive_np = np.ones(4 * n, dtype=bool)
    ids = np.arange(4 * n)
    tree, used_in_tree = None, 0
    order, variants = [start], [0]
    for c in range(4 * start, 4 * start + 4):
        alive[c] = False
    alive_np[4 * start : 4 * start + 4] = False
    current = exit_l[start][0]
    dist = math.dist
    direct = problem.direct_lookup  # the free pairs go straight (their cost less base and this rise)
    stride = 4 * n + 1
    for _ in range(1, n):
        here = high_l[current]
        best, best_q = math.inf, -1
        row = current * stride
        below = problem.base_mm + up_l[current]
        if direct:
            for q in cand[current]:
                if alive[q]:
                    d = direct.get(row + q)
                    d = dist(here, high_l[q]) + up_l[q] if d is None else d - below
                    if d < best:
                        best, best_q = d, q
        else:  # (no straight transits: the loop as fast as it goes)
            for q in cand[current]:
                if alive[q]:
                    d = dist(here, high_l[q]) + up_l[q]
                    if d < best:
                        best, best_q = d, q
        if best_q < 0:  # every nearby corner is used: ask a tree over the corners left
            if tree is None or used_in_tree * 2 > len(ids):
                ids = np.flatnonzero(alive_np)
                tree, used_in_tree = cKDTree(high[ids]), 0
            k = 8
            while True:
                k = min(k, len(ids))
                d, hit = tree.query(high[current], k=k)
                hit = ids[np.atleast_1d(hit)]
                ok = alive_np[hit]
                if ok.any() or k == len(ids):
                    break
                k *= 4
            score = np.atleast_1d(d)[ok] + up[hit[ok]]
            best_q = int(hit[ok][np.argmin(score)])
        layer = best_q // 4
        v = variant_of_entry[best_q]
        order.append(layer)
        variants.append(v)
        for c in range(4 * layer, 4 * layer + 4):
            alive[c] = False
        alive_np[4 * layer : 4 * layer + 4] = False
        used_in_tree += 4
        current = exit_l[layer][v]
    return np.array(order, dtype=np.int64), np.array(variants, dtype=np.int64)


def hilbert_keys(xy: np.ndarray, bits: int = 16) -> np.ndarray:
    """(m,) position of each point xy (m, 2) along a Hilbert curve over their bounding square."""
    lo = xy.min(axis=0)
    span = max(float((xy.max(axis=0) - lo).max()), 1e-9)
    cell = np.rint((xy - lo) / span * (2**bits - 1)).astype(np.int64)
    x, y = cell[:, 0].copy(), cell[:, 1].copy()
    key = np.zeros(len(xy), dtype=np.int64)
    s = 2 ** (bits - 1)
    while s > 0:  # one quadrant digit per level, the sub-square turned as the curve enters it
        rx, ry = (x & s) > 0, (y & s) > 0
        key += s * s * ((3 * rx) ^ ry)
        turn = ~ry
        flip = turn & rx
        x = np.where(flip, s - 1 - x, x)
        y = np.where(flip, s - 1 - y, y)
        x, y = np.where(turn, y, x), np.where(turn, x, y)
        s //= 2
    return key


def curve_order(problem: OrderingProblem) -> np.ndarray:
    """(n,) the layers along a Hilbert curve through their centres (mean of the raised corners
    ``high``) in the plane of their two principal directions: O(n log n), all numpy."""
    centres = problem.high.reshape(problem.n, 4, 3).mean(axis=1)
    centred = centres - centres.mean(axis=0)
    _, _, directions = np.linalg.svd(centred.T @ centred)
    return np.argsort(hilbert_keys(centred @ directions[:2].T), kind="stable")


def neighbour_lists(
    problem: OrderingProblem, k: int = NEIGHBOURS, candidates: np.ndarray | None = None
) -> np.ndarray:
    """(n, min(k, n-1)) nearest other layers of each layer by its closest corner pair.

    From each corner's nearest corners; a layer with fewer distinct candidates is padded with
    itself (a partner that gives no move).
    """
    n = problem.n
    k = min(k, n - 1)
    cand = corner_candidates(problem) if candidates is None else candidates
    m = 4 * cand.shape[1]
    layer = (cand // 4).reshape(n, m)  # per layer: its corners' candidates, each corner's by distance
    rows = np.arange(n)[:, None]
    dist = np.linalg.norm(
        problem.high[cand].reshape(n, m, 3)
        - np.repeat(problem.high.reshape(n, 4, 1, 3), cand.shape[1], axis=2).reshape(n, m, 3),
        axis=2,
    )
    by_dist = np.argsort(dist, axis=1, kind="stable")
    layer = layer[rows, by_dist]
    # group each row by layer keeping distance order: the first of a group is that layer's nearest corner
    grouped = np.argsort(layer * m + np.arange(m)[None, :], axis=1, kind="stable")
    glayer = layer[rows, grouped]
    first = np.ones_like(glayer, dtype=bool)
    first[:, 1:] = glayer[:, 1:] != glayer[:, :-1]
    first &= glayer != rows
    rank = np.sort(np.where(first, grouped, m), axis=1)[:, :k]
    own = np.broadcast_to(rows, (n, k))
    return np.where(rank < m, layer[rows, np.minimum(rank, m - 1)], own)


class _Tour:
    """An open tour under local search: order, variants, positions and padded entry/exit point ids.

    ``ent[t + 1]``, ``ext[t + 1]`` are the entry/exit points of position t; index 0 and n + 1 hold
    the dummy point (id 4n), whose every transit costs 0 (the free ends).
    """

    def __init__(self, problem: OrderingProblem, order: np.ndarray, variants: np.ndarray) -> None:
        self.p = problem
        n = problem.n
        self.n = n
        self.dummy = 4 * n
        self.base = problem.base_mm
        self.high_l, self.up_l = problem.point_lists
        # the batch evaluation only ranks moves (each is re-checked exactly before it is applied):
        # float32, and the dummy rises by -inf so that max(cost, 0) makes its every transit 0
        self.high32 = np.vstack([problem.high, np.zeros((1, 3))]).astype(np.float32)
        self.xyz32 = [np.ascontiguousarray(self.high32[:, k]) for k in range(3)]
        self.up32 = np.append(problem.up + problem.base_mm / 2.0, -np.inf).astype(np.float32)
        self.has_direct = len(problem.direct_keys) > 0
        self.direct = problem.direct_lookup
        self.direct32 = problem.direct_mm.astype(np.float32)
        self.stride = 4 * n + 1
        # with straight transits, every transit at once where it fits: one gather per batch
        self.matrix32 = transit_matrix32(problem) if self.has_direct else None
        self.order = np.array(order, dtype=np.int64)
        self.pos = np.empty(n, dtype=np.int64)
        self.ent = np.full(n + 2, self.dummy, dtype=np.int64)
        self.ext = np.full(n + 2, self.dummy, dtype=np.int64)
        var = np.asarray(variants, dtype=np.int64)
        self.pos[self.order] = np.arange(n)
        self.ent[1 : n + 1] = problem.entry[self.order, var]
        self.ext[1 : n + 1] = problem.exit_[self.order, var]
        # the variant of an entry point (each variant enters its layer at its own corner)
        self.variant_of_entry = np.empty(4 * n, dtype=np.int64)
        self.variant_of_entry[problem.entry.ravel()] = np.tile(np.arange(4), n)

    @property
    def var(self) -> np.ndarray:
        """(n,) the variant of the layer at each position (from its entry point)."""
        return self.variant_of_entry[self.ent[1 : self.n + 1]]

    def cost(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Transit a -> b (point id arrays, dummy allowed: 0), float32: for ranking moves only."""
        if self.matrix32 is not None:
            return self.matrix32[a, b]
        # per coordinate with np.take, in place: the same float32 operations as the (..., 3) form
        # (d . d summed x, y, z in order), about three times faster
        x, y, z = (np.take(c, a) - np.take(c, b) for c in self.xyz32)
        x *= x
        y *= y
        z *= z
        x += y
        x += z
        out = np.take(self.up32, a) + np.take(self.up32, b)
        out += np.sqrt(x, out=x)
        np.maximum(out, np.float32(0.0), out=out)
        if self.has_direct:  # the free pairs go straight
            found, at = self.p.direct_index(a, b)
            if found.any():
                out[found] = self.direct32[at[found]]
        return out

    def c(self, a: int, b: int) -> float:
        """Transit a -> b for two point ids (scalar)."""
        if a == self.dummy or b == self.dummy:
            return 0.0
        if self.has_direct:
            d = self.direct.get(a * self.stride + b)
            if d is not None:
                return d
        return self.base + self.up_l[a] + self.up_l[b] + math.dist(self.high_l[a], self.high_l[b])

    def reverse(self, lo: int, hi: int) -> None:
        """Reverse positions lo..hi (inclusive): each layer swaps its entry and exit."""
        self.order[lo : hi + 1] = self.order[lo : hi + 1][::-1].copy()
        self.pos[self.order[lo : hi + 1]] = np.arange(lo, hi + 1)
        ent = self.ent[lo + 1 : hi + 2][::-1].copy()
        self.ent[lo + 1 : hi + 2] = self.ext[lo + 1 : hi + 2][::-1]
        self.ext[lo + 1 : hi + 2] = ent

    def move(self, s: int, length: int, gap: int, flip: bool, variant: int) -> None:
        """Move positions s..s+length-1 after position ``gap`` (-1: to the front), reversed if ``flip``.

        ``variant`` >= 0 sets the variant of a single moved layer instead. Only the positions
        between the old and the new place change.
        """
        seg = self.order[s : s + length].copy()
        s_ent, s_ext = self.ent[s + 1 : s + length + 1].copy(), self.ext[s + 1 : s + length + 1].copy()
        if flip:  # reversed: each layer swaps its entry and exit
            seg, s_ent, s_ext = seg[::-1], s_ext[::-1], s_ent[::-1]
        if variant >= 0:
            s_ent, s_ext = self.p.entry[seg, variant], self.p.exit_[seg, variant]
        if gap < s:  # the segment goes to positions gap+1 .., the ones between shift right
            lo, hi = gap + 1, s + length
            for a in (self.order, self.ent[1:], self.ext[1:]):
                a[lo + length : hi] = a[lo:s].copy()
        else:  # the ones between shift left, the segment ends at position gap
            lo, hi = s, gap + 1
            for a in (self.order, self.ent[1:], self.ext[1:]):
                a[lo : hi - length] = a[s + length : hi].copy()
        at = slice(lo, lo + length) if gap < s else slice(hi - length, hi)
        self.order[at] = seg
        self.ent[at.start + 1 : at.stop + 1] = s_ent
        self.ext[at.start + 1 : at.stop + 1] = s_ext
        self.pos[self.order[lo:hi]] = np.arange(lo, hi)

    def partner_position(self, b: int, back: bool) -> int:
        """Position of partner ``b``: a layer's, or -1 / n for the front / back of the tour."""
        if b == _FRONT:
            return -1
        if b == _BACK:
            return self.n
        return int(self.pos[b]) - (1 if back else 0)

    def _layers_at(self, *positions: int) -> list[int]:
        return [int(self.order[t]) for t in positions if 0 <= t < self.n]

    def try_move(self, a: int, code: int, b: int, length: int, side: int, orient: int) -> list[int] | None:
        """Apply the move if its exact gain on the current tour exceeds 1e-9 mm.

        Returns the layers at the ends of the changed edges, or None when the move does not gain.
        """
        n, ent, ext, c = self.n, self.ent, self.ext, self.c
        i = int(self.pos[a])
        if code in (_JOIN_EXITS, _JOIN_ENTRIES):
            j = self.partner_position(b, False) if b >= 0 else (-1 if code == _JOIN_EXITS else n)
            if j == i:
                return None
            lo, hi = min(i, j), max(i, j)
            if code == _JOIN_EXITS:
                xa, ea, xb, eb = int(ext[lo + 1]), int(ent[lo + 2]), int(ext[hi + 1]), int(ent[hi + 2])
                span = (lo + 1, hi)
            else:
                xa, ea, xb, eb = int(ext[lo]), int(ent[lo + 1]), int(ext[hi]), int(ent[hi + 1])
                span = (lo, hi - 1)
            gain = c(xa, ea) + c(xb, eb) - c(xa, xb) - c(ea, eb)
            if gain <= _EPS:
                return None
            self.reverse(*span)
            return self._layers_at(span[0] - 1, span[0], span[1], span[1] + 1)
        s = i
        if s + length > n:
            return None
        gap = self.partner_position(b, side == 1) if b >= 0 else (-1 if b == _FRONT else n - 1)
        here = length == 1 and gap == s - 1
        if s - 1 <= gap <= s + length - 1 and not here:
            return None
        prev, nxt = int(ext[s]), int(ent[s + length + 1])
        s_in, s_out = int(ent[s + 1]), int(ext[s + length])
        removed = c(prev, s_in) + c(s_out, nxt) - c(prev, nxt)
        gp, gq = (prev, nxt) if here else (int(ext[gap + 1]), int(ent[gap + 2]))
        if length == 1:
            ins, outs = int(self.p.entry[a, orient]), int(self.p.exit_[a, orient])
        else:
            ins, outs = (s_out, s_in) if orient == 1 else (s_in, s_out)
        gain = removed - (c(gp, ins) + c(outs, gq) - c(gp, gq))
        if gain <= _EPS:
            return None
        touched = self._layers_at(s - 1, s, s + length - 1, s + length, gap, gap + 1)
        self.move(s, length, gap, orient == 1 and length > 1, orient if length == 1 else -1)
        return touched


def _best_moves(
    tour: _Tour, layers: np.ndarray, nbrs: np.ndarray, moves: tuple[str, ...], lean: bool = False
) -> tuple[np.ndarray, int]:
    """Each layer's best move against its neighbours, evaluated for all ``layers`` at once.
    ``lean``: Or-opt into the gaps after the neighbours only (see ``LEAN_FROM``).

    Returns (m, 7) rows (gain, layer, code, partner, length, side, orient) and the moves evaluated.
    """
    n, m = tour.n, len(layers)
    ent, ext, cost = tour.ent, tour.ext, tour.cost
    i = tour.pos[layers][:, None]  # (m, 1)
    partner = nbrs[layers]  # (m, K)
    j = tour.pos[partner]
    rows = np.arange(m)
    found = []
    spent = 0

    def keep(gain: np.ndarray, code: int, b: np.ndarray, length: int, side: np.ndarray | None, n_or: int = 1) -> None:
        """Each row's best of gain (m, G * n_or): partner b and side (m, G) (None: 0), orientation col % n_or."""
        col = np.argmax(gain, axis=1)
        g, orient = np.divmod(col, n_or)
        found.append(
            np.column_stack(
                [
                    gain[rows, col], layers, np.full(m, code), b[rows, g], np.full(m, length),
                    np.zeros(m) if side is None else side[rows, g], orient,
                ]
            )
        )

    if "2opt" in moves:
        ja = np.concatenate([j, np.full((m, 1), -1)], axis=1)
        lo, hi = np.minimum(i, ja), np.maximum(i, ja)
        xa, ea, xb, eb = ext[lo + 1], ent[lo + 2], ext[hi + 1], ent[hi + 2]
        gain = cost(xa, ea) + cost(xb, eb) - cost(xa, xb) - cost(ea, eb)
        bcol = np.concatenate([partner, np.full((m, 1), _FRONT)], axis=1)
        keep(np.where(lo == hi, -np.inf, gain), _JOIN_EXITS, bcol, 0, None)
        jb = np.concatenate([j, np.full((m, 1), n)], axis=1)
        lo, hi = np.minimum(i, jb), np.maximum(i, jb)
        xc, ec, xd, ed = ext[lo], ent[lo + 1], ext[hi], ent[hi + 1]
        gain = cost(xc, ec) + cost(xd, ed) - cost(xc, xd) - cost(ec, ed)
        bcol = np.concatenate([partner, np.full((m, 1), _BACK)], axis=1)
        keep(np.where(lo == hi, -np.inf, gain), _JOIN_ENTRIES, bcol, 0, None)
        spent += 2 * ja.size
    if "oropt" in moves:
        # gaps: after each neighbour, before it, before this layer itself (variant in place), front, back
        ends = np.full((m, 1), 0)
        before = () if lean else (partner,)
        gb = np.concatenate([partner, *before, layers[:, None], ends + _FRONT, ends + _BACK], axis=1)
        gside = np.concatenate([0 * partner, *(0 * p + 1 for p in before), ends + 1, ends, ends], axis=1)
        gpos = np.where(gb >= 0, tour.pos[np.maximum(gb, 0)] - gside, np.where(gb == _FRONT, -1, n - 1))
        for length in range(1, OR_OPT_MAX + 1):
            s = i
            fits = s + length <= n  # (m, 1)
            prev = ext[s]
            nxt = ent[np.minimum(s + length + 1, n + 1)]
            s_in, s_out = ent[s + 1], ext[np.minimum(s + length, n)]
            removed = cost(prev, s_in) + cost(s_out, nxt) - cost(prev, nxt)  # (m, 1)
            inside = (gpos >= s - 1) & (gpos <= s + length - 1)
            here = inside & (gpos == s - 1) & (length == 1)
            gp = np.where(here, prev, ext[gpos + 1])
            gq = np.where(here, nxt, ent[np.minimum(gpos + 2, n + 1)])
            if length == 1:
                ins, outs = tour.p.entry[layers], tour.p.exit_[layers]  # (m, 4): every variant
            else:
                ins = np.concatenate([s_in, s_out], axis=1)
                outs = np.concatenate([s_out, s_in], axis=1)
            insert = (
                cost(gp[:, :, None], ins[:, None, :])
                + cost(outs[:, None, :], gq[:, :, None])
                - cost(gp, gq)[:, :, None]
            )
            gain = removed[:, :, None] - insert  # (m, G, O)
            bad = (inside & ~here) | ~fits
            gain = np.where(bad[:, :, None], -np.inf, gain)
            n_or = ins.shape[1]
            keep(gain.reshape(m, -1), _CARRY, gb, length, gside, n_or)
            spent += gain.size
    every = np.stack(found, axis=1)  # (m, kinds, 7)
    best = np.argmax(every[:, :, 0], axis=1)
    return every[rows, best], spent


def local_search(
    problem: OrderingProblem,
    order: np.ndarray,
    variants: np.ndarray,
    neighbours: np.ndarray | None = None,
    max_evaluations: int | None = None,
    moves: tuple[str, ...] = ("2opt", "oropt"),
    start: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Shorten the tour (order, variants) by 2-opt and Or-opt moves; see the module docstring.

    ``start``: (n,) bool, the layers to look at first (default all). Stops when no layer has an
    improving move, or after ``max_evaluations`` moves evaluated (default ``WORK_PER_LAYER`` per layer).
    """
    n = problem.n
    if n < 3:
        return np.asarray(order), np.asarray(variants)
    nbrs = neighbour_lists(problem) if neighbours is None else neighbours
    budget = WORK_PER_LAYER * n if max_evaluations is None else max_evaluations
    tour = _Tour(problem, order, variants)
    active = np.ones(n, dtype=bool) if start is None else np.array(start, dtype=bool)
    spent = 0
    lean = n >= LEAN_FROM
    while active.any() and spent < budget:
        layers = np.flatnonzero(active)
        found, used = _best_moves(tour, layers, nbrs, moves, lean)
        spent += used
        active[:] = False
        found = found[found[:, 0] > _RANK_EPS]
        if len(found) == 0:
            break
        found = found[np.argsort(-found[:, 0], kind="stable")]
        changed = [False] * n  # the layers whose edges changed this round (a Python list: scalar reads)
        for a, code, b, length, side, orient in found[:, 1:].astype(np.int64).tolist():
            spent += 1
            if lean and (changed[a] or (b >= 0 and changed[b])):
                active[a] = True  # evaluated on edges that changed since: look again next round
                continue
            touched = tour.try_move(a, code, b, length, side, orient)
            if touched is None:
                active[a] = True  # the tour changed under this move: look again next round
                continue
            active[touched] = True  # the ends of the changed edges look again next round
            active[a] = True
            for t in touched:
                changed[t] = True
            changed[a] = True
    return tour.order, tour.var


#: Up to this many layers the heuristic's tour is polished (``polish``): every 2-opt reversal and
#: every Or-opt move of a run of 1 to ``POLISH_RUN`` layers, each priced with its best variants.
POLISH_LIMIT = 40
POLISH_RUN = 3
#: Candidate tours priced at once by ``polish`` (bounded memory: 1 MB a step).
_POLISH_BLOCK = 8192


@functools.lru_cache(maxsize=POLISH_LIMIT)
def _polish_moves(n: int) -> np.ndarray:
    """(M, n) the position permutations of every 2-opt reversal and Or-opt move of an n-layer tour."""
    base = list(range(n))
    moves = [base[:i] + base[i:j][::-1] + base[j:] for i in range(n) for j in range(i + 2, n + 1)]
    for run in range(1, min(POLISH_RUN, n - 1) + 1):
        for i in range(n - run + 1):
            rest, seg = base[:i] + base[i + run :], base[i : i + run]
            for j in range(len(rest) + 1):
                moves += [rest[:j] + s + rest[j:] for s in (seg, seg[::-1])[: 1 + (run > 1)] if j != i or s is not seg]
    out = np.unique(np.array(moves, dtype=np.int64).reshape(-1, n), axis=0)
    out.setflags(write=False)
    return out


def _best_variants_cost(steps: np.ndarray, orders: np.ndarray) -> np.ndarray:
    """(B,) transit (mm) of tours ``orders`` (B, n), each with its best variants (Viterbi, batched);
    ``steps`` (n, n, 4, 4): the transit from layer a's exit in variant v to layer b's entry in w."""
    acc = np.zeros((len(orders), 4))
    for t in range(orders.shape[1] - 1):
        acc = (acc[:, :, None] + steps[orders[:, t], orders[:, t + 1]]).min(axis=1)
    return acc.min(axis=1)


def polish(problem: OrderingProblem, order: np.ndarray, variants: np.ndarray,
           best_variants: Callable[[OrderingProblem, np.ndarray], np.ndarray]) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The tour (order, variants) improved by the best of all 2-opt and Or-opt moves (see
    ``POLISH_LIMIT``) while one gains, each move's variants re-chosen by ``best_variants(problem,
    order)`` (``ordering.viterbi``; the local search keeps the variants it has, so it misses a move
    that pays only with other variants). Beyond ``POLISH_LIMIT`` layers the tour as given."""
    n = problem.n
    if n < 3 or n > POLISH_LIMIT:
        return np.asarray(order), np.asarray(variants)
    steps = problem.cost(problem.exit_[:, None, :, None], problem.entry[None, :, None, :])  # (n, n, 4, 4) mm
    moves = _polish_moves(n)
    order = np.asarray(order)
    best = problem.tour_cost(order, variants)
    while True:
        orders = order[moves]
        cost = np.concatenate([_best_variants_cost(steps, orders[b : b + _POLISH_BLOCK])
                               for b in range(0, len(orders), _POLISH_BLOCK)])  # fmt: skip
        k = int(np.argmin(cost))
        if cost[k] >= best - _EPS:
            return order, np.asarray(variants)
        order = orders[k]
        variants = best_variants(problem, order)
        best = problem.tour_cost(order, variants)
