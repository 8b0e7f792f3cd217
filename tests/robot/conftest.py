"""Shared fixtures of the robot-layer tests (the IRB 6640 cell, its model and collision world)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

_REPO = Path(__file__).resolve().parents[2]
if str(_REPO) not in sys.path:  # the package need not be installed to run these tests
    sys.path.insert(0, str(_REPO))



@pytest.fixture(scope="session", params=["irb6640_185_280", "irb6640_180_255"])
def either_cell(request):
    """Each of our two cells in turn (the 2.80 default with real link shapes, the 2.55 of boxes):
    a module whose ``cell`` / ``robot`` fixtures take it runs once per cell."""
    from workbench.robot.cell import ROBOTS_DIR, load_cell

    return load_cell(ROBOTS_DIR / f"abb_{request.param}" / "cell.yaml")


@pytest.fixture(scope="session")
def rng():
    return np.random.default_rng(20240607)


@pytest.fixture(scope="session")
def scanner_down():
    """f(x, y, z) -> scanner pose in the part frame at (x, y, z) mm, laser (+Z) pointing down."""
    from workbench.frames import make_pose

    R = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])

    def f(x: float, y: float, z: float) -> np.ndarray:
        return make_pose(R, np.array([x, y, z], dtype=float))

    return f


BENCH = ("airfoil", "rotary", "freeform")


@pytest.fixture(scope="session")
def bench_robot_plans():
    """Default-parameter plans of the three benchmark parts, as the CLI makes them."""
    from workbench.catalog import resolve_part
    from workbench.plan.pipeline import plan_part

    return {name: plan_part(resolve_part(name)) for name in BENCH}


@pytest.fixture(scope="session")
def bench_programs(bench_robot_plans, cell, robot):
    """The robot stages of the three benchmark plans in the default IRB 6640 cell."""
    from workbench.robot.program import run_robot_stages

    return {name: run_robot_stages(plan, cell, robot) for name, plan in bench_robot_plans.items()}


@pytest.fixture(scope="session")
def plate():
    """f(width_mm, step_mm) -> plan of a flat 400 x width mm plate at part z = 0 (one layer)."""
    from workbench.params import ScanParams
    from workbench.part import part_from_arrays
    from workbench.plan.pipeline import plan_part

    def f(width: float = 60.0, step: float = 2.0):
        n = 8
        x = np.linspace(0.0, 1.0, n + 1)
        xx, yy = np.meshgrid(x, x, indexing="ij")
        v = np.stack([xx * 400.0 - 200.0, yy * width - width / 2.0, np.zeros_like(xx)], axis=-1).reshape(-1, 3)
        i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        a = (i * (n + 1) + j).ravel()
        faces = np.concatenate([np.stack([a, a + n + 1, a + n + 2], 1), np.stack([a, a + n + 2, a + 1], 1)])
        return plan_part(part_from_arrays(v, faces, name=f"plate{width:g}"), ScanParams(step_mm=step))

    return f


@pytest.fixture(scope="module")
def small_plate(plate):
    """The plan of a 400 x 120 mm plate at an 8 mm step (few poses)."""
    return plate(width=120.0, step=8.0)


@pytest.fixture(scope="module")
def small_plate_world(small_plate, cell, robot):
    """The collision world of the cell with ``small_plate`` as the part."""
    from workbench.robot.collision import CollisionWorld

    return CollisionWorld(robot, cell, part_vertices_mm=small_plate.mesh.vertices, part_faces=small_plate.mesh.faces)


@pytest.fixture(scope="session")
def box_cell(cell):
    """f(centre_part_mm, size_mm) -> the cell with its table replaced by a box at that place in the
    part frame (an obstacle next to the part)."""
    from workbench.frames import make_pose

    def f(centre, size):
        T = cell.T_base_part @ make_pose(np.eye(3), np.asarray(centre, dtype=float))
        return cell.replace(table_size_mm=np.asarray(size, dtype=float), T_base_table=T)

    return f


@pytest.fixture(scope="session")
def ur10_urdf():
    """The UR10 URDF of example-robot-data (skips the test when the package is absent)."""
    rel = "ur_description/urdf/ur10_robot.urdf"
    try:
        from importlib.metadata import PackageNotFoundError, files

        for f in files("example-robot-data") or ():
            if str(f).endswith(rel):
                return Path(f.locate())
    except PackageNotFoundError:
        pass
    pytest.skip("example-robot-data (UR10 URDF) is not installed")
