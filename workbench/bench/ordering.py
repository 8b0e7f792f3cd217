"""Bench: the layer ordering (generalised TSP) against OR-Tools' routing solver, and its scaling.

The reference is OR-Tools' vehicle routing with one node per (layer, variant), a mandatory
disjunction per layer (exactly one of its four variants is visited), arc costs the transit from the
variant's exit to the next variant's entry (integer hundredths of a mm), a depot with free arcs
(the open tour's free ends), cheapest-arc start and guided local search for a fixed time.
``pip install ortools`` (the ``bench`` extra); without it the reference rows are left out.
"""

from __future__ import annotations

import os
import time

import numpy as np

from workbench.bench.common import goal_mark
from workbench.plan.clearance import clearance_of, scanner_clearance
from workbench.plan.ordering import OrderingProblem, held_karp, heuristic_order, ordering_problem

#: Cost unit handed to OR-Tools: hundredths of a millimetre.
_ORTOOLS_SCALE = 100.0


def random_layers(seed: int, n: int, density_per_m2: float = 200.0) -> OrderingProblem:
    """The ordering problem of :func:`random_layer_corners`."""
    return ordering_problem(*random_layer_corners(seed, n, density_per_m2))


def random_layer_corners(seed: int, n: int, density_per_m2: float = 200.0) -> tuple:
    """n layers like a machined part's: rectangles of 1-5 lines, 20-150 mm long, on a few levels.

    Centres uniform over a square sized for ``density_per_m2`` layers per square metre, heights
    on five levels 0-120 mm, axes within 40 deg of +Z; clearance 30 mm, safe height above the top.
    Returns ``order_layers``' arguments: corners (n, 4, 3), axes (n, 3), line counts (n,),
    clearance, safe height (mm).
    """
    rng = np.random.default_rng(seed)
    side = 1000.0 * np.sqrt(n / density_per_m2)
    centre = np.column_stack([rng.uniform(0, side, (n, 2)), rng.integers(0, 5, n) * 30.0])
    n_lines = rng.integers(1, 6, n)
    length = rng.uniform(20.0, 150.0, n)
    across = (n_lines - 1) * 40.0
    turn = rng.uniform(0, np.pi, n)
    u = np.column_stack([np.cos(turn), np.sin(turn), np.zeros(n)])
    v = np.column_stack([-np.sin(turn), np.cos(turn), np.zeros(n)])
    half_l, half_a = (length / 2)[:, None], (across / 2)[:, None]
    corners = np.stack(
        [
            centre - half_l * u - half_a * v,
            centre + half_l * u - half_a * v,
            centre - half_l * u + half_a * v,
            centre + half_l * u + half_a * v,
        ],
        axis=1,
    ) + np.array([0.0, 0.0, 200.0])  # viewpoints at the stand-off above the surface
    tilt = np.radians(rng.uniform(0, 40, n))
    az = rng.uniform(0, 2 * np.pi, n)
    axes = np.column_stack([np.sin(tilt) * np.cos(az), np.sin(tilt) * np.sin(az), np.cos(tilt)])
    return corners, axes, n_lines, 30.0, 120.0 + 200.0 + 30.0


def ortools_order(problem: OrderingProblem, time_limit_s: float = 10.0) -> tuple[np.ndarray, np.ndarray]:
    """(order, variants) from OR-Tools' routing solver with disjunctions (the reference)."""
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    n = problem.n
    x = problem.exit_.ravel()  # node 1 + 4 l + v: layer l in variant v
    e = problem.entry.ravel()
    arc = np.zeros((4 * n + 1, 4 * n + 1), dtype=np.int64)
    arc[1:, 1:] = np.rint(problem.cost(x[:, None], e[None, :]) * _ORTOOLS_SCALE).astype(np.int64)
    manager = pywrapcp.RoutingIndexManager(4 * n + 1, 1, 0)
    routing = pywrapcp.RoutingModel(manager)
    transit = routing.RegisterTransitMatrix(arc.tolist())
    routing.SetArcCostEvaluatorOfAllVehicles(transit)
    for layer in range(n):
        routing.AddDisjunction([manager.NodeToIndex(1 + 4 * layer + v) for v in range(4)], -1, 1)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    params.time_limit.FromMilliseconds(int(1000 * time_limit_s))
    solution = routing.SolveWithParameters(params)
    if solution is None:
        raise RuntimeError("OR-Tools found no tour")
    nodes, index = [], routing.Start(0)
    while not routing.IsEnd(index):
        node = manager.IndexToNode(index)
        if node:
            nodes.append(node - 1)
        index = solution.Value(routing.NextVar(index))
    nodes = np.array(nodes)
    return nodes // 4, nodes % 4


def _timed(fn, *args):
    t0 = time.perf_counter()
    out = fn(*args)
    return out, time.perf_counter() - t0


def exact_rows(seeds: range = range(20), sizes: tuple[int, ...] = (9, 10, 11, 12)) -> dict[str, float]:
    """Heuristic against Held-Karp on small random cases: median and worst excess (fractions)."""
    excess = []
    for seed in seeds:
        problem = random_layers(seed, sizes[seed % len(sizes)])
        best = problem.tour_cost(*held_karp(problem))
        excess.append(problem.tour_cost(*heuristic_order(problem)) / best - 1.0)
    return {
        "cases": len(excess),
        "median_excess": float(np.median(excess)),
        "max_excess": float(np.max(excess)),
    }


def reference_rows(
    sizes: tuple[int, ...] = (50, 200, 500), seeds: tuple[int, ...] = (0, 1), time_limit_s: float = 30.0
) -> list[dict]:
    """Per (n, seed): our transit and time, OR-Tools' transit and time, their ratio."""
    rows = []
    for n in sizes:
        for seed in seeds:
            problem = random_layers(seed, n)
            ours, t_ours = _timed(heuristic_order, problem)
            ref, t_ref = _timed(ortools_order, problem, time_limit_s)
            c_ours, c_ref = problem.tour_cost(*ours), problem.tour_cost(*ref)
            rows.append(
                {
                    "layers": n,
                    "seed": seed,
                    "ours_mm": c_ours,
                    "ours_s": t_ours,
                    "ortools_mm": c_ref,
                    "ortools_s": t_ref,
                    "ratio": c_ours / c_ref,
                }
            )
    return rows


def scaling_rows(sizes: tuple[int, ...] = (100, 1000, 5000), seed: int = 0) -> list[dict]:
    """Ordering time (s: wall and this process's CPU) and transit (mm) against the number of layers.

    The ordering runs on one thread, so its CPU time is the wall time it takes on an idle machine.
    """
    rows = []
    for n in sizes:
        problem = random_layers(seed, n)
        cpu = time.process_time()
        (order, variants), t = _timed(heuristic_order, problem)
        cpu = time.process_time() - cpu
        rows.append(
            {"layers": n, "seconds": t, "cpu_s": cpu, "transit_mm": problem.tour_cost(order, variants)}
        )
    return rows


def plan_ordering_problem(plan) -> OrderingProblem:
    """The ordering instance ``build_path`` solved for ``plan`` (its layers' corner viewpoints).

    Mirrors ``path.build_path``'s corners, ``Pipeline.run``'s safe height and obstacle (the part)."""
    vp = plan.viewpoints
    pos = vp.positions
    corners = np.array(
        [
            [pos[f[0]], pos[f[0] + c[0] - 1], pos[f[-1]], pos[f[-1] + c[-1] - 1]]
            for f, c in zip(vp.line_first, vp.line_count, strict=True)
        ]
    ).reshape(-1, 4, 3)
    axes = np.array([ll.frame.layer.axis for ll in vp.lines]).reshape(-1, 3)
    n_lines = np.array([ll.count for ll in vp.lines])
    clearance = plan.params.clearance_mm
    safe_z = float(plan.part.vertices[:, 2].max()) + clearance  # as Pipeline.run
    # The views planner's path may turn the scanner on straight moves (its housing kept clear).
    obstacle = scanner_clearance(plan.part, plan.params) if plan.method == "views" else clearance_of(plan.part, clearance)
    return ordering_problem(corners, axes, n_lines, clearance, safe_z, obstacle)


def part_rows(parts: dict, time_limit_s: float = 30.0) -> list[dict]:
    """Per part (name -> Part): layers, our transit and time, OR-Tools' transit, their ratio (default plan)."""
    from workbench.params import ScanParams
    from workbench.plan.alternatives import plan as make_plan

    rows = []
    for name, part in parts.items():
        problem = plan_ordering_problem(make_plan(part, ScanParams()))
        if problem.n < 3:
            continue
        ours, t_ours = _timed(heuristic_order, problem)
        ref, t_ref = _timed(ortools_order, problem, time_limit_s)
        c_ours, c_ref = problem.tour_cost(*ours), problem.tour_cost(*ref)
        rows.append(
            {
                "layers": problem.n,
                "seed": name,
                "ours_mm": c_ours,
                "ours_s": t_ours,
                "ortools_mm": c_ref,
                "ortools_s": t_ref,
                "ratio": c_ours / c_ref if c_ref > 0 else 1.0,
            }
        )
    return rows


def dense_part_figures(repeats: int = 3, method: str = "article") -> dict:
    """The dense machined part (``machined.dense_housing``, about 84k facets) planned by ``method`` with the
    core only (``--robot none``) against trimesh loading its STL and building its face adjacency (medians, s).

    The two sides alternate, so both see the same load on the machine. The plan starts from the
    loaded Part (``read_part_bytes``: trimesh's load, then our cleaning), as trimesh's side ends at a
    loaded mesh with its adjacency; reading the Part is reported alongside (``read_part_s``), not in
    the ratio. ``stages_s``: the median time of each planning stage.
    """
    import io

    import trimesh

    from workbench.catalog import read_part_bytes
    from workbench.machined import dense_housing
    from workbench.params import ScanParams
    from workbench.plan.alternatives import plan
    from workbench.plan.pipeline import STAGES
    from workbench.plan.views import clear_cache

    v, f = dense_housing()
    stl = trimesh.Trimesh(v, f, process=False).export(file_type="stl")

    def load() -> None:
        mesh = trimesh.load(io.BytesIO(stl), file_type="stl")
        _ = mesh.face_adjacency

    loads, reads, plans = [], [], []
    for _ in range(repeats):
        loads.append(_timed(load)[1])
        part, read_s = _timed(read_part_bytes, stl, "dense_housing.stl")
        reads.append(read_s)
        clear_cache()  # (each plan from nothing: the views planner keeps its stages between calls)
        plans.append(_timed(plan, part, ScanParams(), method))
    load_s = float(np.median(loads))
    best = plans[int(np.argmin([t for _, t in plans]))][0]
    plan_s = float(np.median([t for _, t in plans]))
    return {
        "method": method,
        "facets": int(len(f)),
        "layers": len(best.lines),
        "load_adjacency_s": load_s,
        "read_part_s": float(np.median(reads)),
        "plan_s": plan_s,
        "path_stage_s": best.timings_ms.get("path", float("nan")) / 1000.0,
        "stages_s": {s: float(np.median([p.timings_ms[s] for p, _ in plans])) / 1000.0 for s in STAGES},
        "ratio": plan_s / load_s,
    }


def markdown(
    reference: list[dict], scaling: list[dict], exact: dict | None = None, dense: list[dict] | None = None
) -> str:
    """The bench report section for the ordering."""
    out = ["## Layer ordering", ""]
    if exact:
        out.append(
            f"Against Held-Karp (exact) on {exact['cases']} random cases of 9-12 layers: median "
            f"{100 * exact['median_excess']:.2f} %, worst {100 * exact['max_excess']:.2f} % longer transit "
            f"(goal: median within {100 * GOAL_HELD_KARP_MEDIAN:g} %: {goal_mark(exact['median_excess'] <= GOAL_HELD_KARP_MEDIAN)})."
        )
        out.append("")
    if reference:
        out += [
            "| layers | seed | ours (mm) | ours (s) | OR-Tools (mm) | OR-Tools (s) | ours / OR-Tools |",
            "|---:|---:|---:|---:|---:|---:|---:|",
        ]
        out += [
            f"| {r['layers']} | {r['seed']} | {r['ours_mm']:.0f} | {r['ours_s']:.3f} | {r['ortools_mm']:.0f} | "
            f"{r['ortools_s']:.1f} | {r['ratio']:.3f} |"
            for r in reference
        ]
        out.append("")
    out += ["| layers | ordering wall (s) | ordering CPU (s) | transit (mm) |", "|---:|---:|---:|---:|"]
    out += [
        f"| {r['layers']} | {r['seconds']:.3f} | {r.get('cpu_s', float('nan')):.3f} | {r['transit_mm']:.0f} |"
        for r in scaling
    ]
    for d in dense or []:
        out += [
            "",
            f"Dense machined part ({d['facets']:,} facets), `{d.get('method', 'article')}` planner, "
            f"{d['layers']} layers: planned (--robot none) in {d['plan_s']:.2f} s, of which the path stage "
            f"{d['path_stage_s']:.3f} s; trimesh load + face adjacency {d['load_adjacency_s']:.2f} s: "
            f"{d['ratio']:.1f} x (goal <= {GOAL_DENSE_RATIO:g} x: {goal_mark(d['ratio'] <= GOAL_DENSE_RATIO)}).",
        ]
        if "stages_s" in d:
            stages = ", ".join(f"{s} {1000 * t:.0f}" for s, t in d["stages_s"].items())
            out.append(
                f"Its stages (median ms): {stages}; reading the Part (trimesh's load and our cleaning, before "
                f"planning, not in the ratio) {d['read_part_s']:.2f} s."
            )
    return "\n".join(out) + "\n"


#: Goals of issue 9: ordering 5,000 layers within this many seconds; within this ratio of OR-Tools;
#: the dense machined part planned within this many times trimesh's load and face adjacency.
GOAL_5000_S = 1.0
GOAL_RATIO = 1.05
GOAL_DENSE_RATIO = 5.0
#: Goal of issue 17: the heuristic's median excess over Held-Karp on 9-12 layers (fraction).
GOAL_HELD_KARP_MEDIAN = 0.05


def ordering_section(quick: bool = False, parts: dict | None = None) -> list[str]:
    """The report's "Layer ordering" lines: Held-Karp check, OR-Tools on random and part layers,
    scaling to 5,000 layers, the dense machined part (full runs only). ``parts``: name -> Part for
    the per-part reference (default: the machined suite). Without OR-Tools the reference rows go."""
    from workbench.catalog import embedded_part
    from workbench.machined import MACHINED_PARTS

    limit = 5.0 if quick else 30.0
    exact = exact_rows(range(8 if quick else 24))
    try:
        import ortools  # noqa: F401

        reference = reference_rows((50,) if quick else (50, 200, 500), (0,) if quick else (0, 1), limit)
        parts = parts if parts is not None else {name: embedded_part(name) for name in MACHINED_PARTS}
        reference += part_rows(parts, limit)
    except ImportError:
        reference = []
    scaling = scaling_rows((100, 1000, 5000))
    dense = None if quick else [dense_part_figures(method=m) for m in ("article", "views")]
    lines = markdown(reference, scaling, exact, dense).splitlines()
    row = next(r for r in scaling if r["layers"] == 5000)
    at_5000 = row["cpu_s"]
    lines += [
        "",
        f"- Goal: 5,000 layers in <= {GOAL_5000_S:g} s: {at_5000:.2f} s CPU (wall {row['seconds']:.2f} s, load "
        f"{os.getloadavg()[0]:.1f}), {goal_mark(at_5000 <= GOAL_5000_S)}.",
    ]
    if reference:
        worst = max(r["ratio"] for r in reference)
        lines.append(
            f"- Goal: within {100 * (GOAL_RATIO - 1):.0f} % of OR-Tools ({limit:g} s each): worst ratio {worst:.3f}, "
            f"{goal_mark(worst <= GOAL_RATIO)}."
        )
    return lines + [""]
