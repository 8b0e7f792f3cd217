"""Cell file: the default IRB 6640 cell and clear errors for broken files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from workbench.errors import WorkbenchError
from workbench.robot.cell import DEFAULT_CELL_PATH, IRB6640_255_CELL_PATH, load_cell
from workbench.robot.errors import CellError


def test_default_cell(cell):
    assert cell.name == "ABB IRB 6640-185/2.80"
    assert cell.urdf_path.is_file() and cell.urdf_path.suffix == ".urdf"
    assert cell.tool_frame == "tool0"
    np.testing.assert_allclose(cell.T_flange_scanner[:3, 3], [60.0, 0.0, 150.0])
    np.testing.assert_allclose(cell.T_flange_scanner[:3, :3], np.eye(3))
    np.testing.assert_allclose(cell.scanner_housing_size_mm, [85.0, 33.0, 96.0])
    # the housing spans z = -96 .. 0 in the scanner frame
    z = cell.T_scanner_housing[2, 3] + np.array([-0.5, 0.5]) * cell.scanner_housing_size_mm[2]
    np.testing.assert_allclose(z, [-96.0, 0.0])
    np.testing.assert_allclose(cell.T_base_part[:3, 3], [1600.0, 0.0, 600.0])
    table_top = cell.T_base_table[2, 3] + cell.table_size_mm[2] / 2.0
    assert cell.T_base_part[2, 3] - 50.0 < table_top < cell.T_base_part[2, 3]
    # only the balancer linkage is exempt (beyond parent-child pairs)
    assert {frozenset(p) for p in cell.allowed_collisions} == {
        frozenset(p) for p in [("cylinder_link", "piston_link"), ("link_1", "piston_link"), ("link_2", "cylinder_link")]
    }
    np.testing.assert_allclose(np.degrees(cell.q_home), [0.0, -20.0, 20.0, 0.0, 90.0, 0.0])
    assert {n: tuple(np.round(np.degrees([lo, hi]), 6)) for n, lo, hi in cell.cable_wrap} == {
        "joint_4": (-180.0, 180.0),
        "joint_6": (-200.0, 200.0),
    }
    assert cell.clearance_mm == 10.0
    assert [(s.name, s.kind) for s in cell.tool_shapes] == [("bracket", "box"), ("cable", "cylinder")]
    assert cell.fixtures == ()
    assert cell.opw.c3 == pytest.approx(1.392)
    with pytest.raises(ValueError):
        cell.T_base_part[0, 3] = 1.0  # frozen arrays
    assert load_cell(None).name == cell.name and DEFAULT_CELL_PATH.is_file()


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "cell.yaml"
    p.write_text(text)
    return p


def _absolute_urdf(text: str) -> str:
    """The cell text with the URDF path made absolute, so that a copy in tmp_path still finds it."""
    for cell_path in (DEFAULT_CELL_PATH, IRB6640_255_CELL_PATH):
        urdf = cell_path.parent / f"{cell_path.parent.name.removeprefix('abb_')}.urdf"
        text = text.replace(f"urdf: {urdf.name}", f"urdf: {urdf}")
    return text


def test_second_cell_the_255_of_boxes():
    cell = load_cell(IRB6640_255_CELL_PATH)
    assert cell.name == "ABB IRB 6640-180/2.55" and cell.opw.c3 == pytest.approx(1.142)
    assert cell.allowed_collisions == ()  # its boxes and cylinders do not overlap at rest
    assert cell.q_home is not None and cell.clearance_mm == 10.0 and len(cell.tool_shapes) == 2


def _default_text() -> str:
    return _absolute_urdf(DEFAULT_CELL_PATH.read_text())


def test_copied_cell_loads_and_pose_keys_work(tmp_path):
    text = _default_text().replace(
        "T_base_part: {x: 1600.0, y: 0.0, z: 600.0, rx: 0.0, ry: 0.0, rz: 0.0}",
        "T_base_part: {x: 1500, rz: 90}",
    )
    cell = load_cell(_write(tmp_path, text))
    np.testing.assert_allclose(cell.T_base_part[:3, 3], [1500.0, 0.0, 0.0])
    np.testing.assert_allclose(cell.T_base_part[:3, 0], [0.0, 1.0, 0.0], atol=1e-12)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda t: t.replace("robot:\n", "robot: [\n", 1), "not valid YAML at line"),
        (lambda t: t.replace("  tool_frame: tool0", "  #"), "robot.tool_frame: missing required entry"),
        (
            lambda t: t.replace("size: [85.0, 33.0, 96.0]", "size: [85.0, 33.0]"),
            "scanner.housing.size: expected a list of 3 numbers",
        ),
        (lambda t: t.replace("size: [85.0, 33.0, 96.0]", "size: [85.0, -33.0, 96.0]"), "must be > 0"),
        (lambda t: t.replace("x: 60.0,", "x: sixty,"), "scanner.T_flange_scanner.x: expected a number"),
        (lambda t: t.replace("z: 150.0,", "zz: 150.0,"), "scanner.T_flange_scanner: unknown pose key(s) zz"),
        (lambda t: t.replace("urdf: irb6640_185_280.urdf", "urdf: missing.urdf"), "robot.urdf: URDF file"),
        (lambda t: t.replace("home: [0.0, -20.0, 20.0, 0.0, 90.0, 0.0]", "home: [0, 0, 0]"), "robot.home: expected 6"),
        (lambda t: t.replace("home: [0.0, -20.0, 20.0,", "home: [0.0, -90.0, 20.0,"), "joint_2 = -90 deg is outside"),
        (lambda t: t.replace("home: [0.0, -20.0, 20.0, 0.0, 90.0, 0.0]", "home: [0, 0, 0, 0, 90, 250]"),
         "outside its cable-wrap limits"),
        (lambda t: t.replace("joint_6: [-200.0, 200.0]", "joint_6: [-400.0, 200.0]"), "inside the URDF limits"),
        (lambda t: t.replace("joint_6: [-200.0, 200.0]", "joint_9: [-20.0, 20.0]"), "no joint 'joint_9'"),
        (lambda t: t.replace("clearance_mm: 10.0", "clearance_mm: -1"), "collision.clearance_mm: must be >= 0"),
        (lambda t: t.replace("      box: [130.0, 60.0, 54.0]\n", ""), "scanner.tool_shapes[0]: give exactly one"),
        (lambda t: t.replace("cylinder: {radius: 10.0,", "cylinder: {radius: 0.0,"), "radius and length must be > 0"),
        (lambda t: t.replace("name: cable", "name: bracket"), "bracket used twice"),
        (lambda t: t + "fixtures:\n  - name: table\n    box: [1, 1, 1]\n    T_base_fixture: {x: 0}\n", "table used twice"),
        (lambda t: t.replace("centre: [1600.0, 0.0, 295.0]", "centre: 12"), "table.centre: expected a list"),
        (lambda t: "- just\n- a list\n", "top level: expected a mapping"),
        (lambda t: "", "is empty"),
        (lambda t: t.replace("signs: [1, 1, 1, 1, 1, 1]", "signs: [1, 2, 1, 1, 1, 1]"), "robot.opw.signs"),
        (lambda t: t.replace("    c4: 200.0\n", ""), "robot.opw.c4: missing required entry"),
    ],
)
def test_broken_cell_files_give_clear_errors(tmp_path, edit, message):
    p = _write(tmp_path, _absolute_urdf(edit(DEFAULT_CELL_PATH.read_text())))
    with pytest.raises(CellError) as info:
        load_cell(p)
    assert isinstance(info.value, WorkbenchError)
    assert message in str(info.value)
    assert str(p) in str(info.value)


def test_missing_cell_file(tmp_path):
    with pytest.raises(CellError, match="does not exist"):
        load_cell(tmp_path / "nope.yaml")


def test_fixtures_load(tmp_path):
    text = _default_text() + (
        "fixtures:\n  - name: clamp\n    box: [100, 50, 80]\n    T_base_fixture: {x: 1200, y: 300, z: 630}\n"
    )
    (clamp,) = load_cell(_write(tmp_path, text)).fixtures
    assert clamp.name == "clamp" and clamp.kind == "box"
    np.testing.assert_allclose(clamp.T_frame_shape[:3, 3], [1200.0, 300.0, 630.0])


def test_cell_opw_parameters_are_the_irb6640_ones():
    from workbench.robot.opw import IRB6640_OPW

    cell = load_cell(IRB6640_255_CELL_PATH)
    assert cell.opw is not None
    for k in ("a1", "a2", "b", "c1", "c2", "c3", "c4"):
        assert getattr(cell.opw, k) == pytest.approx(getattr(IRB6640_OPW, k))
    np.testing.assert_allclose(cell.opw.offsets, IRB6640_OPW.offsets)
    assert cell.opw.signs == IRB6640_OPW.signs
