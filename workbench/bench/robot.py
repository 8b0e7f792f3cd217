"""Throughput of the robot stages for ``workbench bench``: IK poses and collision checks per second,
the stage end to end (:func:`bench_robot`); safe programs (:func:`bench_safety`): every exported
move re-checked at 0.1 deg and the RAPID read for home first and last and no ``Stop``."""

from __future__ import annotations

import time

import numpy as np

from workbench.plan.pipeline import Plan
from workbench.robot.cell import Cell
from workbench.robot.collision import CollisionWorld
from workbench.robot.kinematics import RobotModel, flange_targets
from workbench.robot.program import run_robot_stages


def bench_robot(plan: Plan, cell: Cell, robot: RobotModel | None = None) -> dict[str, float]:
    """Throughput of the robot stage on one plan (for ``workbench bench``).

    ``ik_poses_per_s``: every reachable pose's flange target solved once more by
    :meth:`RobotModel.solve_ik` (the closed form on OPW arms, DLS otherwise), followed pose to pose
    along each layer path (approach, lines, retract, with the transits before it), the
    first pose of each from the joints the stage chose for it (as the stage seeds each layer from
    the arm configurations); ``collision_checks_per_s``: every reachable program pose checked once;
    ``robot_stage_s``: :func:`run_robot_stages` end to end (with its repairs); and the counts of
    the program.
    """
    robot = robot if robot is not None else RobotModel.from_cell(cell)
    t0 = time.perf_counter()
    program = run_robot_stages(plan, cell, robot)
    stage_s = time.perf_counter() - t0
    ok = program.reachable
    F = flange_targets(program.T_base_part, program.T_part_scanner[ok], program.T_flange_scanner)
    out = {
        "poses": float(len(program)),
        "robot_stage_s": stage_s,
        "reachable_fraction": program.reachable_fraction,
        "colliding": float(program.counts["colliding"]),
        "cycle_s": float(program.timing["cycle_s"]),
        "ik_poses_per_s": 0.0,
        "collision_checks_per_s": 0.0,
    }
    if len(F):
        layer = program.layer[ok]
        Q0 = program.q[ok]
        cuts = np.flatnonzero(np.diff(layer) != 0) + 1
        n_ok = 0
        t0 = time.perf_counter()
        for seg in np.split(np.arange(len(F)), cuts):
            n_ok += int(robot.solve_ik(F[seg], Q0[seg[0]]).success.sum())
        dt = time.perf_counter() - t0
        out["ik_poses_per_s"] = len(F) / dt
        out["ik_success_fraction"] = n_ok / len(F)
        world = CollisionWorld(
            robot, cell, part_vertices_mm=plan.mesh.vertices, part_faces=plan.mesh.faces,
            T_base_part=program.T_base_part,
        )  # fmt: skip
        Q = program.q[ok]
        t0 = time.perf_counter()
        world.check_poses(Q)
        out["collision_checks_per_s"] = len(Q) / (time.perf_counter() - t0)
    return out


#: The parts of the safe-program re-check: the benchmark parts, a pocketed part and a U-channel.
SAFETY_PARTS = ("airfoil", "rotary", "freeform", "pocket_block", "u_channel")


def rapid_home_and_stop(files: dict[str, str]) -> list[str]:
    """Problems of the written RAPID modules (``{name: text}``, the ``.mod`` files), read as text
    and apart from our RAPID check: a ``Stop`` anywhere, or ``main`` not starting and ending with
    ``MoveAbsJ jHome`` (its first and last instruction that moves or calls a routine)."""
    import re

    problems = []
    mods = {n: t for n, t in files.items() if n.endswith(".mod")}
    for name, text in mods.items():
        if re.search(r"^\s*Stop\s*[;\\]", text, flags=re.I | re.M):
            problems.append(f"{name}: Stop instruction")
    motion = [t for t in mods.values() if not re.search(r"^MODULE\s+\w+_Log\b", t, flags=re.M)]  # the log: own task
    mains = [re.search(r"PROC main\(\)(.*?)(?:\n\s*ERROR|\n\s*ENDPROC)", t, flags=re.S) for t in motion]
    mains = [m.group(1) for m in mains if m is not None]
    if len(mains) != 1:
        return [*problems, f"{len(mains)} PROC main in the modules (one expected)"]
    setup = re.compile(r"^(ConfJ|ConfL|SingArea|SetDO|AccSet|VelSet|!|\w+\s*:=)", flags=re.I)  # := : data, no move
    body = [s.strip() for s in mains[0].splitlines() if s.strip() and not setup.match(s.strip())]
    home = re.compile(r"^MoveAbsJ\s+jHome\b")
    if not body or not home.match(body[0]) or not home.match(body[-1]):
        problems.append(f"main does not start and end with MoveAbsJ jHome ({body[:1]} ... {body[-1:]})")
    return problems


def rapidchecker_errors(text: str) -> list[str]:
    """rapidchecker's (PyPI) findings on one module's text; [] when clean. ImportError without it."""
    from rapidchecker.cli import check_file

    return [str(e) for e in check_file(text)]


def rapid_check_problems(files: dict[str, str], program, setups=None) -> list[str]:
    """Our RAPID check (:func:`~workbench.export.rapid_check.check_rapid`) and rapidchecker (PyPI,
    each ``.mod`` file on its own) on the written modules; [] when both are clean. Without
    rapidchecker installed its part is one problem saying so. ``setups``: the set-ups the files
    were written for (``program`` is set-up 1's)."""
    from workbench.export.rapid_check import check_rapid

    mods = {n: t for n, t in files.items() if n.endswith(".mod")}
    problems = [f"our check: {p}" for p in check_rapid(mods, program, setups=setups)]
    try:
        for name, text in mods.items():
            problems += [f"rapidchecker {name}: {e}" for e in rapidchecker_errors(text)]
    except ImportError:
        return [*problems, "rapidchecker not installed (pip install rapidchecker)"]
    return problems


def bench_safety(name: str, plan: Plan, cell: Cell, robot: RobotModel, joint_step_deg: float = 0.1) -> dict:
    """The safe-program figures of one plan: the robot stages, the written program's RAPID read as
    text (:func:`rapid_home_and_stop`), and every exported move re-checked at ``joint_step_deg``
    with the clearance (:func:`~workbench.robot.recheck.recheck_moves`)."""
    from workbench.export.outputs import program_files
    from workbench.robot.recheck import recheck_moves

    t0 = time.perf_counter()
    program = run_robot_stages(plan, cell, robot)
    stage_s = time.perf_counter() - t0
    files, _ = program_files(plan, program)
    check = recheck_moves(plan, program, cell, robot, joint_step_deg=joint_step_deg)
    c = program.counts
    return {"part": name, "lines": c["lines"], "lines_exported": c["lines_exported"],
            "lines_occluded": c["lines_occluded"], "moves": check.moves, "samples": check.samples,
            "colliding": list(check.colliding), "ik_failures": list(check.ik_failures),
            "rapid_problems": rapid_home_and_stop(files), "rapid_check": rapid_check_problems(files, program),
            "rapid_modules": sum(n.endswith(".mod") for n in files), "robot_stage_s": stage_s,
            "occlusion_s": program.stats["occlusion_s"], "recheck_s": check.seconds}  # fmt: skip


def safety_lines(rows: list[dict], cell: Cell, joint_step_deg: float = 0.1) -> list[str]:
    """The bench report's table of :func:`bench_safety` rows."""
    lines = [
        "",
        f"## Safe programs re-checked ({cell.name} cell, default placement)",
        "",
        f"Every exported move of the written program (home, the exported rows, home) re-sampled apart from the "
        f"planner's own sweep: joint moves every {joint_step_deg:g} deg of the joint moving most, linear moves every "
        f"1 mm by IK, each checked by a fresh collision world at the cell's {cell.clearance_mm:g} mm clearance; "
        "the RAPID modules read as text for a `Stop` and for `MoveAbsJ jHome` first and last in `main`, and "
        "checked by our RAPID check and by rapidchecker (PyPI), every module (the pose-log task's included). "
        "Occluded: lines left out because their own simulated profiles see less than 5 % of their layer.",
        "",
        "| part | lines exported | occluded | moves | samples | colliding | RAPID (home, Stop) "
        "| RAPID checks (modules) | robot stage s | occlusion check s | re-check s |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        rapid = "; ".join(r["rapid_problems"]) or "ok"
        bad = len(r["colliding"]) + len(r["ik_failures"])
        lines.append(
            f"| {r['part']} | {r['lines_exported']} of {r['lines']} | {r['lines_occluded']} | {r['moves']} "
            f"| {r['samples']} | {bad} | {rapid} | {'; '.join(r['rapid_check']) or 'ok'} ({r['rapid_modules']}) "
            f"| {r['robot_stage_s']:.1f} | {r['occlusion_s']:.2f} "
            f"| {r['recheck_s']:.1f} |"
        )
    return lines
