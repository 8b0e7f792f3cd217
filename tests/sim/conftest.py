"""Fixtures of the simulation tests: the IRB 6640 cell, the benchmark programs and their scans."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

_HERE = Path(__file__).resolve().parent
for p in (str(_HERE.parents[1]), str(_HERE)):  # the package need not be installed; sim_support importable
    if p not in sys.path:
        sys.path.insert(0, p)

BENCH = ("airfoil", "rotary", "freeform")


@pytest.fixture(scope="session")
def programs(cell, robot):
    """{name: (plan, program)} of the benchmark parts with default parameters in the default cell."""
    from workbench.catalog import resolve_part
    from workbench.plan.pipeline import plan_part
    from workbench.robot.program import run_robot_stages

    out = {}
    for name in BENCH:
        plan = plan_part(resolve_part(name))
        out[name] = (plan, run_robot_stages(plan, cell, robot))
    return out


@pytest.fixture(scope="session")
def casters(programs):
    from workbench.sim.scanner import RayCaster

    return {name: RayCaster.of(plan.mesh) for name, (plan, _) in programs.items()}


@pytest.fixture(scope="session")
def scans(programs, casters):
    """{name: ScanResult} noise-free simulation of every benchmark program."""
    from workbench.sim.scanner import simulate_program

    return {name: simulate_program(prog, casters[name], params=plan.params) for name, (plan, prog) in programs.items()}
