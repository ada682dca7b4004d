"""Argument checks shared by every public entry point (checked where objects are built)."""

from __future__ import annotations

from typing import Any

import numpy as np

from .errors import InvalidInputError

__all__ = ["as_matrix", "as_vector", "parse_float_list"]


def as_vector(value: Any, size: int | None, name: str, *, allow_inf: bool = False) -> np.ndarray:
    """Return ``value`` as a 1-D float array of ``size`` entries, or raise a clear error."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be a vector of numbers, got {value!r}") from exc
    if array.ndim != 1:
        raise InvalidInputError(f"{name} must be a 1-D vector, got an array of shape {array.shape}")
    if size is not None and array.shape[0] != size:
        raise InvalidInputError(f"{name} must have {size} entries, got {array.shape[0]}")
    bad = np.isnan(array) if allow_inf else ~np.isfinite(array)
    if bad.any():
        where = np.flatnonzero(bad).tolist()
        raise InvalidInputError(f"{name} has non-finite entries at indices {where}: {array}")
    return array


def as_matrix(value: Any, shape: tuple[int | None, int | None], name: str) -> np.ndarray:
    """Return ``value`` as a finite 2-D float array of the given shape (None = any)."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be a matrix of numbers") from exc
    if array.ndim != 2:
        raise InvalidInputError(f"{name} must be 2-D, got an array of shape {array.shape}")
    for axis, want in enumerate(shape):
        if want is not None and array.shape[axis] != want:
            raise InvalidInputError(
                f"{name} must have shape {tuple('*' if s is None else s for s in shape)}, "
                f"got {array.shape}"
            )
    if not np.isfinite(array).all():
        raise InvalidInputError(f"{name} has non-finite entries")
    return array


def parse_float_list(text: str, name: str) -> np.ndarray:
    """Parse ``"v1,v2,..."`` (as given on a command line) into a float vector."""
    try:
        values = [float(item) for item in text.split(",") if item.strip()]
    except ValueError as exc:
        raise InvalidInputError(
            f"{name} must be comma-separated numbers like 0.5,0,1.5; got {text!r}"
        ) from exc
    return as_vector(values, None, name)
