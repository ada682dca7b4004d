"""The public surface: ``__all__`` is complete, importable and documented."""

from __future__ import annotations

import importlib
import inspect
import subprocess
import sys

import pytest

import rr_toolkit


def test_all_names_exist_and_are_documented() -> None:
    assert len(set(rr_toolkit.__all__)) == len(rr_toolkit.__all__)
    for name in rr_toolkit.__all__:
        obj = getattr(rr_toolkit, name)
        if name.startswith("__"):
            continue
        assert inspect.getdoc(obj), f"rr_toolkit.{name} has no docstring"


def test_every_public_definition_is_exported() -> None:
    exported = set(rr_toolkit.__all__)
    homes = (
        "core.errors",
        "qp.families",
        "model.definition",
        "model.dynamics",
        "model.kinematics",
        "model.registry",
        "model.robot",
        "qp.problem",
        "qp.contract",
        "qp.registry",
        "qp.result",
        "qp.solver_settings",
    )
    for module_name in homes:
        module = importlib.import_module(f"rr_toolkit.{module_name}")
        for name in getattr(module, "__all__", []):
            assert name in exported, f"{module_name}.{name} is public but not in rr_toolkit"


def test_the_package_imports_its_names_on_first_use() -> None:
    """``import rr_toolkit`` (and the command line's module) import none of the heavy
    libraries; each public name then comes from its module, and dir() lists them all."""
    code = (
        "import sys\n"
        "import rr_toolkit, rr_toolkit.cli\n"
        "heavy = [m for m in ('numpy', 'pinocchio', 'numba', 'scipy', 'matplotlib')"
        " if m in sys.modules]\n"
        "assert not heavy, f'imported with the package: {heavy}'\n"
        "assert set(rr_toolkit.__all__) <= set(dir(rr_toolkit))\n"
        "assert 'rr_toolkit.loop' not in sys.modules\n"
        "assert rr_toolkit.loop.__name__ == 'rr_toolkit.loop'  # a subpackage, imported on use\n"
        "from rr_toolkit import Robot\n"
        "assert Robot.__module__ == 'rr_toolkit.model.robot' and 'pinocchio' in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_each_lazy_name_comes_from_the_module_that_defines_it() -> None:
    homes = rr_toolkit._HOME
    assert set(homes) | {"__version__"} == set(rr_toolkit.__all__)
    for name, module in homes.items():
        assert getattr(importlib.import_module(f"rr_toolkit.{module}"), name) is getattr(
            rr_toolkit, name
        ), name


def test_a_missing_name_is_an_attribute_error() -> None:
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        rr_toolkit.no_such_name  # noqa: B018
    with pytest.raises(AttributeError, match="__no_such__"):
        rr_toolkit.__no_such__  # noqa: B018
    assert not hasattr(rr_toolkit, "no_such_name")


def test_the_type_checkers_imports_name_the_same_homes() -> None:
    """The ``if TYPE_CHECKING:`` imports (what type checkers see) and ``_HOME`` (what runs)
    list the same names from the same modules."""
    import ast
    from pathlib import Path

    tree = ast.parse(Path(rr_toolkit.__file__).read_text(encoding="utf-8"))
    block = next(node for node in tree.body if isinstance(node, ast.If))
    seen = {
        alias.name: (node.module or "").removeprefix("rr_toolkit.")
        for node in block.body
        if isinstance(node, ast.ImportFrom)
        for alias in node.names
    }
    assert seen == rr_toolkit._HOME
