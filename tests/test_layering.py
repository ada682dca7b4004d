"""The package's architecture, held by its imports and its sizes.

- **Layers.**  Every module belongs to one layer, bottom to top: core < model < robots < qp <
  solvers < loop < viz < analysis < runner < studies < cli (:data:`LAYERS`).  A module imports
  only modules of its own layer or of layers below it.  ``rr_toolkit/__init__.py`` and
  ``rr_toolkit/__main__.py`` are the façade (they name everything) and are exempt; importing
  the façade (``from rr_toolkit import X``) counts as importing the top layer.
- **No import circle** among the package's modules.
- **Sizes.**  No module over :data:`MAX_MODULE_LINES` lines, no function over
  :data:`MAX_FUNCTION_LINES`.

The imports are read from the source (``ast``), not by importing it: every ``import`` and
``from ... import`` statement counts, those inside functions and under ``if TYPE_CHECKING:``
included, relative imports resolved against the importing module's package.
docs/guide/architecture.md shows the same layers as a table (a test holds both in one order).
"""

from __future__ import annotations

import ast
import re
from collections.abc import Iterator
from pathlib import Path
from typing import NamedTuple

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: The layers, bottom to top: (layer, its package).  ``rr_toolkit.robots`` (the folder robots/)
#: sits just above the model: it may import core and model only.
LAYERS = (
    ("core", "rr_toolkit.core"),
    ("model", "rr_toolkit.model"),
    ("robots", "rr_toolkit.robots"),
    ("qp", "rr_toolkit.qp"),
    ("solvers", "rr_toolkit.solvers"),
    ("loop", "rr_toolkit.loop"),
    ("viz", "rr_toolkit.viz"),
    ("analysis", "rr_toolkit.analysis"),
    ("runner", "rr_toolkit.runner"),
    ("studies", "rr_toolkit.studies"),
    ("cli", "rr_toolkit.cli"),
)
LAYER_NAMES = tuple(name for name, _ in LAYERS)
#: The façade: exempt as importers; as a target it ranks with the top layer.
FACADE = "rr_toolkit"
EXEMPT = {"rr_toolkit", "rr_toolkit.__main__"}
#: The folders holding the package, and the package name each one is installed as.
FOLDERS = {
    "rr_toolkit": "rr_toolkit",
    "solvers": "rr_toolkit.solvers",
    "robots": "rr_toolkit.robots",
    "studies": "rr_toolkit.studies",
}

#: The longest module the package may hold [lines] (issue 26: "no module over 600 lines").
MAX_MODULE_LINES = 600
#: The longest function the package may hold [lines] (issue: "no function over about 80 lines").
MAX_FUNCTION_LINES = 80


def _module_name(path: Path) -> str:
    """The dotted name ``path`` (a file under one of :data:`FOLDERS`) is imported as."""
    relative = path.relative_to(ROOT)
    parts = [FOLDERS[relative.parts[0]], *relative.parts[1:]]
    parts[-1] = parts[-1].removesuffix(".py")
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


PATHS = sorted(
    p for folder in FOLDERS for p in (ROOT / folder).rglob("*.py") if "__pycache__" not in p.parts
)
#: Every module of the package: dotted name -> file.
MODULES = {_module_name(p): p for p in PATHS}


class Import(NamedTuple):
    """One imported name: the line it is imported at and its absolute dotted name."""

    line: int
    name: str  # a module, or module.attribute for ``from module import attribute``


def _imports(path: Path, module: str | None = None) -> list[Import]:
    """Every name ``path`` imports, function-level ones included, relative imports resolved.

    ``module`` is the dotted name ``path`` is imported as (default: from its place in the
    tree); a relative import is resolved against its package.
    """
    module = module or _module_name(path)
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found += [Import(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # from .x import y: x inside the package, level 1 its own
                anchor = package[: len(package) - node.level + 1]
                base = ".".join([*anchor, *([base] if base else [])])
            found += [Import(node.lineno, f"{base}.{alias.name}") for alias in node.names]
    return found


def _target(name: str) -> str | None:
    """The package module importing ``name`` runs (its longest known prefix); ``None``: not ours."""
    parts = name.split(".")
    for end in range(len(parts), 0, -1):
        candidate = ".".join(parts[:end])
        if candidate in MODULES:
            return candidate
    return None


def _layer(module: str) -> int:
    """The rank of ``module``'s layer in :data:`LAYERS` (the façade ranks with the top)."""
    for rank, (_, package) in enumerate(LAYERS):
        if module == package or module.startswith(package + "."):
            return rank
    if module == FACADE:
        return len(LAYERS) - 1
    raise AssertionError(f"{module} is in no layer: add its package to LAYERS")


def _edges(module: str) -> Iterator[tuple[Import, str]]:
    """``module``'s imports of other package modules: (the import, the module it runs)."""
    for imported in _imports(MODULES[module], module):
        target = _target(imported.name)
        if target is not None and target != module:
            yield imported, target


def test_the_walk_sees_function_level_and_relative_imports(tmp_path: Path) -> None:
    """The walker finds imports inside functions and resolves relative ones by package level."""
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from .solvers.exact import ExactSolver\n")
    assert Import(2, "rr_toolkit.solvers.exact.ExactSolver") in _imports(probe, "rr_toolkit.probe")
    assert _target("rr_toolkit.solvers.exact.ExactSolver") == "rr_toolkit.solvers.exact"
    nested = tmp_path / "nested.py"
    nested.write_text("from ..core import errors\nif True:\n    from . import simulator\n")
    names = [i.name for i in _imports(nested, "rr_toolkit.loop.nested")]
    assert names == ["rr_toolkit.core.errors", "rr_toolkit.loop.simulator"]
    package = tmp_path / "__init__.py"
    package.write_text("from .simulator import SimulationLog\n")
    names = [i.name for i in _imports(package, "rr_toolkit.loop")]
    assert names == ["rr_toolkit.loop.simulator.SimulationLog"]


def test_every_module_is_in_a_layer() -> None:
    """Each module but the façade belongs to one of LAYERS (a new subpackage is placed there)."""
    for module in sorted(set(MODULES) - EXEMPT):
        _layer(module)


LAYERED = sorted(set(MODULES) - EXEMPT)


@pytest.mark.parametrize("module", LAYERED)
def test_module_imports_only_its_layer_or_below(module: str) -> None:
    """A module imports only its own layer or layers below it (core < model < robots < qp <
    solvers < loop < viz < analysis < runner < studies < cli)."""
    rank = _layer(module)
    path = MODULES[module].relative_to(ROOT)
    allowed = ", ".join(LAYER_NAMES[: rank + 1])
    bad = [
        f"{path}:{imported.line} ({module}, layer {LAYER_NAMES[rank]}) imports {imported.name}"
        f" (layer {LAYER_NAMES[_layer(target)]}); the rule: a {LAYER_NAMES[rank]} module imports"
        f" only {allowed}"
        for imported, target in _edges(module)
        if _layer(target) > rank
    ]
    assert not bad, "\n".join(bad)


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of ``graph`` with more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for other in sorted(graph.get(node, ())):
            if other not in index:
                visit(other)
                low[node] = min(low[node], low[other])
            elif other in on_stack:
                low[node] = min(low[node], index[other])
        if low[node] == index[node]:
            component = []
            while True:
                top = stack.pop()
                on_stack.discard(top)
                component.append(top)
                if top == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def test_the_circle_finder_reports_each_component() -> None:
    """Tarjan's components: each circle once, with all its modules; a chain is no circle."""
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"e"}, "e": {"d", "f"}, "f": set()}
    assert sorted(_circles(graph)) == [["a", "b", "c"], ["d", "e"]]
    assert _circles({"a": {"b"}, "b": {"c"}}) == []


def test_no_import_circle() -> None:
    """No import circle among the package's modules: no strongly connected component of the
    module import graph (function-level imports included) holds more than one module."""
    graph: dict[str, set[str]] = {module: set() for module in MODULES}
    where: dict[tuple[str, str], Import] = {}
    for module in MODULES:
        for imported, target in _edges(module):
            graph[module].add(target)
            where.setdefault((module, target), imported)
    report = []
    for component in _circles(graph):
        inside = [
            f"    {a} -> {b} ({MODULES[a].relative_to(ROOT)}:{where[a, b].line})"
            for a in component
            for b in sorted(graph[a] & set(component))
        ]
        report.append(f"circle of {len(component)}: {', '.join(component)}\n" + "\n".join(inside))
    assert not report, "import circles (rule: no circle):\n" + "\n".join(report)


def _lines(path: Path) -> int:
    return len(path.read_text(encoding="utf-8").splitlines())


def test_no_module_is_longer_than_the_limit() -> None:
    """No module is over MAX_MODULE_LINES (600) lines; prints the five largest (``pytest -s``)."""
    sizes = sorted(((_lines(p), p.relative_to(ROOT)) for p in PATHS), reverse=True)
    print(f"\nlargest modules (limit {MAX_MODULE_LINES} lines):")
    for lines, path in sizes[:5]:
        print(f"  {lines:5d}  {path}")
    long = [f"{path} ({lines} lines)" for lines, path in sizes if lines > MAX_MODULE_LINES]
    assert not long, f"modules over {MAX_MODULE_LINES} lines: " + ", ".join(long)


def test_no_function_is_longer_than_the_limit() -> None:
    """No function or method is over MAX_FUNCTION_LINES (80) lines, decorators aside."""
    long = []
    for path in PATHS:
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = (node.end_lineno or node.lineno) - node.lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({lines})")
    assert not long, long


ARCHITECTURE = ROOT / "docs" / "guide" / "architecture.md"


def test_the_architecture_page_shows_these_layers_in_this_order() -> None:
    """docs/guide/architecture.md's table names LAYERS bottom to top, each with its package and,
    as what it may import, the layers below it."""
    rows = re.findall(
        r"^\| *(\w+) *\| *`([\w.]+)` *\|[^|]*\| *([^|]*?) *\|$",
        ARCHITECTURE.read_text("utf-8"),
        re.M,
    )
    assert tuple((layer, package) for layer, package, _ in rows) == LAYERS
    for rank, (layer, _, may_import) in enumerate(rows):
        below = ", ".join(LAYER_NAMES[:rank]) or "nothing of the toolkit"
        assert may_import == below, f"{layer}: the page says {may_import!r}, the rule {below!r}"
