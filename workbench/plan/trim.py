"""Trimming lines to what they measure (beyond the article; the ``views`` planner).

A line's ends beyond the samples it measures are pure scan length: the profiles there add
nothing. Two passes, both exact in the planner's sensor model (a sample's profile is the one at
its coordinate along the line, since the fan's plane holds the view axis and the across direction):

- :func:`trim_to_seen`, on every candidate before the cover: each line shortened to the extent of
  what it sees (so the cover weighs a line by the length it really needs);
- :func:`trim_to_needed`, on the kept lines after the cover: each line (longest first) shortened
  to the extent of what no other kept line measures, then what it still measures updated, so the
  next line's needs take it into account. The measured set stays the same.

Both keep ``margin_mm`` (two scan steps) beyond the outermost sample: a sample is measured between
two consecutive profiles.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from workbench.frames import unit
from workbench.plan.lines import LayerLines


def margin_mm(step_mm: float) -> float:
    """Length kept beyond a line's outermost measured sample (mm): two scan steps (see the module)."""
    return 2.0 * step_mm


def along_line(ll: LayerLines, line: int, points: np.ndarray) -> np.ndarray:
    """(n,) coordinate of ``points`` (n, 3) mm along line ``line`` of ``ll``, from its start (mm)."""
    direction = unit(ll.ends[line] - ll.starts[line])
    return (np.asarray(points, dtype=float) - ll.starts[line]) @ direction


def _trimmed(ll: LayerLines, ranges: dict[int, tuple[float, float]]) -> LayerLines:
    """``ll`` with line i running over ``ranges[i]`` = (from, to) mm from its start (clipped to it)."""
    if not ranges:
        return ll
    starts, ends = ll.starts.copy(), ll.ends.copy()
    for i, (lo, hi) in ranges.items():
        length = float(np.linalg.norm(ll.ends[i] - ll.starts[i]))
        lo, hi = max(lo, 0.0), min(hi, length)
        if length <= 0.0 or hi <= lo or (lo <= 0.0 and hi >= length):
            continue
        direction = (ll.ends[i] - ll.starts[i]) / length
        starts[i], ends[i] = ll.starts[i] + lo * direction, ll.starts[i] + hi * direction
    return replace(ll, starts=starts, ends=ends)


def line_length(ll: LayerLines, line: int) -> float:
    """Length of line ``line`` of ``ll`` (mm)."""
    return float(np.linalg.norm(ll.ends[line] - ll.starts[line]))


def trim_to_seen(ll: LayerLines, sees: list[np.ndarray], points: np.ndarray, margin_mm: float) -> LayerLines:
    """``ll`` with each line shortened to the extent of the samples it sees (``sees[i]``: indices
    into ``points`` (S, 3) mm) plus ``margin_mm``; a line that sees nothing stays as it is."""
    ranges = {}
    for i, s in enumerate(sees):
        if len(s):
            a = along_line(ll, i, points[s])
            ranges[i] = (float(a.min()) - margin_mm, float(a.max()) + margin_mm)
    return _trimmed(ll, ranges)


def trim_to_needed(
    lls: list[LayerLines], layer: np.ndarray, line: np.ndarray, sees: list[np.ndarray], points: np.ndarray,
    sample_count: int, margin_mm: float,
) -> tuple[list[LayerLines], list[np.ndarray]]:  # fmt: skip
    """Kept lines (``layer[k]`` into ``lls``, ``line[k]`` in it, measuring ``sees[k]``) shortened,
    longest first, to the extent of the samples no other kept line measures (see the module).

    Returns the layers' lines (a new list; untouched layers are the same objects) and what each
    kept line measures after the trim; the union of those is the union of ``sees``.
    """
    count = np.zeros(sample_count, dtype=np.int64)
    for s in sees:
        np.add.at(count, s, 1)
    out_sees = list(sees)
    ranges: dict[int, dict[int, tuple[float, float]]] = {}
    lengths = np.array([line_length(lls[j], i) for j, i in zip(layer, line, strict=True)])
    for k in np.argsort(-lengths, kind="stable"):
        s = sees[k]
        need = count[s] == 1
        if not need.any():
            continue  # (only others' samples: the reverse delete keeps such a line only when it is alone)
        a = along_line(lls[layer[k]], int(line[k]), points[s])
        lo, hi = float(a[need].min()) - margin_mm, float(a[need].max()) + margin_mm
        keep = (a >= lo) & (a <= hi)
        count[s[~keep]] -= 1
        out_sees[k] = s[keep]
        ranges.setdefault(int(layer[k]), {})[int(line[k])] = (lo, hi)
    out = list(lls)
    for j, r in ranges.items():
        out[j] = _trimmed(lls[j], r)
    return out, out_sees
