"""Bench: the machined suite planned from STEP and from its STL (the same model), and STEP load +
tessellation time against the face count.

For each model of ``workbench.machined_step`` the bench writes the STEP and the STL, times loading
each (the STEP time is OpenCASCADE's read, transfer and tessellation plus the mesh cleaning), plans
both with the same ScanParams and each method asked for (the core's plan, no robot: ``plan --robot
none``; the bench section: the article's and ``views``, which plans on a STEP's faces) and compares
regions, lines, scan/transit/path length and coverage. Coverage is independent of either plan's
mesh: the planned scan poses of each plan are simulated (workbench.sim's line scanner, embree)
against one reference surface, the STEP tessellated REFERENCE_REFINEMENT times finer in chord and
in angle, and the reference's scannable area (not fixture-facing) is sampled every 2 mm; a sample
is measured within the footprint radius of a measured point (``workbench.sim.coverage``'s
definition). ``draws`` adds the spread of each plan over the order of its triangles (``reordered``).
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from workbench.params import ScanParams


def _median_s(fn, repeats: int):
    times, value = [], None
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        value = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), value


#: The coverage reference: the STEP tessellated this much finer than the planned parts, in chord
#: and in angle, so that it is neither the STEP's triangles nor the STL's (ANGULAR_DEFLECTION_DEG,
#: not the chord, sets the triangles of every face below ~130 mm radius: at the planned parts' own
#: angle the reference would be the STEP's mesh again, favouring it).
REFERENCE_REFINEMENT = 5.0


def reference_part(step_path: Path, tolerance_mm: float):
    """The coverage reference of a STEP file planned at ``tolerance_mm`` (a Part, see REFERENCE_REFINEMENT)."""
    from workbench.cad.reader import ANGULAR_DEFLECTION_DEG, read_cad_bytes
    from workbench.part import part_from_arrays

    cad = read_cad_bytes(Path(step_path).read_bytes(), "step", name="reference", tolerance_mm=tolerance_mm / REFERENCE_REFINEMENT,
                         angular_deflection_deg=ANGULAR_DEFLECTION_DEG / REFERENCE_REFINEMENT)  # fmt: skip
    return part_from_arrays(cad.vertices, cad.triangles, name="reference", brep=cad.brep)


def planned_coverage(plan, reference, spacing_mm: float = 2.0, seed: int = 0) -> float:
    """Area fraction of ``reference``'s scannable surface (a Part; facets not fixture-facing, all
    with ``scan_all``) measured by ``plan``'s planned scan poses, simulated against ``reference``."""
    from scipy.spatial import cKDTree

    from workbench.frames import make_pose, matrix_from_quat_wxyz
    from workbench.part import facet_normals, fixture_facets
    from workbench.sim.coverage import footprint_radius_mm, sample_surface
    from workbench.sim.scanner import LineScanner, RayCaster, simulate_scans

    path = plan.path
    rows = np.flatnonzero(np.asarray(path.kind) == 1)
    T = make_pose(matrix_from_quat_wxyz(path.quat_wxyz[rows]), path.positions[rows])
    scanner = LineScanner.from_params(plan.params)
    caster = RayCaster(reference.vertices, reference.faces)
    scan = simulate_scans(caster, T, scanner, pose_index=rows, seed=seed)
    normals = facet_normals(reference.vertices[reference.faces])
    scannable = np.arange(reference.facet_count) if plan.params.scan_all else np.flatnonzero(~fixture_facets(normals))
    samples = sample_surface(reference.vertices, reference.faces, scannable, spacing_mm=spacing_mm, seed=seed)
    pts = scan.points_part()
    if len(pts) == 0:
        return 0.0
    dist, _ = cKDTree(pts).query(samples.points, k=1, distance_upper_bound=footprint_radius_mm(scanner, plan.params.step_mm))
    return float(samples.weight[np.isfinite(dist)].sum() / samples.weight.sum())


def reordered(part, seed: int):
    """``part`` (a Part) with its facets and vertices in a random order (``seed``): the same
    triangles, bit for bit, and the same B-rep faces, as an STL and a STEP of one model are."""
    from workbench.part import part_from_arrays

    rng = np.random.default_rng(seed)
    facets = rng.permutation(part.facet_count)
    vertices = rng.permutation(len(part.vertices))
    new_index = np.empty_like(vertices)
    new_index[vertices] = np.arange(len(vertices))
    brep = None if part.brep is None else part.brep.select(facets)
    return part_from_arrays(part.vertices[vertices], new_index[part.faces[facets]], name=part.name,
                            source=part.source, brep=brep)  # fmt: skip


def _spread(values: list[float]) -> list[float]:
    return [float(min(values)), float(statistics.median(values)), float(max(values))]


def _figures(plan) -> dict:
    from workbench.export.report import plan_totals

    t = plan_totals(plan)
    out = {k: t[k] for k in ("regions", "layers", "lines", "viewpoints", "scan_length_mm", "transit_length_mm",
                             "path_length_mm")}  # fmt: skip
    faces = getattr(plan.completion, "faces", None) or {}
    if "faces_used" in faces:  # views on a STEP: planned with the faces and without, the better kept
        out["faces_used"] = faces["faces_used"]
    return out


def differing_facets(a, b) -> int:
    """Facets of Part ``a`` that Part ``b`` does not have (same vertex ids, canonical order: the
    Parts must have equal vertices), or ``a.facet_count`` when their vertices differ."""
    if a.vertices.shape != b.vertices.shape or not np.array_equal(a.vertices, b.vertices):
        return a.facet_count
    n = len(a.vertices)
    key_a, key_b = ((f[:, 0] * n + f[:, 1]) * n + f[:, 2] for f in (a.faces, b.faces))
    return int(np.count_nonzero(~np.isin(key_a, key_b)))


def bench_step(
    names: tuple[str, ...] | None = None, params: ScanParams | None = None, repeats: int = 1, coverage: bool = True,
    methods: tuple[str, ...] = ("article",), draws: int = 0,
) -> list[dict]:
    """One row per model and planning method (``methods``, of ``workbench.plan.alternatives``):
    faces, facets, load times (s), plan figures from STEP and STL, coverage.

    ``draws``: also plan that many ``reordered`` copies of each (seeds 1..draws) and record, under
    ``spread``, [min, median, max] of their path (mm) and coverage: the plans change with the order
    of the same triangles about as much as between a STEP and its STL (see docs/benchmarks.md), so
    one plan of each is one draw and the spread tells whether a difference between them is one."""
    from workbench.cad.faces import FACE_TYPES, ROLES, FaceRules, classify_faces, face_geometry
    from workbench.cad.reader import default_tolerance_mm
    from workbench.machined_step import MACHINED_STEP_PARTS, write_machined
    from workbench.part import load_part
    from workbench.plan.alternatives import plan

    params = params or ScanParams()
    tol = default_tolerance_mm(params.scan_width_mm, params.step_mm)
    rows = []
    for name in names or tuple(MACHINED_STEP_PARTS):
        with tempfile.TemporaryDirectory(prefix="workbench-step-bench-") as tmp:
            t0 = time.perf_counter()
            files = write_machined(name, Path(tmp), ("step", "stl", "stl-native"))
            model_s = time.perf_counter() - t0
            step_s, step_part = _median_s(lambda f=files: load_part(f["step"], tolerance_mm=tol), repeats)
            stl_s, stl_part = _median_s(lambda f=files: load_part(f["stl"]), repeats)
            native_part = load_part(files["stl-native"])
            reference = reference_part(files["step"], tol) if coverage else None
        brep = step_part.brep
        roles = classify_faces(face_geometry(step_part.vertices, step_part.faces, brep), brep, FaceRules.from_params(params))
        row = {
            "part": name,
            "extents_mm": [round(float(e)) for e in step_part.extents_mm],
            "faces": brep.face_count,
            "face_types": {FACE_TYPES[k]: int(np.count_nonzero(brep.types == k)) for k in np.unique(brep.types)},
            "face_roles": {ROLES[k]: int(np.count_nonzero(roles == k)) for k in range(len(ROLES))},
            "step_facets": step_part.facet_count,
            "stl_facets": stl_part.facet_count,
            "facets_not_in_stl": differing_facets(step_part, stl_part),
            "facets_not_in_native_stl": differing_facets(step_part, native_part),
            "model_s": model_s,
            "step_load_s": step_s,
            "stl_load_s": stl_s,
        }
        for method in methods:
            mrow = {**row, "method": method}
            for label, part in (("step", step_part), ("stl", stl_part)):
                t0 = time.perf_counter()
                planned = plan(part, params, method)
                mrow[f"{label}_plan_s"] = time.perf_counter() - t0
                mrow[label] = _figures(planned)
                if coverage:
                    mrow[label]["coverage"] = planned_coverage(planned, reference)
                if draws:
                    drawn = [plan(reordered(part, seed), params, method) for seed in range(1, draws + 1)]
                    mrow[label]["spread"] = {"path_length_mm": _spread([_figures(d)["path_length_mm"] for d in drawn])}
                    if coverage:
                        mrow[label]["spread"]["coverage"] = _spread([planned_coverage(d, reference) for d in drawn])
            rows.append(mrow)
    return rows


def step_scaling(grids: tuple[int, ...] = (2, 6, 12, 20), repeats: int = 3) -> list[dict]:
    """STEP load + tessellation time (s, median) against the face count: perforated plates."""
    from workbench.cad.reader import default_tolerance_mm
    from workbench.machined_step import cad_bytes, perforated_plate
    from workbench.part import part_from_bytes

    d = ScanParams()
    tol = default_tolerance_mm(d.scan_width_mm, d.step_mm)
    rows = []
    for n in grids:
        data = cad_bytes(perforated_plate(n), "step", "MM")
        load_s, part = _median_s(lambda data=data, n=n: part_from_bytes(data, "step", name=f"grid{n}", tolerance_mm=tol), repeats)
        rows.append({"holes": n * n, "faces": part.brep.face_count, "facets": part.facet_count,
                     "step_bytes": len(data), "load_s": load_s})  # fmt: skip
    return rows


def bench_step_lines(rows: list[dict], scaling: list[dict] | None = None) -> list[str]:
    """Markdown tables of ``bench_step`` (and ``step_scaling``) rows for docs/benchmarks.md."""
    out = [
        "| part | faces | STEP facets | not in its STL | not in the model's own STL | STEP load + tessellate, s "
        "| STL load, s | hole walls | blends |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in [r for r in rows if r["method"] == rows[0]["method"]]:  # one row per part
        out.append(f"| {r['part']} | {r['faces']} | {r['step_facets']:,} | {r['facets_not_in_stl']:,} | "
                   f"{r['facets_not_in_native_stl']:,} | {r['step_load_s']:.3f} | {r['stl_load_s']:.3f} | "
                   f"{r['face_roles']['hole_wall']} | {r['face_roles']['blend']} |")  # fmt: skip
    out += ["", "| part | from | method | regions | lines | scan mm | transit mm | path mm | coverage | faces used |",
            "|---|---|---|---:|---:|---:|---:|---:|---:|---|"]  # fmt: skip
    holds = []
    for r in sorted(rows, key=lambda r: r["method"] != rows[0]["method"]):  # stable: by method, then part
        for label in ("step", "stl"):
            f = r[label]
            cov = f"{100 * f['coverage']:.2f}%" if "coverage" in f else ""
            used = {True: "yes", False: "no"}.get(f.get("faces_used"), "")
            out.append(f"| {r['part']} | {label.upper()} | {r['method']} | {f['regions']} | {f['lines']} | "
                       f"{f['scan_length_mm']:.0f} | {f['transit_length_mm']:.0f} | {f['path_length_mm']:.0f} | {cov} "
                       f"| {used} |")  # fmt: skip
        s, t = r["step"], r["stl"]
        holds.append(s["path_length_mm"] <= t["path_length_mm"] and s.get("coverage", 1.0) >= t.get("coverage", 1.0))
    out += ["", f"STEP path no longer and coverage no lower than its STL's: {sum(holds)} of {len(holds)} "
            "part and method pairs."]  # fmt: skip
    spread = [r for r in rows if "spread" in r["step"]]
    if spread:
        out += ["", "The same triangles in other orders (min / median / max of the draws):", "",
                "| part | from | method | path mm | coverage |", "|---|---|---|---:|---:|"]  # fmt: skip
        for r in spread:
            for label in ("step", "stl"):
                sp = r[label]["spread"]
                cov = " / ".join(f"{100 * c:.2f}" for c in sp["coverage"]) if "coverage" in sp else ""
                out.append(f"| {r['part']} | {label.upper()} | {r['method']} | "
                           f"{' / '.join(f'{p:.0f}' for p in sp['path_length_mm'])} | {cov} |")  # fmt: skip
    if scaling:
        out += ["", "| perforated plate: holes | faces | facets | STEP kB | load + tessellate, s | ms per face |",
                "|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
        out += [f"| {r['holes']} | {r['faces']} | {r['facets']:,} | {r['step_bytes'] / 1024:.0f} | {r['load_s']:.3f} | "
                f"{1000 * r['load_s'] / r['faces']:.2f} |" for r in scaling]  # fmt: skip
    return out


def step_section(quick: bool = False) -> list[str]:
    """docs/benchmarks.md's section: the machined suite from STEP and from STL, and STEP load time
    against the face count. ``quick``: the bracket only, no coverage, two plate sizes."""
    head = ["", "## STEP input: the machined suite from STEP and from its STL; load time against faces", ""]
    try:
        import build123d  # noqa: F401
        import OCP  # noqa: F401
    except ImportError:
        return head + ["Not run: needs `pip install 'workbench[cad,cad-models]'` (OpenCASCADE, build123d).", ""]
    rows = bench_step(("flanged_bracket",) if quick else None, repeats=1 if quick else 3, coverage=not quick,
                      methods=("article",) if quick else ("article", "views"), draws=0 if quick else 3)
    scaling = step_scaling((2, 6) if quick else (2, 6, 12, 20), repeats=1 if quick else 3)
    text = [
        "Each model (workbench/machined_step.py, build123d) is written as STEP, and as STL exported by",
        "build123d (OpenCASCADE's default mesher, 0.5 deflection, the reader's 10 deg angle) from the STEP's",
        "B-rep as read back, as an engineer given the STEP exports an STL with an OpenCASCADE tool. The",
        "reader meshes with the same mesher (up to 16 loops on a face: `cad.reader.DEFAULT_MESHER_MAX_LOOPS`) and",
        "stores vertices in single precision, as an STL does, and a Part's vertices and facets are in a",
        "canonical order (`workbench.cleaning.canonical_order`): the STEP and its STL are the same Part",
        "(\"not in its STL\": 0), so the article's method plans them identically. An STL of the model",
        "before the STEP round trip has the same vertices and other diagonals on some faces (\"not in the",
        "model's own STL\"). `views` on a STEP plans with its B-rep faces (workbench/plan/faceviews.py) and",
        "without them (the triangles only: the STL's plan) and keeps the faces' plan only where it is no",
        "longer and covers no less by the planner's own estimate (\"faces used\"). Both are planned with",
        "the default parameters (no robot). STEP load = OpenCASCADE read + transfer + tessellation + the mesh",
        "cleaning. Coverage: the planned scan poses simulated against one reference (the STEP at 0.1 mm and",
        "2 deg: neither mesh's triangles), 2 mm samples of its scannable area. Hole walls and blends:",
        "`workbench.cad.faces.classify_faces` (see FaceRules). The spread: each part planned again",
        "three times with its facets and vertices shuffled (`bench.step.reordered`): the same triangles,",
        "so min, median and max are the plan's own figures.",
        "",
    ]
    return head + text + bench_step_lines(rows, scaling) + [""]
