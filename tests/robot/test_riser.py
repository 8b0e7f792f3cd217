"""Risers (workbench/robot/riser.py): the cell's heights, the block in the collision model, the
placement search choosing one where the table blocks lines, and where the exports name it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from workbench.frames import make_pose


@pytest.fixture(scope="module")
def small_plate(plate):
    return plate(width=120.0, step=8.0)


@pytest.fixture(scope="module")
def low_block():
    """Plan of a 160 x 160 x 40 mm block on the table: its side walls need the scanner at the
    walls' height, beside the part, where the table top is at the default placement."""
    import trimesh

    from workbench.params import ScanParams
    from workbench.part import part_from_arrays
    from workbench.plan.pipeline import plan_part

    box = trimesh.creation.box(extents=(160.0, 160.0, 40.0))
    box.apply_translation((0.0, 0.0, 20.0))
    return plan_part(part_from_arrays(box.vertices, box.faces, name="low_block"), ScanParams(step_mm=10.0))


def side_view(y_mm: float, z_mm: float) -> np.ndarray:
    """A scanner pose in the part frame at (0, y, z) mm looking along -y (laser +Z), line vertical."""
    R = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
    R[:, 0] = np.cross(R[:, 1], R[:, 2])
    return make_pose(R, [0.0, y_mm, z_mm])


def test_cell_files_declare_risers(cell, tmp_path):
    from workbench.robot.cell import DEFAULT_CELL_PATH, load_cell
    from workbench.robot.errors import CellError

    assert cell.risers_mm == (0.0, 150.0, 300.0) and cell.riser_mm == 0.0 and cell.riser_margin_mm == 0.0
    text = DEFAULT_CELL_PATH.read_text(encoding="utf-8")
    bad = tmp_path / "cell.yaml"
    for wrong, what in (("[0.0, 150.0, 150.0]", "distinct"), ("[-5.0]", "distinct"), ("fifty", "list")):
        bad.write_text(text.replace("heights_mm: [0.0, 150.0, 300.0]", f"heights_mm: {wrong}"), encoding="utf-8")
        for p in DEFAULT_CELL_PATH.parent.iterdir():  # the URDF and meshes beside it
            if p.name != "cell.yaml" and not (tmp_path / p.name).exists():
                (tmp_path / p.name).symlink_to(p)
        with pytest.raises(CellError, match=f"risers.heights_mm.*{what}"):
            load_cell(bad)


def test_riser_is_in_the_collision_model(small_plate, cell, robot):
    from workbench.robot.collision import CollisionWorld
    from workbench.robot.riser import riser_box, table_top_mm

    T0 = np.asarray(cell.T_base_part, dtype=float)
    T = T0.copy()
    T[2, 3] += 150.0
    world = CollisionWorld(robot, cell.replace(riser_mm=150.0), part_vertices_mm=small_plate.mesh.vertices,
                           part_faces=small_plate.mesh.faces, T_base_part=T)  # fmt: skip
    assert "riser" in world.object_names  # the part stands on it, not refused
    T_box, size = riser_box(cell, small_plate.mesh.vertices, T, 150.0)
    assert size == pytest.approx([400.0, 120.0, 160.0])  # footprint x table top .. the part's bottom
    assert T_box[2, 3] - size[2] / 2.0 == pytest.approx(table_top_mm(cell))
    # the scanner under the part (inside the riser) collides; the same pose without a riser is free
    T_sf = np.linalg.inv(cell.T_flange_scanner)
    F = (T @ side_view(0.0, -80.0) @ T_sf)[None]
    assert world.tool_in_obstacles(F)[0]
    world.set_part_pose(T, riser_mm=0.0)
    assert "riser" not in world.object_names and not world.tool_in_obstacles(F)[0]
    world.set_part_pose(T, riser_mm=300.0)  # back, taller: the box reaches the part's bottom still
    assert "riser" in world.object_names


def test_a_side_view_below_the_table_top_runs_on_a_riser(small_plate, cell, robot):
    from test_line_reach import one_line

    from workbench.robot.collision import CollisionWorld
    from workbench.robot.reach import free_lines, placement_pose

    start = np.asarray(cell.T_base_part, dtype=float)
    world = CollisionWorld(robot, cell, part_vertices_mm=small_plate.mesh.vertices, part_faces=small_plate.mesh.faces)
    smp = one_line(side_view(300.0, -60.0))  # beside the plate, 50 mm below the table top on the table
    on_table = free_lines(placement_pose(start, 1600.0, 0.0, 0.0), smp, cell, robot, world)[0]
    lifted = free_lines(placement_pose(start, 1600.0, 0.0, 0.0, 150.0), smp, cell, robot, world, riser_mm=150.0)[0]
    assert not on_table[0] and lifted[0]


@pytest.fixture(scope="module")
def block_result(low_block, cell, robot):
    from workbench.robot.placement import PlacementSettings, auto_place

    settings = PlacementSettings(grid_mm=300.0, rz_step_deg=180.0, max_full_runs=1, max_setups=2, explore_s=1.0)
    on_table = auto_place(low_block, cell, robot, settings=PlacementSettings(**{**settings.__dict__, "risers": False}))
    return auto_place(low_block, cell, robot, settings=settings), on_table


def test_the_search_chooses_a_riser_where_the_table_blocks_lines(block_result, low_block, cell, robot):
    result, on_table = block_result
    assert all(c.riser_mm == 0.0 for c in on_table.candidates)
    assert {c.riser_mm for c in result.candidates} == set(cell.risers_mm)
    riser = result.choice.riser_mm
    assert riser > 0.0 and result.setups[0].riser_mm == riser == result.program.riser_mm
    assert result.T_base_part[2, 3] == pytest.approx(cell.T_base_part[2, 3] + riser)  # lifted by the riser
    assert "riser" in result.reason
    done = len(set().union(*(u.lines for u in result.setups)))
    assert done > len(set().union(*(u.lines for u in on_table.setups)))
    rep = result.report()
    assert rep["riser_mm"] == riser and rep["setups"][0]["riser_mm"] == riser
    from workbench.robot.collision import CollisionWorld

    world = CollisionWorld(robot, cell, part_vertices_mm=low_block.mesh.vertices, part_faces=low_block.mesh.faces,
                           T_base_part=result.T_base_part, riser_mm=riser)  # fmt: skip
    assert "riser" in world.object_names  # the exported poses keep clear of the riser the part stands on
    assert not world.check_poses(result.program.q[result.program.exported]).in_collision.any()
    assert rep["z_mm"] == pytest.approx(cell.T_base_part[2, 3] + riser)


def test_exports_name_the_riser(block_result, low_block):
    from workbench.export.outputs import program_files
    from workbench.export.rapid_setups import SetupExport, prompt_statements
    from workbench.export.summary import placement_lines

    result, _ = block_result
    files, _ = program_files(low_block, result.program, placement=result.report(), setups=result.setups)
    doc = json.loads(files["plan.json"])
    riser = result.choice.riser_mm
    assert doc["placement"]["riser_mm"] == riser
    assert f"on the {riser:g} mm riser" in placement_lines(doc["placement"])[0]
    mod = "".join(text for name, text in files.items() if name.endswith(".mod"))
    assert f"on the {riser:g} mm riser" in mod
    prompt = "\n".join(prompt_statements(SetupExport(1, result.program, "wobjPart", 0, "", ""), 2, "bLog", "doScan"))
    assert f"on the {riser:g} mm riser, z {result.T_base_part[2, 3]:.1f} mm" in prompt


def test_the_cheap_reach_test_knows_the_riser(small_plate, cell, robot):
    from test_line_reach import one_line

    from workbench.robot.reach import placement_pose, reach_matrices
    from workbench.robot.riser import part_frame_box

    T = placement_pose(np.asarray(cell.T_base_part, dtype=float), 1600.0, 0.0, 0.0, 150.0)[None]
    boxes = {150.0: part_frame_box(cell, small_plate.mesh.vertices, T[0], 150.0)}
    under = one_line(side_view(0.0, -80.0))  # under the plate: above the table top, inside the riser
    arm, free = reach_matrices(T, under, cell, robot, lambda: None)
    assert arm[0, 0] and free[0, 0]  # without the riser nothing is in the way
    arm, free = reach_matrices(T, under, cell, robot, lambda: None, np.array([150.0]), boxes)
    assert arm[0, 0] and not free[0, 0]
    beside = one_line(side_view(300.0, -80.0))  # beside the plate: clear of the riser
    assert reach_matrices(T, beside, cell, robot, lambda: None, np.array([150.0]), boxes)[1][0, 0]
