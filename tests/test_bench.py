"""`workbench bench --quick` runs and writes a report whose tables parse."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from workbench.bench.common import fitted_exponent
from workbench.bench.report import CLOSING_LOAD, run_bench, splice_sections
from workbench.errors import ParameterError


def _tables(text: str) -> list[list[list[str]]]:
    tables, current = [], []
    for line in text.splitlines():
        if line.startswith("|"):
            current.append([c.strip() for c in line.strip("|").split("|")])
        elif current:
            tables.append(current)
            current = []
    if current:
        tables.append(current)
    return tables


def test_fitted_exponent_recovers_a_power_law() -> None:
    xs = [1e4, 1e5, 1e6]
    assert abs(fitted_exponent(xs, [3e-6 * x**1.3 for x in xs]) - 1.3) < 1e-9


def test_quick_bench_report(tmp_path: Path) -> None:
    out = tmp_path / "benchmarks.md"
    text = run_bench(quick=True, out=out)
    assert out.read_text() == text
    tables = _tables(text)
    assert len(tables) >= 3
    for table in tables:
        header, rule, *rows = table
        assert all(set(c) <= set("-:") for c in rule) and len(rule) == len(header)
        assert rows and all(len(r) == len(header) for r in rows)
    parts = {r[0]: dict(zip(tables[0][0], r, strict=True)) for r in tables[0][2:]}
    assert set(parts) == {"airfoil", "rotary", "freeform"}
    assert parts["airfoil"]["regions"] == "1" and parts["airfoil"]["layers"] == "2"
    for row in parts.values():
        assert float(row["plan ms"].replace(",", "")) > 0
        assert row["goal <= 50 ms"] in ("met", "NOT met")
    # Every goal carries its mark: a "goal" column holds one, a "Goal:" line ends with one.
    marks = ("met", "NOT met", "not measured")
    for table in tables:
        for k, name in enumerate(table[0]):
            if name.startswith("goal") and "(" not in name:
                assert all(r[k] in marks for r in table[2:]), name
    goal_lines = [line for line in text.splitlines() if line.startswith("- Goal:")]
    assert len(goal_lines) >= 6
    assert all(line.rstrip(".").endswith(marks) for line in goal_lines), goal_lines
    exponent = float(re.search(r"Fitted exponent.*\*\*([-0-9.]+)\*\*", text).group(1))
    assert 0.3 < exponent < 2.5
    assert "cores" in text and "Python" in text


def test_only_replaces_its_sections_and_keeps_the_rest() -> None:
    old = "\n".join([
        "# Benchmarks", "", "intro",
        "## Planning the benchmark parts (defaults: w 100)", "", "old planning", "",
        "## Simulated scanning (embree; one core)", "", "old sim", "",
        f"{CLOSING_LOAD} 0.50.", "",
    ])
    new = ["## Planning the benchmark parts (defaults: w 120)", "", "new planning", "",
           "## Layer ordering", "", "new ordering", ""]
    text = splice_sections(old, new, "*re-run*")
    assert "old planning" not in text and "new planning" in text and "w 120" in text
    assert "old sim" in text and "new ordering" in text
    assert text.index("new planning") < text.index("old sim") < text.index("new ordering")
    assert text.count("*re-run*") == 2
    assert text.rstrip().splitlines()[-1] == f"{CLOSING_LOAD} 0.50."


def test_only_names_the_sections_it_knows(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="no bench section nosuch: choose from planning"):
        run_bench(quick=True, out=tmp_path / "benchmarks.md", only=("nosuch",))
