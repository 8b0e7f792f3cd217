"""The ordering bench: its instance is the one the planner solved, its reference rows are real."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.bench.ordering import markdown, ordering_problem, plan_ordering_problem, random_layer_corners
from workbench.catalog import embedded_part
from workbench.params import ScanParams
from workbench.plan.alternatives import plan
from workbench.plan.path import KINDS

SCAN = KINDS.index("scan")


def test_plan_instance_costs_the_plans_own_transit_between_layers():
    """tour_cost(order, variants) = the path's transit less its approach/retract pair and line links."""
    result = plan(embedded_part("u_channel"), ScanParams(), "article")  # (many layers: the heuristic's case)
    path = result.path
    problem = plan_ordering_problem(result)
    assert problem.n == len(result.lines) > 8  # the heuristic's case
    seg = np.linalg.norm(np.diff(path.positions, axis=0), axis=1)
    k, layer, line = path.kind, path.layer, path.line
    link = (k[1:] == SCAN) & (k[:-1] == SCAN) & (layer[1:] == layer[:-1]) & (line[1:] != line[:-1])
    between = path.transit_length_mm - 2 * result.params.clearance_mm * len(result.lines) - seg[link].sum()
    between += 2 * result.params.clearance_mm * (len(result.lines) - 1)
    # The instance prices the straight moves among each corner's nearest; the path tests each of its
    # own transits, so it may go straight where the instance rises: at most the instance's cost.
    tour = problem.tour_cost(np.array(path.order), np.array(path.variants))
    assert between <= tour * (1 + 1e-9)
    x = problem.exit_[np.array(path.order[:-1]), np.array(path.variants[:-1])]
    e = problem.entry[np.array(path.order[1:]), np.array(path.variants[1:])]
    priced = problem.cost(x, e)
    high = problem.high
    lifted = problem.base_mm + problem.up[x] + problem.up[e] + np.linalg.norm(high[x] - high[e], axis=1)
    found, _ = problem.direct_index(x, e)
    assert (priced[~found] == pytest.approx(lifted[~found])) and (priced[found] < lifted[found]).all()
    assert found.any()  # some straight moves are priced


def test_reference_rows_against_ortools():
    pytest.importorskip("ortools")
    from workbench.bench.ordering import ortools_order, reference_rows

    problem = ordering_problem(*random_layer_corners(3, 12))
    order, variants = ortools_order(problem, time_limit_s=1.0)
    assert sorted(order.tolist()) == list(range(12)) and ((variants >= 0) & (variants < 4)).all()
    rows = reference_rows((12,), (3,), 1.0)
    assert rows[0]["ratio"] == pytest.approx(rows[0]["ours_mm"] / rows[0]["ortools_mm"])
    assert 0.9 < rows[0]["ratio"] < 1.1
    text = markdown(rows, [{"layers": 12, "seconds": 0.01, "transit_mm": rows[0]["ours_mm"]}])
    assert "| 12 | 3 |" in text and "ours / OR-Tools" in text
