"""The ``views`` planner's coverage report (plan.json's ``views`` section, the CLI line): what its kept
lines measure of the visible and scannable area and, per feature, what they do not and why."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import csgraph

from workbench.frames import unit
from workbench.part import RefinedMesh


@dataclass(frozen=True)
class Unscanned:
    """A feature (connected facets) the plan does not measure: refined facets, area (mm^2), centre
    (3,) mm, mean outward normal (3,), and why (``occluded``: no view within theta_T of its normals
    sees it past the part; ``housing``: some such view sees it past the part, but at every one the
    scanner's tool meets the part, so no robot can take it; ``left_out``: visible, but the lines kept
    reach the target without it)."""

    facets: np.ndarray
    area_mm2: float
    centre_mm: np.ndarray
    normal: np.ndarray
    reason: str

    def __post_init__(self) -> None:
        for a in (self.facets, self.centre_mm, self.normal):
            a.setflags(write=False)


@dataclass(frozen=True)
class Completion:
    """What the ``views`` planner knows of its coverage (planner's estimate, its sensor model).

    scannable_area_mm2: the non-fixture facets; visible_area_mm2: what any candidate view sees
    with the scanner's tool clear of the part;
    planned_area_mm2: what the kept lines measure; target: of the visible area; unscanned: per
    feature; candidates / kept: lines; thresholds: small region area, split gap; faces: with B-rep
    faces, the grouping units (``units``, ``whole_faces`` joined whole, ``seed_units`` that may
    open a view) and the faces split between views (``split_faces``, ``must_split``); runs: the
    completion runs (tilted views per round, the path length of each, the one kept); cover_target:
    the share of the visible area the cover aimed at (``target``, or less where the candidate lines
    cannot measure that much: ``views.REACH_TARGET`` of what they can; None: ``target``);
    measurable_area_mm2: the visible area some candidate line measures with its tool clear of the
    part (None: not recorded).
    """

    scannable_area_mm2: float
    visible_area_mm2: float
    planned_area_mm2: float
    target: float
    unscanned: tuple[Unscanned, ...]
    candidate_lines: int
    kept_lines: int
    views: int
    small_region_mm2: float
    split_gap_mm: float
    samples: int
    timings_ms: dict
    faces: dict = field(default_factory=dict)
    runs: dict = field(default_factory=dict)
    cover_target: float | None = None
    measurable_area_mm2: float | None = None
    #: distinct scanner orientations (layer axes) among the kept lines
    orientations: int | None = None

    def as_dict(self, feature_limit: int = 200) -> dict:
        """plan.json's ``views`` section (at most ``feature_limit`` unscanned features listed)."""
        by_reason: dict[str, float] = {}
        for u in self.unscanned:
            by_reason[u.reason] = by_reason.get(u.reason, 0.0) + u.area_mm2
        return {
            "views": self.views,
            **({} if self.orientations is None else {"orientations": self.orientations}),
            "scannable_area_mm2": round(self.scannable_area_mm2, 2),
            "visible_area_mm2": round(self.visible_area_mm2, 2),
            "planned_area_mm2": round(self.planned_area_mm2, 2),
            "planned_of_visible": round(self.planned_area_mm2 / max(self.visible_area_mm2, 1e-9), 6),
            "target_of_visible": self.target,
            **({} if self.measurable_area_mm2 is None else {"measurable_of_visible": round(
                self.measurable_area_mm2 / max(self.visible_area_mm2, 1e-9), 6)}),
            "cover_target_of_visible": round(self.target if self.cover_target is None else self.cover_target, 6),
            "candidate_lines": self.candidate_lines,
            "kept_lines": self.kept_lines,
            "small_region_mm2": round(self.small_region_mm2, 2),
            "split_gap_mm": round(self.split_gap_mm, 2),
            "samples": self.samples,
            "not_scanned_mm2": {k: round(v, 2) for k, v in by_reason.items()},
            "occluded_features": sum(1 for u in self.unscanned if u.reason == "occluded"),
            "not_scanned": [
                {"facets": int(len(u.facets)), "area_mm2": round(u.area_mm2, 3),
                 "centre_mm": np.round(u.centre_mm, 3).tolist(), "normal": np.round(u.normal, 4).tolist(),
                 "reason": u.reason}
                for u in self.unscanned[:feature_limit]
            ],  # fmt: skip
            **({"faces": self.faces} if self.faces else {}),
            **({"completion_runs": self.runs} if self.runs else {}),
        }

    def summary(self) -> str:
        """One line for the CLI."""
        return summary_line(self.as_dict(feature_limit=0))


def orientation_count(lines) -> int:
    """The distinct scanner orientations (layer axes, to 1e-6) of ``lines`` (LayerLines)."""
    if not len(lines):
        return 0
    axes = np.array([ll.frame.layer.axis for ll in lines], dtype=float)
    return int(len(np.unique(np.round(axes, 6), axis=0)))


def summary_line(doc: dict) -> str:
    """The CLI's line of plan.json's ``views`` section (:meth:`Completion.as_dict`)."""
    scannable = max(doc["scannable_area_mm2"], 1e-9)
    unscanned = doc["not_scanned_mm2"]
    measurable = doc.get("measurable_of_visible")
    short = (f" (lines with the tool clear of the part can measure {measurable:.1%} of it)"
             if measurable is not None and measurable < doc["target_of_visible"] else "")  # fmt: skip
    return (
        f"views: {doc['kept_lines']} of {doc['candidate_lines']} candidate lines kept"
        + (f", from {doc['orientations']} scanner orientations" if doc.get("orientations") is not None else "")
        + f" ({doc['views']} view{'' if doc['views'] == 1 else 's'} grouping regions); planned "
        f"coverage {doc['planned_of_visible']:.1%} of the visible area{short}; {doc['visible_area_mm2'] / scannable:.1%} of "
        f"the scannable area is visible; not scannable (occluded within theta_T): "
        f"{doc['occluded_features']} features, {unscanned.get('occluded', 0.0):.0f} mm^2"
        + (f"; seen only where the scanner's tool meets the part: {unscanned['housing']:.0f} mm^2"
           if unscanned.get("housing") else "")
    )


def features(mesh: RefinedMesh, facets: np.ndarray, reason: str) -> list[Unscanned]:
    """``facets`` (refined facet ids) as features, connected by edges, each with ``reason``; largest first."""
    if not len(facets):
        return []
    sub = mesh.adjacency[facets][:, facets]
    n, comp = csgraph.connected_components(sub, directed=False)
    out = []
    for c in range(n):
        f = facets[comp == c]
        a = mesh.areas[f]
        centre = (mesh.vertices[mesh.faces[f]].mean(axis=1) * a[:, None]).sum(axis=0) / max(a.sum(), 1e-300)
        out.append(Unscanned(facets=f, area_mm2=float(a.sum()), centre_mm=centre,
                             normal=unit(mesh.normals[f].T @ a), reason=reason))  # fmt: skip
    out.sort(key=lambda u: -u.area_mm2)
    return out


def unscanned_features(mesh: RefinedMesh, missing: np.ndarray, samples, visible: np.ndarray,
                       tool_only: np.ndarray) -> list[Unscanned]:
    """The facets ``missing`` (no kept line measures them) as features: ``left_out`` where a sample
    of the facet is ``visible`` (mask over ``samples``), ``housing`` where one is seen only from views
    whose tool meets the part (``tool_only``: sample ids), else ``occluded``; a pooled facet
    (:mod:`workbench.plan.pooled`) as its run's sample."""
    from workbench.plan.pooled import spread_visible

    def per_facet(ids: np.ndarray) -> np.ndarray:
        return spread_visible(np.bincount(samples.facet[ids], minlength=mesh.facet_count) > 0, samples)

    vis_f = per_facet(np.flatnonzero(visible))
    tool_f = per_facet(np.asarray(tool_only, dtype=np.int64)) & ~vis_f
    v, t = vis_f[missing], tool_f[missing]
    return (features(mesh, missing[~v & ~t], "occluded") + features(mesh, missing[t], "housing")
            + features(mesh, missing[v], "left_out"))
