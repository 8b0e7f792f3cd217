"""Helpers shared by the UI tests (a uniquely named module: ``conftest`` is ambiguous in this repo)."""

from __future__ import annotations

import functools
import socket
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
PARTS = REPO / "parts"


def free_port() -> int:
    """A port that was free a moment ago (bind to port 0, read it back, release it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def plate_stl(length: float = 400.0, width: float = 120.0) -> bytes:
    """A flat plate (an open surface, normals up) as STL bytes, mm."""
    import trimesh

    n = 8
    x = np.linspace(0.0, 1.0, n + 1)
    xx, yy = np.meshgrid(x, x, indexing="ij")
    v = np.stack([xx * length - length / 2, yy * width - width / 2, np.zeros_like(xx)], axis=-1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    a = (i * (n + 1) + j).ravel()
    faces = np.concatenate([np.stack([a, a + n + 1, a + n + 2], 1), np.stack([a, a + n + 2, a + 1], 1)])
    return trimesh.Trimesh(v, faces, process=False).export(file_type="stl")


def far_cell():
    """The default cell with a 2.4 m table (x 1100 to 3500 mm) and the part's default placement at
    its far end, out of the arm's reach."""
    from workbench.frames import make_pose
    from workbench.robot.cell import load_cell

    return load_cell().replace(table_size_mm=[2400.0, 800.0, 590.0],
                               T_base_table=make_pose(np.eye(3), [2300.0, 0.0, 295.0]),
                               T_base_part=make_pose(np.eye(3), [3300.0, 0.0, 600.0]))


def block_step(unit: str = "MM") -> bytes:
    """A 120 x 80 x 30 mm block as STEP bytes (``unit``: the file's length unit, MM or INCH) with
    rounded top edges (four blends) and a 10 mm hole through it (a hole wall): build123d's
    B-rep, written by ``workbench.machined_step.cad_bytes``. Skips the test without build123d."""
    import pytest

    pytest.importorskip("OCP")
    pytest.importorskip("build123d")
    return _block_step(unit)


@functools.lru_cache(maxsize=4)
def _block_step(unit: str) -> bytes:
    import build123d as bd

    from workbench.machined_step import cad_bytes

    with bd.BuildPart() as p:
        bd.Box(120, 80, 30)
        bd.fillet(p.edges().group_by(bd.Axis.Z)[-1], 4)
        with bd.Locations((30, 0, 15)):
            bd.Hole(5, 30)
    return cad_bytes(p.part, "step", unit)


def sheet_step() -> bytes:
    """A STEP file holding one 50 x 30 mm face and no solid (build123d). Skips without build123d."""
    import pytest

    pytest.importorskip("OCP")
    bd = pytest.importorskip("build123d")
    from workbench.machined_step import cad_bytes

    return cad_bytes(bd.Face(bd.Rectangle(50, 30).wires()[0]), "step")
