"""Gap filling over set-ups (the part moved between them): the gaps are what no set-up measures, and
the grown plan's set-ups stay disjoint, set-up 1 running the returned program."""

from __future__ import annotations

import numpy as np
import pytest
from sim_support import overhang_pipe, plan_of

from workbench.catalog import resolve_part
from workbench.plan.pipeline import plan_part
from workbench.robot.program import run_robot_stages
from workbench.robot.setups import SetUp, exported_lines, setups_record
from workbench.sim.coverage import measure_coverage
from workbench.sim.gaps import MIN_GAP_MM2, fill_gaps_program, fill_gaps_setups
from workbench.sim.scanner import LineScanner, RayCaster, simulate_program
from workbench.sim.setups import simulate_setups, union_coverage


def _lines(program) -> set:
    scan = (program.trigger == 1) & (program.path_index >= 0)
    return set(zip(program.layer[scan].tolist(), program.line[scan].tolist(), strict=True))


@pytest.fixture(scope="module")
def two_setups(cell, robot):
    """freeform with the part 600 mm further out (a region beyond the arm) and a second set-up at the
    cell's placement running the lines the first leaves out."""
    plan = plan_part(resolve_part("freeform"))
    far = np.array(cell.T_base_part, dtype=float)
    far[0, 3] += 600.0
    first = run_robot_stages(plan, cell, robot, T_base_part=far)
    left = frozenset(_lines(first) - exported_lines(first))
    assert left
    second = run_robot_stages(plan, cell, robot, T_base_part=cell.T_base_part, only_lines=left)
    assert exported_lines(second)
    return plan, (SetUp(1, first, "far", "test"), SetUp(2, second, "home", "test"))


def test_what_a_further_set_up_measures_is_no_gap(two_setups, cell, robot):
    """freeform: set-up 2 measures the region set-up 1 cannot reach; the gap filling over both adds
    no line (the target is reached at once), where set-up 1 alone has gaps."""
    plan, setups = two_setups
    first = setups[0].program
    caster, scanner = RayCaster.of(plan.mesh), LineScanner.from_params(plan.params)
    scan = simulate_program(first, caster, scanner)
    alone = measure_coverage(plan, scan, first, caster=caster)
    union, _ = simulate_setups(plan, setups, scan, alone, caster, scanner)
    assert union.overall > alone.overall + 0.05 and alone.overall < 0.995 <= union.overall
    new_plan, program, _, report, grown = fill_gaps_setups(plan, first, cell, max_rounds=2, robot=robot,
                                                           setups=setups)  # fmt: skip
    assert report["rounds"][0]["coverage"] == round(union.overall, 6) and report["rounds"][0]["setups"] == 2
    assert report["stopped"] == "target reached" and len(report["rounds"]) == 1 and new_plan is plan
    assert report["setups_in"] == setups_record(setups) and all(a is b for a, b in zip(grown, setups, strict=True))


@pytest.fixture(scope="module")
def pipe_setups(cell, robot):
    """The overhang pipe (an occluded band gap filling closes) in two set-ups: set-up 1 at the cell's
    placement runs every line but those of the last layer, set-up 2 (the part 40 mm along x) those."""
    v, f = overhang_pipe()
    plan = plan_of(v, f, name="overhang_pipe")
    full = run_robot_stages(plan, cell, robot)
    keys = _lines(full)
    last = max(L for L, _ in keys)
    mine = frozenset(k for k in keys if k[0] != last)
    T2 = np.array(cell.T_base_part, dtype=float)
    T2[0, 3] += 40.0
    first = run_robot_stages(plan, cell, robot, only_lines=mine)
    second = run_robot_stages(plan, cell, robot, T_base_part=T2, only_lines=keys - mine)
    assert exported_lines(second)
    return plan, (SetUp(1, first, "home", "test"), SetUp(2, second, "40 mm on", "test"))


def test_gaps_are_what_no_set_up_measures(pipe_setups, cell, robot):
    plan, setups = pipe_setups
    first = setups[0].program
    caster, scanner = RayCaster.of(plan.mesh), LineScanner.from_params(plan.params)
    scan = simulate_program(first, caster, scanner)
    alone = measure_coverage(plan, scan, first, caster=caster)
    union, _ = simulate_setups(plan, setups, scan, alone, caster, scanner)
    assert union.overall > alone.overall + 0.01 and union.overall < 0.995  # set-up 2 measures a layer
    new_plan, program, cov, report, grown = fill_gaps_setups(plan, first, cell, max_rounds=2, robot=robot,
                                                             setups=setups)  # fmt: skip
    rounds = report["rounds"]
    assert rounds[0]["coverage"] == round(union.overall, 6) and rounds[0]["setups"] == 2
    assert report["setups_in"] == setups_record(setups)
    assert len(rounds) > 1 and rounds[1]["kept"]
    un, un1 = union.unmeasured_facets(), alone.unmeasured_facets()  # round 1's gaps: the union's unmeasured
    assert rounds[1]["gap_facets"] == int(np.count_nonzero(union.facet_unmeasured_mm2[un] >= MIN_GAP_MM2))
    assert rounds[1]["gap_facets"] < int(np.count_nonzero(alone.facet_unmeasured_mm2[un1] >= MIN_GAP_MM2))
    # the set-ups returned: set-up 1 runs the program returned, the lines disjoint, every one exported
    assert grown[0].program is program and np.allclose(grown[0].T_base_part, first.T_base_part)
    assert all(not (a.lines & b.lines) for i, a in enumerate(grown) for b in grown[i + 1:])
    assert rounds[-1 if rounds[-1].get("kept", True) else -2]["lines_exported"] == len(set().union(*(u.lines for u in grown)))
    # the final coverage is that of every returned set-up's profiles together, simulated again here
    scans = [simulate_program(u.program, caster, scanner) for u in grown]
    again = union_coverage(new_plan, scans, [u.program for u in grown], caster) if len(grown) > 1 else \
        measure_coverage(new_plan, scans[0], program, caster=caster)
    assert cov.overall == pytest.approx(again.overall, abs=1e-9)
    assert report["final_coverage"] == round(again.overall, 6) >= round(union.overall, 6)


def test_one_set_up_is_the_plain_gap_filling(two_setups, cell, robot):
    plan, setups = two_setups
    a = fill_gaps_program(plan, setups[0].program, cell, max_rounds=0, robot=robot)
    *b, grown = fill_gaps_setups(plan, setups[0].program, cell, max_rounds=0, robot=robot, setups=setups[:1])
    assert a[3]["initial_coverage"] == b[3]["initial_coverage"] and "setups_in" not in b[3]
    assert len(grown) == 1 and grown[0].label == "far" and grown[0].program is setups[0].program
