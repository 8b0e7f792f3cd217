"""Distance certificates between collision checks: fewer exact (fcl) tests along a path.

Consecutive joint vectors of a path, a scan line or a sampled move put every object nearly where it
was. For a checked pair (a, b) whose exact distance was ``d`` at an earlier pose, the distance at a
later pose is within ``[d - s, d + s]``, where ``s`` is the largest displacement of any point of the
"mover" (the smaller of the two) relative to the other object between the two poses: by the triangle
inequality, and ``s`` is attained at a corner of the mover's bounding box (a rigid displacement is
affine in the point). So a pair with ``d - s >= clearance + margin`` keeps the clearance, and one with
``d + s < clearance - margin`` does not, without asking fcl; every other pose asks fcl, which
refreshes the pair's reference. ``margin`` covers the exact test's numerical error, so the answers are
those the exact test gives.

Lengths mm, rotations (3, 3). The references stay valid while the objects' geometry and the static
poses do (:meth:`PairCertificates.clear` when they change).
"""

from __future__ import annotations

import math
from bisect import bisect_left, bisect_right
from collections.abc import Callable

import fcl
import numpy as np

from workbench.frames import MM_PER_M

#: Distance (mm) kept away from the clearance before a bound settles a pair without the exact test.
CERTIFICATE_MARGIN_MM = 0.05


def touching_test(clearance_mm: float, req: fcl.CollisionRequest, dreq: fcl.DistanceRequest):
    """f(a, b) -> the collision objects a and b (with ``obj``, ``bound``, ``mesh``; placed) are
    closer than ``clearance_mm`` (touching with clearance 0). A static mesh's convex hull
    (``bound``) is tested first: apart from the hull by the clearance, apart from the mesh (the hull
    holds it), without the slow distance to its triangles; touching the mesh (a fast collide)
    settles it too."""
    c = float(clearance_mm)
    if c > 0:
        c_m = c / MM_PER_M

        def near(a: fcl.CollisionObject, b: fcl.CollisionObject) -> bool:
            return fcl.distance(a, b, dreq, fcl.DistanceResult()) < c_m
    else:

        def near(a: fcl.CollisionObject, b: fcl.CollisionObject) -> bool:
            return fcl.collide(a, b, req, fcl.CollisionResult()) > 0

    def touching(a, b) -> bool:
        if (a.bound is not None or b.bound is not None) and not near(
            a.obj if a.bound is None else a.bound, b.obj if b.bound is None else b.bound
        ):
            return False  # apart from the bounds: apart
        if (a.mesh or b.mesh) and c > 0 and fcl.collide(a.obj, b.obj, req, fcl.CollisionResult()) > 0:
            return True  # touching a mesh: no need for the (slower) distance to it
        return near(a.obj, b.obj)

    return touching


def bounds_test(clearance_mm: float, req: fcl.CollisionRequest, dreq: fcl.DistanceRequest):
    """f(a, b) -> (touching, distance lower bound, upper bound) in mm: the answer of
    :func:`touching_test`, with what its exact tests showed of the distance (a hull's distance
    bounds its mesh's from below; touching a mesh: 0; clearance 0: nothing)."""
    c = float(clearance_mm)
    if c <= 0:
        touching = touching_test(c, req, dreq)
        return lambda a, b: (touching(a, b), 0.0, math.inf)
    c_m = c / MM_PER_M

    def bounds(a, b) -> tuple[bool, float, float]:
        if a.bound is not None or b.bound is not None:
            d = fcl.distance(a.obj if a.bound is None else a.bound, b.obj if b.bound is None else b.bound,
                             dreq, fcl.DistanceResult())  # fmt: skip
            if not d < c_m:
                return False, d * MM_PER_M, math.inf  # apart from the bounds: apart
        if (a.mesh or b.mesh) and fcl.collide(a.obj, b.obj, req, fcl.CollisionResult()) > 0:
            return True, 0.0, 0.0  # touching a mesh
        d = fcl.distance(a.obj, b.obj, dreq, fcl.DistanceResult())
        return d < c_m, max(d, 0.0) * MM_PER_M, max(d, 0.0) * MM_PER_M

    return bounds


_SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)


class PairCertificates:
    """The reference of every checked pair: the mover's box corners (8, 3) in the other object's
    frame and the distance bounds (mm) there, from the last exact test.

    Args:
        pa, pb: (pairs,) object indices of the checked pairs.
        centre, half: (objects, 3) bounding boxes (mm) in each object's geometry frame.
        clearance_mm: a pair nearer than this collides.
    """

    def __init__(self, pa: np.ndarray, pb: np.ndarray, centre: np.ndarray, half: np.ndarray, clearance_mm: float):
        radius = np.linalg.norm(half, axis=1)
        a_moves = radius[pa] <= radius[pb]
        self.pa = np.asarray(pa)
        self.mover = np.where(a_moves, pa, pb)
        self.frame = np.where(a_moves, pb, pa)
        self.corners = centre[:, None, :] + _SIGNS[None] * half[:, None, :]  # (objects, 8, 3)
        self.free_above = clearance_mm + CERTIFICATE_MARGIN_MM
        self.hit_below = clearance_mm - CERTIFICATE_MARGIN_MM
        self._ref: dict[int, tuple[np.ndarray, float, float]] = {}
        self._hit_at: dict[int, int] = {}  # pair -> the last first-hit call it collided in
        self._calls = 0

    def clear(self) -> None:
        """Forget every reference."""
        self._ref.clear()

    def relative_corners(self, pp: np.ndarray, Ra: np.ndarray, ta: np.ndarray, Rb: np.ndarray,
                         tb: np.ndarray) -> np.ndarray:  # fmt: skip
        """(m, 8, 3) mm: the mover's corners of pair ``pp[i]`` in the other object's frame, from the
        world poses of the pair's objects a and b: rotations (m, 3, 3), translations (m, 3) mm."""
        a_moves = (self.mover[pp] == self.pa[pp])[:, None]
        Rm, tm = np.where(a_moves[..., None], Ra, Rb), np.where(a_moves, ta, tb)
        Rf, tf = np.where(a_moves[..., None], Rb, Ra), np.where(a_moves, tb, ta)
        return self.corners_in_frame(pp, Rm, tm, Rf, tf)

    def corners_in_frame(self, pp: np.ndarray, Rm: np.ndarray, tm: np.ndarray, Rf: np.ndarray,
                         tf: np.ndarray) -> np.ndarray:  # fmt: skip
        """:meth:`relative_corners` from the world poses of each pair's mover (``Rm``, ``tm``) and
        other object (``Rf``, ``tf``) directly: rotations (m, 3, 3), translations (m, 3) mm."""
        world = self.corners[self.mover[pp]] @ np.swapaxes(Rm, 1, 2) + tm[:, None]
        return (world - tf[:, None]) @ Rf

    def run(self, kk: np.ndarray, pp: np.ndarray, X: np.ndarray, all_pairs: bool,
            exact: Callable[[int, int], tuple[bool, float, float]], first_hit: bool = False) -> dict[int, list[int]]:  # fmt: skip
        """The colliding pairs of the candidate (pose ``kk[i]``, pair ``pp[i]``) tests, sorted by pose
        then pair, with the relative corners ``X`` (m, 8, 3): {pose: [pair, ...]} in pair order.

        The answers are those of testing pose by pose, each pose's pairs in order: a pose that
        collides is not tested further unless ``all_pairs``; ``first_hit``: nothing after the first
        pose that collides. ``exact(k, p) -> (touching, distance lower bound, upper bound)`` mm.
        Taken pair by pair here (a pose's earlier pairs are settled first, so the same tests run):
        the bound between a pair's reference and a later test is the sum of the mover's largest
        corner displacements between the pair's consecutive tests (the first against the stored
        reference); it grows along the tests, so each reference settles a run of them at once."""
        m = len(kk)
        if not m:
            return {}
        order = np.argsort(pp, kind="stable")  # each pair's tests, in pose order
        ks, ps, Xo = kk[order], pp[order], X[order]
        heads = np.flatnonzero(np.r_[True, ps[1:] != ps[:-1]])
        D = np.empty_like(Xo)
        D[1:] = Xo[1:] - Xo[:-1]
        stored = [self._ref.get(p) for p in ps[heads].tolist()]
        for h, r in zip(heads.tolist(), stored, strict=True):
            D[h] = 0.0 if r is None else Xo[h] - r[0]
        step = np.sqrt(np.max(np.einsum("mcj,mcj->mc", D, D), axis=1))
        C = np.cumsum(step)  # grows along each pair's tests; differences within a pair are what counts
        free_above, hit_below = self.free_above, self.hit_below
        found: dict[int, list[int]] = {}
        done = np.zeros(int(kk.max()) + 1, dtype=bool)
        limit, limit_pair = int(kk.max()) + 1, -1  # first_hit: the first pose found colliding, its pair
        groups = list(zip(heads.tolist(), np.r_[heads[1:], m].tolist(), stored, strict=True))
        if first_hit:  # the pairs that collided lately first: the first hit is found with less work
            if all_pairs:
                raise ValueError("first_hit asks for the first colliding pair of a pose, not all of them")
            groups.sort(key=lambda g: -self._hit_at.get(int(ps[g[0]]), -1))
            self._calls += 1
        for h, e, r in groups:
            p = int(ps[h])
            kg = ks[h:e]
            if first_hit:  # the first pose colliding; at the same pose, the first pair in order
                opened = (kg < limit) | ((kg == limit) & (p < limit_pair))
            else:
                opened = ~done[kg] if not all_pairs else np.ones(e - h, dtype=bool)
            todo = (np.flatnonzero(opened) + h).tolist()  # the tests this pair still has to answer
            if not todo:
                continue
            Cl = C[h:e].tolist()
            low, high, c_ref = (r[1], r[2], Cl[0] - step[h]) if r is not None else (-math.inf, math.inf, 0.0)
            i_ref, t = -1, 0
            while t < len(todo):
                i = todo[t]
                c = Cl[i - h]
                if low - (c - c_ref) >= free_above:  # free up to the last test this reference keeps apart
                    t = max(t + 1, bisect_right(todo, h + bisect_right(Cl, c_ref + low - free_above) - 1, t))
                    continue
                if high + (c - c_ref) < hit_below:  # colliding as long as the bound stays short
                    end = max(t + 1, bisect_left(todo, h + bisect_left(Cl, c_ref + hit_below - high), t))
                    hits = todo[t:end]
                else:
                    touching, low, high = exact(int(ks[i]), p)
                    c_ref, i_ref, end = c, i, t + 1
                    hits = [i] if touching else []
                if first_hit and hits:
                    limit, limit_pair = int(ks[hits[0]]), p
                    self._hit_at[p] = self._calls
                    break
                for j in hits:
                    k = int(ks[j])
                    found.setdefault(k, []).append(p)
                    done[k] = True
                t = end
            if i_ref >= 0:
                self._ref[p] = (Xo[i_ref], low, high)
        if first_hit:
            return {limit: [limit_pair]} if limit_pair >= 0 else {}
        return found
