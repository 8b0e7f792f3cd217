"""The planning pipeline: pure stages, cached per stage on (its own parameters, upstream key).

Moving the step re-runs only the viewpoint sampling and the path; moving theta_T re-runs the
segmentation and everything after it; the region choice re-runs from the selection; changing the
width also re-refines the mesh.

A planner is a :class:`Strategy` (the functions of the stages where planners differ); this module
holds the article's, :data:`ARTICLE`; the others and the one entry point ``plan(part, params,
method, pipeline=...)`` are in :mod:`workbench.plan.alternatives`.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from workbench.errors import PlanError
from workbench.params import ScanParams
from workbench.part import Part, RefinedMesh, refine
from workbench.plan.clearance import PartClearance, clearance_of
from workbench.plan.housing import HousingReport, leave_out_contacts, params_housing
from workbench.plan.layers import Layer, Layers, build_layers
from workbench.plan.lines import LayerLines, Viewpoints, sample_viewpoints, scan_lines, viewpoints_per_line
from workbench.plan.path import ScanPath, build_path
from workbench.plan.rectangles import LayerFrame, fit_layer, frame_layers
from workbench.plan.segment import Segmentation, segment
from workbench.plan.select import RegionChoice, select_regions
from workbench.progress import checkpoint

STAGES = ("refine", "segment", "select", "layers", "rectangles", "lines", "viewpoints", "path")


#: More scan poses than this (1,000 m of scan line at a 1 mm step, about 80 min at 200 mm/s) is no
#: program a controller runs: most often a part in the wrong units.
MAX_SCAN_POSES = 1_000_000


def scan_pose_count(lines: tuple, step_mm: float) -> int:
    """Viewpoints ``sample_viewpoints`` gives ``lines`` (LayerLines) at ``step_mm``, without sampling them."""
    if not lines:
        return 0
    length = np.linalg.norm(np.concatenate([ll.ends for ll in lines]) - np.concatenate([ll.starts for ll in lines]), axis=1)
    return int(sum(viewpoints_per_line(x, step_mm) for x in length.tolist()))


def refuse_many_scan_poses(count: int, params: ScanParams, extent_mm: float, what: str = "the plan") -> None:
    """A PlanError saying what to do when ``count`` scan poses (of ``what``; the part ``extent_mm``
    across) exceed :data:`MAX_SCAN_POSES`; every planner asks before it samples or checks them."""
    if count > MAX_SCAN_POSES:
        raise PlanError(
            f"{what} would have {count:,} scan poses ({count * params.step_mm / 1e3:,.0f} m of scan lines at a "
            f"{params.step_mm:g} mm step), more than the {MAX_SCAN_POSES:,} the planner takes: the part is "
            f"{extent_mm:,.0f} mm across, check its units, or raise the scan step"
        )


def bounded_viewpoints(part: Part, lines: tuple, params: ScanParams):
    """``sample_viewpoints`` of ``lines``, or a PlanError saying what to do when there are more than
    :data:`MAX_SCAN_POSES` of them."""
    refuse_many_scan_poses(scan_pose_count(lines, params.step_mm), params, float(part.extents_mm.max()))
    return sample_viewpoints(lines, params.step_mm, params.standoff_mm)


@dataclass(frozen=True)
class Plan:
    """A complete plan: every stage's frozen result, the parameters and per-stage timings (ms).

    ``frames`` are the layers' frames as scanned (``lines[k].frame``: the rectangle the lines were
    laid in and the scanner orientation); each keeps the minimum-area rectangle as ``min_rect``.
    ``segmentation`` holds the scanned regions; ``choice`` says which regions the engineer's choice
    (min_region_mm2, skip_facets, only_facets) left out of the division's.
    """

    part: Part
    params: ScanParams
    mesh: RefinedMesh
    segmentation: Segmentation
    layers: Layers
    frames: tuple[LayerFrame, ...]
    lines: tuple[LayerLines, ...]
    viewpoints: Viewpoints
    path: ScanPath
    timings_ms: dict[str, float] = field(default_factory=dict)
    cached: tuple[str, ...] = ()
    #: the planner that made it (one of ``workbench.plan.alternatives.METHODS``)
    method: str = "article"
    choice: RegionChoice | None = None
    #: the ``views`` planner's coverage report (:class:`workbench.plan.views.Completion`), else None
    completion: Any = None
    #: the lines left out because the scanner housing would meet the part (:mod:`workbench.plan.housing`)
    housing: HousingReport | None = None

    @property
    def scan_time_s(self) -> float:
        """Time on the scan lines at the scan speed, s."""
        return self.path.scan_length_mm / self.params.scan_speed_mm_s


@dataclass(frozen=True)
class Strategy:
    """A planner: its functions for the stages where planners differ (refine, layers and viewpoints
    are every planner's).

    ``divide(mesh, params) -> Segmentation``; ``frame(layer) -> LayerFrame`` (the rectangle scanned);
    ``lines(frame, params) -> LayerLines``; ``path(viewpoints, params, safe_z_mm, obstacle) -> ScanPath``
    (obstacle: the part's ``clearance.PartClearance``, for direct transits).
    ``name`` is one of ``workbench.plan.alternatives.METHODS`` and part of the cache key.
    ``whole(part, params) -> Plan``: a planner that runs stages of its own shape (``views``) and
    keeps its own stage caches; the pipeline then only calls it.
    """

    name: str
    divide: Callable[[RefinedMesh, ScanParams], Segmentation]
    frame: Callable[[Layer], LayerFrame]
    lines: Callable[[LayerFrame, ScanParams], LayerLines]
    path: Callable[[Viewpoints, ScanParams, float, PartClearance | None], ScanPath]
    whole: Callable[[Part, ScanParams], Plan] | None = None


#: The article's method: region division (steps 1-3 and the merge), minimum rectangles, lines clipped
#: to the strips and turned to the shortest layer path, ordered transits.
ARTICLE = Strategy(
    name="article",
    divide=lambda mesh, p: segment(mesh, p.theta_t_deg, p.scan_all),
    frame=fit_layer,
    lines=lambda frame, p: scan_lines(frame, p.scan_width_mm, p.standoff_mm),
    path=lambda viewpoints, p, safe_z, obstacle: build_path(viewpoints, p.clearance_mm, safe_z, obstacle),
)


def _stage_params(params: ScanParams) -> dict[str, tuple]:
    """The parameters each stage reads (its own cache key part)."""
    return {
        "refine": (params.scan_width_mm,),
        "segment": (params.theta_t_deg, params.scan_all),
        "select": (params.min_region_mm2, params.skip_facets, params.only_facets),
        "layers": (params.depth_of_field_mm,),
        "rectangles": (),
        "lines": (params.scan_width_mm, params.standoff_mm),
        "viewpoints": (params.step_mm, params.standoff_mm, params.scanner_housing),
        "path": (params.clearance_mm,),
    }


_blas_lock = threading.Lock()
_blas_state: dict[str, Any] = {"plans": 0, "limit": None, "controller": None}  # plans running, their limit


@contextmanager
def _one_blas_thread() -> Iterator[None]:
    """BLAS on one thread while plans run: the stages' products are small (a few columns), so a second
    thread costs more than it saves, and on a shared machine the two wait on each other. Plans in
    several threads share one limit; the last to finish restores the setting."""
    from threadpoolctl import ThreadpoolController

    with _blas_lock:
        if _blas_state["plans"] == 0:
            if _blas_state["controller"] is None:  # finding the libraries takes ms: once, not per plan
                _blas_state["controller"] = ThreadpoolController()
            _blas_state["limit"] = _blas_state["controller"].limit(limits=1, user_api="blas")
        _blas_state["plans"] += 1
    try:
        yield
    finally:
        with _blas_lock:
            _blas_state["plans"] -= 1
            if _blas_state["plans"] == 0:
                _blas_state["limit"].restore_original_limits()
                _blas_state["limit"] = None


class Pipeline:
    """Runs the stages with a small LRU cache per stage; thread-safe.

    ``run(part, params, strategy)`` returns a Plan whose ``cached`` names the stages reused from the
    cache. Keys from ``segment`` on hold the strategy's name, so planners never share those entries.
    """

    def __init__(self, entries_per_stage: int = 4) -> None:
        self._cache: dict[str, OrderedDict[tuple, Any]] = {s: OrderedDict() for s in STAGES}
        self._size = entries_per_stage
        self._lock = threading.Lock()

    def _cached(self, stage: str, key: tuple, compute: Callable[[], Any], timings: dict, hits: list) -> Any:
        with self._lock:
            store = self._cache[stage]
            if key in store:
                store.move_to_end(key)
                timings[stage] = 0.0
                hits.append(stage)
                return store[key]
        start = time.perf_counter()
        value = compute()
        timings[stage] = (time.perf_counter() - start) * 1000.0
        with self._lock:
            store[key] = value
            while len(store) > self._size:
                store.popitem(last=False)
        return value

    def run(self, part: Part, params: ScanParams, strategy: Strategy = ARTICLE) -> Plan:
        """Plan ``part`` with ``strategy`` (default the article's), reusing cached stages."""
        with _one_blas_thread():
            if strategy.whole is not None:
                return strategy.whole(part, params)
            return self._run(part, params, strategy)

    def _run(self, part: Part, params: ScanParams, strategy: Strategy) -> Plan:
        sp = _stage_params(params)
        timings: dict[str, float] = {}
        hits: list[str] = []
        key: tuple = (part.key,)

        def step(stage: str, compute: Callable[[], Any]) -> Any:
            nonlocal key
            checkpoint(STAGES.index(stage) / len(STAGES), f"{strategy.name}: {stage}")  # (workbench.progress)
            key = (stage, sp[stage], key) if stage == "refine" else (stage, strategy.name, sp[stage], key)
            return self._cached(stage, key, compute, timings, hits)

        mesh = step("refine", lambda: refine(part, params.scan_width_mm))
        divided = step("segment", lambda: strategy.divide(mesh, params))
        seg, choice = step("select", lambda: select_regions(mesh, divided, params, part))
        layers = step("layers", lambda: build_layers(mesh, seg, params.depth_of_field_mm))
        frames = step("rectangles", lambda: frame_layers(strategy.frame, layers.layers))
        lines = step("lines", lambda: tuple(strategy.lines(f, params) for f in frames))
        # Lines whose scanner housing would meet the part are left out (no robot can run them).
        viewpoints, layers, housing = step("viewpoints", lambda: leave_out_contacts(
            part, bounded_viewpoints(part, lines, params),
            lambda kept_lines: sample_viewpoints(kept_lines, params.step_mm, params.standoff_mm), layers,
            params_housing(params)))  # fmt: skip
        lines = viewpoints.lines
        safe_z = float(part.vertices[:, 2].max()) + params.clearance_mm
        path = step(
            "path", lambda: strategy.path(viewpoints, params, safe_z, clearance_of(part, params.clearance_mm))
        )
        timings["total"] = sum(timings[s] for s in STAGES)
        timings["housing"] = 0.0 if "viewpoints" in hits else housing.ms  # (inside "viewpoints")
        return Plan(
            part=part,
            params=params,
            mesh=mesh,
            segmentation=seg,
            layers=layers,
            frames=tuple(ll.frame for ll in lines),
            lines=lines,
            viewpoints=viewpoints,
            path=path,
            timings_ms=timings,
            cached=tuple(hits),
            method=strategy.name,
            choice=choice,
            housing=housing,
        )


def plan_part(part: Part, params: ScanParams | None = None) -> Plan:
    """Plan ``part`` once with the article's method, without keeping a cache."""
    return Pipeline(entries_per_stage=1).run(part, params or ScanParams())
