"""``rr_toolkit.runner``: every public name from its module, on first use, one list of them."""

from __future__ import annotations

import ast
import importlib
import subprocess
import sys
from pathlib import Path

import pytest

from rr_toolkit import runner

INIT = Path(runner.__file__)


def test_each_public_name_comes_from_the_module_that_defines_it() -> None:
    assert len(set(runner.__all__)) == len(runner.__all__)
    assert set(runner._HOME) == set(runner.__all__)
    for name, home in runner._HOME.items():
        module = importlib.import_module(f"rr_toolkit.runner.{home}")
        assert name in module.__all__, f"{home}.__all__ lacks {name}"
        assert getattr(runner, name) is getattr(module, name), name


def test_the_type_checking_imports_name_the_same_homes() -> None:
    """The ``if TYPE_CHECKING:`` block (what mypy sees) agrees with ``_HOME`` name by name."""
    block = next(
        node
        for node in ast.parse(INIT.read_text(encoding="utf-8")).body
        if isinstance(node, ast.If) and ast.unparse(node.test) == "TYPE_CHECKING"
    )
    imported = {
        alias.name: str(node.module).removeprefix("rr_toolkit.runner.")
        for node in block.body
        if isinstance(node, ast.ImportFrom)
        for alias in node.names
    }
    assert imported == runner._HOME


def test_the_command_lines_arguments_module_imports_no_heavy_library() -> None:
    """``rr_toolkit.runner.arguments`` (imported by the command line) costs no numpy."""
    code = (
        "import sys\n"
        "import rr_toolkit.runner.arguments\n"
        "heavy = [m for m in ('numpy', 'pinocchio', 'numba', 'scipy', 'matplotlib')"
        " if m in sys.modules]\n"
        "assert not heavy, f'imported with rr_toolkit.runner: {heavy}'\n"
        "import rr_toolkit.runner as runner\n"
        "assert runner.Sweep.__module__ == 'rr_toolkit.runner.sweep'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_a_missing_name_is_an_attribute_error() -> None:
    with pytest.raises(AttributeError, match="no_such_name"):
        runner.no_such_name  # noqa: B018 - the look-up is the test
