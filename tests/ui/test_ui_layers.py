"""The modules of ``workbench.ui`` import only the layers above them (as ``workbench/ui/__init__.py``
states), nothing imports the app, and none is over 600 lines."""

from __future__ import annotations

import ast
from pathlib import Path

UI = Path(__file__).resolve().parents[2] / "workbench" / "ui"
#: Top to bottom: a module may import only modules listed before it.
LAYERS = ("session", "worker", "cellscene", "draw", "timeline", "camera", "regions", "state", "library", "panels",
          "waves", "controls", "roles", "scene", "animator", "presenter", "picker", "display", "record", "app")
NO_VISER = ("session", "worker", "cellscene", "draw", "timeline", "camera", "state", "library", "panels", "waves")


def _imports(path: Path) -> set[str]:
    """Every module name imported anywhere in the file (also inside functions)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            if node.module == "workbench.ui":
                names.update(f"workbench.ui.{a.name}" for a in node.names)
    return names


def test_every_ui_module_is_in_a_layer():
    modules = {p.stem for p in UI.glob("*.py")} - {"__init__"}
    assert modules == set(LAYERS)


def test_ui_modules_import_only_the_layers_above():
    for i, name in enumerate(LAYERS):
        imported = _imports(UI / f"{name}.py")
        peers = {m.split(".")[2] for m in imported if m.startswith("workbench.ui.")}
        below = peers - set(LAYERS[:i])
        assert not below, f"workbench.ui.{name} imports {sorted(below)} (same layer or below)"
        if name in NO_VISER:
            assert not any(m == "viser" or m.startswith("viser.") for m in imported), f"{name} imports viser"
    assert "workbench.ui.app" not in _imports(UI / "__init__.py")


def test_no_ui_module_over_600_lines():
    for p in UI.glob("*.py"):
        assert len(p.read_text().splitlines()) <= 600, p.name
