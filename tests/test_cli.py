"""The command line and its outputs (plan.json, program.csv) on every benchmark part and on bad input."""

from __future__ import annotations

import csv
import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from workbench.cli import main
from workbench.errors import EXIT_INCOMPLETE, EXIT_INTERRUPTED, EXIT_OK
from workbench.export.csv import CSV_COLUMNS
from workbench.export.summary import incomplete_summary, left_out_lines

REPO = Path(__file__).resolve().parents[1]
EXPECTED = {"airfoil": (1, 1, 2, 2), "rotary": (1, 6, 1, None), "freeform": (1, 3, 1, None)}


def run_plan(tmp_path: Path, *args: str, robot: str = "none", method: str | None = "article") -> tuple[dict, list[dict]]:
    """plan.json and program.csv rows of ``workbench plan ARGS`` (the article's method, which the
    figures below are of; None: no --method, the default planner)."""
    out = tmp_path / "out"
    chosen = [] if method is None else ["--method", method]
    assert main(["plan", *args, *chosen, "--robot", robot, "--out", str(out)]) == 0
    report = json.loads((out / "plan.json").read_text())
    with open(out / "program.csv", newline="") as fh:
        reader = csv.DictReader(fh)
        assert tuple(reader.fieldnames[: len(CSV_COLUMNS)]) == CSV_COLUMNS
        rows = list(reader)
    return report, rows


@pytest.mark.parametrize("name", ["airfoil", "rotary", "freeform"])
def test_plan_benchmark_file(tmp_path: Path, name: str, capsys: pytest.CaptureFixture) -> None:
    # The paper's results, of the article's method.
    report, rows = run_plan(tmp_path, str(REPO / "parts" / f"{name}.stl"), robot="irb6640", method="article")
    assert report["robot"]["reachable_fraction"] == 1.0 and report["robot"]["colliding"] == 0
    lo_r, hi_r, lo_l, hi_l = EXPECTED[name]
    totals = report["totals"]
    assert lo_r <= totals["regions"] <= hi_r
    assert totals["layers"] >= lo_l and (hi_l is None or totals["layers"] <= hi_l)
    assert "theta_max" in capsys.readouterr().out

    # CSV and JSON tell the same story.
    kinds = [r["kind"] for r in rows]
    assert set(kinds) <= {"approach", "scan", "retract", "transit", "run-in", "run-out"}
    assert kinds.count("run-in") == kinds.count("run-out") == totals["lines"]  # one each per line (robot)
    assert kinds.count("scan") == totals["viewpoints"]
    # every layer has its approach and retract, but for moves straight from one layer to the next of one axis
    assert 1 <= kinds.count("approach") == kinds.count("retract") <= totals["layers"]
    assert [int(r["seq"]) for r in rows] == list(range(len(rows)))
    assert kinds[0] == "approach" and kinds[-1] == "retract"
    q = np.array([[float(r[c]) for c in ("qw", "qx", "qy", "qz")] for r in rows])
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
    # the plan's path is the program without its run-ins and run-outs (the robot's extension of each line)
    xyz = np.array([[float(r[c]) for c in ("x_mm", "y_mm", "z_mm")] for r in rows if r["kind"] not in ("run-in", "run-out")])
    polyline = float(np.linalg.norm(np.diff(xyz, axis=0), axis=1).sum())
    assert polyline == pytest.approx(totals["path_length_mm"], rel=1e-4)
    assert totals["path_length_mm"] == pytest.approx(totals["scan_length_mm"] + totals["transit_length_mm"], abs=0.05)
    assert totals["scan_time_s"] == pytest.approx(totals["scan_length_mm"] / 200.0, rel=1e-3)
    scan_lines = {(r["region"], r["layer"], r["line"]) for r in rows if r["kind"] == "scan"}
    assert len(scan_lines) == totals["lines"]
    assert all(int(r["line"]) >= 0 for r in rows if r["kind"] == "scan")

    # plan.json per region / layer figures add up.
    part = report["part"]
    assert part["facets"] > 0 and part["area_mm2"] > 0 and part["scannable_area_mm2"] <= part["area_mm2"]
    assert sum(r["facets"] for r in report["regions"]) == part["refined_facets"] - 0  # patches: nothing excluded
    layers = [layer for r in report["regions"] for layer in r["layers"]]
    assert sum(len(layer["lines"]) for layer in layers) == totals["lines"]
    assert sum(layer["viewpoints"] for layer in layers) == totals["viewpoints"]
    for layer in layers:
        lo, hi = layer["depth_window_mm"]
        assert hi - lo <= report["params"]["depth_of_field_mm"] + 1e-6
        assert layer["rectangle"]["length_mm"] >= layer["rectangle"]["width_mm"]
    assert set(report["timings_ms"]) >= {"refine", "segment", "layers", "rectangles", "lines", "viewpoints", "path"}


def test_plan_default_part_is_embedded_airfoil(tmp_path: Path) -> None:
    report, _ = run_plan(tmp_path, method="article")  # the paper's result: 1 region, 2 layers
    assert report["part"]["name"] == "airfoil"
    assert (report["totals"]["regions"], report["totals"]["layers"]) == (1, 2)
    assert report["method"]["theta_max_deg"] == pytest.approx(53.4, abs=1.0)


def test_plan_default_method_is_views(tmp_path: Path) -> None:
    """Without --method the CLI plans with the views planner; --method article is the article's."""
    report, _ = run_plan(tmp_path, method=None)
    assert report["method"]["planner"] == "views" and report["views"]["visible_area_mm2"] > 0
    article, _ = run_plan(tmp_path, method="article")
    assert article["method"]["planner"] == "article" and "views" not in article


class _Terminal(io.StringIO):
    """A stderr that says it is a terminal (the progress bar draws on it)."""

    def isatty(self) -> bool:
        return True


@pytest.mark.parametrize(("method", "theta"), [("views", "27"), ("article", "27")])
def test_plan_draws_the_planners_progress_on_a_terminal_only(tmp_path: Path, monkeypatch, capsys, method: str,
                                                             theta: str) -> None:  # fmt: skip
    terminal = _Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)  # (a theta_T no other test plans: no cached stage hides it)
    assert main(["plan", "--method", method, "--theta-t", theta, "--robot", "none", "--out", str(tmp_path / "a")]) == 0
    drawn = terminal.getvalue()
    assert f"\r{method}: " in drawn and "%" in drawn and drawn.endswith("\r")  # drawn, then its line cleared
    monkeypatch.undo()  # stderr no terminal (a pipe, a log, pytest's capture): nothing drawn
    assert main(["plan", "--method", method, "--theta-t", "26", "--robot", "none", "--out", str(tmp_path / "b")]) == 0
    assert "\r" not in capsys.readouterr().err


def test_plan_interrupted_ends_with_one_line_and_writes_nothing(tmp_path: Path, monkeypatch) -> None:
    from workbench.progress import TerminalProgress

    draw = TerminalProgress.__call__

    def ctrl_c_while_lines_are_laid(bar, fraction: float, label: str) -> None:
        draw(bar, fraction, label)
        if "candidate lines" in label:
            raise KeyboardInterrupt

    terminal = _Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    monkeypatch.setattr(TerminalProgress, "__call__", ctrl_c_while_lines_are_laid)
    out = tmp_path / "out"
    assert main(["plan", "--theta-t", "25", "--robot", "none", "--out", str(out)]) == EXIT_INTERRUPTED
    drawn = terminal.getvalue()
    assert "\rviews: " in drawn and "Traceback" not in drawn  # (the bar draws at most every 0.2 s)
    assert drawn.split("\r")[-1] == "workbench: plan interrupted (Ctrl+C) before it finished\n"  # after the bar's line
    assert not out.exists()


def test_plan_parameters_reach_the_plan(tmp_path: Path) -> None:
    report, rows = run_plan(tmp_path, "rotary", "--step", "2", "--rate", "100", "--width", "80", "--theta-t", "35")
    p = report["params"]
    assert (p["step_mm"], p["rate_hz"], p["scan_width_mm"], p["theta_t_deg"]) == (2.0, 100.0, 80.0, 35.0)
    scan = np.array([[float(r[c]) for c in ("x_mm", "y_mm", "z_mm")] for r in rows if r["kind"] == "scan"])
    lines = [(r["region"], r["layer"], r["line"]) for r in rows if r["kind"] == "scan"]
    same_line = np.array([a == b for a, b in zip(lines[:-1], lines[1:], strict=True)])
    steps = np.linalg.norm(np.diff(scan, axis=0), axis=1)[same_line]
    np.testing.assert_allclose(steps, 2.0, atol=1e-3)


def _closed_box(path: Path) -> None:
    trimesh.creation.box(extents=(300.0, 200.0, 100.0)).export(path)


def test_scan_all_keeps_fixture_facets(tmp_path: Path) -> None:
    box = tmp_path / "box.stl"
    _closed_box(box)
    report, _ = run_plan(tmp_path, str(box))
    assert report["part"]["excluded_facets"] == 2  # the bottom face rests on the fixture
    assert report["part"]["scannable_area_mm2"] == pytest.approx(300 * 200 + 2 * (300 * 100 + 200 * 100), rel=1e-6)
    assert report["totals"]["regions"] == 5
    report_all, _ = run_plan(tmp_path, str(box), "--scan-all")
    assert report_all["part"]["excluded_facets"] == 0
    assert report_all["totals"]["regions"] == 6


def test_units_scale_the_part(tmp_path: Path) -> None:
    box = tmp_path / "box.stl"
    trimesh.creation.box(extents=(10.0, 8.0, 4.0)).export(box)  # inches
    report, _ = run_plan(tmp_path, str(box), "--units", "in")
    np.testing.assert_allclose(report["part"]["extents_mm"], [254.0, 203.2, 101.6], atol=1e-3)
    report2, _ = run_plan(tmp_path, str(box), "--units", "in", "--scale", "0.5")
    np.testing.assert_allclose(report2["part"]["extents_mm"], [127.0, 101.6, 50.8], atol=1e-3)


BAD_INPUTS = [
    (["plan", "no/such/file.stl"], "not found"),
    (["plan", "rotary", "--step", "0"], "scan step"),
    (["plan", "rotary", "--step", "-1"], "scan step"),
    (["plan", "rotary", "--theta-t", "0"], "theta_T"),
    (["plan", "rotary", "--theta-t", "90"], "theta_T"),
    (["plan", "rotary", "--width", "0"], "scan width"),
    (["plan", "rotary", "--depth", "-5"], "depth of field"),
    (["plan", "rotary", "--depth", "600"], "depth of field"),
    (["plan", "rotary", "--rate", "0"], "profile rate"),
    (["plan", "rotary", "--width", "nan"], "finite"),
    (["plan", "rotary", "--step", "0.0001"], "scan poses"),
    (["plan", "rotary", "--units", "m"], "facets"),
    (["plan", "rotary", "--fill-gaps", "--robot", "none"], "needs a robot"),
    (["plan", "rotary", "--fill-gaps", "--coverage-target", "120"], "percentage"),
]


@pytest.mark.parametrize(("argv", "needle"), BAD_INPUTS)
def test_bad_input_exits_2_with_message(argv: list[str], needle: str, capsys: pytest.CaptureFixture, tmp_path: Path) -> None:
    assert main([*argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("workbench: error:") and needle in err
    assert "Traceback" not in err


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        (b"", "empty"),
        (b"solid empty\nendsolid empty\n", "no facets"),
        (b"\x00\x01garbage that is no mesh at all" * 3, "not a triangle mesh"),
    ],
)
def test_bad_files(tmp_path: Path, content: bytes, needle: str, capsys: pytest.CaptureFixture) -> None:
    bad = tmp_path / "bad.stl"
    bad.write_bytes(content)
    assert main(["plan", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert needle in err


def test_nan_vertices(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    bad = tmp_path / "nan.stl"
    mesh = trimesh.creation.box(extents=(100.0, 100.0, 100.0))
    mesh.vertices[0] = [np.nan, 0.0, 0.0]
    mesh.export(bad)
    assert main(["plan", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "NaN" in capsys.readouterr().err


def test_subprocess_no_traceback(tmp_path: Path) -> None:
    """The installed entry point: a bad file gives exit 2 and one line, no traceback."""
    bad = tmp_path / "bad.stl"
    bad.write_bytes(b"not a mesh")
    proc = subprocess.run(
        [sys.executable, "-m", "workbench.cli", "plan", str(bad), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and proc.stderr.count("\n") == 1


def test_part_facing_down_only(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    down = tmp_path / "down.stl"
    tri = trimesh.Trimesh(vertices=[[0, 0, 0], [0, 100, 0], [100, 0, 0]], faces=[[0, 1, 2]], process=False)
    tri.export(down)
    assert main(["plan", str(down), "--robot", "none", "--out", str(tmp_path / "o")]) == 2
    assert "nothing to scan" in capsys.readouterr().err
    assert main(["plan", str(down), "--robot", "none", "--scan-all", "--out", str(tmp_path / "o")]) == 0


def test_robot_outputs_and_options(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "r"
    assert main(["plan", "rotary", "--out", str(out)]) == EXIT_OK and "left out" not in capsys.readouterr().out
    report = json.loads((out / "plan.json").read_text())
    assert {"frames", "robot", "timing"} <= set(report)
    assert report["robot"]["reachable_fraction"] == 1.0 and report["robot"]["colliding"] == 0
    assert report["timing"]["cycle_s"] > report["timing"]["scan_s"] > 0
    assert (out / "program.mod").exists()
    header = (out / "program.csv").read_text().splitlines()[0].split(",")
    assert tuple(header[: len(CSV_COLUMNS)]) == CSV_COLUMNS and header[-3:] == ["reachable", "collision", "occluded"]
    assert (out / "program_data.mod").exists()
    # Out of reach: planned, reported, the files written but no RAPID module, exit EXIT_INCOMPLETE with
    # the summary of what was left out and what to try.
    far = tmp_path / "far"
    assert main(["plan", "rotary", "--placement", "5000,0,0,0,0,0", "--out", str(far)]) == EXIT_INCOMPLETE
    captured = capsys.readouterr()
    text = captured.out
    assert "out of the robot's reach" in text and not (far / "program.mod").exists()
    assert (far / "plan.json").is_file() and (far / "program.csv").is_file()
    far_report = json.loads((far / "plan.json").read_text())
    assert left_out_lines(far_report) and all(line in text for line in incomplete_summary(far_report))
    lines = far_report["robot"]["counts"]["lines"]
    assert f"left out: {lines} of {lines} scan lines" in text and "try: move the part: --placement" in text
    assert f"exit code {EXIT_INCOMPLETE}" in captured.err
    # Bad placement is bad input; --robot none gives the core's outputs only.
    assert main(["plan", "rotary", "--placement", "1,2,3", "--out", str(far)]) == 2
    core = tmp_path / "core"
    assert main(["plan", "rotary", "--robot", "none", "--out", str(core)]) == 0
    assert "robot" not in json.loads((core / "plan.json").read_text())
    assert not (core / "program.mod").exists()


@pytest.mark.parametrize("method", ["article-unordered", "kmeans", "box"])
def test_plan_method_is_planned_and_recorded(tmp_path: Path, method: str) -> None:
    report, rows = run_plan(tmp_path, "rotary", method=method)
    assert report["method"]["planner"] == method
    default, _ = run_plan(tmp_path / "default", "rotary", method=None)
    assert default["method"]["planner"] == "views"
    # Same part, another plan: the rows describe that plan.
    assert sum(r["kind"] == "scan" for r in rows) == report["totals"]["viewpoints"]
    assert (report["totals"]["lines"], report["totals"]["path_length_mm"]) != (
        default["totals"]["lines"], default["totals"]["path_length_mm"]
    )


def test_unknown_method_is_refused(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["plan", "rotary", "--method", "magic"])
    assert exc.value.code == 2 and "invalid choice" in capsys.readouterr().err


def test_serve_takes_robot_and_cell_like_plan(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """`serve --cell` reads the cell before any server starts: a missing one is bad input (exit 2)."""
    from workbench.cli import build_parser, cell_from_args
    from workbench.resources import default_cell_path

    args = build_parser().parse_args(["serve", "--cell", str(default_cell_path()), "--robot", "none"])
    assert cell_from_args(args).source == default_cell_path() and args.robot == "none"
    assert main(["serve", "--cell", str(tmp_path / "missing.yaml")]) == 2
    assert "missing.yaml does not exist" in capsys.readouterr().err
    assert main(["serve", "--robot", str(tmp_path / "missing.urdf")]) == 2


def test_bench_output_folder(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """bench writes into bench-out/ by default, docs/ only with --write-docs, never both."""
    from workbench.cli import BENCH_OUT, bench_out_dir, build_parser

    parse = build_parser().parse_args
    assert bench_out_dir(parse(["bench", "--quick"])) == Path(BENCH_OUT)
    assert bench_out_dir(parse(["bench", "--out", str(tmp_path)])) == tmp_path
    assert bench_out_dir(parse(["bench", "--write-docs"])) == Path("docs")
    assert main(["bench", "--write-docs", "--out", str(tmp_path)]) == 2
    assert "--write-docs" in capsys.readouterr().err and not list(tmp_path.iterdir())
