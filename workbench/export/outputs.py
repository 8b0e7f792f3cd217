"""The files of an accepted plan, by name: the same for the command line and the browser."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from workbench.errors import WorkbenchError
from workbench.export.csv import program_csv, robot_csv, setups_csv
from workbench.export.report import plan_report, rapid_supported, robot_report
from workbench.plan.pipeline import Plan

if TYPE_CHECKING:
    from workbench.robot.setups import SetUp


def program_files(
    plan: Plan,
    program: Any | None = None,
    fill_gaps: dict | None = None,
    placement: dict | None = None,
    setups: Sequence[SetUp] | None = None,
) -> tuple[dict[str, str], list[str]]:
    """``{"plan.json": ..., "program.csv": ..., "program.mod" or "program_*.mod": ...}`` and notes.

    ``program`` is a RobotProgram (or None for the core's outputs only). RAPID is written only for
    ABB robots with confdata and at least one exportable pose; otherwise a note says why.
    ``fill_gaps`` is the gap-filling report (:func:`workbench.sim.gaps.fill_gaps_for_cli`) of a
    plan extended by it, kept in plan.json so that ``workbench simulate`` re-creates the extension.
    ``placement`` is the record of where the part was put and why (``workbench plan``), kept in
    plan.json beside ``frames.T_base_part`` (the placement the program and RAPID's wobjPart use).
    ``setups``: two or more :class:`~workbench.robot.setups.SetUp` (``setups[0].program`` is
    ``program``) make one RAPID program that runs them all, a program.csv with every set-up's rows
    (:func:`~workbench.export.csv.setups_csv`) and plan.json's ``setups``; one set-up or None:
    the single-placement files.
    """
    report = plan_report(plan)
    if plan.part.brep is not None:  # a STEP/IGES part: its B-rep faces (workbench.export.faces)
        from workbench.export.faces import faces_report

        report["faces"] = faces_report(plan.part, plan)
    if fill_gaps is not None:
        report["fill_gaps"] = fill_gaps
    notes: list[str] = []
    if program is None:
        if setups:
            raise WorkbenchError("set-ups need a robot program: pass the program of set-up 1 too")
        return {"plan.json": _json(report), "program.csv": program_csv(plan)}, notes
    from workbench.export.rapid import rapid_modules
    from workbench.export.rapid_setups import setup_exports

    report.update(robot_report(program))
    if placement is not None:
        report["placement"] = placement
    runs = setup_exports(program, setups, "wobjPart")
    multi = len(runs) > 1
    if multi:  # plan.json placement.setups: the set-ups' records with the export's facts added
        from workbench.robot.setups import setups_record

        records = [{**rec, **_export_facts(s)} for rec, s in zip(setups_record(setups), runs, strict=True)]
        report["placement"] = {**(placement or {}), "setups": records}
    csv = setups_csv(plan, setups) if multi else robot_csv(plan, program)
    files = {"plan.json": _json(report), "program.csv": csv}
    ok, why = rapid_supported(program)
    if ok and not any(s.program.exported.any() for s in runs):
        notes.append("no pose can go into a robot program (none reachable without collision): RAPID not written")
    elif ok:
        files.update(rapid_modules(plan, program, module_name=plan.part.name, setups=setups if multi else None))
    else:
        notes.append(why)
    return files, notes


def _export_facts(s: Any) -> dict:
    """What the export adds to a set-up's record: its work object, poses, program.csv rows and problems."""
    p = s.program
    return {
        "work_object": s.wobj, "poses_exported": int(np.count_nonzero(p.exported)), "csv_seq": [s.row0, s.row0 + len(p)],
        "unreachable_lines": [dict(r) for r in p.unreachable_lines], "problems": list(p.unreachable),
    }  # fmt: skip


def _json(report: dict) -> str:
    return json.dumps(report, indent=1) + "\n"


def write_program_files(files: dict[str, str], out_dir: Path) -> list[Path]:
    """Write the files into ``out_dir`` (created), removing RAPID modules of an earlier run."""
    out_dir.mkdir(parents=True, exist_ok=True)
    for stale in out_dir.glob("program*.mod"):
        stale.unlink()
    written = []
    for name, text in files.items():
        (out_dir / name).write_text(text)
        written.append(out_dir / name)
    return written
