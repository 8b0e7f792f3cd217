"""The README tells the truth: its examples run with the exit codes it gives, its program.csv columns
are the written header, its exit codes are the code's, its synopsis holds exactly the options of
``--help`` (so an option added or removed anywhere shows up here), and every option's help says its
default.

The README marks the checked parts with HTML comments: ``<!-- readme-synopsis -->``,
``<!-- readme-examples -->``, ``<!-- readme-csv-columns -->``, ``<!-- readme-exit-codes -->``, each
closed by ``<!-- /readme-... -->``; the Python example is the ```` ```python ```` block. docs/cell.md
explains every key of every shipped cell file.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import re
import shlex
from pathlib import Path

import pytest

from workbench.cli import HelpFormatter, build_parser, main
from workbench.errors import EXIT_CODES
from workbench.export.csv import CSV_COLUMNS, ROBOT_CSV_COLUMNS, SETUP_CSV_COLUMNS

README = Path(__file__).resolve().parents[1] / "README.md"
TEXT = README.read_text(encoding="utf-8")
#: Long options the README may name that are not the workbench's (docker run's).
FOREIGN_OPTIONS = {"--rm"}


def marked(name: str) -> str:
    """The README text between ``<!-- readme-NAME ... -->`` and ``<!-- /readme-NAME -->``."""
    found = re.search(rf"<!-- readme-{name}\b[^>]*-->\n(.*?)<!-- /readme-{name} -->", TEXT, re.S)
    assert found, f"README.md has no marked block readme-{name}"
    return found.group(1)


def table_rows(block: str) -> list[list[str]]:
    """The body rows of the markdown table in ``block`` (header and rule left out), cells stripped."""
    rows = [[c.strip() for c in line.strip().strip("|").split("|")] for line in block.splitlines() if line.startswith("|")]
    return rows[2:]


def subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    (action,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def option_strings(parser: argparse.ArgumentParser) -> set[str]:
    return {o for a in parser._actions for o in a.option_strings if o.startswith("--") and o != "--help"}


# ------------------------------------------------------------------------------------ examples


def example_lines() -> list[tuple[str, int]]:
    """(command line, documented exit code) of every line of the examples block."""
    lines = []
    for line in marked("examples").splitlines():
        if not line.startswith("workbench "):
            continue
        command, _, comment = line.partition("#")
        code = re.match(r"\s*exit (\d+)", comment)
        assert code, f"README example without '# exit N': {line}"
        lines.append((command.strip(), int(code.group(1))))
    assert lines, "README examples block holds no workbench line"
    return lines


@pytest.fixture(scope="module")
def examples(tmp_path_factory) -> tuple[Path, list[tuple[str, int, int, str]]]:
    """Run every README example in one empty folder: (folder, [(line, documented, actual, stdout)])."""
    folder = tmp_path_factory.mktemp("readme")
    ran = []
    with contextlib.chdir(folder):
        for line, documented in example_lines():
            out = io.StringIO()
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
                actual = main(shlex.split(line)[1:])
            ran.append((line, documented, actual, out.getvalue()))
    return folder, ran


def test_examples_exit_with_the_documented_codes(examples) -> None:
    _, ran = examples
    wrong = [f"{line}: README says {doc}, got {got}" for line, doc, got, _ in ran if doc != got]
    assert not wrong, "\n".join(wrong)
    assert {doc for _, doc, _, _ in ran} <= set(EXIT_CODES)


def test_example_outputs_are_the_documented_files(examples) -> None:
    """The files the Outputs section names, and no others (simulate's extra files only on request)."""
    folder, _ = examples
    def rapid(names: set[str]) -> bool:  # program.mod (or program_1.mod ... program_main.mod) and program_data.mod
        return "program_data.mod" in names and ("program.mod" in names or "program_main.mod" in names)

    airfoil = {p.name for p in (folder / "plan-airfoil").iterdir()}
    assert rapid(airfoil) and {n for n in airfoil if not n.endswith(".mod")} == {"plan.json", "program.csv"}
    assert {p.name for p in (folder / "plan-core").iterdir()} == {"plan.json", "program.csv"}
    rotary = {p.name for p in (folder / "plan-rotary").iterdir()}
    assert rapid(rotary)
    assert {n for n in rotary if not n.endswith(".mod")} == {"plan.json", "program.csv", "scan.ply", "simulation.json"}
    assert {p.name for p in (folder / "far").iterdir()} == {"plan.json", "program.csv"}
    assert (folder / "compare.json").is_file()


def test_csv_columns_are_the_written_header(examples) -> None:
    """Every program.csv column is documented with its unit and meaning, in the written order."""
    folder, _ = examples
    rows = table_rows(marked("csv-columns"))
    documented = tuple(r[0].strip("`") for r in rows)
    assert all(len(r) == 3 and r[1] and r[2] for r in rows), "each column needs a unit (or -) and a meaning"
    assert documented == SETUP_CSV_COLUMNS  # the last two only in a program of several set-ups
    header = (folder / "plan-airfoil" / "program.csv").read_text().splitlines()[0].split(",")
    assert tuple(header) == documented[: len(ROBOT_CSV_COLUMNS)] == ROBOT_CSV_COLUMNS
    core = (folder / "plan-core" / "program.csv").read_text().splitlines()[0].split(",")
    assert tuple(core) == documented[: len(CSV_COLUMNS)] == CSV_COLUMNS


def test_exit_codes_are_the_codes() -> None:
    rows = table_rows(marked("exit-codes"))
    documented = {int(r[0]): r[1] for r in rows}
    assert set(documented) == set(EXIT_CODES)
    for code, meaning in EXIT_CODES.items():  # the same meaning: the README's text starts with the code's word
        word = re.split(r"[:(]", meaning)[0].strip()
        assert documented[code].startswith(word), (code, documented[code], word)


def test_python_example_runs_and_matches_the_cli(tmp_path: Path) -> None:
    (code,) = re.findall(r"```python\n(.*?)```", TEXT, re.S)
    out = io.StringIO()
    with contextlib.chdir(tmp_path), contextlib.redirect_stdout(out):
        exec(compile(code, "README.md", "exec"), {"__name__": "readme_example"})
    regions, path_mm = out.getvalue().split()
    # "as `workbench plan rotary`": the same regions and path length as the command line.
    assert main(["plan", "rotary", "--robot", "none", "--out", str(tmp_path / "cli")]) == 0
    import json

    totals = json.loads((tmp_path / "cli" / "plan.json").read_text())["totals"]
    assert int(regions) == totals["regions"] and float(path_mm) == pytest.approx(totals["path_length_mm"], abs=0.01)


# ------------------------------------------------------------------------------------ options


def synopsis() -> dict[str | None, set[str]]:
    """{command (None: the top-level parser): the long options the README's synopsis gives it}."""
    options: dict[str | None, set[str]] = {}
    command: str | None = None
    for line in marked("synopsis").splitlines():
        if line.startswith("workbench "):
            first = line.split()[1]
            command = None if first.startswith("[") else first
            options.setdefault(command, set())
        if command is not None or line.startswith("workbench ["):
            options[command] |= set(re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", line.split(" COMMAND")[0]))
    return options


def test_synopsis_has_exactly_the_options_of_help() -> None:
    parser = build_parser()
    documented = synopsis()
    actual: dict[str | None, set[str]] = {None: option_strings(parser)}
    actual.update({name: option_strings(p) for name, p in subparsers(parser).items()})
    assert set(documented) == set(actual), "commands: README synopsis vs workbench --help"
    drift = []
    for command, opts in actual.items():
        name = command or "workbench"
        drift += [f"{name} {o}: in --help, not in the README synopsis" for o in sorted(opts - documented[command])]
        drift += [f"{name} {o}: in the README synopsis, not in --help" for o in sorted(documented[command] - opts)]
    assert not drift, "\n".join(drift)


def test_every_option_the_readme_names_exists() -> None:
    parser = build_parser()
    known = option_strings(parser).union(*(option_strings(p) for p in subparsers(parser).values()))
    named = set(re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", TEXT))
    assert not named - known - FOREIGN_OPTIONS - {"--help"}, sorted(named - known - FOREIGN_OPTIONS)


def test_help_shows_every_default() -> None:
    """Every option that takes a value says its default in --help (flags are off by default)."""
    missing = []
    for name, p in subparsers(build_parser()).items():
        formatter = HelpFormatter(name)
        for a in p._actions:
            if not a.option_strings or a.nargs == 0 or a.required:
                continue
            if "default" not in formatter._get_help_string(a).lower():
                missing.append(f"{name} {a.option_strings[0]}")
    assert not missing, "options whose --help says no default: " + ", ".join(missing)


# ------------------------------------------------------------------------------------ cell keys


def cell_keys(node: object, prefix: str = "") -> set[str]:
    """The dotted keys of a cell file's mappings (``robot.opw.a1``); pose entries count as one key."""
    if not isinstance(node, dict) or {"x", "y", "z", "rx", "ry", "rz"} >= set(node) and prefix:
        return set()
    keys = set()
    for key, value in node.items():
        dotted = f"{prefix}.{key}" if prefix else str(key)
        keys |= {dotted} | cell_keys(value, dotted)
    return keys


def test_every_cell_key_is_explained_in_docs_cell_md() -> None:
    """docs/cell.md explains every key of every shipped cell file: a section ``### `top``` per
    top-level key, naming each key below it (its first level in backticks, its last as a word)."""
    import yaml

    from workbench.resources import CELL_FILE, robots_dir

    doc = (README.parent / "docs" / "cell.md").read_text(encoding="utf-8")
    sections = dict(re.findall(r"^### `(\w+)`[^\n]*\n(.*?)(?=^### |^## |\Z)", doc, re.S | re.M))
    cells = sorted(robots_dir().glob(f"*/{CELL_FILE}"))
    assert cells
    missing = set()
    for cell in cells:
        for key in cell_keys(yaml.safe_load(cell.read_text(encoding="utf-8"))):
            top, *rest = key.split(".")
            text = sections.get(top)
            if text is None or rest and (f"`{rest[0]}" not in text or not re.search(rf"\b{rest[-1]}\b", text)):
                missing.add(f"{cell.parent.name}: {key}")
    assert not missing, "keys not explained in docs/cell.md: " + ", ".join(sorted(missing))
    assert "docs/cell.md" in TEXT
