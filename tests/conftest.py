"""Shared fixtures and mesh builders for the planning-core tests.

The builders are exposed through the session fixture ``mk`` (a namespace of plain functions), so
hypothesis tests can call them without function-scoped fixtures. Everything is in millimetres.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from workbench.benchparts import BENCHMARK_PARTS
from workbench.catalog import REAL_MESHES_ENV
from workbench.part import Part, part_from_arrays
from workbench.plan.pipeline import Plan, plan_part

REPO = Path(__file__).resolve().parents[1]
PARTS_DIR = REPO / "parts"
#: Real-world meshes, read-only, outside the repository (absent in a fresh clone): $WORKBENCH_REAL_MESHES,
#: else ../shared/parts-real beside the checkout; the tests that need them skip without them.
REAL_PARTS_DIR = Path(os.environ.get(REAL_MESHES_ENV) or REPO.parent / "shared" / "parts-real")
BENCH_NAMES = ("airfoil", "rotary", "freeform")


# --------------------------------------------------------------------------------------- builders


def grid_faces(nu: int, nv: int) -> np.ndarray:
    """Two triangles per cell of an (nu, nv) vertex grid (vertex (i, j) = i * nv + j), CCW from +Z.

    Every cell is cut along the same diagonal (a, c), so the facet dual graph is a honeycomb.
    """
    i, j = np.meshgrid(np.arange(nu - 1), np.arange(nv - 1), indexing="ij")
    a = (i * nv + j).ravel()
    b = a + nv
    c = b + 1
    d = a + 1
    return np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]).astype(np.int64)


def flat_grid(n: int, size: float = 100.0) -> tuple[np.ndarray, np.ndarray]:
    """A flat n x n cell grid in z = 0, size mm across, normals +Z."""
    x = np.linspace(0.0, size, n + 1)
    xx, yy = np.meshgrid(x, x, indexing="ij")
    v = np.stack([xx, yy, np.zeros_like(xx)], axis=-1).reshape(-1, 3)
    return v, grid_faces(n + 1, n + 1)


def heightfield(
    seed: int, n: int = 10, size: float = 300.0, bumps: int = 3, amplitude: float = 80.0
) -> tuple[np.ndarray, np.ndarray]:
    """z = f(x, y) over an n x n cell grid: a sum of random Gaussian bumps (smooth, normals up)."""
    rng = np.random.default_rng(seed)
    x = np.linspace(0.0, size, n + 1)
    xx, yy = np.meshgrid(x, x, indexing="ij")
    z = np.zeros_like(xx)
    for _ in range(bumps):
        cx, cy = rng.uniform(0.0, size, 2)
        s = rng.uniform(0.1, 0.5) * size
        a = rng.uniform(-amplitude, amplitude)
        z += a * np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2.0 * s * s))
    v = np.stack([xx, yy, z], axis=-1).reshape(-1, 3)
    return v, grid_faces(n + 1, n + 1)


def cube(size: float = 100.0) -> tuple[np.ndarray, np.ndarray]:
    """Closed axis-aligned cube [0, size]^3, 12 triangles, outward (positive volume) winding."""
    v = np.array(
        [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], dtype=float
    ) * size
    f = np.array(
        [
            [0, 2, 1], [0, 3, 2],  # bottom, normal -z
            [4, 5, 6], [4, 6, 7],  # top, +z
            [0, 1, 5], [0, 5, 4],  # y = 0, -y
            [2, 3, 7], [2, 7, 6],  # y = 1, +y
            [1, 2, 6], [1, 6, 5],  # x = 1, +x
            [0, 4, 7], [0, 7, 3],  # x = 0, -x
        ],
        dtype=np.int64,
    )
    return v, f


def signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    tri = np.asarray(vertices, float)[np.asarray(faces)]
    return float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)


def tri_normals(tri: np.ndarray) -> np.ndarray:
    c = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return c / np.linalg.norm(c, axis=1, keepdims=True)


def tri_areas(tri: np.ndarray) -> np.ndarray:
    return 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)


def binary_stl(triangles: np.ndarray) -> bytes:
    """A binary STL written by hand (80-byte header, count, 50 bytes a facet)."""
    triangles = np.asarray(triangles, dtype="<f4")
    out = [b"workbench test".ljust(80, b"\0"), struct.pack("<I", len(triangles))]
    for t in triangles:
        with np.errstate(invalid="ignore"):
            n = np.cross(t[1] - t[0], t[2] - t[0])
        out.append(struct.pack("<3f", *n) + t.tobytes() + b"\0\0")
    return b"".join(out)


def ascii_stl(triangles: np.ndarray, name: str = "part") -> bytes:
    """An ASCII STL written by hand, with coordinates exact to float32 (repr of the float32 value)."""
    lines = [f"solid {name}"]
    for t in np.asarray(triangles, dtype=np.float32):
        n = np.cross(t[1] - t[0], t[2] - t[0])
        lines.append(f"  facet normal {n[0]:e} {n[1]:e} {n[2]:e}")
        lines.append("    outer loop")
        for p in t:
            lines.append("      vertex " + " ".join(repr(float(c)) for c in p))
        lines.append("    endloop")
        lines.append("  endfacet")
    lines.append(f"endsolid {name}")
    return ("\n".join(lines) + "\n").encode()


def z_rotation(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# --------------------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="session")
def mk() -> SimpleNamespace:
    """The mesh builders and small helpers above, as one namespace."""
    return SimpleNamespace(
        grid_faces=grid_faces,
        flat_grid=flat_grid,
        heightfield=heightfield,
        cube=cube,
        signed_volume=signed_volume,
        tri_normals=tri_normals,
        tri_areas=tri_areas,
        binary_stl=binary_stl,
        ascii_stl=ascii_stl,
        z_rotation=z_rotation,
    )


@pytest.fixture(scope="session")
def bench_meshes() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The benchmark patches as generated (vertices mm, faces)."""
    return {name: BENCHMARK_PARTS[name]() for name in BENCH_NAMES}


@pytest.fixture(scope="session")
def bench_parts(bench_meshes) -> dict[str, Part]:
    return {name: part_from_arrays(v, f, name=name) for name, (v, f) in bench_meshes.items()}


@pytest.fixture(scope="session")
def bench_plans(bench_parts) -> dict[str, Plan]:
    """Default-parameter plans (ScanParams()) of the three benchmark parts."""
    return {name: plan_part(part) for name, part in bench_parts.items()}


@pytest.fixture(scope="session")
def real_parts_dir() -> Path:
    if not REAL_PARTS_DIR.is_dir():
        pytest.skip(f"real-world meshes not present ({REAL_PARTS_DIR}); skipped")
    return REAL_PARTS_DIR


@pytest.fixture(scope="session")
def cell():
    """The default IRB 6640 cell (robots/abb_irb6640_180_255/cell.yaml)."""
    from workbench.robot.cell import load_cell

    return load_cell()


@pytest.fixture(scope="session")
def robot(cell):
    """The cell's robot model (pinocchio)."""
    from workbench.robot.kinematics import RobotModel

    return RobotModel.from_cell(cell)
