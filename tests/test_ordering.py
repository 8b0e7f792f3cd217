"""The layer ordering: exact against brute force, the heuristic against Held-Karp, each step earning its place."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.bench.ordering import random_layers
from workbench.plan.ordering import (
    held_karp,
    heuristic_order,
    heuristic_steps,
    order_layers,
    ordering_problem,
    transit_costs,
    viterbi,
)
from workbench.plan.ordering_search import (
    curve_order,
    hilbert_keys,
    local_search,
    nearest_neighbour,
    neighbour_lists,
)


def _instance(seed: int, n: int):
    """Random layers: corners around scattered centres, tilted axes, 1-5 lines, any safe height."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-400, 400, (n, 1, 3))
    corners = centres + rng.uniform(-150, 150, (n, 4, 3))
    axes = rng.normal(size=(n, 3))
    axes[:, 2] = np.abs(axes[:, 2]) + 0.3
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    return corners, axes, rng.integers(1, 6, n), float(rng.uniform(0, 80)), float(rng.uniform(-200, 600))


def _problem(seed: int, n: int):
    return ordering_problem(*_instance(seed, n))


def _brute_force(problem) -> float:
    """Shortest tour over every permutation and every variant choice (all 4^n at once per permutation)."""
    n = problem.n
    combos = np.array(list(itertools.product(range(4), repeat=n)))  # (4^n, n)
    best = np.inf
    for perm in itertools.permutations(range(n)):
        perm = np.array(perm)
        x = problem.exit_[perm[:-1], combos[:, :-1]]
        e = problem.entry[perm[1:], combos[:, 1:]]
        best = min(best, float(problem.cost(x, e).sum(axis=1).min()))
    return best


def _valid(problem, order, variants) -> bool:
    order, variants = np.asarray(order), np.asarray(variants)
    return (
        sorted(order.tolist()) == list(range(problem.n))
        and len(variants) == problem.n
        and bool(((variants >= 0) & (variants < 4)).all())
    )


def test_problem_cost_is_the_transit_matrix():
    corners, axes, n_lines, clearance, safe_z = _instance(3, 6)
    problem = ordering_problem(corners, axes, n_lines, clearance, safe_z)
    pts = corners.reshape(-1, 3)
    point_axes = np.repeat(axes, 4, axis=0)
    matrix = transit_costs(pts, point_axes, pts, point_axes, clearance, safe_z)
    ids = np.arange(24)
    np.testing.assert_allclose(problem.cost(ids[:, None], ids[None, :]), matrix, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("seed, n", [(0, 3), (1, 4), (2, 4), (3, 5)])
def test_held_karp_and_heuristic_against_brute_force(seed, n):
    problem = _problem(seed, n)
    best = _brute_force(problem)
    assert problem.tour_cost(*held_karp(problem)) == pytest.approx(best, rel=1e-12)
    order, variants = heuristic_order(problem)
    assert _valid(problem, order, variants)
    assert problem.tour_cost(order, variants) >= best - 1e-9
    assert problem.tour_cost(order, variants) <= 1.05 * best


@pytest.mark.parametrize("seed, n, k", [(1, 7, 5), (2, 1, 9), (4, 30, 0), (5, 40, 25)])
def test_transit_costs_without_a_part_are_pair_transits_bit_for_bit(seed, n, k):
    from workbench.plan.ordering import pair_transits

    corners, axes, _, clearance, safe_z = _instance(seed, max(n, k, 1))
    a, axis_a = corners[:n, 0], axes[:n]
    b, axis_b = corners[:k, 2], axes[:k]
    i, j = np.divmod(np.arange(n * k), max(k, 1))
    pairs = pair_transits(a[i], axis_a[i], b[j], axis_b[j], clearance, safe_z)[0].reshape(n, k)
    assert np.array_equal(transit_costs(a, axis_a, b, axis_b, clearance, safe_z), pairs)


def test_viterbi_is_the_best_variants_of_an_order():
    problem = _problem(7, 5)
    order = np.array([3, 0, 4, 1, 2])
    best = min(problem.tour_cost(order, np.array(v)) for v in itertools.product(range(4), repeat=5))
    assert problem.tour_cost(order, viterbi(problem, order)) == pytest.approx(best, rel=1e-12)


def _viterbi_loops(problem, order) -> list[int]:
    """The plain recursion (first minimum on ties), the reference of the written-out one."""
    steps = problem.cost(problem.exit_[order[:-1]][:, :, None], problem.entry[order[1:]][:, None, :]).tolist()
    acc, back = [0.0] * 4, []
    for rows in steps:
        pairs = [min(((acc[p] + rows[p][w], p) for p in range(4)), key=lambda x: x[0]) for w in range(4)]
        acc, back = [v for v, _ in pairs], back + [[p for _, p in pairs]]
    variants = [min(range(4), key=acc.__getitem__)]
    for t in range(len(order) - 2, -1, -1):
        variants.append(back[t][variants[-1]])
    return variants[::-1]


@pytest.mark.parametrize("seed", range(4))
def test_viterbi_is_the_plain_recursion_ties_included(seed):
    problem = _problem(seed, 30)
    grid = ordering_problem(np.round(_instance(seed, 30)[0], -2), *_instance(seed, 30)[1:])  # many equal transits
    for p in (problem, grid):
        order = np.random.default_rng(seed).permutation(30)
        assert viterbi(p, order).tolist() == _viterbi_loops(p, order)


@given(seed=st.integers(0, 100_000), n=st.integers(2, 40))
@settings(max_examples=25, deadline=None)
def test_every_step_gives_a_valid_tour_and_never_a_longer_one(seed, n):
    problem = _problem(seed, n)
    steps = heuristic_steps(problem)
    costs = [problem.tour_cost(order, variants) for _, order, variants in steps]
    assert all(_valid(problem, order, variants) for _, order, variants in steps)
    assert all(b <= a + 1e-9 for a, b in itertools.pairwise(costs))


def test_heuristic_is_within_5_percent_of_held_karp_and_each_step_earns_its_place():
    """Median over random 9-12 layer cases; the construction alone (NN + Viterbi) must miss it."""
    final, built, searched = [], [], []
    for seed in range(16):
        problem = _problem(seed, 9 + seed % 4)
        best = problem.tour_cost(*held_karp(problem))
        steps = heuristic_steps(problem)
        costs = [problem.tour_cost(order, variants) for _, order, variants in steps]
        built.append(costs[1] / best - 1)  # nearest neighbour + Viterbi
        searched.append(costs[2] / best - 1)  # + the first local search
        final.append(costs[-1] / best - 1)
    assert np.median(final) <= 0.05
    assert np.median(built) > 0.05  # without the local search the quality test fails
    assert np.median(searched) < np.median(built) - 0.03
    assert min(final) >= -1e-12


def test_nearest_neighbour_is_greedy():
    """With every retract point above the safe height (no rise) the construction is exactly greedy."""
    corners, axes, n_lines, clearance, _ = _instance(11, 40)
    problem = ordering_problem(corners, axes, n_lines, clearance, -1e4)
    assert not problem.up.any()
    order, variants = nearest_neighbour(problem)
    assert order[0] == 0 and variants[0] == 0
    for t in range(1, 40):
        left = order[t:]
        here = problem.exit_[order[t - 1], variants[t - 1]]
        cost = problem.cost(here, problem.entry[left])  # (k, 4)
        assert problem.cost(here, problem.entry[order[t], variants[t]]) == pytest.approx(
            cost.min(), rel=1e-12
        )


def test_local_search_moves_both_help():
    """2-opt alone and Or-opt alone each shorten a nearest-neighbour tour of 300 layers."""
    problem = _problem(5, 300)
    order, variants = nearest_neighbour(problem)
    variants = viterbi(problem, order)
    start = problem.tour_cost(order, variants)
    nbrs = neighbour_lists(problem)
    for moves in (("2opt",), ("oropt",)):
        assert problem.tour_cost(*local_search(problem, order, variants, nbrs, moves=moves)) < 0.98 * start
    both = problem.tour_cost(*local_search(problem, order, variants, nbrs))
    assert (
        both
        <= min(
            problem.tour_cost(*local_search(problem, order, variants, nbrs, moves=(m,)))
            for m in ("2opt", "oropt")
        )
        * 1.01
    )


def test_neighbour_lists_are_the_nearest_layers():
    problem = _problem(2, 60)
    nbrs = neighbour_lists(problem, k=5)
    high = problem.high.reshape(60, 4, 3)
    gap = np.linalg.norm(high[:, None, :, None] - high[None, :, None, :], axis=-1).min(axis=(2, 3))  # (n, n)
    np.fill_diagonal(gap, np.inf)
    for a in range(60):
        assert set(nbrs[a]) == set(np.argsort(gap[a], kind="stable")[:5])


def test_order_layers_uses_the_heuristic_beyond_the_exact_limit_and_is_deterministic():
    corners, axes, n_lines, clearance, safe_z = _instance(9, 25)
    first = order_layers(corners, axes, n_lines, clearance, safe_z)
    assert first == order_layers(corners, axes, n_lines, clearance, safe_z)
    problem = ordering_problem(corners, axes, n_lines, clearance, safe_z)
    assert _valid(problem, *first)


def test_5000_layers():
    """The heuristic on 5,000 part-like layers: valid and well below its construction (timed in the bench)."""
    problem = random_layers(1, 5000)
    steps = heuristic_steps(problem)
    assert _valid(problem, *steps[-1][1:])
    assert problem.tour_cost(*steps[-1][1:]) < 0.95 * problem.tour_cost(*steps[0][1:])


def test_hilbert_keys_walk_a_grid_cell_by_cell():
    """Along the curve each cell of a 2^k grid is next to the one before (a Hilbert curve's property)."""
    side = 16
    cells = np.array([(x, y) for x in range(side) for y in range(side)], dtype=float)
    walk = cells[np.argsort(hilbert_keys(cells, bits=4))]
    assert len(np.unique(hilbert_keys(cells, bits=4))) == side * side
    assert np.all(np.abs(np.diff(walk, axis=0)).sum(axis=1) == 1)


def test_curve_construction_and_skipping_changed_moves_keep_the_quality(monkeypatch):
    """The many-layer settings (Hilbert start, the lean local search) on 400 layers:
    valid tours, each step no longer than the one before, within 2 % of the plain heuristic."""
    import workbench.plan.ordering as ordering
    import workbench.plan.ordering_search as search

    problem = random_layers(3, 400)
    plain = problem.tour_cost(*heuristic_order(problem))
    monkeypatch.setattr(ordering, "CURVE_FROM", 100)
    monkeypatch.setattr(search, "LEAN_FROM", 100)
    steps = heuristic_steps(problem)
    assert steps[0][0] == "hilbert curve"
    assert sorted(curve_order(problem).tolist()) == list(range(400))
    costs = [problem.tour_cost(order, variants) for _, order, variants in steps]
    assert all(_valid(problem, order, variants) for _, order, variants in steps)
    assert all(b <= a + 1e-9 for a, b in itertools.pairwise(costs))
    assert costs[-1] <= 1.02 * plain


@pytest.mark.parametrize("seed, n", [(0, 9), (1, 12), (2, 20), (3, 30), (4, 40)])
def test_polish_never_lengthens_and_leaves_no_improving_move(seed, n):
    from workbench.plan.ordering_search import _best_variants_cost, _polish_moves, polish

    problem = _problem(seed, n)
    order, variants = heuristic_order(problem)
    done, done_variants = polish(problem, order, variants, viterbi)
    assert _valid(problem, done, done_variants)
    cost = problem.tour_cost(done, done_variants)
    assert cost <= problem.tour_cost(order, variants) + 1e-9
    assert np.array_equal(done_variants, viterbi(problem, done))  # each tour with its best variants
    moves = np.asarray(done)[_polish_moves(n)]
    steps = problem.cost(problem.exit_[:, None, :, None], problem.entry[None, :, None, :])
    assert _best_variants_cost(steps, moves).min() >= cost - 1e-6
    one = moves[:1]  # the batched Viterbi is the tour's cost with its best variants
    assert _best_variants_cost(steps, one)[0] == pytest.approx(problem.tour_cost(one[0], viterbi(problem, one[0])))

