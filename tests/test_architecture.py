"""The import rule of docs/architecture.md, checked on the import graph (imports inside functions
included, parsed with ``ast``), plus the module size limit and a headless planning core.

Layers, lowest first; a module may import its own package and any lower layer, nothing above or beside:

    base (errors, frames, params, resources) <- part, cad <- plan <- parts by name (benchparts, machined, machined_step, catalog)
    <- robot <- export <- sim <- ui | bench <- cli

Only cli imports ui (and bench.browser, which serves the browser to time it); nothing imports cli.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "workbench"
MAX_LINES = 600

#: Layers of the package, lowest first; each entry is the set of top-level names in that layer.
LAYERS: tuple[frozenset[str], ...] = (
    frozenset({"errors", "frames", "params", "resources", "progress"}),
    frozenset({"cleaning", "part", "cad"}),
    frozenset({"plan"}),
    frozenset({"benchparts", "machined", "machined_step", "catalog"}),
    frozenset({"robot"}),
    frozenset({"export"}),
    frozenset({"sim"}),
    frozenset({"ui", "bench"}),
    frozenset({"cli"}),
)
#: Names sharing a layer that may import each other (the base, and the parts by name).
SAME_LAYER_OK = (
    frozenset({"errors", "frames", "params", "resources", "progress"}),
    frozenset({"cleaning", "part", "cad"}),
    frozenset({"benchparts", "machined", "machined_step", "catalog"}),
)
#: (importing module, imported package) allowed beyond the layers: the browser-latency bench serves the UI.
EXCEPTIONS = frozenset({("workbench.bench.browser", "ui")})


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _type_checking_lines(tree: ast.Module) -> set[int]:
    """Line numbers inside ``if TYPE_CHECKING:`` blocks (those imports never run)."""
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for child in node.body:
                lines.update(range(child.lineno, (child.end_lineno or child.lineno) + 1))
    return lines


def import_graph() -> dict[str, set[str]]:
    """{module: the workbench modules it imports anywhere (module level or inside functions)}."""
    graph: dict[str, set[str]] = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        name = _module_name(path)
        tree = ast.parse(path.read_text(), filename=str(path))
        skip = _type_checking_lines(tree)
        package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
        targets: set[str] = set()
        for node in ast.walk(tree):
            if getattr(node, "lineno", None) in skip:
                continue
            if isinstance(node, ast.Import):
                targets.update(a.name for a in node.names if a.name.split(".")[0] == "workbench")
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")
                    base = base[: len(base) - node.level + 1]
                    module = ".".join(base + ([node.module] if node.module else []))
                else:
                    module = node.module or ""
                if module.split(".")[0] != "workbench":
                    continue
                targets.add(module)
                # ``from workbench.bench import report``: a submodule imported by name
                for alias in node.names:
                    if (PACKAGE.parent / (module.replace(".", "/") + "/" + alias.name + ".py")).is_file():
                        targets.add(f"{module}.{alias.name}")
        graph[name] = targets - {name}
    return graph


def _top(module: str) -> str | None:
    """The top-level name of a workbench module (``workbench.plan.lines`` -> ``plan``); None for the root."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def _layer(top: str) -> int:
    for rank, names in enumerate(LAYERS):
        if top in names:
            return rank
    raise AssertionError(f"workbench.{top} is in no layer of the import rule: add it to LAYERS and docs/architecture.md")


def violations(graph: dict[str, set[str]]) -> list[str]:
    """Every import against the rule, as 'importer -> imported: why'."""
    out = []
    for module, targets in sorted(graph.items()):
        src = _top(module)
        if src is None:
            continue
        for target in sorted(targets):
            dst = _top(target)
            if dst is None or dst == src or (module, dst) in EXCEPTIONS:
                continue
            if dst == "cli":
                out.append(f"{module} -> {target}: nothing imports cli")
            elif dst == "ui" and src != "cli":
                out.append(f"{module} -> {target}: only cli imports ui")
            elif _layer(dst) > _layer(src):
                out.append(f"{module} -> {target}: {src} is below {dst}")
            elif _layer(dst) == _layer(src) and not any({src, dst} <= s for s in SAME_LAYER_OK):
                out.append(f"{module} -> {target}: {src} and {dst} are side by side")
    return out


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Import circles between modules (strongly connected components of more than one module)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in graph:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _without_package_parents(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    """The graph without the implicit edges to a module's own package ``__init__`` (a package importing
    its submodules lazily is no circle)."""
    return {m: {t for t in ts if not m.startswith(t + ".")} for m, ts in graph.items()}


def test_the_graph_sees_imports_inside_functions():
    graph = import_graph()
    assert "workbench.catalog" in graph["workbench.cli"]
    assert "workbench.bench.report" in graph["workbench.cli"]  # imported inside cmd_bench
    assert "workbench.sim.gaps" in graph["workbench.sim.commands"]  # inside simulate_dir


def test_the_rule_catches_a_wrong_import():
    graph = {"workbench.plan.lines": {"workbench.robot.cell"}, "workbench.sim.gaps": {"workbench.cli"}}
    assert violations(graph) == [
        "workbench.plan.lines -> workbench.robot.cell: plan is below robot",
        "workbench.sim.gaps -> workbench.cli: nothing imports cli",
    ]
    assert cycles({"a": {"b"}, "b": {"a"}, "c": {"a"}}) == [["a", "b"]]


def test_imports_follow_the_layers():
    bad = violations(import_graph())
    assert not bad, "imports against the rule of docs/architecture.md:\n" + "\n".join(bad)


def test_no_import_circles():
    found = cycles(_without_package_parents(import_graph()))
    assert not found, "import circles:\n" + "\n".join(" <-> ".join(c) for c in found)


def test_no_module_over_600_lines():
    sizes = {str(p.relative_to(PACKAGE.parent)): len(p.read_text().splitlines()) for p in PACKAGE.rglob("*.py")}
    over = sorted(f"{name}: {n} lines" for name, n in sizes.items() if n > MAX_LINES)
    assert not over, f"modules over {MAX_LINES} lines:\n" + "\n".join(over)


def test_every_folder_says_what_it_is_for_and_may_import():
    for init in sorted(PACKAGE.rglob("__init__.py")):
        doc = ast.get_docstring(ast.parse(init.read_text())) or ""
        assert doc, f"{init.relative_to(PACKAGE.parent)} has no docstring"
        if init.parent.name in ("plan", "sim", "bench", "workbench"):
            assert "import" in doc.lower(), f"{init.relative_to(PACKAGE.parent)} does not say what it may import"


def test_planning_core_is_headless():
    code = (
        "import sys, pkgutil, importlib, workbench.plan as p\n"
        "for m in pkgutil.iter_modules(p.__path__): importlib.import_module('workbench.plan.' + m.name)\n"
        "bad = sorted(n for n in sys.modules if n.split('.')[0] == 'viser'\n"
        "             or n.startswith(('workbench.ui', 'workbench.robot', 'workbench.sim')))\n"
        "print(bad); sys.exit(1 if bad else 0)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=PACKAGE.parent)
    assert result.returncode == 0, result.stdout + result.stderr


def missing_docstrings(package: Path = PACKAGE) -> list[str]:
    """'path:line name' of every public class, module-level function and method (properties
    included) without a docstring; names starting with ``_`` are exempt."""
    out: list[tuple[str, int, str]] = []
    for path in sorted(package.rglob("*.py")):
        where = str(path.relative_to(package.parent))
        # (node, depth below the module, the node is a class)
        stack: list[tuple[ast.AST, int, bool]] = [(ast.parse(path.read_text(), filename=str(path)), 0, False)]
        while stack:
            node, depth, in_class = stack.pop()
            for child in ast.iter_child_nodes(node):
                if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                    public = not child.name.startswith("_") and (depth == 0 or (in_class and depth == 1))
                    if public and ast.get_docstring(child) is None:
                        out.append((where, child.lineno, child.name))
                    stack.append((child, depth + 1, isinstance(child, ast.ClassDef)))
    return [f"{where}:{line} {name}" for where, line, name in sorted(out)]


def test_the_docstring_check_catches_a_missing_one(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "m.py").write_text(
        'def f():\n    """Doc."""\n\n\ndef g():\n    pass\n\n\ndef _h():\n    pass\n\n\n'
        "class C:\n    @property\n    def p(self):\n        return 1\n\n    def _q(self):\n        pass\n"
    )
    assert missing_docstrings(pkg) == ["pkg/m.py:5 g", "pkg/m.py:13 C", "pkg/m.py:15 p"]


def test_every_public_class_and_function_has_a_docstring():
    missing = missing_docstrings()
    assert not missing, "public classes/functions without a docstring (issue 12):\n" + "\n".join(missing)
