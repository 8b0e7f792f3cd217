"""Facets a pooled sampling leaves without a sample of their own (a dense mesh, ``cover.plan_samples``).

The completion's casts and its cover run on the area samples only: a facet smaller than the sample
cell shares the sample of its run (``visibility.pooled_facets``: near facets of like normals, about
one cell of area), so it is labelled and reported at the samples' resolution, as its run's sample
is, without a ray or a sweep of its own (work: one indexing pass over the facets).
"""

from __future__ import annotations

import math

import numpy as np

from workbench.frames import distinct_ints
from workbench.plan.visibility import SurfaceSamples


def spread_measured(measured: np.ndarray, samples: SurfaceSamples, mesh, axes: np.ndarray,
                    theta_t_deg: float) -> np.ndarray:  # fmt: skip
    """``measured`` (F, R) mm^2 per facet of ``mesh`` (a RefinedMesh) and region, with each pooled
    facet's row the measured share of the area its run's sample stands for, times its own area, in the
    regions whose axis (``axes`` (R, 3)) is within theta_T of its normal; a copy."""
    out = np.array(measured, dtype=float)
    pooled = getattr(samples, "pooled", None)
    if pooled is None or not pooled.shape[1]:
        return out
    bare, stand = pooled
    held = np.bincount(samples.facet, weights=samples.weight, minlength=len(out))[stand]  # (the run's area)
    cos_limit = math.cos(math.radians(theta_t_deg)) - 1e-12
    admits = mesh.normals[bare] @ np.asarray(axes, dtype=float).reshape(-1, 3).T >= cos_limit  # (b, R)
    R = admits.shape[1]
    out[bare, :R] = out[stand, :R] * (mesh.areas[bare] / np.maximum(held, 1e-300))[:, None] * admits
    return out


def spread_visible(visible: np.ndarray, samples: SurfaceSamples) -> np.ndarray:
    """``visible`` (per facet, bool) with each pooled facet visible where its run's sample's facet is; a copy."""
    out = np.array(visible, dtype=bool)
    pooled = getattr(samples, "pooled", None)
    if pooled is not None:
        out[pooled[0]] = out[pooled[1]]
    return out


def view_facets(samples: SurfaceSamples, seen: np.ndarray, mesh=None, axis: np.ndarray | None = None,
                theta_t_deg: float = 90.0) -> np.ndarray:  # fmt: skip
    """The facets (sorted ids) of the samples ``seen`` (mask or indices into ``samples``), with the
    pooled facets whose run's sample is on one of them: a view's facets, its layers laid over the
    whole surface its samples stand for (so its lines are not gated off between sampled facets).
    With ``mesh`` and ``axis``: only pooled facets within theta_T of the axis join."""
    facets = distinct_ints(samples.facet[seen])
    pooled = getattr(samples, "pooled", None)  # (None: samples of one a facet at least)
    if pooled is None or not pooled.shape[1]:
        return facets
    bare, stand = pooled
    mark = np.zeros(int(max(stand.max(), facets.max(initial=-1))) + 1, dtype=bool)
    mark[facets] = True
    join = mark[stand]
    if mesh is not None and axis is not None:
        join &= mesh.normals[bare] @ np.asarray(axis, dtype=float) >= math.cos(math.radians(theta_t_deg)) - 1e-12
    return np.union1d(facets, bare[join])
