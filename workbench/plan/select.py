"""The engineer's choice of regions: drop small ones, skip chosen faces, or scan only chosen ones.

A stage of its own between the segmentation and the layers (pure, cached on the choice), so the
CLI, the browser and plan.json plan the same regions. Faces are named by their *input* facet index
(``Part.faces``), which no parameter changes: a face skipped at one theta_T stays skipped at another,
and the region holding it follows it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.errors import PlanError
from workbench.params import ScanParams
from workbench.part import Part, RefinedMesh
from workbench.plan.segment import Segmentation

#: Why a region is left out (the empty string: it is scanned).
KEPT, SMALL, SKIPPED, NOT_CHOSEN = "", "below the minimum area", "skipped", "not chosen"


@dataclass(frozen=True)
class RegionChoice:
    """The regions before the choice and what became of each.

    source_label: (m,) region id per refined facet before the choice, -1 for excluded facets.
    areas_mm2: (r,) area per source region, mm^2.
    reasons: per source region, one of KEPT, SMALL, SKIPPED, NOT_CHOSEN.
    new_id: (r,) the region's id in the plan's segmentation, -1 when left out.
    """

    source_label: np.ndarray
    areas_mm2: np.ndarray
    reasons: tuple[str, ...]
    new_id: np.ndarray

    def __post_init__(self) -> None:
        for a in (self.source_label, self.areas_mm2, self.new_id):
            a.setflags(write=False)

    @property
    def dropped(self) -> int:
        """How many regions the choice left out."""
        return int(np.count_nonzero(self.new_id < 0))

    @property
    def dropped_facets(self) -> np.ndarray:
        """Mask (m,) of the refined facets in regions left out by the choice."""
        lab = self.source_label
        return (lab >= 0) & (self.new_id[np.maximum(lab, 0)] < 0)

    def as_dict(self) -> dict:
        """plan.json's view: counts per reason and the left-out regions with their areas."""
        return {
            "source_regions": len(self.reasons),
            "dropped_regions": self.dropped,
            "dropped": [
                {"area_mm2": round(float(a), 1), "reason": r}
                for a, r in zip(self.areas_mm2, self.reasons, strict=True)
                if r != KEPT
            ],
        }


def has_choice(params: ScanParams) -> bool:
    """Whether ``params`` choose regions at all."""
    return params.min_region_mm2 > 0.0 or bool(params.skip_facets) or bool(params.only_facets)


def regions_of_facets(mesh: RefinedMesh, label: np.ndarray, facets: tuple[int, ...], part: Part | None = None) -> np.ndarray:
    """The region ids (sorted, unique) of the refined facets that came from input ``facets``.

    ``facets``: the input file's facet indices (``Part.source_facet``) when ``part`` is given, else
    ``Part.faces`` indices (the same when the part was made from arrays in canonical order)."""
    if not facets:
        return np.zeros(0, dtype=np.int64)
    wanted = np.asarray(facets, dtype=np.int64)
    hit = np.isin(mesh.parent, wanted if part is None else part.part_facets(wanted))
    ids = np.unique(label[hit])
    return ids[ids >= 0]


def select_regions(
    mesh: RefinedMesh, seg: Segmentation, params: ScanParams, part: Part | None = None
) -> tuple[Segmentation, RegionChoice]:
    """Apply the choice in ``params`` (min_region_mm2, skip_facets, only_facets) to ``seg``.

    ``part``: the Part ``mesh`` refines; with it the facets named are the input file's
    (``Part.source_facet``), as engineers give them. Returns the segmentation of the kept regions
    (renumbered in their order, left-out facets -1) and the :class:`RegionChoice`. Raises PlanError
    when the choice leaves nothing to scan or names a facet the part does not have.
    """
    r = seg.region_count
    if part is not None:
        n_input = part.source_facet_count
    else:
        n_input = int(mesh.parent.max()) + 1 if mesh.facet_count else 0
    named = params.skip_facets + params.only_facets
    if named and max(named) >= n_input:
        raise PlanError(
            f"facet {max(named)} is not on this part (it has {n_input:,} facets): the skipped or chosen "
            "faces belong to another part; clear the region choice"
        )
    labelled = seg.label >= 0
    areas = np.bincount(seg.label[labelled], weights=mesh.areas[labelled], minlength=r)
    reasons = np.full(r, KEPT, dtype=object)
    if params.only_facets:
        chosen = np.zeros(r, dtype=bool)
        chosen[regions_of_facets(mesh, seg.label, params.only_facets, part)] = True
        reasons[~chosen] = NOT_CHOSEN
    reasons[regions_of_facets(mesh, seg.label, params.skip_facets, part)] = SKIPPED
    reasons[(areas < params.min_region_mm2) & (reasons == KEPT)] = SMALL
    kept = reasons == KEPT
    if not kept.any():
        raise PlanError(
            f"nothing to scan: the region choice leaves out all {r} regions "
            f"(minimum area {params.min_region_mm2:g} mm^2, {len(params.skip_facets)} skipped faces, "
            f"{len(params.only_facets)} chosen faces); lower the minimum area or clear the choice"
        )
    new_id = np.full(r, -1, dtype=np.int64)
    new_id[kept] = np.arange(int(kept.sum()))
    label = np.where(labelled, new_id[np.maximum(seg.label, 0)], -1)
    choice = RegionChoice(
        source_label=seg.label, areas_mm2=areas, reasons=tuple(str(x) for x in reasons), new_id=new_id
    )
    if kept.all():
        return seg, choice
    selected = Segmentation(
        label=label,
        axes=seg.axes[kept].copy(),
        seeds=seg.seeds[kept].copy(),
        theta_max_deg=seg.theta_max_deg,
        rounds=seg.rounds,
        excluded=seg.excluded,
        merged=seg.merged,
    )
    return selected, choice
