"""Every pose of the lines the placement search's samples let through (workbench/robot/placement_lines.py)
and how the set-ups use it (workbench/robot/setups.py: refine, tries)."""

from __future__ import annotations

import numpy as np
from test_setups import _program  # the stand-in RobotProgram of the set-up tests

from workbench.frames import make_pose


def lines_of(poses: list[list[np.ndarray]]):
    """Samples of several lines, every pose given (planned, then each turned 180 deg)."""
    from workbench.robot.reach import Samples
    from workbench.robot.solver import RZ180

    T = np.array([p for line in poses for p in line])
    line = np.concatenate([np.full(len(ps), k) for k, ps in enumerate(poses)])
    starts = np.flatnonzero(np.r_[True, np.diff(line) != 0])
    return Samples(np.concatenate([T, T @ RZ180]), line, starts, np.ones(len(poses)),
                   tuple((k, 0) for k in range(len(poses))))  # fmt: skip


def test_a_pose_between_the_samples_blocks_the_line(small_plate_world, cell, scanner_down):
    from workbench.robot.placement_lines import tool_blocked_everywhere
    from workbench.robot.reach import subset, tool_blocked_lines

    clear = [scanner_down(x, 0.0, 240.0) for x in (-60.0, -30.0, 0.0, 30.0, 60.0)]
    dipped = [*clear[:2], scanner_down(0.0, 0.0, 5.0), *clear[3:]]  # the middle pose: housing within the clearance
    every = lines_of([clear, dipped])
    ends = lines_of([[clear[0], clear[-1]], [dipped[0], dipped[-1]]])  # what first-and-last samples see
    assert not tool_blocked_lines(ends, cell, small_plate_world).any()
    assert tool_blocked_everywhere([every], cell, small_plate_world).tolist() == [False, True]
    # a standoff at which the line clears the part frees it; a stride can miss the pose, never invent one
    assert tool_blocked_everywhere([subset(every, np.array([False, True])), lines_of([clear])], cell, small_plate_world).tolist() \
        == [False]  # fmt: skip
    assert not tool_blocked_everywhere([every], cell, small_plate_world, stride=4)[0]


def test_setups_refine_the_offers_and_try_a_failed_line_after_the_others():
    from workbench.robot.setups import SetUp, more_setups

    keys = [(k, 0) for k in range(3)]
    first = SetUp(1, _program(np.eye(4), keys, {(0, 0)}), "start", "the chosen placement")
    places = {(1000.0 + 100 * k, 0.0, 0.0, 0.0): make_pose(np.eye(3), [1000.0 + 100 * k, 0.0, 600.0]) for k in range(5)}
    asked = []

    def propose(left):  # every placement offers lines 1 and 2; line 2 never runs, line 1 only where refine keeps it
        return {k: (T, np.array([False, True, True])) for k, T in places.items()}

    def refine(offers, weight):  # placements below x 1200 lose line 1 (as a pose out of reach would)
        return {k: (T, runs & np.array([True, k[0] >= 1200.0, True])) for k, (T, runs) in offers.items()}

    def run_at(T, lines, riser_mm=0.0):
        asked.append(set(lines))
        return _program(T, keys, set(lines) - {(2, 0)})

    setups, stats = more_setups(first, keys, propose, run_at, 6, lambda: 100.0, refine=refine)
    assert asked[0] == {(1, 0), (2, 0)}  # the refined offer that runs most
    assert [sorted(u.lines) for u in setups] == [[(0, 0)], [(1, 0)]]
    assert asked[1:] == [{(2, 0)}] * 4  # line 2 alone at every other placement, until none is left
    assert "no line left" in stats["stopped"]


def test_a_line_a_run_failed_goes_after_the_others():
    from workbench.robot.setups import SetUp, more_setups

    keys = [(0, 0), (1, 0), (2, 0)]
    first = SetUp(1, _program(np.eye(4), keys, {(0, 0)}), "start", "the chosen placement")
    where = {(1000.0 + 100 * k, 0.0, 0.0, 0.0): make_pose(np.eye(3), [1000.0 + 100 * k, 0.0, 600.0]) for k in range(4)}
    offers = {k: np.array([False, True, False]) for k in list(where)[:3]}  # line 1 (area 1): never runs
    offers[list(where)[3]] = np.array([False, False, True])  # line 2 (area 0.5): runs here
    asked = []

    def run_at(T, lines, riser_mm=0.0):
        asked.append(set(lines))
        return _program(T, keys, set(lines) - {(1, 0)})

    setups, _ = more_setups(first, keys, lambda left: {k: (where[k], r) for k, r in offers.items()}, run_at, 6,
                            lambda: 100.0, weight=np.array([1.0, 1.0, 0.5]))  # fmt: skip
    assert asked == [{(1, 0)}, {(2, 0)}, {(1, 0)}, {(1, 0)}]  # after its first failure line 1 waits for line 2
    assert [sorted(u.lines) for u in setups] == [[(0, 0)], [(2, 0)]]
