"""The region choice: minimum area, skipped faces, chosen faces (plan/select.py), in the core,
the cache, plan.json and the CLI."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from workbench.catalog import resolve_part
from workbench.cli import main
from workbench.errors import ParameterError, PlanError
from workbench.export.report import plan_report
from workbench.params import ScanParams
from workbench.plan.pipeline import Pipeline, plan_part
from workbench.plan.select import NOT_CHOSEN, SKIPPED, SMALL

BASE = ScanParams(theta_t_deg=20.0)


@pytest.fixture(scope="module")
def rotary(bench_parts):
    return bench_parts["rotary"], plan_part(bench_parts["rotary"], BASE)


def _input_facet_of(plan, region: int) -> int:
    """A facet of ``region`` as the input names it (its index in the file: ``Part.source_facet``)."""
    return int(plan.part.source_facet[plan.mesh.parent[plan.segmentation.facets_of(region)[0]]])


def test_no_choice_keeps_every_region(rotary):
    part, full = rotary
    assert full.choice.dropped == 0 and full.segmentation.region_count == len(full.choice.reasons) > 2
    np.testing.assert_array_equal(full.choice.source_label, full.segmentation.label)


def test_minimum_area_drops_the_small_regions_only(rotary):
    part, full = rotary
    areas = full.choice.areas_mm2
    limit = float(np.sort(areas)[1]) + 1.0  # the two smallest (and any of equal area) go
    small = int((areas < limit).sum())
    assert 2 <= small < len(areas)
    plan = plan_part(part, dataclasses.replace(BASE, min_region_mm2=limit))
    assert plan.segmentation.region_count == full.segmentation.region_count - small
    assert [r for r in plan.choice.reasons if r] == [SMALL] * small
    kept_areas = np.bincount(plan.segmentation.label[plan.segmentation.label >= 0],
                             weights=plan.mesh.areas[plan.segmentation.label >= 0])
    assert kept_areas.min() >= limit
    assert plan.path.scan_length_mm < full.path.scan_length_mm
    # no layer, line or viewpoint of a dropped region remains
    dropped = plan.choice.dropped_facets
    assert (plan.segmentation.label[dropped] == -1).all()
    assert {layer.region for layer in plan.layers.layers} == set(range(plan.segmentation.region_count))


def test_skip_follows_the_face_across_theta(rotary):
    part, full = rotary
    face = _input_facet_of(full, 0)
    for theta in (20.0, 25.0):
        unskipped = plan_part(part, dataclasses.replace(BASE, theta_t_deg=theta))
        plan = plan_part(part, dataclasses.replace(BASE, theta_t_deg=theta, skip_facets=(face,)))
        assert plan.choice.reasons.count(SKIPPED) == 1
        assert plan.segmentation.region_count == unskipped.segmentation.region_count - 1
        hit = np.isin(plan.mesh.parent, part.part_facets([face]))
        assert (plan.segmentation.label[hit] == -1).all()


def test_only_the_chosen_regions(rotary):
    part, full = rotary
    faces = (_input_facet_of(full, 0), _input_facet_of(full, 2))
    plan = plan_part(part, dataclasses.replace(BASE, only_facets=faces))
    assert plan.segmentation.region_count == 2
    assert plan.choice.reasons.count(NOT_CHOSEN) == full.segmentation.region_count - 2
    np.testing.assert_allclose(plan.segmentation.axes, full.segmentation.axes[[0, 2]])


def test_choice_is_a_cached_stage_of_its_own(rotary):
    part, _ = rotary
    pipe = Pipeline()
    pipe.run(part, BASE)
    changed = pipe.run(part, dataclasses.replace(BASE, min_region_mm2=2000.0))
    assert changed.cached == ("refine", "segment")
    fresh = plan_part(part, dataclasses.replace(BASE, min_region_mm2=2000.0))
    np.testing.assert_array_equal(changed.path.positions, fresh.path.positions)
    assert pipe.run(part, BASE).cached[-1] == "path"


def test_bad_choices_say_what_to_do(rotary):
    part, full = rotary
    with pytest.raises(PlanError, match="leaves out all"):
        plan_part(part, dataclasses.replace(BASE, min_region_mm2=1e9))
    with pytest.raises(PlanError, match="not on this part"):
        plan_part(part, dataclasses.replace(BASE, skip_facets=(part.facet_count,)))
    with pytest.raises(ParameterError, match="facet indices"):
        ScanParams(skip_facets=(-1,))
    with pytest.raises(ParameterError, match="whole numbers"):
        ScanParams(only_facets=("x",))
    with pytest.raises(ParameterError, match="minimum region area"):
        ScanParams(min_region_mm2=-1.0)


def test_params_round_trip_through_json():
    p = ScanParams(min_region_mm2=5.0, skip_facets=[7, 3, 3], only_facets=(1,))
    assert p.skip_facets == (3, 7)
    again = ScanParams(**json.loads(json.dumps(p.as_dict())))
    assert again == p and hash(again) == hash(p)


def test_plan_json_and_cli_record_the_choice(rotary, tmp_path: Path, bench_meshes):
    import trimesh

    part, full = rotary
    face = _input_facet_of(full, 1)
    v, f = bench_meshes["rotary"]
    stl = tmp_path / "rotary.stl"
    trimesh.Trimesh(v, f, process=False).export(stl)
    out = tmp_path / "o"
    argv = ["plan", str(stl), "--theta-t", "20", "--min-region-mm2", "1500", "--skip-facets", str(face),
            "--robot", "none", "--out", str(out)]
    assert main(argv) == 0
    doc = json.loads((out / "plan.json").read_text())
    assert doc["params"]["min_region_mm2"] == 1500.0 and doc["params"]["skip_facets"] == [face]
    choice = doc["method"]["region_choice"]
    from_file = resolve_part(str(stl))  # the STL's float32 vertices: the same part as the CLI reads
    expected = plan_report(plan_part(from_file, dataclasses.replace(BASE, min_region_mm2=1500.0, skip_facets=(face,))))
    assert choice == expected["method"]["region_choice"]
    assert choice["dropped_regions"] == len(choice["dropped"]) >= 2
    assert {d["reason"] for d in choice["dropped"]} == {SKIPPED, SMALL}
    assert len(doc["regions"]) == full.segmentation.region_count - choice["dropped_regions"]


def test_cli_skip_unreachable_leaves_out_the_regions_beyond_the_arm(tmp_path: Path, capsys):
    out = tmp_path / "far"
    # the freeform part 600 mm further from the robot: one of its three regions is out of reach
    assert main(["plan", "freeform", "--placement", "2200,0,600,0,0,0", "--skip-unreachable",
                 "--out", str(out)]) == 0
    doc = json.loads((out / "plan.json").read_text())
    assert len(doc["params"]["skip_facets"]) == 1
    assert doc["method"]["region_choice"]["dropped_regions"] == 1
    assert doc["robot"]["reachable_fraction"] == 1.0
    assert "skipping 1 region(s) out of reach" in capsys.readouterr().out
    assert main(["plan", "freeform", "--robot", "none", "--skip-unreachable", "--out", str(out)]) == 2
