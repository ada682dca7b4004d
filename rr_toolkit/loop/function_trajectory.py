"""A user's own Python callable as a path: the ``python`` trajectory kind.

``function = "package.module:callable"`` or ``"file.py:callable"`` (relative to the scenario
file); :class:`FunctionTrajectory` checks every value it returns.
"""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from rr_toolkit.core._validation import as_vector
from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.loop.trajectory_keys import Key, file_key, relative_function
from rr_toolkit.loop.trajectory_registry import register_trajectory

__all__ = [
    "FunctionTrajectory",
]


def _import_callable(spec: str, name: str) -> Callable[..., Any]:
    """``"package.module:attr"`` or ``"path/file.py:attr"`` -> the object it names."""
    module_name, sep, attr = spec.rpartition(":")
    if not sep or not module_name or not attr:
        raise InvalidInputError(
            f"{name} must look like 'package.module:callable' or 'file.py:callable', got {spec!r}"
        )
    if module_name.endswith(".py"):
        path = Path(module_name)
        if not path.is_file():
            raise InvalidInputError(f"{name}: Python file not found: {path}")
        loader_spec = importlib.util.spec_from_file_location(path.stem, path)
        if loader_spec is None or loader_spec.loader is None:
            raise InvalidInputError(f"{name}: cannot load {path} as a Python module")
        module = importlib.util.module_from_spec(loader_spec)
        try:
            loader_spec.loader.exec_module(module)
        except Exception as exc:  # the user's file: its failure becomes one clear line
            raise InvalidInputError(
                f"{name}: running {path} failed: {type(exc).__name__}: {exc}"
            ) from exc
    else:
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            raise InvalidInputError(f"{name}: cannot import {module_name!r} ({exc})") from None
    target: Any = module
    for part in attr.split("."):
        if not hasattr(target, part):
            raise InvalidInputError(f"{name}: {module_name!r} has no attribute {attr!r}")
        target = getattr(target, part)
    return target


@register_trajectory
class FunctionTrajectory:
    """Wrap a user callable ``fn(t) -> (x_d, xd_dot)``; outputs are checked at every call.

    From a scenario: ``kind = "python"``, ``function = "package.module:callable"`` (or
    ``"file.py:callable"``, relative to the scenario file); it is called once at t = 0 when
    the scenario is loaded, so a wrong return is an error before the run.
    """

    KIND: ClassVar[str] = "python"
    KEYS: ClassVar[dict[str, Key]] = {
        "function": file_key(
            "'package.module:callable' or 'file.py:callable' returning (x_d, xd_dot) at t [s]",
            relative_function,
        )
    }

    def __init__(self, fn: Callable[[float], tuple[Any, Any]]) -> None:
        if not callable(fn):
            raise InvalidInputError(f"trajectory must be callable, got {fn!r}")
        self._fn = fn

    @classmethod
    def from_keys(cls, function: str) -> FunctionTrajectory:
        """From the checked keys of a ``kind = "python"`` table (probed once at t = 0)."""
        fn = _import_callable(function, "trajectory.function")
        if not callable(fn):
            raise InvalidInputError(f"trajectory.function {function!r} is not callable")
        trajectory = cls(fn)
        try:
            trajectory(0.0)
        except InvalidInputError:
            raise
        except Exception as exc:  # the user's callable: its failure becomes one clear line
            raise InvalidInputError(
                f"trajectory.function {function!r} failed at t = 0: {type(exc).__name__}: {exc}"
            ) from exc
        return trajectory

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """See :class:`Trajectory`; the callable's own exception becomes one clear error."""
        try:
            out = self._fn(t)
        except InvalidInputError:
            raise
        except Exception as exc:  # the user's callable: its failure names the time
            name = getattr(self._fn, "__qualname__", repr(self._fn))
            raise InvalidInputError(
                f"trajectory function {name} failed at t = {t:g} s: {type(exc).__name__}: {exc}"
            ) from exc
        try:
            x_d, xd_dot = out
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(
                f"trajectory must return (x_d, xd_dot); at t={t} it returned {out!r}"
            ) from exc
        return (
            as_vector(x_d, 3, f"trajectory x_d at t={t:g} s"),
            as_vector(xd_dot, 3, f"trajectory xd_dot at t={t:g} s"),
        )
