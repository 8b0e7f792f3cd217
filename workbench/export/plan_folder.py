"""Reading a plan folder back: the inverse of :func:`workbench.export.outputs.write_program_files`.

``read_plan_folder(DIR)`` takes plan.json and program.csv as ``workbench plan`` wrote them and
re-creates the Plan, the RobotProgram and the Cell: the part from ``part.file`` (a path, or
``embedded:NAME``) with its ``units`` and ``scale``, the ScanParams from ``params``, the planner
from ``method.planner``, the cell (the file plan.json names, or ``cell_path``) with the plan's URDF
and ``frames`` (T_flange_scanner, T_base_part), and the ``--fill-gaps`` extension when plan.json has
a ``fill_gaps`` entry. The result must match program.csv (pose count and positions), else
PlanFolderError. A program in several set-ups (program.csv's ``setup`` column, plan.json's
``setups``): the program re-created is set-up 1's (``frames.T_base_part``), matched against the
rows of set-up 1; ``PlanFolder.setup_of_row`` says which set-up each row belongs to. The further
set-ups of ``placement.setups`` are re-created too (``PlanFolder.setups``): the robot stages at
each set-up's ``T_base_part`` on only its lines, which must export exactly those lines.

Import direction: ``sim`` reads plan folders through this module (sim may import export); export
never imports sim. The gap-filling extension is the simulator's, so the caller passes it in as
``extend`` (``workbench.sim.gaps.fill_gaps_for_cli``).
"""

from __future__ import annotations

import csv
import json
from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from workbench.catalog import resolve_part
from workbench.errors import WorkbenchError
from workbench.params import ScanParams
from workbench.plan.alternatives import METHODS, plan
from workbench.plan.pipeline import Plan
from workbench.robot.cell import Cell, cell_for_urdf, load_cell
from workbench.robot.program import RobotProgram, run_robot_stages
from workbench.robot.setups import SetUp

#: (plan, program, cell, target coverage 0..1, max rounds) -> (plan, program, report): the gap filling.
#: (plan, program, cell, target, max_rounds, setups=the set-ups the gaps were filled over or None) ->
#: (plan, program, ...): :func:`workbench.sim.gaps.fill_gaps_for_cli`.
Extend = Callable[..., tuple]


class PlanFolderError(WorkbenchError):
    """A plan folder cannot be read back (missing files, a plan that does not re-create)."""


@dataclass(frozen=True)
class PlanFolder:
    """A plan folder read back: the re-created Plan, its RobotProgram (set-up 1's), the Cell,
    plan.json as a dict and ``setup_of_row`` (n,) int: the set-up (1-based) of each program.csv row
    (all 1 for a program in one placement)."""

    plan: Plan
    program: RobotProgram
    cell: Cell
    doc: dict
    setup_of_row: np.ndarray
    setups: tuple[SetUp, ...] = ()


def _part_spec(source: str, plan_dir: Path, plan_json: Path) -> str:
    """plan.json's ``part.file`` -> a spec for :func:`resolve_part` (an embedded name or an existing file;
    a file that moved is looked for in the plan folder)."""
    if source.startswith("embedded:"):
        return source.split(":", 1)[1]
    spec = source if Path(source).exists() else str(plan_dir / Path(source).name)
    if not Path(spec).exists():
        raise PlanFolderError(f"the part file {source} named in {plan_json} is gone: put it back or re-plan")
    return spec


def _cell(doc: dict, plan_json: Path, cell_path: str | None) -> Cell:
    """The cell of plan.json (``robot.cell``, ``robot.urdf``, ``frames``), or ``cell_path`` instead of its file."""
    frames = doc["frames"]
    try:
        T_base_part = np.array(frames["T_base_part"], dtype=float).reshape(4, 4)
        T_flange_scanner = np.array(frames["T_flange_scanner"], dtype=float).reshape(4, 4)
    except (KeyError, TypeError, ValueError):
        raise PlanFolderError(f"{plan_json}: frames.T_base_part / T_flange_scanner must be 4x4 matrices") from None
    robot_doc = doc.get("robot") or {}
    if cell_path is None and robot_doc.get("cell") and Path(robot_doc["cell"]).is_file():
        cell_path = robot_doc["cell"]  # the cell file the plan was made with
    cell = load_cell(cell_path) if cell_path else load_cell()
    urdf = robot_doc.get("urdf")
    if urdf and Path(urdf).resolve() != Path(cell.urdf_path).resolve():
        if not Path(urdf).is_file():
            raise PlanFolderError(f"the robot URDF {urdf} named in {plan_json} is gone")
        cell = cell_for_urdf(urdf, robot_doc.get("tool_frame") or "tool0", base=cell)
    riser = float((doc.get("placement") or {}).get("riser_mm") or 0.0)  # set-up 1 on a riser
    return cell.replace(T_flange_scanner=T_flange_scanner, T_base_part=T_base_part, riser_mm=riser)


def read_plan_folder(plan_dir: str | Path, cell_path: str | None = None, extend: Extend | None = None) -> PlanFolder:
    """Re-create the plan and robot program of a folder written by ``workbench plan``.

    ``cell_path`` replaces the cell file plan.json names; ``extend`` is the gap filling, needed when
    the plan was made with ``--fill-gaps``. Raises PlanFolderError for missing or inconsistent files.
    """
    d = Path(plan_dir)
    plan_json, program_csv = d / "plan.json", d / "program.csv"
    if not d.is_dir():
        raise PlanFolderError(f"{d} is not a folder: give the output folder of `workbench plan`")
    for f in (plan_json, program_csv):
        if not f.is_file():
            raise PlanFolderError(f"{f} not found: run `workbench plan PART --out {d}` first")
    try:
        doc = json.loads(plan_json.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise PlanFolderError(f"{plan_json} is not valid JSON: {exc}") from None
    part_doc = doc.get("part") or {}
    source = part_doc.get("file")
    if not source:
        raise PlanFolderError(f"{plan_json} does not name the part file (part.file): re-plan the part")
    if "frames" not in doc or "robot" not in doc:
        raise PlanFolderError(
            f"{plan_json} has no robot program (planned with --robot none?): re-plan with a robot to simulate it"
        )
    spec = _part_spec(source, d, plan_json)
    cad = (doc.get("faces") or {}).get("source") or {}  # a STEP/IGES part: same tessellation and solid
    planned = cad.get("solids_planned", [])
    part = resolve_part(spec, units=part_doc.get("units", "mm"), scale=float(part_doc.get("scale", 1.0)),
                        tolerance_mm=cad.get("tolerance_mm"),
                        solid=planned[0] if cad.get("solids", 1) > 1 and len(planned) == 1 else None)  # fmt: skip
    known = {f.name for f in fields(ScanParams)}
    params = ScanParams(**{k: v for k, v in (doc.get("params") or {}).items() if k in known})
    cell = _cell(doc, plan_json, cell_path)
    planner = (doc.get("method") or {}).get("planner", "article")
    if planner not in METHODS:
        raise PlanFolderError(f"{plan_json}: unknown planner {planner!r} (method.planner); re-plan the part")
    the_plan = plan(part, params, planner)
    program = run_robot_stages(the_plan, cell, T_base_part=cell.T_base_part)
    gaps = doc.get("fill_gaps")
    if isinstance(gaps, dict) and gaps.get("target") is not None:
        if extend is None:
            raise PlanFolderError(f"{plan_json} was planned with --fill-gaps: re-creating it needs the gap filling")
        given = _setups({"placement": {"setups": gaps["setups_in"]}}, the_plan, cell, program, plan_json) \
            if gaps.get("setups_in") else None  # the set-ups the gaps were filled over (what none measured)
        the_plan, program, *_ = extend(the_plan, program, cell, float(gaps["target"]), int(gaps.get("max_rounds", 5)),
                                       setups=given)  # fmt: skip
    columns = program_csv_columns(program_csv, ("x_mm", "y_mm", "z_mm", "setup"))
    setup_of_row = np.nan_to_num(columns["setup"], nan=1.0).astype(int)  # no column: one placement
    rows = np.stack([columns[c] for c in ("x_mm", "y_mm", "z_mm")], axis=1)[setup_of_row == 1]
    if len(rows) != len(program):
        raise PlanFolderError(
            f"the plan in {d} does not re-create: program.csv has {len(rows)} poses{' in set-up 1' if setup_of_row.max(initial=1) > 1 else ''}, the re-planned program "
            f"{len(program)} (edited files, another cell, or another workbench version?); re-plan the part"
        )
    if len(rows) and np.isfinite(rows).all():
        gap = float(np.abs(rows - program.T_part_scanner[:, :3, 3]).max())
        if gap > 0.01:
            raise PlanFolderError(
                f"the plan in {d} does not re-create: the re-planned poses differ from program.csv by up to "
                f"{gap:.3g} mm; re-plan the part"
            )
    return PlanFolder(plan=the_plan, program=program, cell=cell, doc=doc, setup_of_row=setup_of_row,
                      setups=_setups(doc, the_plan, cell, program, plan_json))  # fmt: skip


def _setups(doc: dict, the_plan: Plan, cell: Cell, program: RobotProgram, plan_json: Path) -> tuple[SetUp, ...]:
    """The set-ups of plan.json's ``placement.setups`` re-created (set-up 1: ``program``)."""
    records = (doc.get("placement") or {}).get("setups") or []
    first = records[0] if records else {}
    out = [SetUp(1, program, first.get("label", ""), first.get("reason", ""))]
    for rec in records[1:]:
        try:
            T = np.array(rec["T_base_part"], dtype=float).reshape(4, 4)
            lines = frozenset((int(a), int(b)) for a, b in rec["lines"])
            number = int(rec["number"])
        except (KeyError, TypeError, ValueError):
            raise PlanFolderError(f"{plan_json}: placement.setups needs number, T_base_part (4x4) and lines "
                                  "([layer, line] pairs) per set-up; re-plan the part") from None  # fmt: skip
        riser = cell.replace(riser_mm=float(rec.get("riser_mm") or 0.0))
        setup = SetUp(number, run_robot_stages(the_plan, riser, T_base_part=T, only_lines=lines),
                      rec.get("label", ""), rec.get("reason", ""))  # fmt: skip
        if setup.lines != lines:
            raise PlanFolderError(f"the plan in {plan_json.parent} does not re-create: set-up {number} exports "
                                  f"{len(setup.lines)} scan lines, plan.json names {len(lines)}; re-plan the part")  # fmt: skip
        out.append(setup)
    return tuple(out)


def program_csv_positions(path: str | Path) -> np.ndarray:
    """Scanner positions (n, 3) mm of program.csv's rows (columns x_mm, y_mm, z_mm; NaN where missing)."""
    columns = program_csv_columns(path, ("x_mm", "y_mm", "z_mm"))
    return np.stack([columns[c] for c in ("x_mm", "y_mm", "z_mm")], axis=1).reshape(-1, 3)


def program_csv_columns(path: str | Path, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Numeric columns of program.csv by name: (n,) float per name, NaN where the column is missing
    (e.g. ``setup``, absent from a one-placement file) and on a row with a value that is not a number."""
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        try:
            header = next(reader)
        except StopIteration:
            return {c: np.zeros(0) for c in names}
        cols = [header.index(c) if c in header else -1 for c in names]
        out = []
        for row in reader:
            if not row:
                continue
            try:
                out.append([float(row[c]) if c >= 0 else np.nan for c in cols])
            except (ValueError, IndexError):
                out.append([np.nan] * len(cols))
    table = np.asarray(out, dtype=float).reshape(-1, len(names))
    return {c: table[:, j] for j, c in enumerate(names)}
