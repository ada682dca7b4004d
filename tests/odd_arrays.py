"""Arrays of the same values in the forms numba types apart (shared by the kernel-check tests).

A strided view, a read-only array: each would make numba compile a kernel again if it reached
one (tests/core/test_kernel_layouts.py), or is refused by a strict kernel's dispatcher and
takes the checked path (tests/loop/test_hot_step.py, tests/model/test_strict_regressor.py).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["ODD", "WRONG", "readonly", "signatures", "strided"]


def strided(values: np.ndarray) -> np.ndarray:
    """The same values as a non-contiguous view (every other element of a wider array)."""
    wide = np.zeros(2 * values.size)
    wide[::2] = values
    view = wide[::2]
    assert not view.flags.c_contiguous
    return view


def readonly(values: np.ndarray) -> np.ndarray:
    """The same values in an array owning its memory, made read-only."""
    out = values.copy()
    out.flags.writeable = False
    return out


def signatures(module: Any, name: str) -> int:
    """How many signatures the kernel ``module.name`` has compiled."""
    kernel: Any = getattr(module, name)
    return len(kernel.signatures)


#: Inputs a checked entry point takes (the same values in another form): the same answer.
#: The "whole numbers" forms are for values rounded first (the cast then changes nothing).
ODD: dict[str, Callable[[np.ndarray], Any]] = {
    "strided": strided,
    "reversed": lambda a: a[::-1].copy()[::-1],
    "read-only": readonly,
    "list": lambda a: a.tolist(),
    "float32 of whole numbers": lambda a: np.round(a).astype(np.float32),
    "int64 of whole numbers": lambda a: np.round(a).astype(np.int64),
}

#: Inputs a checked entry point refuses with a named error.
WRONG: dict[str, Callable[[np.ndarray], Any]] = {
    "one short": lambda a: a[:-1].copy(),
    "one long": lambda a: np.append(a, 0.0),
    "a column": lambda a: a.reshape(-1, 1).copy(),
    "NaN": lambda a: np.where(np.arange(a.size) == 1, np.nan, a),
    "inf": lambda a: np.where(np.arange(a.size) == 0, np.inf, a),
    "complex": lambda a: a.astype(complex) + 1j,
    "text": lambda a: "0.1 0.2",
}
