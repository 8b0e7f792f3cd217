"""Gap filling (beyond the article): extra short scan lines for the areas a program leaves unmeasured.

Round by round: simulate the program (robot stages of the current plan), measure the coverage; if
it is below the target, take the facets with unmeasured area that no earlier round targeted, and
plan lines for them with the planner's own stages:

1. The gap facets are split into connected patches (the refined mesh's edge adjacency), and each
   patch into groups whose normals lie within the measurable angle of the group's area-weighted
   mean normal (the planner's step 3, :func:`workbench.plan.segment.trim_region`, repeated until
   every gap facet is in a group). The measurable angle is the scanner's direction-angle limit
   (with ``angle_reference="ray"`` less half the fan angle, so the fan's edges also qualify).
2. Views past occluders (:func:`choose_views`): a group its mean normal does not see entirely
   (samples whose segment to the laser source, H along the axis, crosses the part) is split among
   up to 4 view axes, its mean normal or tilts of it by 0.5 and 0.85 x the angle limit in 8
   directions, chosen greedily by the unseen area each sees (every facet stays within the angle
   limit of its axis). Facets no candidate sees are left out. So the floor under an overhang is
   scanned from the sides, as far as the angle limit allows.
3. Each group becomes a pseudo-region with its own orientation (Sz = -its axis) and its own
   depth: :func:`workbench.plan.layers.build_layers` cuts it into depth layers around the group's
   own heights, :func:`workbench.plan.rectangles.fit_layer` fits its rectangle,
   :func:`workbench.plan.lines.scan_lines` lays lines over just the gap (so they are short).
4. The old and new lines are sampled into viewpoints (:func:`sample_viewpoints`) and ordered into
   one path (:func:`build_path`), so the transit between old and new layers is optimised as before.
   The gap facets are relabelled to their new region (they are the regions these lines are for);
   the plan's other stages are kept.

Stops when the coverage reaches the target (default 99.5%), when a round gains less than 1e-6 of
the area (that round's lines are then dropped again), when no new gap facet is left, when no view
sees the gaps, or after ``max_rounds`` rounds. Facets the robot cannot reach with any orientation stay unmeasured and are
reported.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from workbench.progress import Progress, no_progress
from workbench.sim.coverage import REASONS, Coverage, measure_coverage
from workbench.sim.scanner import LineScanner, RayCaster, simulate_program

#: A round must gain at least this fraction of the scannable area to count as progress.
MIN_GAIN = 1e-6
#: Facets with less unmeasured area than this (mm^2) are not worth a line.
MIN_GAP_MM2 = 0.5


def gap_groups(mesh, facets: np.ndarray, limit_deg: float) -> list[tuple[np.ndarray, np.ndarray, int]]:
    """Split gap facets into connected groups within ``limit_deg`` of their mean normal.

    Returns [(facets, axis, seed)], largest first.
    """
    from scipy.sparse import csgraph

    from workbench.plan.segment import trim_region

    pool = np.asarray(sorted(set(int(f) for f in facets)), dtype=np.int64)
    groups = []
    while len(pool):
        sub = mesh.adjacency[pool][:, pool]
        _, comp = csgraph.connected_components(sub, directed=False)
        biggest = np.argmax(np.bincount(comp, weights=mesh.areas[pool]))
        members = pool[comp == biggest]
        axis = mesh.normals[members].T @ mesh.areas[members]
        axis /= max(np.linalg.norm(axis), 1e-300)
        closeness = mesh.normals[members] @ axis
        seed = int(members[np.argmax(closeness)])
        kept, axis = trim_region(mesh, members, seed, limit_deg)
        groups.append((kept, axis, seed))
        pool = np.setdiff1d(pool, kept)
    groups.sort(key=lambda g: -float(mesh.areas[g[0]].sum()))
    return groups


def view_axes(axis: np.ndarray, limit_deg: float, tilts=(0.5, 0.85), azimuths: int = 8) -> np.ndarray:
    """Candidate view axes of a gap group (K, 3): its mean normal first, then the normal tilted by
    ``tilts`` x the angle limit towards ``azimuths`` directions (the core's :func:`tilted_axes`)."""
    from workbench.plan.visibility import tilted_axes

    return tilted_axes(axis, limit_deg, tilts, azimuths)


def choose_views(
    mesh, groups: list[tuple[np.ndarray, np.ndarray, int]], caster: RayCaster, limit_deg: float,
    standoff_mm: float, max_views: int = 4, seed: int = 0,
) -> list[tuple[np.ndarray, np.ndarray, int]]:  # fmt: skip
    """Views that see past occluders: each group's facets are split among up to ``max_views`` view
    axes (its mean normal or tilts of it within the angle limit, :func:`view_axes`).

    The group is sampled (~2 mm); a sample is visible along an axis when the segment from it to the
    point H along the axis (where the laser source sits) is free of the part, and its facet is within
    the angle limit of the axis. Greedily, the axis that sees the most still-unseen area is taken,
    with the facets it sees for the most part, until no axis adds 5% of the group's area. A group
    its mean normal sees entirely stays as it is; facets no axis sees are left out (no line would
    measure them).
    """
    from workbench.sim.coverage import sample_surface

    cos_limit = np.cos(np.radians(limit_deg)) - 1e-9
    out = []
    for facets, axis, seed_facet in groups:
        samples = sample_surface(mesh.vertices, mesh.faces, facets, spacing_mm=2.0, seed=seed, min_per_facet=3)
        axes = view_axes(axis, limit_deg)
        S, K = len(samples.points), len(axes)
        eligible = (mesh.normals[samples.facet] @ axes.T) >= cos_limit  # (S, K)
        sources = samples.points[:, None, :] + standoff_mm * axes[None, :, :]
        targets = np.repeat(samples.points[:, None, :], K, axis=1)
        own = np.repeat(samples.facet[:, None], K, axis=1)
        blocked = caster.blocked(sources.reshape(-1, 3), targets.reshape(-1, 3), own.ravel()).reshape(S, K)
        visible = eligible & ~blocked
        if visible[:, 0].all():
            out.append((facets, axis, seed_facet))
            continue
        order = np.argsort(facets)
        local = order[np.searchsorted(facets[order], samples.facet)]  # each sample's place in ``facets``
        w = samples.weight
        area = float(w.sum())
        seen = np.zeros(S, dtype=bool)
        free = np.ones(len(facets), dtype=bool)  # facets not yet given to a view
        for _ in range(max_views):
            gain = (w[:, None] * (visible & ~seen[:, None] & free[local][:, None])).sum(axis=0)
            k = int(np.argmax(gain))
            if gain[k] < max(0.05 * area, MIN_GAP_MM2):
                break
            # Facets whose samples this axis sees for the most part (by area) go to it.
            vis_f = np.bincount(local, weights=w * visible[:, k], minlength=len(facets))
            all_f = np.bincount(local, weights=w, minlength=len(facets))
            take = free & (vis_f >= 0.5 * all_f) & ((mesh.normals[facets] @ axes[k]) >= cos_limit)
            if not take.any():
                break
            mine = facets[take]
            out.append((mine, axes[k], int(mine[np.argmax(mesh.normals[mine] @ axes[k])])))
            free &= ~take
            seen |= take[local]
    out.sort(key=lambda g: -float(mesh.areas[g[0]].sum()))
    return out


def extend_plan(plan, groups: list[tuple[np.ndarray, np.ndarray, int]]):
    """The plan with extra regions (one per gap group), their layers, rectangles and lines, and a
    new path over all layers. Returns (plan, records of the added regions)."""
    from workbench.plan.clearance import clearance_of
    from workbench.plan.layers import Layers, build_layers
    from workbench.plan.lines import sample_viewpoints, scan_lines
    from workbench.plan.path import build_path
    from workbench.plan.rectangles import fit_layer
    from workbench.plan.segment import Segmentation

    t0 = time.perf_counter()
    mesh, seg, params = plan.mesh, plan.segmentation, plan.params
    m = mesh.facet_count
    r0 = seg.region_count
    pseudo_label = np.full(m, -1, dtype=np.int64)
    for g, (facets, _, _) in enumerate(groups):
        pseudo_label[facets] = g
    pseudo = Segmentation(
        label=pseudo_label,
        axes=np.array([g[1] for g in groups], dtype=float).reshape(-1, 3),
        seeds=np.array([g[2] for g in groups], dtype=np.int64),
        theta_max_deg=seg.theta_max_deg,
        rounds=0,
        excluded=0,
    )
    extra = build_layers(mesh, pseudo, params.depth_of_field_mm)
    new_layers = tuple(dataclasses.replace(layer, region=layer.region + r0) for layer in extra.layers)
    new_frames = tuple(fit_layer(layer) for layer in new_layers)
    new_lines = tuple(scan_lines(f, params.scan_width_mm, params.standoff_mm) for f in new_frames)
    layers = Layers(
        layers=plan.layers.layers + new_layers,
        depth_spread_mm=np.concatenate([plan.layers.depth_spread_mm, extra.depth_spread_mm]),
        split_facets=plan.layers.split_facets + extra.split_facets,
    )
    layers.depth_spread_mm.setflags(write=False)
    lines = plan.lines + new_lines
    viewpoints = sample_viewpoints(lines, params.step_mm, params.standoff_mm)
    safe_z = float(plan.part.vertices[:, 2].max()) + params.clearance_mm
    path = build_path(viewpoints, params.clearance_mm, safe_z, clearance_of(plan.part, params.clearance_mm))
    label = np.array(seg.label)
    gap = pseudo_label >= 0
    label[gap] = pseudo_label[gap] + r0
    segmentation = Segmentation(
        label=label,
        axes=np.vstack([seg.axes, pseudo.axes]),
        seeds=np.concatenate([seg.seeds, pseudo.seeds]),
        theta_max_deg=seg.theta_max_deg,
        rounds=seg.rounds,
        excluded=seg.excluded,
        merged=seg.merged,
    )
    timings = dict(plan.timings_ms)
    timings["gaps"] = timings.get("gaps", 0.0) + (time.perf_counter() - t0) * 1000.0
    new_plan = dataclasses.replace(
        plan, segmentation=segmentation, layers=layers, frames=tuple(ll.frame for ll in lines), lines=lines,
        viewpoints=viewpoints, path=path, timings_ms=timings, cached=(),
    )  # fmt: skip
    records = []
    for g, (facets, axis, _) in enumerate(groups):
        own = [k for k, layer in enumerate(new_layers) if layer.region == r0 + g]
        records.append({
            "region": r0 + g, "facets": int(len(facets)), "area_mm2": round(float(mesh.areas[facets].sum()), 3),
            "axis": np.round(axis, 6).tolist(), "layers": len(own),
            "lines": int(sum(new_lines[k].count for k in own)),
            "line_length_mm": round(float(sum(np.linalg.norm(new_lines[k].ends - new_lines[k].starts, axis=1).sum()
                                          for k in own)), 2),
        })  # fmt: skip
    return new_plan, records


def _gap_limit_deg(scanner: LineScanner) -> float:
    limit = scanner.max_angle_deg
    if scanner.angle_reference == "ray":
        limit -= scanner.fan_angle_deg / 2.0
    return max(limit, 1.0) if limit > 1.0 else scanner.max_angle_deg / 2.0


def _round_record(k: int, cov: Coverage, program, plan, setups=()) -> dict:
    exported = (len(set().union(*(u.lines for u in setups))) if len(setups) > 1
                else int(program.counts.get("lines_exported", 0)))  # fmt: skip
    return {
        "round": k,
        "coverage": round(cov.overall, 6),
        "unmeasured_mm2": round(cov.scannable_area_mm2 - cov.measured_area_mm2, 3),
        "unmeasured_by_reason_mm2": {r: round(v, 3) for r, v in cov.by_reason_mm2.items() if v > 0},
        "lines": int(sum(ll.count for ll in plan.lines)),
        "lines_exported": exported,
        **({"setups": len(setups)} if len(setups) > 1 else {}),
        "scan_length_mm": round(plan.path.scan_length_mm, 2),
        "path_length_mm": round(plan.path.path_length_mm, 2),
        "cycle_s": float(program.timing.get("cycle_s", 0.0)),
    }


def _coverage(plan, setups, caster: RayCaster, scanner: LineScanner) -> Coverage:
    """The simulated coverage of every set-up's program together (part frame, as ``workbench
    simulate``; one set-up: its own)."""
    from workbench.sim.setups import union_coverage

    scans = [simulate_program(u.program, caster, scanner) for u in setups]
    if len(setups) == 1:
        return measure_coverage(plan, scans[0], setups[0].program, caster=caster)
    return union_coverage(plan, scans, [u.program for u in setups], caster)


def setups_on(plan, cell, robot, setups, program, new_from_layer: int) -> tuple:
    """``setups`` (``robot.setups.SetUp``) on ``plan`` grown by gap filling: set-up 1 runs
    ``program`` (every line); each further set-up, at its placement, runs its own lines and the gap
    lines (layers from ``new_from_layer`` on) no earlier set-up exports, less what an earlier one
    exports (the set-ups' lines stay disjoint). A set-up left with nothing to export is dropped."""
    from workbench.robot.program import run_robot_stages
    from workbench.robot.setups import SetUp, exported_lines

    scan = (program.trigger == 1) & (program.path_index >= 0)
    new = {(int(L), int(t)) for L, t in zip(program.layer[scan], program.line[scan], strict=True)
           if L >= new_from_layer}  # fmt: skip
    out = [SetUp(1, program, setups[0].label, setups[0].reason)]
    done = set(out[0].lines)
    for u in setups[1:]:
        only = (set(u.lines) | new) - done
        if not only:
            continue
        redo = run_robot_stages(plan, cell, robot, T_base_part=u.T_base_part, only_lines=frozenset(only))
        got = exported_lines(redo)
        if got:
            out.append(SetUp(len(out) + 1, redo, u.label, u.reason))
            done |= got
    return tuple(out)


def fill_gaps_program(plan, program, cell, target: float = 0.995, max_rounds: int = 5, **kwargs):
    """Gap filling from a plan and its program; returns (plan, program, coverage, report)
    (:func:`fill_gaps_setups` without set-ups)."""
    return fill_gaps_setups(plan, program, cell, target, max_rounds, **kwargs)[:4]


def fill_gaps_setups(
    plan, program, cell, target: float = 0.995, max_rounds: int = 5, robot=None,
    scanner: LineScanner | None = None, T_base_part: np.ndarray | None = None, views: bool = True,
    progress: Progress = no_progress, setups=None,
):  # fmt: skip
    """Gap filling from a plan and its program; returns (plan, program, coverage, report, set-ups).

    ``views=False`` looks at every gap group along its mean normal only (no :func:`choose_views`);
    ``progress(fraction, label)`` hears each round (:mod:`workbench.progress`). ``setups``
    (``robot.setups.SetUp``; set-up 1's program ``program``; the part moved between them): the gaps
    are what no set-up measures (the coverage of every set-up's profiles together), the new lines
    go to set-up 1 and, where it cannot run them, to the further set-ups (:func:`setups_on`); the
    report's ``setups_in`` are the set-ups given (plan.json records, to re-create the extension), the
    set-ups returned those of the returned plan (one, set-up 1 running ``program``, without ``setups``).
    """
    from workbench.errors import ParameterError
    from workbench.robot.kinematics import RobotModel
    from workbench.robot.program import run_robot_stages

    if not (0.0 < target <= 1.0):
        raise ParameterError(f"the target coverage must be in (0, 1], got {target:g}")
    if max_rounds < 0:
        raise ParameterError(f"max_rounds must be >= 0, got {max_rounds}")
    t0 = time.perf_counter()
    robot = robot if robot is not None else RobotModel.from_cell(cell)
    if T_base_part is not None:
        T_bp = np.asarray(T_base_part, dtype=float)
    elif program is not None:
        T_bp = np.asarray(program.T_base_part, dtype=float)
    else:
        T_bp = np.asarray(cell.T_base_part, dtype=float)
    if program is None:
        program = run_robot_stages(plan, cell, robot, T_base_part=T_bp)
    from workbench.robot.setups import SetUp, setups_record

    given = tuple(setups) if setups is not None and len(setups) > 1 else ()
    if given and given[0].program is not program:
        raise ParameterError("gap filling over set-ups: set-up 1's program must be the program given")
    first = (setups[0].label, setups[0].reason) if setups else ("", "")
    current = given or (SetUp(1, program, *first),)
    scanner = scanner or LineScanner.from_params(plan.params)
    caster = RayCaster.of(plan.mesh)
    tried = np.zeros(plan.mesh.facet_count, dtype=bool)
    rounds, added = [], []
    cov = _coverage(plan, current, caster, scanner)
    rounds.append(_round_record(0, cov, program, plan, given))
    initial = cov.overall
    stopped = "max rounds"
    for k in range(1, max_rounds + 1):
        progress((k - 1) / max(max_rounds, 1), f"filling gaps: round {k} of at most {max_rounds}, "
                                               f"coverage {100 * cov.overall:.1f}%")
        if cov.overall >= target:
            stopped = "target reached"
            break
        un = cov.unmeasured_facets()
        gap = un[(cov.facet_unmeasured_mm2[un] >= MIN_GAP_MM2) & ~tried[un]]
        if not len(gap):
            stopped = "no new gap facets"
            break
        limit = _gap_limit_deg(scanner)
        groups = gap_groups(plan.mesh, gap, limit)
        if views:
            groups = choose_views(plan.mesh, groups, caster, limit, scanner.standoff_mm)
        if not groups:
            stopped = "no view sees the gaps"
            break
        new_plan, records = extend_plan(plan, groups)
        new_program = run_robot_stages(new_plan, cell, robot, T_base_part=T_bp)
        new_setups = (setups_on(new_plan, cell, robot, current, new_program, len(plan.layers.layers)) if given
                      else (SetUp(1, new_program, *first),))  # fmt: skip
        new_cov = _coverage(new_plan, new_setups, caster, scanner)
        tried[gap] = True
        rec = _round_record(k, new_cov, new_program, new_plan, new_setups if given else ())
        rec["gap_facets"] = int(len(gap))
        rec["gap_reasons"] = {REASONS[int(r)]: int(np.count_nonzero(cov.facet_reason[gap] == r))
                              for r in np.unique(cov.facet_reason[gap])}  # fmt: skip
        rec["added_regions"] = len(records)
        rec["added_lines"] = int(sum(r["lines"] for r in records))
        if new_cov.overall - cov.overall < MIN_GAIN:
            rec["kept"] = False
            rounds.append(rec)
            stopped = "no progress"
            break
        rec["kept"] = True
        rounds.append(rec)
        for r in records:
            r["round"] = k
        added += records
        plan, program, current, cov = new_plan, new_program, new_setups, new_cov
    else:
        if cov.overall >= target:
            stopped = "target reached"
    report = {
        "target": target,
        "max_rounds": max_rounds,
        "initial_coverage": round(initial, 6),
        "final_coverage": round(cov.overall, 6),
        "reached": bool(cov.overall >= target),
        "stopped": stopped,
        "rounds": rounds,
        "added_regions": added,
        "unmeasured_by_reason_mm2": {r: round(v, 3) for r, v in cov.by_reason_mm2.items() if v > 0},
        "scanner": scanner.as_dict(),
        "seconds": round(time.perf_counter() - t0, 3),
        **({"setups_in": setups_record(given)} if given else {}),
    }
    return plan, program, cov, report, current


def fill_gaps(plan, cell, target: float = 0.995, max_rounds: int = 5, **kwargs):
    """Extend ``plan`` with short lines over its unmeasured areas until ``target`` coverage.

    Runs the robot stages of ``cell`` (at ``cell.T_base_part`` unless ``T_base_part=`` is given)
    each round. Returns (extended Plan, report dict). Extra keyword arguments: ``robot``,
    ``scanner`` (a LineScanner; default from the plan's parameters), ``T_base_part``, ``program``
    (the plan's program, if already computed).
    """
    program = kwargs.pop("program", None)
    new_plan, _, _, report = fill_gaps_program(plan, program, cell, target, max_rounds, **kwargs)
    return new_plan, report


def fill_gaps_for_cli(plan, program, cell, target: float = 0.995, max_rounds: int = 5,
                      progress: Progress = no_progress, setups=None):
    """The ``workbench plan --fill-gaps`` hook: (plan, program, report, set-ups) after gap filling.

    ``program`` is the plan's robot program (its T_base_part is kept), ``setups`` the plan's set-ups
    (set-up 1 runs ``program``; several: the gaps are what no set-up measures). The report says how
    the coverage went round by round; keep it in plan.json under ``fill_gaps`` so that ``workbench
    simulate`` can re-create the extended plan (it re-runs the gap filling with the same target and
    rounds, and the set-ups of the report's ``setups_in``, when it finds that entry).
    """
    new_plan, new_program, _, report, new_setups = fill_gaps_setups(plan, program, cell, target, max_rounds,
                                                                    progress=progress, setups=setups)  # fmt: skip
    return new_plan, new_program, report, new_setups
