"""Programs in several set-ups: the part moved on the table between them (issues 11 and 15).

One placement of a machined part rarely lets the arm run every scan line (walls seen from opposite
sides need the scanner on opposite sides of the part). A set-up is one placement of the part and
the robot program run there; the set-ups of a plan run, in order, the lines the earlier ones leave
out, with the operator moving the part between them. Set-up 1 is the chosen placement.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.robot.program import RobotProgram


@dataclass(frozen=True)
class SetUp:
    """One placement of the part and its robot program.

    Attributes:
        number: 1-based, the order in which the set-ups run.
        program: the robot stages at ``program.T_base_part``; its exported poses are the lines
            this set-up runs (a line an earlier set-up runs is not exported again here).
        label: where the part is, for people ("x 1600, y 0 mm, rotated 0 deg").
        reason: why this set-up ("runs 41 scan lines the set-ups before it cannot").
    """

    number: int
    program: RobotProgram
    label: str
    reason: str

    @property
    def T_base_part(self) -> np.ndarray:
        """(4, 4) mm: the part in the robot base frame in this set-up."""
        return self.program.T_base_part

    @property
    def lines(self) -> frozenset[tuple[int, int]]:
        """The (layer, line) keys of the scan lines this set-up exports."""
        return frozenset(exported_lines(self.program))


def exported_lines(program: RobotProgram) -> set[tuple[int, int]]:
    """(layer, line) of every scan line ``program`` exports (every triggered scan pose exported)."""
    scan = (program.trigger == 1) & (program.path_index >= 0)
    left_out = {(int(L), int(t)) for L, t in zip(program.layer[scan & ~program.exported],
                                                  program.line[scan & ~program.exported], strict=True)}  # fmt: skip
    every = {(int(L), int(t)) for L, t in zip(program.layer[scan], program.line[scan], strict=True)}
    return every - left_out
