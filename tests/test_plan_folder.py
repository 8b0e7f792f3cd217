"""Reading a plan folder back (workbench.export.plan_folder): the cheap error paths and the CSV reader.

The full round trip (plan -> folder -> re-created plan and program) runs in tests/sim/test_sim_commands.py.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from workbench.export.plan_folder import PlanFolderError, program_csv_positions, read_plan_folder


def test_missing_folder_and_files(tmp_path):
    with pytest.raises(PlanFolderError, match="is not a folder"):
        read_plan_folder(tmp_path / "nope")
    with pytest.raises(PlanFolderError, match="plan.json not found"):
        read_plan_folder(tmp_path)


def test_a_plan_without_robot_or_part_is_refused(tmp_path):
    (tmp_path / "program.csv").write_text("x_mm,y_mm,z_mm\n")
    (tmp_path / "plan.json").write_text(json.dumps({"part": {}}))
    with pytest.raises(PlanFolderError, match="part.file"):
        read_plan_folder(tmp_path)
    (tmp_path / "plan.json").write_text(json.dumps({"part": {"file": "embedded:rotary"}}))
    with pytest.raises(PlanFolderError, match="--robot none"):
        read_plan_folder(tmp_path)
    (tmp_path / "plan.json").write_text("{not json")
    with pytest.raises(PlanFolderError, match="not valid JSON"):
        read_plan_folder(tmp_path)


def test_program_csv_positions(tmp_path):
    path = tmp_path / "program.csv"
    path.write_text("kind,x_mm,y_mm,z_mm\nscan,1,2,3\n\nscan,4,x,6\n")  # a bad number: the row is NaN
    np.testing.assert_array_equal(program_csv_positions(path), [[1, 2, 3], [np.nan] * 3])
    path.write_text("")
    assert program_csv_positions(path).shape == (0, 3)
