"""Occluded scan lines: each line's own profiles simulated from its planned poses (embree rays).

A line is *occluded* when its profiles, cast from the poses the robot would run (after any repair:
reversed, larger standoff), see too little of its own target. Precisely (the simulator's sensor
model, :mod:`workbench.plan.visibility`; part frame, mm):

- every profile casts ``rays`` rays evenly across the fan (half-angle ``atan(w / 2H)``, in the
  scanner's X-Z plane) against the part's refined mesh and, when the cell has them, the table and
  fixture boxes (moved into the part frame); only the first hit counts;
- a ray *sees its target* when its first hit is the part, on a facet of the line's own layer, at a
  depth ``z_s`` inside the depth of field ``[H - h/2, H + h/2]``;
- a profile sees its target when one of its rays does; the line is occluded when fewer than
  ``min_seen_fraction`` of its profiles do (RobotOptions ``occlusion_min_seen``, 5 %; rays a profile
  ``occlusion_rays``, 33).

Occluded lines are left out of the program like colliding ones (never exported, reported with the
reason, counted as left out). All lines are cast in one call; the part's caster is the shared one
(:func:`~workbench.plan.visibility.cached_caster`), so a placement search or a re-run reuses it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from workbench.plan.visibility import RayCaster, SensorModel, cached_caster


@dataclass(frozen=True)
class LineView:
    """What one line's profiles see: ``profiles`` cast, ``seen`` of them seeing their own layer in
    the depth of field; over all its rays: ``own`` first hits on its layer in the depth window,
    ``other`` on another part of the part, ``depth`` on its layer outside the window, ``obstacle``
    on the table or a fixture in front of the part, ``miss`` not the part."""

    profiles: int
    seen: int
    own: int
    other: int
    depth: int
    obstacle: int
    miss: int

    @property
    def seen_fraction(self) -> float:
        """Share of the profiles that see their own layer (1.0 for a line without profiles)."""
        return self.seen / self.profiles if self.profiles else 1.0

    def reason(self, min_seen_fraction: float) -> str:
        """The report text of an occluded line."""
        rays = self.own + self.other + self.depth + self.obstacle + self.miss
        parts = [(self.other, "hit another part of the part first"), (self.obstacle, "hit the table or a fixture in front of it"),
                 (self.depth, "hit its layer outside the depth of field"), (self.miss, "miss the part")]  # fmt: skip
        why = ", ".join(f"{100 * n / max(rays, 1):.0f}% {text}" for n, text in sorted(parts, reverse=True) if n)
        return (f"occluded: {self.seen} of {self.profiles} simulated profiles see its own layer within the depth of "
                f"field (at least {100 * min_seen_fraction:g}% needed); of its rays {why}")  # fmt: skip


def obstacle_mesh(cell, T_base_part: np.ndarray):
    """The table and fixture boxes / cylinders as one triangle mesh in the part frame (mm), or None."""
    import trimesh

    T_part_base = np.linalg.inv(np.asarray(T_base_part, dtype=float))
    meshes = [trimesh.creation.box(extents=np.asarray(cell.table_size_mm), transform=T_part_base @ cell.T_base_table)]
    for s in cell.fixtures:
        T = T_part_base @ s.T_frame_shape
        if s.kind == "box":
            meshes.append(trimesh.creation.box(extents=np.asarray(s.size), transform=T))
        else:
            meshes.append(trimesh.creation.cylinder(radius=float(s.size[0]), height=float(s.size[1]), transform=T))
    return trimesh.util.concatenate(meshes) if meshes else None


def line_views(
    plan, poses: list[np.ndarray], layers: list[int], obstacles=None, rays: int = 33,
) -> tuple[list[LineView], dict]:  # fmt: skip
    """What each line sees: ``poses[j]`` (m_j, 4, 4) scanner poses of line j (part frame, mm) on plan
    layer ``layers[j]``; ``obstacles`` a mesh of the table / fixtures in the part frame (or None).
    Returns one :class:`LineView` a line and stats (rays, seconds)."""
    t0 = time.perf_counter()
    model = SensorModel.of_params(plan.params)
    caster = cached_caster(plan.mesh)
    counts = np.array([len(p) for p in poses], dtype=np.int64)
    if not counts.sum():
        return [LineView(0, 0, 0, 0, 0, 0, 0) for _ in poses], {"rays": 0, "s": time.perf_counter() - t0}
    T = np.concatenate([np.asarray(p, dtype=float).reshape(-1, 4, 4) for p in poses])
    owner = np.repeat(np.arange(len(poses)), counts)  # (M,) line of each profile
    tan_a = np.linspace(-model.tan_half_fan, model.tan_half_fan, int(rays))
    d_s = np.stack([tan_a, np.zeros_like(tan_a), np.ones_like(tan_a)], axis=1)
    d_s /= np.linalg.norm(d_s, axis=1, keepdims=True)
    dirs = np.einsum("mij,rj->mri", T[:, :3, :3], d_s).reshape(-1, 3)  # (M * R, 3)
    origins = np.repeat(T[:, :3, 3], len(d_s), axis=0)
    facet, t = caster.first_hits(origins, dirs)
    hit = (facet >= 0) & np.isfinite(t) & (t > 0)
    blocked = np.zeros_like(hit)
    if obstacles is not None:
        o_facet, o_t = RayCaster.of(obstacles).first_hits(origins, dirs)
        o_hit = (o_facet >= 0) & np.isfinite(o_t) & (o_t > 0)
        blocked = o_hit & hit & (o_t < np.where(hit, t, np.inf))  # in front of the part (a miss stays a miss)
    # own layer: (layer, refined facet) pairs as sorted keys
    F = len(plan.mesh.faces)
    keys = np.unique(np.concatenate([L * F + np.asarray(plan.layers.layers[L].parent, np.int64)
                                     for L in sorted(set(layers))]))  # fmt: skip
    ray_layer = np.repeat(np.asarray(layers, dtype=np.int64)[owner], len(d_s))
    own_facet = hit & np.isin(ray_layer * F + np.where(hit, facet, 0), keys)
    z_s = t * np.tile(d_s[:, 2], len(T))
    lo, hi = model.window_mm
    in_window = (z_s >= lo) & (z_s <= hi)
    own = own_facet & in_window & ~blocked
    seen = own.reshape(len(T), len(d_s)).any(axis=1)
    ray_owner = np.repeat(owner, len(d_s))
    n = len(poses)

    def per_line(mask: np.ndarray) -> np.ndarray:
        return np.bincount(ray_owner[mask], minlength=n)

    seen_n = np.bincount(owner[seen], minlength=n)
    own_n, obst_n = per_line(own), per_line(blocked)
    other_n = per_line(hit & ~blocked & ~own_facet)
    depth_n = per_line(own_facet & ~in_window & ~blocked)
    miss_n = per_line(~hit & ~blocked)
    views = [LineView(int(counts[j]), int(seen_n[j]), int(own_n[j]), int(other_n[j]), int(depth_n[j]),
                      int(obst_n[j]), int(miss_n[j])) for j in range(n)]  # fmt: skip
    return views, {"rays": int(len(dirs)), "s": time.perf_counter() - t0}


def occluded_lines(solver, table, blocks, skip: set[tuple[int, int]]) -> tuple[dict[tuple[int, int], str], dict]:
    """(block, line) -> reason of every occluded line among those not in ``skip`` (already left out),
    simulated from the table's current scanner poses (scan poses only); and the stats."""
    opt = solver.opt
    units = [(k, t) for k, b in enumerate(blocks) for t in range(len(b.lines)) if (k, t) not in skip]
    if not units or opt.occlusion_min_seen <= 0:
        return {}, {"rays": 0, "s": 0.0, "lines_checked": 0}
    poses = [table.T[blocks[k].lines[t]] for k, t in units]
    layers = [blocks[k].layer for k, _ in units]
    t0 = time.perf_counter()
    obstacles = obstacle_mesh(solver.cell, solver.T_base_part)
    views, stats = line_views(table.plan, poses, layers, obstacles, opt.occlusion_rays)
    stats["s"] = time.perf_counter() - t0
    stats["lines_checked"] = len(units)
    out = {u: v.reason(opt.occlusion_min_seen) for u, v in zip(units, views, strict=True)
           if v.seen_fraction < opt.occlusion_min_seen}  # fmt: skip
    return out, stats
