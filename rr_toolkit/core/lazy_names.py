"""A package's public names imported on first use (PEP 562), from the module each is defined in.

A package that lists its names in ``__all__`` and their modules in ``_HOME`` sets
``__getattr__, __dir__ = lazy_names(__name__, _HOME, __all__)``: ``import package`` then
imports none of its modules, and ``package.NAME`` (or ``from package import NAME``) imports
NAME's module the first time.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Iterable, Mapping
from typing import Any

__all__ = ["lazy_names"]


def lazy_names(
    package: str, homes: Mapping[str, str], public: Iterable[str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` of ``package``: each name of ``homes`` from its module.

    ``homes`` maps a public name to its module, relative to ``package`` (``"sweep"`` for
    ``package.sweep``); any other name is looked up as a submodule of ``package``.
    """
    names = sorted(public)

    def __getattr__(name: str) -> Any:
        """A public name, imported from its module on first use; or a submodule by name."""
        home = homes.get(name)
        if home is None:
            if name.startswith("__"):
                raise AttributeError(f"module {package!r} has no attribute {name!r}")
            try:
                return importlib.import_module(f"{package}.{name}")
            except ModuleNotFoundError as exc:
                if exc.name != f"{package}.{name}":
                    raise  # the submodule exists and failed to import something itself
                raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        value = getattr(importlib.import_module(f"{package}.{home}"), name)
        setattr(sys.modules[package], name, value)  # later look-ups skip this function
        return value

    def __dir__() -> list[str]:
        """The public names with what is already here (they are listed before their use)."""
        return sorted(set(vars(sys.modules[package])) | set(names))

    return __getattr__, __dir__
