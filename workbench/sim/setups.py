"""Simulating a program in several set-ups (the part moved between them): each set-up's scan at its
placement, and the coverage of them all together in the part frame.

The scanner poses ``T_part_scanner`` of a program are in the part frame, so the profiles of every
set-up land on the same part: the union's coverage measures the samples any set-up's points
reach, and an unmeasured sample gets its reason from the scan lines of every set-up (exported in
one of them counts as exported). Lengths mm.
"""

from __future__ import annotations

from collections.abc import Sequence
from types import SimpleNamespace

import numpy as np

from workbench.progress import Progress, no_progress
from workbench.sim.coverage import Coverage, measure_coverage
from workbench.sim.scanner import RayCaster, ScanResult


def union_scan(scans: Sequence[ScanResult], programs: Sequence) -> tuple[ScanResult, SimpleNamespace]:
    """The profiles of every set-up as one scan (part frame) and their programs as one, in the form
    the coverage reads (``T_part_scanner``, ``kind``, ``layer``, ``line``, ``trigger``, ``exported``;
    the profiles' ``pose_index`` shifted to the joined rows)."""
    offsets = np.cumsum([0, *(len(p.kind) for p in programs)])[:-1]
    joined = SimpleNamespace(**{name: np.concatenate([np.asarray(getattr(p, name)) for p in programs])
                                for name in ("T_part_scanner", "kind", "layer", "line", "trigger", "exported")})  # fmt: skip
    scan = ScanResult(
        scanner=scans[0].scanner,
        T_part_scanner=np.concatenate([s.T_part_scanner for s in scans]),
        pose_index=np.concatenate([s.pose_index + o for s, o in zip(scans, offsets, strict=True)]),
        x_mm=np.concatenate([s.x_mm for s in scans]),
        z_mm=np.concatenate([s.z_mm for s in scans]),
        facet=np.concatenate([s.facet for s in scans]),
        status=np.concatenate([s.status for s in scans]),
    )
    return scan, joined


def union_coverage(plan, scans: Sequence[ScanResult], programs: Sequence, caster: RayCaster,
                   seed: int = 0) -> Coverage:  # fmt: skip
    """The coverage of every set-up's profiles together (:func:`union_scan`)."""
    scan, joined = union_scan(scans, programs)
    return measure_coverage(plan, scan, joined, caster=caster, seed=seed)


def setup_scans(setups: Sequence, first_scan: ScanResult, caster: RayCaster, scanner, seed: int = 0,
                progress: Progress = no_progress) -> list[ScanResult]:  # fmt: skip
    """Every set-up's scan at its placement, set-up 1's ``first_scan`` already made (part frame);
    ``progress(fraction, label)`` hears each further set-up's profiles."""
    from workbench.sim.scanner import simulate_program

    scans = [first_scan]
    for k, u in enumerate(setups[1:], start=1):
        def part(f: float, _text: str, k: int = k, label: str = f"simulating set-up {u.number} of {len(setups)}") -> None:
            progress((k - 1 + float(f)) / max(len(setups) - 1, 1), label)

        scans.append(simulate_program(u.program, caster, scanner, seed=seed, progress=part))
    return scans


def simulate_setups(plan, setups: Sequence, first_scan: ScanResult, first_cov: Coverage, caster: RayCaster,
                    scanner, seed: int = 0, scans: Sequence[ScanResult] | None = None) -> tuple[Coverage, list[dict]]:  # fmt: skip
    """Every set-up's scan at its placement (set-up 1's ``first_scan`` and ``first_cov`` already
    made; ``scans``: every set-up's, when already made by :func:`setup_scans`): the union coverage
    and simulation.json's ``setups`` (per set-up: number, label, lines, profiles, its own coverage
    fraction)."""
    scans = list(scans) if scans is not None else setup_scans(setups, first_scan, caster, scanner, seed=seed)
    covs = [first_cov] + [measure_coverage(plan, s, u.program, caster=caster, seed=seed)
                          for u, s in zip(setups[1:], scans[1:], strict=True)]  # fmt: skip
    union = union_coverage(plan, scans, [u.program for u in setups], caster, seed=seed)
    rows = [{"number": u.number, "label": u.label, "lines_count": len(u.lines), "profiles": s.profiles,
             "coverage": round(c.overall, 6), "T_base_part": np.round(u.T_base_part, 6).tolist()}
            for u, s, c in zip(setups, scans, covs, strict=True)]  # fmt: skip
    return union, rows
