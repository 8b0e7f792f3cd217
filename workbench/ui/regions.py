"""The region tools without viser: which face a click hits, how a click changes the region choice
(``ScanParams.skip_facets`` / ``only_facets``, input facet indices) and the panel's text of it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from workbench.part import Part
from workbench.plan.pipeline import Plan
from workbench.plan.select import KEPT, regions_of_facets

#: What a click on the part does (the Regions folder's dropdown).
CLICK_MODES = ("skips its region", "scans only the chosen regions", "does nothing")
CLICK_SKIP, CLICK_ONLY, CLICK_OFF = CLICK_MODES


@dataclass(frozen=True)
class RegionChoiceState:
    """The faces the engineer clicked: input facet indices of skipped and of chosen regions."""

    skip_facets: tuple[int, ...] = ()
    only_facets: tuple[int, ...] = ()

    def values(self) -> dict[str, tuple[int, ...]]:
        """As ScanParams values."""
        return {"skip_facets": self.skip_facets, "only_facets": self.only_facets}


def facet_at_ray(part: Part, T_base_part: np.ndarray, origin: np.ndarray, direction: np.ndarray) -> int | None:
    """The input facet of ``part`` a ray first hits (origin, direction in the base frame, mm), or None."""
    T_part_base = np.linalg.inv(np.asarray(T_base_part, dtype=float))
    o = T_part_base[:3, :3] @ np.asarray(origin, dtype=float) + T_part_base[:3, 3]
    d = T_part_base[:3, :3] @ np.asarray(direction, dtype=float)
    mesh = trimesh.Trimesh(part.vertices, part.faces, process=False)
    hit = mesh.ray.intersects_first(o[None], d[None] / np.linalg.norm(d))
    return None if int(hit[0]) < 0 else int(part.source_facet[int(hit[0])])


def _region_facets(plan: Plan, facet: int, facets: tuple[int, ...]) -> tuple[int, ...]:
    """The members of ``facets`` in the same source region as input ``facet`` (before the choice)."""
    if plan.choice is None or not facets:
        return ()
    label = plan.choice.source_label
    region = regions_of_facets(plan.mesh, label, (facet,), plan.part)
    return tuple(f for f in facets if np.intersect1d(regions_of_facets(plan.mesh, label, (f,), plan.part), region).size)


def clicked(choice: RegionChoiceState, plan: Plan, facet: int, mode: str) -> RegionChoiceState:
    """The choice after a click on input ``facet``: in skip mode a click toggles its region's skip,
    in only mode it toggles the region among the chosen ones."""
    if mode == CLICK_SKIP:
        same = _region_facets(plan, facet, choice.skip_facets)
        skip = tuple(f for f in choice.skip_facets if f not in same) if same else choice.skip_facets + (facet,)
        return RegionChoiceState(tuple(sorted(skip)), choice.only_facets)
    if mode == CLICK_ONLY:
        same = _region_facets(plan, facet, choice.only_facets)
        only = tuple(f for f in choice.only_facets if f not in same) if same else choice.only_facets + (facet,)
        return RegionChoiceState(choice.skip_facets, tuple(sorted(only)))
    return choice


def choice_text(plan: Plan | None, choice: RegionChoiceState, min_area_mm2: float) -> str:
    """The Regions folder's markdown: what is left out and why, and what a click does."""
    if plan is None or plan.choice is None:
        return "*no plan yet*"
    c = plan.choice
    total = len(c.reasons)
    if c.dropped == 0:
        head = f"all {total} regions scanned"
    else:
        counts: dict[str, int] = {}
        for r in c.reasons:
            if r != KEPT:
                counts[r] = counts.get(r, 0) + 1
        head = f"{total - c.dropped} of {total} regions scanned; left out: " + ", ".join(
            f"{n} {why}" for why, n in counts.items())
    parts = [head]
    if min_area_mm2 > 0:
        parts.append(f"minimum area {min_area_mm2:g} mm²")
    if choice.skip_facets or choice.only_facets:
        parts.append(f"{len(choice.skip_facets)} skipped and {len(choice.only_facets)} chosen faces clicked")
    return "; ".join(parts) + ". Left-out regions are drawn grey."
