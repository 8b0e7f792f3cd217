"""The text pieces of the RAPID export (:mod:`.rapid`): identifiers, comments, numbers and poses
as RAPID text, and the statements of one scan line (thinning, trigger switch points, the
scanner-ready wait). See :mod:`.rapid` for what the modules hold and why.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from workbench.frames import quat_wxyz_from_matrix, rotation_angle_deg
from workbench.robot.program import RobotProgram

__all__ = [
    "KIND_LETTER",
    "RESERVED",
    "TARGET_PATTERN",
    "Group",
    "num_text",
    "pose_text",
    "rapid_comment",
    "rapid_comment_lines",
    "rapid_identifier",
    "scan_line_statements",
    "thin_line",
]

#: Robtarget names: kind letter and the program row (program.csv seq).
TARGET_PATTERN = re.compile(r"^p([ASRTDIO])(\d+)$")
KIND_LETTER = {"approach": "A", "scan": "S", "retract": "R", "transit": "T"}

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


def num_text(v: float, digits: int) -> str:
    """A number without exponent, trailing zeros or a negative zero."""
    s = f"{float(v):.{digits}f}"
    if "." in s:
        s = s.rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def _quat(R: np.ndarray) -> np.ndarray:
    q = quat_wxyz_from_matrix(np.asarray(R, dtype=float))
    return q / np.linalg.norm(q)


def pose_text(T: np.ndarray) -> str:
    """A (4, 4) pose (mm) as RAPID's ``[[x,y,z],[q1,q2,q3,q4]]`` (quaternion scalar-first, normalised)."""
    p = T[:3, 3]
    q = _quat(T[:3, :3])
    return f"[[{','.join(num_text(v, 4) for v in p)}],[{','.join(num_text(v, 9) for v in q)}]]"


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


def on_intervals(trigger: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index of every run of True in ``trigger`` (n,); a run of one pose is widened to
    the next pose (the trigger needs a stretch to be on over), when there is one."""
    on = np.flatnonzero(trigger)
    if not len(on):
        return []
    cut = np.flatnonzero(np.diff(on) > 1)
    starts, ends = on[np.r_[0, cut + 1]], on[np.r_[cut, len(on) - 1]]
    return [(int(a), int(b) + (b == a and b + 1 < len(trigger))) for a, b in zip(starts, ends, strict=True)]


def scan_line_statements(program: RobotProgram, run: list[int], target, instr: str, wo: str, label: str, *, line_id: int,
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
    intervals = on_intervals(trig)
    keep = set(thin_line(T[R])) | {j for ab in intervals for j in ab}
    keep_l = sorted(keep)
    on_at = {a for a, _ in intervals}
    off_at = {b for _, b in intervals}
    lines = [
        rapid_comment(f"! {label}, {len(keep_l)} targets, {len(intervals)} on/off"),
        f"{instr} {target(int(R[keep_l[0]]))}, vApproach, fine, {wo};",
        f"WaitDI {ready}, 1 \\MaxTime:={num_text(ready_timeout_s, 3)} \\TimeFlag:=bNotReady;",
        "IF bNotReady THEN",
        f"  SetDO {sig}, 0;",
        f'  ErrWrite "Scanner not ready", "{ready} still 0 after {num_text(ready_timeout_s, 3)} s at a line start";',
        '  TPWrite "Scanner not ready: the program ends here; restart from main";',
        "  EXIT;",
        "ENDIF",
        f"{line_var} := {line_id};",
    ]
    if len(keep_l) == 1:
        if intervals:
            lines += [f"SetDO {sig}, 1;", f"WaitTime {num_text(1.0 / rate_hz, 4)};", f"SetDO {sig}, 0;"]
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
            lines.append(f"TriggIO trOn, {num_text(d, 3)} \\DOp:={sig}, 1;")
            events.append("trOn")
        if b in off_at:
            lines.append(f"TriggIO trOff, {num_text(d, 3)} \\DOp:={sig}, 0;")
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
class Group:
    """Statements that must stay together (one scan line, or one move), the names of the robtargets
    they use and the plan layer (index into ``plan.layers.layers``) they belong to."""

    lines: list[str]
    targets: list[str]
    layer: int

