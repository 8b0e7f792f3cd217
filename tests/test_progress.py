"""The one progress helper (workbench/progress.py): silent in pipes, a bar on a terminal, and the
long work (robot stages, simulation) reporting through it."""

from __future__ import annotations

import io

import numpy as np

from workbench.progress import TerminalProgress, terminal_progress


class FakeTty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_quiet_in_pipes_and_a_bar_on_a_terminal():
    pipe = io.StringIO()
    with terminal_progress(pipe) as progress:
        progress(0.5, "robot stages")
    assert pipe.getvalue() == ""
    tty = FakeTty()
    bar = TerminalProgress(tty, interval_s=0.0)
    bar(0.25, "robot stages: layer 1 of 4")
    bar(1.0, "robot stages: layer 4 of 4")
    out = tty.getvalue()
    assert "robot stages: layer 1 of 4" in out and " 25%" in out and "100%" in out and out.startswith("\r")
    bar.close()
    assert tty.getvalue().endswith("\r")


def test_robot_stages_and_simulation_report_progress(bench_plans):
    from workbench.robot.cell import load_cell
    from workbench.robot.program import run_robot_stages
    from workbench.sim.scanner import simulate_program

    plan = bench_plans["rotary"]
    heard: list[tuple[float, str]] = []
    program = run_robot_stages(plan, load_cell(), progress=lambda f, label: heard.append((f, label)))
    fractions = [f for f, _ in heard]
    assert len(heard) >= 2 and fractions == sorted(fractions) and 0.0 <= fractions[0] < fractions[-1] <= 1.0
    assert all(label.startswith("robot stages") for _, label in heard)
    sim: list[float] = []
    simulate_program(program, plan.mesh, params=plan.params, progress=lambda f, label: sim.append(f))
    assert sim and sim[0] == 0.0 and np.all(np.diff(sim) > 0) and sim[-1] < 1.0
