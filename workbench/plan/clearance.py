"""Is the straight move between two points free of the part? The test behind direct transits.

A transit may run straight between two layers where the segment (the scanner origin's path) stays
at least the clearance c away from the part (``plan/path.py``). ``PartClearance.free`` decides that
for many segments at once (vectorised) from lower bounds of the distance to the part:

- the distance to the part's bounding box, and to the half-spaces of its 26-DOP (the box and the
  planes across its edges and corners: a convex hull in 13 directions), exact and cheap;
- on parts whose proxy is affordable, a coarse proxy of the surface, built on the first question
  the bounds above leave open: the cells of a grid of pitch h (``CELL_SHARE`` x c, coarser on big
  meshes, none beyond c / 4 or ``MAX_PIECES`` pieces) that the surface may touch (every cell met by
  the bounding box of a piece of a triangle; a triangle is cut into parallelograms no longer than h
  along its longest and its shortest edge), and a k-d tree of their centres. A point whose nearest
  centre lies d away is at least ``d - h sqrt(3) / 2`` from the surface and at most
  ``d + 2.5 sqrt(3) h``. A second, coarser tree (the centres of blocks of 2 x 2 x 2 cells) bounds
  d within the blocks' half-diagonal first; only points those bounds leave undecided ask the fine
  tree, so the answers are the fine tree's.

A segment is split in halves: a piece of half-length r around its midpoint is free when a lower
bound there is at least c + r; the segment is blocked when a piece shorter than ``h`` (no proxy:
c / 4) is still undecided (conservative), which is certain as soon as both lower bounds at a
midpoint are below c (``d - h sqrt(3) / 2`` and the convex bound: each grows at most r from it
over a piece of half-length r about it, so no such piece is ever cleared; the test stops there,
with the same answer). So the
test never calls a segment free that passes closer than c to the part; with the proxy, one that
keeps ``c + slack_mm`` is always found free.

A straight move between the viewpoints of two layers whose axes differ turns the scanner, and its
body (the housing, ``plan/housing.py``) sweeps about the origin. With the body known
(``PartClearance.body``: a cylinder about the scanner's z axis holding the housing box,
:func:`body_cylinder`), :meth:`PartClearance.turn_free` finds such moves that keep the body c
from the part, conservatively, three ways:

- turning on the way (``TURN_DURING``): the origin's segment keeps c + the body's farthest point
  from the origin (``ball_mm``), so the body keeps c in whatever orientation it passes;
- turning in place at the exit, then moving with the next orientation (``TURN_AT_EXIT``), or
  moving first, then turning at the entry (``TURN_AT_ENTRY``): the turning point keeps
  c + ``ball_mm``, and the moving cylinder (an axis fixed along the move) is covered by balls
  ``BODY_SAMPLE_MM`` apart along its axis, each one's segment keeping c + radius + half that spacing.
"""

from __future__ import annotations

import itertools
import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.spatial import cKDTree

from workbench.frames import row_norms

#: Grid pitch as a share of the clearance (finer: tighter test, more cells).
CELL_SHARE = 1.0 / 6.0
#: Coarsest pitch as a share of the clearance: beyond, no proxy (the convex bounds alone decide).
MAX_CELL_SHARE = 0.25
#: Finest pitch (mm).
MIN_PITCH_MM = 0.5
#: Most triangle pieces the proxy is built from (its cost); beyond, the pitch grows.
MAX_PIECES = 120_000
#: Bisection depth at most (a 1 m segment reaches a 0.5 mm piece in 11 halvings).
MAX_DEPTH = 32
#: Spacing (mm) of the balls along the body's axis that cover it while it moves (``turn_free``).
BODY_SAMPLE_MM = 24.0
#: How a straight move that turns the scanner keeps its body clear (``PartClearance.turn_free``).
TURN_BLOCKED, TURN_DURING, TURN_AT_EXIT, TURN_AT_ENTRY = -1, 0, 1, 2
#: The proxy's cells per coarse block edge: the coarse tree's distances decide most questions first.
COARSE_BLOCK = 2
#: Points per leaf of the proxy's k-d trees (queries far from the surface visit fewer nodes; the
#: nearest distance is the same for any tree).
TREE_LEAF = 64
_SQRT3 = float(np.sqrt(3.0))
_memo_lock = threading.Lock()
#: Rounding allowance (mm) of the coarse bounds: a question they decide the fine tree decides alike.
_ROUND_MM = 1e-6
_CACHE_SIZE = 4
#: Segment answers kept per test (``PartClearance.free``); beyond, they are forgotten.
MEMO_SIZE = 50_000


def _dop_half(x: np.ndarray) -> np.ndarray:
    """(k, 10) the first half of :func:`_dop_projections` of x (k, 3) (the other half is its negation)."""
    X, Y, Z = x[:, 0], x[:, 1], x[:, 2]
    r2, r3 = 1.0 / np.sqrt(2.0), 1.0 / np.sqrt(3.0)
    return np.stack(
        [(X + Y) * r2, (X - Y) * r2, (X + Z) * r2, (X - Z) * r2, (Y + Z) * r2, (Y - Z) * r2,
         (X + Y + Z) * r3, (X + Y - Z) * r3, (X - Y + Z) * r3, (X - Y - Z) * r3], axis=1,
    )  # fmt: skip


def _dop_projections(x: np.ndarray) -> np.ndarray:
    """(k, 20) projections of points x (k, 3) on the 26-DOP's directions other than the axes (the
    twelve across the box's edges, (+-1, +-1, 0) / sqrt 2 and so on, and the eight across its
    corners, (+-1, +-1, +-1) / sqrt 3); elementwise, no matrix product (BLAS threads)."""
    half = _dop_half(x)
    return np.concatenate([half, -half], axis=1)


@dataclass(frozen=True)
class _Proxy:
    """The marked cells: their centres' k-d tree and the pitch h (mm); the coarse cells (blocks of
    ``COARSE_BLOCK``^3 cells holding a marked one): their centres' tree and the farthest a marked
    centre lies from its block's centre (mm), so the nearest marked centre lies within that of the
    nearest block centre's distance either way."""

    tree: cKDTree
    pitch_mm: float
    coarse: cKDTree
    coarse_slack_mm: float


@dataclass(frozen=True, eq=False)
class PartClearance:
    """The part as an obstacle: vertices (n, 3) mm, faces (m, 3), the clearance (mm); the scanner
    body's radius about its origin (mm, 0: unknown, no turning move goes straight). Its bounds are
    computed, its proxy (see the module) built, on the first ``free`` that needs them."""

    vertices: np.ndarray
    faces: np.ndarray
    clearance_mm: float
    body: tuple[float, ...] = ()
    #: The test whose surface proxy this one shares (the body's tests: a pitch of the clearance's, not theirs).
    base: PartClearance | None = field(default=None, repr=False)

    @property
    def ball_mm(self) -> float:
        """The body's farthest point from the scanner origin (mm; 0 without a body)."""
        if not self.body:
            return 0.0
        r, z_lo, z_hi = self.body
        return float(np.hypot(r, max(abs(z_lo), abs(z_hi))))

    @cached_property
    def _turning(self) -> PartClearance:
        """The test of the origin where the body may turn: clearance + ``ball_mm``."""
        return PartClearance(self.vertices, self.faces, self.clearance_mm + self.ball_mm, base=self)

    @cached_property
    def _moving(self) -> tuple[PartClearance, np.ndarray]:
        """The test of the moving body's axis points, and those points' scanner-frame z (mm)."""
        r, z_lo, z_hi = self.body
        k = max(int(np.ceil((z_hi - z_lo) / BODY_SAMPLE_MM)), 1)
        z = np.linspace(z_lo, z_hi, k + 1)
        spacing = (z_hi - z_lo) / k
        return PartClearance(self.vertices, self.faces, self.clearance_mm + r + 0.5 * spacing, base=self), z

    def turn_free(self, a: np.ndarray, axis_a: np.ndarray, b: np.ndarray, axis_b: np.ndarray) -> np.ndarray:
        """(m,) how the straight move from viewpoint a[i] to b[i] (mm), the scanner looking along
        -axis_a[i] at a and -axis_b[i] at b, keeps the body c from the part: ``TURN_DURING``,
        ``TURN_AT_EXIT``, ``TURN_AT_ENTRY`` (the first that holds), or ``TURN_BLOCKED`` (also
        always without a body)."""
        a, b = np.asarray(a, dtype=float).reshape(-1, 3), np.asarray(b, dtype=float).reshape(-1, 3)
        axis_a = np.broadcast_to(np.asarray(axis_a, dtype=float), a.shape)
        axis_b = np.broadcast_to(np.asarray(axis_b, dtype=float), b.shape)
        out = np.full(len(a), TURN_BLOCKED, dtype=np.int64)
        if not self.body or not len(a) or self.clearance_mm <= 0.0:
            return out
        turning = self._turning
        ends = turning.free(np.concatenate([a, b]), np.concatenate([a, b]))  # (a turn at a point)
        turn_at = {TURN_AT_EXIT: ends[: len(a)], TURN_AT_ENTRY: ends[len(a) :]}
        ask = np.flatnonzero(turn_at[TURN_AT_EXIT] & turn_at[TURN_AT_ENTRY])  # (needed on the way)
        out[ask[turning.free(a[ask], b[ask])]] = TURN_DURING
        moving, z = self._moving
        for how, axis in ((TURN_AT_EXIT, axis_b), (TURN_AT_ENTRY, axis_a)):
            ask = np.flatnonzero((out == TURN_BLOCKED) & turn_at[how])
            # The front point first (nearest the part: most blocked moves stop there), then the others
            # in one test (a segment's answer does not depend on those asked with it); a body point
            # at scanner z sits -z along the axis.
            for zs in (z[-1:], z[-2::-1]):
                if len(ask) and len(zs):
                    shift = zs[:, None, None] * axis[ask][None]  # (points, moves, 3)
                    free = moving.free(
                        (a[ask][None] - shift).reshape(-1, 3), (b[ask][None] - shift).reshape(-1, 3)
                    )
                    ask = ask[free.reshape(len(zs), -1).all(axis=0)]
            out[ask] = how
        return out

    @cached_property
    def _convex(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(box lo (3,), box hi (3,), DOP offsets (20,) along ``_dop_projections``) mm; a test with
        a ``base`` takes its base's (the same vertices)."""
        if self.base is not None:
            return self.base._convex
        v = np.asarray(self.vertices, dtype=float).reshape(-1, 3)
        if not len(v):
            return np.zeros(3), np.zeros(3), np.zeros(20)
        half = _dop_half(v)  # (the max of the negated half is minus its min)
        return v.min(axis=0), v.max(axis=0), np.concatenate([half.max(axis=0), -half.min(axis=0)])

    @cached_property
    def _proxy(self) -> _Proxy | None:
        """The marked cells' tree, or None when no pitch up to ``MAX_CELL_SHARE`` c fits ``MAX_PIECES``."""
        if self.base is not None:
            return self.base._proxy
        faces = np.asarray(self.faces, dtype=np.int64).reshape(-1, 3)
        if not len(faces) or 2 * len(faces) > MAX_PIECES:  # (about two pieces a facet at least)
            return None
        vertices = np.asarray(self.vertices, dtype=float).reshape(-1, 3)
        tri = vertices[faces]
        c = float(self.clearance_mm)
        pitch = max(c * CELL_SHARE, MIN_PITCH_MM)
        edges = np.sort(np.linalg.norm(tri - np.roll(tri, -1, axis=1), axis=2), axis=1)
        while True:
            n_long, n_short = np.ceil(edges[:, 2] / pitch), np.ceil(edges[:, 0] / pitch)
            pieces = float((np.maximum(n_long, 1) * np.maximum(n_short, 1)).sum())
            if pieces <= MAX_PIECES:
                break
            if pitch >= c * MAX_CELL_SHARE:
                return None
            pitch = min(pitch * 1.25, c * MAX_CELL_SHARE)
        lo = vertices.min(axis=0)
        cells = _marked_cells(tri, lo, pitch)
        centres = lo + (cells + 0.5) * pitch
        blocks, block_of = np.unique(cells // COARSE_BLOCK, axis=0, return_inverse=True)
        block_centres = lo + (blocks + 0.5) * (COARSE_BLOCK * pitch)
        slack = float(np.linalg.norm(centres - block_centres[block_of.reshape(-1)], axis=1).max()) + 1e-9
        return _Proxy(tree=cKDTree(centres, leafsize=TREE_LEAF, balanced_tree=False), pitch_mm=pitch,
                      coarse=cKDTree(block_centres, leafsize=TREE_LEAF, balanced_tree=False),
                      coarse_slack_mm=slack)  # fmt: skip

    @property
    def pitch_mm(self) -> float | None:
        """The proxy's grid pitch h (mm), None without a proxy."""
        return None if self._proxy is None else self._proxy.pitch_mm

    @property
    def slack_mm(self) -> float | None:
        """With the proxy: a segment that keeps at least clearance + this (mm) is found free."""
        h = self.pitch_mm
        return None if h is None else (3.0 * _SQRT3 + 0.5) * h

    @cached_property
    def _answers(self) -> dict[bytes, bool]:
        """``free`` of the segments asked before (their end points' bytes), at most ``MEMO_SIZE``."""
        return {}

    def free(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(m,) bool: the segment a[i] -> b[i] (each (m, 3) mm) stays >= the clearance from the part.
        Answers are kept per segment (a re-plan asks many of the same moves again)."""
        a = np.asarray(a, dtype=float).reshape(-1, 3)
        b = np.asarray(b, dtype=float).reshape(-1, 3)
        if float(self.clearance_mm) <= 0.0:  # no clearance to keep: every move goes via the safe height
            return np.zeros(len(a), dtype=bool)
        keys = np.ascontiguousarray(np.hstack([a, b])).view(np.dtype((np.void, 48))).ravel().tolist()
        answers = self._answers
        with _memo_lock:
            known = [answers.get(k) for k in keys]
        ok = np.array([bool(k) for k in known], dtype=bool)
        first: dict[bytes, int] = {}  # the segments not asked before, each once (a tour's moves repeat)
        for i, (k, answer) in enumerate(zip(keys, known, strict=True)):
            if answer is None:
                first.setdefault(k, i)
        if first:
            rows = np.fromiter(first.values(), dtype=np.int64, count=len(first))
            found = self._bisect(a[rows], b[rows])
            with _memo_lock:
                if len(answers) + len(rows) > MEMO_SIZE:
                    answers.clear()
                answers.update(zip(first, found.tolist(), strict=True))
            at = dict(zip(first, found.tolist(), strict=True))
            ask = np.flatnonzero([answer is None for answer in known])
            ok[ask] = [at[keys[i]] for i in ask]
        return ok

    def _bisect(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """``free`` of segments a[i] -> b[i] (m, 3) mm, computed (see the module)."""
        c = float(self.clearance_mm)
        ok = np.ones(len(a), dtype=bool)
        if not len(a):
            return ok
        lo, hi, dop = self._convex
        step = b - a
        length = row_norms(step)
        pair = np.arange(len(a))
        t0, t1 = np.zeros(len(a)), np.ones(len(a))
        proxy, asked = None, False
        for _ in range(MAX_DEPTH):
            keep = ok[pair]
            pair, t0, t1 = pair[keep], t0[keep], t1[keep]
            if not len(pair):
                break
            t = 0.5 * (t0 + t1)
            half = 0.5 * (t1 - t0) * length[pair]
            x = a[pair] + t[:, None] * step[pair]
            bound = row_norms(np.maximum(np.maximum(lo - x, x - hi), 0.0))  # to the box
            bound = np.maximum(bound, _dop_gap(x, dop))  # to the DOP's planes
            clear = bound >= c + half
            blocked = np.zeros(len(pair), dtype=bool)
            if not asked and not clear.all():
                proxy, asked = self._proxy, True
            if proxy is not None and not clear.all():
                ask = np.flatnonzero(~clear)
                clear[ask], near = _proxy_test(proxy, x[ask], half[ask], c)
                # Both bounds below c at x (each grows at most r from x over a piece of half-length r
                # about it): no piece about x is ever cleared, so the bisection would end blocked there.
                blocked[ask] = near & (bound[ask] < c - _ROUND_MM)
            finest = 0.25 * (c if self.base is None else self.base.clearance_mm) if proxy is None else 0.5 * proxy.pitch_mm
            blocked |= ~clear & (half <= finest)
            ok[pair[blocked]] = False
            split = ~clear & ~blocked
            pair = np.concatenate([pair[split], pair[split]])
            t0, t1 = np.concatenate([t0[split], t[split]]), np.concatenate([t[split], t1[split]])
        else:
            ok[pair] = False  # undecided after MAX_DEPTH halvings: blocked
        return ok


def _dop_gap(x: np.ndarray, dop: np.ndarray) -> np.ndarray:
    """(k,) ``(_dop_projections(x) - dop).max(axis=1)`` for points x (k, 3) and the DOP's offsets
    ``dop`` (20,), the same bits: the projections as rows (a reduction down rows is fast, along a
    row of twenty slow)."""
    X, Y, Z = x[:, 0], x[:, 1], x[:, 2]
    h = np.empty((10, len(x)))
    pairs = ((X, Y, np.add), (X, Y, np.subtract), (X, Z, np.add), (X, Z, np.subtract), (Y, Z, np.add), (Y, Z, np.subtract))
    for row, (p, q, op) in enumerate(pairs):
        op(p, q, out=h[row])
    for row, (k, op) in enumerate(((0, np.add), (0, np.subtract), (1, np.add), (1, np.subtract)), start=6):
        op(h[k], Z, out=h[row])  # (X +- Y) +- Z
    h[:6] *= 1.0 / np.sqrt(2.0)
    h[6:] *= 1.0 / np.sqrt(3.0)
    return np.maximum((h - dop[:10, None]).max(axis=0), (-h - dop[10:, None]).max(axis=0))


def _proxy_test(proxy: _Proxy, x: np.ndarray, half: np.ndarray, c: float) -> tuple[np.ndarray, np.ndarray]:
    """(clear, near) (k,) bool of pieces of half-length ``half`` (k,) mm about points x (k, 3) mm
    for the clearance c (mm), from the distance d to the nearest marked centre and ``below`` (the
    proxy's bound, see the module): clear where ``d - below >= c + half``, near where
    ``d - below < c`` (the proxy clears no piece about x: see ``PartClearance.free``). d is bounded
    first by the coarse tree (within its slack either way); only points those bounds leave
    undecided ask the fine tree, so the answers are its answers."""
    below = proxy.pitch_mm * _SQRT3 / 2.0 + 1e-6  # (1e-6: rounding)
    slack = proxy.coarse_slack_mm + _ROUND_MM
    reach = c + below + float(half.max()) + 1e-6  # farther than this: clear
    d_block, _ = proxy.coarse.query(x, distance_upper_bound=reach + slack + _ROUND_MM)
    lo = np.where(np.isfinite(d_block), d_block - slack, reach + _ROUND_MM)  # d >= lo
    hi = d_block + slack  # d <= hi
    clear, near = lo - below >= c + half, hi - below < c - _ROUND_MM
    neither = (hi - below < c + half) & (lo - below >= c - _ROUND_MM)
    ask = np.flatnonzero(~clear & ~near & ~neither)
    if len(ask):
        d, _ = proxy.tree.query(x[ask], distance_upper_bound=c + below + float(half[ask].max()) + 1e-6)
        clear[ask] = d - below >= c + half[ask]
        near[ask] = d - below < c - _ROUND_MM
    return clear, near


def _marked_cells(tri: np.ndarray, origin: np.ndarray, pitch_mm: float) -> np.ndarray:
    """(k, 3) int64 grid cells (pitch ``pitch_mm``, corner ``origin``) met by the bounding box of a
    piece of a triangle of ``tri`` (m, 3, 3) mm. A triangle with corner A between its longest edge
    AB and shortest edge AC is cut into the parallelograms A + (i + [0, 1]) u + (j + [0, 1]) w with
    u = (B - A) / n1, w = (C - A) / n2 and i / n1 + j / n2 < 1 (n1, n2: those edges' lengths in
    pitches, rounded up), which cover it; each spans at most 3 cells a side. The boxes are summed
    into the grid as corner differences (``np.bincount``) and prefix sums."""
    e = np.linalg.norm(tri - np.roll(tri, -1, axis=1), axis=2)  # edge k: corner k -> k + 1
    longest, shortest = e.argmax(axis=1), e.argmin(axis=1)
    shortest = np.where(shortest == longest, (longest + 1) % 3, shortest)
    at_a = np.where((shortest + 1) % 3 == longest, longest, (longest + 1) % 3)  # shared corner
    at_b = np.where(at_a == longest, (longest + 1) % 3, longest)
    rows = np.arange(len(tri))
    A, B, C = tri[rows, at_a], tri[rows, at_b], tri[rows, 3 - at_a - at_b]
    n1 = np.maximum(np.ceil(np.linalg.norm(B - A, axis=1) / pitch_mm), 1).astype(np.int64)
    n2 = np.maximum(np.ceil(np.linalg.norm(C - A, axis=1) / pitch_mm), 1).astype(np.int64)
    u, w = (B - A) / n1[:, None], (C - A) / n2[:, None]
    lo_off = np.minimum(u, 0.0) + np.minimum(w, 0.0)  # the parallelogram's box about its base corner
    hi_off = np.maximum(u, 0.0) + np.maximum(w, 0.0)
    # rows (triangle, i), then pieces (triangle, i, j) with j < n2 (n1 - i) / n1
    row_tri = np.repeat(rows, n1)
    i = np.arange(len(row_tri)) - np.repeat(np.cumsum(n1) - n1, n1)
    count = -((-n2[row_tri] * (n1[row_tri] - i)) // n1[row_tri])
    piece_row = np.repeat(np.arange(len(count)), count)
    j = np.arange(len(piece_row)) - np.repeat(np.cumsum(count) - count, count)
    t = row_tri[piece_row]
    base = A[t] + i[piece_row, None] * u[t] + j[:, None] * w[t]
    first = np.floor((base + lo_off[t] - origin) / pitch_mm).astype(np.int64)
    last = np.floor((base + hi_off[t] - origin) / pitch_mm).astype(np.int64)
    offset = first.min(axis=0)
    first, last = first - offset, last - offset + 1  # boxes [first, last) in cells
    shape = last.max(axis=0) + 1
    total = np.zeros(int(np.prod(shape)))
    for corner in itertools.product((0, 1), repeat=3):
        at = np.where(np.array(corner, dtype=bool), last, first)
        sign = -1.0 if sum(corner) % 2 else 1.0
        total += sign * np.bincount(np.ravel_multi_index(at.T, shape), minlength=len(total))
    grid = total.reshape(shape).cumsum(axis=0).cumsum(axis=1).cumsum(axis=2)
    return np.argwhere(grid > 0.5) + offset


def part_clearance(
    vertices: np.ndarray, faces: np.ndarray, clearance_mm: float, body: tuple[float, ...] = ()
) -> PartClearance:
    """The obstacle test of a mesh (vertices (n, 3) mm, faces (m, 3)) for a clearance (mm) and the
    scanner body (:func:`body_cylinder`; empty: unknown); bounds and proxy are built when first used."""
    return PartClearance(vertices=vertices, faces=faces, clearance_mm=float(clearance_mm),
                         body=tuple(float(x) for x in body))  # fmt: skip


def body_cylinder(size_mm: np.ndarray, T_scanner_body: np.ndarray) -> tuple[float, float, float]:
    """(radius, z_lo, z_hi) mm: the cylinder about the scanner's z axis (scanner frame) that holds a
    box of edge lengths ``size_mm`` (3,) centred at ``T_scanner_body`` (4, 4) (the housing)."""
    corners = np.array(list(itertools.product((-0.5, 0.5), repeat=3))) * np.asarray(size_mm, dtype=float)
    T = np.asarray(T_scanner_body, dtype=float)
    p = corners @ T[:3, :3].T + T[:3, 3]
    return float(np.hypot(p[:, 0], p[:, 1]).max()), float(p[:, 2].min()), float(p[:, 2].max())


_cache: OrderedDict[tuple, PartClearance] = OrderedDict()
_lock = threading.Lock()


def clearance_of(part: object, clearance_mm: float, body: tuple[float, ...] = ()) -> PartClearance:
    """``part_clearance`` of a ``Part`` (its ``key``, ``vertices``, ``faces``), cached per part,
    clearance and scanner body."""
    key = (part.key, float(clearance_mm), tuple(body))  # type: ignore[attr-defined]
    with _lock:
        if key in _cache:
            _cache.move_to_end(key)
            return _cache[key]
    value = part_clearance(part.vertices, part.faces, clearance_mm, body)  # type: ignore[attr-defined]
    with _lock:
        _cache[key] = value
        while len(_cache) > _CACHE_SIZE:
            _cache.popitem(last=False)
    return value


def housing_body(params) -> tuple[float, float, float]:
    """:func:`body_cylinder` of the housing of ``params`` (ScanParams; ``plan/housing.py``)."""
    from workbench.plan.housing import params_housing

    h = params_housing(params)
    return body_cylinder(h.size_mm, h.T_scanner_housing)


def scanner_clearance(part: object, params) -> PartClearance:
    """The part as the obstacle of a path that may turn the scanner on straight moves: the
    clearance of ``params`` (ScanParams) and its housing (``ordering.TURN_SKIP_DEG``)."""
    return clearance_of(part, params.clearance_mm, housing_body(params))
