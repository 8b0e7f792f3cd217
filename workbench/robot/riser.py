"""The riser a part may stand on: a block from the table top up to the part's lowest point, under
the part's footprint (its xy bounding box, turned with the part about the vertical, grown by the
cell's ``riser_margin_mm``).

A cell lists the riser heights it has (``Cell.risers_mm``, the cell file's ``risers.heights_mm``);
the automatic placement chooses one per set-up. A placement on the riser of height h lifts the part
by h above its placement on the table (``T_base_part`` z = the start placement's z + h, so the part
keeps the gap it had above the table top above the riser's top); the block fills the space from the
table top to the part's lowest point, so the scanner and the arm cannot pass under the part.
Lengths mm, poses 4x4 (``T_a_b``).
"""

from __future__ import annotations

import math

import numpy as np

from workbench.frames import make_pose

#: The collision object's name of the riser.
RISER = "riser"


def table_top_mm(cell) -> float:
    """The table top's height in the robot base frame (mm)."""
    return float(cell.T_base_table[2, 3] + cell.table_size_mm[2] / 2.0)


def riser_box(cell, vertices_mm: np.ndarray, T_base_part: np.ndarray, height_mm: float,
              margin_mm: float | None = None) -> tuple[np.ndarray, np.ndarray] | None:  # fmt: skip
    """The riser block under the part placed at ``T_base_part`` (4, 4 mm; ``vertices_mm`` (n, 3) in
    the part frame): ``(T_base_riser (4, 4), size (3,))`` mm, the box centre and edges, its axes the
    part's turned about the vertical; None when ``height_mm`` is 0 (the part on the table top) or
    the part's lowest point is not above the table top."""
    if height_mm <= 0.0:
        return None
    T = np.asarray(T_base_part, dtype=float)
    yaw = math.atan2(T[1, 0], T[0, 0])
    c, s = math.cos(yaw), math.sin(yaw)
    R_yaw = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    v = np.asarray(vertices_mm, dtype=float) @ T[:3, :3].T  # the part's vertices about its origin, base axes
    local = v @ R_yaw  # in the yawed frame: the footprint's own axes
    margin = float(cell.riser_margin_mm if margin_mm is None else margin_mm)
    lo, hi = local[:, :2].min(axis=0) - margin, local[:, :2].max(axis=0) + margin
    bottom, top = table_top_mm(cell), float(v[:, 2].min() + T[2, 3])
    if top <= bottom + 1e-6:
        return None
    centre_xy = R_yaw[:2, :2] @ ((lo + hi) / 2.0) + T[:2, 3]
    return make_pose(R_yaw, [centre_xy[0], centre_xy[1], (bottom + top) / 2.0]), np.r_[hi - lo, top - bottom]


def part_frame_box(cell, vertices_mm: np.ndarray, T_base_part: np.ndarray, height_mm: float
                   ) -> tuple[np.ndarray, np.ndarray] | None:  # fmt: skip
    """:func:`riser_box` seen from the part frame: ``(T_part_box (4, 4), half edges (3,))`` mm, the
    same at every x, y and turn of the part (the riser moves with it), or None without a riser."""
    box = riser_box(cell, vertices_mm, T_base_part, height_mm)
    if box is None:
        return None
    return np.linalg.inv(np.asarray(T_base_part, dtype=float)) @ box[0], box[1] / 2.0


def lifted_rows(rows: list[tuple], arm: np.ndarray, reach: np.ndarray, area: np.ndarray, heights_mm,
                share: float) -> list[tuple]:  # fmt: skip
    """The grid rows (``rows``: (..., riser) tuples on the table top, riser 0) worth trying on the
    risers ``heights_mm`` (those > 0): where some line is in the arm's reach but not clear of the
    table (``arm``, ``reach`` (C, L) of the closed-form test, ``area`` (L,) mm^2 per line), the
    ``share`` of them with the most area in the arm's reach; each once per riser height."""
    blocked = (arm & ~reach) @ area
    cand = np.flatnonzero(blocked > 0)
    keep = cand[np.argsort(-(arm[cand] @ area), kind="stable")][: max(1, math.ceil(share * len(cand)))] if len(
        cand) else cand  # fmt: skip
    return [(*rows[k][:-1], float(h)) for h in heights_mm if h > 0 for k in sorted(keep)]


def rows_for_risen_lines(rows: list[tuple], arm: np.ndarray, reach: np.ndarray, heights_mm,
                         taken: list[tuple]) -> list[tuple]:  # fmt: skip
    """The grid rows (as :func:`lifted_rows`) on each riser of ``heights_mm`` where a line only a
    riser can clear is in the arm's reach: a line in the arm's reach somewhere (``arm`` (C, L)) but
    clear of the table top nowhere (``reach``), e.g. the laser pointing up from below the part. The
    share :func:`lifted_rows` keeps may miss every placement that runs such a line; these rows
    (less those in ``taken``) are tried for the lines left out only."""
    need = arm.any(axis=0) & ~reach.any(axis=0)
    if not need.any():
        return []
    have = set(taken)
    cand = np.flatnonzero(arm[:, need].any(axis=1))
    out = [(*rows[k][:-1], float(h)) for h in heights_mm if h > 0 for k in cand.tolist()]
    return [r for r in out if r not in have]


def riser_words(height_mm: float) -> str:
    """``on the 150 mm riser`` / ``on the table top``: where the part stands, for people."""
    return f"on the {height_mm:g} mm riser" if height_mm > 0 else "on the table top"
