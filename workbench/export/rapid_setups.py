"""The set-up pieces of the RAPID export (:mod:`.rapid`): one program that runs several set-ups.

A machined part often needs several set-ups (:mod:`workbench.robot.setups`): the part at one
spot of the table for the lines the arm reaches there, then moved by the operator for the lines
the first spot leaves out. With two or more set-ups the modules hold all of them:

- one PERS ``wobjdata`` per set-up in the data module, its user frame that set-up's placement
  ``T_base_part``: ``wobjPart`` for set-up 1 (the placement plan.json's ``frames.T_base_part`` and
  the single-placement export name, so a work object calibrated for it stays valid) and
  ``wobjSetup2``, ``wobjSetup3`` ... for the others; every move of a set-up uses its own;
- each set-up's lines in its own routines (``Setup<k>_R<region>_L<layer>``), its robtargets named
  by their program.csv ``seq``, which counts on over the set-ups (:func:`workbench.export.csv.setups_csv`);
- ``main``: home, then per set-up an operator prompt (where the part goes: x, y in the robot base
  frame, the rotation about the vertical, the riser it stands on or the table top and the part
  frame's z, the set-up's label; ``TPReadFK``: "Placed" goes on,
  "Abort" ends the program at home), that set-up's routines and home again. Set-up 1 is prompted
  too: a second run of the program starts with the part where the last set-up left it.

Why ``TPReadFK`` and not ``UIMessageBox``: it is in every RobotWare (S4, IRC5, OmniCore) and the
most used RAPID operator prompt in public programs; a ``TPWrite`` before it says where the part
goes, one line each. Not run on a controller (docs/rapid.md: unverified).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from workbench.robot.errors import RobotError
from workbench.robot.program import RobotProgram
from workbench.robot.reach import yaw_deg
from workbench.robot.riser import riser_words

__all__ = ["SETUP_KEY_VAR", "SetupExport", "prompt_statements", "rapid_string", "setup_exports", "where_words"]

#: The LOCAL num the operator's function key lands in.
SETUP_KEY_VAR = "nSetupKey"
#: Longest TPWrite text we write (the FlexPendant shows about 50 characters a line; RAPID allows 80).
_TP_CHARS = 60


@dataclass(frozen=True)
class SetupExport:
    """One set-up as the RAPID export writes it.

    Attributes:
        number: 1-based.
        program: its robot program (its exported poses are the lines it runs).
        wobj: its work object's name.
        row0: program.csv ``seq`` of its first row (its robtargets are ``p<kind><row0 + row>``).
        label: where the part is, for people.
        reason: why this set-up.
    """

    number: int
    program: RobotProgram
    wobj: str
    row0: int
    label: str
    reason: str


def setup_exports(program: RobotProgram, setups: Sequence | None, wobj: str) -> list[SetupExport]:
    """The set-ups to write: ``[set-up 1]`` (``program``, work object ``wobj``) without ``setups`` or
    with one, else one per :class:`~workbench.robot.setups.SetUp`, checked (numbered 1, 2 ... in
    order, the first one's program ``program``, the same robot, home and speeds)."""
    if not setups or len(setups) < 2:
        if setups and setups[0].program is not program:
            raise RobotError("the one set-up's program is not the program exported: pass setups[0].program")
        return [SetupExport(1, program, wobj, 0, "", "")]
    if wobj.lower().startswith("wobjsetup"):
        raise RobotError(f"work object name {wobj!r} clashes with the later set-ups' wobjSetup<k>: choose another")
    if setups[0].program is not program:
        raise RobotError("set-up 1's program must be the program exported (setups[0].program is program)")
    out, row0 = [], 0
    for k, s in enumerate(setups, start=1):
        p = s.program
        if int(s.number) != k:
            raise RobotError(f"set-ups must be numbered 1, 2, ... in order: set-up {k} has number {s.number}")
        same = (
            p.robot_name == program.robot_name
            and float(p.scan_speed_mm_s) == float(program.scan_speed_mm_s)
            and float(p.transit_speed_mm_s) == float(program.transit_speed_mm_s)
            and np.allclose(p.T_flange_scanner, program.T_flange_scanner)
            and np.allclose(getattr(p, "q_home", np.zeros(6)), getattr(program, "q_home", np.zeros(6)))
        )
        if not np.asarray(p.exported).any():
            raise RobotError(f"set-up {k} runs no pose (none exported): leave it out of the set-ups")
        if not same:
            raise RobotError(
                f"set-up {k}'s program is for another robot, tool, home or speed than set-up 1's: "
                "run every set-up's robot stages in the same cell"
            )
        out.append(SetupExport(k, p, wobj if k == 1 else f"wobjSetup{k}", row0, str(s.label), str(s.reason)))
        row0 += len(p)
    return out


def rapid_string(text: str, max_len: int = _TP_CHARS) -> str:
    """Text safe inside a RAPID string literal: printable ASCII without ``"`` and ``\\``, one line,
    at most ``max_len`` characters."""
    s = "".join(c if 32 <= ord(c) < 127 and c not in '"\\' else "'" if c == '"' else "/" if c == "\\" else "?"
                for c in str(text).replace("\n", " ").replace("\r", " ")).strip()  # fmt: skip
    return s if len(s) <= max_len else s[: max_len - 3] + "..."


def where_words(T_base_part: np.ndarray, riser_mm: float = 0.0) -> str:
    """Where a placement puts the part, for the operator: x, y (mm, robot base frame) and the
    rotation about the vertical (deg), and the riser it stands on (``on the 150 mm riser``)."""
    T = np.asarray(T_base_part, dtype=float)
    on = f", {riser_words(riser_mm)}" if riser_mm > 0 else ""
    return f"x {T[0, 3]:.1f} mm, y {T[1, 3]:.1f} mm, rotated {yaw_deg(T):.1f} deg{on}"


def prompt_statements(s: SetupExport, n_setups: int, log_var: str, sig: str) -> list[str]:
    """``main``'s statements (indent 4) that ask the operator to put the part for set-up ``s`` and
    wait for the confirmation; anything but "Placed" ends the program (at home, trigger output
    ``sig`` and the log ``log_var`` off)."""
    k, riser = s.number, float(getattr(s.program, "riser_mm", 0.0))
    lines = [
        f"    ! Set-up {k} of {n_setups}: the operator puts the part, then confirms on the FlexPendant.",
        "    TPErase;",
        f'    TPWrite "Set-up {k} of {n_setups}: put the part at";',
        f'    TPWrite "{where_words(s.program.T_base_part)}";',
        f'    TPWrite "{riser_words(riser)}, z {s.program.T_base_part[2, 3]:.1f} mm";',
        '    TPWrite "(robot base frame; work object ' + s.wobj + ')";',
    ]
    if s.label:
        lines.append(f'    TPWrite "{rapid_string(s.label)}";')
    return [
        *lines,
        f'    TPReadFK {SETUP_KEY_VAR}, "Part in place for set-up {k}?", "Placed", stEmpty, stEmpty, stEmpty, "Abort";',
        f"    IF {SETUP_KEY_VAR} <> 1 THEN",
        f"      SetDO {sig}, 0;",
        f"      {log_var} := FALSE;",
        f'      TPWrite "Set-up {k} not confirmed: the program ends at home";',
        "      EXIT;",
        "    ENDIF",
    ]
