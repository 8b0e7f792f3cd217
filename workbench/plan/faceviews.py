"""The ``views`` planner on a part's B-rep faces (a STEP/IGES part; a mesh part never comes here).

Without faces the views are grouped from the article's regions, which cut a face wherever the
region growth happened to stop. With faces the grouping works on **units**:

- a face whose every normal lies within theta_T of its area-weighted mean normal (every plane; a
  cylinder, cone or fillet turning at most 2 theta_T) is one unit: it joins a view whole;
- a face that cannot be seen from one orientation (its normals spread wider than that: a hole
  wall, a boss, a fillet turning further) keeps the article's division: one unit per region of it.

Only units of faces classified ``view_seed`` (``workbench.cad.faces.classify_faces``: planes and
cylinders larger than a blend) and not small (the planner's small-region area) open views; hole
walls, blends and small features join a compatible view or stay candidates for the completion.

After the cover, every facet is labelled with the view whose kept lines measure most of it; a
face is then given whole to one view, the one measuring most of it among the views whose axis is
within theta_T of all its normals (its measured facets; what no line measures stays unscanned).
A face stays split between views only when it **must**: no kept view has every normal of the
face within theta_T of its axis and measures part of it (:func:`must_split`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from workbench.params import ScanParams
from workbench.part import Part, RefinedMesh


@dataclass(frozen=True, eq=False)
class FaceUnits:
    """The units the view grouping works on (see the module).

    label (m,): unit of each refined facet (-1 where the region label is -1); may_seed (U,) bool:
    the unit may open a view; face (U,): the B-rep face of each unit; whole (F,) bool: the face is
    one unit (within theta_T of its mean normal); role (F,): ``classify_faces`` role per face.
    """

    label: np.ndarray
    may_seed: np.ndarray
    face: np.ndarray
    whole: np.ndarray
    role: np.ndarray

    def __post_init__(self) -> None:
        for a in (self.label, self.may_seed, self.face, self.whole, self.role):
            a.setflags(write=False)


def face_roles(part: Part, params: ScanParams) -> np.ndarray:
    """(F,) ``classify_faces`` role of every B-rep face of ``part`` (indexing cad.faces.ROLES)."""
    from workbench.cad.faces import FaceRules, classify_faces, face_geometry

    geo = face_geometry(part.vertices, part.faces, part.brep)
    return classify_faces(geo, part.brep, FaceRules.from_params(params))


def fits_one_view(mesh: RefinedMesh, facets: np.ndarray, face_id: np.ndarray, theta_t_deg: float,
                  face_count: int) -> np.ndarray:  # fmt: skip
    """(F,) bool: every normal of the face's ``facets`` is within theta_T of its area-weighted mean
    normal (faces without such facets: False)."""
    fid = face_id[facets]
    n = mesh.normals[facets]
    a = mesh.areas[facets]
    mean = np.zeros((face_count, 3))
    np.add.at(mean, fid, n * a[:, None])
    norm = np.linalg.norm(mean, axis=1)
    axis = mean / np.maximum(norm, 1e-300)[:, None]
    least = np.full(face_count, np.inf)
    np.minimum.at(least, fid, np.einsum("ij,ij->i", n, axis[fid]))
    return np.isfinite(least) & (norm > 1e-9) & (least >= math.cos(math.radians(theta_t_deg)) - 1e-12)


def face_units(part: Part, mesh: RefinedMesh, region_label: np.ndarray, params: ScanParams,
               small_mm2: float) -> FaceUnits:  # fmt: skip
    """The grouping units of a part with B-rep faces (see the module); ``region_label`` (m,) the
    article's regions after the region choice (-1: not scanned)."""
    from workbench.cad.faces import VIEW_SEED

    F = part.brep.face_count
    fid = np.asarray(mesh.face_id)
    scanned = np.flatnonzero(region_label >= 0)
    whole = fits_one_view(mesh, scanned, fid, params.theta_t_deg, F)
    role = face_roles(part, params)
    key_region = np.where(whole[fid[scanned]], -1, region_label[scanned])
    keys, inv = np.unique(np.stack([fid[scanned], key_region], axis=1), axis=0, return_inverse=True)
    label = np.full(mesh.facet_count, -1, dtype=np.int64)
    label[scanned] = inv.reshape(-1)
    area = np.bincount(inv.reshape(-1), weights=mesh.areas[scanned], minlength=len(keys))
    may_seed = (role[keys[:, 0]] == VIEW_SEED) & (area >= small_mm2)
    return FaceUnits(label=label, may_seed=may_seed, face=keys[:, 0].copy(), whole=whole, role=role)


def whole_face_labels(mesh: RefinedMesh, label: np.ndarray, measured: np.ndarray, axes: np.ndarray,
                      theta_t_deg: float, face_count: int) -> np.ndarray:  # fmt: skip
    """Facet labels (m,) with each face given whole to one view where it can be (see the module).

    ``label`` (m,): view per facet (-1: measured by no kept line); ``measured`` (m, R): sample
    weight each view's kept lines measure per facet; ``axes`` (R, 3) the views' axes.
    """
    out = label.copy()
    fid = np.asarray(mesh.face_id)
    done = np.flatnonzero(label >= 0)
    if not len(done) or not len(axes):
        return out
    cos_limit = math.cos(math.radians(theta_t_deg)) - 1e-12
    admits = admitting_views(mesh, fid, axes, cos_limit, face_count)  # (F, R)
    per_face = np.zeros((face_count, len(axes)))
    np.add.at(per_face, fid, measured)
    score = np.where(admits & (per_face > 0), per_face, -1.0)
    best = np.argmax(score, axis=1)
    ok = score[np.arange(face_count), best] > 0
    take = done[ok[fid[done]]]
    out[take] = best[fid[take]]
    return out


def admitting_views(mesh: RefinedMesh, fid: np.ndarray, axes: np.ndarray, cos_limit: float,
                    face_count: int) -> np.ndarray:  # fmt: skip
    """(F, R) bool: every normal of face f (all its refined facets) is within theta_T of axis r."""
    cos = mesh.normals @ np.asarray(axes, float).reshape(-1, 3).T  # (m, R)
    least = np.full((face_count, cos.shape[1]), np.inf)
    np.minimum.at(least, fid, cos)
    return np.isfinite(least) & (least >= cos_limit)


def must_split(mesh: RefinedMesh, label: np.ndarray, axes: np.ndarray, theta_t_deg: float,
               face_count: int) -> np.ndarray:  # fmt: skip
    """(F,) bool: the face may be split between views, because no view labelled on it has every
    normal of the face within theta_T of its axis (the definition the planner keeps)."""
    fid = np.asarray(mesh.face_id)
    admits = admitting_views(mesh, fid, axes, math.cos(math.radians(theta_t_deg)) - 1e-12, face_count)
    on_face = np.zeros_like(admits)
    lab = label >= 0
    on_face[fid[lab], label[lab]] = True
    return ~(admits & on_face).any(axis=1)



def face_split_report(mesh: RefinedMesh, label: np.ndarray, axes: np.ndarray, theta_t_deg: float,
                      units: FaceUnits) -> dict:  # fmt: skip
    """The ``views`` section's ``faces`` entry: units, whole faces, seed units, faces split between
    views (``label`` (m,), ``axes`` (R, 3)) and of those the ones that must be (:func:`must_split`)."""
    F = len(units.whole)
    fid = np.asarray(mesh.face_id)
    lab = label >= 0
    pairs = np.unique(np.stack([fid[lab], label[lab]], axis=1), axis=0)
    split = np.flatnonzero(np.bincount(pairs[:, 0], minlength=F) > 1) if len(pairs) else np.zeros(0, np.int64)
    must = must_split(mesh, label, axes, theta_t_deg, F)
    return {"units": int(len(units.face)), "whole_faces": int(units.whole.sum()),
            "seed_units": int(units.may_seed.sum()), "split_faces": split.tolist(),
            "must_split": [int(f) for f in split if must[f]]}  # fmt: skip


def keep_if_better(with_faces, triangles_only, path_mm) -> tuple[object, dict]:
    """The ``views`` result to keep of one planned on the B-rep faces and one on the triangles only
    (the STL's plan): the faces' plan only where it is no longer (``path_mm(result)``, scan plus
    transit) and measures no less (the planner's own estimate, ``completion.planned_area_mm2``),
    else the triangles'. The face knowledge then never makes the plan worse by the planner's figures.

    Both are ``views`` completion results (``.completion``: a ``Completion``). Returns (the one
    kept, the ``faces`` entry of plan.json's ``views`` section: ``faces_used`` and both figures).
    """
    figures = {}
    for name, result in (("with_faces", with_faces), ("triangles_only", triangles_only)):
        figures[name] = {"path_mm": round(float(path_mm(result)), 1),
                         "planned_area_mm2": round(float(result.completion.planned_area_mm2), 2)}  # fmt: skip
    a, b = with_faces, triangles_only
    # (to the report's rounding: a tie in the figures shown is a tie)
    used = (figures["with_faces"]["path_mm"] <= figures["triangles_only"]["path_mm"]
            and a.completion.planned_area_mm2 >= b.completion.planned_area_mm2 - 1e-9)  # fmt: skip
    entry = {"faces_used": bool(used), **figures, **(a if used else b).completion.faces}
    return (a if used else b), entry
