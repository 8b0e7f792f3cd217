"""The ``faces`` section of plan.json for a part read from STEP/IGES: its B-rep faces by type with
their size, the hole walls and blends by face, the view seeds, and which regions each face fell in."""

from __future__ import annotations

from typing import Any

import numpy as np

from workbench.cad.faces import (
    BLEND,
    FACE_TYPES,
    HOLE_WALL,
    ROLES,
    VIEW_SEED,
    FaceRules,
    classify_faces,
    face_geometry,
)
from workbench.plan.faceviews import must_split


def _f(x: Any, digits: int = 3) -> Any:
    """Rounded float, None for NaN (JSON has no NaN)."""
    x = float(x)
    return None if not np.isfinite(x) else round(x, digits)


def _v(v: np.ndarray, digits: int = 6) -> list | None:
    v = np.asarray(v, dtype=float)
    return None if not np.all(np.isfinite(v)) else [round(float(c), digits) for c in v]


def faces_report(part, plan) -> dict[str, Any] | None:
    """plan.json's ``faces`` section for ``part`` (``plan.part``) planned as ``plan``; None for a
    part without B-rep faces (a mesh file)."""
    brep = part.brep
    if brep is None:
        return None
    geo = face_geometry(part.vertices, part.faces, brep)
    rules = FaceRules.from_params(plan.params)
    role = classify_faces(geo, brep, rules)
    F = brep.face_count
    # Regions of each face's refined facets (-1: fixture-facing, not scanned).
    fid = np.asarray(plan.mesh.face_id) if plan.mesh.face_id is not None else np.asarray(brep.face_id)[plan.mesh.parent]
    label = np.asarray(plan.segmentation.label)
    pairs = np.unique(np.stack([fid, label], axis=1), axis=0)
    regions = [pairs[(pairs[:, 0] == f) & (pairs[:, 1] >= 0), 1].tolist() for f in range(F)]
    visible = rules.visible_depth_mm(np.nan_to_num(brep.radius))
    faces = []
    for f in range(F):
        t = FACE_TYPES[brep.types[f]]
        row: dict[str, Any] = {
            "id": f, "type": t, "role": ROLES[role[f]], "solid": int(brep.solid[f]),
            "area_mm2": _f(geo.area_mm2[f], 2), "size_mm": _f(geo.size_mm[f], 2),
            "regions": regions[f],
        }  # fmt: skip
        if t == "plane":
            row.update(normal=_v(brep.axis[f]), origin_mm=_v(brep.origin[f], 3))
        elif t in ("cylinder", "cone", "torus"):
            row.update(axis=_v(brep.axis[f]), centre_mm=_v(geo.centre_mm[f], 3), radius_mm=_f(brep.radius[f]),
                       concave=bool(geo.concave[f]))  # fmt: skip
            if t != "torus":
                row.update(depth_mm=_f(geo.depth_mm[f]), span_deg=_f(geo.span_deg[f], 1))
            if t == "cone":
                row["half_angle_deg"] = _f(brep.half_angle_deg[f])
            if t == "torus":
                row["minor_radius_mm"] = _f(brep.minor_radius[f])
        elif t == "sphere":
            row.update(centre_mm=_v(brep.origin[f], 3), radius_mm=_f(brep.radius[f]))
        faces.append(row)
    by_type = {}
    for k, name in enumerate(FACE_TYPES):
        mine = brep.types == k
        if mine.any():
            by_type[name] = {"count": int(mine.sum()), "area_mm2": _f(geo.area_mm2[mine].sum(), 2),
                             "faces": np.flatnonzero(mine).tolist()}  # fmt: skip
    holes = [
        {"face": f, "type": FACE_TYPES[brep.types[f]], "radius_mm": _f(brep.radius[f]), "depth_mm": _f(geo.depth_mm[f]),
         "visible_depth_mm": _f(visible[f]), "min_visible_radius_mm": _f(rules.min_visible_radius_mm(geo.depth_mm[f])),
         "area_mm2": _f(geo.area_mm2[f], 2), "axis": _v(brep.axis[f]),
         "centre_mm": _v(geo.centre_mm[f], 3)}
        for f in np.flatnonzero(role == HOLE_WALL).tolist()
    ]  # fmt: skip
    blends = []
    for f in np.flatnonzero(role == BLEND).tolist():
        r = brep.minor_radius[f] if FACE_TYPES[brep.types[f]] == "torus" else brep.radius[f]
        blends.append({"face": f, "type": FACE_TYPES[brep.types[f]], "radius_mm": _f(r), "span_deg": _f(geo.span_deg[f], 1),
                       "concave": bool(geo.concave[f]), "area_mm2": _f(geo.area_mm2[f], 2),
                       "between_faces": geo.neighbours[f].tolist()})  # fmt: skip
    scanned = [f for f in range(F) if regions[f]]
    split = [f for f in scanned if len(regions[f]) > 1]
    must = must_split(plan.mesh, label, plan.segmentation.axes, plan.params.theta_t_deg, F)
    needless = [f for f in split if not must[f]]
    seeds = np.flatnonzero(role == VIEW_SEED)
    return {
        "source": {
            "format": brep.source_format, "file_unit": brep.file_unit, "tolerance_mm": float(brep.tolerance_mm),
            "solids": brep.solid_count, "solids_planned": sorted({int(s) for s in brep.solid}),
            "solid_names": list(brep.solid_names),
        },
        "rules": {
            "visible_depth_per_radius": _f(rules.visible_depth_per_radius, 4),
            "max_visible_depth_mm": _f(rules.max_visible_depth_mm, 2),
            "blend_arc_mm": _f(rules.blend_arc_mm, 2), "small_feature_mm": _f(rules.small_feature_mm, 2),
        },
        "count": F,
        "by_type": by_type,
        "by_role": {name: int(np.count_nonzero(role == k)) for k, name in enumerate(ROLES)},
        "view_seeds": seeds.tolist(),
        "hole_walls": holes,
        "blends": blends,
        "scanned_faces": len(scanned),
        "faces_split_between_regions": split,
        # Split although one region's axis is within theta_T of every normal of the face (the
        # ``views`` planner on faces leaves none: workbench.plan.faceviews).
        "faces_split_without_need": needless,
        "faces": faces,
    }  # fmt: skip


def faces_summary_lines(doc: dict) -> list[str]:
    """The CLI's lines of plan.json's ``faces`` section (:func:`faces_report`): the faces by type,
    the hole walls and blends by face with their size, the faces split between regions."""
    types = ", ".join(f"{v['count']} {k}" for k, v in doc["by_type"].items())
    src = doc["source"]
    lines = [f"B-rep faces ({src['format']}, {src['file_unit']}): {doc['count']} ({types}); "
             f"{len(doc['view_seeds'])} seed views, {len(doc['hole_walls'])} hole walls, {len(doc['blends'])} blends"]  # fmt: skip
    for h in doc["hole_walls"][:10]:
        r_min = h["min_visible_radius_mm"]
        full = "no radius shows it to the bottom" if r_min is None else f"fully visible from r {r_min:g} mm"
        lines.append(f"  hole wall: face {h['face']} {h['type']} r {h['radius_mm']:g} mm, depth {h['depth_mm']:g} mm "
                     f"(seen to {h['visible_depth_mm']:g} mm; {full})")  # fmt: skip
    for b in doc["blends"][:10]:
        r = "" if b["radius_mm"] is None else f" r {b['radius_mm']:g} mm,"
        lines.append(f"  blend: face {b['face']} {b['type']}{r} {b['area_mm2']:g} mm^2 between faces "
                     f"{', '.join(str(n) for n in b['between_faces'])}")  # fmt: skip
    more = max(len(doc["hole_walls"]) - 10, 0) + max(len(doc["blends"]) - 10, 0)
    if more:
        lines.append(f"  ... and {more} more hole walls and blends (plan.json 'faces')")
    needless = doc.get("faces_split_without_need", [])
    lines.append(f"faces split between regions: {len(doc['faces_split_between_regions'])}, "
                 f"of them {len(needless)} without need")  # fmt: skip
    return lines
