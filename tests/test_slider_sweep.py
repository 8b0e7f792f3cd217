"""No setting of the browser's sliders crashes the core planner (the default `views` and the article's)
on a machined part or a real mesh.

theta_T over its slider range in 5 deg steps at the default w, h, H (the ends and 45 deg on every
part, the other steps shared out among the parts; every step on every part with
WORKBENCH_FULL_SWEEP=1); then the corners of the w / h / H ranges and the step's ends. Planning is the
core only (``--robot none``). A result is either a Plan or a WorkbenchError with its message (for
instance "nothing to scan"); anything else is a crash. Real meshes are read from
``../shared/parts-real`` (or ``$WORKBENCH_REAL_MESHES``) and skipped when absent. Also the degenerate axes behind the crashes of
issue 9 (a hole's whole wall, whose normals cancel).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from workbench.catalog import default_real_meshes_dir, embedded_part, read_part_file
from workbench.errors import WorkbenchError
from workbench.frames import angle_between_deg
from workbench.machined import MACHINED_PARTS
from workbench.params import ScanParams
from workbench.part import part_from_arrays, refine
from workbench.plan.alternatives import plan
from workbench.plan.pipeline import Pipeline
from workbench.plan.segment import segment
from workbench.ui.controls import SLIDERS

#: Real meshes and their units (../shared/parts-real/README.md); empty.stl is a load error, not a plan.
REAL_MESHES = {
    "featuretype.STL": "in",
    "angle_block.STL": "in",
    "plate_holes.STL": "mm",
    "cylinder.stl": "in",
    "teapot.stl": "mm",
    "busted.STL": "mm",
    "soup.stl": "in",
}

THETAS = np.arange(5.0, 85.0 + 1e-9, 5.0)
#: Set to 1 for the full theta_T sweep on every part (about 15 min on two busy cores; default: a share).
FULL_SWEEP = os.environ.get("WORKBENCH_FULL_SWEEP") == "1"
#: Parts larger than this (mm) would refine to ~100k facets at the smallest w (minutes a plan); they
#: sweep h and H at the default w, and the small parts (the real meshes in inch) take w's low end.
SMALL_W_EXTENT_MM = 150.0


def _range(field: str) -> tuple[float, float]:
    s = SLIDERS[field]
    return s.lo, s.hi


def _settings(index: int, extent_mm: float, share: int = 4) -> list[dict[str, float]]:
    """theta_T: both ends, 45 and every ``share``-th step (shifted by the part's ``index``, so the parts
    share the whole sweep; all steps with FULL_SWEEP); then the w / h / H corners (the valid ones:
    h < 2 H; with ``share`` > 4 two of the four, shifted by ``index`` too) and the step's ends."""
    picked = [
        t for k, t in enumerate(THETAS) if FULL_SWEEP or k % share == index % share or t in (5.0, 45.0, 85.0)
    ]
    out = [{"theta_t_deg": float(t)} for t in picked]
    (w_lo, w_hi), (h_lo, h_hi), (H_lo, H_hi) = (
        _range(f) for f in ("scan_width_mm", "depth_of_field_mm", "standoff_mm")
    )
    w_small = w_lo if extent_mm <= SMALL_W_EXTENT_MM else ScanParams().scan_width_mm
    corners = [
        (w_hi, h_hi, H_hi, 5.0),
        (w_hi, h_lo, H_lo, 85.0),
        (w_small, h_lo, H_lo, 45.0),
        (w_small, h_hi, H_hi, 85.0),
    ]
    if share > 4 and not FULL_SWEEP:
        corners = [corners[index % 4], corners[(index + 2) % 4]]
    for w, h, H, theta in corners:
        out.append({"theta_t_deg": theta, "scan_width_mm": w, "depth_of_field_mm": h, "standoff_mm": H})
    for step in _range("step_mm"):
        out.append({"theta_t_deg": 30.0, "step_mm": step})
    return out


def _sweep(part, index: int, method: str) -> list[str]:
    pipeline = Pipeline()
    crashes = []
    for setting in _settings(index, float(part.extents_mm.max()), SHARE[method]):
        try:
            result = plan(part, ScanParams(**setting), method, pipeline=pipeline)
        except WorkbenchError as exc:
            assert str(exc), "a WorkbenchError must say what is wrong"
            continue
        except Exception as exc:  # noqa: BLE001 (the crash is the finding)
            crashes.append(f"{part.name} {method} {setting}: {type(exc).__name__}: {exc}")
            continue
        axes = np.array([ll.frame.layer.axis for ll in result.lines]).reshape(-1, 3)
        if len(axes) and not np.allclose(np.linalg.norm(axes, axis=1), 1.0):
            crashes.append(f"{part.name} {method} {setting}: a layer axis is not a unit vector")
    return crashes


#: The default planner and the article's: the browser's sliders re-plan with either.
SWEPT_METHODS = ("views", "article")
#: Every how many theta_T steps a part takes (shifted per part): ``views`` plans a machined part in
#: seconds, so its parts take every eighth step and two of the four w / h / H corners each (the parts
#: together still cover every step and corner; all of them on every part with FULL_SWEEP).
SHARE = {"views": 8, "article": 4}


@pytest.mark.parametrize("method", SWEPT_METHODS)
@pytest.mark.parametrize("name", list(MACHINED_PARTS))
def test_sliders_never_crash_on_machined_parts(name: str, method: str) -> None:
    crashes = _sweep(embedded_part(name), list(MACHINED_PARTS).index(name), method)
    assert not crashes, "\n".join(crashes)


@pytest.mark.parametrize("method", SWEPT_METHODS)
@pytest.mark.parametrize("file_name", list(REAL_MESHES))
def test_sliders_never_crash_on_real_meshes(file_name: str, method: str) -> None:
    folder = default_real_meshes_dir()  # ../shared/parts-real, or $WORKBENCH_REAL_MESHES
    path = (folder or Path("absent")) / file_name
    if not path.is_file():
        pytest.skip(f"{path} not present")
    crashes = _sweep(
        read_part_file(path, units=REAL_MESHES[file_name]), list(REAL_MESHES).index(file_name) + 2, method
    )
    assert not crashes, "\n".join(crashes)


def _tube(half: float = 20.0, height: float = 30.0) -> tuple[np.ndarray, np.ndarray]:
    """An open square tube (like a hole's whole wall): its normals cancel exactly."""
    ring = np.array([[-half, -half], [half, -half], [half, half], [-half, half]])
    segments = len(ring)
    v = np.vstack(
        [np.column_stack([ring, np.zeros(segments)]), np.column_stack([ring, np.full(segments, height)])]
    )
    i = np.arange(segments)
    j = (i + 1) % segments
    faces = np.vstack(
        [np.column_stack([i, j, j + segments]), np.column_stack([i, j + segments, i + segments])]
    )
    return v, faces


@pytest.mark.parametrize("theta_t", [45.0, 84.0, 85.0])
def test_regions_of_a_tube_have_real_axes(theta_t: float) -> None:
    """The root cause of the crashes: the mean normal of a whole tube is zero, and a zero axis was
    "within theta_T" of everything. Every region now has a unit axis and keeps theta_T to it."""
    v, f = _tube()
    part = part_from_arrays(v, f, name="tube")
    mesh = refine(part, 100.0)
    seg = segment(mesh, theta_t)
    assert np.allclose(np.linalg.norm(seg.axes, axis=1), 1.0)
    labelled = seg.label >= 0
    assert labelled.all()
    assert angle_between_deg(mesh.normals[labelled], seg.axes[seg.label[labelled]]).max() <= theta_t + 1e-9


def test_a_zero_vector_is_within_no_angle() -> None:
    assert angle_between_deg(np.zeros(3), np.array([0.0, 0.0, 1.0])) == 180.0
    assert angle_between_deg(np.array([1.0, 0.0, 0.0]), np.zeros(3)) == 180.0
    assert angle_between_deg(np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])) == pytest.approx(90.0)


@pytest.mark.parametrize("file_name", list(REAL_MESHES))
def test_every_method_exports_the_real_meshes(file_name: str) -> None:
    """Each planner on each real mesh (default settings) gives a plan whose plan.json and CSV are
    written, or a WorkbenchError: featuretype.STL in inch with ``views`` once left a view without
    facets, and its report crashed."""
    import json

    from workbench.export.outputs import program_files
    from workbench.plan.alternatives import STRATEGIES

    folder = default_real_meshes_dir()
    path = (folder or Path("absent")) / file_name
    if not path.is_file():
        pytest.skip(f"{path} not present")
    part = read_part_file(path, units=REAL_MESHES[file_name])
    crashes = []
    for method in STRATEGIES:
        try:
            result = plan(part, ScanParams(), method)
            files, _ = program_files(result, None)
            json.loads(files["plan.json"])
        except WorkbenchError as exc:
            assert str(exc), "a WorkbenchError must say what is wrong"
        except Exception as exc:  # noqa: BLE001 (the crash is the finding)
            crashes.append(f"{file_name} {method}: {type(exc).__name__}: {exc}")
    assert not crashes, "\n".join(crashes)
