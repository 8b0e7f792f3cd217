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
    (row,) = bench_step(("flanged_bracket",), coverage=False, draws=2)
    assert row["faces"] == 17 and 0.5 < row["step_facets"] / row["stl_facets"] < 2
    assert row["face_roles"]["hole_wall"] == 6 and row["step_load_s"] > 0
    for label in ("step", "stl"):
        assert row[label]["regions"] > 0 and row[label]["path_length_mm"] > row[label]["scan_length_mm"] > 0
        low, median, high = row[label]["spread"]["path_length_mm"]
        assert 0 < low <= median <= high
    lines = bench_step_lines([row])
    assert any(line.startswith("| flanged_bracket | STEP |") for line in lines)
    assert any(line.startswith("| flanged_bracket | STL | article | ") and line.count(" / ") == 2 for line in lines)


def test_step_and_stl_share_vertices_and_the_reference_is_neither(tmp_path):
    """build123d's STL (relative deflection) and the reader's STEP mesh are both set by the 10 deg
    angle: the same vertices (to the STL's float32). The coverage reference, finer in chord and
    angle, has its own; a reordered part holds the same triangles and faces."""
    files = write_machined("flanged_bracket", tmp_path, ("step", "stl"))
    step, stl = load_part(files["step"]), load_part(files["stl"])
    key = lambda v: np.unique(np.round(v, 3), axis=0)  # noqa: E731
    assert np.array_equal(key(step.vertices), key(stl.vertices))
    reference = reference_part(files["step"], step.brep.tolerance_mm)
    assert reference.facet_count > 2 * step.facet_count and reference.brep.face_count == step.brep.face_count
    moved = reordered(step, seed=1)
    assert not np.array_equal(moved.faces, step.faces)

    def triangles(part):  # (m, 10): each triangle's sorted corners and its face, rows sorted
        corners = np.sort(part.vertices[part.faces].reshape(-1, 3).view("f8,f8,f8").reshape(-1, 3), axis=1)
        rows = np.hstack([corners.view(float).reshape(-1, 9), part.brep.face_id[:, None]])
        return rows[np.lexsort(rows.T[::-1])]

    assert np.array_equal(triangles(moved), triangles(step))
    normal_of = lambda p: np.cross(*(p.vertices[p.faces[:, 1:]] - p.vertices[p.faces[:, :1]]).transpose(1, 0, 2))  # noqa: E731
    assert np.allclose(np.sort(normal_of(moved), axis=0), np.sort(normal_of(step), axis=0))  # winding kept
