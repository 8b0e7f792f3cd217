"""An in-project checker of the RAPID subset :mod:`workbench.export.rapid` emits.

``rapidchecker`` (PyPI) checks syntax and layout only; this checks what it cannot, against the
robot program the modules were written from:

- identifiers (modules, routines, data): letters, digits and ``_``, starting with a letter, at most
  32 characters, no two equal ignoring case, no reserved word or predefined name; strings <= 80;
- robtargets: four aggregates, the quaternion normalised (|sum q^2 - 1| < 1e-5), the position and
  orientation those of the program pose the name points at (``p<kind><row>``), unused external
  axes 9E+09, and the confdata that of the pose's IK joints: cf1, cf4, cf6 = floor(joint / 90 deg)
  from the joints directly, cfx = 4 B + 2 L + N recomputed here from the arm geometry (wrist centre
  behind axis 1, behind the lower arm, axis 5 negative) independently of the planner's function;
- every declared robtarget used by a move and every moved-to target declared; every move with
  ``\\WObj``; every exported program pose present unless it is inside a thinned straight line;
- the scan lines (:mod:`.rapid_rules`): in the order ``main`` calls the routines, each ``trOn``
  followed by its ``trOff`` on the same line, one pair per trigger-on stretch of the exported lines
  (several on a gated line), ``TriggIO`` distances = trigger lag x vScan; lines from a fine start at
  their run-in to their run-out, z0 inside, z1 (or fine) at the end, the line ID set; the
  pose-logging module (``<P>_Log``) and the PERS it shares with the data module;
- module shape: one ``main``, ``MODULE`` / ``ENDMODULE`` pairs, at most 5000 lines per module;
- what a programmer needs to trust it: no ``Stop``; module names ``<P>_Data`` / ``<P>_Prog[n]`` /
  ``<P>_Main`` clashing with no other name; tool and work object declared once, as PERS, in the
  data module and nowhere else; every other declaration LOCAL (LOCAL names unique within their
  module and against every global name); every routine that triggers sets up ``trOn`` and
  ``trOff`` itself before using them; every routine with an ERROR handler that resets the trigger
  output; an event routine (in the data module) that resets it; before every trigger-on a
  ``WaitDI`` on the scanner-ready input with ``\\MaxTime`` and ``\\TimeFlag`` whose time-out
  branch resets the trigger output and ends the program; every move into a fine point, other than
  a scan line's end and the home moves, at most ``fine_speed_mm_s``; ``main`` starting and ending
  with ``MoveAbsJ jHome`` at the program's home joints;
- set-ups (:func:`.rapid_rules.check_setups`; one placement is one set-up): each set-up's moves
  with one work object of their own whose user frame is its placement, only its own robtargets
  (checked against its program: the robtarget row is the program.csv ``seq``, counting on over the
  set-ups), one PERS wobjdata per set-up; with several: before each set-up the robot at home, an
  operator prompt naming the set-up and its placement and ending the program unless confirmed, the
  set-up number set for the pose log, and each set-up's lines, trigger pairs and run-ins checked
  against its own program.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np

from workbench.export.rapid import RESERVED, TARGET_PATTERN
from workbench.export.rapid_rules import check_lines, check_log_module, check_setups, program_line_counts
from workbench.frames import matrix_from_quat_wxyz, rotation_angle_deg
from workbench.robot.opw import opw_forward
from workbench.robot.program import MOVE_SCAN, RobotProgram

__all__ = ["check_rapid", "confdata_from_joints"]

MAX_LINES_PER_MODULE = 5000
_IDENT = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
_DECL = re.compile(r"^\s*(?:LOCAL\s+|TASK\s+)*(CONST|PERS|VAR)\s+(\w+)\s+(\w+)\s*(?::=\s*(.*))?;\s*$")
_MOVE = re.compile(r"^\s*(MoveL|MoveJ|TriggL)\s+(\w+)\s*,(.*);\s*$")
_ABSJ = re.compile(r"^\s*MoveAbsJ\s+(\w+)(?:\\NoEOffs)?\s*,\s*(\w+)\s*,\s*(\w+)\s*,(.*);\s*$")
_MODULE_NAME = re.compile(r"^\w+_(Data|Prog\d*|Main)$")
_SHARED = re.compile(r"^\w+_(LineId|LogOn|SetupNo)$")  # the PERS shared with the pose-logging task
_TRIGGIO = re.compile(r"^TriggIO\s+(trOn|trOff)\s*,\s*(" + r"[-+]?(?:\d+\.?\d*|\.\d+)" + r")\s*(\\Start\s*)?\\DOp:=(\w+)\s*,\s*([01])\s*;$")
#: Largest TCP speed (mm/s) of a move into a fine point (scan line ends and home moves excepted).
FINE_SPEED_MM_S = 100.0
_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


def confdata_from_joints(q: np.ndarray, params) -> tuple[int, int, int, int]:
    """(cf1, cf4, cf6, cfx) of one joint vector (rad), computed from the arm's OPW geometry."""
    q = np.asarray(q, dtype=float)
    cf1, cf4, cf6 = (int(np.floor(np.degrees(q[j]) / 90.0 + 1e-12)) for j in (0, 3, 5))
    T = opw_forward(q, params)
    centre = T[:3, 3] / 1000.0 - params.c4 * T[:3, 2]  # wrist centre, m
    th = q * np.asarray(params.signs) - np.asarray(params.offsets)
    fwd = np.array([np.cos(th[0]), np.sin(th[0]), 0.0])  # the arm plane's forward direction
    behind_axis1 = float(centre @ fwd) < 0.0
    # the lower arm runs from axis 2 to axis 3; "front" is its normal turned forward
    axis2 = params.a1 * fwd + np.array([0.0, 0.0, params.c1])
    up = np.array([0.0, 0.0, 1.0])
    along = np.sin(th[1]) * fwd + np.cos(th[1]) * up
    normal = np.cos(th[1]) * fwd - np.sin(th[1]) * up
    axis3 = axis2 + params.c2 * along
    behind_lower = float((centre - axis3) @ normal) < 0.0
    negative5 = q[4] * params.signs[4] < 0.0
    return cf1, cf4, cf6, 4 * int(behind_axis1) + 2 * int(behind_lower) + int(negative5)


def _strip_comment(line: str) -> str:
    out, quoted = [], False
    for ch in line:
        if ch == '"':
            quoted = not quoted
        if ch == "!" and not quoted:
            break
        out.append(ch)
    return "".join(out)


def _numbers(text: str) -> list[float]:
    return [float(x) for x in re.findall(_NUM, text)]


def check_rapid(
    texts: dict[str, str],
    program: RobotProgram,
    q_home: np.ndarray | None = None,
    fine_speed_mm_s: float = FINE_SPEED_MM_S,
    trigger_lag_ms: float | None = None,
    setups: Sequence | None = None,
) -> list[str]:
    """Problems found in the module texts (by file name) written for ``program``; [] when clean.

    ``q_home`` (6,) rad: the home ``jHome`` must hold (default: the program's ``q_home``);
    ``trigger_lag_ms``: the lag the trigger distances make up for (default: the program's);
    ``setups``: the :class:`~workbench.robot.setups.SetUp` list the modules were written for (two
    or more: ``setups[0].program`` is ``program``; the set-up rules of :func:`.rapid_rules.check_setups`)."""
    runs = setup_runs(program, setups)
    texts = dict(texts)
    log_texts = {f: t for f, t in texts.items() if re.search(r"^MODULE\s+\w+_Log\b", t, flags=re.M)}
    for f in log_texts:
        del texts[f]
    problems: list[str] = []
    names: dict[str, str] = {}  # lower-case global name -> where
    local_names: dict[tuple[str, str], str] = {}  # (module, lower-case name) -> where
    module_of: dict[str, str] = {}  # proc -> module
    speeds: dict[tuple[str, str], float] = {}  # (module, speeddata name) -> v_tcp
    jointtargets: dict[str, str] = {}  # name -> value
    data_modules: list[str] = []
    tool_wobj: list[tuple[str, str, str, str]] = []  # (module, storage, type, where)
    targets: dict[str, tuple[str, str]] = {}  # name -> (file, value)
    procs: dict[str, list[tuple[str, int, str]]] = {}  # name -> statements (file, line no, text)
    used: set[str] = set()
    has_on = has_off = False
    shared: dict[str, str] = {}  # the data module's PERS shared with the logging task: name -> type
    positions: dict[str, np.ndarray] = {}  # robtarget name -> position (mm)
    wobjs: dict[str, str] = {}  # wobjdata name -> value
    setup_of: dict[str, int] = {}  # robtarget name -> the set-up (0-based) whose program row it is

    def name_ok(name: str, where: str, local_to: str | None = None) -> None:
        if not _IDENT.match(name):
            problems.append(f"{where}: {name!r} is not a RAPID identifier")
        if len(name) > 32:
            problems.append(f"{where}: {name!r} is longer than 32 characters ({len(name)})")
        key = name.lower()
        if key in RESERVED:
            problems.append(f"{where}: {name!r} is a reserved word or predefined name")
        clash = names.get(key)
        if local_to is None:
            clash = clash or next((w for (_, n), w in local_names.items() if n == key), None)
        else:
            clash = clash or local_names.get((local_to, key))
        if clash:
            problems.append(f"{where}: {name!r} is declared twice (also {clash}; case-insensitive)")
        if local_to is None:
            names[key] = where
        else:
            local_names[(local_to, key)] = where

    for fname, text in texts.items():
        if "\r" in text:
            problems.append(f"{fname}: has CR line ends (use LF only)")
        lines = text.split("\n")
        if len(lines) > MAX_LINES_PER_MODULE:
            problems.append(f"{fname}: {len(lines)} lines, more than {MAX_LINES_PER_MODULE}")
        module, proc = None, None
        for no, raw in enumerate(lines, start=1):
            for s in re.findall(r'"([^"]*)"', raw):
                if len(s) > 80:
                    problems.append(f"{fname}:{no}: string longer than 80 characters")
            line = _strip_comment(raw).strip()
            if not line:
                continue
            where = f"{fname}:{no}"
            if m := re.match(r"^MODULE\s+(\w+)", line):
                if module is not None:
                    problems.append(f"{where}: MODULE inside MODULE {module}")
                module = m.group(1)
                name_ok(module, where)
                if not _MODULE_NAME.match(module):
                    problems.append(f"{where}: module name {module!r} is not <prefix>_Data, _Prog[n] or _Main")
                elif module.endswith("_Data"):
                    data_modules.append(module)
                continue
            if line == "ENDMODULE":
                if module is None or proc is not None:
                    problems.append(f"{where}: unbalanced ENDMODULE")
                module = None
                continue
            if module is None:
                problems.append(f"{where}: statement outside a module: {line[:40]!r}")
                continue
            if m := re.match(r"^PROC\s+(\w+)\s*\(\s*\)$", line):
                proc = m.group(1)
                name_ok(proc, where)
                procs[proc] = []
                module_of[proc] = module
                continue
            if line == "ENDPROC":
                if proc is None:
                    problems.append(f"{where}: ENDPROC without PROC")
                proc = None
                continue
            if proc is None:
                d = _DECL.match(line)
                if not d:
                    problems.append(f"{where}: not a declaration: {line[:50]!r}")
                    continue
                storage, dtype, name, value = d.groups()
                is_local = line.startswith("LOCAL")
                name_ok(name, where, module if is_local else None)
                if dtype in ("tooldata", "wobjdata"):
                    tool_wobj.append((module, storage, dtype, where))
                    if dtype == "wobjdata":
                        wobjs[name] = value or ""
                elif not is_local and not (storage == "PERS" and _SHARED.match(name) and module.endswith("_Data")):
                    problems.append(f"{where}: {dtype} {name} is not LOCAL (only tool, work object and the "
                                    "PERS shared with the logging task are global)")  # fmt: skip
                elif not is_local:
                    shared[name] = dtype
                if dtype == "robtarget":
                    targets[name] = (where, value or "")
                elif dtype == "speeddata" and value:
                    speeds[(module, name)] = (_numbers(value) or [np.inf])[0]
                elif dtype == "jointtarget":
                    jointtargets[name] = value or ""
                continue
            procs[proc].append((fname, no, line))
            if re.match(r"^Stop\b", line, flags=re.I):
                problems.append(f"{where}: Stop instruction (never stop the program mid-path)")
            if line.startswith("TriggIO"):
                t = _TRIGGIO.match(line)
                if t and t.group(1) == "trOn" and t.group(5) == "1":
                    has_on = True
                elif t and t.group(1) == "trOff" and t.group(5) == "0" and not t.group(3):
                    has_off = True
                else:
                    problems.append(f"{where}: unexpected TriggIO set-up {line!r}")
            if (aj := _ABSJ.match(line)) and "\\WObj:=" not in aj.group(4):
                problems.append(f"{where}: MoveAbsJ {aj.group(1)} without \\WObj")
            if mv := _MOVE.match(line):
                instr, tname, rest = mv.groups()
                used.add(tname)
                if "\\WObj:=" not in rest:
                    problems.append(f"{where}: {instr} {tname} without \\WObj")
                fields = [f.strip() for f in rest.split(",")]
                if instr != "TriggL" and len(fields) >= 2 and fields[1] == "fine":
                    v = speeds.get((module, fields[0].split("\\")[0].strip()))
                    if v is None:
                        problems.append(f"{where}: {instr} {tname} speed {fields[0]!r} is not a speeddata of its module")
                    elif v > fine_speed_mm_s + 1e-9:
                        problems.append(
                            f"{where}: {instr} {tname} approaches a fine point at {v:g} mm/s (> {fine_speed_mm_s:g})"
                        )
        if module is not None:
            problems.append(f"{fname}: MODULE {module} has no ENDMODULE")

    # ---- robtargets against the program
    pos_tol, ang_tol = 1e-3, 1e-4
    for name, (where, value) in targets.items():
        m = TARGET_PATTERN.match(name)
        groups = re.findall(r"\[([^\[\]]*)\]", value)
        if len(groups) != 4:
            problems.append(f"{where}: robtarget {name} does not have [pos],[orient],[confdata],[extax]")
            continue
        p, q, c, e = (_numbers(g) for g in groups)
        if len(p) != 3 or len(q) != 4 or len(c) != 4 or len(e) != 6:
            problems.append(f"{where}: robtarget {name} has the wrong number of values")
            continue
        if abs(sum(v * v for v in q) - 1.0) >= 1e-5:
            problems.append(f"{where}: robtarget {name} quaternion is not normalised (|q|^2 = {sum(v * v for v in q):.7f})")
        if any(abs(v - 9e9) > 1.0 for v in e):
            problems.append(f"{where}: robtarget {name} external axes are not 9E+09")
        if any(v != int(v) for v in c):
            problems.append(f"{where}: robtarget {name} confdata is not integer")
        if not m:
            problems.append(f"{where}: robtarget {name} is not named p<kind><row>")
            continue
        seq = int(m.group(2))
        k = next((k for k, (p, row0) in enumerate(runs) if row0 <= seq < row0 + len(p)), None)
        if k is None:
            problems.append(f"{where}: robtarget {name} points at row {seq}, beyond the program")
            continue
        prog, i = runs[k][0], seq - runs[k][1]
        setup_of[name] = k
        if not prog.exported[i]:
            problems.append(f"{where}: robtarget {name} is a pose the robot stage did not export")
        T = prog.T_part_scanner[i]
        positions[name] = np.array(p)
        if np.linalg.norm(np.array(p) - T[:3, 3]) > pos_tol:
            problems.append(f"{where}: robtarget {name} position differs from program row {i}")
        if float(rotation_angle_deg(matrix_from_quat_wxyz(np.array(q)), T[:3, :3])) > ang_tol:
            problems.append(f"{where}: robtarget {name} orientation differs from program row {i}")
        if prog.opw is None:
            problems.append(f"{where}: robtarget {name}: no OPW parameters to check confdata against")
        elif np.all(np.isfinite(prog.q[i])):
            want = confdata_from_joints(prog.q[i], prog.opw)
            if tuple(int(v) for v in c) != want:
                problems.append(f"{where}: robtarget {name} confdata {tuple(int(v) for v in c)} != {want} from the joints")
        else:
            problems.append(f"{where}: robtarget {name} has no IK joints")
    for name in sorted(set(targets) - used):
        problems.append(f"{targets[name][0]}: robtarget {name} is declared but never used")
    for name in sorted(used - set(targets)):
        problems.append(f"robtarget {name} is moved to but not declared")

    # ---- exported poses all present, except inside thinned scan lines
    present = {int(TARGET_PATTERN.match(n).group(2)) for n in targets if TARGET_PATTERN.match(n)}
    for prog, row0 in runs:
        exp = np.flatnonzero(prog.exported)
        for k, i in enumerate(exp):
            inside = prog.move[i] == MOVE_SCAN and k + 1 < len(exp) and prog.move[exp[k + 1]] == MOVE_SCAN
            if not inside and int(i) + row0 not in present:
                problems.append(f"exported program row {int(i) + row0} "
                                f"({'line end' if prog.move[i] == MOVE_SCAN else 'move'}) has no robtarget")  # fmt: skip

    # ---- trigger pairing in call order
    if "main" not in procs:
        problems.append("no PROC main()")
        return problems
    triggers_used = any(re.search(r"\btrO(n|ff)\b", s) and not s.startswith("TriggIO") for st in procs.values() for _, _, s in st)
    if triggers_used and not (has_on and has_off):
        problems.append("TriggIO set-up of trOn (\\Start, 1) and trOff (0) missing")
    order = []
    for _, _no, line in procs["main"]:
        m = re.match(r"^(\w+)\s*;$", line)
        if m and m.group(1) in procs:
            order.append(m.group(1))
    lag = float(getattr(program, "trigger_lag_ms", 0.0) if trigger_lag_ms is None else trigger_lag_ms)
    lag_mm = float(program.scan_speed_mm_s) * lag / 1000.0
    main_statements = [s for _, _, s in procs["main"]]
    segments = check_setups(main_statements, procs, wobjs, runs, setup_of, problems)
    if len(segments) != len(runs):  # said so; the line rules need each set-up's routines
        segments = [order] if len(runs) == 1 else []
    first_id = 0
    for k, ((prog, row0), seg) in enumerate(zip(runs, segments, strict=False) if segments else ()):
        what = f"set-up {k + 1}'s" if len(runs) > 1 else "the"
        pairs, lines_seen = check_lines(procs, seg, positions, lag_mm, prog, problems, row0=row0, first_id=first_id)
        first_id += lines_seen
        want_pairs, want_lines = program_line_counts(prog)
        if pairs != want_pairs:
            problems.append(f"{pairs} trigger on/off pairs for {want_pairs} trigger-on stretches of {what} exported scan lines")
        if lines_seen != want_lines:
            problems.append(f"{lines_seen} scan lines in the modules for {want_lines} exported scan lines of {what} program")
    signals = {m.group(1) for st in procs.values() for _, _, s in st if (m := re.search(r"\\DOp:=(\w+)", s))}
    signals |= {m.group(1) for _, _, s in procs.get("main", []) if (m := re.match(r"^SetDO\s+(\w+)\s*,\s*0\s*;$", s))}
    event = {
        name
        for name, st in procs.items()
        if module_of.get(name) in data_modules and any(re.match(rf"^SetDO\s+{s}\s*,\s*0\s*;$", x) for _, _, x in st for s in signals)
    }
    missing = set(procs) - set(order) - {"main"} - event
    if missing:
        problems.append(f"routines never called from main: {', '.join(sorted(missing))}")
    problems += _check_trust(procs, data_modules, tool_wobj, signals, event, jointtargets, program, q_home, len(runs))
    problems += check_log_module(log_texts, shared, signals, procs, setups=len(runs) > 1)
    return problems


def setup_runs(program: RobotProgram, setups: Sequence | None) -> list[tuple[RobotProgram, int]]:
    """(program, program.csv seq of its first row) per set-up: ``[(program, 0)]`` for one placement."""
    if not setups or len(setups) < 2:
        return [(program, 0)]
    starts = np.cumsum([0] + [len(s.program) for s in setups])
    return [(s.program, int(r)) for s, r in zip(setups, starts[:-1], strict=True)]


def _check_trust(procs, data_modules, tool_wobj, signals, event, jointtargets, program, q_home, n_setups) -> list[str]:
    """The checks of what makes a program safe to run (see the module docstring)."""
    problems: list[str] = []
    if len(data_modules) != 1:
        problems.append(f"{len(data_modules)} data modules (<prefix>_Data); expected exactly one")
    kinds = sorted(dtype for _, _, dtype, _ in tool_wobj)
    if kinds != ["tooldata"] + ["wobjdata"] * n_setups:
        expected = "expected once each" if n_setups == 1 else f"expected the tool once and a work object per set-up ({n_setups})"
        problems.append(f"tool and work object declared {len(tool_wobj)} times ({', '.join(kinds) or 'none'}); {expected}")
    for module, storage, dtype, where in tool_wobj:
        if module not in data_modules or storage != "PERS":
            problems.append(f"{where}: {dtype} must be PERS in the data module, so reloading the program keeps it")
    if not event:
        problems.append("no event routine in the data module that switches the trigger output off")
    for name, statements in procs.items():
        lines = [s for _, _, s in statements]
        where = f"{statements[0][0]}:{statements[0][1]}" if statements else f"PROC {name}"
        if name not in event:
            try:
                handler = lines[lines.index("ERROR") + 1 :]
            except ValueError:
                handler = None
            if handler is None or not any(re.match(rf"^SetDO\s+{s}\s*,\s*0\s*;$", x) for x in handler for s in signals):
                problems.append(f"PROC {name}: no ERROR handler that resets the trigger output")
        for trig in ("trOn", "trOff"):
            uses = [k for k, s in enumerate(lines) if s.startswith("TriggL") and re.search(rf"(,\s*|\\T\d:=){trig}\b", s)]
            if uses and not any(s.startswith(f"TriggIO {trig},") for s in lines[: uses[0]]):
                problems.append(f"{where}: PROC {name} uses {trig} before setting it up (TriggIO) itself")
        for k, s in enumerate(lines):
            if not (re.search(r",\s*trOn\b", s) or re.match(r"^SetDO\s+\w+\s*,\s*1\s*;$", s)):
                continue
            wait = next((j for j in range(k - 1, -1, -1) if lines[j].startswith("WaitDI")
                         or (lines[j].startswith(("MoveL", "MoveJ", "TriggL")) and ", vScan," not in lines[j])), None)  # fmt: skip
            m = re.match(r"^WaitDI\s+\w+\s*,\s*1\s*\\MaxTime:=\S+\s*\\TimeFlag:=(\w+)\s*;$", lines[wait]) if wait is not None else None
            if not m:
                problems.append(f"PROC {name}: a scan line starts without a scanner-ready WaitDI with a time-out")
                continue
            block = lines[wait + 1 : k]
            block = block[: block.index("ENDIF") + 1] if "ENDIF" in block else block
            ok = bool(block) and block[0] == f"IF {m.group(1)} THEN" and "ENDIF" in block
            body = block[1 : block.index("ENDIF")] if ok else []
            if not (ok and any(re.match(r"^SetDO\s+\w+\s*,\s*0\s*;$", x) for x in body) and body[-1] in ("EXIT;", "RAISE;")):
                problems.append(f"PROC {name}: the scanner-ready time-out does not reset the trigger and end the program")
    # main: home first and last
    main = [s for _, _, s in procs.get("main", [])]
    motions = [s for s in main if re.match(r"^(MoveAbsJ|MoveL|MoveJ|TriggL)\b", s) or (re.match(r"^(\w+)\s*;$", s) and s[:-1] in procs)]
    home = [_ABSJ.match(s) for s in motions[:1] + motions[-1:]]
    if len(motions) < 2 or not all(home) or {h.group(1) for h in home} != {"jHome"}:
        problems.append("main does not start and end with MoveAbsJ jHome")
    q_home = getattr(program, "q_home", None) if q_home is None else q_home
    if "jHome" not in jointtargets:
        problems.append("no jointtarget jHome declared")
    elif q_home is not None:
        vals = _numbers(jointtargets["jHome"])
        if len(vals) != 12 or np.max(np.abs(np.array(vals[:6]) - np.degrees(q_home))) > 1e-3:
            problems.append(f"jHome {vals[:6]} is not the program's home {np.round(np.degrees(q_home), 4).tolist()} deg")
    return problems
