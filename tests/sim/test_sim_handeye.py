"""Hand-eye calibration (eqs. 8-13) from synthetic scans of fixed points with a known transform."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from workbench.frames import pose_from_xyz_rpy_deg
from workbench.sim.handeye import (
    COLUMNS,
    CalibrationError,
    HandEyeScans,
    calibrate,
    hand_eye_error,
    linear_hand_eye,
    read_table,
    synthetic_scans,
    write_table,
)

#: A known hand-eye, deliberately not the cell's default (rotated, off-axis).
T_TRUE = pose_from_xyz_rpy_deg(np.array([62.5, -4.0, 151.0]), np.array([1.5, -2.0, 91.0]))
#: Five fixed points in the base frame, not in one plane (as the article's).
POINTS = np.array([[1500, 0, 600], [1650, 100, 620], [1550, -120, 700], [1700, -50, 650], [1600, 80, 760.0]])


def _scans(seed=0, points=POINTS, per_point=3, **kw) -> HandEyeScans:
    return synthetic_scans(T_TRUE, points, per_point, rng=np.random.default_rng(seed), **kw)


def test_noise_free_recovery():
    result = calibrate(_scans())
    err = hand_eye_error(result.T_flange_scanner, T_TRUE)
    assert err["translation_mm"] <= 1e-3
    assert err["at_standoff_mm"] <= 1e-3
    assert err["rotation_deg"] <= 1e-4
    assert result.residuals_mm.max() <= 1e-3
    for j, name in enumerate(f"P{k + 1}" for k in range(len(POINTS))):
        assert np.abs(result.points_base[name] - POINTS[j]).max() <= 1e-3
    # The linear solution (eqs. 12-13) alone is already exact without noise.
    lin = hand_eye_error(result.T_linear, T_TRUE)
    assert lin["translation_mm"] <= 1e-3 and lin["rotation_deg"] <= 1e-4
    d = result.as_dict()
    assert np.allclose(np.array(d["T_flange_scanner"]), T_TRUE, atol=1e-6)
    assert d["residuals"]["rms_mm"] <= 1e-3 and len(d["residuals"]["per_scan_mm"]) == 15
    # The cell-file pose reproduces the matrix.
    y = d["cell_yaml"]
    T = pose_from_xyz_rpy_deg(np.array([y["x"], y["y"], y["z"]]), np.array([y["rx"], y["ry"], y["rz"]]))
    assert np.allclose(T, T_TRUE, atol=1e-5)


def test_noisy_five_points_three_scans_over_seeds(capsys):
    """12 um scanner noise, 0.05 mm robot position noise, 5 points x 3 scans, 10 seeds.

    The origin of the scanner frame lies ~240 mm from what it measures, so a rotation error of
    0.1 deg moves it by ~0.4 mm while points at the standoff stay within ~0.1 mm: the bounds are
    per quantity (seen over 20 seeds: translation max 0.51 mm, rotation 0.125 deg, at standoff
    0.12 mm).
    """
    errs = []
    for seed in range(10):
        scans = _scans(seed, robot_noise_mm=0.05, scanner_noise_mm=0.012)
        result = calibrate(scans)
        errs.append(hand_eye_error(result.T_flange_scanner, T_TRUE))
        # Residuals are of the order of the noise, not of a wrong fit.
        assert np.sqrt(np.mean(result.residuals_mm**2)) < 0.2
        R = result.T_flange_scanner[:3, :3]
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-9) and np.linalg.det(R) > 0
    t = np.array([e["translation_mm"] for e in errs])
    r = np.array([e["rotation_deg"] for e in errs])
    s = np.array([e["at_standoff_mm"] for e in errs])
    assert np.median(t) < 0.5 and t.max() < 1.0
    assert np.median(r) < 0.15 and r.max() < 0.3
    assert np.median(s) < 0.15 and s.max() < 0.3
    # Not exact: the noise really is there (a test that cannot pass trivially).
    assert t.min() > 1e-4
    with capsys.disabled():
        print(f"\nhand-eye 5x3, noise 12 um / 0.05 mm, 10 seeds: translation median {np.median(t):.3f} max {t.max():.3f} mm, "
              f"rotation median {np.median(r):.4f} max {r.max():.4f} deg, at standoff max {s.max():.3f} mm")  # fmt: skip


def test_too_few_points_refused():
    with pytest.raises(CalibrationError, match="too few points.*at least 3"):
        calibrate(_scans(points=POINTS[:2]))


def test_point_scanned_once_refused():
    s = _scans()
    keep = np.array([i for i in range(len(s)) if not (s.point[i] == "P2" and i % 3)])
    one = HandEyeScans(tuple(np.array(s.point)[keep]), s.R_base_flange[keep], s.t_base_flange[keep],
                       s.xs_mm[keep], s.zs_mm[keep])  # fmt: skip
    with pytest.raises(CalibrationError, match="P2 scanned only once"):
        calibrate(one)


def test_coplanar_points_refused():
    flat = POINTS.copy()
    flat[:, 2] = 650.0
    with pytest.raises(CalibrationError, match="one plane"):
        calibrate(_scans(points=flat))
    # Accepted on request, and still exact without noise.
    result = calibrate(_scans(points=flat), allow_coplanar=True)
    assert hand_eye_error(result.T_flange_scanner, T_TRUE)["translation_mm"] < 1e-3


def test_collinear_points_refused():
    line = np.array([[1500, 0, 600], [1600, 0, 600], [1700, 0, 600.0]])
    with pytest.raises(CalibrationError, match="one line"):
        calibrate(_scans(points=line))


def test_degenerate_poses_refused():
    # Every scan looks straight down and turns only about the laser axis: rotations about one axis.
    with pytest.raises(CalibrationError, match="degenerate robot poses.*two different axes"):
        calibrate(_scans(tilt_deg=0.0))
    # One flange orientation for every scan: pure translations.
    s = _scans()
    same = HandEyeScans(s.point, np.repeat(s.R_base_flange[:1], len(s), axis=0), s.t_base_flange, s.xs_mm, s.zs_mm)
    with pytest.raises(CalibrationError, match="degenerate robot poses"):
        calibrate(same)


def test_linear_solution_needs_rank_nine():
    s = _scans(tilt_deg=0.0)
    index = np.array([int(p[1:]) - 1 for p in s.point])
    with pytest.raises(CalibrationError, match="rank < 9"):
        linear_hand_eye(s, index, len(POINTS))


def test_table_round_trip(tmp_path):
    s = _scans(3, robot_noise_mm=0.05, scanner_noise_mm=0.012)
    path = write_table(tmp_path / "table.csv", s)
    assert path.read_text().splitlines()[0] == ",".join(COLUMNS)
    back = read_table(path)
    assert back.point == s.point
    assert np.allclose(back.R_base_flange, s.R_base_flange, atol=1e-10)
    assert np.allclose(back.t_base_flange, s.t_base_flange, atol=1e-6)
    assert np.allclose(back.xs_mm, s.xs_mm, atol=1e-6) and np.allclose(back.zs_mm, s.zs_mm, atol=1e-6)
    a, b = calibrate(s), calibrate(back)
    assert np.abs(a.T_flange_scanner - b.T_flange_scanner).max() < 1e-4


def test_bad_tables(tmp_path):
    p = tmp_path / "t.csv"
    with pytest.raises(CalibrationError, match="not found"):
        read_table(p)
    p.write_text("")
    with pytest.raises(CalibrationError, match="empty"):
        read_table(p)
    p.write_text("point,q1,q2,q3,q4,x_mm,y_mm,z_mm\n")
    with pytest.raises(CalibrationError, match="missing column.*xs_mm, zs_mm"):
        read_table(p)
    p.write_text(",".join(COLUMNS) + "\n")
    with pytest.raises(CalibrationError, match="no scans"):
        read_table(p)
    p.write_text(",".join(COLUMNS) + "\nP1,1,0,0,0,1,2,3,abc,240\n")
    with pytest.raises(CalibrationError, match="line 2"):
        read_table(p)
    p.write_text(",".join(COLUMNS) + "\nP1,0,0,0,0,1,2,3,4,240\n")
    with pytest.raises(CalibrationError, match="quaternion"):
        read_table(p)


def _main(argv):
    from workbench.cli import main

    return main([str(a) for a in argv])


def test_calibrate_cli_and_cell_file(tmp_path, capsys):
    """`workbench calibrate TABLE.csv --out RESULT.json`, then a cell file that takes RESULT.json."""
    from workbench.robot.cell import DEFAULT_CELL_PATH, load_cell
    from workbench.robot.errors import CellError

    table = write_table(tmp_path / "table.csv", _scans(5))
    out = tmp_path / "res" / "RESULT.json"
    assert _main(["calibrate", table, "--out", out]) == 0
    printed = capsys.readouterr().out
    assert "residual RMS" in printed and "T_flange_scanner" in printed
    doc = json.loads(out.read_text())
    T = np.array(doc["T_flange_scanner"])
    assert T.shape == (4, 4) and np.abs(T - T_TRUE).max() < 1e-6
    assert doc["residuals"]["rms_mm"] < 1e-3 and len(doc["residuals"]["per_scan_mm"]) == 15
    assert set(doc["residuals"]["per_point"]) == {f"P{k}" for k in range(1, 6)}

    # The cell file takes the result: scanner.T_flange_scanner_file instead of T_flange_scanner.
    text = DEFAULT_CELL_PATH.read_text()
    urdf = str(DEFAULT_CELL_PATH.parent / "irb6640_185_280.urdf")
    text = text.replace("urdf: irb6640_185_280.urdf", f"urdf: {urdf}")
    line = next(x for x in text.splitlines() if x.strip().startswith("T_flange_scanner:"))
    cell_path = tmp_path / "cell.yaml"
    cell_path.write_text(text.replace(line, "  T_flange_scanner_file: res/RESULT.json"))
    cell = load_cell(cell_path)
    assert np.abs(cell.T_flange_scanner - T_TRUE).max() < 1e-6
    # Both entries, or a missing / broken result file: clear errors naming the entry.
    cell_path.write_text(text.replace(line, line + "\n  T_flange_scanner_file: res/RESULT.json"))
    with pytest.raises(CellError, match="either T_flange_scanner or T_flange_scanner_file"):
        load_cell(cell_path)
    cell_path.write_text(text.replace(line, "  T_flange_scanner_file: nothing.json"))
    with pytest.raises(CellError, match="T_flange_scanner_file.*does not exist"):
        load_cell(cell_path)
    (tmp_path / "bad.json").write_text(json.dumps({"T_flange_scanner": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}))
    cell_path.write_text(text.replace(line, "  T_flange_scanner_file: bad.json"))
    with pytest.raises(CellError, match="not a rigid transform"):
        load_cell(cell_path)


def test_calibrate_cli_errors(tmp_path, capsys):
    flat = POINTS.copy()
    flat[:, 2] = 650.0
    table = write_table(tmp_path / "flat.csv", _scans(points=flat))
    out = tmp_path / "RESULT.json"
    assert _main(["calibrate", table, "--out", out]) == 2
    err = capsys.readouterr().err
    assert "one plane" in err and "Traceback" not in err and not out.exists()
    assert _main(["calibrate", table, "--out", out, "--allow-coplanar"]) == 0
    assert out.is_file()
    assert _main(["calibrate", Path(tmp_path / "none.csv"), "--out", out]) == 2
    assert "not found" in capsys.readouterr().err


def _median_errors(key: str, seeds: int, refine: bool = True, **kw) -> tuple[float, float, float, float]:
    """(median, p95) of the linear and of the final solution's ``key`` error over ``seeds`` tables."""
    noise = {k: kw.pop(k) for k in ("robot_noise_mm", "scanner_noise_mm")}
    lin, fin = [], []
    for seed in range(seeds):
        result = calibrate(_scans(seed, **noise, **kw), refine=refine, **noise)
        lin.append(hand_eye_error(result.T_linear, T_TRUE)[key])
        fin.append(hand_eye_error(result.T_flange_scanner, T_TRUE)[key])
    return float(np.median(lin)), float(np.percentile(lin, 95)), float(np.median(fin)), float(np.percentile(fin, 95))


def test_refinement_beats_the_linear_solution_when_the_scanner_noise_dominates():
    """The weighted fit knows a scanned point lies in the laser plane; the linear solution does not.

    0.05 mm scanner noise, 2 um robot noise, 40 seeds: seen median error at the standoff 0.038 mm
    (linear) against 0.020 mm (refined), translation 0.125 against 0.090 mm.
    """
    lin_med, _, ref_med, _ = _median_errors("at_standoff_mm", 40, robot_noise_mm=0.002, scanner_noise_mm=0.05)
    assert ref_med < 0.75 * lin_med, (lin_med, ref_med)
    lin_med, _, ref_med, _ = _median_errors("translation_mm", 40, robot_noise_mm=0.002, scanner_noise_mm=0.05)
    assert ref_med < 0.8 * lin_med, (lin_med, ref_med)


def test_refinement_beats_the_linear_solution_with_few_little_tilted_scans():
    """2 scans a point, tilts within 10 deg, the bench's noise (0.05 mm robot, 12 um scanner), 40 seeds:
    the orthonormality the linear solution lacks matters most here (seen p95 translation 1.58 mm
    linear against 0.89 mm refined)."""
    _, lin_p95, _, ref_p95 = _median_errors(
        "translation_mm", 40, robot_noise_mm=0.05, scanner_noise_mm=0.012, per_point=2, tilt_deg=10.0
    )
    assert ref_p95 < 0.8 * lin_p95, (lin_p95, ref_p95)


def test_without_refinement_the_result_is_the_linear_solution():
    result = calibrate(_scans(3, robot_noise_mm=0.05, scanner_noise_mm=0.012), refine=False)
    assert np.array_equal(result.T_flange_scanner, result.T_linear)
    assert result.optimizer == {"method": "linear only"}


def test_linear_translation_is_the_least_squares_optimum_for_its_rotation():
    """Eq. 13 closes n and a, then t is solved again with the rotation fixed: no nearby t fits better."""
    scans = _scans(5, robot_noise_mm=0.05, scanner_noise_mm=0.012)
    groups = scans.groups()
    index = np.empty(len(scans), dtype=np.int64)
    for k, rows in enumerate(groups.values()):
        index[rows] = k
    T_lin, _, _ = linear_hand_eye(scans, index, len(groups))

    def cost(t: np.ndarray) -> float:
        s = np.stack([scans.xs_mm, np.zeros(len(scans)), scans.zs_mm], axis=1)
        p = np.einsum("nij,nj->ni", scans.R_base_flange, s @ T_lin[:3, :3].T + t) + scans.t_base_flange
        means = np.array([p[index == k].mean(axis=0) for k in range(len(groups))])
        return float(np.sum((p - means[index]) ** 2))

    best = cost(T_lin[:3, 3])
    for d in np.vstack([np.eye(3), -np.eye(3)]) * 0.05:
        assert cost(T_lin[:3, 3] + d) > best


def test_noise_model_is_validated_and_recorded():
    scans = _scans(1, robot_noise_mm=0.05, scanner_noise_mm=0.012)
    with pytest.raises(CalibrationError, match="noise model"):
        calibrate(scans, robot_noise_mm=0.0, scanner_noise_mm=0.0)
    with pytest.raises(CalibrationError, match="noise model"):
        calibrate(scans, robot_noise_mm=-1.0)
    d = calibrate(scans, robot_noise_mm=0.1, scanner_noise_mm=0.02).as_dict()
    assert d["optimizer"]["noise_model_mm"] == {"robot": 0.1, "scanner": 0.02}


def test_refinement_converges():
    """The optimiser stops on its tolerances (status > 0), not on its evaluation budget (status 0)."""
    for seed in range(5):
        info = calibrate(_scans(seed, robot_noise_mm=0.05, scanner_noise_mm=0.012)).optimizer
        assert info["status"] > 0 and info["evaluations"] > 1, info
