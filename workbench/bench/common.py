"""Helpers every benchmark module shares: medians, machine facts, number format, fitted exponents,
peak memory, the refined freeform patch of the scaling runs and the real meshes of ``--real-meshes``."""

from __future__ import annotations

import datetime as dt
import math
import os
import platform
import resource
import statistics
import time
from collections.abc import Callable
from importlib import metadata
from pathlib import Path

import numpy as np

#: Real meshes are scaled so their largest extent is this many mm (a part a 100 mm line suits).
REAL_PART_SIZE_MM = 400.0


def median_ms(fn: Callable[[], object], repeats: int) -> tuple[float, object]:
    """(median wall time in ms of ``repeats`` calls of ``fn``, the last call's result)."""
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        times.append((time.perf_counter() - start) * 1000.0)
    return statistics.median(times), result


def machine_info() -> dict[str, str]:
    """Date, cores, Python, platform and the versions of the packages the figures depend on."""
    versions = {}
    for pkg in ("numpy", "scipy", "trimesh", "shapely", "pin", "python-fcl", "viser", "embreex", "scikit-learn",
                "matplotlib"):
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            continue
    return {
        "date": dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "cores": str(os.cpu_count()),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "packages": ", ".join(f"{k} {v}" for k, v in versions.items()),
    }


def fmt(x: float, digits: int = 1) -> str:
    """``x`` with thousands separators and ``digits`` decimals."""
    return f"{x:,.{digits}f}"


def goal_mark(met: bool | None) -> str:
    """The report's mark of a goal: "met", "NOT met", or "not measured" (None: this run has no figure for it)."""
    if met is None:
        return "not measured"
    return "met" if met else "NOT met"


def fitted_exponent(xs: list[float], ys: list[float]) -> float:
    """Slope of log(y) against log(x) by least squares."""
    return float(np.polyfit(np.log(xs), np.log(ys), 1)[0])


def rss_kb() -> float | None:
    """This process's resident memory now (kB, VmRSS); None where /proc is missing."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return float(line.split()[1])
    except OSError:
        pass
    return None


def release_free_memory() -> None:
    """Collect garbage and hand the allocator's free heap back to the system (glibc ``malloc_trim``;
    nothing more elsewhere), so the resident size that follows counts live memory only."""
    import ctypes
    import ctypes.util
    import gc

    gc.collect()
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name) if name else None
        if libc is not None and hasattr(libc, "malloc_trim"):
            libc.malloc_trim(0)
    except OSError:
        pass


def reset_peak_rss() -> bool:
    """Reset this process's peak resident memory (VmHWM) to its current size (Linux >= 4.0:
    /proc/self/clear_refs "5"); False where that is not possible (the peak then keeps what came before)."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False


def peak_rss_kb() -> float:
    """This process's peak resident memory (kB): VmHWM, which starts afresh at exec (ru_maxrss on
    Linux keeps the forking parent's, which would charge the bench's own memory to the child)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return float(line.split()[1])
    except OSError:
        pass
    return float(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)


def scaled_freeform(target_facets: int):
    """The freeform patch refined to about ``target_facets`` facets (same surface, smaller facets)."""
    from workbench.benchparts import freeform
    from workbench.part import facet_areas, part_from_arrays, subdivide_to_edge

    vertices, faces = freeform()
    mean_area = facet_areas(vertices[faces]).mean()
    # Facet count goes as 1 / edge^2; correct the first guess by what it gave, twice.
    edge = math.sqrt(4 * mean_area * len(faces) / target_facets / math.sqrt(3))
    for _ in range(3):
        v, f, *_ = subdivide_to_edge(vertices, faces, edge)
        if abs(len(f) / target_facets - 1) < 0.1:
            break
        edge *= math.sqrt(len(f) / target_facets)
    return part_from_arrays(v, f, name=f"freeform-{len(f)}")


def load_real_parts(folder: Path | None) -> tuple[dict, list[str]]:
    """The meshes in ``folder`` (none when None or missing), each scaled so its largest extent is ``REAL_PART_SIZE_MM``
    ({file name: Part}), and a note per file that cannot be loaded (the loader's message)."""
    from workbench.errors import WorkbenchError
    from workbench.part import load_part

    parts, notes = {}, []
    if folder is None or not folder.is_dir():
        return parts, notes
    for path in sorted(folder.iterdir()):
        if path.suffix.lower() not in (".stl", ".obj", ".ply"):
            continue
        try:
            raw = load_part(path)
            parts[path.name] = load_part(path, scale=REAL_PART_SIZE_MM / float(raw.extents_mm.max()))
        except WorkbenchError as exc:
            # The report names the folder as it does elsewhere (its last two parts), not this machine's path.
            notes.append(f"{path.name}: {str(exc).replace(str(folder), f'{folder.parent.name}/{folder.name}')}")
    return parts, notes
