"""Safe programs: every exported move re-checked independently (0.1 deg joint sampling, the
clearance), home first and last, a colliding move leaves its line out, and ``workbench plan``
exits 3 when lines are left out."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from workbench.robot.blocks import MOVE_JOINT, MOVE_LINEAR, MOVE_SCAN
from workbench.robot.collision import CollisionWorld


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


def _independent_check(plan, prog, cell, robot) -> list[str]:
    """Every move between consecutive exported rows, and from / to home, sampled at 0.1 deg of the
    largest joint (joint moves) or 1 mm along the line (linear moves, IK from the row's joints),
    checked with the cell's clearance by a fresh collision world. Returns the colliding moves."""
    world = CollisionWorld(
        robot, cell, part_vertices_mm=plan.mesh.vertices, part_faces=plan.mesh.faces, T_base_part=prog.T_base_part
    )
    rows = np.flatnonzero(prog.exported)
    Q = [prog.q_home, *prog.q[rows], prog.q_home]
    kinds = [MOVE_JOINT, *prog.move[rows], MOVE_JOINT]
    bad = []
    for k in range(1, len(Q)):
        qa, qb = Q[k - 1], Q[k]
        if kinds[k] == MOVE_LINEAR:
            i, j = rows[k - 2], rows[k - 1]
            Ta = cell.T_base_part @ prog.T_part_scanner[i]
            Tb = cell.T_base_part @ prog.T_part_scanner[j]
            n = max(2, int(np.ceil(np.linalg.norm(Tb[:3, 3] - Ta[:3, 3]) / 1.0)))
            s = np.linspace(0.0, 1.0, n + 1)
            from scipy.spatial.transform import Rotation, Slerp

            R = Slerp([0, 1], Rotation.from_matrix(np.stack([Ta[:3, :3], Tb[:3, :3]])))(s).as_matrix()
            T = np.tile(np.eye(4), (len(s), 1, 1))
            T[:, :3, :3], T[:, :3, 3] = R, Ta[:3, 3] + s[:, None] * (Tb[:3, 3] - Ta[:3, 3])
            F = T @ np.linalg.inv(cell.T_flange_scanner)
            ik = robot.solve_ik(F, qa)
            assert ik.all_success
            D = ik.q
        elif kinds[k] == MOVE_SCAN:
            D = np.stack([qa, qb])
        else:
            m = max(1, int(np.ceil(np.max(np.abs(qb - qa)) / np.radians(0.1))))
            D = qa + np.linspace(0.0, 1.0, m + 1)[:, None] * (qb - qa)
        res = world.check_poses(D)
        if res.in_collision.any():
            bad.append(f"move {k} ({kinds[k]}): {res.pairs[int(np.flatnonzero(res.in_collision)[0])]}")
    return bad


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
    from workbench.cli import EXIT_LINES_LEFT_OUT, program_exit_code
    from workbench.export.outputs import program_files

    plan, prog = channel
    files, _ = program_files(plan, prog)
    assert program_exit_code(files, prog) == EXIT_LINES_LEFT_OUT == 3
    err = capsys.readouterr().err
    left = prog.counts["lines"] - prog.counts["lines_exported"]
    assert f"{left} of {prog.counts['lines']} scan lines left out" in err
    assert "--placement" in err and "--theta-t" in err
    broken = {**files, "program.mod": files["program.mod"].replace("LOCAL CONST speeddata vApproach", "CONST speeddata vApproach")}
    assert program_exit_code(broken, prog) == 4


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
        if np.allclose(T_b[:3, 3], target, atol=50.0) and not linear:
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
