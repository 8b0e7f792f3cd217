"""The workbench's state without viser: what to plan, what was planned, which results are current.

A plan, a placement, a robot result and a simulated scan each carry a generation number; a result is
shown only while the generations it was made for are still the current ones. :class:`AppState`
holds all of it behind one lock; the waves write it, the app and the panels read it.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from workbench.part import Part
from workbench.plan.alternatives import DEFAULT_METHOD
from workbench.plan.pipeline import Plan
from workbench.ui.cellscene import Placement
from workbench.ui.regions import RegionChoiceState
from workbench.ui.session import PartRef


@dataclass(frozen=True)
class PlanRequest:
    """A snapshot of what to plan: the part and the raw control values (validated by the worker)."""

    part: Part
    part_ref: PartRef
    values: dict[str, Any]
    submitted: float  # perf_counter() at submission
    reason: str
    method: str = DEFAULT_METHOD

    def plans_as(self, other: PlanRequest) -> bool:
        """True when ``other`` makes the same plan geometry (same part, method and values but the
        profile rate, which no planning stage reads): a running plan of one serves the other."""
        skip = {"rate_hz"}
        mine = {k: v for k, v in self.values.items() if k not in skip}
        theirs = {k: v for k, v in other.values.items() if k not in skip}
        return self.part.key == other.part.key and self.method == other.method and mine == theirs


#: A robot-wave stage: (plan, T_base_part 4x4 mm, cancelled) -> RobotProgram. ``cancelled()`` turns
#: True when a newer plan or placement makes the result useless. The default runs
#: :func:`workbench.robot.program.run_robot_stages` in the app's cell.
RobotStage = Callable[[Plan, np.ndarray, Callable[[], bool]], Any]


#: Robot-wave jobs: the robot stages at the placement shown; the automatic placement keeping the
#: placement shown when it exports every line (a new part); the automatic placement (the button);
#: the automatic placement's advice for a user placement whose program is partial (the part stays,
#: as ``workbench plan --placement``: plan.json ``placement.advice`` and ``placement.automatic``).
STAGES, PLACE_NEW_PART, PLACE_SEARCH, PLACE_ADVICE = "stages", "new-part", "search", "advice"


@dataclass(frozen=True)
class RobotRequest:
    """A robot-wave job: a published plan at a placement (with both generations); ``job`` is
    :data:`STAGES`, :data:`PLACE_NEW_PART` or :data:`PLACE_SEARCH`."""

    plan_generation: int
    plan: Plan
    placement_generation: int
    placement: Placement
    submitted: float  # perf_counter()
    job: str = STAGES
    #: a placement search's start (4, 4 mm: candidate 0, its height and tilt kept); None: ``placement``
    start: np.ndarray | None = None


@dataclass(frozen=True)
class RobotResult:
    """What the robot wave found for (plan generation, placement generation)."""

    plan_generation: int
    placement_generation: int
    placement: Placement
    program: Any | None  # RobotProgram; None if the robot stages failed
    error: str | None
    elapsed_s: float
    #: the automatic placement's set-ups (robot.setups.SetUp; ``setups[0].program`` is ``program``);
    #: () for a placement the user gave (one set-up: ``program``)
    setups: tuple = ()


@dataclass(frozen=True)
class SimRequest:
    """A simulation job: the plan shown and its robot program at a placement (both generations)."""

    plan_generation: int
    plan: Plan
    placement_generation: int
    program: Any  # set-up 1's program (the placement's)
    submitted: float  # perf_counter()
    setup: int = 0  # the index of the set-up shown (0: set-up 1): its cloud is drawn
    #: every set-up (robot.setups.SetUp; ``setups[0].program`` is ``program``); () for one set-up
    setups: tuple = ()


@dataclass(frozen=True)
class SimResult:
    """The simulated scan of (plan generation, placement generation): its coverage and cloud.

    ``coverage`` is that of every set-up's profiles together (part frame, as ``workbench simulate``:
    :func:`workbench.sim.setups.union_coverage`), ``setup_rows`` each set-up's own (simulation.json's
    ``setups``; () for one set-up). ``cloud`` is the display subsample (base frame, mm, float32,
    (n, 3)) of the ``cloud_points`` points of set-up ``setup`` assembled through the robot's joints
    (eq. 25) at its placement; ``cloud_note`` says why there is none; ``clouds`` holds every set-up's
    (cloud, cloud_points, cloud_stride, cloud_note), so the set-up shown draws its own."""

    plan_generation: int
    placement_generation: int
    coverage: Any | None  # workbench.sim.coverage.Coverage
    cloud: np.ndarray | None
    cloud_points: int
    cloud_stride: int
    cloud_note: str
    profiles: int
    error: str | None
    elapsed_s: float
    setup: int = 0  # the index of the set-up whose cloud ``cloud`` is (0: set-up 1)
    clouds: tuple = ()
    setup_rows: tuple = ()

    def for_setup(self, index: int) -> SimResult | None:
        """This result as set-up ``index`` shows it (its cloud; the coverage stays the union's);
        None when that set-up's cloud is not here."""
        if index == self.setup:
            return self
        if not 0 <= index < len(self.clouds):
            return None
        cloud, n, stride, note = self.clouds[index]
        return replace(self, cloud=cloud, cloud_points=n, cloud_stride=stride, cloud_note=note, setup=index)


@dataclass(frozen=True)
class Notice:
    """A notification sent (or meant) for a client; ``client_id`` None: no client asked."""

    title: str
    body: str
    error: bool
    client_id: int | None


class AppState:
    """Part, placement, plan, acceptance and the waves' results, with their generations.

    Read and write under ``lock`` (an RLock, never held while calling into viser). A result is
    current when its plan and placement generations are the state's (``current_robot_result``,
    ``current_sim_result``)."""

    def __init__(self, part: Part, part_ref: PartRef, placement: Placement) -> None:
        self.lock = threading.RLock()
        self.part, self.part_ref = part, part_ref
        self.placement = placement
        self.placement_generation = 0
        self.plan: Plan | None = None
        self.plan_generation = 0
        self.accepted_plan: Plan | None = None
        self.accepted_program: Any | None = None
        self.export_files: tuple[dict[str, str], list[str]] | None = None
        self.last_error: str | None = None
        self.error_generation = 0
        #: the newest refusal is a cancelled plan (the Cancel button), not settings that cannot be planned
        self.plan_cancelled = False
        self.robot_result: RobotResult | None = None
        self.sim_result: SimResult | None = None
        self.sim_running = False
        #: the next plan of the part places it automatically (the first part, a new upload or part choice)
        self.place_pending = True
        #: the last automatic placement (a PlacementResult) and the placement generation it made
        self.placement_search: Any | None = None
        self.placement_search_generation = -1
        #: (job, start T_base_part (4, 4) mm) of the automatic placement that placed the part shown, run
        #: again on each newer plan (the command line's placement for the new lines); None once the user
        #: places the part (a user placement is kept)
        self.auto_placed: tuple[str, np.ndarray] | None = None
        #: the automatic placement's advice for the user placement shown (PLACE_ADVICE): (plan
        #: generation, placement generation, {"advice": text or None, "automatic": its record})
        self.placement_advice: tuple[int, int, dict] | None = None
        #: the running placement search: (fraction 0..1, what it does), None when none runs
        self.placement_progress: tuple[float, str] | None = None
        #: the faces clicked to skip or choose regions (input facet indices of ``part``)
        self.region_choice = RegionChoiceState()
        #: the running waves' progress: wave ("plan", "robot", "sim") -> (fraction 0..1, what it does)
        self.progress: dict[str, tuple[float, str]] = {}
        #: the index of the set-up shown (0: set-up 1, the placement; a new robot result shows set-up 1)
        self.shown_setup = 0

    def placement_record(self) -> dict | None:
        """The plan.json ``placement`` record of the placement shown: the search's when the automatic
        placement made it (without its set-ups once a newer plan's robot stages ran there: one
        set-up), else the placement as given (with the automatic placement's advice when its program
        is partial and the advice search has run, as ``workbench plan --placement``)."""
        from workbench.robot.placement import user_placement_record
        from workbench.robot.setups import SetUp, setups_record, union_counts

        with self.lock:
            r = self.placement_search
            if r is not None and self.placement_search_generation == self.placement_generation:
                record = r.report()
                current = self.current_robot_result()
                if current is not None and current.program is not r.program and current.program is not None:
                    one = (SetUp(1, current.program, r.setups[0].label, r.setups[0].reason),)
                    record.update(setups=setups_record(one), setups_exported=union_counts(one))
                    record.pop("setups_search", None)
                return record
            record = user_placement_record(self.placement.T_base_part)
            a = self.placement_advice
            if a is not None and (a[0], a[1]) == (self.plan_generation, self.placement_generation):
                record.update(a[2])  # a partial program at a user placement: what the search would do
            return record

    def current_robot_result(self) -> RobotResult | None:
        """The robot result of the plan and placement shown, or None (call under ``lock``)."""
        r = self.robot_result
        if r is None or r.plan_generation != self.plan_generation or r.placement_generation != self.placement_generation:
            return None
        return r

    def current_sim_result(self) -> SimResult | None:
        """The simulated scan of the plan and placement shown, with the cloud of the set-up shown,
        or None (call under ``lock``)."""
        r = self.sim_result
        if r is None or r.plan_generation != self.plan_generation or r.placement_generation != self.placement_generation:
            return None
        return r.for_setup(self.setup_index())

    def current_setups(self) -> tuple:
        """The set-ups (robot.setups.SetUp) of the current robot result; () for one set-up (call under ``lock``)."""
        r = self.current_robot_result()
        return r.setups if r is not None and len(r.setups) > 1 else ()

    def setup_index(self) -> int:
        """The index of the set-up shown, 0 when the current result has one set-up (call under ``lock``)."""
        return self.shown_setup if 0 <= self.shown_setup < len(self.current_setups()) else 0

    def shown_robot_result(self) -> RobotResult | None:
        """The current robot result as the set-up shown runs it: its program and placement (set-up 1:
        the current result itself); None while the robot wave runs (call under ``lock``)."""
        r, k = self.current_robot_result(), self.setup_index()
        if r is None or k == 0:
            return r
        u = r.setups[k]
        return RobotResult(r.plan_generation, r.placement_generation, Placement.from_pose(u.T_base_part), u.program,
                           None, r.elapsed_s, r.setups)  # fmt: skip

    def part_pose(self) -> np.ndarray:
        """(4, 4) mm: where the part is shown in the base frame: the placement, or the set-up shown's
        (call under ``lock``)."""
        k = self.setup_index()
        return self.placement.T_base_part if k == 0 else self.current_setups()[k].T_base_part

    def shown_riser_mm(self) -> float:
        """The riser under the part as shown (mm, 0: the table top): the riser of the last robot
        result's program for the set-up shown, while the part is shown at that program's placement
        (kept while the robot wave re-runs; call under ``lock``)."""
        r = self.robot_result
        if r is None:
            return 0.0
        k = self.shown_setup if len(r.setups) > 1 and 0 <= self.shown_setup < len(r.setups) else 0
        program = r.program if k == 0 else r.setups[k].program
        if program is None or not np.allclose(program.T_base_part, self.part_pose(), atol=1e-6):
            return 0.0
        return float(getattr(program, "riser_mm", 0.0))

    def is_outdated(self, plan_generation: int, placement_generation: int) -> bool:
        """True when a newer plan or placement replaced the pair of generations."""
        with self.lock:
            return plan_generation != self.plan_generation or placement_generation != self.placement_generation

    def clear_acceptance(self) -> None:
        """Forget the accepted plan and its export files (call under ``lock``)."""
        self.accepted_plan, self.accepted_program, self.export_files = None, None, None

    def record_refusal(self, generation: int, message: str, *, internal: bool = False, cancelled: bool = False) -> None:
        """A plan request that could not be planned (``cancelled``: was stopped by the user): its
        message is shown while it is the newest."""
        with self.lock:
            if internal or cancelled or generation > self.error_generation:
                self.error_generation, self.last_error = generation, message
                self.plan_cancelled = cancelled

    def set_part(self, part: Part, ref: PartRef, place: bool = True) -> bool:
        """Make ``part`` current; True when its geometry differs from the previous part. A new part
        is placed automatically on its first plan when ``place`` (not when a session places it)."""
        with self.lock:
            changed = part.key != self.part.key
            self.part, self.part_ref = part, ref
            self.place_pending = place and (changed or self.place_pending)
            if changed:
                self.region_choice = RegionChoiceState()  # facet indices of another part
        return changed
