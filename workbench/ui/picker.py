"""The region tools in the page: a click on the part skips its region or chooses it, "Skip what is
out of reach" and "Scan every region"; each changes the region choice (``ScanParams.skip_facets``
/ ``only_facets``, kept in the state) and re-plans."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from workbench.robot.problems import out_of_reach_facets
from workbench.ui.controls import Controls, Quiet
from workbench.ui.regions import RegionChoiceState, clicked, facet_at_ray
from workbench.ui.state import AppState


class RegionPicker:
    """Turns clicks and the Regions folder's buttons into a new region choice and a re-plan.

    ``replan(reason)`` queues a plan of the current controls; ``notify(client, title, body, error)``
    tells the one tab; ``may_change(client_id)`` is the roles' gate (presenter mode)."""

    def __init__(self, state: AppState, controls: Controls, quiet: Quiet, replan: Callable[[str], Any],
                 notify: Callable[..., None], may_change: Callable[[int], bool]) -> None:
        self.state = state
        self.controls = controls
        self.quiet = quiet
        self.replan = replan
        self.notify = notify
        self.may_change = may_change

    def values(self) -> dict[str, tuple[int, ...]]:
        """The region choice as ScanParams values."""
        with self.state.lock:
            return self.state.region_choice.values()

    def set_choice(self, choice: RegionChoiceState, reason: str) -> None:
        """Make ``choice`` current and re-plan."""
        with self.state.lock:
            if choice == self.state.region_choice:
                return
            self.state.region_choice = choice
        self.replan(reason)

    def click_ray(self, origin: Any, direction: Any, client: Any = None) -> int | None:
        """A click on the part along a ray (base frame, mm): the facet hit (input index) or None."""
        if client is not None and not self.may_change(client.client_id):
            return None
        mode = str(self.controls.click_mode.value)
        with self.state.lock:
            plan, part, T = self.state.plan, self.state.part, self.state.part_pose()
            choice = self.state.region_choice
        if plan is None or plan.part is not part:
            return None
        facet = facet_at_ray(part, T, np.asarray(origin, float), np.asarray(direction, float))
        if facet is not None:
            self.set_choice(clicked(choice, plan, facet, mode), "region click")
        return facet

    def on_click(self, event: Any) -> None:
        """viser's scene click on the part mesh."""
        self.click_ray(event.ray_origin, event.ray_direction, event.client)

    def skip_unreachable(self, client: Any = None) -> bool:
        """Add every region with a scan pose no set-up reaches to the skipped ones (as ``workbench plan
        --skip-unreachable``); False (and a notification) when the robot stages have not run or every
        region is in reach."""
        with self.state.lock:
            plan, result = self.state.plan, self.state.current_robot_result()
            choice = self.state.region_choice
        if plan is None or result is None or result.program is None:
            self.notify(client, "Nothing skipped", "the robot stages have not finished for this plan; try again then")
            return False
        facets = out_of_reach_facets(plan, result.program, result.setups)  # what no set-up reaches
        if not facets:
            self.notify(client, "Nothing skipped", "every region is in reach of the robot", error=False)
            return False
        self.set_choice(RegionChoiceState(tuple(sorted(set(choice.skip_facets) | set(facets))), choice.only_facets),
                        "skip out of reach")
        self.notify(client, "Regions skipped", f"{len(facets)} region(s) out of reach left out; planning.", error=False)
        return True

    def clear(self) -> None:
        """Scan every region: no clicked faces and no minimum area."""
        with self.quiet():
            self.controls.min_area.value = 0.0
        with self.state.lock:
            self.state.region_choice = RegionChoiceState()
        self.replan("scan every region")
