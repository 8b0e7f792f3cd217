"""program.csv: the core's columns (:func:`program_csv`) and, with a robot, its columns too
(:func:`robot_csv`); a program in several set-ups has every set-up's rows and two columns more
(:func:`setups_csv`).

Poses are the scanner TCP in the part frame (mm, quaternion w, x, y, z); joints in degrees.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from workbench.frames import quat_wxyz_from_matrix
from workbench.plan.path import KINDS
from workbench.plan.pipeline import Plan

if TYPE_CHECKING:  # the robot libraries load only when a program is written
    from workbench.robot.program import RobotProgram
    from workbench.robot.setups import SetUp

#: program.csv of the core: sequence number, where the pose is, its kind and the scanner pose.
CSV_COLUMNS = ("seq", "region", "layer", "line", "kind", "x_mm", "y_mm", "z_mm", "qw", "qx", "qy", "qz")

#: program.csv with a robot: the core's columns, then the robot's.
ROBOT_CSV_COLUMNS = CSV_COLUMNS + (
    "j1_deg",
    "j2_deg",
    "j3_deg",
    "j4_deg",
    "j5_deg",
    "j6_deg",
    "cf1",
    "cf4",
    "cf6",
    "cfx",
    "speed_mm_s",
    "trigger",
    "reachable",
    "collision",
    "occluded",
)

#: program.csv of a program in several set-ups: the robot's columns, then the set-up (1-based) that
#: row belongs to and whether that set-up runs it (:func:`setups_csv`).
SETUP_CSV_COLUMNS = ROBOT_CSV_COLUMNS + ("setup", "exported")


def pose_csv_lines(
    region: np.ndarray, layer: np.ndarray, line: np.ndarray, kind: np.ndarray, positions: np.ndarray, quats: np.ndarray
) -> list[str]:
    """The core's CSV columns (after ``seq``) as text, one string per pose; kind indexes KINDS (or
    holds the kind names)."""
    fmt = "%d,%d,%d,%s,%.4f,%.4f,%.4f,%.8f,%.8f,%.8f,%.8f"
    columns = (
        np.asarray(region).tolist(), np.asarray(layer).tolist(), np.asarray(line).tolist(),
        (np.array(KINDS)[kind] if np.asarray(kind).dtype.kind in "iu" else np.asarray(kind)).tolist(), *np.asarray(positions).T.tolist(), *np.asarray(quats).T.tolist(),
    )
    return list(map(fmt.__mod__, zip(*columns, strict=True)))


def program_csv(plan: Plan) -> str:
    """program.csv as text: one row per pose in path order (see CSV_COLUMNS); line is -1 off the lines."""
    path = plan.path
    region = np.array([layer.region for layer in plan.layers.layers])[path.layer]
    layer_no = np.array([layer.index for layer in plan.layers.layers])[path.layer]
    rows = pose_csv_lines(region, layer_no, path.line, path.kind, path.positions, path.quat_wxyz)
    body = "\n".join(f"{i},{row}" for i, row in enumerate(rows))
    return ",".join(CSV_COLUMNS) + "\n" + body + "\n"


def robot_csv(plan: Plan, program: RobotProgram) -> str:
    """program.csv with the robot: the core's columns (pose = scanner TCP in the part frame, mm,
    quaternion w, x, y, z, consecutive quaternions in one hemisphere) in path order, with any
    inserted detour poses and every line's run-in / run-out (kind ``run-in`` / ``run-out``: scan
    line poses with the trigger off, before the first and after the last scan pose), then joints
    (deg; empty where unreachable), confdata, the programmed speed (mm/s), the scanner trigger and
    the reachable / collision / occluded flags (0/1)."""
    rows = _robot_rows(plan, program)
    return "\n".join([",".join(ROBOT_CSV_COLUMNS), *(f"{i},{row}" for i, row in enumerate(rows))]) + "\n"


def setups_csv(plan: Plan, setups: Sequence[SetUp]) -> str:
    """program.csv of a program in several set-ups: every set-up's rows as :func:`robot_csv` writes
    them for its program (joints, confdata and flags at its placement), set-up after set-up, then
    ``setup`` (1-based) and ``exported`` (1: the row goes into this set-up's RAPID). ``seq`` counts
    on over the set-ups (0 first, the RAPID robtarget names' row); a set-up's program row is its
    ``seq`` minus the ``seq`` of its first row."""
    out = [",".join(SETUP_CSV_COLUMNS)]
    seq = 0
    for s in setups:
        exported = np.asarray(s.program.exported)
        for j, row in enumerate(_robot_rows(plan, s.program)):
            out.append(f"{seq},{row},{int(s.number)},{int(exported[j])}")
            seq += 1
    return "\n".join(out) + "\n"


def _robot_rows(plan: Plan, program: RobotProgram) -> list[str]:
    """:func:`robot_csv`'s rows without ``seq``, one per program row."""
    layers = plan.layers.layers
    region = np.array([L.region for L in layers])[program.layer]
    layer_no = np.array([L.index for L in layers])[program.layer]
    quat = quat_wxyz_from_matrix(program.T_part_scanner[:, :3, :3])
    for i in range(1, len(quat)):  # one hemisphere along the program
        if float(quat[i] @ quat[i - 1]) < 0.0:
            quat[i] = -quat[i]
    pos = program.T_part_scanner[:, :3, 3]
    kinds = np.array(KINDS, dtype="<U8")[program.kind]
    kinds[program.run < 0], kinds[program.run > 0] = "run-in", "run-out"
    core = pose_csv_lines(region, layer_no, program.line, kinds, pos, quat)
    qdeg = np.round(np.degrees(program.q), 6) + 0.0  # no '-0.000000'
    out = []
    for i in range(len(program)):
        if program.reachable[i]:
            joints = ",".join(f"{v:.6f}" for v in qdeg[i])
            cf = ",".join(str(int(v)) for v in program.confdata[i]) if program.has_confdata else ",,,"
        else:
            joints, cf = ",,,,,", ",,,"
        collision = int(program.in_collision[i] or program.motion_collision[i])
        out.append(
            f"{core[i]},{joints},{cf},{program.speed_mm_s[i]:.3f},{int(program.trigger[i])},"
            f"{int(program.reachable[i])},{collision},{int(program.occluded[i])}"
        )
    return out
