"""The layering rule: the core (rr_toolkit/) depends on nothing above it.

Nothing in ``rr_toolkit/`` imports ``rr_toolkit.solvers`` or ``rr_toolkit.studies`` (the
folders solvers/ and studies/), except the command line, which dispatches to studies; the core
reaches solvers only through the registry (``get_solver(name)``).  The test walks every
module's import statements (``ast``), function-level imports included.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CORE = sorted((ROOT / "rr_toolkit").rglob("*.py"))
ABOVE = ("rr_toolkit.solvers", "rr_toolkit.studies")
#: Core modules allowed to import what is above the core, and why.
EXCEPTIONS = {"cli/__init__.py": "the command line dispatches to the study scripts (reproduce)"}


def _imports(path: Path) -> list[str]:
    """Absolute names of every module ``path`` imports (relative imports resolved)."""
    names = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # from .x import y, inside rr_toolkit/
                base = "rr_toolkit" + ("." + base if base else "")
            names += [base] + [f"{base}.{alias.name}" for alias in node.names]
    return names


def test_the_walk_sees_function_level_and_relative_imports(tmp_path: Path) -> None:
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from .solvers.exact import ExactSolver\n")
    assert "rr_toolkit.solvers.exact" in _imports(probe)


@pytest.mark.parametrize(
    "path", CORE, ids=[p.relative_to(ROOT / "rr_toolkit").as_posix() for p in CORE]
)
def test_core_module_does_not_import_solvers_or_studies(path: Path) -> None:
    name = path.relative_to(ROOT / "rr_toolkit").as_posix()
    if name in EXCEPTIONS:
        pytest.skip(EXCEPTIONS[name])
    bad = sorted({n for n in _imports(path) if n.startswith(ABOVE)})
    assert not bad, f"{path.name} imports {bad}: use the registry (get_solver) or the kernels"


#: The longest function the package may hold [lines] (issue: "no function over about 80 lines").
MAX_FUNCTION_LINES = 80
PACKAGE = sorted(
    p
    for folder in ("rr_toolkit", "solvers", "robots", "studies")
    for p in (ROOT / folder).rglob("*.py")
)


def test_no_function_is_longer_than_the_limit() -> None:
    long = []
    for path in PACKAGE:
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = (node.end_lineno or node.lineno) - node.lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({lines})")
    assert not long, long
