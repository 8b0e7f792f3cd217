"""The files of an accepted plan, by name: the same for the command line and the browser."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from workbench.export.csv import program_csv, robot_csv
from workbench.export.report import plan_report, rapid_supported, robot_report
from workbench.plan.pipeline import Plan


def program_files(
    plan: Plan, program: Any | None = None, fill_gaps: dict | None = None
) -> tuple[dict[str, str], list[str]]:
    """``{"plan.json": ..., "program.csv": ..., "program.mod" or "program_*.mod": ...}`` and notes.

    ``program`` is a RobotProgram (or None for the core's outputs only). RAPID is written only for
    ABB robots with confdata and at least one exportable pose; otherwise a note says why.
    ``fill_gaps`` is the gap-filling report (:func:`workbench.sim.gaps.fill_gaps_for_cli`) of a
    plan extended by it, kept in plan.json so that ``workbench simulate`` re-creates the extension.
    """
    report = plan_report(plan)
    if plan.part.brep is not None:  # a STEP/IGES part: its B-rep faces (workbench.export.faces)
        from workbench.export.faces import faces_report

        report["faces"] = faces_report(plan.part, plan)
    if fill_gaps is not None:
        report["fill_gaps"] = fill_gaps
    notes: list[str] = []
    if program is None:
        return {"plan.json": _json(report), "program.csv": program_csv(plan)}, notes
    from workbench.export.rapid import rapid_modules

    report.update(robot_report(program))
    files = {"plan.json": _json(report), "program.csv": robot_csv(plan, program)}
    ok, why = rapid_supported(program)
    if ok and not program.exported.any():
        notes.append("no pose can go into a robot program (none reachable without collision): RAPID not written")
    elif ok:
        files.update(rapid_modules(plan, program, module_name=plan.part.name))
    else:
        notes.append(why)
    return files, notes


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
