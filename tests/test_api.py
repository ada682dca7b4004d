"""The public surface: ``__all__`` is complete, importable and documented."""

from __future__ import annotations

import inspect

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
    for module_name in ("errors", "families", "robot", "problem", "result", "solver"):
        module = getattr(rr_toolkit, module_name)
        for name in getattr(module, "__all__", []):
            assert name in exported, f"{module_name}.{name} is public but not in rr_toolkit"
