"""Scan lines, viewpoints (workbench.plan.lines), the path (workbench.plan.path) and the pipeline cache."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.frames import matrix_from_quat_wxyz, quat_wxyz_from_matrix
from workbench.params import ScanParams
from workbench.plan.clearance import clearance_of
from workbench.plan.lines import sample_viewpoints, viewpoints_per_line
from workbench.plan.ordering import EXACT_LIMIT, SAME_AXIS_DEG, order_layers, transit_costs, variant_corners
from workbench.plan.path import KINDS, build_path
from workbench.plan.pipeline import STAGES, Pipeline, plan_part

APPROACH, SCAN, RETRACT, TRANSIT = (KINDS.index(k) for k in ("approach", "scan", "retract", "transit"))

#: Extra parameter sets: many lines, many layers (Held-Karp and, beyond 8 layers, the heuristic).
VARIANTS = {
    "default": {},
    "thin": dict(depth_of_field_mm=20.0, scan_width_mm=60.0, step_mm=2.0),
    "many": dict(theta_t_deg=15.0, scan_width_mm=50.0, step_mm=5.0),
    # Scanner close to the part: retracts end below the safe height, so transits rise and descend.
    "close": dict(standoff_mm=40.0, depth_of_field_mm=30.0, step_mm=4.0, clearance_mm=20.0),
}
CASES = [(name, v) for name in ("airfoil", "rotary", "freeform") for v in VARIANTS]


@pytest.fixture(scope="module")
def plans(bench_parts, bench_plans):
    out = {}
    for name, variant in CASES:
        if variant == "default":
            out[name, variant] = bench_plans[name]
        else:
            out[name, variant] = plan_part(bench_parts[name], ScanParams(**VARIANTS[variant]))
    return out


def test_the_cases_cover_exact_and_heuristic_ordering(plans):
    counts = {key: len(p.layers.layers) for key, p in plans.items()}
    assert any(2 <= c <= EXACT_LIMIT for c in counts.values())
    assert any(c > EXACT_LIMIT for c in counts.values())
    assert any(max(ll.count for ll in p.lines) >= 5 for p in plans.values())
    # Both kinds of transit between layers below the safe height: via it (as without a part) and direct.
    def safe_z(p):
        return float(p.part.vertices[:, 2].max()) + p.params.clearance_mm

    rising = [build_path(p.viewpoints, p.params.clearance_mm, safe_z(p)) for p in plans.values()]
    assert any((path.kind == TRANSIT).any() for path in rising)
    assert any(_direct_moves_below(p.path, safe_z(p)) for p in plans.values())
    # ... and layers of one axis joined scan pose to scan pose (no retract and approach between).
    assert any(((p.path.kind[:-1] == SCAN) & (p.path.kind[1:] == SCAN) & (np.diff(p.path.layer) != 0)).any()
               for p in plans.values())  # fmt: skip


def _direct_moves_below(path, safe_z):
    """Position pairs joined straight between layers with one of them below the safe height: (retract,
    approach), and (last scan pose, first scan pose) where the two layers skip them."""
    k = path.kind
    skip = (k[:-1] == SCAN) & (k[1:] == SCAN) & (path.layer[:-1] != path.layer[1:])
    at = np.flatnonzero(((k[:-1] == RETRACT) & (k[1:] == APPROACH)) | skip)
    a, b = path.positions[at], path.positions[at + 1]
    below = (a[:, 2] < safe_z) | (b[:, 2] < safe_z)
    return list(zip(a[below], b[below], strict=True))


# ------------------------------------------------------------------------------------------ lines


@pytest.mark.parametrize("key", CASES, ids=lambda k: "-".join(k))
def test_lines_cover_the_short_side(plans, key):
    plan = plans[key]
    w, H = plan.params.scan_width_mm, plan.params.standoff_mm
    assert len(plan.lines) == len(plan.frames)
    for ll, frame in zip(plan.lines, plan.frames, strict=True):
        assert ll.frame is frame
        layer = frame.layer
        near = float((layer.triangles @ layer.axis).max())
        expected_eff = w * (H - (near - layer.mid_height_mm)) / H
        assert ll.effective_width_mm == pytest.approx(expected_eff, rel=1e-12)
        assert 0 < ll.effective_width_mm <= w + 1e-12
        width = frame.rect.width_mm
        n = 1 if width <= ll.effective_width_mm else math.ceil(width / ll.effective_width_mm)
        strip = width / n
        assert 1 <= ll.count <= n
        assert strip <= ll.effective_width_mm * (1 + 1e-12)
        if n > 1:
            assert (n - 1) * ll.effective_width_mm < width  # no line more than needed
        off = np.asarray(ll.offsets_mm)
        # Strips whose line the housing check left out (the scanner body would meet the part).
        housing_off = np.array([r["offset_mm"] for r in plan.housing.left_out
                                if (r["region"], r["layer"]) == (layer.region, layer.index)])  # fmt: skip
        # Lines sit on the centres of N equal strips across the short side (empty strips dropped).
        slot = (off + width / 2) / strip - 0.5
        np.testing.assert_allclose(slot, np.round(slot), atol=1e-9)
        # Lines lie on Pi_j, parallel to the scanner's Y, inside the rectangle's long side.
        axis = layer.axis
        np.testing.assert_allclose(ll.starts @ axis, layer.mid_height_mm, atol=1e-9)
        np.testing.assert_allclose(ll.ends @ axis, layer.mid_height_mm, atol=1e-9)
        d = ll.ends - ll.starts
        length = np.linalg.norm(d, axis=1)
        assert np.all(length <= frame.rect.length_mm + 1e-9)
        nonzero = length > 1e-9
        np.testing.assert_allclose(d[nonzero] / length[nonzero, None],
                                   np.broadcast_to(frame.R_part_scanner[:, 1], d[nonzero].shape), atol=1e-9)
        # Each line reaches every piece vertex of its strip along the long side, and no further.
        long_dir = frame.rect.long_dir
        across = np.array([-long_dir[1], long_dir[0]])
        uv = layer.triangles @ frame.basis.T - frame.rect.centre
        s_piece, t_piece = uv @ long_dir, uv @ across
        s_start = (ll.starts @ frame.basis.T - frame.rect.centre) @ long_dir
        s_end = (ll.ends @ frame.basis.T - frame.rect.centre) @ long_dir
        np.testing.assert_allclose((ll.starts @ frame.basis.T - frame.rect.centre) @ across, off, atol=1e-9)
        for i, o in enumerate(off):
            in_strip = (t_piece.max(axis=1) >= o - strip / 2) & (t_piece.min(axis=1) <= o + strip / 2)
            assert in_strip.any()
            assert s_piece[in_strip].min() == pytest.approx(s_start[i], abs=1e-6)
            assert s_piece[in_strip].max() == pytest.approx(s_end[i], abs=1e-6)
        # Every strip that holds a piece has its line.
        t_all = t_piece.reshape(-1)
        occupied = np.unique(np.clip(np.floor((t_all + width / 2) / strip), 0, n - 1).astype(int))
        housing_slot = np.round((housing_off + width / 2) / strip - 0.5).astype(int)
        assert set(occupied.tolist()) <= set(np.round(slot).astype(int).tolist()) | set(housing_slot.tolist())


@pytest.mark.parametrize("key", CASES, ids=lambda k: "-".join(k))
def test_viewpoints_one_step_apart_at_the_standoff(plans, key):
    plan = plans[key]
    vp = plan.viewpoints
    step, H = plan.params.step_mm, plan.params.standoff_mm
    assert vp.step_mm == step
    total = 0
    for k, ll in enumerate(plan.lines):
        layer = ll.frame.layer
        firsts, counts = vp.line_first[k], vp.line_count[k]
        assert len(firsts) == len(counts) == ll.count
        for li in range(ll.count):
            L = float(np.linalg.norm(ll.ends[li] - ll.starts[li]))
            pts = vp.positions[firsts[li] : firsts[li] + counts[li]]
            assert counts[li] == viewpoints_per_line(L, step) == math.ceil(L / step - 1e-9) + 1
            gaps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
            np.testing.assert_allclose(gaps, step, rtol=0, atol=1e-9)
            span = (counts[li] - 1) * step
            assert L - 1e-9 <= span < L + step
            # H from Pi_j along the outward axis (the laser looks back along -axis).
            np.testing.assert_allclose(pts @ layer.axis - layer.mid_height_mm, H, atol=1e-9)
            # On the line, centred on it, moving along the scanner's Y.
            centre = (ll.starts[li] + ll.ends[li]) / 2 + H * layer.axis
            np.testing.assert_allclose(pts.mean(axis=0), centre, atol=1e-9)
            if len(pts) > 1:
                direction = (pts[-1] - pts[0]) / np.linalg.norm(pts[-1] - pts[0])
                assert abs(direction @ ll.frame.R_part_scanner[:, 1]) == pytest.approx(1.0, abs=1e-12)
            assert (vp.layer[firsts[li] : firsts[li] + counts[li]] == k).all()
            assert (vp.line[firsts[li] : firsts[li] + counts[li]] == li).all()
            total += counts[li]
    assert total == vp.count == len(vp.positions)


def test_viewpoints_per_line_exact_multiples():
    assert viewpoints_per_line(100.0, 1.0) == 101
    assert viewpoints_per_line(100.0 + 1e-12, 1.0) == 101  # round-off does not add a profile
    assert viewpoints_per_line(100.5, 1.0) == 102
    assert viewpoints_per_line(0.0, 1.0) == 1


@given(step=st.floats(0.2, 20.0))
@settings(max_examples=25, deadline=None)
def test_viewpoint_spacing_for_any_step(bench_plans, step):
    plan = bench_plans["freeform"]
    vp = sample_viewpoints(plan.lines, step, plan.params.standoff_mm)
    for k, ll in enumerate(plan.lines):
        lengths = np.linalg.norm(ll.ends - ll.starts, axis=1)
        for first, count, length in zip(vp.line_first[k], vp.line_count[k], lengths, strict=True):
            pts = vp.positions[first : first + count]
            np.testing.assert_allclose(np.linalg.norm(np.diff(pts, axis=0), axis=1), step, atol=1e-9)
            assert length - 1e-9 <= (count - 1) * step < length + step


# ------------------------------------------------------------------------------------------- path


def _rows_sorted(a: np.ndarray) -> np.ndarray:
    return a[np.lexsort(a.T[::-1])]


def _corner_points(plan, k):
    vp = plan.viewpoints
    first, count = vp.line_first[k], vp.line_count[k]
    p = vp.positions
    return np.array([p[first[0]], p[first[0] + count[0] - 1], p[first[-1]], p[first[-1] + count[-1] - 1]])


def _transit_length(p, axis_p, q, axis_q, c, safe_z, obstacle=None):
    """Independent but for the free test: straight from p to q when the axes agree within
    SAME_AXIS_DEG and that move is free of the part (``obstacle``); else retract c, rise to safe_z if
    either end is below it and the straight move is not free, cross, descend, approach c."""
    same = float(np.dot(axis_p, axis_q)) >= math.cos(math.radians(SAME_AXIS_DEG))
    if obstacle is not None and same and obstacle.free(p, q)[0]:
        return float(np.linalg.norm(p - q))
    r_p, r_q = p + c * axis_p, q + c * axis_q
    if (r_p[2] < safe_z or r_q[2] < safe_z) and (obstacle is None or not obstacle.free(r_p, r_q)[0]):
        hp, hq = r_p.copy(), r_q.copy()
        hp[2], hq[2] = max(r_p[2], safe_z), max(r_q[2], safe_z)
        middle = (hp[2] - r_p[2]) + np.linalg.norm(hp - hq) + (hq[2] - r_q[2])
    else:
        middle = np.linalg.norm(r_p - r_q)
    return 2 * c + float(middle)


@pytest.mark.parametrize("key", CASES, ids=lambda k: "-".join(k))
def test_path_structure(plans, key):
    plan = plans[key]
    path, vp = plan.path, plan.viewpoints
    n_layers = len(plan.lines)
    c = plan.params.clearance_mm
    assert sorted(path.order) == list(range(n_layers))
    assert len(path.variants) == n_layers and set(path.variants) <= {0, 1, 2, 3}
    # Every viewpoint exactly once in the scan rows.
    scan = path.kind == SCAN
    assert scan.sum() == vp.count
    np.testing.assert_array_equal(_rows_sorted(path.positions[scan]), _rows_sorted(np.asarray(vp.positions)))
    # Layers run in blocks, in path.order; each block: [transit x2], approach, scan..., retract.
    assert path.kind[0] == APPROACH and path.kind[-1] == RETRACT
    change = np.flatnonzero(np.diff(path.layer)) + 1
    blocks = np.split(np.arange(len(path.kind)), change)
    assert [int(path.layer[b[0]]) for b in blocks] == list(path.order)
    # (A move between two layers of one axis may run straight from scan pose to scan pose: then the
    # first has no retract and the next no approach.)
    skipped = False
    for t, (b, k, v) in enumerate(zip(blocks, path.order, path.variants, strict=True)):
        kinds = path.kind[b]
        transit = kinds == TRANSIT
        assert transit.sum() in ((0,) if t == 0 or skipped else (0, 2))
        assert (kinds[: transit.sum()] == TRANSIT).all()
        rest = kinds[transit.sum():]
        assert (rest[0] == APPROACH) != skipped
        skipped = rest[-1] != RETRACT
        inner = slice(int(rest[0] == APPROACH), len(rest) - int(not skipped))
        assert (rest[inner] == SCAN).all()
        ll, frame = plan.lines[k], plan.frames[k]
        axis = frame.layer.axis
        pos = path.positions[b][transit.sum():]
        scan_pos = pos[inner]
        if rest[0] == APPROACH:
            np.testing.assert_allclose(pos[0], scan_pos[0] + c * axis, atol=1e-9)  # approach behind entry
        if not skipped:
            np.testing.assert_allclose(pos[-1], scan_pos[-1] + c * axis, atol=1e-9)  # retract behind exit
        else:  # the next layer has the same axis
            nxt = plan.frames[path.order[t + 1]].layer.axis
            assert np.dot(axis, nxt) >= math.cos(math.radians(SAME_AXIS_DEG))
        # Entry and exit are the variant's corners.
        corners = _corner_points(plan, k)
        entry, exit_ = variant_corners(ll.count)[v]
        np.testing.assert_array_equal(scan_pos[0], corners[entry])
        np.testing.assert_array_equal(scan_pos[-1], corners[exit_])
        # Orientation constant over the layer's own poses, equal to the frame's, Z = -axis.
        quats = path.quat_wxyz[b][transit.sum():]
        assert (quats == quats[0]).all()
        R = matrix_from_quat_wxyz(quats[0])
        np.testing.assert_allclose(R, frame.R_part_scanner, atol=1e-9)
        np.testing.assert_allclose(R[:, 2], -axis, atol=1e-9)
        assert abs(R[:, 1] @ (frame.rect.long_dir @ frame.basis)) == pytest.approx(1.0, abs=1e-9)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-9)
        np.testing.assert_allclose(np.cross(R[:, 0], R[:, 1]), R[:, 2], atol=1e-9)
        # Serpentine: run lines are adjacent geometric lines, alternating direction.
        scan_rows = b[path.kind[b] == SCAN]
        run_line = path.line[scan_rows]
        assert (np.diff(run_line) >= 0).all() and run_line[0] == 0 and run_line[-1] == ll.count - 1
        runs = [path.positions[scan_rows[run_line == r]] for r in range(ll.count)]
        dirs = [r[-1] - r[0] for r in runs]
        for a, d in zip(dirs[:-1], dirs[1:], strict=True):
            if np.linalg.norm(a) > 0 and np.linalg.norm(d) > 0:
                assert a @ d < 0
        across = np.array([r.mean(axis=0) @ frame.R_part_scanner[:, 0] for r in runs])
        if ll.count > 1:
            steps = np.diff(across)
            assert (steps > 0).all() or (steps < 0).all()
            # Neighbouring lines sit a whole number of strips apart (empty strips have no line).
            strip = frame.rect.width_mm / (1 if frame.rect.width_mm <= ll.effective_width_mm
                                           else math.ceil(frame.rect.width_mm / ll.effective_width_mm))
            ratio = np.abs(steps) / strip
            np.testing.assert_allclose(ratio, np.round(ratio), atol=1e-6)
            assert (np.round(ratio) >= 1).all()
        # Transit orientation: rise keeps the previous layer's, descent takes this one's.
        if transit.sum() == 2 and t > 0:
            prev = plan.frames[path.order[t - 1]]
            q_prev = quat_wxyz_from_matrix(prev.R_part_scanner)
            np.testing.assert_allclose(path.quat_wxyz[b[0]], q_prev, atol=1e-12)
            np.testing.assert_allclose(path.quat_wxyz[b[1]], quats[0], atol=1e-12)


@pytest.mark.parametrize("key", CASES, ids=lambda k: "-".join(k))
def test_path_lengths(plans, key):
    plan = plans[key]
    path, vp = plan.path, plan.viewpoints
    step, c = plan.params.step_mm, plan.params.clearance_mm
    safe_z = float(plan.part.vertices[:, 2].max()) + c
    line_lengths = sum(((cnt - 1) * step).sum() for cnt in vp.line_count)
    assert path.scan_length_mm == pytest.approx(line_lengths, rel=1e-9)
    clipped_lengths = sum(np.linalg.norm(ll.ends - ll.starts, axis=1).sum() for ll in plan.lines)
    assert clipped_lengths - 1e-6 <= path.scan_length_mm
    assert path.scan_length_mm <= sum(ll.count * ll.frame.rect.length_mm for ll in plan.lines) + sum(
        ll.count for ll in plan.lines) * step + 1e-6
    # Transit: approach and retract of every layer, line-to-line steps, and the moves between layers.
    table = {k: variant_corners(ll.count) for k, ll in enumerate(plan.lines)}
    obstacle = clearance_of(plan.part, c)

    # Line-to-line links, read off the path: consecutive scan rows of one layer on different lines.
    scan = path.kind == SCAN
    link = scan[1:] & scan[:-1] & (path.layer[1:] == path.layer[:-1]) & (path.line[1:] != path.line[:-1])
    links = float(np.linalg.norm(np.diff(path.positions, axis=0), axis=1)[link].sum())
    assert int(link.sum()) == sum(ll.count - 1 for ll in plan.lines)

    def total_transit(order, variants):
        within = sum(2 * c for _ in plan.lines) + links
        between = 0.0
        for (a, va), (b, vb) in itertools.pairwise(zip(order, variants, strict=True)):
            p = _corner_points(plan, a)[table[a][va][1]]
            q = _corner_points(plan, b)[table[b][vb][0]]
            axis_a, axis_b = plan.lines[a].frame.layer.axis, plan.lines[b].frame.layer.axis
            between += _transit_length(p, axis_a, q, axis_b, c, safe_z, obstacle)
            between -= 2 * c  # counted in the layers' own approach and retract
        return within + between

    assert path.transit_length_mm == pytest.approx(total_transit(path.order, path.variants), rel=1e-9)
    assert path.path_length_mm == pytest.approx(path.scan_length_mm + path.transit_length_mm)
    unordered = total_transit(list(range(len(plan.lines))), [0] * len(plan.lines))
    if len(plan.lines) <= EXACT_LIMIT:
        assert path.transit_length_mm <= unordered + 1e-9
    # The stored lengths are the polyline's own.
    seg = np.linalg.norm(np.diff(path.positions, axis=0), axis=1)
    assert seg.sum() == pytest.approx(path.path_length_mm, rel=1e-12)
    # Transit waypoints: the rise and descent sit at the safe height.
    transit_rows = np.flatnonzero(path.kind == TRANSIT)
    if len(transit_rows):
        assert (path.positions[transit_rows, 2] >= safe_z - 1e-9).all()
    # Direct moves below the safe height keep the clearance from the part (trimesh's own distance).
    mesh = trimesh.Trimesh(plan.part.vertices, plan.part.faces, process=False)
    for a, b in _direct_moves_below(path, safe_z)[:8]:
        _, dist, _ = trimesh.proximity.closest_point(mesh, a + np.linspace(0, 1, 41)[:, None] * (b - a))
        assert dist.min() >= c - 1e-9


@pytest.mark.parametrize("n_lines", range(1, 8))
def test_variant_corners_match_a_simulated_serpentine(n_lines):
    table = variant_corners(n_lines)
    assert table.shape == (4, 2)
    for v in range(4):
        run = list(range(n_lines))[::-1] if v & 2 else list(range(n_lines))
        backwards = bool(v & 1)
        visits = []
        for t, li in enumerate(run):
            forward = (t % 2 == 0) != backwards
            ends = ("start", "end") if forward else ("end", "start")
            visits += [(li, ends[0]), (li, ends[1])]

        def corners_of(li, end):
            """Corner ids naming (line li, its start or end); with one line both names fit."""
            ids = set()
            if li == 0:
                ids.add(0 if end == "start" else 1)
            if li == n_lines - 1:
                ids.add(2 if end == "start" else 3)
            return ids

        assert table[v][0] in corners_of(*visits[0])
        assert table[v][1] in corners_of(*visits[-1])
    # Reversing a serpentine (enter at its exit) is again one of the four variants.
    pairs = {tuple(r) for r in table}
    assert all((x, e) in pairs for e, x in pairs)


# ------------------------------------------------------------------------------ ordering, exactly


def _brute_force_order(corners, axes, n_lines, clearance, safe_z):
    n = len(corners)
    pts = corners.reshape(-1, 3)
    cost = transit_costs(pts, np.repeat(axes, 4, axis=0), pts, np.repeat(axes, 4, axis=0), clearance, safe_z)
    table = [variant_corners(int(k)) for k in n_lines]
    combos = np.array(list(itertools.product(range(4), repeat=n)))  # (4^n, n)
    best = np.inf
    for perm in itertools.permutations(range(n)):
        ent = np.stack([4 * p + table[p][combos[:, t], 0] for t, p in enumerate(perm)], 1)
        ext = np.stack([4 * p + table[p][combos[:, t], 1] for t, p in enumerate(perm)], 1)
        total = cost[ext[:, :-1], ent[:, 1:]].sum(axis=1)
        best = min(best, float(total.min()))
    return best, cost, table


def _tour_cost(order, variants, cost, table):
    e = [4 * p + table[p][v][0] for p, v in zip(order, variants, strict=True)]
    x = [4 * p + table[p][v][1] for p, v in zip(order, variants, strict=True)]
    return float(sum(cost[x[i], e[i + 1]] for i in range(len(order) - 1)))


def _random_instance(seed, n):
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-400, 400, (n, 1, 3))
    corners = centres + rng.uniform(-150, 150, (n, 4, 3))
    axes = rng.normal(size=(n, 3))
    axes[:, 2] = np.abs(axes[:, 2]) + 0.3
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    n_lines = rng.integers(1, 6, n)
    safe_z = float(rng.uniform(-200, 600))
    return corners, axes, n_lines, float(rng.uniform(0, 80)), safe_z


@given(seed=st.integers(0, 100_000), n=st.integers(2, 5))
@settings(max_examples=30, deadline=None)
def test_order_layers_equals_brute_force(seed, n):
    corners, axes, n_lines, clearance, safe_z = _random_instance(seed, n)
    order, variants = order_layers(corners, axes, n_lines, clearance, safe_z)
    assert sorted(order) == list(range(n)) and all(0 <= v < 4 for v in variants)
    best, cost, table = _brute_force_order(corners, axes, n_lines, clearance, safe_z)
    got = _tour_cost(order, variants, cost, table)
    assert got == pytest.approx(best, rel=1e-12, abs=1e-9)
    assert got <= _tour_cost(list(range(n)), [0] * n, cost, table) + 1e-9


@pytest.mark.parametrize("seed, n", [(1, 6), (2, 6), (3, 6)])
def test_order_layers_equals_brute_force_larger(seed, n):
    corners, axes, n_lines, clearance, safe_z = _random_instance(seed, n)
    order, variants = order_layers(corners, axes, n_lines, clearance, safe_z)
    best, cost, table = _brute_force_order(corners, axes, n_lines, clearance, safe_z)
    assert _tour_cost(order, variants, cost, table) == pytest.approx(best, rel=1e-12, abs=1e-9)


@given(seed=st.integers(0, 100_000), n=st.integers(9, 16))
@settings(max_examples=15, deadline=None)
def test_order_layers_heuristic_gives_a_valid_tour(seed, n):
    corners, axes, n_lines, clearance, safe_z = _random_instance(seed, n)
    order, variants = order_layers(corners, axes, n_lines, clearance, safe_z)
    assert sorted(order) == list(range(n)) and len(variants) == n and all(0 <= v < 4 for v in variants)


def test_transit_costs_match_the_polyline():
    rng = np.random.default_rng(5)
    a, b = rng.uniform(-300, 300, (6, 3)), rng.uniform(-300, 300, (5, 3))
    axis_a, axis_b = np.array([0.0, 0, 1]), np.array([0.6, 0, 0.8])
    got = transit_costs(a, axis_a, b, axis_b, 40.0, 100.0)
    for i in range(6):
        for j in range(5):
            assert got[i, j] == pytest.approx(_transit_length(a[i], axis_a, b[j], axis_b, 40.0, 100.0), rel=1e-12)


# ------------------------------------------------------------------------------------- pipeline


def test_pipeline_cache_reruns_only_what_changed(bench_parts):
    part = bench_parts["freeform"]
    base = ScanParams()
    pipe = Pipeline(entries_per_stage=8)
    first = pipe.run(part, base)
    assert first.cached == ()
    again = pipe.run(part, base)
    assert again.cached == STAGES
    assert again.path is first.path

    expect = {
        "step_mm": (2.0, ("refine", "segment", "select", "layers", "rectangles", "lines")),
        "theta_t_deg": (20.0, ("refine",)),
        "scan_all": (True, ("refine",)),
        "depth_of_field_mm": (60.0, ("refine", "segment", "select")),
        "standoff_mm": (300.0, ("refine", "segment", "select", "layers", "rectangles")),
        "clearance_mm": (80.0, ("refine", "segment", "select", "layers", "rectangles", "lines", "viewpoints")),
        "scan_width_mm": (80.0, ()),
        "rate_hz": (100.0, STAGES),
    }
    for name, (value, cached) in expect.items():
        params = dataclasses.replace(base, **{name: value})
        plan = pipe.run(part, params)
        assert plan.cached == cached, name
        fresh = plan_part(part, params)
        np.testing.assert_array_equal(plan.viewpoints.positions, fresh.viewpoints.positions)
        np.testing.assert_array_equal(plan.path.positions, fresh.path.positions)
        np.testing.assert_array_equal(plan.segmentation.label, fresh.segmentation.label)
        if "refine" in cached:
            assert plan.mesh is first.mesh
        if name == "step_mm":
            assert plan.lines is first.lines and plan.viewpoints is not first.viewpoints
            assert plan.viewpoints.step_mm == 2.0
        if name == "theta_t_deg":
            assert plan.segmentation is not first.segmentation and plan.segmentation.region_count > 0


def test_pipeline_lru_forgets_old_entries(bench_parts):
    part = bench_parts["airfoil"]
    pipe = Pipeline(entries_per_stage=1)
    a, b = ScanParams(), ScanParams(theta_t_deg=20.0)
    pipe.run(part, a)
    pipe.run(part, b)
    assert pipe.run(part, a).cached == ("refine",)


def test_pipeline_separates_parts(bench_parts):
    pipe = Pipeline()
    pipe.run(bench_parts["airfoil"], ScanParams())
    other = pipe.run(bench_parts["rotary"], ScanParams())
    assert other.cached == ()
    assert other.segmentation.region_count == plan_part(bench_parts["rotary"]).segmentation.region_count


def _arrays(obj, seen, path="plan", skip=()):
    """Every numpy array reachable from a plan's dataclasses and tuples, with its attribute path."""
    if id(obj) in seen:
        return
    seen.add(id(obj))
    if isinstance(obj, np.ndarray):
        yield path, obj
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            if f.name in skip:
                continue
            yield from _arrays(getattr(obj, f.name), seen, f"{path}.{f.name}", skip)
    elif isinstance(obj, tuple):
        for i, x in enumerate(obj):
            yield from _arrays(x, seen, f"{path}[{i}]", skip)


def test_plan_arrays_are_read_only(bench_plans):
    plan = bench_plans["rotary"]
    # Frames (and the lines' reference to them) are checked in the test below.
    found = list(_arrays(plan, set(), skip=("frames", "frame")))
    assert len(found) > 20
    writable = [p for p, a in found if a.flags.writeable]
    assert writable == []
    with pytest.raises(ValueError):
        plan.viewpoints.positions[0, 0] = 1.0


def test_layer_frame_arrays_are_read_only(bench_plans):
    frame = bench_plans["rotary"].frames[0]
    arrays = {
        "origin": frame.origin,
        "basis": frame.basis,
        "hull": frame.hull,
        "R_part_scanner": frame.R_part_scanner,
        "rect.centre": frame.rect.centre,
        "rect.long_dir": frame.rect.long_dir,
    }
    assert [name for name, a in arrays.items() if a.flags.writeable] == []


# ------------------------------------------------------------------- line direction (beyond the article)


def _serpentine_length(ll) -> float:
    """Scan length plus the straight joins between consecutive lines of a serpentine, from the lines."""
    starts, ends = np.asarray(ll.starts), np.asarray(ll.ends)
    total = float(np.linalg.norm(ends - starts, axis=1).sum())
    for i in range(len(starts) - 1):
        a = ends[i] if i % 2 == 0 else starts[i]
        b = ends[i + 1] if i % 2 == 0 else starts[i + 1]
        total += float(np.linalg.norm(b - a))
    return total


@pytest.mark.parametrize("name", ["airfoil", "rotary", "freeform"])
def test_layout_estimate_matches_the_lines_laid(bench_plans, name):
    from workbench.plan.lines import layout_lengths_mm, place_lines

    w, H = ScanParams().scan_width_mm, ScanParams().standoff_mm
    for frame in bench_plans[name].frames:
        for turned in (frame, frame.turned(frame.min_rect.long_dir), frame.turned(frame.min_rect.long_dir @ [[0, 1], [-1, 0]])):
            ll = place_lines(turned, w, H)
            tri = frame.layer.triangles
            uv = (tri.reshape(-1, 3) @ frame.basis.T).reshape(len(tri), 3, 2) - turned.rect.centre
            estimate, lines = layout_lengths_mm(uv, turned.rect.long_dir[None, :], ll.effective_width_mm)
            assert estimate[0] == pytest.approx(_serpentine_length(ll), rel=0.02) and lines[0] == ll.count


@pytest.mark.parametrize("name", ["airfoil", "rotary", "freeform"])
def test_turned_lines_are_never_longer_than_the_articles(bench_parts, bench_plans, name):
    from workbench.plan.alternatives import plan as make_plan

    article = bench_plans[name]
    literal = make_plan(bench_parts[name], ScanParams(), "article-rect")
    for ours, theirs in zip(article.lines, literal.lines, strict=True):
        assert theirs.frame.rect is theirs.frame.min_rect
        assert _serpentine_length(ours) <= _serpentine_length(theirs) * 1.005
    # On the airfoil the bands are scanned across: a third less scanning than along the rectangle.
    if name == "airfoil":
        assert article.path.scan_length_mm < 0.75 * literal.path.scan_length_mm


def test_a_flat_rectangle_keeps_the_articles_direction(mk):
    from workbench.part import part_from_arrays

    v, f = mk.flat_grid(10, 300.0)
    v[:, 1] *= 0.5  # 300 x 150 mm: lines along the long side are already the shortest layout
    plan = plan_part(part_from_arrays(v, f, name="plate"))
    (frame,) = plan.frames
    assert frame.rect is frame.min_rect


def test_too_many_scan_poses_is_refused_with_what_to_do(monkeypatch):
    """A part in the wrong units (metres of scan line at 1 mm) is refused with the count and the way out."""
    from workbench.catalog import resolve_part
    from workbench.errors import PlanError
    from workbench.plan import pipeline

    monkeypatch.setattr(pipeline, "MAX_SCAN_POSES", 1_000)
    with pytest.raises(PlanError, match=r"scan poses .* check its units, or raise the scan step"):
        pipeline.plan_part(resolve_part("rotary"), ScanParams())


def test_too_many_scan_poses_is_refused_by_the_views_planner_before_its_cover(monkeypatch):
    """The views planner refuses the same way (the shared rule), before it samples or casts a line's poses."""
    from workbench.catalog import resolve_part
    from workbench.errors import PlanError
    from workbench.plan import cover, pipeline, views
    from workbench.plan.alternatives import plan

    views.clear_cache()
    monkeypatch.setattr(pipeline, "MAX_SCAN_POSES", 1_000)
    monkeypatch.setattr(cover, "line_poses", lambda *a: pytest.fail("poses sampled before the refusal"))
    with pytest.raises(PlanError, match=r"the views' lines would have [\d,]+ scan poses .* check its units"):
        plan(resolve_part("rotary"), ScanParams(), "views")
    views.clear_cache()
