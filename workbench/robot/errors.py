"""Errors of the robot layer (cell file, URDF, kinematics set-up)."""

from __future__ import annotations

from workbench.errors import WorkbenchError


class RobotError(WorkbenchError):
    """The robot model, cell file or a robot-layer request cannot be used as given."""


class CellError(RobotError):
    """The cell file (YAML) is missing, malformed or lacks a required entry."""


class RobotCancelled(Exception):
    """The robot stages were stopped by their ``cancelled`` callback (a newer request supersedes
    them); not an error of the input."""


class RunAbandoned(Exception):
    """The robot stages stopped by their ``give_up`` callback: the lines already left out show the
    run cannot beat one made before (the placement search's early rejection); not an error.
    ``solved``: the (plan layer, line) keys of the lines solved without a problem before it stopped
    (reachable and collision-free at every pose; the moves between lines not checked)."""

    def __init__(self, message: str, solved: frozenset = frozenset()):
        super().__init__(message)
        self.solved = solved
