"""The planners compared under round-off: each part planned on copies moved by a small random rigid
motion and jittered by 1e-9..1e-6 mm, the figures reported as median and spread (min..max).

A difference whose sign changes across the copies depends on round-off, not on the planners: the
report marks it so (:func:`sign`) instead of publishing one run's sign. Copy 0 is the part as it is.
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from typing import Any

import numpy as np

from workbench.errors import WorkbenchError
from workbench.params import ScanParams
from workbench.part import Part, part_from_arrays

#: Vertex jitter (Gaussian sigma per coordinate, mm) of copy k >= 1: JITTER_MM[(k - 1) % 4].
JITTER_MM = (1e-9, 1e-8, 1e-7, 1e-6)
#: The rigid motion of the even copies (the odd ones are only jittered): a turn of up to this many
#: degrees about a random axis through the part's centre, then a shift of up to this many mm along
#: each axis.
MAX_TURN_DEG = 0.01
MAX_SHIFT_MM = 5.0
#: Figures summarised per part and method (keys of :func:`sample_figures`).
FIGURES = ("regions", "lines", "scan_mm", "transit_mm", "path_mm")


def perturbed_part(part: Part, copy: int, seed: int = 0) -> Part:
    """Copy ``copy`` of ``part``: 0 is the part itself; k >= 1 is jittered, and the even ones turned and
    shifted first (see the module's constants); drawn from ``seed`` and ``copy``, so every run makes
    the same copies."""
    if copy == 0:
        return part
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng([seed, copy])
    moved = part.vertices
    if copy % 2 == 0:
        axis = rng.normal(size=3)
        turn = Rotation.from_rotvec(axis / np.linalg.norm(axis) * np.radians(rng.uniform(0.0, MAX_TURN_DEG)))
        centre = moved.mean(axis=0)
        moved = turn.apply(moved - centre) + centre + rng.uniform(-MAX_SHIFT_MM, MAX_SHIFT_MM, size=3)
    jitter = JITTER_MM[(copy - 1) % len(JITTER_MM)]
    moved = moved + rng.normal(scale=jitter, size=moved.shape)
    return part_from_arrays(moved, part.faces, name=part.name)


def sample_figures(plan) -> dict[str, float]:
    """The figures of one plan that :func:`robustness` summarises: counts and lengths (mm)."""
    return {
        "regions": plan.segmentation.region_count,
        "lines": int(sum(ll.count for ll in plan.lines)),
        "scan_mm": plan.path.scan_length_mm,
        "transit_mm": plan.path.transit_length_mm,
        "path_mm": plan.path.path_length_mm,
    }


def spread(values: Sequence[float]) -> tuple[float, float, float]:
    """(median, min, max) of ``values``."""
    return float(statistics.median(values)), float(min(values)), float(max(values))


def sign(low: float, high: float, digits: int = 0) -> str:
    """The sign of a spread (low..high) as the report shows it, rounded to ``digits`` decimals: "+" when
    all of it is above zero, "-" when below, "0" when it is zero, else "+/-" (the sign depends on the
    copy: round-off or the motion, not the planner)."""
    low, high = round(low, digits), round(high, digits)
    if low > 0:
        return "+"
    if high < 0:
        return "-"
    if low == high == 0:
        return "0"
    return "+/-"


def robustness(
    parts: dict[str, Part], methods: Sequence[str], copies: int, params: ScanParams | None = None, seed: int = 0
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Plan ``copies`` copies of each part (:func:`perturbed_part`) with each method.

    Returns (rows, differences). A row per part and method: ``copies``, ``failed`` (copies the
    method could not plan) and (median, min, max) of each of FIGURES. A difference per part and
    method other than ``article``: (median, min, max) over the copies of that method's figure minus
    the article's on the same copy, for regions and the lengths.
    """
    from workbench.plan.alternatives import plan as make_plan

    params = params or ScanParams()
    rows, diffs = [], []
    for name, part in parts.items():
        samples: dict[str, list[dict[str, float] | None]] = {m: [] for m in methods}
        for k in range(copies):
            copy = perturbed_part(part, k, seed)
            for method in methods:
                try:
                    samples[method].append(sample_figures(make_plan(copy, params, method)))
                except WorkbenchError:
                    samples[method].append(None)
        for method, got in samples.items():
            ok = [g for g in got if g is not None]
            row: dict[str, Any] = {"part": name, "method": method, "copies": copies, "failed": copies - len(ok)}
            row.update({f: spread([g[f] for g in ok]) if ok else None for f in FIGURES})
            rows.append(row)
        base = samples.get("article")
        if base is None:
            continue
        for method, got in samples.items():
            if method == "article":
                continue
            pairs = [(g, b) for g, b in zip(got, base, strict=True) if g is not None and b is not None]
            if not pairs:
                continue
            diff: dict[str, Any] = {"part": name, "against": method, "copies": len(pairs)}
            diff.update({f: spread([g[f] - b[f] for g, b in pairs]) for f in ("regions", "path_mm", "scan_mm",
                                                                            "transit_mm")})
            diffs.append(diff)
    return rows, diffs


def _range(s: tuple[float, float, float] | None, digits: int = 0) -> str:
    """"median (min..max)", or the one value when the spread is none."""
    if s is None:
        return "not planned"
    med, low, high = s
    if round(low, digits) == round(high, digits):
        return f"{med:,.{digits}f}"
    return f"{med:,.{digits}f} ({low:,.{digits}f}..{high:,.{digits}f})"


def _signed_range(s: tuple[float, float, float], digits: int = 0) -> str:
    med, low, high = s
    if round(low, digits) == round(high, digits):
        return f"{med:+,.{digits}f}"
    return f"{med:+,.{digits}f} ({low:+,.{digits}f}..{high:+,.{digits}f})"


def robustness_lines(rows: list[dict[str, Any]], diffs: list[dict[str, Any]]) -> list[str]:
    """The report's tables of :func:`robustness`: per part and method, then the differences with the
    sign of each (:func:`sign`)."""
    copies = max((r["copies"] for r in rows), default=0)
    out = [
        f"Round-off: each part planned on {copies} copies (planning only): the part itself, then copies "
        f"jittered by {', '.join(f'{j:g}' for j in JITTER_MM)} mm in turn (Gaussian, each coordinate), every "
        f"second one first turned by up to {MAX_TURN_DEG:g} deg about a random axis and shifted by up to "
        f"{MAX_SHIFT_MM:g} mm. Median (min..max) over the copies; one value when every copy gave it (to the mm).",
        "",
        "| part | method | regions | lines | scan mm | transit mm | path mm | copies not planned |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        out.append(
            f"| {r['part']} | {r['method']} | {_range(r['regions'])} | {_range(r['lines'])} | {_range(r['scan_mm'])} "
            f"| {_range(r['transit_mm'])} | {_range(r['path_mm'])} | {r['failed']} |"
        )
    out += [
        "",
        "Differences over the same copies, alternative minus article: median (min..max); sign `+` when the "
        "article's path is shorter on every copy, `-` when longer on every copy, `+/-` when it depends on the copy.",
        "",
        "| part | against | regions | path mm | sign | scan mm | transit mm |",
        "|---|---|---|---|---|---|---|",
    ]
    for d in diffs:
        out.append(
            f"| {d['part']} | {d['against']} | {_signed_range(d['regions'])} | {_signed_range(d['path_mm'])} "
            f"| {sign(*d['path_mm'][1:])} | {_signed_range(d['scan_mm'])} | {_signed_range(d['transit_mm'])} |"
        )
    return out
