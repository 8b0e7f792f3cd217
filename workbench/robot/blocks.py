"""The layer runs of a scan path (:class:`Block`: transits, approach, lines, retract), the pose kinds
and move types, and how a layer, line or pose is named in the reports."""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass, field

import numpy as np

from workbench.plan.path import KINDS

APPROACH, SCAN, RETRACT, TRANSIT = (KINDS.index(k) for k in ("approach", "scan", "retract", "transit"))

#: How the robot gets to a pose: along the scan line, a linear move (MoveL), a joint move (MoveJ).
MOVE_SCAN, MOVE_LINEAR, MOVE_JOINT = "S", "L", "J"


@dataclass
class Block:
    """One layer's run of the path (plan pose indices): the transit poses before it, the approach,
    the scan lines (each an (m,) index array, in run order) and the retract; ``numbers`` the
    layer's line number (``ScanPath.line``) of each line (empty: 0, 1, ... in order)."""

    layer: int
    transit: list[int]
    approach: int | None
    lines: list[np.ndarray]
    retract: int | None
    numbers: list[int] = field(default_factory=list)

    def number(self, t: int) -> int:
        """The layer's line number of line t of the block."""
        return int(self.numbers[t]) if self.numbers else t

    def subset(self, keep: Collection[int]) -> Block:
        """The block with only the lines numbered in ``keep``: the approach stays with the first
        line, the retract with the last; the transits stay (the caller chooses them)."""
        ts = [t for t in range(len(self.lines)) if self.number(t) in keep]
        return Block(
            layer=self.layer,
            transit=list(self.transit),
            approach=self.approach if 0 in ts else None,
            lines=[self.lines[t] for t in ts],
            retract=self.retract if len(self.lines) - 1 in ts else None,
            numbers=[self.number(t) for t in ts],
        )

    def unit(self, t: int) -> np.ndarray:
        """Plan indices of line t with the approach (first line) and the retract (last line)."""
        parts = []
        if t == 0 and self.approach is not None:
            parts.append([self.approach])
        parts.append(self.lines[t])
        if t == len(self.lines) - 1 and self.retract is not None:
            parts.append([self.retract])
        return np.concatenate([np.asarray(p, dtype=np.int64) for p in parts])

    def body(self) -> np.ndarray:
        """Approach, every line and the retract, in path order."""
        return np.concatenate([self.unit(t) for t in range(len(self.lines))]) if self.lines else np.zeros(0, int)


def layer_blocks(path) -> list[Block]:
    """The blocks of a ScanPath in path order: one per run of poses of the same layer."""
    kind, layer, line = path.kind, path.layer, path.line
    blocks = []
    n = len(kind)
    start = 0
    while start < n:
        end = start
        while end < n and layer[end] == layer[start]:
            end += 1
        idx = np.arange(start, end)
        k = kind[idx]
        scan = idx[k == SCAN]
        _, first = np.unique(line[scan], return_index=True)
        lines = [scan[line[scan] == line[scan[f]]] for f in sorted(first)]
        numbers = [int(line[scan[f]]) for f in sorted(first)]
        app = idx[k == APPROACH]
        ret = idx[k == RETRACT]
        blocks.append(
            Block(
                layer=int(layer[start]),
                transit=[int(i) for i in idx[k == TRANSIT]],
                approach=int(app[0]) if len(app) else None,
                lines=lines,
                retract=int(ret[-1]) if len(ret) else None,
                numbers=numbers,
            )
        )
        start = end
    return blocks


def where(layers, layer: int, line: int | None = None) -> str:
    """``"region R layer L"`` (``" line t"`` appended) of plan layer ``layer``."""
    L = layers[layer]
    s = f"region {L.region} layer {L.index}"
    return s if line is None else f"{s} line {line}"


def describe(path, layers, i: int) -> str:
    """Plan pose ``i`` in words: its line (scan poses) or its kind and layer."""
    k = KINDS[int(path.kind[i])]
    if path.kind[i] == SCAN:
        return f"{where(layers, int(path.layer[i]), int(path.line[i]))} (pose {i})"
    return f"{k} pose {i} of {where(layers, int(path.layer[i]))}"
