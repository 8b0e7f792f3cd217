"""The machined-parts suite: closed solids, deterministic, machine-shop sizes, loadable by the planner."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from workbench.catalog import resolve_part
from workbench.machined import MACHINED_PARTS, housing

NAMES = list(MACHINED_PARTS)
PARTS_DIR = Path(__file__).resolve().parent.parent / "parts" / "machined"


@pytest.fixture(scope="module")
def meshes() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    return {name: make() for name, make in MACHINED_PARTS.items()}


def test_suite_has_the_issue_parts() -> None:
    assert set(NAMES) == {
        "plate_holes",
        "pocket_block",
        "flanged_bracket",
        "housing",
        "thin_tray",
        "u_channel",
    }


@pytest.mark.parametrize("name", NAMES)
def test_closed_outward_solid(name: str, meshes) -> None:
    v, f = meshes[name]
    mesh = trimesh.Trimesh(v, f, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume > 0  # outward normals
    assert len(mesh.split(only_watertight=False)) == 1  # one body
    assert v.dtype == np.float64 and f.dtype == np.int64


@pytest.mark.parametrize("name", NAMES)
def test_deterministic_bytes(name: str, meshes) -> None:
    v, f = meshes[name]
    v2, f2 = MACHINED_PARTS[name]()
    assert v.tobytes() == v2.tobytes() and f.tobytes() == f2.tobytes()


@pytest.mark.parametrize("name", NAMES)
def test_machine_shop_size(name: str, meshes) -> None:
    v, f = meshes[name]
    ext = np.ptp(v, axis=0)
    assert 250.0 <= ext.max() <= 520.0
    assert 1_000 <= len(f) <= 50_000
    assert v[:, 2].min() == pytest.approx(0.0, abs=1e-9)  # resting on the fixture
    assert abs(v[:, 0].min() + v[:, 0].max()) < 1e-6 and abs(v[:, 1].min() + v[:, 1].max()) < 1e-6


def test_plate_is_thin_with_through_holes(meshes) -> None:
    v, f = meshes["plate_holes"]
    mesh = trimesh.Trimesh(v, f, process=False)
    assert 3.0 <= np.ptp(v[:, 2]) <= 6.0
    assert np.ptp(v[:, 0]) == pytest.approx(355.0) and np.ptp(v[:, 1]) == pytest.approx(355.0)
    # a closed surface of genus g has Euler characteristic 2 - 2g: one per through hole and slot
    genus = (2 - mesh.euler_number) // 2
    assert genus == 1 + 8 + 4 + 9 + 4


def test_thin_tray_walls_are_thin(meshes) -> None:
    v, f = meshes["thin_tray"]
    mesh = trimesh.Trimesh(v, f, process=False)
    # a 2.5 mm shell: volume over (half the area) is the wall thickness
    assert mesh.volume / (mesh.area / 2) == pytest.approx(2.5, rel=0.1)


def test_dense_housing_is_the_same_shape() -> None:
    coarse, fine = housing(), housing(0.5)
    a, b = trimesh.Trimesh(*coarse, process=False), trimesh.Trimesh(*fine, process=False)
    assert len(b.faces) > 1.5 * len(a.faces)
    assert b.volume == pytest.approx(a.volume, rel=5e-3)
    np.testing.assert_allclose(a.extents, b.extents, atol=0.05)


@pytest.mark.parametrize("name", NAMES)
def test_committed_stl_matches_generator(name: str, meshes) -> None:
    path = PARTS_DIR / f"{name}.stl"
    assert path.is_file(), f"{path} missing: run python parts/make_parts.py"
    assert path.stat().st_size < 2_000_000
    loaded = trimesh.load(path, file_type="stl", process=False, force="mesh")
    v, f = meshes[name]
    assert len(loaded.faces) == len(f)
    np.testing.assert_allclose(loaded.triangles, v[f], atol=1e-3, rtol=0.0)


def test_resolve_part_by_name() -> None:
    part = resolve_part("plate_holes")
    assert part.name == "plate_holes" and part.report.watertight
    assert part.facet_count == len(MACHINED_PARTS["plate_holes"]()[1])
