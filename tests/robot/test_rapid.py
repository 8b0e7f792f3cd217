"""RAPID export: module shape, thinning, splitting, the in-project checker and rapidchecker."""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys

import numpy as np
import pytest

from workbench.bench.robot import rapidchecker_errors
from workbench.export.rapid import (
    RapidRefusedError,
    RapidUnsupportedError,
    rapid_comment,
    rapid_identifier,
    rapid_modules,
    thin_line,
)
from workbench.export.rapid_check import check_rapid, confdata_from_joints
from workbench.frames import make_pose, matrix_from_quat_wxyz, rotation_angle_deg
from workbench.plan.path import KINDS

SCAN = KINDS.index("scan")


def _rapidchecker_errors(text: str) -> list[str]:
    pytest.importorskip("rapidchecker.cli", reason="rapidchecker (PyPI) is not installed")
    return rapidchecker_errors(text)


def main_and_lines(text: str) -> str:
    """The statements of a module (declarations and comments dropped)."""
    return "\n".join(s for s in text.splitlines() if not s.strip().startswith(("!", "LOCAL")))


def _pose(text: str, name: str, kind: str) -> np.ndarray:
    """4x4 of a tooldata / wobjdata / robtarget declaration's (first) pose."""
    m = re.search(rf"{kind} {name} := (.*);", text)
    nums = [float(x) for x in re.findall(r"[-+]?\d+\.?\d*(?:E[-+]?\d+)?", m.group(1))]
    if kind == "tooldata":
        nums = nums[0:7]  # TRUE is not a number: [[x,y,z],[q]] come first
    elif kind == "wobjdata":
        nums = nums[0:7]
    return make_pose(matrix_from_quat_wxyz(np.array(nums[3:7])), nums[0:3])


@pytest.fixture(scope="module")
def home(cell):
    return cell.q_home


@pytest.mark.parametrize("name", ["airfoil", "rotary", "freeform"])
def test_benchmark_modules_pass_both_checkers(name, bench_programs, bench_robot_plans, home):
    plan, prog = bench_robot_plans[name], bench_programs[name]
    mods = rapid_modules(plan, prog, q_home=home)
    assert list(mods) == ["program_data.mod", "program_log.mod", "program.mod"]
    text, data = mods["program.mod"], mods["program_data.mod"]
    assert check_rapid(mods, prog, q_home=home) == []
    assert all(_rapidchecker_errors(t) == [] for t in mods.values())
    # thinning: each straight line keeps its two end points, with a run-in before and a run-out after;
    # the trigger on at the first scan pose, off at the last (TriggL), flying through z0, out through z1
    n_lines = prog.counts["lines"]
    scan_targets = re.findall(r"LOCAL CONST robtarget (pS\d+) ", text)
    assert len(scan_targets) == 2 * n_lines
    assert len(re.findall(r"LOCAL CONST robtarget pI\d+ ", text)) == len(re.findall(r"robtarget pO\d+ ", text)) == n_lines
    assert len(re.findall(r"^\s+TriggL pS\d+, vScan, trOn, z0, ", text, flags=re.M)) == n_lines
    assert len(re.findall(r"^\s+TriggL pS\d+, vScan, trOff, z0, ", text, flags=re.M)) == n_lines
    assert len(re.findall(r"^\s+MoveL pO\d+, vScan, z1, ", text, flags=re.M)) == n_lines
    assert len(re.findall(r"^\s+WbScanProgram_LineId := \d+;$", text, flags=re.M)) == n_lines
    assert "keeps only its end points" in text
    # every move in the part frame with the scanner tool; the scan speed is step x rate
    moves = re.findall(r"^\s+(?:MoveJ|MoveL|TriggL|MoveAbsJ) .*$", text, flags=re.M)
    assert moves and all("\\WObj:=wobjPart" in m for m in moves)
    v = float(re.search(r"CONST speeddata vScan := \[([\d.]+),", text).group(1))
    assert v == pytest.approx(plan.params.step_mm * plan.params.rate_hz)
    assert re.search(r"^\s+MoveJ pA\d+, vTransit, z10, ", text, flags=re.M)  # MoveJ to approach
    # fine points at the reduced speed; each line waits for the scanner first
    # (a line entered straight from the previous layer's last line, no retract and approach between,
    # is reached by a joint move: MoveJ)
    assert len(re.findall(r"^\s+Move[LJ] pI\d+, vApproach, fine, ", text, flags=re.M)) == n_lines
    assert len(re.findall(r"\bfine\b", main_and_lines(text))) == n_lines + 2  # line starts and home only
    assert len(re.findall(r"^\s+WaitDI diScanReady, 1 \\MaxTime:=5 \\TimeFlag:=bNotReady;$", text, flags=re.M)) == n_lines
    # home first and last; no Stop; the data module holds the only global data
    main = text[text.index("PROC main()") : text.index("ENDPROC", text.index("PROC main()"))]
    motions = [s.strip() for s in main.splitlines() if s.strip().startswith(("Move", "Scan_"))]
    assert motions[0].startswith("MoveAbsJ jHome") and motions[-1].startswith("MoveAbsJ jHome")
    assert "jointtarget jHome := [[0,-20,20,0,90,0]," in text
    assert not re.search(r"^\s*Stop\b", text, flags=re.M)
    assert "tooldata" not in text.replace("(tooldata", "") and not re.search(r"^\s*PERS", text, flags=re.M)
    assert re.search(r"^  PERS num WbScanProgram_LineId := -1;$", data, flags=re.M)
    # tooldata = hand-eye, wobjdata = placement, in the data module
    np.testing.assert_allclose(_pose(data, "tScanner", "tooldata"), prog.T_flange_scanner, atol=1e-4)
    np.testing.assert_allclose(_pose(data, "wobjPart", "wobjdata"), prog.T_base_part, atol=1e-4)
    assert re.search(r"PROC WbScanProgram_TrigOff\(\)\n\s+SetDO doScanTrigger, 0;", data)
    # robtargets are the CSV poses in the part frame, confdata from the joints
    for tname in scan_targets[:6]:
        i = int(tname[2:])
        T = _pose(text, tname, "robtarget")
        assert np.linalg.norm(T[:3, 3] - prog.T_part_scanner[i, :3, 3]) < 1e-3
        assert rotation_angle_deg(T[:3, :3], prog.T_part_scanner[i, :3, :3]) < 1e-4
        cf = re.search(rf"robtarget {tname} := \[\[.*?\],\[.*?\],\[(.*?)\]", text).group(1)
        assert tuple(int(c) for c in cf.split(",")) == confdata_from_joints(prog.q[i], prog.opw)
    assert text.endswith("ENDMODULE\n") and "\r" not in text and not re.search(r" +$", text, flags=re.M)


def test_split_modules(bench_programs, bench_robot_plans, tmp_path, home):
    plan, prog = bench_robot_plans["rotary"], bench_programs["rotary"]
    mods = rapid_modules(
        plan, prog, module_name="Scan program: rotary part (v2)!", max_targets_per_module=7, q_home=home
    )
    assert {"program_main.mod", "program_1.mod", "program_data.mod"} <= set(mods) and len(mods) >= 5
    assert check_rapid(mods, prog, q_home=home) == []
    for fname, text in mods.items():
        assert _rapidchecker_errors(text) == [], fname
        n = len(re.findall(r"CONST robtarget ", text))
        assert n <= 7, fname
        mod = re.match(r"MODULE (\w+)", text).group(1)
        assert len(mod) <= 32 and re.match(r"^WbScan_program_rotary_(Data|Prog\d+|Main|Log)$", mod), mod
        if fname.startswith("program_") and fname[8].isdigit():  # every triggering routine sets up its data
            for proc in re.findall(r"PROC (\w+)\(\)\n((?:.*\n)*?)\s+ENDPROC", text):
                if "TriggL" in proc[1]:
                    assert proc[1].index("TriggIO trOn") < proc[1].index("TriggL"), proc[0]
                assert "ERROR\n    SetDO doScanTrigger, 0;\n    RAISE;" in proc[1], proc[0]
    main = mods["program_main.mod"]
    assert "PROC main()" in main and "CONST robtarget" not in main
    assert sum(t.count("PROC main()") for f, t in mods.items() if f != "program_log.mod") == 1  # the log: its own task
    # the command-line checker on the written files (exit code 0)
    paths = []
    for fname, text in mods.items():
        (tmp_path / fname).write_text(text)
        paths.append(str(tmp_path / fname))
    pytest.importorskip("rapidchecker")
    res = subprocess.run([sys.executable, "-m", "rapidchecker", *paths], capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 0, res.stdout + res.stderr


def test_a_colliding_move_refuses_the_export(bench_programs, bench_robot_plans, home):
    plan, prog = bench_robot_plans["rotary"], bench_programs["rotary"]
    i = int(np.flatnonzero(prog.exported & (prog.kind == KINDS.index("approach")))[0])
    flag = prog.motion_collision.copy()
    flag[i] = True
    pairs = list(prog.collision_pairs)
    pairs[i] = (("link_5", "part"),)
    flagged = dataclasses.replace(prog, motion_collision=flag, collision_pairs=tuple(pairs))
    with pytest.raises(RapidRefusedError, match=rf"1 move\(s\) .* predicted to collide \(rows {i}; link_5-part\)"):
        rapid_modules(plan, flagged, q_home=home)
    with pytest.raises(RapidRefusedError, match="no home position"):
        rapid_modules(plan, dataclasses.replace(prog, q_home=None))


def test_unreachable_program_gives_an_empty_but_valid_module(bench_robot_plans, cell, robot, home):
    from workbench.robot.cell import placement_from_string
    from workbench.robot.program import run_robot_stages

    plan = bench_robot_plans["freeform"]
    prog = run_robot_stages(plan, cell, robot, T_base_part=placement_from_string("5000,0,0,0,0,0"))
    mods = rapid_modules(plan, prog, q_home=home)
    assert check_rapid(mods, prog, q_home=home) == [] and _rapidchecker_errors(mods["program.mod"]) == []
    assert "CONST robtarget" not in mods["program.mod"]


def test_checker_catches_what_rapidchecker_does_not(bench_programs, bench_robot_plans, home):
    plan, prog = bench_robot_plans["freeform"], bench_programs["freeform"]
    mods = rapid_modules(plan, prog, q_home=home)
    text = mods["program.mod"]

    def problems(new: str, data: str | None = None, log: str | None = None) -> str:
        texts = {"program_data.mod": mods["program_data.mod"] if data is None else data, "program.mod": new,
                 "program_log.mod": log if log is not None else mods["program_log.mod"]}
        return " | ".join(check_rapid(texts, prog, q_home=home))

    assert problems(text) == ""
    first = re.search(r"CONST robtarget (pS\d+) := \[\[[^\]]*\],\[([^\]]*)\],\[([^\]]*)\]", text)
    name, quat, cf = first.groups()
    q = quat.split(",")
    assert "not normalised" in problems(text.replace(f"[{quat}]", f"[{','.join(['0.5'] + q[1:])}]", 1))
    c = [int(x) for x in cf.split(",")]
    wrong = ",".join(str(v) for v in [c[0], c[1], c[2] + 1, c[3]])
    assert "confdata" in problems(text.replace(f"[{cf}],[9E+09", f"[{wrong}],[9E+09", 1))
    long = "p" + "S" * 40
    assert "longer than 32" in problems(text.replace(name, long))
    assert "declared but never used" in problems(re.sub(rf"^.*TriggL {name}.*\n", "", text, count=1, flags=re.M)) or (
        "never used" in problems(re.sub(rf"^\s+MoveL {name},.*\n", "", text, count=1, flags=re.M))
    )
    off = re.search(r"TriggL (pS\d+), vScan, trOff, z0,", text)
    assert "ends with the trigger on" in problems(text.replace(off.group(0), f"MoveL {off.group(1)}, vScan, z0,", 1))
    # the scan-line rules: zones, run-in / run-out, the line ID, the trigger distance
    assert "not z0" in problems(text.replace(", vScan, trOn, z0,", ", vScan, trOn, z10,", 1))
    assert "stops" in problems(text.replace(", vScan, trOn, z0,", ", vScan, trOn, fine,", 1)) or (
        "not z0" in problems(text.replace(", vScan, trOn, z0,", ", vScan, trOn, fine,", 1))
    )
    assert "ends through zone z10" in problems(re.sub(r"(MoveL pO\d+, vScan), z1,", r"\1, z10,", text, count=1))
    assert "line ID 7 set outside its line" in problems(text.replace("WbScanProgram_LineId := 0;", "WbScanProgram_LineId := 7;"))
    assert "without setting its line ID" in problems(text.replace("    WbScanProgram_LineId := 0;\n", ""))
    assert "is not the trigger lag" in problems(text.replace("TriggIO trOn, 0 \\DOp", "TriggIO trOn, 2 \\DOp", 1))
    run_in = re.search(r"MoveL (pI\d+), vApproach, fine,", text).group(1)
    scan_1 = re.search(r"TriggL (pS\d+), vScan, trOn,", text).group(1)
    swapped = text.replace(f"MoveL {run_in}, vApproach", f"MoveL {scan_1}, vApproach", 1).replace(
        f"TriggL {scan_1}, vScan, trOn", f"TriggL {run_in}, vScan, trOn", 1
    )
    assert "does not start at its run-in" in problems(swapped)
    # the pose log
    log = mods["program_log.mod"]
    assert "reads no flange pose" in problems(text, log=log.replace("CRobT(", "CRobX("))
    assert "logs less often than every 4 ms" in problems(text, log=log.replace("WaitTime 0.004;", "WaitTime 0.05;"))
    assert "does not declare PERS num WbScanProgram_LineId" in problems(text, log=log.replace("PERS num", "VAR num"))
    assert "switch WbScanProgram_LogOn on" in problems(text.replace("    WbScanProgram_LogOn := TRUE;\n", ""))
    assert "declared twice" in problems(text.replace("VAR triggdata trOff;", "VAR triggdata TRON;"))
    assert "reserved" in problems(text.replace("tScanner", "tool0"), mods["program_data.mod"].replace("tScanner", "tool0"))
    assert "\\WObj" in problems(text.replace(" \\WObj:=wobjPart;", ";", 1))
    # what a programmer needs
    first_move = re.search(r"^\s+MoveL pI\d+, vApproach, fine,.*\n", text, flags=re.M).group(0)
    assert "Stop instruction" in problems(text.replace(first_move, "    Stop;\n" + first_move, 1))
    assert "is not LOCAL" in problems(text.replace("LOCAL VAR triggdata trOn;", "VAR triggdata trOn;"))
    assert "uses trOn before setting it up" in problems(re.sub(r"^\s+TriggIO trOn.*\n", "", text, flags=re.M))
    assert "no ERROR handler" in problems(text.replace("  ERROR\n    SetDO doScanTrigger, 0;\n    RAISE;\n", "", 1))
    assert "scanner-ready WaitDI" in problems(text.replace(" \\MaxTime:=5 ", " ", 1))
    assert "time-out does not reset" in problems(text.replace("      EXIT;\n", "", 1))
    assert "approaches a fine point at" in problems(text.replace(first_move, first_move.replace("vApproach", "vTransit"), 1))
    assert "start and end with MoveAbsJ jHome" in problems(re.sub(r"^\s+MoveAbsJ jHome.*\n", "", text, count=1, flags=re.M))
    assert "not the program's home" in problems(text.replace("[[0,-20,20,0,90,0],", "[[0,-20,20,0,80,0],"))
    data = mods["program_data.mod"]
    assert "must be PERS in the data module" in problems(text, data.replace("PERS tooldata", "CONST tooldata"))
    assert "no event routine" in problems(text, re.sub(r"  PROC .*\n.*\n  ENDPROC\n", "", data))
    assert "expected once each" in problems(text + data.replace("MODULE WbScanProgram_Data", "MODULE Other_Data"))
    assert "is not <prefix>_Data" in problems(text.replace("MODULE WbScanProgram_Prog", "MODULE ScanProgram"))
    # rapidchecker accepts most of these: syntax only
    assert _rapidchecker_errors(text.replace(name, long)) == []


def test_only_abb_robots_get_rapid(bench_programs, bench_robot_plans):
    plan, prog = bench_robot_plans["rotary"], bench_programs["rotary"]
    with pytest.raises(RapidUnsupportedError, match="ABB robots only"):
        rapid_modules(plan, dataclasses.replace(prog, robot_name="ur10"))
    with pytest.raises(RapidUnsupportedError, match="confdata"):
        rapid_modules(plan, dataclasses.replace(prog, has_confdata=False, opw=None))


def test_identifiers_and_comments():
    assert rapid_identifier("3D part - v2!") == "Scan_3D_part_v2"
    assert rapid_identifier("tool0") != "tool0" and rapid_identifier("MODULE").lower() != "module"
    assert rapid_identifier("main").lower() != "main"
    assert len(rapid_identifier("x" * 80)) == 32 and rapid_identifier("") == "Scan"
    assert rapid_identifier("Teil Überhang") == "Teil_berhang"
    c = rapid_comment("line1\nline2 \u00e9" + "x" * 200)
    assert "\n" not in c and all(32 <= ord(ch) < 127 for ch in c) and len(c) <= 100


def test_thin_line():
    from scipy.spatial.transform import Rotation

    R = Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_matrix()
    s = np.linspace(0.0, 100.0, 101)
    straight = make_pose(np.repeat(R[None], 101, axis=0), s[:, None] * np.array([1.0, 0.5, 0.0]))
    assert thin_line(straight) == [0, 100]
    bent = straight.copy()
    bent[50:, :3, 3] += (s[50:, None] - 50.0) * np.array([0.0, 0.0, 0.2])  # a kink at pose 50
    assert thin_line(bent) == [0, 50, 100]
    turned = straight.copy()
    turned[60:, :3, :3] = Rotation.from_euler("z", 1.0, degrees=True).as_matrix() @ R
    keep = thin_line(turned)
    assert keep[0] == 0 and keep[-1] == 100 and 59 in keep and 60 in keep
    assert thin_line(straight[:1]) == [0] and thin_line(straight[:2]) == [0, 1]


def test_checker_confdata_agrees_with_the_planner(robot, rng):
    """Two derivations of cfx (the planner's from the OPW angles, the checker's from the wrist
    centre and the lower arm in space) agree on random joints, away from the exact boundaries."""
    from workbench.robot.kinematics import confdata

    Q = rng.uniform(robot.lower, robot.upper, (3000, 6))
    a = np.stack(confdata(Q, robot.opw), axis=1)
    b = np.array([confdata_from_joints(q, robot.opw) for q in Q])
    np.testing.assert_array_equal(a, b)
    assert len(np.unique(a[:, 3])) == 8  # every arm configuration occurs
