"""The typed keys of a trajectory kind's table: :class:`Key` and the key types.

The key types (:func:`vector3`, :func:`number`, :func:`positive`, :func:`points3`,
:func:`durations`, :func:`boolean`, :func:`text`) are ``check(value, name) -> value`` raising an
error naming the key; a new kind uses them in its ``KEYS``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rr_toolkit.core._validation import check_bool, check_number, check_numbers, check_str
from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.core.limits import MAX_WAYPOINTS

__all__ = [
    "REQUIRED",
    "Key",
    "at_most_waypoints",
    "boolean",
    "durations",
    "file_key",
    "number",
    "points3",
    "positive",
    "relative_function",
    "text",
    "vector3",
]


def vector3(value: Any, name: str) -> np.ndarray:
    """A point or direction: exactly 3 finite numbers [m]."""
    return np.array(check_numbers(value, name, 3))


def number(value: Any, name: str) -> float:
    """A finite number (not a bool)."""
    return check_number(value, name)


def positive(value: Any, name: str) -> float:
    """A finite number > 0."""
    return check_number(value, name, minimum=0.0, strict=True)


def points3(value: Any, name: str) -> np.ndarray:
    """At least two rows of exactly 3 finite numbers [m] (a row with more or fewer is an error)."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple, np.ndarray)):
        raise InvalidInputError(f"{name} must be a list of [x, y, z] rows, got {value!r}")
    at_most_waypoints(len(value), name)
    rows = [vector3(row, f"{name}[{i}]") for i, row in enumerate(list(value))]
    if len(rows) < 2:
        raise InvalidInputError(f"{name} needs at least 2 points, got {len(rows)}")
    return np.array(rows)


def at_most_waypoints(count: int, name: str, read_to_limit: bool = False) -> None:
    """A path of more than :data:`~rr_toolkit.core.limits.MAX_WAYPOINTS` points is refused.

    ``read_to_limit``: ``count`` was read only up to one past the limit (a file's rows).
    """
    if count > MAX_WAYPOINTS:
        shown = f"more than {MAX_WAYPOINTS}" if read_to_limit else str(count)
        raise InvalidInputError(
            f"{name} has {shown} points, over the limit of {MAX_WAYPOINTS} "
            "(rr_toolkit.core.limits.MAX_WAYPOINTS)"
        )


def durations(value: Any, name: str) -> np.ndarray:
    """A list of finite numbers > 0 [s] (at most one per waypoint)."""
    if isinstance(value, (list, tuple, np.ndarray)):
        at_most_waypoints(len(value), name)
    items = check_numbers(value, name)
    for i, v in enumerate(items):
        positive(v, f"{name}[{i}]")
    return np.array(items)


def boolean(value: Any, name: str) -> bool:
    """``true`` or ``false`` (a number or a string such as ``"false"`` is an error)."""
    return check_bool(value, name)


def text(value: Any, name: str) -> str:
    """A non-empty string."""
    return check_str(value, name)


def _relative_path(value: Any, base_dir: Path) -> Any:
    if isinstance(value, str) and value and not Path(value).is_absolute():
        return str(base_dir / value)
    return value


def relative_function(value: Any, base_dir: Path) -> Any:
    """A ``"file.py:callable"`` value with its file made relative to ``base_dir``."""
    if isinstance(value, str) and ":" in value:
        module, _, attr = value.rpartition(":")
        if module.endswith(".py"):
            return f"{_relative_path(module, base_dir)}:{attr}"
    return value


#: Marks a :class:`Key` without a default (the table must give it).
REQUIRED: Any = object()


@dataclass(frozen=True)
class Key:
    """One key of a trajectory kind's table: its type check, meaning, default.

    Attributes:
        check: ``check(value, name) -> value`` raising InvalidInputError with ``name`` in it.
        doc: meaning and unit, for help texts.
        default: value when the key is absent; :data:`REQUIRED` if it must be given.
        relative: ``relative(value, folder)`` rewrites a file path relative to the folder of
            the scenario file that names it (``None``: not a path).
    """

    check: Callable[[Any, str], Any]
    doc: str
    default: Any = REQUIRED
    relative: Callable[[Any, Path], Any] | None = None


def file_key(doc: str, relative: Callable[[Any, Path], Any] = _relative_path) -> Key:
    """A required :func:`text` key naming a file, read relative to the scenario file's folder.

    ``relative`` finds the path in the value (the whole value by default).
    """
    return Key(text, doc, relative=relative)
