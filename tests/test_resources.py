"""The shipped data (workbench.resources): robot cells and part files, found the same way everywhere."""

from __future__ import annotations

from pathlib import Path

import pytest

from workbench import resources
from workbench.robot.cell import DEFAULT_CELL_PATH, load_cell

REPO = Path(__file__).resolve().parents[1]


def test_data_folders_are_the_checkouts_or_the_installed_ones() -> None:
    for name in resources.DATA_FOLDERS:
        folder = resources.data_dir(name)
        assert folder.is_dir() and folder.name == name
        # Run from the checkout: its top-level folder; installed: the package's resource folder.
        assert folder == REPO / name or folder.parent.name == "workbench"
    assert resources.robots_dir() == resources.data_dir("robots")
    assert resources.parts_dir() == resources.data_dir("parts")
    assert {"airfoil.stl", "rotary.stl", "freeform.stl"} <= {p.name for p in resources.parts_dir().iterdir()}


def test_default_cell_is_the_one_cell_path() -> None:
    path = resources.default_cell_path()
    assert path == resources.cell_path() == resources.robots_dir() / resources.DEFAULT_CELL / "cell.yaml"
    assert path == DEFAULT_CELL_PATH and path.is_file()
    assert load_cell().source == path


def test_unknown_data_folder() -> None:
    with pytest.raises(ValueError, match="unknown data folder"):
        resources.data_dir("meshes")


def test_no_module_computes_the_data_paths_itself() -> None:
    """Only workbench/resources.py locates robots/ and parts/ (no ``parents[...] / "robots"`` elsewhere)."""
    offenders = []
    for path in (REPO / "workbench").rglob("*.py"):
        if path.name == "resources.py":
            continue
        text = path.read_text()
        if "__file__" in text and any(f'"{name}"' in text for name in resources.DATA_FOLDERS):
            offenders.append(str(path.relative_to(REPO)))
    assert not offenders, offenders
