"""`workbench simulate` and `workbench compare` from the command line (workbench.cli.main)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from sim_support import plate, write_stl

from workbench.sim.assemble import read_cloud

#: The keys simulation.json documents (README / commands.simulate_dir).
SIMULATION_KEYS = {"plan_dir", "part", "scanner", "profiles", "points", "coverage", "deviation", "program", "timings_s"}


def _main(argv):
    from workbench.cli import main

    return main([str(a) for a in argv])


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    """A 200 x 200 mm plate planned in the default cell and simulated once (noise-free)."""
    d = tmp_path_factory.mktemp("cmd")
    stl = write_stl(d / "plate.stl", *plate(size=200.0, n=4))
    out = d / "plan"
    assert _main(["plan", stl, "--out", out, "--step", "2"]) == 0
    assert _main(["simulate", out, "--profiles", "--deviation-map"]) == 0
    return stl, out


def test_simulate_writes_cloud_and_report(simulated, capsys):
    stl, out = simulated
    doc = json.loads((out / "simulation.json").read_text())
    assert set(doc) == SIMULATION_KEYS
    prof, pts, cov, dev = doc["profiles"], doc["points"], doc["coverage"], doc["deviation"]
    assert prof["points_per_profile"] == 640 and prof["count"] == len(prof["points"]) > 50
    assert prof["rays"] == 640 * prof["count"] and sum(prof["rays_by_status"].values()) == prof["rays"]
    assert pts["count"] == sum(prof["points"]) > 0 and pts["frame"] == "robot base"
    assert pts["fk_vs_planned_max_mm"] < 0.01
    for key in ("overall", "per_region", "unmeasured_by_reason_mm2", "unmeasured_facets", "method"):
        assert key in cov
    assert cov["overall"] > 0.99 and cov["scannable_area_mm2"] == pytest.approx(40_000.0, rel=1e-6)
    # Noise-free: the cloud lies on the CAD.
    for key in ("mean_mm", "std_mm", "max_abs_mm", "p95_abs_mm", "mean_abs_mm"):
        assert key in dev["stats"]
    assert dev["stats"]["mean_abs_mm"] <= 0.01
    # scan.ply holds the points, in the robot base frame (the plate sits at the cell's placement).
    cloud = read_cloud(out / "scan.ply")
    assert len(cloud) == pts["count"]
    assert np.abs(cloud[:, 2] - 600.0).max() < 1e-3  # T_base_part z = 600, the plate at part z = 0
    lo, hi = np.array(pts["bounds_mm"])
    assert np.allclose(cloud.min(axis=0), lo, atol=1e-3) and np.allclose(cloud.max(axis=0), hi, atol=1e-3)
    with np.load(out / "profiles.npz") as profiles:  # --profiles: every profile, compressed
        assert profiles["x_mm"].shape == (prof["count"], 640) and len(profiles["program_row"]) == prof["count"]
        assert int(np.isfinite(profiles["x_mm"]).sum()) == pts["count"]
    # The deviation colour map: the points coloured by their signed deviation.
    assert dev["map_file"] == "deviation.ply"
    import trimesh

    cmap = trimesh.load(out / "deviation.ply", process=False)
    assert len(cmap.vertices) == dev["stats"]["count"]
    assert np.asarray(cmap.colors).shape[0] == len(cmap.vertices)


def test_simulate_with_noise(simulated, tmp_path, capsys):
    import shutil

    out = tmp_path / "noisy"  # a copy: the shared folder keeps its noise-free scan.ply
    shutil.copytree(simulated[1], out)
    assert _main(["simulate", out, "--noise-um", "12", "--seed", "3"]) == 0
    printed = capsys.readouterr().out
    # By default only the cloud and the report: the copied profiles and map of the first run are gone.
    assert not (out / "profiles.npz").exists() and not (out / "deviation.ply").exists()
    assert f"wrote {out / 'scan.ply'}, {out / 'simulation.json'}\n" in printed
    assert "coverage" in printed and "deviation after ICP" in printed and "M rays/s" in printed
    doc = json.loads((out / "simulation.json").read_text())
    assert doc["scanner"]["noise_z_um"] == 12.0
    # Plate seen straight down: the z noise is the deviation (12 um).
    assert doc["deviation"]["stats"]["std_mm"] == pytest.approx(0.012, rel=0.15)


def test_compare_ply_and_csv(simulated, tmp_path, capsys):
    stl, out = simulated
    res = tmp_path / "cmp.json"
    assert _main(["compare", stl, out / "scan.ply", "--out", res, "--map", tmp_path / "map.ply"]) == 0
    printed = capsys.readouterr().out
    assert "deviation: mean" in printed and "colour map" in printed
    assert len(read_cloud(tmp_path / "map.ply")) == len(read_cloud(out / "scan.ply"))
    doc = json.loads(res.read_text())
    assert doc["stats"]["mean_abs_mm"] <= 0.01 and doc["icp_correction_mm"] < 0.05
    assert "facet_mean_mm" in doc and "colour_limit_mm" in doc
    # The same cloud as an XYZ CSV, 0.3 mm above the CAD and without ICP: the offset is measured.
    cloud = read_cloud(out / "scan.ply")
    csv = tmp_path / "cloud.csv"
    csv.write_text("x_mm,y_mm,z_mm\n" + "\n".join(f"{x:.5f},{y:.5f},{z + 0.3:.5f}" for x, y, z in cloud[::7]) + "\n")
    res2 = tmp_path / "cmp2.json"
    assert _main(["compare", stl, csv, "--no-icp", "--out", res2]) == 0
    s = json.loads(res2.read_text())["stats"]
    assert s["mean_mm"] == pytest.approx(0.3, abs=1e-3) and s["std_mm"] < 1e-3
    # A headerless XYZ file of the same points gives the same figures.
    xyz = tmp_path / "cloud.xyz"
    xyz.write_text("\n".join(f"{x:.5f} {y:.5f} {z + 0.3:.5f}" for x, y, z in cloud[::7]) + "\n")
    assert _main(["compare", stl, xyz, "--no-icp", "--out", res2]) == 0
    assert json.loads(res2.read_text())["stats"]["mean_mm"] == pytest.approx(s["mean_mm"], abs=1e-9)
    # With ICP the offset is taken out again.
    assert _main(["compare", stl, csv, "--out", res2]) == 0
    assert json.loads(res2.read_text())["stats"]["mean_abs_mm"] < 0.01


def test_simulate_errors(tmp_path, capsys):
    assert _main(["simulate", tmp_path / "nothing"]) == 2
    err = capsys.readouterr().err
    assert "is not a folder" in err and "workbench plan" in err and "Traceback" not in err
    empty = tmp_path / "empty"
    empty.mkdir()
    assert _main(["simulate", empty]) == 2
    assert "plan.json not found" in capsys.readouterr().err
    # A plan without a robot program cannot be simulated.
    stl = write_stl(tmp_path / "p.stl", *plate(size=100.0, n=2))
    assert _main(["plan", stl, "--out", tmp_path / "norobot", "--robot", "none"]) == 0
    capsys.readouterr()
    assert _main(["simulate", tmp_path / "norobot"]) == 2
    err = capsys.readouterr().err
    assert "--robot none" in err and "re-plan with a robot" in err


def test_simulate_refuses_an_edited_program(simulated, tmp_path, capsys):
    import shutil

    _, out = simulated
    d = tmp_path / "edited"
    shutil.copytree(out, d)
    lines = (d / "program.csv").read_text().splitlines()
    (d / "program.csv").write_text("\n".join(lines[:-3]) + "\n")
    assert _main(["simulate", d]) == 2
    assert "does not re-create" in capsys.readouterr().err


def test_compare_errors(simulated, tmp_path, capsys):
    stl, out = simulated
    bad = tmp_path / "bad.ply"
    bad.write_text("this is no ply\n")
    assert _main(["compare", stl, bad]) == 2
    err = capsys.readouterr().err
    assert "could not be read as PLY" in err and "Traceback" not in err
    (tmp_path / "bad.csv").write_text("a,b,c\n1,2,3\n")
    assert _main(["compare", stl, tmp_path / "bad.csv"]) == 2
    assert "x_mm,y_mm,z_mm" in capsys.readouterr().err
    (tmp_path / "cloud.stl").write_text("solid\n")
    assert _main(["compare", stl, tmp_path / "cloud.stl"]) == 2
    assert "unsupported point cloud type" in capsys.readouterr().err
    assert _main(["compare", stl, tmp_path / "missing.ply"]) == 2
    assert "not found" in capsys.readouterr().err
    # A cloud far from the part (wrong placement): refused with what to check.
    assert _main(["compare", stl, out / "scan.ply", "--placement", "0,0,0,0,0,0"]) == 2
    assert "does not lie near the part" in capsys.readouterr().err
