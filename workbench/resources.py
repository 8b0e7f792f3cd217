"""The data shipped with the package: the robot cells (``robots/``) and the embedded part files (``parts/``).

In the repository they are the top-level folders ``robots/`` and ``parts/``; the packaging
(``setup.py``) maps them into the package, so a wheel or an sdist install holds them as the resources
``workbench/robots`` and ``workbench/parts``, found through :mod:`importlib.resources`. Run from a
checkout (``PYTHONPATH=checkout``, no install), the resources are not there and the checkout's
top-level folders are used. Every caller asks here; nothing computes these paths itself.

May import nothing of workbench (the base layer).
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

#: The folders shipped with the package.
DATA_FOLDERS = ("robots", "parts")
#: The default robot cell: the folder under robots/ and its cell file.
DEFAULT_CELL = "abb_irb6640_185_280"
CELL_FILE = "cell.yaml"


def data_dir(name: str) -> Path:
    """The folder ``name`` ("robots" or "parts") on disk: the package resource ``workbench/NAME`` when
    installed, else the checkout's top-level ``NAME/`` beside the package.

    Raises FileNotFoundError naming both places when neither exists (a broken install).
    """
    if name not in DATA_FOLDERS:
        raise ValueError(f"unknown data folder {name!r}: one of {', '.join(DATA_FOLDERS)}")
    installed = resources.files("workbench").joinpath(name)
    if isinstance(installed, Path) and installed.is_dir():
        return installed
    checkout = Path(__file__).resolve().parent.parent / name
    if checkout.is_dir():
        return checkout
    raise FileNotFoundError(
        f"the package's {name}/ folder is missing (looked in {installed} and {checkout}): reinstall workbench"
    )


def robots_dir() -> Path:
    """The folder of robot cells (one sub-folder per cell: cell.yaml, URDF, meshes)."""
    return data_dir("robots")


def parts_dir() -> Path:
    """The folder of the embedded part files (airfoil.stl, rotary.stl, freeform.stl, ...)."""
    return data_dir("parts")


def cell_path(name: str = DEFAULT_CELL) -> Path:
    """The cell file of the shipped cell ``name`` (a folder under robots/); the default cell when not given."""
    return robots_dir() / name / CELL_FILE


def default_cell_path() -> Path:
    """The default robot cell's file: robots/abb_irb6640_185_280/cell.yaml."""
    return cell_path(DEFAULT_CELL)
