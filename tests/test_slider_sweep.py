"""No setting of the browser's sliders crashes the core planner on a machined part or a real mesh.

theta_T over its whole slider range in 5 deg steps at the default w, h, H; then the corners of the
w / h / H ranges (and the step's ends) at the two ends of theta_T and in the middle. Planning is the
core only (``--robot none``). A result is either a Plan or a WorkbenchError with its message (for
instance "nothing to scan"); anything else is a crash. Real meshes are read from
``../shared/parts-real`` and skipped when absent. Also the degenerate axes behind the crashes of
issue 9 (a hole's whole wall, whose normals cancel).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from workbench.catalog import embedded_part, read_part_file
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


def _range(field: str) -> tuple[float, float]:
    s = SLIDERS[field]
    return s.lo, s.hi


def _settings() -> list[dict[str, float]]:
    """The theta_T sweep at the defaults, then w/h/H corners and the step's ends at three theta_T."""
    out = [{"theta_t_deg": float(t)} for t in THETAS]
    w, h, H = _range("scan_width_mm"), _range("depth_of_field_mm"), _range("standoff_mm")
    corners = [(w[0], h[0], H[0]), (w[1], h[1], H[1]), (w[0], h[1], H[0]), (w[1], h[0], H[1])]
    for theta, (wi, hi, Hi) in itertools.product((5.0, 45.0, 85.0), corners):
        out.append({"theta_t_deg": theta, "scan_width_mm": wi, "depth_of_field_mm": hi, "standoff_mm": Hi})
    for step in _range("step_mm"):
        out.append({"theta_t_deg": 30.0, "step_mm": step})
    return out


def _sweep(part) -> list[str]:
    pipeline = Pipeline()
    crashes = []
    for setting in _settings():
        try:
            result = plan(part, ScanParams(**setting), pipeline=pipeline)
        except WorkbenchError as exc:
            assert str(exc), "a WorkbenchError must say what is wrong"
            continue
        except Exception as exc:  # noqa: BLE001 (the crash is the finding)
            crashes.append(f"{part.name} {setting}: {type(exc).__name__}: {exc}")
            continue
        axes = np.array([ll.frame.layer.axis for ll in result.lines]).reshape(-1, 3)
        if len(axes) and not np.allclose(np.linalg.norm(axes, axis=1), 1.0):
            crashes.append(f"{part.name} {setting}: a layer axis is not a unit vector")
    return crashes


@pytest.mark.parametrize("name", list(MACHINED_PARTS))
def test_sliders_never_crash_on_machined_parts(name: str) -> None:
    crashes = _sweep(embedded_part(name))
    assert not crashes, "\n".join(crashes)


@pytest.mark.parametrize("file_name", list(REAL_MESHES))
def test_sliders_never_crash_on_real_meshes(file_name: str, real_parts_dir) -> None:
    path = real_parts_dir / file_name
    if not path.is_file():
        pytest.skip(f"{path} not present")
    crashes = _sweep(read_part_file(path, units=REAL_MESHES[file_name]))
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
