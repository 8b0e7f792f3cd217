"""The problems of poses in words: IK reason codes, colliding pairs, and one problem text builder."""

from __future__ import annotations

import numpy as np

#: IK reason codes per pose: solved, out of reach, outside the joint limits, no convergence.
OK, REACH, LIMITS, NOCONV = 0, 1, 2, 3
REASON = {REACH: "out of reach", LIMITS: "outside the joint limits", NOCONV: "IK did not converge"}


def reason_text(code: int) -> str:
    """Why a pose has no IK solution, from its reason code."""
    return REASON.get(int(code), "unreachable")


def pair_text(pairs) -> str:
    """The first three colliding object pairs (``"a-b"``) of a list of pairs or of per-pose pair lists."""
    flat = sorted({"-".join(p) for pp in pairs for p in (pp if pp and isinstance(pp[0], tuple) else [pp]) if p})
    return ", ".join(flat[:3]) + (" ..." if len(flat) > 3 else "")


def problem_text(
    ok: np.ndarray,
    reason: np.ndarray,
    coll: np.ndarray,
    pairs,
    jump: np.ndarray,
    max_jump_deg: float,
    jump_sep: str = "or",
) -> str:
    """The problems of a run of poses, e.g. ``"2 unreachable (out of reach); 1 in collision (a-b)"``.

    ``ok``, ``coll``, ``jump`` (n,) bool, ``reason`` (n,) codes, ``pairs`` (n,) per-pose pairs;
    ``jump_sep`` joins "joint jumps > x deg" and "configuration changes" ("or" in path updates,
    "/" in the problem report). ``"none"`` without problems.
    """
    parts = []
    n_un = int((~ok).sum())
    if n_un:
        reasons = sorted({reason_text(r) for r in reason[~ok]})
        parts.append(f"{n_un} unreachable ({', '.join(reasons)})")
    n_c = int(coll.sum())
    if n_c:
        parts.append(f"{n_c} in collision ({pair_text([pairs[k] for k in np.flatnonzero(coll)])})")
    n_j = int(jump.sum())
    if n_j:
        parts.append(f"{n_j} joint jumps > {max_jump_deg:g} deg {jump_sep} configuration changes")
    return "; ".join(parts) if parts else "none"


def out_of_reach_facets(plan, program, setups=()) -> tuple[int, ...]:
    """One input facet (the file's index, ``Part.source_facet``) per region with a scan pose the robot cannot reach:
    ``skip_facets`` that leave those regions out (``ScanParams.skip_facets``). With ``setups``
    (``robot.setups.SetUp``, set-up 1's program ``program``; the part moved between them): only the
    regions with a scan line no set-up reaches (each of its scan poses reachable in a set-up that runs it)."""
    programs = [program, *(u.program for u in tuple(setups)[1:])]
    every, reached = set(), set()
    for p in programs:
        scan = (p.path_index >= 0) & (p.trigger == 1) & ~p.skipped
        keys = set(zip(p.layer[scan].tolist(), p.line[scan].tolist(), strict=True))
        bad = set(zip(p.layer[scan & ~p.reachable].tolist(), p.line[scan & ~p.reachable].tolist(), strict=True))
        every |= keys
        reached |= keys - bad
    layers = {int(L) for L, _ in every - reached}
    regions = sorted({int(plan.layers.layers[k].region) for k in layers if k >= 0})
    label = plan.segmentation.label
    return tuple(int(plan.part.source_facet[plan.mesh.parent[int(np.flatnonzero(label == r)[0])]]) for r in regions)
