"""ABB RAPID modules from a robot program: ``program_data.mod``, ``program_log.mod`` and
``program.mod`` (or ``program_1.mod`` ... and ``program_main.mod``).

What is emitted (facts from docs/rapid.md; nothing was run on a real controller, so the program is
kept conservative):

- A data module (``program_data.mod``, MODULE ``<P>_Data``) with the only task-global data: PERS
  ``tooldata`` tScanner (T_flange_scanner; the load is a placeholder to set on the controller),
  PERS ``wobjdata`` wobjPart (user frame = the placement T_base_part, so robtargets are the
  program.csv poses in part coordinates), the PERS line ID ``<P>_LineId`` and log switch
  ``<P>_LogOn`` shared with the logging task, and the event routine ``<P>_TrigOff`` that switches
  the trigger output off. Load it once and calibrate tool and work object on the pendant.
- Program modules (MODULE ``<P>_Prog``; split: ``<P>_Prog1`` ... and ``<P>_Main``) whose data is
  all LOCAL: one ``robtarget`` per kept pose (confdata from the IK joints, external axes 9E+09,
  names ``p<kind><row>``: A approach, S scan, R retract, T transit, D detour, I run-in, O run-out;
  row = the program.csv ``seq``), the speeds, the trigger data and the home ``jointtarget`` jHome.
- A pose-logging module (``program_log.mod``, :mod:`.rapid_log`) for a background task.
- ``main``: log on, ``MoveAbsJ jHome`` first and last, the scan routines in between, log off.
- Moves: ``MoveJ`` to approach, transit and detour poses (z10, detours z5), ``MoveL`` for the
  plan's linear moves, every move with ``\\WObj:=wobjPart``. Fine points only where the robot must
  stop: each line's start (the scanner-ready ``WaitDI``), reached at vApproach, and home.
- Each scan line (wiring: the scanner in gate mode on its own clock, the trigger output its gate):
  the robot stops at the line's run-in (fine), waits for the scanner-ready input (``WaitDI`` with a
  time-out: the trigger output is reset, the reason logged, ``EXIT``), sets ``<P>_LineId``, then
  runs at vScan (step x rate) through z0 to the run-out, and flies out of it (z1). The run-in and
  run-out (:mod:`workbench.robot.runin`) cover the speed ramp, so the TCP is at vScan over the
  whole part. The trigger switches at the first and the last trigger-on pose of each stretch
  (several on a line gated over gaps, ``plan.path.trigger``): ``TriggIO`` ``lag x vScan`` before
  the end of the ``TriggL`` segment reaching that pose, so a scanner that sees the gate ``lag``
  late sees it change there (the lag: the cell's ``scanner.trigger_lag_ms`` or
  ``--trigger-lag-ms``; a distance longer than its segment is cut to it and counted in the header).
- Every routine has an ERROR handler that resets the trigger output and passes the error on; the
  event routine covers a stop (register it for STOP, QSTOP and RESET).
- Thinning: a scan line's poses lie on one straight segment at constant orientation; only its end
  points and trigger switch points become robtargets (a line that is not straight within 0.001 mm /
  0.0001 deg keeps the poses where it bends).
- ``ConfJ \\On`` / ``ConfL \\On``, ``SingArea \\Off``.
- Poses the robot stage could not reach collision-free are left out (listed in the header). A
  program that still holds a move predicted to collide is refused (:class:`RapidRefusedError`);
  no ``Stop`` is ever written.
- Programs with more than ``max_targets_per_module`` robtargets are split into modules of at most
  that many targets, called in order from ``main``.

Layout for ``rapidchecker``: 2-space indentation, upper-case keywords, LF line ends, no trailing
spaces, a final newline.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from workbench.export.rapid_log import log_module
from workbench.export.report import rapid_supported
from workbench.frames import quat_wxyz_from_matrix, rotation_angle_deg
from workbench.plan.path import KINDS
from workbench.plan.pipeline import Plan
from workbench.robot.errors import RobotError
from workbench.robot.program import MOVE_LINEAR, MOVE_SCAN, RobotProgram

__all__ = [
    "DEFAULT_MAX_TARGETS",
    "RapidRefusedError",
    "RapidUnsupportedError",
    "TARGET_PATTERN",
    "rapid_comment",
    "rapid_comment_lines",
    "rapid_identifier",
    "rapid_modules",
    "thin_line",
]

#: Default split size: robtargets per module (one post processor splits every 5000 lines).
DEFAULT_MAX_TARGETS = 1000
#: Robtarget names: kind letter and the program row (program.csv seq).
TARGET_PATTERN = re.compile(r"^p([ASRTDIO])(\d+)$")
_KIND_LETTER = {"approach": "A", "scan": "S", "retract": "R", "transit": "T"}

#: RAPID reserved words and predefined data names a generated identifier must never take.
RESERVED = frozenset(
    w.lower()
    for w in (
        "ALIAS AND BACKWARD CASE CONNECT CONST DEFAULT DIV DO ELSE ELSEIF ENDFOR ENDFUNC ENDIF "
        "ENDMODULE ENDPROC ENDRECORD ENDTEST ENDTRAP ENDWHILE ERROR EXIT FALSE FOR FROM FUNC GOTO IF "
        "INOUT LOCAL MOD MODULE NOSTEPIN NOT NOVIEW OR PERS PROC RAISE READONLY RECORD RETRY RETURN "
        "STEP SYSMODULE TEST THEN TO TRAP TRUE TRYNEXT UNDO VAR VIEWONLY WHILE WITH XOR TASK "
        "tool0 wobj0 load0 fine vmax vrot vlin v5 v10 v20 v30 v40 v50 v60 v80 v100 v150 v200 v300 "
        "v400 v500 v600 v800 v1000 v1500 v2000 v2500 v3000 v4000 v5000 v6000 v7000 z0 z1 z5 z10 z15 "
        "z20 z30 z40 z50 z60 z80 z100 z150 z200 robtarget jointtarget tooldata wobjdata speeddata "
        "zonedata triggdata confdata loaddata pose orient pos num bool string signaldo"
    ).split()
)


class RapidUnsupportedError(RobotError):
    """RAPID export asked for a robot it is not for (not ABB, or no confdata)."""


class RapidRefusedError(RobotError):
    """The robot program holds a move predicted to collide (or no home): no RAPID is written."""


#: Module name suffixes (after ``<P>_``): no generated data or routine name has this form.
MODULE_SUFFIXES = ("Data", "Prog", "Main")


def rapid_identifier(text: str, max_len: int = 32, fallback: str = "Scan") -> str:
    """A RAPID identifier from free text: letters, digits and ``_``, starting with a letter, at most
    ``max_len`` characters, never a reserved word or predefined name (a ``_1`` suffix then)."""
    s = re.sub(r"[^A-Za-z0-9_]+", "_", str(text)).strip("_")
    s = re.sub(r"_+", "_", s)
    if not s or not s[0].isalpha():
        s = (fallback + "_" + s).strip("_") if s else fallback
    s = s[:max_len].rstrip("_") or fallback[:max_len]
    if s.lower() in RESERVED or s.lower() == "main":
        s = (s[: max_len - 2] + "_1").lstrip("_")
    return s


def rapid_comment(text: str, max_len: int = 100) -> str:
    """Text safe inside a ``!`` comment: printable ASCII, one line, at most ``max_len`` characters."""
    s = "".join(c if 32 <= ord(c) < 127 else "?" for c in str(text).replace("\n", " ").replace("\r", " "))
    s = s.rstrip()
    return s if len(s) <= max_len else s[: max_len - 3] + "..."


def rapid_comment_lines(text: str, width: int = 96, indent: str = "!   ") -> list[str]:
    """Free text as ``!`` comment lines of at most ``width`` characters (wrapped, not cut)."""
    import textwrap

    clean = rapid_comment(text, max_len=10_000)
    return [indent + w for w in textwrap.wrap(clean, width=width - len(indent), subsequent_indent="  ")] or [indent]


def _n(v: float, digits: int) -> str:
    """A number without exponent, trailing zeros or a negative zero."""
    s = f"{float(v):.{digits}f}"
    if "." in s:
        s = s.rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def _quat(R: np.ndarray) -> np.ndarray:
    q = quat_wxyz_from_matrix(np.asarray(R, dtype=float))
    return q / np.linalg.norm(q)


def _pose_text(T: np.ndarray) -> str:
    p = T[:3, 3]
    q = _quat(T[:3, :3])
    return f"[[{','.join(_n(v, 4) for v in p)}],[{','.join(_n(v, 9) for v in q)}]]"


def thin_line(T: np.ndarray, tol_mm: float = 1e-3, tol_deg: float = 1e-4) -> list[int]:
    """Indices of the poses (n, 4, 4) of one scan line to keep: its end points, plus every pose
    needed so that the straight segments between kept poses (at constant orientation) pass every
    dropped pose within ``tol_mm`` and ``tol_deg`` (Douglas-Peucker)."""
    n = len(T)
    if n <= 2:
        return list(range(n))
    P = T[:, :3, 3]
    keep = {0, n - 1}
    stack = [(0, n - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        inner = np.arange(a + 1, b)
        d = P[b] - P[a]
        L2 = float(d @ d)
        s = np.clip(((P[inner] - P[a]) @ d) / L2, 0.0, 1.0) if L2 > 0 else np.zeros(len(inner))
        dev = np.linalg.norm(P[inner] - (P[a] + s[:, None] * d), axis=1) / tol_mm
        if rotation_angle_deg(T[a, :3, :3], T[b, :3, :3]) > tol_deg:
            dev = np.full(len(inner), np.inf)  # orientation changes: keep splitting
        else:
            dev = np.maximum(dev, rotation_angle_deg(T[inner, :3, :3], T[a, :3, :3]) / tol_deg)
        k = int(np.argmax(dev))
        if dev[k] > 1.0:
            m = int(inner[k])
            keep.add(m)
            stack += [(a, m), (m, b)]
    return sorted(keep)


def _on_intervals(trigger: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index of every run of True in ``trigger`` (n,); a run of one pose is widened to
    the next pose (the trigger needs a stretch to be on over), when there is one."""
    on = np.flatnonzero(trigger)
    if not len(on):
        return []
    cut = np.flatnonzero(np.diff(on) > 1)
    starts, ends = on[np.r_[0, cut + 1]], on[np.r_[cut, len(on) - 1]]
    return [(int(a), int(b) + (b == a and b + 1 < len(trigger))) for a, b in zip(starts, ends, strict=True)]


def _scan_line(program: RobotProgram, run: list[int], target, instr: str, wo: str, label: str, *, line_id: int,
               line_var: str, sig: str, ready: str, ready_timeout_s: float, lag_mm: float,
               rate_hz: float) -> tuple[list[str], list[int], tuple[int, int]]:  # fmt: skip
    """Statements of one scan line (program rows ``run``: run-in, scan poses, run-out), its kept
    targets and (trigger on/off pairs, trigger distances shortened to their segment).

    The robot stops at the line's first target (fine: the scanner-ready WaitDI follows), sets the
    line ID, then runs every segment at vScan through z0 (the targets lie on the line), and flies
    out of the last one (z1). The trigger switches at the first
    and the last pose of every run of trigger-on poses (several runs on a line gated over gaps):
    ``TriggIO`` ``lag_mm`` before the end of the segment that reaches that pose, so that a scanner
    ``lag`` late sees the gate change there (a switch at the line's start: at the start point)."""
    T = program.T_part_scanner
    R = np.asarray(run)
    trig = np.asarray(program.trigger)[R] == 1
    intervals = _on_intervals(trig)
    keep = set(thin_line(T[R])) | {j for ab in intervals for j in ab}
    keep_l = sorted(keep)
    on_at = {a for a, _ in intervals}
    off_at = {b for _, b in intervals}
    lines = [
        rapid_comment(f"! {label}, {len(keep_l)} targets, {len(intervals)} on/off"),
        f"{instr} {target(int(R[keep_l[0]]))}, vApproach, fine, {wo};",
        f"WaitDI {ready}, 1 \\MaxTime:={_n(ready_timeout_s, 3)} \\TimeFlag:=bNotReady;",
        "IF bNotReady THEN",
        f"  SetDO {sig}, 0;",
        f'  ErrWrite "Scanner not ready", "{ready} still 0 after {_n(ready_timeout_s, 3)} s at a line start";',
        '  TPWrite "Scanner not ready: the program ends here; restart from main";',
        "  EXIT;",
        "ENDIF",
        f"{line_var} := {line_id};",
    ]
    if len(keep_l) == 1:
        if intervals:
            lines += [f"SetDO {sig}, 1;", f"WaitTime {_n(1.0 / rate_hz, 4)};", f"SetDO {sig}, 0;"]
        return lines, [int(R[j]) for j in keep_l], (len(intervals), 0)
    clamped = 0
    for a, b in zip(keep_l[:-1], keep_l[1:], strict=True):
        seg = float(np.linalg.norm(T[R[b], :3, 3] - T[R[a], :3, 3]))
        d = min(lag_mm, seg)
        events = []
        if a == 0 and 0 in on_at:
            lines.append(f"TriggIO trOn, 0 \\Start \\DOp:={sig}, 1;")
            events.append("trOn")
        elif b in on_at:
            lines.append(f"TriggIO trOn, {_n(d, 3)} \\DOp:={sig}, 1;")
            events.append("trOn")
        if b in off_at:
            lines.append(f"TriggIO trOff, {_n(d, 3)} \\DOp:={sig}, 0;")
            events.append("trOff")
        clamped += int(bool(events) and d < lag_mm)
        zone = "z1" if b == keep_l[-1] else "z0"  # out of the line flying, also into main's MoveAbsJ jHome
        tg = target(int(R[b]))
        if events:
            trig_args = events[0] + "".join(f" \\T{n + 2}:={e}" for n, e in enumerate(events[1:]))
            lines.append(f"TriggL {tg}, vScan, {trig_args}, {zone}, {wo};")
        else:
            lines.append(f"MoveL {tg}, vScan, {zone}, {wo};")
    return lines, [int(R[j]) for j in keep_l], (len(intervals), clamped)


@dataclass
class _Group:
    """Statements that must stay together (one scan line, or one move) and the targets they use."""

    lines: list[str]
    targets: list[int]
    layer: int


def rapid_modules(
    plan: Plan,
    program: RobotProgram,
    module_name: str = "ScanProgram",
    max_targets_per_module: int = DEFAULT_MAX_TARGETS,
    *,
    do_signal: str = "doScanTrigger",
    ready_signal: str = "diScanReady",
    ready_timeout_s: float = 5.0,
    tool_name: str = "tScanner",
    wobj_name: str = "wobjPart",
    tool_mass_kg: float = 1.0,
    approach_speed_mm_s: float = 100.0,
    q_home: np.ndarray | None = None,
    trigger_lag_ms: float | None = None,
    motion_task: str = "T_ROB1",
) -> dict[str, str]:
    """The RAPID module texts, by file name: ``program_data.mod`` and ``program.mod`` or, when the
    program has more than ``max_targets_per_module`` robtargets, ``program_1.mod`` ... plus
    ``program_main.mod``.

    ``q_home`` (6,) rad is the home of ``MoveAbsJ jHome`` (default: the program's ``q_home``).
    ``trigger_lag_ms``: the scanner's trigger lag the trigger distances make up for (default: the
    program's, from the cell's ``scanner.trigger_lag_ms``); ``motion_task``: the RAPID task that runs
    the program, read by the pose-logging task (``program_log.mod``).
    Raises :class:`RapidUnsupportedError` for robots that are not ABB or have no confdata
    (check :func:`workbench.robot.program.rapid_supported` first and export CSV only then), and
    :class:`RapidRefusedError` for a program without a home or with a move predicted to collide.
    """
    ok, why = rapid_supported(program)
    if not ok:
        raise RapidUnsupportedError(why)
    if max_targets_per_module < 2:
        raise RobotError(f"max_targets_per_module must be >= 2, got {max_targets_per_module}")
    q_home = getattr(program, "q_home", None) if q_home is None else q_home
    if q_home is None or np.shape(q_home) != (6,) or not np.all(np.isfinite(q_home)):
        raise RapidRefusedError("the robot program has no home position (robot.home in the cell file): no RAPID")
    colliding = np.flatnonzero(np.asarray(program.exported) & np.asarray(program.motion_collision))
    if len(colliding):
        pairs = sorted({"-".join(p) for i in colliding for p in program.collision_pairs[i]})
        raise RapidRefusedError(
            f"{len(colliding)} move(s) of the program are predicted to collide (rows "
            f"{', '.join(str(int(i)) for i in colliding[:5])}{' ...' if len(colliding) > 5 else ''}; "
            f"{', '.join(pairs[:3]) or 'unknown pair'}): no RAPID written; move the part or try "
            "--placement auto"
        )
    trigger_lag_ms = float(getattr(program, "trigger_lag_ms", 0.0) if trigger_lag_ms is None else trigger_lag_ms)
    if not (np.isfinite(trigger_lag_ms) and 0.0 <= trigger_lag_ms <= 500.0):
        raise RobotError(f"trigger lag must be within 0..500 ms, got {trigger_lag_ms:g}")
    if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]{0,31}", motion_task):
        raise RobotError(f"motion task name {motion_task!r} is not a RAPID task name (letters, digits, _)")
    prefix = "Wb" + rapid_identifier(module_name, max_len=20, fallback="Scan")
    sig = rapid_identifier(do_signal, fallback="doScanTrigger")
    ready = rapid_identifier(ready_signal, fallback="diScanReady")
    tool = rapid_identifier(tool_name, fallback="tScanner")
    wobj = rapid_identifier(wobj_name, fallback="wobjPart")
    layers = plan.layers.layers

    # ------------------------------------------------------------ the statement groups
    T, cf = program.T_part_scanner, program.confdata
    exp = np.flatnonzero(program.exported)
    names: dict[int, str] = {}

    def target(i: int) -> str:
        if i not in names:
            if program.run[i]:
                letter = "I" if program.run[i] < 0 else "O"
            else:
                letter = "D" if program.path_index[i] < 0 else _KIND_LETTER[KINDS[int(program.kind[i])]]
            names[i] = f"p{letter}{i}"
        return names[i]

    wo = f"{tool} \\WObj:={wobj}"
    groups: list[_Group] = []
    k = 0
    n_lines = clamped = 0
    line_var, log_var = f"{prefix}_LineId", f"{prefix}_LogOn"
    lag_mm = float(program.scan_speed_mm_s) * float(trigger_lag_ms) / 1000.0

    def line_label(i: int, run: list[int]) -> str:
        L = layers[int(program.layer[i])]
        scan_rows = [j for j in run if not program.run[j]]
        length = float(np.linalg.norm(T[scan_rows[-1], :3, 3] - T[scan_rows[0], :3, 3])) if scan_rows else 0.0
        r_in = float(np.linalg.norm(T[run[0], :3, 3] - T[scan_rows[0], :3, 3])) if program.run[run[0]] < 0 else 0.0
        r_out = float(np.linalg.norm(T[run[-1], :3, 3] - T[scan_rows[-1], :3, 3])) if program.run[run[-1]] > 0 else 0.0
        return (f"R{L.region} L{L.index} line {int(program.line[i])} (ID {n_lines}): {len(scan_rows)} poses, "
                f"{length:.1f} mm, run-in/out {r_in:.1f}/{r_out:.1f} mm")  # fmt: skip

    while k < len(exp):
        i = int(exp[k])
        # a scan line: this pose and the following poses reached along the line
        run = [i]
        while k + len(run) < len(exp) and program.move[int(exp[k + len(run)])] == MOVE_SCAN:
            run.append(int(exp[k + len(run)]))
        instr = "MoveL" if program.move[i] == MOVE_LINEAR else "MoveJ"
        if program.kind[i] == KINDS.index("scan"):
            lines, keep, n_pairs = _scan_line(
                program, run, target, instr, wo, line_label(i, run), line_id=n_lines, line_var=line_var, sig=sig,
                ready=ready, ready_timeout_s=ready_timeout_s, lag_mm=lag_mm, rate_hz=plan.params.rate_hz,
            )  # fmt: skip
            n_lines += 1
            clamped += n_pairs[1]
            groups.append(_Group(lines, keep, int(program.layer[i])))
            k += len(run)
            continue
        # small zones: the collision check assumed the waypoints themselves, a zone cuts the corner
        zone = "z5" if program.path_index[i] < 0 and not program.run[i] else "z10"
        speed = "vTransit"  # the last one flies too: MoveAbsJ jHome (fine) follows
        groups.append(_Group([f"{instr} {target(i)}, {speed}, {zone}, {wo};"], [i], int(program.layer[i])))
        k += 1

    # ------------------------------------------------------------ routines (one per layer run, split when large)
    routines: list[tuple[str, list[_Group]]] = []
    used_names: set[str] = {"main"}

    def unique(name: str) -> str:
        s, j = name, 2
        while s.lower() in used_names or s.lower() in RESERVED:
            s = f"{name[: 32 - len(str(j)) - 1]}_{j}"
            j += 1
        used_names.add(s.lower())
        return s

    g = 0
    while g < len(groups):
        layer = groups[g].layer
        L = layers[layer]
        chunk: list[_Group] = []
        count = 0
        part = 1
        while g < len(groups) and groups[g].layer == layer:
            n_t = len(groups[g].targets)
            if chunk and count + n_t > max_targets_per_module:
                routines.append((unique(f"Scan_R{L.region}_L{L.index}_{part}"), chunk))
                chunk, count, part = [], 0, part + 1
            chunk.append(groups[g])
            count += n_t
            g += 1
        suffix = f"_{part}" if part > 1 else ""
        routines.append((unique(f"Scan_R{L.region}_L{L.index}{suffix}"), chunk))

    # ------------------------------------------------------------ texts
    n_targets = sum(len(gr.targets) for _, grs in routines for gr in grs)
    split = n_targets > max_targets_per_module
    data_module, main_module = f"{prefix}_Data", f"{prefix}_Prog" if not split else f"{prefix}_Main"

    def robtarget(i: int) -> str:
        c = ",".join(str(int(v)) for v in cf[i])
        eax = ",".join(["9E+09"] * 6)
        return f"  LOCAL CONST robtarget {target(i)} := {_pose_text(T[i])[:-1]},[{c}],[{eax}]];"

    Tt = program.T_flange_scanner
    cog = program.T_flange_housing[:3, 3]  # the housing centre, seen from tool0
    tooldata = (
        f"  PERS tooldata {tool} := [TRUE,{_pose_text(Tt)},"
        f"[{_n(tool_mass_kg, 3)},[{','.join(_n(v, 1) for v in cog)}],[1,0,0,0],0,0,0]];"
    )
    wobjdata = f'  PERS wobjdata {wobj} := [FALSE,TRUE,"",{_pose_text(program.T_base_part)},[[0,0,0],[1,0,0,0]]];'
    v_approach = min(float(approach_speed_mm_s), float(program.transit_speed_mm_s))
    local_data = [
        f"  LOCAL CONST speeddata vScan := [{_n(program.scan_speed_mm_s, 3)},500,5000,1000];",
        f"  LOCAL CONST speeddata vTransit := [{_n(program.transit_speed_mm_s, 3)},500,5000,1000];",
        f"  LOCAL CONST speeddata vApproach := [{_n(v_approach, 3)},500,5000,1000];",
        "  LOCAL VAR triggdata trOn;",
        "  LOCAL VAR triggdata trOff;",
        "  LOCAL VAR bool bNotReady := FALSE;",
    ]
    eax = ",".join(["9E+09"] * 6)
    home_deg = np.degrees(np.asarray(q_home, dtype=float))
    jhome = f"  LOCAL CONST jointtarget jHome := [[{','.join(_n(v, 4) for v in home_deg)}],[{eax}]];"

    omitted = [line for t in program.unreachable for line in rapid_comment_lines(t)]
    c = program.counts
    header = [
        rapid_comment(f"! Laser scan program for {program.robot_name}, part {program.part_name!r}, by workbench."),
        "! Units mm and degrees. Robtargets are the scanner TCP (tooldata "
        f"{tool}) in the part frame (wobjdata {wobj}).",
        f"! Tool and work object are in module {data_module} (program_data.mod): load it once, calibrate",
        "! them on the pendant; reloading the program modules leaves them as they are.",
        f"! Needs the digital output {sig} (scanner trigger) and input {ready} (scanner ready).",
        f"! Register {data_module}'s routine {prefix}_TrigOff as event routine for STOP, QSTOP and RESET",
        f"! (system parameters, Controller, Event Routine): it switches {sig} off when the program stops.",
        f"! main starts and ends with MoveAbsJ jHome (home joints {', '.join(_n(v, 1) for v in home_deg)} deg).",
        "! A restart from main first moves to jHome by a joint move: jog clear of the part before.",
        f"! Each scan line waits up to {_n(ready_timeout_s, 3)} s at its start for {ready}; on time-out",
        f"! {sig} is reset, the event log says why and the program ends (EXIT) at the line start.",
        "! Scan lines are straight at constant orientation: each keeps only its end points (and the",
        "! trigger switch points); the controller's linear interpolation moves the TCP along exactly",
        f"! the line the planned poses sample, at vScan = step x rate ({_n(program.scan_speed_mm_s, 3)} mm/s at 100 %",
        "! override; a lower override scales it and the profile spacing, step x override).",
        f"! Each line runs from a run-in (pI, planned {_n(getattr(program, 'run_in_mm', 0.0), 1)} mm before its first scan",
        "! pose) to a run-out (pO, as far after the last): the speed ramp from rest plus a margin",
        "! at the path acceleration the planner assumed, so the TCP is at vScan over the whole part.",
        "! Wiring: the scanner runs in gate mode on its own clock; {sig} is its gate input. TriggIO".replace("{sig}", sig),
        f"! switches {sig} on at the first and off at the last trigger-on pose of each stretch (lines",
        f"! gated over gaps have several), {_n(lag_mm, 3)} mm before it (the scanner's trigger lag",
        f"! {_n(trigger_lag_ms, 3)} ms x vScan), so the gate changes there{'' if not clamped else f' ({clamped} distances cut to their segment)'}.",
        f"! {line_var} (PERS, shared with the pose-logging task of program_log.mod) holds the ID of",
        "! the line started last, set at its run-in (fine); -1 at home. Run program_log.mod's",
        f"! {prefix}_Log in a background task (see it) while {log_var} is TRUE (set by main).",
        "! Fine points only where the robot must stop: a line's start (scanner-ready WaitDI) and the",
        f"! home moves; approached at vApproach ({_n(v_approach, 1)} mm/s), home (MoveAbsJ jHome) at vTransit.",
        "! Line targets fly through z0 (collinear: no corner), line ends through z1.",
        "! ConfJ/ConfL \\On: confdata from the planner's IK joints. SingArea \\Off: not relied on"
        f" ({c['near_singular']} poses near the wrist singularity).",
        "! Tool load (mass, centre of gravity) is a placeholder: set the scanner's real load data.",
        "! Collisions were checked at the waypoints and along the moves; zones (z10, detours z5, line",
        "! ends z1) cut corners by their radius.",
        f"! Estimated cycle {program.timing['cycle_s']:.1f} s (scan {program.timing['scan_s']:.1f} s, "
        f"transit {program.timing['transit_s']:.1f} s); {c['exported']} of {c['poses']} poses exported.",
    ]
    if omitted:
        header.append(f"! LEFT OUT ({len(program.unreachable)}), not reachable collision-free:")
        header += omitted
    error_handler = ["  ERROR", f"    SetDO {sig}, 0;", "    RAISE;"]

    def main_text() -> list[str]:
        return [
            "  PROC main()",
            "    ConfJ \\On;",
            "    ConfL \\On;",
            "    SingArea \\Off;",
            f"    SetDO {sig}, 0;",
            f"    {line_var} := -1;",
            f"    {log_var} := TRUE;",
            f"    MoveAbsJ jHome\\NoEOffs, vTransit, fine, {tool} \\WObj:={wobj};",
            *[f"    {name};" for name, _ in routines],
            f"    MoveAbsJ jHome\\NoEOffs, vTransit, fine, {tool} \\WObj:={wobj};",
            f"    {line_var} := -1;",
            f"    {log_var} := FALSE;",
            *error_handler,
            "  ENDPROC",
        ]

    def routine_text(name: str, grs: list[_Group]) -> list[str]:
        out = [f"  PROC {name}()"]
        for gr in grs:
            out += ["    " + s for s in gr.lines]
        return [*out, *error_handler, "  ENDPROC"]

    def decls(grs: list[_Group]) -> list[str]:
        return [robtarget(i) for gr in grs for i in gr.targets]

    def finish(lines: list[str]) -> str:
        return "\n".join(s.rstrip() for s in lines) + "\n"

    data = [
        f"MODULE {data_module}",
        rapid_comment(f"  ! Task-global data of {main_module} (part {program.part_name!r}): load once, calibrate here."),
        tooldata,
        wobjdata,
        f"  ! {line_var}, {log_var}: shared with the pose-logging task (program_log.mod declares them too).",
        f"  PERS num {line_var} := -1;",
        f"  PERS bool {log_var} := FALSE;",
        f"  PROC {prefix}_TrigOff()",
        f"    SetDO {sig}, 0;",
        "  ENDPROC",
        "ENDMODULE",
    ]
    files = {"program_data.mod": finish(data), "program_log.mod": finish(log_module(prefix, sig, motion_task))}
    if not split:
        body = [f"MODULE {main_module}", *["  " + h for h in header], *local_data, jhome]
        body += decls([gr for _, grs in routines for gr in grs])
        body += main_text()
        for name, grs in routines:
            body += routine_text(name, grs)
        body.append("ENDMODULE")
        files["program.mod"] = finish(body)
        return files

    # split: pack routines into modules of at most max_targets_per_module targets
    modules: list[list[tuple[str, list[_Group]]]] = [[]]
    count = 0
    for r in routines:
        n_t = sum(len(gr.targets) for gr in r[1])
        if modules[-1] and count + n_t > max_targets_per_module:
            modules.append([])
            count = 0
        modules[-1].append(r)
        count += n_t
    for m, rs in enumerate(modules, start=1):
        body = [f"MODULE {prefix}_Prog{m}", f"  ! Part {m} of {len(modules)}; main in {main_module}, data in {data_module}."]
        body += local_data
        body += decls([gr for _, grs in rs for gr in grs])
        for rname, grs in rs:
            body += routine_text(rname, grs)
        body.append("ENDMODULE")
        files[f"program_{m}.mod"] = finish(body)
    main = [f"MODULE {main_module}", *["  " + h for h in header]]
    main.append(f"  ! Routines in program_1.mod .. program_{len(modules)}.mod (modules {prefix}_Prog1 ..).")
    main += [local_data[1], jhome, *main_text(), "ENDMODULE"]
    files["program_main.mod"] = finish(main)
    return files
