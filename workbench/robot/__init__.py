"""The robot boundary: cell file, kinematics (pinocchio, OPW), collision checking (python-fcl) and the
robot stages that turn a plan into a :class:`RobotProgram` (``program`` and its parts).

May import the planning core (``workbench.plan``, ``frames``, ``part``, ``errors``); never ``export``,
``sim``, ``ui``, ``bench`` or the CLI (they read its results). ``load_cell`` / ``Cell`` /
``placement_from_string`` / ``cell_for_urdf`` need only numpy and PyYAML; the rest is imported on
first use, so the cell file can be read without loading the robot libraries.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from workbench.robot.cell import (
    DEFAULT_CELL_PATH,
    IRB6640_255_CELL_PATH,
    Cell,
    Shape,
    bundled_cells,
    cell_for_urdf,
    cell_path,
    load_cell,
    placement_from_string,
)
from workbench.robot.errors import CellError, RobotError

if TYPE_CHECKING:
    from workbench.robot.collision import CollisionResult, CollisionWorld, MotionCheck
    from workbench.robot.kinematics import IkResult, RobotModel, confdata, flange_targets
    from workbench.robot.opw import IRB6640_OPW, OpwParameters, opw_forward, opw_inverse, opw_solutions
    from workbench.robot.program import (
        RobotOptions,
        RobotProgram,
        run_robot_stages,
    )

_LAZY = {
    "RobotModel": "workbench.robot.kinematics",
    "IkResult": "workbench.robot.kinematics",
    "confdata": "workbench.robot.kinematics",
    "flange_targets": "workbench.robot.kinematics",
    "OpwParameters": "workbench.robot.opw",
    "IRB6640_OPW": "workbench.robot.opw",
    "opw_inverse": "workbench.robot.opw",
    "opw_forward": "workbench.robot.opw",
    "opw_solutions": "workbench.robot.opw",
    "CollisionWorld": "workbench.robot.collision",
    "CollisionResult": "workbench.robot.collision",
    "MotionCheck": "workbench.robot.collision",
    "RobotOptions": "workbench.robot.program",
    "RobotProgram": "workbench.robot.program",
    "run_robot_stages": "workbench.robot.program",
}

__all__ = [
    "DEFAULT_CELL_PATH",
    "IRB6640_255_CELL_PATH",
    "Shape",
    "bundled_cells",
    "cell_path",
    "IRB6640_OPW",
    "Cell",
    "CellError",
    "CollisionResult",
    "CollisionWorld",
    "IkResult",
    "MotionCheck",
    "OpwParameters",
    "RobotError",
    "RobotModel",
    "RobotOptions",
    "RobotProgram",
    "cell_for_urdf",
    "confdata",
    "flange_targets",
    "load_cell",
    "placement_from_string",
    "run_robot_stages",
    "opw_forward",
    "opw_inverse",
    "opw_solutions",
]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'workbench.robot' has no attribute {name!r}")
