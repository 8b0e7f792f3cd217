"""Safe programs: every exported move re-checked independently (0.1 deg joint sampling, the
clearance), home first and last, a colliding move leaves its line out, and ``workbench plan``
exits 3 when lines are left out."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from workbench.bench.robot import rapid_check_problems, rapid_home_and_stop
from workbench.robot.recheck import recheck_moves


def _box_channel(length: float = 200.0) -> tuple[np.ndarray, np.ndarray]:
    """A U-channel: 140 wide, 90 high, 8 mm walls on a 10 mm base, ``length`` along x (mm)."""
    W, H, wall, base = 140.0, 90.0, 8.0, 10.0
    boxes = []
    for size, c in [((length, W, base), (0, 0, base / 2)), ((length, wall, H), (0, -(W - wall) / 2, H / 2)),
                    ((length, wall, H), (0, (W - wall) / 2, H / 2))]:  # fmt: skip
        b = trimesh.creation.box(size)
        b.apply_translation(c)
        boxes.append(b)
    u = trimesh.boolean.union(boxes, engine="manifold")
    return np.asarray(u.vertices), np.asarray(u.faces)


@pytest.fixture(scope="module")
def channel(cell, robot):
    """(plan, program) of the box channel in the default cell."""
    from workbench.part import part_from_arrays
    from workbench.plan.pipeline import plan_part
    from workbench.robot.program import run_robot_stages

    v, f = _box_channel()
    plan = plan_part(part_from_arrays(v, f, name="box_channel"))
    return plan, run_robot_stages(plan, cell, robot)


def _independent_check(plan, prog, cell, robot, joint_step_deg: float = 0.1) -> list[str]:
    """Every move between consecutive exported rows, and from / to home, sampled at 0.1 deg of the
    largest joint (joint moves) or 1 mm along the line (linear moves, IK from the row's joints),
    checked with the cell's clearance by a fresh collision world. Returns the colliding moves."""
    check = recheck_moves(plan, prog, cell, robot, joint_step_deg=joint_step_deg)
    assert check.moves == int(prog.exported.sum()) + 1 and check.samples > check.moves
    return [*check.colliding, *check.ik_failures]


def test_channel_program_leaves_lines_out_and_exports_nothing_colliding(channel, cell, robot):
    plan, prog = channel
    assert 0 < prog.counts["lines_exported"] < prog.counts["lines"]
    assert len(prog.unreachable_lines) == prog.counts["lines"] - prog.counts["lines_exported"]
    assert not (prog.exported & (prog.in_collision | prog.motion_collision)).any()
    np.testing.assert_allclose(prog.q_home, cell.q_home)
    assert _independent_check(plan, prog, cell, robot) == []


def test_benchmark_program_moves_are_free_at_fine_sampling(bench_programs, bench_robot_plans, cell, robot):
    plan, prog = bench_robot_plans["rotary"], bench_programs["rotary"]
    assert prog.counts["lines_exported"] == prog.counts["lines"]
    for name, program in bench_programs.items():  # the cable-wrap limits hold on every exported pose
        q = np.degrees(program.q[program.exported])
        assert np.all(np.abs(q[:, 3]) <= 180.0 + 1e-6) and np.all(np.abs(q[:, 5]) <= 200.0 + 1e-6), name
    assert _independent_check(plan, prog, cell, robot) == []


def test_plan_exit_code_says_what_was_left_out(channel, capsys):
    import json

    from workbench.cli import program_exit_code
    from workbench.errors import EXIT_INCOMPLETE, EXIT_RAPID_CHECK
    from workbench.export.outputs import program_files

    plan, prog = channel
    files, _ = program_files(plan, prog)
    report = json.loads(files["plan.json"])
    assert program_exit_code(files, prog, report) == EXIT_INCOMPLETE == 3
    captured = capsys.readouterr()
    left = prog.counts["lines"] - prog.counts["lines_exported"]
    assert f"{left} of {prog.counts['lines']} scan lines" in captured.err
    assert "--placement" in captured.out and "--theta-t" in captured.out
    broken = {**files, "program.mod": files["program.mod"].replace("LOCAL CONST speeddata vApproach", "CONST speeddata vApproach")}
    assert program_exit_code(broken, prog, report) == EXIT_RAPID_CHECK == 4


def test_a_move_that_collides_leaves_its_line_out(monkeypatch, bench_robot_plans, cell, robot):
    """When the move into a line collides and no detour clears it, that line (with its approach)
    is left out and reported, and the move from the line before straight to the next is checked."""
    import workbench.robot.transits as transits
    from workbench.robot.program import run_robot_stages

    plan = bench_robot_plans["rotary"]
    real = transits.check_move

    def fake_check(solver, T_a, T_b, q_a, q_b, linear):
        mtype, res = real(solver, T_a, T_b, q_a, q_b, linear)
        target = plan.path.positions[approach_2]
        if np.allclose(T_b[:3, 3], target, atol=1e-6):  # the move into that approach pose, straight or not
            return mtype, type(res)(True, 0, 0, (("link_5", "fixture"),), res.q)
        return mtype, res

    approaches = np.flatnonzero(plan.path.kind == 0)
    approach_2 = int(approaches[1])  # the second layer's approach
    monkeypatch.setattr(transits, "check_move", fake_check)
    monkeypatch.setattr(transits, "detour", lambda *a, **k: None)
    prog = run_robot_stages(plan, cell, robot)
    assert prog.counts["lines_exported"] == prog.counts["lines"] - 1
    (rec,) = prog.unreachable_lines
    assert "would collide (link_5-fixture) and no detour clears it" in rec["reason"]
    assert not prog.exported[prog.path_index == approach_2].any()
    assert prog.motion_collision[prog.path_index == approach_2].all()


@pytest.fixture(scope="module", params=["pocket_block", "u_channel"])
def machined_program(request, cell, robot):
    """(plan, program) of a pocketed part and a U-channel of the machined suite: 10 mm step, regions
    of 1500 mm^2 and more, so the robot stages take seconds (the bench runs them at full size)."""
    from workbench.catalog import resolve_part
    from workbench.params import ScanParams
    from workbench.plan.pipeline import plan_part
    from workbench.robot.program import run_robot_stages

    plan = plan_part(resolve_part(request.param), ScanParams(step_mm=10.0, min_region_mm2=1500.0))
    return plan, run_robot_stages(plan, cell, robot)


def test_machined_programs_are_free_at_fine_sampling_and_start_and_end_at_home(machined_program, cell, robot):
    """Pocket and U-channel: lines are exported, none of their moves collides at 0.1 deg joint
    sampling with the clearance, and the RAPID written starts and ends with MoveAbsJ jHome and
    holds no Stop."""
    from workbench.export.outputs import program_files

    plan, prog = machined_program
    assert prog.counts["lines_exported"] >= 1
    assert not (prog.exported & (prog.in_collision | prog.motion_collision | prog.occluded)).any()
    assert _independent_check(plan, prog, cell, robot) == []
    files, _ = program_files(plan, prog)
    assert rapid_home_and_stop(files) == []
    mod = files["program.mod"]
    stop = mod.replace("    TriggIO trOn", "    Stop;\n    TriggIO trOn", 1)
    assert rapid_home_and_stop({**files, "program.mod": stop}) == ["program.mod: Stop instruction"]
    cut = mod.rindex("    MoveAbsJ jHome")  # main's last line: the way home
    no_home = mod[:cut] + mod[mod.index("\n", cut) + 1:]
    (problem,) = rapid_home_and_stop({**files, "program.mod": no_home})
    assert problem.startswith("main does not start and end with MoveAbsJ jHome")
    # The bench's RAPID checks (ours and rapidchecker) on every module: clean, and a broken one found.
    pytest.importorskip("rapidchecker")
    assert rapid_check_problems(files, prog) == []
    broken = rapid_check_problems({**files, "program.mod": mod.replace("ENDPROC", "", 1)}, prog)
    assert any(p.startswith("rapidchecker program.mod") for p in broken)


def test_a_real_u_channel_is_safe_too(cell, robot):
    """A U-channel among the real meshes (../shared/parts-real, or $WORKBENCH_REAL_MESHES), when
    there is one: the same checks. Skipped when there is none."""
    from workbench.bench.common import load_real_parts
    from workbench.catalog import default_real_meshes_dir
    from workbench.export.outputs import program_files
    from workbench.params import ScanParams
    from workbench.plan.pipeline import plan_part
    from workbench.robot.program import run_robot_stages

    parts, _ = load_real_parts(default_real_meshes_dir())
    channels = {n: p for n, p in parts.items() if "channel" in n.lower().replace("-", "_")}
    if not channels:
        pytest.skip("no U-channel among the real meshes")
    for name, part in channels.items():
        plan = plan_part(part, ScanParams(step_mm=10.0, min_region_mm2=1500.0))
        prog = run_robot_stages(plan, cell, robot)
        assert _independent_check(plan, prog, cell, robot) == [], name
        assert rapid_home_and_stop(program_files(plan, prog)[0]) == [], name
