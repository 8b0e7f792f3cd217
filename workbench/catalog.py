"""The part catalogue: parts by name, the default part, and the one way a mesh file becomes a Part.

Everything that takes a part by name (the CLI, the browser, the bench, the simulator's commands)
asks here, so the names are spelled once:

- :data:`DEFAULT_PART`: the part used when none is given.
- :data:`BENCHMARK_NAMES`: the article's benchmark patches (generated in code, :mod:`workbench.benchparts`).
- :data:`PART_GROUPS`: every embedded part by group, a generator ``() -> (vertices (n, 3) mm, faces
  (m, 3))`` per name: the benchmark patches and the machined parts (:mod:`workbench.machined`).
- :func:`resolve_part`: a mesh file path or an embedded part name -> Part.
- :func:`read_part_bytes` / :func:`read_part_file`: file content or a file -> Part, with the one
  error wrapper (a reader failing in an unexpected way is still a bad file: PartError).
- :func:`real_meshes_dir`: the folder of real meshes for the bench, when there is one.

May import: frames, errors, params, part, benchparts, machined. Imported by export, sim, ui, bench and cli; never by plan.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from workbench.benchparts import BENCHMARK_PARTS
from workbench.errors import PartError, WorkbenchError
from workbench.machined import MACHINED_PARTS
from workbench.part import Part, load_part, part_from_arrays, part_from_bytes

#: A part generator: () -> (vertices (n, 3) float mm, faces (m, 3) int).
PartMaker = Callable[[], tuple[np.ndarray, np.ndarray]]

DEFAULT_PART = "airfoil"
#: The benchmark parts, in report order.
BENCHMARK_NAMES: tuple[str, ...] = tuple(BENCHMARK_PARTS)
#: Embedded parts by group; add a group here (e.g. ``"machined": MACHINED_PARTS``) to make its parts
#: known to the CLI, the browser and the bench.
PART_GROUPS: dict[str, dict[str, PartMaker]] = {
    "benchmark": BENCHMARK_PARTS,
    "machined": MACHINED_PARTS,
}
#: Environment variable naming the real-mesh folder of the bench.
REAL_MESHES_ENV = "WORKBENCH_REAL_MESHES"


def embedded_parts() -> dict[str, PartMaker]:
    """Every embedded part's generator by name, over all of :data:`PART_GROUPS`."""
    return {name: make for group in PART_GROUPS.values() for name, make in group.items()}


def is_embedded(name: str) -> bool:
    """Whether ``name`` is an embedded part's name."""
    return any(name in group for group in PART_GROUPS.values())


def embedded_part(name: str, units: str = "mm", scale: float = 1.0) -> Part:
    """The embedded part ``name`` as a cleaned Part (``source`` ``embedded:NAME``)."""
    makers = embedded_parts()
    if name not in makers:
        raise PartError(f"unknown embedded part {name!r}: use one of {', '.join(makers)}")
    vertices, faces = makers[name]()
    return part_from_arrays(vertices, faces, name=name, source=f"embedded:{name}", units=units, scale=scale)


@contextmanager
def reading_part(label: str) -> Iterator[None]:
    """The one part-reading error wrapper: WorkbenchError passes through, anything else a reader
    raises becomes PartError("LABEL could not be read: TYPE: message")."""
    try:
        yield
    except WorkbenchError:
        raise
    except Exception as exc:  # a reader failing in an unexpected way is still a bad file
        raise PartError(f"{label} could not be read: {type(exc).__name__}: {exc}") from None


def read_part_bytes(
    data: bytes, file_name: str, source: str | None = None, units: str = "mm", scale: float = 1.0,
    tolerance_mm: float | None = None, solid: str | int | None = None,
) -> Part:  # fmt: skip
    """Part file content (a browser upload, a session's file) -> Part; the type from ``file_name``'s
    suffix (a mesh, or STEP/IGES with ``tolerance_mm`` and ``solid``)."""
    path = Path(file_name)
    with reading_part(source or file_name):
        return part_from_bytes(
            data, path.suffix.lower().lstrip(".") or "stl", name=path.stem, source=source or file_name,
            units=units, scale=scale, tolerance_mm=tolerance_mm, solid=solid,
        )  # fmt: skip


def read_part_file(
    path: str | Path, units: str = "mm", scale: float = 1.0, tolerance_mm: float | None = None,
    solid: str | int | None = None,
) -> Part:  # fmt: skip
    """A mesh or STEP/IGES file -> Part (:func:`workbench.part.load_part` inside :func:`reading_part`)."""
    with reading_part(str(path)):
        return load_part(path, units=units, scale=scale, tolerance_mm=tolerance_mm, solid=solid)


def resolve_part(
    spec: str | None, units: str = "mm", scale: float = 1.0, tolerance_mm: float | None = None,
    solid: str | int | None = None,
) -> Part:  # fmt: skip
    """A mesh or STEP/IGES file path, or the name of an embedded part (default :data:`DEFAULT_PART`) -> Part.

    An existing file wins over an embedded part of the same name. ``tolerance_mm`` and ``solid``
    apply to STEP/IGES files (see :func:`workbench.part.load_part`).
    """
    spec = spec or DEFAULT_PART
    path = Path(spec)
    if path.exists() or not is_embedded(spec):
        if not path.exists() and not path.suffix:
            raise PartError(
                f"part {spec!r} not found: give a mesh file (.stl, .obj, .ply) or one of the embedded "
                f"parts: {', '.join(embedded_parts())}"
            )
        return read_part_file(path, units=units, scale=scale, tolerance_mm=tolerance_mm, solid=solid)
    return embedded_part(spec, units=units, scale=scale)


def default_real_meshes_dir() -> Path | None:
    """The bench's real-mesh folder when none is given: ``$WORKBENCH_REAL_MESHES`` if set, else
    ``shared/parts-real`` beside the checkout holding this package (a folder with pyproject.toml),
    when that exists; None otherwise (an installed package looks nowhere)."""
    env = os.environ.get(REAL_MESHES_ENV)
    if env:
        return Path(env)
    checkout = Path(__file__).resolve().parents[1]
    beside = checkout.parent / "shared" / "parts-real"
    if (checkout / "pyproject.toml").is_file() and beside.is_dir():
        return beside
    return None


def real_meshes_dir(option: str | Path | None = None) -> Path | None:
    """The real-mesh folder of the bench: ``option`` (``--real-meshes DIR``) if given, else the default."""
    return Path(option) if option else default_real_meshes_dir()
