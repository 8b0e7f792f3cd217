"""plan.json: the core's report of a Plan (:func:`plan_report`) and the robot's part (:func:`robot_report`)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from workbench.frames import angle_between_deg
from workbench.part import facet_areas, facet_normals, fixture_facets
from workbench.plan.pipeline import Plan

if TYPE_CHECKING:  # the robot libraries load only when a program is written
    from workbench.robot.program import RobotProgram

def _r(x: Any, digits: int = 4) -> Any:
    """Round floats (and arrays, as nested lists) for JSON."""
    if isinstance(x, np.ndarray):
        return np.round(x.astype(float), digits).tolist()
    if isinstance(x, float | np.floating):
        return round(float(x), digits)
    return x


def plan_totals(plan: Plan) -> dict[str, Any]:
    """The summary figures of a plan (also used by the bench and the UI)."""
    path = plan.path
    return {
        "regions": plan.segmentation.region_count,
        "layers": len(plan.layers.layers),
        "lines": int(sum(ll.count for ll in plan.lines)),
        "viewpoints": plan.viewpoints.count,
        "poses": int(len(path.kind)),
        "scan_length_mm": _r(path.scan_length_mm, 2),
        "transit_length_mm": _r(path.transit_length_mm, 2),
        "path_length_mm": _r(path.path_length_mm, 2),
        "scan_speed_mm_s": _r(plan.params.scan_speed_mm_s, 3),
        "scan_time_s": _r(plan.scan_time_s, 3),
        **({"gated_length_mm": _r(path.gated_length_mm, 2)} if path.gated_length_mm > 0 else {}),
    }


def efficiency(plan: Plan) -> dict[str, float]:
    """Scan efficiency (line length x w / projected scannable area) and the scan-time lower bound.

    The projected area is each layer's pieces projected on its own plane (area x cos of the angle
    to the axis): the area the lines have to sweep. The lower bound sweeps exactly that area with
    a line of width w at the scan speed, with no overlap.
    """
    projected = 0.0
    for layer in plan.layers.layers:
        tri = layer.triangles
        projected += float(np.sum(facet_areas(tri) * (facet_normals(tri) @ layer.axis)))
    p = plan.params
    line_length = plan.path.scan_length_mm
    return {
        "projected_area_mm2": _r(projected, 1),
        "scan_efficiency": _r(line_length * p.scan_width_mm / projected if projected > 0 else 0.0, 4),
        "scan_time_lower_bound_s": _r(projected / p.scan_width_mm / p.scan_speed_mm_s, 3),
    }


def _turn_deg(frame) -> float:
    """Angle (deg, 0..180) from the minimum rectangle's long side to the lines' direction."""
    a, b = frame.min_rect.long_dir, frame.rect.long_dir
    return float(np.degrees(np.arctan2(a[0] * b[1] - a[1] * b[0], a @ b)) % 180.0)


def excluded_part_facets(plan: Plan) -> np.ndarray:
    """Mask (n,) of the *input* facets (``Part.faces``) excluded as fixture-facing: the one
    definition of the excluded-facet count of plan.json, the CLI summary and the browser."""
    part = plan.part
    if plan.params.scan_all:
        return np.zeros(part.facet_count, dtype=bool)
    return fixture_facets(facet_normals(part.vertices[part.faces]))


def plan_report(plan: Plan) -> dict[str, Any]:
    """The whole plan.json document as a dict."""
    part, mesh, seg = plan.part, plan.mesh, plan.segmentation
    part_areas = facet_areas(part.vertices[part.faces])
    excluded = excluded_part_facets(plan)
    rep = part.report
    regions = []
    layer_index = {id(layer): k for k, layer in enumerate(plan.layers.layers)}
    for r in range(seg.region_count):
        facets = seg.facets_of(r)
        axis = seg.axes[r]
        layers = []
        for layer in plan.layers.of_region(r):
            k = layer_index[id(layer)]
            frame, lines = plan.frames[k], plan.lines[k]
            first, count = plan.viewpoints.line_first[k], plan.viewpoints.line_count[k]
            off = plan.params.standoff_mm * axis
            lo, hi = layer.window_mm
            mid = layer.mid_height_mm
            layers.append(
                {
                    "index": layer.index,
                    "depth_window_mm": [_r(lo), _r(hi)],
                    "standoff_window_mm": [
                        _r(plan.params.standoff_mm - (hi - mid)),
                        _r(plan.params.standoff_mm + (mid - lo)),
                    ],
                    "pieces": int(len(layer.triangles)),
                    "area_mm2": _r(layer.area_mm2, 2),
                    "plane_origin_mm": _r(frame.origin),
                    "rectangle": {
                        "corners_mm": _r(frame.to_part(frame.min_rect.corners)),
                        "length_mm": _r(frame.min_rect.length_mm),
                        "width_mm": _r(frame.min_rect.width_mm),
                    },
                    "line_rectangle": {
                        "corners_mm": _r(frame.corners_mm),
                        "along_lines_mm": _r(frame.rect.length_mm),
                        "across_lines_mm": _r(frame.rect.width_mm),
                        "turned_from_minimum_deg": _r(_turn_deg(frame), 2),
                    },
                    "scanner_axes": {
                        "x": _r(frame.R_part_scanner[:, 0], 6),
                        "y": _r(frame.R_part_scanner[:, 1], 6),
                        "z": _r(frame.R_part_scanner[:, 2], 6),
                    },
                    "effective_width_mm": _r(lines.effective_width_mm),
                    "lines": [
                        {
                            "start_mm": _r(plan.viewpoints.positions[first[i]]),
                            "end_mm": _r(plan.viewpoints.positions[first[i] + count[i] - 1]),
                            "plane_start_mm": _r(lines.starts[i]),
                            "plane_end_mm": _r(lines.ends[i]),
                            "viewpoints": int(count[i]),
                        }
                        for i in range(lines.count)
                    ],
                    "viewpoints": int(count.sum()),
                    "viewpoint_offset_mm": _r(off),
                }
            )
        regions.append(
            {
                "id": r,
                "facets": int(len(facets)),
                "area_mm2": _r(float(mesh.areas[facets].sum()), 2),
                "axis": _r(axis, 6),
                "seed_facet": int(seg.seeds[r]),
                # A view's facets may all be attributed to other views (views method): no angle then.
                "max_angle_to_axis_deg": (
                    _r(float(angle_between_deg(mesh.normals[facets], axis).max()), 3) if len(facets) else None
                ),
                "depth_spread_mm": _r(float(plan.layers.depth_spread_mm[r]), 3),
                "layers": layers,
            }
        )
    return {
        "part": {
            "file": part.source,
            "name": part.name,
            "units": part.units,
            "scale": part.scale,
            "facets": part.facet_count,
            "input_facets": rep.input_facets,
            "refined_facets": mesh.facet_count,
            "refinement_rounds": mesh.rounds,
            "area_mm2": _r(float(part_areas.sum()), 2),
            "scannable_area_mm2": _r(float(part_areas[~excluded].sum()), 2),
            "excluded_facets": int(excluded.sum()),
            "extents_mm": _r(part.extents_mm, 3),
            "mesh": {
                "watertight": rep.watertight,
                "components": rep.components,
                "open_edges": rep.open_edges,
                "nonmanifold_edges": rep.nonmanifold_edges,
                "degenerate_dropped": rep.degenerate_dropped,
                "duplicate_dropped": rep.duplicate_dropped,
                "winding_flipped": rep.winding_flipped,
            },
            "warnings": list(rep.warnings),
        },
        "params": plan.params.as_dict(),
        "method": {
            "planner": plan.method,
            "theta_max_deg": _r(seg.theta_max_deg, 3),
            "division_rounds": seg.rounds,
            "regions_merged": seg.merged,
            "facets_split_at_layers": plan.layers.split_facets,
            "region_choice": plan.choice.as_dict() if plan.choice is not None else None,
        },
        "regions": regions,
        "path": {
            "order": [[plan.layers.layers[k].region, plan.layers.layers[k].index] for k in plan.path.order],
            "corner_variants": list(plan.path.variants),
        },
        **({"views": plan.completion.as_dict()} if plan.completion is not None else {}),
        **({"housing": plan.housing.as_dict()} if plan.housing is not None else {}),
        "totals": plan_totals(plan),
        "efficiency": efficiency(plan),
        "timings_ms": {k: _r(v, 2) for k, v in plan.timings_ms.items()},
    }


def rapid_supported(program: RobotProgram) -> tuple[bool, str]:
    """Whether :mod:`workbench.export.rapid` can write this program, and why not (a sentence)."""
    if "abb" not in program.robot_name.lower():
        return False, (
            f"RAPID export is for ABB robots only; {program.robot_name!r} gets program.csv only"
        )
    if not program.has_confdata:
        return False, (
            f"RAPID export needs ABB confdata, computed from the arm's closed-form (OPW) parameters, "
            f"which the cell of {program.robot_name!r} does not give; program.csv only"
        )
    return True, ""


def robot_report(program: RobotProgram) -> dict[str, Any]:
    """The robot's part of plan.json: ``frames`` (4x4, mm), ``robot`` and ``timing`` (s)."""

    def m(T: np.ndarray) -> list:
        """A 4x4 pose as nested lists, rounded to 1e-6 mm."""
        return np.round(np.asarray(T, dtype=float), 6).tolist()

    c = program.counts
    return {
        "frames": {"T_base_part": m(program.T_base_part), "T_flange_scanner": m(program.T_flange_scanner),
                   "units": "mm"},  # fmt: skip
        "robot": {
            "name": program.robot_name,
            "urdf": program.urdf_path,
            "cell": program.cell_file,
            "tool_frame": program.tool_frame,
            "joints": list(program.joint_names),
            "reachable_fraction": round(program.reachable_fraction, 6),
            "unreachable": c["unreachable"],
            "colliding": c["colliding"],
            "colliding_poses": c["colliding_poses"],
            "colliding_moves": c["colliding_moves"],
            "near_singular": c["near_singular"],
            "near_limit": c["near_limit"],
            "counts": dict(c),
            "updates": list(program.updates),
            "unreachable_lines": [dict(r) for r in program.unreachable_lines],
            "problems": list(program.unreachable),
            "warnings": list(program.warnings),
            "rapid": rapid_supported(program)[0],
            "scanning": {
                "run_in_mm": round(float(getattr(program, "run_in_mm", 0.0)), 3),
                "run_ins_shortened": int(c.get("run_ins_shortened", 0)),
                "trigger_lag_ms": float(getattr(program, "trigger_lag_ms", 0.0)),
                "scan_speed_mm_s": float(program.scan_speed_mm_s),
                "note": "each line runs from a run-in to a run-out off the part (the scan speed's ramp from rest "
                        "plus a margin): constant speed over the part; the trigger is on over the line's "
                        "trigger-on poses only",
            },
        },
        "timing": {
            "scan_s": program.timing["scan_s"],
            "transit_s": program.timing["transit_s"],
            "cycle_s": program.timing["cycle_s"],
            "breakdown_s": program.timing.get("breakdown_s"),
            "acceleration_assumption": program.timing["acceleration_assumption"],
        },
    }
