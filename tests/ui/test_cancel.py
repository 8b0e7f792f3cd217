"""Planning progress and cancellation in-process (no browser): the planners' checkpoints
(workbench.progress), a newer request stopping the running plan there (latest wins), the Cancel
button keeping the last good plan.

The app tests slow the planner down with a stage of checkpoints before the real plan (``SlowPlanner``),
so a plan runs long enough to be overtaken; the planner tests run the real views planner.
"""

from __future__ import annotations

import threading
import time

import pytest

from workbench.catalog import embedded_part
from workbench.params import ScanParams
from workbench.plan.alternatives import plan as real_plan
from workbench.progress import Cancelled, checkpoint, listening, partway, span, step
from workbench.ui import waves as waves_module
from workbench.ui.waves import CANCELLED_TEXT


class SlowPlanner:
    """The real planner after ``steps`` checkpoints ``dt`` s apart while ``slow`` is set; ``runs``
    records each plan's (theta_T, rate, checkpoints passed, finished)."""

    def __init__(self, steps: int = 60, dt: float = 0.05) -> None:
        self.steps, self.dt = steps, dt
        self.slow = threading.Event()
        self.runs: list[dict] = []
        self.lock = threading.Lock()

    def __call__(self, part, params, method, pipeline=None):
        run = {"theta": params.theta_t_deg, "rate": params.rate_hz, "passed": 0, "finished": False}
        with self.lock:
            self.runs.append(run)
        if self.slow.is_set():
            for k in range(self.steps):
                checkpoint(0.9 * k / self.steps, f"slow stage {k + 1}")
                run["passed"] = k + 1
                time.sleep(self.dt)
        result = real_plan(part, params, method, pipeline=pipeline)
        run["finished"] = True
        return result

    def run_of(self, theta: float, rate: float = 200.0) -> dict:
        with self.lock:
            return [r for r in self.runs if r["theta"] == theta and r["rate"] == rate][-1]

    def wait_running(self, theta: float, passed: int = 3, timeout: float = 30.0) -> dict:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                found = [r for r in self.runs if r["theta"] == theta and r["passed"] >= passed]
            if found:
                return found[-1]
            time.sleep(0.01)
        raise AssertionError(f"the plan at theta_T {theta} never got past {passed} checkpoints")


@pytest.fixture
def slow_app(make_app, monkeypatch):
    planner = SlowPlanner()
    monkeypatch.setattr(waves_module, "plan", planner)
    app = make_app()
    return app, planner


def test_the_running_plan_shows_its_progress_and_a_newer_value_stops_it(slow_app):
    app, planner = slow_app
    good = app.plan
    planner.slow.set()
    app.controls.theta_t.value = 35.0
    planner.wait_running(35.0, passed=5)
    app.presenter.render_status()
    assert "planning..." in app.status_text and "(slow stage" in app.status_text and "%)" in app.status_text
    assert not app.controls.progress.animated and 0.0 < app.controls.progress.value < 100.0
    assert app.controls.progress.visible and app.controls.cancel_plan.visible
    assert app.plan is good  # the last good plan stays shown meanwhile
    app.controls.theta_t.value = 40.0  # plans otherwise: the running plan stops at its next checkpoint
    assert app.wait_idle(60)
    stopped, newest = planner.run_of(35.0), planner.run_of(40.0)
    assert not stopped["finished"] and stopped["passed"] < planner.steps
    assert newest["finished"] and newest["passed"] == planner.steps
    assert app.plan.params.theta_t_deg == 40.0 and app.last_error is None
    assert "planned in" in app.status_text and not app.controls.cancel_plan.visible
    assert app.program is not None  # its robot stages ran


def test_a_new_profile_rate_lets_the_running_plan_finish(slow_app):
    app, planner = slow_app
    planner.slow.set()
    app.controls.theta_t.value = 35.0
    planner.wait_running(35.0, passed=3)
    app.controls.rate.value = 210.0  # no planning stage reads the rate: the running plan serves it
    assert app.wait_idle(60)
    assert planner.run_of(35.0)["finished"]
    assert app.plan.params.theta_t_deg == 35.0 and app.plan.params.rate_hz == 210.0


def test_cancel_stops_the_plan_and_keeps_the_last_good_one(slow_app):
    app, planner = slow_app
    good, program = app.plan, app.program
    assert not app.cancel_plan()  # nothing is being planned
    planner.slow.set()
    app.controls.theta_t.value = 35.0
    planner.wait_running(35.0, passed=3)
    assert app.cancel_plan()
    assert "planning cancelled" in app.status_text  # at once, before the plan reaches its checkpoint
    assert app.wait_idle(60)
    run = planner.run_of(35.0)
    assert not run["finished"] and run["passed"] < planner.steps
    assert app.plan is good and app.last_error == CANCELLED_TEXT
    assert "planning cancelled" in app.status_text and "%" not in app.status_text
    assert not app.controls.progress.visible and not app.controls.cancel_plan.visible
    assert "planning was cancelled" in app.controls.accept_info.content and app.controls.accept.disabled
    assert app.notifications[-1].title == "Planning cancelled" and not app.notifications[-1].error
    assert program is not None and app.program is program  # its robot program too
    assert app.simulate() and app.wait_idle(120) and app.coverage is not None  # the plan shown stays: it simulates
    planner.slow.clear()
    app.controls.theta_t.value = 36.0  # the next change plans again
    assert app.wait_idle(60)
    assert app.plan.params.theta_t_deg == 36.0 and "planned in" in app.status_text


# ------------------------------------------------------------------------- the planners' checkpoints


def test_views_planner_reports_its_stages_and_stops_where_the_listener_raises():
    part = embedded_part("airfoil")
    heard: list[tuple[float, str]] = []
    with listening(lambda f, label: heard.append((f, label))):
        done = real_plan(part, ScanParams(theta_t_deg=31.0), "views")
    assert done.method == "views"
    fractions = [f for f, _ in heard]
    assert fractions == sorted(fractions) and 0.0 < fractions[0] and fractions[-1] < 1.0
    labels = [label for _, label in heard]
    assert "views: what is visible" in labels and "views: cover run 1" in labels

    def stop_at_the_cover(f: float, label: str) -> None:
        if label.startswith("views: cover run"):
            raise Cancelled("a newer request")

    with listening(stop_at_the_cover), pytest.raises(Cancelled):
        real_plan(part, ScanParams(theta_t_deg=32.0), "views")


def test_views_planner_can_stop_before_the_cover_while_it_lays_candidate_lines():
    part = embedded_part("airfoil")
    heard: list[tuple[float, str]] = []
    with listening(lambda f, label: heard.append((f, label))):
        real_plan(part, ScanParams(theta_t_deg=29.0), "views")
    labels = [label for _, label in heard]
    first_cover = labels.index("views: cover run 1")
    before = labels[:first_cover]
    assert before[0] == "views: grouping regions into views"
    assert "views: candidate lines, layer 1 of" in " ".join(before)
    candidate_fractions = [f for f, label in heard[:first_cover] if label.startswith("views: candidate lines")]
    assert candidate_fractions[-1] > candidate_fractions[0]  # the bar moves while the lines are laid

    reached: list[str] = []

    def stop_at_the_first_layer(f: float, label: str) -> None:
        reached.append(label)
        if label.startswith("views: candidate lines"):
            raise Cancelled("a newer request")

    with listening(stop_at_the_first_layer), pytest.raises(Cancelled):
        real_plan(part, ScanParams(theta_t_deg=28.0), "views")
    assert not any(label.startswith("views: cover run") or label.startswith("views: what is") for label in reached)


def test_article_pipeline_reports_each_stage():
    heard: list[tuple[float, str]] = []
    with listening(lambda f, label: heard.append((f, label))):
        real_plan(embedded_part("airfoil"), ScanParams(theta_t_deg=33.0), "article")
    assert [label for _, label in heard][:2] == ["article: refine", "article: segment"]
    assert [f for f, _ in heard] == sorted(f for f, _ in heard)


def test_span_maps_nested_checkpoints_and_counts_steps():
    heard: list[tuple[float, str]] = []
    checkpoint(0.5, "nobody listens")  # no listener: nothing happens
    with listening(lambda f, label: heard.append((round(f, 6), label))):
        checkpoint(0.1, "outer")
        with span(0.2, 0.6):
            checkpoint(0.5, "half of the span")
            checkpoint(2.0, "clamped")
        with span(0.6, 1.0, steps=4):
            for _ in range(5):
                step("a step")
        step("outside a counting span")
        with span(0.0, 1.0, steps=4):
            partway(0.5, "half way to step 1")
            partway(0.2, "never back")
            step("step 1")
            partway(0.5, "half way to step 2")
            partway(3.0, "clamped to step 2")
            for _ in range(3):
                step("more")
            partway(0.5, "not past the last step")
        partway(0.5, "outside a counting span")
    assert heard == [(0.1, "outer"), (0.4, "half of the span"), (0.6, "clamped"), (0.7, "a step"),
                     (0.8, "a step"), (0.9, "a step"), (0.9, "a step"), (0.9, "a step"),
                     (0.0, "outside a counting span"), (0.125, "half way to step 1"), (0.125, "never back"),
                     (0.25, "step 1"), (0.375, "half way to step 2"), (0.5, "clamped to step 2"), (0.5, "more"),
                     (0.75, "more"), (0.75, "more"), (0.75, "not past the last step"),
                     (0.0, "outside a counting span")]  # fmt: skip

