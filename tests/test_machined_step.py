"""The machined suite as CAD: every model builds, STEP and STL come from the same B-rep; the STEP bench."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("OCP")
pytest.importorskip("build123d")

from workbench.bench.step import bench_step, bench_step_lines, reference_part, reordered  # noqa: E402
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
    """The STEP and its STL are the same Part; reordered copies plan identically (the spread is one
    value); the article's plans from STEP and STL are the same."""
    (row,) = bench_step(("flanged_bracket",), coverage=False, draws=2)
    assert row["faces"] == 17 and row["step_facets"] == row["stl_facets"] and row["facets_not_in_stl"] == 0
    assert 0 < row["facets_not_in_native_stl"] < row["step_facets"]  # the STEP round trip's other diagonals
    assert row["face_roles"]["hole_wall"] == 6 and row["step_load_s"] > 0
    for label in ("step", "stl"):
        assert row[label]["regions"] > 0 and row[label]["path_length_mm"] > row[label]["scan_length_mm"] > 0
        low, median, high = row[label]["spread"]["path_length_mm"]
        assert low == median == high == row[label]["path_length_mm"]
    assert row["step"] == row["stl"]
    lines = bench_step_lines([row])
    assert any(line.startswith("| flanged_bracket | STEP |") for line in lines)
    assert any(line.startswith("| flanged_bracket | STL | article | ") and line.count(" / ") == 2 for line in lines)
    assert "STEP path no longer and coverage no lower than its STL's: 1 of 1 part and method pairs." in lines


def test_step_and_its_stl_are_the_same_part_and_the_reference_is_neither(tmp_path):
    """The reader meshes as OpenCASCADE's STL export does, in single precision: the STEP and the STL
    exported from its B-rep are the same Part, bit for bit. The STL of the model before the STEP
    round trip has the same vertices. The coverage reference, finer in chord and angle, has its own;
    a reordered part is the same Part with the same B-rep faces."""
    files = write_machined("flanged_bracket", tmp_path, ("step", "stl", "stl-native"))
    step, stl, native = load_part(files["step"]), load_part(files["stl"]), load_part(files["stl-native"])
    np.testing.assert_array_equal(step.vertices, stl.vertices)
    np.testing.assert_array_equal(step.faces, stl.faces)
    np.testing.assert_array_equal(step.vertices, native.vertices)
    reference = reference_part(files["step"], step.brep.tolerance_mm)
    assert reference.facet_count > 2 * step.facet_count and reference.brep.face_count == step.brep.face_count
    moved = reordered(step, seed=1)
    np.testing.assert_array_equal(moved.faces, step.faces)
    np.testing.assert_array_equal(moved.brep.face_id, step.brep.face_id)
    assert not np.array_equal(moved.source_facet, step.source_facet)
    # The faces follow their triangles: every triangle of a face lies on it (a plane's on its plane).
    planes = np.flatnonzero(step.brep.types == 0)
    for f in planes:
        tri = step.vertices[step.faces[step.brep.face_id == f]].reshape(-1, 3)
        assert np.abs((tri - step.brep.origin[f]) @ step.brep.axis[f]).max() < 1e-3
