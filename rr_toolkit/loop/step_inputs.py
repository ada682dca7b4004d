"""The checks of :meth:`rr_toolkit.loop.controller.Controller.step`'s inputs beyond their types.

The pose task's orientation tuple, and the error naming a non-finite input (the step refuses a
NaN or infinite θ, x, x_d, ẋ_d or orientation with the controller's state unchanged).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rr_toolkit.core._validation import FLOAT64, as_shaped
from rr_toolkit.core.errors import InvalidInputError

__all__ = ["checked_orientation", "ready", "refuse_non_finite"]


def checked_orientation(
    orientation: Any,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(R, R_d, ω_d)`` as real float arrays of shapes (3, 3), (3, 3), (3,); else a clear error."""
    if not isinstance(orientation, (tuple, list)) or len(orientation) != 3:
        raise InvalidInputError(
            "orientation must be a tuple (R, R_d, omega_d): measured and desired 3x3 rotations "
            f"and the desired angular velocity [rad/s], got {type(orientation).__name__}"
        )
    rotation, rotation_d, omega_d = orientation
    return (
        _shaped(rotation, (3, 3), "orientation R"),
        _shaped(rotation_d, (3, 3), "orientation R_d"),
        _shaped(omega_d, (3,), "omega_d"),
    )


def ready(value: Any, shape: tuple[int, ...]) -> bool:
    """Whether ``value`` goes to the compiled arithmetic as it is (else it is converted first).

    That is a float64 array of ``shape``, C-contiguous, aligned and writable (numpy's
    ``carray``): a strided, unaligned or read-only array would make numba compile the kernels
    anew for its type.
    """
    return (
        type(value) is np.ndarray
        and value.dtype is FLOAT64
        and value.shape == shape
        and value.flags.carray
    )


def refuse_non_finite(
    theta: np.ndarray,
    x: np.ndarray,
    x_d: np.ndarray,
    xd_dot: np.ndarray,
    orientation: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
) -> None:
    """Raise InvalidInputError naming the first of the step's inputs with a non-finite entry."""
    named = [("theta", theta), ("x", x), ("x_d", x_d), ("xd_dot", xd_dot)]
    if orientation is not None:
        named += zip(("orientation R", "orientation R_d", "omega_d"), orientation, strict=True)
    for name, value in named:
        bad = ~np.isfinite(value)
        if bad.any():
            where = [list(map(int, i)) if value.ndim > 1 else int(i[0]) for i in np.argwhere(bad)]
            raise InvalidInputError(f"{name} has non-finite entries at indices {where}: {value}")


def _shaped(value: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
    """:func:`as_shaped` with its common case first: a float array of ``shape`` as it is."""
    if (
        type(value) is np.ndarray
        and value.dtype is FLOAT64
        and value.shape == shape
        and value.flags.carray
    ):
        return value
    return as_shaped(value, shape, name)
