"""The ``views`` planner's path through its kept lines, laid once: the completion lays it to compare
its runs (path length), the plan keeps the one of the run it chose (the same viewpoints and path)."""

from __future__ import annotations

import threading
import time
from collections import OrderedDict

from workbench.params import ScanParams
from workbench.plan.clearance import PartClearance
from workbench.plan.lines import LayerLines, Viewpoints, gate_viewpoints, sample_viewpoints
from workbench.plan.ordering import EXACT_LIMIT
from workbench.plan.ordering_search import POLISH_LIMIT
from workbench.plan.path import ScanPath, build_path

#: The last paths laid, by the identity of their lines and obstacle (both held, so their ids stay theirs).
_LAID: OrderedDict[tuple, tuple] = OrderedDict()
_LAID_SIZE = 8
_LOCK = threading.Lock()


def gated(lines: tuple[LayerLines, ...], params: ScanParams) -> Viewpoints:
    """The viewpoints of ``lines`` as the planner lays them: one step apart, gated over the gaps."""
    return gate_viewpoints(sample_viewpoints(lines, params.step_mm, params.standoff_mm))


def laid(
    lines: tuple[LayerLines, ...], params: ScanParams, safe_z_mm: float, obstacle: PartClearance | None
) -> tuple[Viewpoints, ScanPath]:
    """(:func:`gated` viewpoints, ``build_path`` of them) of ``lines``, kept for the last few."""
    key = (id(lines), id(obstacle), params.step_mm, params.standoff_mm, params.clearance_mm, float(safe_z_mm))
    with _LOCK:
        hit = _LAID.get(key)
        if hit is not None and hit[0] is lines and hit[1] is obstacle:
            _LAID.move_to_end(key)
            return hit[2], hit[3]
    t = time.perf_counter()
    viewpoints = gated(lines, params)
    path = build_path(viewpoints, params.clearance_mm, safe_z_mm, obstacle)
    with _LOCK:
        _LAID[key] = (lines, obstacle, viewpoints, path, (time.perf_counter() - t) * 1e3)
        while len(_LAID) > _LAID_SIZE:
            _LAID.popitem(last=False)
    return viewpoints, path


def laid_ms(lines: tuple[LayerLines, ...], params: ScanParams, safe_z_mm: float, obstacle: PartClearance | None) -> float:
    """How long (ms) :func:`laid` took to lay the path of ``lines`` (0 when it is not kept)."""
    key = (id(lines), id(obstacle), params.step_mm, params.standoff_mm, params.clearance_mm, float(safe_z_mm))
    with _LOCK:
        hit = _LAID.get(key)
    return hit[4] if hit is not None and hit[0] is lines and hit[1] is obstacle else 0.0


def final(viewpoints: Viewpoints, path: ScanPath | None, params: ScanParams, safe_z_mm: float,
          obstacle: PartClearance | None) -> ScanPath:  # fmt: skip
    """The kept plan's path: ``path`` (the laid one, when the viewpoints are its) or built; between
    the exact ordering's limit and the polish limit also built polished, the one with less transit kept
    (the runs were compared by the heuristic's tours; only the kept one is polished)."""
    path = build_path(viewpoints, params.clearance_mm, safe_z_mm, obstacle) if path is None else path
    if EXACT_LIMIT < len(viewpoints.lines) <= POLISH_LIMIT:
        polished = build_path(viewpoints, params.clearance_mm, safe_z_mm, obstacle, polished=True)
        path = polished if polished.transit_length_mm < path.transit_length_mm else path
    return path
