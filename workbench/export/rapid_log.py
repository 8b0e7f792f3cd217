"""The pose-logging module of the RAPID export (``program_log.mod``, MODULE ``<P>_Log``).

A real cell has to tie every profile to a robot pose. The scanner runs in gate mode on its own
clock (the trigger output of the motion task is its gate) and stamps each profile; this module,
loaded into a second RAPID task without motion (type SEMISTATIC or NORMAL, e.g. ``T_LOG``, system
parameters Controller / Task; needs the Multitasking option), records the other side:

- ``wb_pose_log.csv`` every ``period_s`` (4 ms, ``WaitTime``): the log clock (``ClkRead \\HighRes``,
  s), the line ID the motion task set (the PERS num ``<P>_LineId``, shared because both tasks
  declare it), the flange pose in the base frame (``CRobT(\\TaskName \\Tool:=tool0 \\WObj:=wobj0)``,
  mm, quaternion q1..q4 = w, x, y, z) and the joints (``CJointT(\\TaskName)``, deg), the columns
  :class:`workbench.sim.timed.PoseLog` holds;
- ``wb_trigger_log.csv`` at every edge of the trigger output (an interrupt, ``ISignalDO`` on both
  edges): the log clock, the new state, the line ID. The scanner stamps the gate's rising edge on
  its clock too: that pair ties the two clocks (``t_profile = t_edge + (c_profile - c_edge)``), as
  :mod:`workbench.sim.timed` assembles the simulated scan;
- with several set-ups (:mod:`.rapid_setups`), both files carry the set-up number (the PERS num
  ``<P>_SetupNo`` main sets before each set-up) before the line ID: ``t_s,setup,line_id,...``.

The files are open while the PERS bool ``<P>_LogOn`` is TRUE (the motion task sets it at the start
of ``main`` and clears it at the end). A background task runs below the motion task's priority, and
writing to the controller's disk takes time: the real period may exceed 4 ms and jitter; every sample
carries its own time, and the assembly interpolates between samples, so that costs accuracy only
where the period grows long. Not run on a controller (docs/rapid.md: unverified).

Why not EGM: Externally Guided Motion's position streaming (``EGMActPose`` / ``EGMStreamStart``)
sends the same data at 4 ms over UDP with less jitter, but needs the EGM option and a UDP receiver
on the cell PC; this module needs neither (only Multitasking) and leaves a file to fetch after the
run. Where EGM is there, stream with it and feed the same two columns (time, pose) to the assembly.
"""

from __future__ import annotations

__all__ = ["POSE_LOG_FILE", "TRIGGER_LOG_FILE", "log_module"]

POSE_LOG_FILE = "wb_pose_log.csv"
TRIGGER_LOG_FILE = "wb_trigger_log.csv"


def log_module(prefix: str, signal: str, motion_task: str = "T_ROB1", period_s: float = 0.004,
               setups: bool = False) -> list[str]:  # fmt: skip
    """Lines of MODULE ``<prefix>_Log`` (see the module docstring): ``signal`` the trigger output,
    ``motion_task`` the RAPID task that runs the program, ``period_s`` the log period; ``setups``:
    the program runs several set-ups, so both files log the set-up number (the PERS num
    ``<prefix>_SetupNo``) before the line ID."""
    line_id, log_on, edge = f"{prefix}_LineId", f"{prefix}_LogOn", f"{prefix}_Edge"
    setup_no = f"{prefix}_SetupNo"
    col, value = (",setup", f'NumToStr({setup_no}, 0) + "," + ') if setups else ("", "")
    task = f'\\TaskName:="{motion_task}"'
    q = [f"NumToStr(pNow.rot.q{k}, 6)" for k in range(1, 5)]
    joints = [f"NumToStr(jNow.robax.rax_{k}, 4)" for k in range(1, 7)]
    return [
        f"MODULE {prefix}_Log",
        "  ! Pose log of the scan program, for a background task without motion (SEMISTATIC or NORMAL,",
        f"  ! e.g. T_LOG; Multitasking option). Reads the robot of task {motion_task}. Every {period_s * 1000:g} ms",
        f"  ! while {log_on}: {POSE_LOG_FILE} (t_s from ClkRead,{' setup,' if setups else ''} line_id, flange pose in the",
        "  ! base frame mm and q1..q4 = w,x,y,z, joints deg). At every edge of the trigger output:",
        f"  ! {TRIGGER_LOG_FILE} (t_s, state,{' setup,' if setups else ''} line_id), the tie to the scanner's gate-edge stamp.",
        f"  PERS num {line_id} := -1;",
        f"  PERS bool {log_on} := FALSE;",
        *([f"  PERS num {setup_no} := 0;"] if setups else []),
        "  LOCAL VAR iodev fPose;",
        "  LOCAL VAR iodev fEdge;",
        "  LOCAL VAR clock cLog;",
        "  LOCAL VAR intnum iEdge;",
        "  LOCAL VAR robtarget pNow;",
        "  LOCAL VAR jointtarget jNow;",
        "  LOCAL VAR num tNow := 0;",
        "  LOCAL VAR bool bOpen := FALSE;",
        "  PROC main()",
        "    IDelete iEdge;",
        f"    CONNECT iEdge WITH {edge};",
        f"    ISignalDO {signal}, 2, iEdge;",
        "    WHILE TRUE DO",
        f"      IF {log_on} AND NOT bOpen THEN",
        f'        Open "HOME:" \\File:="{POSE_LOG_FILE}", fPose \\Write;',
        f'        Open "HOME:" \\File:="{TRIGGER_LOG_FILE}", fEdge \\Write;',
        f'        Write fPose, "t_s{col},line_id,x_mm,y_mm,z_mm,qw,qx,qy,qz" \\NoNewLine;',
        '        Write fPose, ",j1_deg,j2_deg,j3_deg,j4_deg,j5_deg,j6_deg";',
        f'        Write fEdge, "t_s,state{col},line_id";',
        "        ClkReset cLog;",
        "        ClkStart cLog;",
        "        bOpen := TRUE;",
        f"      ELSEIF bOpen AND NOT {log_on} THEN",
        "        Close fPose;",
        "        Close fEdge;",
        "        bOpen := FALSE;",
        "      ENDIF",
        "      IF bOpen THEN",
        "        tNow := ClkRead(cLog \\HighRes);",
        f"        pNow := CRobT({task} \\Tool:=tool0 \\WObj:=wobj0);",
        f"        jNow := CJointT({task});",
        f'        Write fPose, NumToStr(tNow, 4) + "," + {value}NumToStr({line_id}, 0) \\NoNewLine;',
        '        Write fPose, "," + NumToStr(pNow.trans.x, 3) + "," + NumToStr(pNow.trans.y, 3) \\NoNewLine;',
        '        Write fPose, "," + NumToStr(pNow.trans.z, 3) \\NoNewLine;',
        f'        Write fPose, "," + {q[0]} + "," + {q[1]} \\NoNewLine;',
        f'        Write fPose, "," + {q[2]} + "," + {q[3]} \\NoNewLine;',
        f'        Write fPose, "," + {joints[0]} + "," + {joints[1]} + "," + {joints[2]} \\NoNewLine;',
        f'        Write fPose, "," + {joints[3]} + "," + {joints[4]} + "," + {joints[5]};',
        "      ENDIF",
        f"      WaitTime {period_s:g};",
        "    ENDWHILE",
        "  ERROR",
        "    IF bOpen THEN",
        "      Close fPose;",
        "      Close fEdge;",
        "    ENDIF",
        "    RAISE;",
        "  ENDPROC",
        f"  TRAP {edge}",
        "    IF bOpen THEN",
        f'      Write fEdge, NumToStr(ClkRead(cLog \\HighRes), 4) + "," + NumToStr(DOutput({signal}), 0) \\NoNewLine;',
        f'      Write fEdge, "," + {value}NumToStr({line_id}, 0);',
        "    ENDIF",
        "  ENDTRAP",
        "ENDMODULE",
    ]
