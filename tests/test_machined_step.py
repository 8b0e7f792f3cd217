"""The machined suite as CAD: every model builds, STEP and STL come from the same B-rep; the STEP bench."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("OCP")
pytest.importorskip("build123d")

from workbench.bench.step import bench_step, bench_step_lines  # noqa: E402
from workbench.cad.faces import BLEND, HOLE_WALL, FaceRules, classify_faces, face_geometry  # noqa: E402
from workbench.machined_step import MACHINED_STEP_PARTS, write_machined  # noqa: E402
from workbench.params import ScanParams  # noqa: E402
from workbench.part import load_part  # noqa: E402


@pytest.mark.parametrize("name", sorted(MACHINED_STEP_PARTS))
def test_models_are_solid_machined_parts(name, tmp_path):
    files = write_machined(name, tmp_path, ("step", "stl"))
    step, stl = load_part(files["step"]), load_part(files["stl"])
    assert step.report.watertight and stl.report.watertight
    assert 250 <= step.extents_mm.max() <= 520
    assert np.allclose(step.extents_mm, stl.extents_mm, atol=1e-3)
    assert abs(step.area_mm2 - stl.area_mm2) < 1e-4 * step.area_mm2
    roles = classify_faces(face_geometry(step.vertices, step.faces, step.brep), step.brep,
                           FaceRules.from_params(ScanParams()))  # fmt: skip
    # Each model has real machined features: holes (hole walls) or fillets (blends).
    assert np.count_nonzero((roles == HOLE_WALL) | (roles == BLEND)) >= 4


def test_bench_step_rows(tmp_path):
    (row,) = bench_step(("flanged_bracket",), coverage=False)
    assert row["faces"] == 17 and 0.5 < row["step_facets"] / row["stl_facets"] < 2
    assert row["face_roles"]["hole_wall"] == 6 and row["step_load_s"] > 0
    for label in ("step", "stl"):
        assert row[label]["regions"] > 0 and row[label]["path_length_mm"] > row[label]["scan_length_mm"] > 0
    lines = bench_step_lines([row])
    assert any(line.startswith("| flanged_bracket | STEP |") for line in lines)
