"""RAPID export of a program in two set-ups: the module structure, our check (and what it catches),
rapidchecker, program.csv's set-up columns, the plan-folder reader, and one set-up = today's files."""

from __future__ import annotations

import csv
import dataclasses
import io
import re

import numpy as np
import pytest

from workbench.bench.robot import rapidchecker_errors
from workbench.errors import WorkbenchError
from workbench.export.csv import ROBOT_CSV_COLUMNS, SETUP_CSV_COLUMNS
from workbench.export.outputs import program_files, write_program_files
from workbench.export.rapid import rapid_modules
from workbench.export.rapid_check import check_rapid
from workbench.frames import make_pose, matrix_from_quat_wxyz, rotation_angle_deg
from workbench.robot.reach import placement_pose, yaw_deg
from workbench.robot.setups import SetUp


@pytest.fixture(scope="module")
def two_setups(cell, robot):
    """The rotary benchmark patch: set-up 1 at the cell's placement runs one layer, set-up 2 with the
    part moved 250 mm and turned 90 deg runs the other (each program masked to its layer)."""
    from workbench.catalog import resolve_part
    from workbench.plan.pipeline import plan_part
    from workbench.robot.program import run_robot_stages

    plan = plan_part(resolve_part("rotary"))
    first = run_robot_stages(plan, cell, robot)
    T0 = cell.T_base_part
    T2 = placement_pose(T0, T0[0, 3], T0[1, 3] - 250.0, yaw_deg(T0) + 90.0)
    second = run_robot_stages(plan, cell, robot, T_base_part=T2)
    layers = sorted(set(first.layer[first.exported].tolist()))
    assert len(layers) == 2 and second.exported.all()
    a = dataclasses.replace(first, exported=first.exported & (first.layer == layers[1]))
    b = dataclasses.replace(second, exported=second.exported & (second.layer == layers[0]))
    setups = [SetUp(1, a, "where the cell file puts it", "runs the lines it reaches"),
              SetUp(2, b, 'x 1600, y -250 mm, rotated 90 deg "second"', "runs the lines set-up 1 leaves out")]  # fmt: skip
    files, notes = program_files(plan, a, setups=setups)
    return plan, setups, files, notes


def _mods(files: dict[str, str]) -> dict[str, str]:
    return {n: t for n, t in files.items() if n.endswith(".mod")}


def _wobj_pose(data: str, name: str) -> np.ndarray:
    m = re.search(rf"PERS wobjdata {name} := \[FALSE,TRUE,\"\",\[\[([^\]]*)\],\[([^\]]*)\]\]", data)
    p, q = ([float(v) for v in g.split(",")] for g in m.groups())
    return make_pose(matrix_from_quat_wxyz(np.array(q)), np.array(p))


def _routine(text: str, name: str) -> list[str]:
    body = text.split(f"  PROC {name}()\n", 1)[1].split("  ENDPROC", 1)[0]
    return [s.strip() for s in body.splitlines()]


def test_two_setups_module_structure(two_setups):
    plan, setups, files, notes = two_setups
    assert notes == [] and list(files) == ["plan.json", "program.csv", "program_data.mod", "program_log.mod", "program.mod"]
    data, text, log = files["program_data.mod"], files["program.mod"], files["program_log.mod"]
    # one work object per set-up, its user frame the set-up's placement
    assert re.findall(r"PERS wobjdata (\w+) :=", data) == ["wobjPart", "wobjSetup2"]
    for s, w in zip(setups, ("wobjPart", "wobjSetup2"), strict=True):
        T = _wobj_pose(data, w)
        assert np.linalg.norm(T[:3, 3] - s.T_base_part[:3, 3]) < 1e-3
        assert rotation_angle_deg(T[:3, :3], s.T_base_part[:3, :3]) < 1e-4
    # each set-up's lines in its own routines, every move with its own work object
    routines = re.findall(r"^  PROC (\w+)\(\)", text, flags=re.M)
    assert routines[0] == "main" and {r.split("_")[0] for r in routines[1:]} == {"Setup1", "Setup2"}
    for r in routines[1:]:
        wobjs = {m for s in _routine(text, r) for m in re.findall(r"\\WObj:=(\w+)", s)}
        assert wobjs == {"wobjPart" if r.startswith("Setup1") else "wobjSetup2"}, r
    # main: home, prompt 1, set-up 1, home, prompt 2 (where the part goes), set-up 2, home
    main = _routine(text, "main")
    steps = [s for s in main if s.startswith(("MoveAbsJ", "TPReadFK", "Setup", "EXIT", "Wbrotary_SetupNo"))]
    kinds = ["home" if s.startswith("MoveAbsJ") else "prompt" if s.startswith("TPReadFK") else
             "exit" if s == "EXIT;" else s.split(" ")[0] if "SetupNo" in s else s.split("_")[0] for s in steps]  # fmt: skip
    assert kinds == ["Wbrotary_SetupNo", "home", "prompt", "exit", "Setup1", "home", "prompt", "exit", "Wbrotary_SetupNo",
                     "Setup2", "home"]
    assert main.index("Wbrotary_SetupNo := 1;") < main.index("Wbrotary_LogOn := TRUE;")
    T2 = setups[1].T_base_part
    assert f'TPWrite "x {T2[0, 3]:.1f} mm, y {T2[1, 3]:.1f} mm, rotated 90.0 deg";' in main
    assert "TPWrite \"x 1600, y -250 mm, rotated 90 deg 'second'\";" in main  # the label, quotes made safe
    k = main.index(next(s for s in main if s.startswith("TPReadFK") and "set-up 2" in s))
    assert main[k + 1 : k + 6] == ["IF nSetupKey <> 1 THEN", "SetDO doScanTrigger, 0;", "Wbrotary_LogOn := FALSE;",
                                   'TPWrite "Set-up 2 not confirmed: the program ends at home";', "EXIT;"]  # fmt: skip
    assert "LOCAL VAR num nSetupKey := 0;" in text
    # the set-ups in the header; the pose log writes the set-up number before the line ID
    assert "! SET-UPS: the part is placed 2 times." in text and "! Set-up 2 (wobjSetup2): x 1600.0 mm" in text
    assert "PERS num Wbrotary_SetupNo := 0;" in data and "PERS num Wbrotary_SetupNo := 0;" in log
    assert '"t_s,setup,line_id,x_mm' in log and '"t_s,state,setup,line_id"' in log
    # line IDs count on over the set-ups
    ids = [int(v) for v in re.findall(r"^\s+Wbrotary_LineId := (\d+);$", text, flags=re.M)]
    assert ids == list(range(len(ids))) and len(ids) == sum(len(s.lines) for s in setups)


def test_two_setups_pass_both_checkers(two_setups):
    plan, setups, files, _ = two_setups
    mods = _mods(files)
    assert check_rapid(mods, setups[0].program, setups=setups) == []
    for name, text in mods.items():
        pytest.importorskip("rapidchecker.cli", reason="rapidchecker (PyPI) is not installed")
        assert rapidchecker_errors(text) == [], name
    # split into modules of a few robtargets: the same checks hold
    split = rapid_modules(plan, setups[0].program, module_name="rotary", max_targets_per_module=12, setups=setups)
    assert "program_main.mod" in split and "program_3.mod" in split
    assert check_rapid(split, setups[0].program, setups=setups) == []
    assert rapidchecker_errors(split["program_main.mod"]) == []  # the new part; the others are program.mod's texts
    # read as a one-placement program, the modules are wrong
    assert check_rapid(mods, setups[0].program)


def _edit(files, name, old, new):
    text = files[name]
    assert old in text, old
    return {**_mods(files), name: text.replace(old, new, 1)}


MUTATIONS = {
    "no home between set-ups": ("program.mod", "    MoveAbsJ jHome\\NoEOffs, vTransit, fine, tScanner \\WObj:=wobjPart;\n"
                                "    Wbrotary_LineId := -1;\n", "    Wbrotary_LineId := -1;\n", "not at home"),
    "set-up 2 moves in set-up 1's work object": ("program.mod", "z10, tScanner \\WObj:=wobjSetup2;",
                                                 "z10, tScanner \\WObj:=wobjPart;", "work object"),
    "work object at the wrong place": ("program_data.mod", '"",[[1600,-250,600]', '"",[[1600,-240,600]', "user frame"),
    "prompt names the wrong place": ("program.mod", 'TPWrite "x 1600.0 mm, y -250.0 mm', 'TPWrite "x 1600.0 mm, y 250.0 mm',
                                     "says x 1600, y 250"),
    "prompt not waited for": ("program.mod", "TPReadFK nSetupKey, \"Part in place for set-up 2?\"",
                              "TPWrite \"Part in place for set-up 2?\"", "operator prompts"),
    "confirmation not checked": ("program.mod", "    IF nSetupKey <> 1 THEN\n      SetDO doScanTrigger, 0;\n      Wbrotary_LogOn := FALSE;\n      TPWrite "
                                 "\"Set-up 2 not confirmed: the program ends at home\";\n      EXIT;\n    ENDIF\n", "",
                                 "answer check"),
    "set-up number not logged": ("program.mod", "    Wbrotary_SetupNo := 2;\n", "", "SetupNo is not set to 2"),
    "last home in set-up 1's work object": ("program.mod", "MoveAbsJ jHome\\NoEOffs, vTransit, fine, tScanner \\WObj:=wobjSetup2;",
                                            "MoveAbsJ jHome\\NoEOffs, vTransit, fine, tScanner \\WObj:=wobjPart;",
                                            "home move after set-up 2's routines uses wobjPart"),
    "log without the set-up": ("program_log.mod", 'NumToStr(Wbrotary_SetupNo, 0) + "," + ', "", "set-up number"),
}  # fmt: skip


@pytest.mark.parametrize("what", list(MUTATIONS))
def test_our_check_catches_setup_mistakes(two_setups, what):
    _, setups, files, _ = two_setups
    name, old, new, expect = MUTATIONS[what]
    problems = check_rapid(_edit(files, name, old, new), setups[0].program, setups=setups)
    assert any(expect in p for p in problems), problems


def test_our_check_catches_a_routine_of_the_wrong_setup(two_setups):
    _, setups, files, _ = two_setups
    main = _routine(files["program.mod"], "main")
    first2 = next(s for s in main if s.startswith("Setup2_"))
    first1 = next(s for s in main if s.startswith("Setup1_"))
    swapped = _edit(files, "program.mod", f"    {first1}\n", f"    {first1}\n    {first2}\n")  # set-up 2's lines in set-up 1
    problems = check_rapid(swapped, setups[0].program, setups=setups)
    assert any("work objects" in p for p in problems), problems


def test_our_check_catches_a_target_of_the_wrong_setup(two_setups):
    _, setups, files, _ = two_setups
    text = files["program.mod"]
    routines = re.findall(r"^  PROC (Setup\d_\w+)\(\)", text, flags=re.M)
    # A move of set-up 2 (a joint move, or a straight one between layers) aimed at a target of set-up 1.
    instr, mine = next(re.search(r"(Move[JL]) (p\w+),", s).groups() for r in routines if r.startswith("Setup2")
                       for s in _routine(text, r) if s.startswith(("MoveJ", "MoveL")))  # fmt: skip
    other = next(re.search(r"Move[JL] (p\w+),", s).group(1) for r in routines if r.startswith("Setup1")
                 for s in _routine(text, r) if s.startswith(("MoveJ", "MoveL")))  # fmt: skip
    wrong = _edit(files, "program.mod", f"{instr} {mine},", f"{instr} {other},")
    problems = check_rapid(wrong, setups[0].program, setups=setups)
    assert any("robtargets of another set-up" in p and other in p for p in problems), problems


def test_setups_program_csv(two_setups):
    plan, setups, files, _ = two_setups
    rows = list(csv.DictReader(io.StringIO(files["program.csv"])))
    assert tuple(rows[0]) == SETUP_CSV_COLUMNS and SETUP_CSV_COLUMNS[: len(ROBOT_CSV_COLUMNS)] == ROBOT_CSV_COLUMNS
    a, b = (s.program for s in setups)
    assert [int(r["seq"]) for r in rows] == list(range(len(a) + len(b)))
    setup = np.array([int(r["setup"]) for r in rows])
    exported = np.array([int(r["exported"]) for r in rows], dtype=bool)
    assert (setup[: len(a)] == 1).all() and (setup[len(a) :] == 2).all()
    np.testing.assert_array_equal(exported, np.r_[a.exported, b.exported])
    # set-up 2's joints are its own program's, at its placement
    j1 = np.array([float(r["j1_deg"]) for r in rows[len(a) :]])
    np.testing.assert_allclose(j1, np.degrees(b.q[:, 0]), atol=1e-5)
    # the RAPID robtargets are the exported rows' seq, each with its set-up's pose
    names = re.findall(r"LOCAL CONST robtarget p[ASRTDIO](\d+) ", files["program.mod"])
    assert names and all(exported[int(n)] for n in names)
    assert {int(setup[int(n)]) for n in names} == {1, 2}
    # plan.json records each set-up
    import json

    doc = json.loads(files["plan.json"])
    assert [s["work_object"] for s in doc["placement"]["setups"]] == ["wobjPart", "wobjSetup2"]
    assert doc["placement"]["setups"][1]["csv_seq"] == [len(a), len(a) + len(b)] and doc["placement"]["setups"][1]["rz_deg"] == pytest.approx(90.0)
    assert doc["placement"]["setups"][1]["lines_count"] == len(setups[1].lines)


def test_lines_no_setup_runs_are_listed(two_setups):
    plan, setups, _, _ = two_setups
    b = setups[1].program
    scan = b.exported & (b.trigger == 1)
    first = min(zip(b.layer[scan].tolist(), b.line[scan].tolist(), strict=True))
    last = max(i for i in np.flatnonzero(b.exported) if (b.layer[i], b.line[i]) == first)
    mask = b.exported.copy()
    mask[last + 1 :] = False  # set-up 2 runs its first line only
    fewer = [setups[0], dataclasses.replace(setups[1], program=dataclasses.replace(b, exported=mask))]
    mods = rapid_modules(plan, setups[0].program, module_name="rotary", setups=fewer)
    assert check_rapid(mods, setups[0].program, setups=fewer) == []
    left = len(setups[1].lines) - 1
    L = plan.layers.layers[first[0]]
    assert f"! LEFT OUT ({left}), run by no set-up" in mods["program.mod"]
    assert f"R{L.region} L{L.index} line {first[1] + 1}" in mods["program.mod"]


def test_one_setup_is_the_single_placement_export(two_setups):
    plan, setups, _, _ = two_setups
    program = setups[0].program
    today = program_files(plan, program)
    assert program_files(plan, program, setups=[setups[0]]) == today
    assert program_files(plan, program, setups=None) == today
    assert "setup" not in today[0]["program.csv"].splitlines()[0].split(",")
    assert "wobjSetup" not in "".join(today[0].values()) and "TPReadFK" not in today[0]["program.mod"]


def test_bad_setups_are_refused(two_setups):
    plan, setups, _, _ = two_setups
    a, b = setups
    with pytest.raises(WorkbenchError, match="setups\\[0\\].program is program"):
        program_files(plan, b.program, setups=setups)
    with pytest.raises(WorkbenchError, match="numbered 1, 2"):
        program_files(plan, a.program, setups=[a, dataclasses.replace(b, number=3)])
    empty = dataclasses.replace(b, program=dataclasses.replace(b.program, exported=np.zeros_like(b.program.exported)))
    with pytest.raises(WorkbenchError, match="set-up 2 runs no pose"):
        program_files(plan, a.program, setups=[a, empty])


def test_plan_folder_reads_a_setups_program_csv(two_setups, tmp_path):
    from workbench.export.plan_folder import program_csv_columns, read_plan_folder

    _, setups, files, _ = two_setups
    write_program_files(files, tmp_path)
    cols = program_csv_columns(tmp_path / "program.csv", ("setup", "exported"))
    n1 = len(setups[0].program)
    np.testing.assert_array_equal(cols["setup"], np.r_[np.ones(n1), np.full(len(setups[1].program), 2.0)])
    folder = read_plan_folder(tmp_path)  # re-creates set-up 1 and matches it against its rows
    assert len(folder.program) == n1 and folder.setup_of_row.tolist() == cols["setup"].astype(int).tolist()
    assert folder.doc["placement"]["setups"][1]["work_object"] == "wobjSetup2"
