"""The scan-line, pose-log and set-up rules of the in-project RAPID checker (:mod:`.rapid_check`).

Per scan line, in the order ``main`` calls the routines (a line runs from the scanner-ready
``WaitDI`` to its last ``vScan`` move):

- it starts at a fine point (the move before the ``WaitDI``), at the line's run-in target (``pI``)
  when the program exports one, and ends at its run-out (``pO``) when there is one; the run-in is
  at least as long as the program planned unless the robot stage reported it shortened;
- the line ID (``<P>_LineId := n``) is set after the ``WaitDI``, n counting the lines from 0;
- every move on the line is at vScan through z0, the last through z1 or fine (never a stop inside);
- every trigger-on is followed by its trigger-off on the same line, one pair per stretch of
  trigger-on poses of the exported line (several on a line gated over gaps); each ``TriggIO``
  distance is the trigger lag x vScan, or the whole segment when that is shorter (``\\Start`` 0
  only on the line's first segment).

The pose-logging module (``<P>_Log``, a background task): the PERS line ID and log switch of the
data module declared there too (so the two tasks share them), the robot position and joints read
from the motion task (``CRobT`` / ``CJointT`` with ``\\TaskName``), time stamps from ``ClkRead``,
a period of at most 4 ms, an interrupt on the trigger output's edges, files opened and closed;
``main`` switches the log on before its first move and off after its last; with several set-ups
the set-up number shared and written to both files.

The set-ups (:func:`check_setups`): work objects, operator prompts and home between set-ups.
"""

from __future__ import annotations

import re

import numpy as np

from workbench.export.rapid import TARGET_PATTERN
from workbench.plan.path import KINDS

__all__ = ["check_lines", "check_log_module", "program_line_counts"]

_MOVE = re.compile(r"^\s*(MoveL|MoveJ|TriggL)\s+(\w+)\s*,(.*);\s*$")
_TRIGGIO = re.compile(r"^TriggIO\s+(trOn|trOff)\s*,\s*([-+]?(?:\d+\.?\d*|\.\d+))\s*(\\Start\s*)?\\DOp:=\w+\s*,\s*([01])\s*;$")
_LOG_PERIOD_S = 0.004


def program_line_counts(program) -> tuple[int, int]:
    """(trigger-on stretches, scan lines) of the program's exported rows, as the RAPID must hold them:
    a line starts at an exported scan-kind row not reached along a line, and runs on while the
    following exported rows are reached along it; a stretch is a run of trigger-on rows on a line."""
    from workbench.robot.program import MOVE_SCAN

    scan = KINDS.index("scan")
    exp = np.flatnonzero(program.exported)
    stretches = lines = 0
    on_before = False
    for k, i in enumerate(exp):
        along = program.move[i] == MOVE_SCAN and k > 0
        if not along:
            on_before = False
            lines += int(program.kind[i] == scan)
        on = bool(program.trigger[i]) and (along or program.kind[i] == scan)
        stretches += int(on and not on_before)
        on_before = on
    return stretches, lines


def _fields(rest: str) -> list[str]:
    return [f.strip() for f in rest.split(",")]


def check_lines(procs, order, positions, lag_mm: float, program, problems: list[str], row0: int = 0,
                first_id: int = 0) -> tuple[int, int]:  # fmt: skip
    """Check every scan line of the routines ``order`` (see the module docstring); append to
    ``problems``. ``program`` is the routines' (set-up's) program, its row 0 the robtarget row
    ``row0``; its first line has the ID ``first_id``. Returns (trigger on/off pairs, scan lines) found."""
    pairs = lines_seen = 0
    short_run_ins = 0
    for name in order:
        statements = procs[name]
        depth = 0
        prev_move: tuple[str, str] | None = None  # (target, zone) of the last move
        line: dict | None = None
        on = False
        setup: dict[str, tuple[float, bool]] = {}

        def close(where: str) -> None:
            nonlocal on, line, short_run_ins
            if line is None:
                return
            if on:
                problems.append(f"{where}: scan line {line['id']} ends with the trigger on")
                on = False
            if line["moves"] and line["moves"][-1][1] not in ("z0", "z1", "fine"):
                problems.append(f"{where}: scan line {line['id']} ends through zone {line['moves'][-1][1]}")
            for tgt, zone in line["moves"][:-1]:
                if zone != "z0":
                    problems.append(f"{where}: scan line {line['id']} moves through {tgt} at {zone}, not z0")
            short_run_ins += _check_runs(line, positions, program, problems, where, row0)
            line = None

        for fname, no, s in statements:
            where = f"{fname}:{no}"
            if s == "ERROR":
                break
            depth += s.startswith("IF ") - (s == "ENDIF")
            if depth or s == "ENDIF":
                continue
            if s.startswith("WaitDI"):
                close(where)
                if prev_move is None or prev_move[1] != "fine":
                    problems.append(f"{where}: scan line does not start at a fine point")
                line = {"id": first_id + lines_seen, "start": prev_move[0] if prev_move else None, "moves": [], "set_id": False}
                lines_seen += 1
                continue
            if m := re.match(r"^(\w+_LineId)\s*:=\s*(-?\d+)\s*;$", s):
                if line is None or int(m.group(2)) != line["id"]:
                    problems.append(f"{where}: line ID {m.group(2)} set outside its line (expected {line and line['id']})")
                else:
                    line["set_id"] = True
                continue
            if t := _TRIGGIO.match(s):
                setup[t.group(1)] = (float(t.group(2)), bool(t.group(3)))
                continue
            sd = re.match(r"^SetDO\s+\w+\s*,\s*([01])\s*;$", s)
            if sd and line is not None:
                if sd.group(1) == "1":
                    on = True
                elif on:
                    on, pairs = False, pairs + 1
                continue
            mv = _MOVE.match(s)
            if not mv:
                continue
            instr, tgt, rest = mv.groups()
            f = _fields(rest)
            speed, zone = f[0].split("\\")[0].strip(), f[-2] if instr == "TriggL" else f[1]
            if line is not None and speed != "vScan":
                close(where)
            if line is not None:
                if not line["set_id"] and not line["moves"]:
                    problems.append(f"{where}: scan line {line['id']} starts without setting its line ID")
                seg = float(np.linalg.norm(positions[tgt] - positions[prev_move[0]])) \
                    if prev_move and tgt in positions and prev_move[0] in positions else None  # fmt: skip
                if instr == "TriggL":
                    events = [f[1].split("\\")[0].strip()] + re.findall(r"\\T\d:=(\w+)", f[1])
                    for e in events:
                        d, start = setup.get(e, (None, False))
                        if d is None:
                            problems.append(f"{where}: {e} used before its TriggIO set-up")
                            continue
                        if start and (line["moves"] or d != 0.0 or e != "trOn"):
                            problems.append(f"{where}: {e} at the start point only on a line's first segment")
                        elif not start and seg is not None and abs(d - min(lag_mm, seg)) > 1e-3:
                            problems.append(f"{where}: {e} distance {d:g} mm is not the trigger lag x vScan "
                                            f"({lag_mm:g} mm, or the {seg:.3f} mm segment)")  # fmt: skip
                        if e == "trOn":
                            if on:
                                problems.append(f"{where}: trigger switched on while already on")
                            on = True
                        elif e == "trOff":
                            if not on:
                                problems.append(f"{where}: trigger switched off while off")
                            on, pairs = False, pairs + (1 if on else 0)
                line["moves"].append((tgt, zone))
            elif instr == "TriggL":
                problems.append(f"{where}: TriggL {tgt} outside a scan line (no scanner-ready WaitDI before it)")
            prev_move = (tgt, zone)
        close(f"PROC {name}")
    if short_run_ins > int(program.counts.get("run_ins_shortened", 0)):
        problems.append(f"{short_run_ins} run-in/out(s) shorter than planned, "
                        f"{program.counts.get('run_ins_shortened', 0)} reported shortened")  # fmt: skip
    return pairs, lines_seen


def _row(name: str | None) -> tuple[str, int] | None:
    m = TARGET_PATTERN.match(name or "")
    return (m.group(1), int(m.group(2))) if m else None


def _check_runs(line: dict, positions, program, problems: list[str], where: str, row0: int = 0) -> int:
    """Run-in / run-out of one line: first / last when the program exports them, nowhere else, as
    long as planned. Returns how many are shorter than planned."""
    names = [line["start"]] + [t for t, _ in line["moves"]]
    rows = [(r[0], r[1] - row0) for r in map(_row, names) if r and 0 <= r[1] - row0 < len(program)]
    if not rows:
        return 0
    n, short = len(program), 0
    for (letter, row), run, other, what in ((rows[0], -1, "I", "run-in"), (rows[-1], 1, "O", "run-out")):
        if letter == other:
            if program.run[row] != run:
                problems.append(f"{where}: scan line {line['id']} {what} target p{other}{row + row0} is not a {what} of the program")
                continue
            length = float(np.linalg.norm(program.T_part_scanner[row, :3, 3] - program.T_part_scanner[row - run, :3, 3]))
            short += int(length < float(program.run_in_mm) - 1e-3)
        else:
            j = row + run
            if 0 <= j < n and program.run[j] == run and program.exported[j]:
                problems.append(f"{where}: scan line {line['id']} does not {'start' if run < 0 else 'end'} at its {what} p{other}{j + row0}")
    if any(letter in "IO" for letter, _ in rows[1:-1]):
        problems.append(f"{where}: scan line {line['id']} has a run-in / run-out target inside the line")
    return short


def check_log_module(log_texts: dict[str, str], shared: dict[str, str], signals: set[str], procs,
                     setups: bool = False) -> list[str]:  # fmt: skip
    """The pose-logging module's rules (see the module docstring); ``setups``: a program in
    several set-ups, whose set-up number (``<P>_SetupNo``) is shared and logged too."""
    problems: list[str] = []
    if not shared and not log_texts:
        return problems
    if len(log_texts) != 1:
        return [f"{len(log_texts)} pose-logging modules (<prefix>_Log); expected one beside the shared PERS"]
    (fname, text), = log_texts.items()
    body = "\n".join(line.split("!")[0] if '"' not in line else line for line in text.split("\n"))
    for name, dtype in shared.items():
        if not re.search(rf"^\s*PERS\s+{dtype}\s+{name}\s*:=", body, flags=re.M):
            problems.append(f"{fname}: does not declare PERS {dtype} {name} (shared with the motion task)")
    missing = sorted(set(shared_kind(shared)) ^ ({"LineId", "LogOn", "SetupNo"} if setups else {"LineId", "LogOn"}))
    if missing:
        problems.append(f"data module shares PERS {', '.join(missing)} with the pose log: not as expected "
                        f"({'with' if setups else 'without'} set-ups)")  # fmt: skip
    for name in (n for n in shared if n.endswith("_SetupNo")):
        if len(re.findall(rf"NumToStr\({name}, 0\)", body)) < 2:
            problems.append(f"{fname}: does not log the set-up number {name} in both files")
    rules = [
        (r"CRobT\(\\TaskName:=\"\w+\"\s*\\Tool:=tool0\s*\\WObj:=wobj0\)", "reads no flange pose of the motion task (CRobT)"),
        (r"CJointT\(\\TaskName:=\"\w+\"\)", "reads no joints of the motion task (CJointT)"),
        (r"ClkRead\(", "stamps no sample with ClkRead"),
        (r"^\s*TRAP\s+\w+", "has no TRAP for the trigger output's edges"),
        (r"^\s*Close\s+\w+;", "never closes its files"),
        (r"^\s*Open\s+\"", "opens no file"),
    ]
    for pattern, what in rules:
        if not re.search(pattern, body, flags=re.M):
            problems.append(f"{fname}: {what}")
    if not any(re.search(rf"ISignalDO\s+{s}\s*,\s*2\s*,", body) for s in signals) and signals:
        problems.append(f"{fname}: no interrupt on both edges of the trigger output ({', '.join(sorted(signals))})")
    waits = [float(x) for x in re.findall(r"^\s*WaitTime\s+([\d.]+)\s*;", body, flags=re.M)]
    if not waits or max(waits) > _LOG_PERIOD_S + 1e-9:
        problems.append(f"{fname}: logs less often than every {_LOG_PERIOD_S * 1000:g} ms (WaitTime {waits})")
    main = [s for _, _, s in procs.get("main", [])]
    log_on = next((n for n, t in shared.items() if n.endswith("_LogOn")), None)
    motion = [k for k, s in enumerate(main) if re.match(r"^(MoveAbsJ|MoveL|MoveJ|TriggL)\b", s)]
    if log_on and motion:
        on = [k for k, s in enumerate(main) if s == f"{log_on} := TRUE;"]
        off = [k for k, s in enumerate(main) if s == f"{log_on} := FALSE;"]
        if not on or on[0] > motion[0] or not off or off[-1] < motion[-1]:
            problems.append(f"main does not switch {log_on} on before its first move and off after its last")
    return problems


def shared_kind(shared: dict[str, str]) -> list[str]:
    """The kinds (LineId, LogOn) of the shared PERS names."""
    return [n.rsplit("_", 1)[1] for n in shared]


def _pose7(text: str) -> np.ndarray | None:
    """The first [[x,y,z],[q1..q4]] of a wobjdata value as a 4x4 (None when it has none)."""
    from workbench.frames import make_pose, matrix_from_quat_wxyz

    m = re.search(r"\[\[([^\[\]]*)\],\[([^\[\]]*)\]\]", text)
    try:
        p, q = ([float(v) for v in g.split(",")] for g in m.groups()) if m else (None, None)
    except ValueError:
        return None
    if p is None or len(p) != 3 or len(q) != 4:
        return None
    return make_pose(matrix_from_quat_wxyz(np.array(q) / np.linalg.norm(q)), np.array(p))


def check_setups(main: list[str], procs, wobjs: dict[str, str], runs, setup_of: dict[str, int],
                 problems: list[str]) -> list[list[str]]:  # fmt: skip
    """The set-up rules on ``main``'s statements; append to ``problems``; returns the routines of
    each set-up in call order (one list per set-up; the calls of ``main`` split at its prompts).

    ``runs``: (program, first robtarget row) per set-up; ``wobjs``: wobjdata name -> value;
    ``setup_of``: robtarget name -> its set-up (0-based). Each set-up's moves use one work object
    of their own, whose user frame is that set-up's placement (and an identity object frame),
    and only that set-up's robtargets; every work object declared is used; home moves use the work
    object of the set-up they end (set-up 1's before). With several set-ups: before each set-up,
    the robot at home (its last motion ``MoveAbsJ jHome``), an operator prompt (``TPWrite`` lines
    naming the set-up and its placement x, y mm and rotation deg as the program holds it, then
    ``TPReadFK`` whose answer other than 1 switches the log off and ends the program) and the
    set-up number ``<P>_SetupNo`` set to it before its first routine."""
    from workbench.frames import rotation_angle_deg

    n = len(runs)
    calls = [(k, m.group(1)) for k, s in enumerate(main) if (m := re.match(r"^(\w+)\s*;$", s)) and m.group(1) in procs]
    prompts = [k for k, s in enumerate(main) if s.startswith("TPReadFK")]
    if n == 1:
        if prompts:
            problems.append("main prompts the operator in a program of one set-up")
        segments = [[name for _, name in calls]]
        bounds = [(0, len(main))]
    else:
        if len(prompts) != n:
            problems.append(f"main has {len(prompts)} operator prompts (TPReadFK) for {n} set-ups")
            return []
        bounds = list(zip(prompts, [*prompts[1:], len(main)], strict=True))
        if any(k < prompts[0] for k, _ in calls):
            problems.append("main runs scan routines before set-up 1's operator prompt")
        segments = [[name for k, name in calls if a < k < b] for a, b in bounds]
        for number, ((a, b), (prog, _)) in enumerate(zip(bounds, runs, strict=True), start=1):
            first_call = next((k for k, _ in calls if a < k < b), b)
            _check_prompt(main, a, first_call, number, prog.T_base_part, problems, set(procs))
    used_by: dict[str, int] = {}
    for k, (names, (prog, _)) in enumerate(zip(segments, runs, strict=True)):
        what = f"set-up {k + 1}" if n > 1 else "the program"
        statements = [s for name in names for _, _, s in procs[name]]
        moves = [s for s in statements if re.match(r"^(MoveL|MoveJ|TriggL)\s", s)]
        used = {m.group(1) for s in moves if (m := re.search(r"\\WObj:=(\w+)", s))}
        if not moves and n == 1 and len(wobjs) == 1:  # a program that exports nothing: its one work object
            used = set(wobjs)
        if len(used) != 1:
            problems.append(f"{what}'s moves use {len(used)} work objects ({', '.join(sorted(used)) or 'none'}); expected one")
            continue
        (w,) = used
        if w in used_by:
            problems.append(f"work object {w} is used by set-up {used_by[w] + 1} and set-up {k + 1}")
        used_by[w] = k
        T = _pose7(wobjs.get(w, ""))
        if w not in wobjs or T is None:
            problems.append(f"{what}'s work object {w} is not declared as a wobjdata")
        elif (np.linalg.norm(T[:3, 3] - prog.T_base_part[:3, 3]) > 1e-3
              or rotation_angle_deg(T[:3, :3], prog.T_base_part[:3, :3]) > 1e-4):  # fmt: skip
            problems.append(f"{what}'s work object {w}: user frame is not its placement T_base_part")
        elif not re.search(r"\[\[0,0,0\],\[1,0,0,0\]\]\]$", wobjs[w].replace(" ", "")):
            problems.append(f"{what}'s work object {w}: object frame is not the identity")
        foreign = sorted({m.group(1) for s in moves if (m := re.match(r"^\w+\s+(\w+)", s))
                          and setup_of.get(m.group(1), k) != k})  # fmt: skip
        if foreign:
            problems.append(f"{what}'s routines move to robtargets of another set-up: {', '.join(foreign[:5])}")
    for w in sorted(set(wobjs) - set(used_by)):
        problems.append(f"work object {w} is declared but no set-up's moves use it")
    # home moves: the work object of the set-up they end (set-up 1's before any)
    wobj_of = {k: w for w, k in used_by.items()}
    setup_of_routine = {name: k for k, names in enumerate(segments) for name in names}
    last = 0
    for s in main:
        last = setup_of_routine.get(s.rstrip(";").strip(), last)
        m = re.match(r"^MoveAbsJ\b.*\\WObj:=(\w+)", s)
        if m and last in wobj_of and m.group(1) != wobj_of[last]:
            problems.append(f"main: a home move after set-up {last + 1}'s routines uses {m.group(1)}, not {wobj_of[last]}")
    return segments


def _check_prompt(main: list[str], a: int, first_call: int, number: int, T_base_part, problems: list[str],
                  routines: set[str]) -> None:  # fmt: skip
    """The operator prompt of set-up ``number`` at ``main[a]`` (``TPReadFK``); ``main[first_call]``
    calls its first routine."""
    from workbench.robot.reach import yaw_deg

    before = []
    for s in reversed(main[:a]):
        if not s.startswith(("TPWrite", "TPErase")):
            break
        before.append(s)
    text = " ".join(re.findall(r'"([^"]*)"', " ".join(reversed(before))))
    what = f"set-up {number}'s prompt"
    motion = [s for s in main[:a] if re.match(r"^(MoveAbsJ|MoveL|MoveJ|TriggL)\b", s) or s.rstrip(";") in routines]
    if not motion or not motion[-1].startswith("MoveAbsJ jHome"):
        problems.append(f"{what}: the robot is not at home (MoveAbsJ jHome) when the operator moves the part")
    if not re.search(rf"\bSet-up {number}\b", text):
        problems.append(f"{what} does not name set-up {number}")
    m = re.search(r"x (-?[\d.]+) mm, y (-?[\d.]+) mm, rotated (-?[\d.]+) deg", text)
    T = np.asarray(T_base_part, dtype=float)
    if not m:
        problems.append(f"{what} does not say where the part goes (x .. mm, y .. mm, rotated .. deg)")
    else:
        x, y, rz = (float(v) for v in m.groups())
        turn = abs((rz - yaw_deg(T) + 180.0) % 360.0 - 180.0)
        if abs(x - T[0, 3]) > 0.051 or abs(y - T[1, 3]) > 0.051 or turn > 0.051:
            problems.append(f"{what} says x {x:g}, y {y:g} mm, rotated {rz:g} deg; the set-up's placement is "
                            f"x {T[0, 3]:.1f}, y {T[1, 3]:.1f} mm, rotated {yaw_deg(T):.1f} deg")  # fmt: skip
    fk = re.match(r'^TPReadFK\s+(\w+)\s*,\s*"[^"]*"(\s*,\s*("[^"]*"|stEmpty)){5}\s*;$', main[a])
    after = main[a + 1 :]
    ok = bool(fk) and after[:1] == [f"IF {fk.group(1)} <> 1 THEN"] and "ENDIF" in after
    body = after[1 : after.index("ENDIF")] if ok else []
    if not (ok and body and body[-1] == "EXIT;" and any(re.match(r"^\w+_LogOn\s*:=\s*FALSE;$", s) for s in body)
            and not any(re.match(r"^(MoveAbsJ|MoveL|MoveJ|TriggL)\b", s) for s in body)):  # fmt: skip
        problems.append(f"{what}: TPReadFK without an answer check that switches the log off and ends the program")
    sets = [int(m.group(1)) for s in main[:first_call] if (m := re.match(r"^\w+_SetupNo\s*:=\s*(\d+);$", s))]
    if not sets or sets[-1] != number:
        problems.append(f"{what}: <P>_SetupNo is not set to {number} before its routines")
