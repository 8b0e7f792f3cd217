"""The ``views`` cover's transit prices (plan/cover.py ``PRICES``): the spanning tree of the opened
layers, the straight and the via-the-safe-height prices, and that no price lets the cover keep less
than its target or a line the others make redundant."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.plan import cover
from workbench.plan.cover import Candidate, select_lines
from workbench.plan.ordering import transit_costs


def _prim(d: np.ndarray) -> float:
    """Minimum spanning tree length of the complete graph with distances ``d`` (n, n), by Prim."""
    n = len(d)
    inside, total = [0], 0.0
    while len(inside) < n:
        rest = [j for j in range(n) if j not in inside]
        i, j = min(((i, j) for i in inside for j in rest), key=lambda e: d[e])
        total += d[i, j]
        inside.append(j)
    return total


@given(seed=st.integers(0, 10_000), n=st.integers(2, 7))
@settings(max_examples=40, deadline=None)
def test_tree_is_the_spanning_tree_and_bounds_the_best_path(seed, n):
    """tree_mm of straight distances = Prim's tree, between half the best open path through all
    layers and that path (brute force over the orders); of each pair it takes the shorter way."""
    rng = np.random.default_rng(seed)
    p = rng.uniform(-100.0, 100.0, (n, 3))
    d = np.linalg.norm(p[:, None] - p[None, :], axis=2)
    tree = cover.tree_mm(d)
    assert tree == pytest.approx(_prim(d), rel=1e-9)
    best = min(sum(d[a, b] for a, b in itertools.pairwise(order)) for order in itertools.permutations(range(n)))
    assert best / 2.0 - 1e-6 <= tree <= best + 1e-6
    longer_back = d + np.triu(rng.uniform(0.0, 50.0, (n, n)), 1)  # one way longer: the other counts
    assert cover.tree_mm(longer_back) == pytest.approx(tree, rel=1e-9)


def test_tree_of_layers_on_a_line_is_its_span():
    x = np.array([0.0, 1.0, 10.0, 4.0])
    assert cover.tree_mm(np.abs(x[:, None] - x[None, :])) == pytest.approx(10.0)
    assert cover.tree_mm(np.zeros((1, 1))) == 0.0


def test_cover_cost_with_the_tree_and_with_the_nearest():
    """Three layers at 0, 1 and 10 mm, one line each (1 mm): the nearest-other sum counts 1 + 1 + 9,
    the tree 1 + 9 and the first layer's opening."""
    x = np.array([0.0, 1.0, 10.0])
    transit = np.abs(x[:, None] - x[None, :])
    cands = [Candidate(layer=j, line=0, length_mm=1.0, sees=np.array([j])) for j in range(3)]
    args = (cands, np.ones(3), np.ones(3, bool), 1.0, np.zeros(3), transit, 5.0)
    assert cover._Cover.of(*args).cost([0, 1, 2]) == pytest.approx(3.0 + 11.0)
    assert cover._Cover.of(*args, tree=True).cost([0, 1, 2]) == pytest.approx(3.0 + 5.0 + 10.0)


def test_transit_prices():
    rng = np.random.default_rng(3)
    points = rng.uniform(-100, 100, (5, 3))
    axes = rng.normal(size=(5, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    lift, tree = cover.transit_price(0, points, axes, 50.0, 120.0)
    assert not tree and np.allclose(lift, transit_costs(points, axes, points, axes, 50.0, 120.0))
    straight = np.linalg.norm(points[:, None] - points[None, :], axis=2)
    for price in range(1, len(cover.PRICES)):
        d, tree = cover.transit_price(price, points, axes, 50.0, 120.0)
        assert tree and np.allclose(d, price * straight)
    assert np.all(lift >= straight - 1e-9)  # (retract and approach, or the way over: never shorter)


def random_cover(seed: int, n_cands: int, n_samples: int, n_layers: int) -> tuple:
    """A random cover problem: (its generator, to draw on from; candidates, sample weights (n,),
    visible (n,), layer points (L, 3), layer axes (L, 3), all +z)."""
    rng = np.random.default_rng(seed)
    cands = [Candidate(layer=int(rng.integers(n_layers)), line=k, length_mm=float(rng.uniform(1, 50)),
                       sees=np.unique(rng.integers(0, n_samples, rng.integers(1, n_samples + 1))))
             for k in range(n_cands)]  # fmt: skip
    w = rng.uniform(0.1, 2.0, n_samples)
    visible = rng.random(n_samples) < 0.9
    points = rng.uniform(-200, 200, (n_layers, 3))
    axes = np.tile([0.0, 0.0, 1.0], (n_layers, 1))
    return rng, cands, w, visible, points, axes


@given(
    seed=st.integers(0, 100_000),
    n_cands=st.integers(1, 14),
    n_samples=st.integers(1, 30),
    n_layers=st.integers(1, 5),
    target=st.sampled_from([0.5, 0.8, 0.95, 1.0]),
    price=st.integers(0, len(cover.PRICES) - 1),
)
@settings(max_examples=80, deadline=None)
def test_no_price_keeps_less_than_the_target_or_a_redundant_line(seed, n_cands, n_samples, n_layers, target, price):
    """Random covers: with every transit price the kept lines measure the target share of what the
    candidates can measure (the greedy, the redundant lines dropped and the layers closed), and no
    kept line can go without the rest falling below the target."""
    rng, cands, w, visible, points, axes = random_cover(seed, n_cands, n_samples, n_layers)
    transit, tree = cover.transit_price(price, points, axes, 50.0, 250.0)
    need_share = cover.reachable_target(cands, w, visible, target, 0.995)
    chosen = select_lines(cands, w, visible, need_share, rng.uniform(0, 20, n_layers), transit, 100.0, tree)
    assert len(set(chosen)) == len(chosen)
    w_vis = np.where(visible, w, 0.0)
    need = need_share * w_vis.sum() - 1e-9

    def measured(keep):
        seen = np.zeros(n_samples, dtype=bool)
        for c in keep:
            seen[cands[c].sees] = True
        return float(w_vis[seen].sum())

    reach = measured(range(n_cands))
    assert measured(chosen) >= min(need, reach) - 1e-9
    if measured(chosen) >= need:
        for c in chosen:
            rest = [k for k in chosen if k != c]
            assert not rest or measured(rest) < need
