"""Merging the kept views of near axes (beyond the article; the ``views`` planner, step 4).

The completion adds views tilted towards what is left, one round at a time, so a plan often keeps
several views a few degrees apart, each with a short line of its own: every such line costs an
approach, a retract and a transit (at least 2 clearances) for little scanning. Here the kept views
are clustered by axis (largest measured area first; a view joins the first cluster whose first
axis is within the merge angle), and each cluster of two or more views gives one new view: its axis
the measured-area-weighted mean of the cluster's axes, its facets those the cluster's kept lines
measure. Their lines are new candidates of the cover (the planner keeps the result only where its
path is shorter and the target holds).
"""

from __future__ import annotations

import math

import numpy as np

from workbench.frames import distinct_ints, unit
from workbench.plan import pooled


def merged_views(run, merge_deg: float, samples, weights: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """(axis (3,), facets (k,)) of each cluster of two or more of ``run``'s kept views (see the module).

    ``run``: a completion run (its kept candidates, candidate layers' lines and view axes);
    ``samples``, ``weights`` (S,): the planner's surface samples and their areas (mm^2).
    """
    cos_merge = math.cos(math.radians(merge_deg))
    seen: dict[int, list[np.ndarray]] = {}
    for c in run.chosen:
        cand = run.cands[c]
        seen.setdefault(int(run.lls[cand.layer].frame.layer.region), []).append(cand.sees)
    views = list(seen)
    if len(views) < 2:
        return []
    sees = [distinct_ints(np.concatenate(seen[v])) for v in views]
    area = np.array([float(weights[s].sum()) for s in sees])
    axes = np.array([unit(np.asarray(run.axes[v], dtype=float)) for v in views])
    clusters: list[list[int]] = []
    for k in np.argsort(-area, kind="stable"):
        for members in clusters:
            if float(axes[members[0]] @ axes[k]) >= cos_merge:
                members.append(int(k))
                break
        else:
            clusters.append([int(k)])
    out = []
    for members in clusters:
        if len(members) < 2:
            continue
        axis = unit(area[members] @ axes[members])
        facets = pooled.view_facets(samples, np.concatenate([sees[k] for k in members]))  # (with the pooled facets)
        out.append((axis, facets))
    return out


def merged_pool(pool: tuple, extra: list[tuple[np.ndarray, np.ndarray]], candidates_of) -> tuple:
    """A run's candidate ``pool`` (layers' lines, candidates, visible, view axes, view count) with
    the views of ``extra`` ((axis, facets) of :func:`merged_views`) added, one view each;
    ``candidates_of(axis, facets, first)`` gives a view's (layers' lines, candidates), its layers
    numbered from ``first``."""
    from dataclasses import replace

    lls, cands, visible, axes, views = pool
    lls, cands = list(lls), list(cands)
    for axis, facets in extra:
        more_lls, more = candidates_of(axis, facets, len(lls))
        lls += [replace(ll, frame=replace(ll.frame, layer=replace(ll.frame.layer, region=views))) for ll in more_lls]
        cands += more
        axes, views = np.concatenate([axes, axis[None]]), views + 1
    return lls, cands, visible, axes, views
