"""Is the straight move between two points free of the part? The test behind direct transits.

A transit may run straight from one layer's retract point to the next one's approach point when the
segment (the scanner origin's path) stays at least the clearance away from the part
(``plan/path.py``). ``PartClearance.free`` decides that for many segments at once, from a k-d tree
of surface points no farther than ``slack_mm`` from any point of the surface (a barycentric grid on
each face, its small triangles' edges at most ``clearance / 4``: a point of a triangle lies within
``longest edge / sqrt 2`` of one of its vertices):

- a sample nearer than the clearance to a point of the segment proves it blocked (exact);
- a sub-segment of half-length ``r`` around a point whose nearest sample is at least
  ``clearance + slack + r`` away is free (the ball holds no surface within the clearance, so the
  segment neither comes near the part nor passes through it);
- otherwise the sub-segment is halved, down to ``slack`` (at least 0.5 mm): what stays undecided
  is called blocked. The test is conservative by at most ``slack + 0.5`` mm, never optimistic.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.spatial import cKDTree

#: Longest mesh edge of the samples, as a share of the clearance.
SAMPLE_SHARE = 0.25
#: Most surface samples (about 10 MB of k-d tree); beyond, the spacing grows.
MAX_SAMPLES = 400_000
#: Bisection depth at most (a 1 m segment reaches 0.5 mm in 11 halvings).
MAX_DEPTH = 32
_CACHE_SIZE = 4


@dataclass(frozen=True, eq=False)
class PartClearance:
    """The part as an obstacle: vertices (n, 3) mm, faces (m, 3), the clearance (mm). Its samples
    (k-d tree, every surface point within ``slack_mm`` of one) are built on the first ``free``."""

    vertices: np.ndarray
    faces: np.ndarray
    clearance_mm: float

    @cached_property
    def _samples(self) -> tuple[cKDTree, float]:
        """(k-d tree of the surface samples, slack mm)."""
        vertices = np.asarray(self.vertices, dtype=float)
        faces = np.asarray(self.faces, dtype=np.int64).reshape(-1, 3)
        spacing = max(float(self.clearance_mm) * SAMPLE_SHARE, 0.5)
        if len(faces):
            edges = vertices[faces[:, 1:]] - vertices[faces[:, :1]]
            area = float(np.linalg.norm(np.cross(edges[:, 0], edges[:, 1]), axis=1).sum() / 2.0)
            spacing = max(spacing, float(np.sqrt(2.0 * area / MAX_SAMPLES)))  # ~ area / (spacing^2 / 2) points
        for _ in range(4):  # long thin faces need more than their area says
            points, slack = _surface_samples(vertices, faces, spacing)
            if len(points) <= MAX_SAMPLES + len(vertices):
                break
            spacing *= float(np.sqrt(len(points) / MAX_SAMPLES))
        return cKDTree(points), slack

    @property
    def tree(self) -> cKDTree:
        """The k-d tree of the surface samples."""
        return self._samples[0]

    @property
    def slack_mm(self) -> float:
        """Every surface point lies within this distance (mm) of a sample."""
        return self._samples[1]

    def free(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(m,) bool: the segment a[i] -> b[i] (each (m, 3) mm) stays >= the clearance from the part."""
        a = np.asarray(a, dtype=float).reshape(-1, 3)
        b = np.asarray(b, dtype=float).reshape(-1, 3)
        ok = np.ones(len(a), dtype=bool)
        if not len(a):
            return ok  # (the samples are built on the first real question)
        step = b - a
        length = np.linalg.norm(step, axis=1)
        c, s = self.clearance_mm, self.slack_mm
        finest = max(s, 0.5)
        pair = np.arange(len(a))
        lo, hi = np.zeros(len(a)), np.ones(len(a))
        for _ in range(MAX_DEPTH):
            keep = ok[pair]
            pair, lo, hi = pair[keep], lo[keep], hi[keep]
            if not len(pair):
                break
            t = 0.5 * (lo + hi)
            half = 0.5 * (hi - lo) * length[pair]
            bound = c + s + float(half.max())
            d, _ = self.tree.query(a[pair] + t[:, None] * step[pair], distance_upper_bound=bound + 1.0)
            blocked = d < c
            unsure = ~blocked & (d < c + s + half)
            too_fine = unsure & (half <= finest)
            ok[pair[blocked | too_fine]] = False
            split = unsure & ~too_fine
            pair = np.concatenate([pair[split], pair[split]])
            lo, hi = np.concatenate([lo[split], t[split]]), np.concatenate([t[split], hi[split]])
        else:
            ok[pair] = False  # undecided after MAX_DEPTH halvings: blocked
        return ok


def _surface_samples(vertices: np.ndarray, faces: np.ndarray, spacing_mm: float) -> tuple[np.ndarray, float]:
    """(points (k, 3), slack mm): the vertices and a barycentric grid on every face longer than the
    spacing (n steps per edge: its small triangles are the face scaled by 1/n); every surface point
    lies within ``slack = longest small edge / sqrt 2`` of a point."""
    tri = vertices[faces]  # (m, 3, 3)
    longest = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max(axis=1) if len(faces) else np.zeros(0)
    steps = np.maximum(np.ceil(longest / spacing_mm), 1).astype(np.int64)
    points = [vertices]
    for n in np.unique(steps[steps > 1]):
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = (i + j <= n) & ~(((i == 0) | (i == n)) & (j == 0) | ((i == 0) & (j == n)))  # not the corners
        bary = np.stack([n - i[keep] - j[keep], i[keep], j[keep]], axis=1) / n  # (g, 3)
        points.append(np.einsum("gk,mkd->mgd", bary, tri[steps == n]).reshape(-1, 3))
    slack = float((longest / steps).max()) / np.sqrt(2.0) if len(faces) else 0.0
    return np.concatenate(points), slack


def part_clearance(vertices: np.ndarray, faces: np.ndarray, clearance_mm: float) -> PartClearance:
    """The obstacle test of a mesh (vertices (n, 3) mm, faces (m, 3)) for a clearance (mm).

    Samples every ``clearance * SAMPLE_SHARE`` (at least 0.5 mm), coarser when that would exceed
    ``MAX_SAMPLES`` (the test is then more conservative, never optimistic); built when first used.
    """
    return PartClearance(vertices=vertices, faces=faces, clearance_mm=float(clearance_mm))


_cache: OrderedDict[tuple, PartClearance] = OrderedDict()
_lock = threading.Lock()


def clearance_of(part: object, clearance_mm: float) -> PartClearance:
    """``part_clearance`` of a ``Part`` (its ``key``, ``vertices``, ``faces``), cached per part and clearance."""
    key = (part.key, float(clearance_mm))  # type: ignore[attr-defined]
    with _lock:
        if key in _cache:
            _cache.move_to_end(key)
            return _cache[key]
    value = part_clearance(part.vertices, part.faces, clearance_mm)  # type: ignore[attr-defined]
    with _lock:
        _cache[key] = value
        while len(_cache) > _CACHE_SIZE:
            _cache.popitem(last=False)
    return value
