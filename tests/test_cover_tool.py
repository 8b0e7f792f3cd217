"""The ``views`` planner's visible area counts only views whose tool clears the part
(plan/cover.py ``tool_clear_visible``): the floor of a slot deeper than H and narrower than the
scanner's housing is seen past the part but by no view a robot can take."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from workbench.params import ScanParams
from workbench.part import part_from_arrays, refine
from workbench.plan import cover
from workbench.plan.housing import housing_check, params_housing
from workbench.plan.visibility import RayCaster


def _slotted(width_mm: float):
    """A 300 mm cube with a slot ``width_mm`` wide, 290 mm deep (floor at z = 10), 200 mm long."""
    block = trimesh.creation.box(extents=(300.0, 300.0, 300.0))
    block.apply_translation((0.0, 0.0, 150.0))
    slot = trimesh.creation.box(extents=(width_mm, 200.0, 400.0))
    slot.apply_translation((0.0, 0.0, 210.0))
    cut = block.difference(slot)
    return part_from_arrays(cut.vertices, cut.faces, name=f"slot{width_mm:g}", source="test")


def _floor_clear(width_mm: float) -> tuple[bool, bool]:
    """(seen past the part, tool clear) of a sample at the middle of the slot's floor, looking down."""
    p = ScanParams()
    mesh = refine(_slotted(width_mm), p.scan_width_mm)
    z = mesh.vertices[mesh.faces].mean(axis=1)[:, 2]
    floor = np.flatnonzero((np.abs(z - 10.0) < 1e-6) & (mesh.normals[:, 2] > 0.99))
    samples = cover.plan_samples(mesh, floor)
    middle = int(np.argmin(np.linalg.norm(samples.points[:, :2], axis=1)))
    caster = RayCaster(mesh.vertices, mesh.faces)
    normals = mesh.normals[samples.facet]
    axes = np.array([[0.0, 0.0, 1.0]])
    cos_limit = math.cos(math.radians(p.theta_t_deg))
    seen = cover.visible_at_all(caster, samples, normals, axes, cos_limit, p.standoff_mm)[middle]
    clear = cover.tool_clear_visible(caster, samples, normals, axes, cos_limit, p.standoff_mm,
                                     housing_check(mesh, params_housing(p)), np.array([middle]))[0]  # fmt: skip
    return bool(seen), bool(clear)


def test_a_slot_narrower_than_the_housing_hides_its_floor_from_every_admissible_view() -> None:
    # The shipped housing is 33 x 85 mm across its axis (plus the 10 mm clearance): it fits a 70 mm
    # slot turned along it, not a 40 mm one; the laser's segment is free in both.
    assert _floor_clear(70.0) == (True, True)
    assert _floor_clear(40.0) == (True, False)


def test_without_the_tool_check_every_seen_sample_counts(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cover, "TOOL_CLEAR_VISIBLE", False)
    assert _floor_clear(40.0) == (True, True)


def test_the_plan_reports_the_floor_as_seen_only_where_the_tool_meets_the_part() -> None:
    from workbench.bench.machined import visible_share_checked
    from workbench.plan.views import plan_views
    from workbench.plan.views_report import summary_line

    plan = plan_views(_slotted(40.0), ScanParams())
    c = plan.completion
    tool = [u for u in c.unscanned if u.reason == "housing"]
    floor = [u for u in tool if abs(u.centre_mm[2] - 10.0) < 1.0 and u.normal[2] > 0.99]
    assert floor and sum(u.area_mm2 for u in floor) > 0.5 * 40.0 * 200.0
    doc = c.as_dict()
    assert doc["not_scanned_mm2"]["housing"] > 0 and "the scanner's tool meets the part" in summary_line(doc)
    # The bench's independent check over the sphere leaves the floor out too, as the estimate does.
    share = c.visible_area_mm2 / c.scannable_area_mm2
    assert abs(visible_share_checked(plan, directions=500) - share) < 0.02
