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
- Several set-ups (``setups``, :mod:`.rapid_setups`): one work object per set-up, each set-up's
  lines in its own routines, ``main`` prompting the operator to put the part before each set-up
  and going home between them; the pose log records the set-up number too.

Layout for ``rapidchecker``: 2-space indentation, upper-case keywords, LF line ends, no trailing
spaces, a final newline.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from workbench.export.rapid_lines import (
    KIND_LETTER,
    RESERVED,
    TARGET_PATTERN,
    Group,
    rapid_comment,
    rapid_comment_lines,
    rapid_identifier,
    scan_line_statements,
    thin_line,
)
from workbench.export.rapid_lines import num_text as _n
from workbench.export.rapid_lines import pose_text as _pose_text
from workbench.export.rapid_log import log_module
from workbench.export.rapid_setups import (
    SETUP_KEY_VAR,
    SetupExport,
    prompt_statements,
    setup_exports,
    where_words,
)
from workbench.export.report import rapid_supported
from workbench.plan.path import KINDS
from workbench.plan.pipeline import Plan
from workbench.robot.errors import RobotError
from workbench.robot.program import MOVE_LINEAR, MOVE_SCAN, RobotProgram

if TYPE_CHECKING:
    from workbench.robot.setups import SetUp

__all__ = [
    "DEFAULT_MAX_TARGETS",
    "RESERVED",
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


class RapidUnsupportedError(RobotError):
    """RAPID export asked for a robot it is not for (not ABB, or no confdata)."""


class RapidRefusedError(RobotError):
    """The robot program holds a move predicted to collide (or no home): no RAPID is written."""


def _refuse_colliding(program: RobotProgram, what: str) -> None:
    """RapidRefusedError when an exported move of ``program`` is predicted to collide."""
    colliding = np.flatnonzero(np.asarray(program.exported) & np.asarray(program.motion_collision))
    if len(colliding):
        pairs = sorted({"-".join(p) for i in colliding for p in program.collision_pairs[i]})
        raise RapidRefusedError(
            f"{len(colliding)} move(s) of {what} are predicted to collide (rows "
            f"{', '.join(str(int(i)) for i in colliding[:5])}{' ...' if len(colliding) > 5 else ''}; "
            f"{', '.join(pairs[:3]) or 'unknown pair'}): no RAPID written; move the part or try "
            "--placement auto"
        )


def _setup_groups(plan: Plan, s: SetupExport, tool: str, line_id0: int,
                  **line_args) -> tuple[list[Group], dict[str, str], int, int]:  # fmt: skip
    """The statement groups of set-up ``s`` (moves and scan lines, in program order), the
    declaration of every robtarget they use (by name), the trigger distances cut to their segment
    and the next line ID; its scan lines get the IDs ``line_id0``, ``line_id0 + 1`` ..."""
    program, layers = s.program, plan.layers.layers
    T, cf = program.T_part_scanner, program.confdata
    exp = np.flatnonzero(program.exported)
    names: dict[int, str] = {}
    eax = ",".join(["9E+09"] * 6)

    def target(i: int) -> str:
        if i not in names:
            if program.run[i]:
                letter = "I" if program.run[i] < 0 else "O"
            else:
                letter = "D" if program.path_index[i] < 0 else KIND_LETTER[KINDS[int(program.kind[i])]]
            names[i] = f"p{letter}{s.row0 + i}"
        return names[i]

    wo = f"{tool} \\WObj:={s.wobj}"
    groups: list[Group] = []
    k = 0
    n_lines = line_id0
    clamped = 0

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
            lines, keep, n_pairs = scan_line_statements(
                program, run, target, instr, wo, line_label(i, run), line_id=n_lines, **line_args
            )
            n_lines += 1
            clamped += n_pairs[1]
            groups.append(Group(lines, [target(j) for j in keep], int(program.layer[i])))
            k += len(run)
            continue
        # small zones: the collision check assumed the waypoints themselves, a zone cuts the corner
        zone = "z5" if program.path_index[i] < 0 and not program.run[i] else "z10"
        speed = "vTransit"  # the last one flies too: MoveAbsJ jHome (fine) follows
        groups.append(Group([f"{instr} {target(i)}, {speed}, {zone}, {wo};"], [target(i)], int(program.layer[i])))
        k += 1
    decl = {}
    for i, name in names.items():
        c = ",".join(str(int(v)) for v in cf[i])
        decl[name] = f"  LOCAL CONST robtarget {name} := {_pose_text(T[i])[:-1]},[{c}],[{eax}]];"
    return groups, decl, clamped, n_lines


def _routines(groups: list[Group], plan: Plan, base: str, max_targets: int,
              unique: Callable[[str], str]) -> list[tuple[str, list[Group]]]:  # fmt: skip
    """The groups as routines ``<base>_R<region>_L<layer>``: one per run of groups on a layer,
    split (``_2``, ``_3`` ...) when it would hold more than ``max_targets`` robtargets."""
    layers = plan.layers.layers
    routines: list[tuple[str, list[Group]]] = []
    g = 0
    while g < len(groups):
        layer = groups[g].layer
        L = layers[layer]
        chunk: list[Group] = []
        count = 0
        part = 1
        while g < len(groups) and groups[g].layer == layer:
            n_t = len(groups[g].targets)
            if chunk and count + n_t > max_targets:
                routines.append((unique(f"{base}_R{L.region}_L{L.index}_{part}"), chunk))
                chunk, count, part = [], 0, part + 1
            chunk.append(groups[g])
            count += n_t
            g += 1
        suffix = f"_{part}" if part > 1 else ""
        routines.append((unique(f"{base}_R{L.region}_L{L.index}{suffix}"), chunk))
    return routines


def _left_out_lines(plan: Plan, runs: list[SetupExport]) -> list[str]:
    """Names (``R<region> L<layer> line <t>``) of the scan lines no set-up exports."""
    from workbench.robot.setups import exported_lines

    first = runs[0].program
    scan = (first.trigger == 1) & (first.path_index >= 0)
    every = {(int(L), int(t)) for L, t in zip(first.layer[scan], first.line[scan], strict=True)}
    done = set().union(*(exported_lines(s.program) for s in runs))
    layers = plan.layers.layers
    return [f"R{layers[L].region} L{layers[L].index} line {t}" for L, t in sorted(every - done)]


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
    setups: Sequence[SetUp] | None = None,
) -> dict[str, str]:
    """The RAPID module texts, by file name: ``program_data.mod`` and ``program.mod`` or, when the
    program has more than ``max_targets_per_module`` robtargets, ``program_1.mod`` ... plus
    ``program_main.mod``.

    ``q_home`` (6,) rad is the home of ``MoveAbsJ jHome`` (default: the program's ``q_home``).
    ``trigger_lag_ms``: the scanner's trigger lag the trigger distances make up for (default: the
    program's, from the cell's ``scanner.trigger_lag_ms``); ``motion_task``: the RAPID task that runs
    the program, read by the pose-logging task (``program_log.mod``). ``setups``: two or more
    :class:`~workbench.robot.setups.SetUp` (``setups[0].program`` is ``program``) make one program
    that runs them all (:mod:`.rapid_setups`); one set-up or None: the single-placement program.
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
    wobj = rapid_identifier(wobj_name, fallback="wobjPart")
    runs = setup_exports(program, setups, wobj)
    multi = len(runs) > 1
    for s in runs:
        _refuse_colliding(s.program, f"set-up {s.number}" if multi else "the program")
    trigger_lag_ms = float(getattr(program, "trigger_lag_ms", 0.0) if trigger_lag_ms is None else trigger_lag_ms)
    if not (np.isfinite(trigger_lag_ms) and 0.0 <= trigger_lag_ms <= 500.0):
        raise RobotError(f"trigger lag must be within 0..500 ms, got {trigger_lag_ms:g}")
    if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]{0,31}", motion_task):
        raise RobotError(f"motion task name {motion_task!r} is not a RAPID task name (letters, digits, _)")
    prefix = "Wb" + rapid_identifier(module_name, max_len=20, fallback="Scan")
    sig = rapid_identifier(do_signal, fallback="doScanTrigger")
    ready = rapid_identifier(ready_signal, fallback="diScanReady")
    tool = rapid_identifier(tool_name, fallback="tScanner")

    # ------------------------------------------------------------ statement groups and routines, per set-up
    line_var, log_var, setup_var = f"{prefix}_LineId", f"{prefix}_LogOn", f"{prefix}_SetupNo"
    lag_mm = float(program.scan_speed_mm_s) * float(trigger_lag_ms) / 1000.0
    used_names: set[str] = {"main"}

    def unique(name: str) -> str:
        s, j = name, 2
        while s.lower() in used_names or s.lower() in RESERVED:
            s = f"{name[: 32 - len(str(j)) - 1]}_{j}"
            j += 1
        used_names.add(s.lower())
        return s

    routines: list[tuple[str, list[Group]]] = []
    routines_of: list[list[str]] = []  # routine names per set-up
    decl: dict[str, str] = {}
    n_lines = clamped = 0
    for s in runs:
        groups, d, cut, n_lines = _setup_groups(plan, s, tool, n_lines, line_var=line_var, sig=sig, ready=ready,
                                                ready_timeout_s=ready_timeout_s, lag_mm=lag_mm,
                                                rate_hz=plan.params.rate_hz)  # fmt: skip
        clamped += cut
        decl.update(d)
        rs = _routines(groups, plan, f"Setup{s.number}" if multi else "Scan", max_targets_per_module, unique)
        routines += rs
        routines_of.append([name for name, _ in rs])

    # ------------------------------------------------------------ texts
    n_targets = sum(len(gr.targets) for _, grs in routines for gr in grs)
    split = n_targets > max_targets_per_module
    data_module, main_module = f"{prefix}_Data", f"{prefix}_Prog" if not split else f"{prefix}_Main"

    Tt = program.T_flange_scanner
    cog = program.T_flange_housing[:3, 3]  # the housing centre, seen from tool0
    tooldata = (
        f"  PERS tooldata {tool} := [TRUE,{_pose_text(Tt)},"
        f"[{_n(tool_mass_kg, 3)},[{','.join(_n(v, 1) for v in cog)}],[1,0,0,0],0,0,0]];"
    )

    def wobjdata(s: SetupExport) -> str:
        return f'  PERS wobjdata {s.wobj} := [FALSE,TRUE,"",{_pose_text(s.program.T_base_part)},[[0,0,0],[1,0,0,0]]];'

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
    main_data = [jhome, f"  LOCAL VAR num {SETUP_KEY_VAR} := 0;"] if multi else [jhome]

    c = program.counts
    wobj_words = f"wobjdata {wobj}" if not multi else "the wobjdata of its set-up"
    header = [
        rapid_comment(f"! Laser scan program for {program.robot_name}, part {program.part_name!r}, by workbench."),
        "! Units mm and degrees. Robtargets are the scanner TCP (tooldata "
        f"{tool}) in the part frame ({wobj_words}).",
        f"! Tool and work object{'s are' if multi else ' are'} in module {data_module} (program_data.mod): "
        "load it once, calibrate",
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
    ]
    if not multi:
        if getattr(program, "riser_mm", 0.0) > 0:  # where the part stands (wobjPart's z includes the riser)
            header.append(f"! The part stands on the {program.riser_mm:g} mm riser: {where_words(program.T_base_part, program.riser_mm)}.")
        header.append(
            f"! Estimated cycle {program.timing['cycle_s']:.1f} s (scan {program.timing['scan_s']:.1f} s, "
            f"transit {program.timing['transit_s']:.1f} s); {c['exported']} of {c['poses']} poses exported."
        )
        omitted = [line for t in program.unreachable for line in rapid_comment_lines(t)]
        if omitted:
            header.append(f"! LEFT OUT ({len(program.unreachable)}), not reachable collision-free:")
            header += omitted
    else:
        header += _setups_header(plan, runs, setup_var)
    error_handler = ["  ERROR", f"    SetDO {sig}, 0;", "    RAISE;"]

    def home_move(s: SetupExport) -> str:
        return f"    MoveAbsJ jHome\\NoEOffs, vTransit, fine, {tool} \\WObj:={s.wobj};"

    def main_text() -> list[str]:
        head = ["  PROC main()", "    ConfJ \\On;", "    ConfL \\On;", "    SingArea \\Off;", f"    SetDO {sig}, 0;",
                f"    {line_var} := -1;"]  # fmt: skip
        tail = [f"    {line_var} := -1;", f"    {log_var} := FALSE;", *error_handler, "  ENDPROC"]
        if not multi:
            return [*head, f"    {log_var} := TRUE;", home_move(runs[0]), *[f"    {name};" for name, _ in routines],
                    home_move(runs[0]), *tail]  # fmt: skip
        body = [*head, f"    {setup_var} := 1;", f"    {log_var} := TRUE;", home_move(runs[0])]
        for s, names in zip(runs, routines_of, strict=True):
            if s.number > 1:
                body += [home_move(runs[s.number - 2]), f"    {line_var} := -1;"]
            body += prompt_statements(s, len(runs), log_var, sig)
            body += [f"    {setup_var} := {s.number};"] if s.number > 1 else []  # set-up 1's: before the log starts
            body += [f"    {name};" for name in names]
        return [*body, home_move(runs[-1]), *tail]

    def routine_text(name: str, grs: list[Group]) -> list[str]:
        out = [f"  PROC {name}()"]
        for gr in grs:
            out += ["    " + s for s in gr.lines]
        return [*out, *error_handler, "  ENDPROC"]

    def decls(grs: list[Group]) -> list[str]:
        return [decl[name] for gr in grs for name in gr.targets]

    def finish(lines: list[str]) -> str:
        return "\n".join(s.rstrip() for s in lines) + "\n"

    shared = f"{line_var}, {log_var}" if not multi else f"{line_var}, {log_var}, {setup_var}"
    wobjs = [wobjdata(runs[0])] if not multi else [
        line for s in runs for line in (rapid_comment(f"  ! Set-up {s.number}: {where_words(s.program.T_base_part)}."),
                                        wobjdata(s))]  # fmt: skip
    data = [
        f"MODULE {data_module}",
        rapid_comment(f"  ! Task-global data of {main_module} (part {program.part_name!r}): load once, calibrate here."),
        tooldata,
        *wobjs,
        f"  ! {shared}: shared with the pose-logging task (program_log.mod declares them too).",
        f"  PERS num {line_var} := -1;",
        f"  PERS bool {log_var} := FALSE;",
        *([f"  PERS num {setup_var} := 0;"] if multi else []),
        f"  PROC {prefix}_TrigOff()",
        f"    SetDO {sig}, 0;",
        "  ENDPROC",
        "ENDMODULE",
    ]
    files = {"program_data.mod": finish(data),
             "program_log.mod": finish(log_module(prefix, sig, motion_task, setups=multi))}  # fmt: skip
    if not split:
        body = [f"MODULE {main_module}", *["  " + h for h in header], *local_data, *main_data]
        body += decls([gr for _, grs in routines for gr in grs])
        body += main_text()
        for name, grs in routines:
            body += routine_text(name, grs)
        body.append("ENDMODULE")
        files["program.mod"] = finish(body)
        return files

    # split: pack routines into modules of at most max_targets_per_module targets
    modules: list[list[tuple[str, list[Group]]]] = [[]]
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
    main += [local_data[1], *main_data, *main_text(), "ENDMODULE"]
    files["program_main.mod"] = finish(main)
    return files


def _setups_header(plan: Plan, runs: list[SetupExport], setup_var: str) -> list[str]:
    """The header lines that say what each set-up is and how main runs them."""
    n = len(runs)
    out = [
        f"! SET-UPS: the part is placed {n} times. main goes home, asks the operator to put the part",
        "! (TPReadFK: Placed goes on, Abort ends the program at home), runs that set-up's routines",
        f"! (Setup<k>_...) and goes home again, for set-up 1 to {n}. {setup_var} (PERS, logged with",
        "! the line ID) holds the set-up running. Calibrate each set-up's work object where the part is.",
    ]
    total = 0.0
    for s in runs:
        p = s.program
        total += float(p.timing["cycle_s"])
        lines = len({(int(a), int(b)) for a, b, e, t in zip(p.layer, p.line, p.exported, p.trigger, strict=True)
                     if e and t == 1})  # fmt: skip
        out.append(f"! Set-up {s.number} ({s.wobj}): {where_words(p.T_base_part, getattr(p, 'riser_mm', 0.0))}:")
        words = [f"{lines} lines, {int(np.count_nonzero(p.exported))} poses, about {p.timing['cycle_s']:.1f} s",
                 *(text for text in (s.label, s.reason) if text)]  # fmt: skip
        out += rapid_comment_lines("; ".join(words))
    out.append(f"! Estimated cycle {total:.1f} s in all, plus the operator's part moves.")
    left = _left_out_lines(plan, runs)
    if left:
        out.append(f"! LEFT OUT ({len(left)}), run by no set-up (why, per set-up: plan.json setups, unreachable_lines):")
        out += rapid_comment_lines(", ".join(left))
    return out
