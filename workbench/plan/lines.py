"""Scan lines (eq. 21) and viewpoints (eq. 22) of every layer."""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from dataclasses import dataclass, replace

import numpy as np

from workbench.errors import PlanError
from workbench.plan.layers import Layer
from workbench.plan.rectangles import LayerFrame, fit_layer

#: Refuse plans with more viewpoints than this (a step far too small for the part).
MAX_VIEWPOINTS = 5_000_000
#: Line directions tried against the minimum-area rectangle's: turned by these angles (deg), then
#: by these steps about the best of them.
TURN_CANDIDATES_DEG = np.arange(0.0, 180.0, 15.0)
TURN_REFINE_DEG = np.array([-10.0, -7.5, -5.0, -2.5, 2.5, 5.0, 7.5, 10.0])
#: Another direction replaces the article's only if it shortens the layer's path by more than this.
MIN_TURN_GAIN = 0.01
#: The directions are compared on at most this many pieces (every k-th); the chosen lines use all.
MAX_TURN_PIECES = 4_000
#: A line's turnaround (decelerate, step across, accelerate) costs about as much as scanning this
#: many effective widths, so a direction with more, shorter lines must save more than their length.
LINE_OVERHEAD = 1.0


@dataclass(frozen=True)
class LayerLines:
    """The scan lines of one layer, on its projection plane.

    effective_width_mm: the line width at the nearest depth the layer occupies (w * z_near / H):
        the fan is only w wide at the best distance, so lines are spaced by this, not by w.
    offsets_mm: (N,) line positions across the rectangle's short side, from its centre.
    starts, ends: (N, 3) line ends on Pi_j in the part frame (start at the -long side).
    """

    frame: LayerFrame
    effective_width_mm: float
    offsets_mm: np.ndarray
    starts: np.ndarray
    ends: np.ndarray

    def __post_init__(self) -> None:
        for a in (self.offsets_mm, self.starts, self.ends):
            a.setflags(write=False)

    @property
    def count(self) -> int:
        """Number of lines N."""
        return int(len(self.offsets_mm))


def effective_width(frame: LayerFrame, scan_width_mm: float, standoff_mm: float) -> float:
    """Line width (mm) at the point of the layer nearest the scanner (the fan narrows there)."""
    nearest_height = frame.layer.occupied_mm[1]
    z_near = standoff_mm - (nearest_height - frame.layer.mid_height_mm)
    return scan_width_mm * z_near / standoff_mm


def place_lines(frame: LayerFrame, scan_width_mm: float, standoff_mm: float) -> LayerLines:
    """Eq. (21): N = 1 if the short side fits the line, else ceil(short side / width), evenly spread.

    Each line is the centre of one of N equal strips across the short side; the strip is never
    wider than the effective width, so every depth the layer occupies is covered. Beyond the
    article, each line runs only as far along the long side as the layer's pieces in its strip
    reach (the rectangle's corners are often air), and a strip with no piece in it gets no line.
    """
    w_eff = effective_width(frame, scan_width_mm, standoff_mm)
    rect = frame.rect
    width = rect.width_mm
    n = 1 if width <= w_eff else int(math.ceil(width / w_eff))
    offsets = (np.arange(n) + 0.5) * (width / n) - width / 2
    long_dir = rect.long_dir
    across = np.array([-long_dir[1], long_dir[0]])
    # Pieces in rectangle coordinates: along the long side (s) and across it (t), per piece.
    tri = frame.layer.triangles
    uv = (tri.reshape(-1, 3) @ frame.basis.T).reshape(len(tri), 3, 2) - rect.centre  # (p, 3, 2)
    s = uv @ long_dir
    t = uv @ across
    half_strip = width / n / 2
    keep, starts_s, ends_s = [], [], []
    if n == 1 and t.min() >= offsets[0] - half_strip - 1e-9 and t.max() <= offsets[0] + half_strip + 1e-9:
        keep, starts_s, ends_s = [0], [s.min()], [s.max()]  # one strip holding every piece
    else:
        t_lo, t_hi = t.min(axis=1), t.max(axis=1)
        s_lo, s_hi = s.min(axis=1), s.max(axis=1)
        for i, o in enumerate(offsets):
            inside = (t_hi >= o - half_strip - 1e-9) & (t_lo <= o + half_strip + 1e-9)
            if inside.any():
                keep.append(i)
                starts_s.append(s_lo[inside].min())
                ends_s.append(s_hi[inside].max())
    offsets = offsets[keep]
    centres = rect.centre + offsets[:, None] * across
    starts = centres + np.array(starts_s)[:, None] * long_dir
    ends = centres + np.array(ends_s)[:, None] * long_dir
    return LayerLines(
        frame=frame,
        effective_width_mm=float(w_eff),
        offsets_mm=offsets,
        starts=frame.to_part(starts.reshape(-1, 2)),
        ends=frame.to_part(ends.reshape(-1, 2)),
    )


def layout_lengths_mm(uv: np.ndarray, motion_dirs: np.ndarray, w_eff: float) -> tuple[np.ndarray, np.ndarray]:
    """(K,) scan length plus the serpentine's moves between lines (mm) of the lines
    :func:`place_lines` would lay along each unit direction ``motion_dirs`` (K, 2) over pieces
    ``uv`` (p, 3, 2) in plane coordinates (strips of equal width, each line clipped to its pieces).
    Returns that and (K,) the number of lines."""
    corners = np.ascontiguousarray(np.asarray(uv).transpose(1, 0, 2)).reshape(-1, 2)
    return _corner_layout_lengths(corners, motion_dirs, w_eff)


def _corner_layout_lengths(
    corners: np.ndarray, motion_dirs: np.ndarray, w_eff: float
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`layout_lengths_mm` of the pieces' corners laid out corner-major (3p, 2): all first
    corners, then all second, then all third."""
    d = np.asarray(motion_dirs, dtype=float)
    k_count = len(d)
    across = np.stack([-d[:, 1], d[:, 0]], axis=1)
    # One BLAS product of the corners, (3p, 2) @ (2, 2K); the three corners of the pieces are then
    # contiguous (p, 2K) blocks, reduced element-wise to each piece's extents (min and max are exact,
    # so the extents over all corners are the extremes of the pieces' ones).
    st = (corners @ np.concatenate([d, across]).T).reshape(3, -1, 2 * k_count)
    st_lo = np.minimum(np.minimum(st[0], st[1]), st[2])  # per piece, (p, 2K)
    st_hi = np.maximum(np.maximum(st[0], st[1]), st[2])
    st_min, st_max = st_lo.min(axis=0), st_hi.max(axis=0)  # over all corners, (2K,)
    t0 = st_min[k_count:]
    width = st_max[k_count:] - t0
    n = np.where(width <= w_eff, 1, np.ceil(width / w_eff)).astype(np.int64)  # (K,)
    strip = np.where(width > 0, width / n, 1.0)
    # One strip: one line over the whole extent (what the strips below give for it, bit for bit).
    length = st_max[:k_count] - st_min[:k_count]
    count = np.ones(k_count, dtype=np.int64)
    several = np.flatnonzero(n > 1)
    if len(several) == k_count:  # every direction: the blocks as they are (no copies)
        length, count = _strip_lengths(
            st_lo[:, :k_count], st_hi[:, :k_count], st_lo[:, k_count:], st_hi[:, k_count:], t0, n, strip
        )
    elif len(several):
        length[several], count[several] = _strip_lengths(
            st_lo[:, several], st_hi[:, several], st_lo[:, several + k_count], st_hi[:, several + k_count],
            t0[several], n[several], strip[several],
        )
    return length, count


def _strip_lengths(
    s_lo: np.ndarray, s_hi: np.ndarray, t_lo: np.ndarray, t_hi: np.ndarray, t0: np.ndarray, n: np.ndarray,
    strip: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """:func:`layout_lengths_mm` for K directions of n (K,) strips ``strip`` (K,) wide from t0 (K,):
    the pieces' extents (p, K) along (s) and across (t) each direction (t0 their least t_lo). Returns
    (K,) lengths, lines."""
    k_count = len(n)
    n_max = int(n.max())
    # t_lo - t0 >= 0, so the strip indices need no clipping from below.
    first = np.minimum(((t_lo - t0) / strip).astype(np.int64), n - 1)
    last = np.minimum(((t_hi - t0) / strip).astype(np.int64), n - 1)
    # The strips' extents: every piece in its first strip, then the few that reach further in the rest.
    slot = first + np.arange(k_count) * n_max  # strip i of direction k at k * n_max + i
    lo = np.full(k_count * n_max, np.inf)
    hi = np.full(k_count * n_max, -np.inf)
    np.minimum.at(lo, slot.ravel(), s_lo.ravel())
    np.maximum.at(hi, slot.ravel(), s_hi.ravel())
    further = np.nonzero(last > first)
    if len(further[0]):
        span = (last - first)[further]
        expand = np.repeat(slot[further] + 1, span) + (np.arange(int(span.sum())) - np.repeat(np.cumsum(span) - span, span))
        np.minimum.at(lo, expand, np.repeat(s_lo[further], span))
        np.maximum.at(hi, expand, np.repeat(s_hi[further], span))
    lo, hi = lo.reshape(k_count, n_max), hi.reshape(k_count, n_max)
    used = np.isfinite(lo)
    # Each direction's used strips first, in order; then the j-th line of direction k is column j.
    order = np.argsort(~used, axis=1, kind="stable")
    lo, hi = np.take_along_axis(lo, order, axis=1), np.take_along_axis(hi, order, axis=1)
    offsets = order * strip[:, None]
    count = used.sum(axis=1)
    valid = np.arange(n_max)[None, :] < count[:, None]
    lo, hi = np.where(valid, lo, 0.0), np.where(valid, hi, 0.0)  # unused strips: no line
    scan = (hi - lo).sum(axis=1)
    # Line j runs forwards (ends at hi) when j is even, so j and j + 1 join at their hi ends, else at lo.
    along = np.where(np.arange(n_max - 1) % 2 == 0, np.diff(hi, axis=1), np.diff(lo, axis=1))
    joins = np.hypot(along, np.diff(offsets, axis=1))
    return scan + np.where(valid[:, 1:], joins, 0.0).sum(axis=1), count


def orient_lines(frame: LayerFrame, scan_width_mm: float, standoff_mm: float) -> LayerFrame:
    """Beyond the article: the line direction that gives the layer the shortest path.

    The article lays the lines along the minimum-area rectangle's long side. Once lines are clipped
    to the pieces in their strip, another direction is often much shorter (a curved band scanned
    across instead of along). Directions turned from the article's in 15 deg steps, then in 2.5 deg
    steps about the best, are compared by scan length plus the moves between lines plus
    ``LINE_OVERHEAD`` effective widths per line (:func:`layout_lengths_mm`, on at most
    ``MAX_TURN_PIECES`` pieces); the best replaces the article's only if it is more than
    ``MIN_TURN_GAIN`` shorter. Turns are measured from the minimum-area rectangle, so the choice
    moves with the part. Returns the frame to lay lines in.
    """
    w_eff = effective_width(frame, scan_width_mm, standoff_mm)
    triangles = frame.layer.triangles
    stride = max(1, math.ceil(len(triangles) / MAX_TURN_PIECES))
    sample = triangles[::stride]
    uv = (sample.reshape(-1, 3) @ frame.basis.T).reshape(len(sample), 3, 2) - frame.min_rect.centre
    corners = np.ascontiguousarray(uv.transpose(1, 0, 2)).reshape(-1, 2)
    d0 = frame.min_rect.long_dir

    def turned(deg: np.ndarray) -> np.ndarray:
        c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
        return np.stack([c * d0[0] - s * d0[1], s * d0[0] + c * d0[1]], axis=1)

    def cost(deg: np.ndarray) -> np.ndarray:
        length, lines = _corner_layout_lengths(corners, turned(deg), w_eff)
        return length + lines * LINE_OVERHEAD * w_eff

    coarse = cost(TURN_CANDIDATES_DEG)
    base = coarse[0]
    # Rounded so that near-ties resolve alike however the part stands (round-off differs).
    first = TURN_CANDIDATES_DEG[int(np.argmin(np.round(coarse / max(base, 1e-9), 6)))]
    angles = np.concatenate([[first], first + TURN_REFINE_DEG])
    fine = cost(angles)
    best = int(np.argmin(np.round(fine / max(base, 1e-9), 6)))
    if fine[best] >= (1.0 - MIN_TURN_GAIN) * base:
        return frame if frame.rect is frame.min_rect else frame.turned(d0)
    return frame.turned(turned(angles[best : best + 1])[0])


def scan_lines(frame: LayerFrame, scan_width_mm: float, standoff_mm: float) -> LayerLines:
    """Stage: the lines of a layer in the direction :func:`orient_lines` chooses."""
    return place_lines(orient_lines(frame, scan_width_mm, standoff_mm), scan_width_mm, standoff_mm)


#: Per scope (the last ``_SCOPES``), the lines of its last ``_LAYER_LINES_SIZE`` layers.
_LAYER_LINES: OrderedDict[int, tuple[object, OrderedDict[tuple, LayerLines]]] = OrderedDict()
_LAYER_LINES_LOCK = threading.Lock()
_SCOPES = 2
_LAYER_LINES_SIZE = 32


def layer_lines(layer: Layer, scan_width_mm: float, standoff_mm: float, scope: object) -> LayerLines:
    """``scan_lines(fit_layer(layer), w, H)``, kept for the last few layers laid within ``scope`` (an
    object whose life bounds the reuse, such as the mesh's ray caster: held, so its id stays its
    own) and equal bit for bit in every field: a re-plan that lays the same layer again (a step or
    clearance change, a theta_T change that keeps the views) takes its lines as they were."""
    key = (layer.region, layer.index, layer.axis.tobytes(), np.array(layer.window_mm).tobytes(),
           layer.triangles.shape, layer.triangles.tobytes(), layer.parent.tobytes(), float(scan_width_mm),
           float(standoff_mm))  # fmt: skip
    with _LAYER_LINES_LOCK:
        held = _LAYER_LINES.get(id(scope))
        if held is not None and held[0] is scope and key in held[1]:
            held[1].move_to_end(key)
            return held[1][key]
    lines = scan_lines(fit_layer(layer), scan_width_mm, standoff_mm)
    with _LAYER_LINES_LOCK:
        held = _LAYER_LINES.get(id(scope))
        if held is None or held[0] is not scope:
            held = _LAYER_LINES[id(scope)] = (scope, OrderedDict())
        _LAYER_LINES.move_to_end(id(scope))
        held[1][key] = lines
        while len(held[1]) > _LAYER_LINES_SIZE:
            held[1].popitem(last=False)
        while len(_LAYER_LINES) > _SCOPES:
            _LAYER_LINES.popitem(last=False)
    return lines


@dataclass(frozen=True)
class Viewpoints:
    """Viewpoints of every line of every layer, in one flat array (geometric order, not path order).

    positions: (V, 3) scanner origins in the part frame, mm (Pi_j offset back by H along -Sz).
    layer: (V,) index into the layer tuple; line: (V,) line index within the layer.
    line_slices: per layer, per line, (first, count) into the flat arrays.
    trigger: (V,) bool, the laser is on at the viewpoint (None: on everywhere). Off where the
        line crosses a gap (a hole, a step, air between patches of one view): :func:`gate_viewpoints`.
    """

    lines: tuple[LayerLines, ...]
    positions: np.ndarray
    layer: np.ndarray
    line: np.ndarray
    line_first: tuple[np.ndarray, ...]
    line_count: tuple[np.ndarray, ...]
    step_mm: float
    trigger: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.trigger is None:
            object.__setattr__(self, "trigger", np.ones(len(self.positions), dtype=bool))
        for a in (self.positions, self.layer, self.line, self.trigger, *self.line_first, *self.line_count):
            a.setflags(write=False)

    @property
    def gated(self) -> int:
        """Viewpoints with the trigger off."""
        return int(np.count_nonzero(~self.trigger))

    @property
    def count(self) -> int:
        """Number of viewpoints V."""
        return int(len(self.positions))


def viewpoints_per_line(length_mm: float, step_mm: float) -> int:
    """Viewpoints spaced exactly one step apart that span a line of ``length_mm``."""
    return int(math.ceil(length_mm / step_mm - 1e-9)) + 1


def sample_viewpoints(lines: tuple[LayerLines, ...], step_mm: float, standoff_mm: float) -> Viewpoints:
    """Eq. (22): cut every line at the scan step and move the points back by H along -Sz.

    A line of length L gets ceil(L / step) + 1 viewpoints exactly one step apart, centred on the
    line, so the profiles span at least its full length. Every layer's lines in one pass.
    """
    if not lines:
        return Viewpoints(lines=lines, positions=np.zeros((0, 3)), layer=np.zeros(0, dtype=np.int64),
                          line=np.zeros(0, dtype=np.int64), line_first=(), line_count=(), step_mm=float(step_mm))  # fmt: skip
    per_layer = np.array([ll.count for ll in lines], dtype=np.int64)
    starts = np.concatenate([ll.starts for ll in lines])
    ends = np.concatenate([ll.ends for ll in lines])
    n = np.ceil(np.linalg.norm(ends - starts, axis=1) / step_mm - 1e-9).astype(np.int64) + 1  # viewpoints_per_line
    total = int(n.sum())
    if total > MAX_VIEWPOINTS:
        raise PlanError(
            f"the plan would have {total:,} viewpoints (limit {MAX_VIEWPOINTS:,}): the scan step "
            f"{step_mm:g} mm is too small for this part; use a larger step"
        )
    layer_of_line = np.repeat(np.arange(len(lines)), per_layer)
    directions = np.array([ll.frame.rect.long_dir @ ll.frame.basis for ll in lines]).reshape(-1, 3)
    axes = np.array([ll.frame.layer.axis for ll in lines]).reshape(-1, 3)
    mids = 0.5 * (starts + ends) + standoff_mm * axes[layer_of_line]
    # Viewpoint k of line i sits (k - (n_i - 1) / 2) steps from the line's middle.
    line_of = np.repeat(np.arange(len(n)), n)
    first = np.cumsum(n) - n
    k = np.arange(total) - first[line_of]
    along = (k - (n[line_of] - 1) / 2) * step_mm
    layer = layer_of_line[line_of]
    split = np.cumsum(per_layer)[:-1]
    return Viewpoints(
        lines=lines,
        positions=mids[line_of] + along[:, None] * directions[layer],
        layer=layer,
        line=line_of - (np.cumsum(per_layer) - per_layer)[layer],
        line_first=tuple(np.split(first, split)),
        line_count=tuple(np.split(n, split)),
        step_mm=float(step_mm),
    )


def band_extents(
    s: np.ndarray, t: np.ndarray, t_lo: float | np.ndarray, t_hi: float | np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Exact extent along s of each triangle's part inside the band t_lo <= t <= t_hi.

    s, t: (p, 3) corner coordinates; the band's bounds one for all or (p, 1), one per triangle.
    Returns (s_lo, s_hi) (p,), NaN for triangles outside the band. The part inside is convex: its
    extreme s lie at corners inside the band or where the edges cross the band's two boundaries.
    """
    inside = (t >= t_lo - 1e-9) & (t <= t_hi + 1e-9)
    cands = [np.where(inside, s, np.nan)]
    s1, t1 = s[:, _NEXT_CORNER], t[:, _NEXT_CORNER]  # each edge's far corner
    dt = t1 - t
    crossing = np.abs(dt) > 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        for b in (t_lo, t_hi):
            u = (b - t) / dt
            ok = crossing & (u >= 0.0) & (u <= 1.0)
            cands.append(np.where(ok, s + u * (s1 - s), np.nan))
    # fmin / fmax pass over NaN (as nanmin and nanmax do) and give NaN where every candidate is NaN;
    # column by column (a reduction along a row of nine is slow).
    lo, hi = cands[0][:, 0].copy(), cands[0][:, 0].copy()
    for c in cands:
        for j in range(3):
            np.fmin(lo, c[:, j], out=lo)
            np.fmax(hi, c[:, j], out=hi)
    return lo, hi


#: Corner j's edge runs to corner _NEXT_CORNER[j].
_NEXT_CORNER = np.array([1, 2, 0])


def _layer_st(ll: LayerLines) -> tuple[np.ndarray, np.ndarray]:
    """The layer's pieces' corners (p, 3) along (s) and across (t) the lines, from the rectangle's centre."""
    frame = ll.frame
    rect = frame.rect
    long_dir = rect.long_dir
    across = np.array([-long_dir[1], long_dir[0]])
    tri = frame.layer.triangles
    uv = (tri.reshape(-1, 3) @ frame.basis.T).reshape(len(tri), 3, 2) - rect.centre
    return uv @ long_dir, uv @ across


#: Pieces whose corners all lie farther across than this beyond a line's band have no part in it
#: (:func:`band_extents` gives them NaN); they are left out before the exact extents.
_BAND_PREFILTER_MM = 1e-6


def _under_lines(ll: LayerLines, lines: np.ndarray, s_mm: list[np.ndarray], margin_mm: float) -> list[np.ndarray]:
    """:func:`surface_under_line` of each of ``lines`` (k,) of the layer at its positions ``s_mm``:
    the layer projected once, each line's band measured on the pieces that reach into it, all the
    lines' pieces in one pass of :func:`band_extents`."""
    frame = ll.frame
    rect = frame.rect
    s, t = _layer_st(ll)
    half = ll.effective_width_mm / 2.0
    band_lo, band_hi = ll.offsets_mm[lines] - half, ll.offsets_mm[lines] + half
    t_min, t_max = t.min(axis=1), t.max(axis=1)
    near = (t_max >= band_lo[:, None] - _BAND_PREFILTER_MM) & (t_min <= band_hi[:, None] + _BAND_PREFILTER_MM)
    which, piece = np.nonzero(near)  # by line, then by piece
    lo, hi = band_extents(s[piece], t[piece], band_lo[which, None], band_hi[which, None])
    keep = np.isfinite(lo)
    which, lo, hi = which[keep], lo[keep], hi[keep]
    order = np.lexsort((lo, which))  # each line's pieces by start (ties: piece order), lines in turn
    which, lo, hi = which[order], lo[order] - margin_mm, hi[order] + margin_mm
    bounds = np.searchsorted(which, np.arange(len(lines) + 1))
    out = []
    for k, line in enumerate(lines.tolist()):
        a, b = bounds[k], bounds[k + 1]
        if a == b:
            out.append(np.zeros(len(s_mm[k]), dtype=bool))
            continue
        reach = np.maximum.accumulate(hi[a:b])  # union of the intervals, sorted by start
        start_s = float(((ll.starts[line] - frame.origin) @ frame.basis.T - rect.centre) @ rect.long_dir)
        q = start_s + np.asarray(s_mm[k], dtype=float)
        j = np.searchsorted(lo[a:b], q, side="right") - 1
        out.append((j >= 0) & (reach[np.clip(j, 0, None)] >= q))
    return out


def surface_under_line(ll: LayerLines, line: int, s_mm: np.ndarray, margin_mm: float) -> np.ndarray:
    """(n,) whether the fan of ``line`` at positions ``s_mm`` along it (from its start, mm) has
    a piece of the layer under it: some piece reaches into the line's band (+- half the effective
    width across the line) within ``margin_mm`` along it (exact extents, :func:`band_extents`)."""
    return _under_lines(ll, np.array([line]), [s_mm], margin_mm)[0]


def gate_viewpoints(viewpoints: Viewpoints) -> Viewpoints:
    """The viewpoints with the trigger off where no piece of the layer is under the fan (beyond
    one step from the nearest piece along the line): a line that crosses a hole, a step or the air
    between patches of one view runs on with the laser off there."""
    trigger = np.ones(viewpoints.count, dtype=bool)
    step = viewpoints.step_mm
    for k, ll in enumerate(viewpoints.lines):
        if not ll.count:
            continue
        first, count = viewpoints.line_first[k], viewpoints.line_count[k]
        along = []
        for i in range(ll.count):
            n = int(count[i])
            length = float(np.linalg.norm(ll.ends[i] - ll.starts[i]))
            along.append((np.arange(n) - (n - 1) / 2) * step + length / 2)  # from the line's start
        for i, under in enumerate(_under_lines(ll, np.arange(ll.count), along, step)):
            trigger[first[i] : first[i] + len(under)] = under
    return replace(viewpoints, trigger=trigger)
