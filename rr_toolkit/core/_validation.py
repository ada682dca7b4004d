"""Argument checks shared by every public entry point (checked where objects are built)."""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

from rr_toolkit.core.errors import InvalidInputError

__all__ = [
    "as_matrix",
    "as_vector",
    "check_bool",
    "check_int",
    "check_number",
    "check_numbers",
    "check_str",
    "contiguous",
    "parse_float_list",
    "real_array",
]


#: float64, compared with ``is`` on the hot paths (an array's dtype is this very object).
FLOAT64 = np.dtype(np.float64)

#: ndim -> how the errors of :func:`_float_array` name such a value and its rank.
_RANK_WORDS = {1: ("a vector", "a 1-D vector"), 2: ("a matrix", "2-D")}


#: dtype kinds a numeric input may have: signed/unsigned integers and floats (no bools, no
#: complex numbers, no strings, no objects such as None).
_REAL_KINDS = frozenset("iuf")


def _what(array: np.ndarray) -> str:
    """How an error names an array's element type that is not a real number."""
    kind = array.dtype.kind
    return {
        "c": "complex numbers",
        "b": "booleans",
        "U": "strings",
        "S": "bytes",
        "O": "Python objects",
    }.get(kind, f"values of type {array.dtype}")


def real_array(value: Any, name: str, kind: str = "an array") -> np.ndarray:
    """``value`` as a float64 array if it holds real numbers only; else InvalidInputError.

    Integers and floats are taken; complex numbers (NumPy would drop their imaginary part
    with only a warning), booleans, strings (NumPy would parse ``"1.5"``), ``None`` and other
    objects are refused, naming ``name`` and what it held.  A float64 array is returned as it
    is (no copy).
    """
    if type(value) is np.ndarray and value.dtype is FLOAT64:
        return value
    try:
        array = np.asarray(value)
    except (TypeError, ValueError) as exc:  # a ragged nested list
        raise InvalidInputError(f"{name} must be {kind} of numbers, got {value!r}") from exc
    if array.dtype.kind not in _REAL_KINDS:
        shown = f" {value!r}" if array.size <= 8 else ""
        raise InvalidInputError(
            f"{name} must be {kind} of numbers (real: integers or floats), got "
            f"{_what(array)}{shown}"
        )
    return array.astype(FLOAT64, copy=False)


def contiguous(array: np.ndarray) -> np.ndarray:
    """``array`` itself when C-contiguous, aligned and writable, else such a copy.

    The compiled kernels are specialised by their arguments' types, the memory layout and
    writability among them: a strided view (a column of a matrix, ``q[::2]``), an unaligned
    buffer or a read-only array handed to one would make numba compile that kernel again for
    the new type, seconds of stall on the first call.  Every check that lets an array through
    to a kernel makes it such an array first (numpy's ``flags.carray``), or sends it the
    uncompiled way.
    """
    return array if array.flags.carray else np.array(array, order="C")


def _float_array(value: Any, ndim: int, name: str) -> np.ndarray:
    """``value`` as a float array of ``ndim`` dimensions, or InvalidInputError naming ``name``.

    Only real numbers are taken (:func:`real_array`).
    """
    kind, rank = _RANK_WORDS[ndim]
    array = real_array(value, name, kind)
    if array.ndim != ndim:
        raise InvalidInputError(f"{name} must be {rank}, got an array of shape {array.shape}")
    return array


def as_shaped(value: Any, shape: tuple[int, ...], name: str, what: str = "") -> np.ndarray:
    """``value`` as a float array of ``shape`` (NaN and inf allowed), or InvalidInputError.

    The slow side of the hot paths' length checks: a caller first tests its own fast case
    (already a float array of the right shape) and calls this only when that fails, before a
    compiled kernel that indexes by the length.  ``what`` follows the shape in the message.
    The array is C-contiguous (:func:`contiguous`).
    """
    array = real_array(value, name)
    if array.shape != shape:
        raise InvalidInputError(f"{name} must have shape {shape}{what}, got {array.shape}")
    return contiguous(array)


def as_vector(
    value: Any, size: int | None, name: str, *, allow_inf: bool = False, finite: bool = True
) -> np.ndarray:
    """Return ``value`` as a 1-D float array of ``size`` entries, or raise a clear error.

    Non-finite entries are an error unless ``allow_inf`` (±inf allowed) or ``finite=False``
    (NaN and ±inf allowed: the caller handles them, a controller step's measurement).  The
    array is C-contiguous (:func:`contiguous`).
    """
    if type(value) is np.ndarray and value.dtype is FLOAT64 and value.ndim == 1:
        array = value  # the hot path's case (a controller step's measurements): no call
    else:
        array = _float_array(value, 1, name)
    if size is not None and array.shape[0] != size:
        raise InvalidInputError(f"{name} must have {size} entries, got {array.shape[0]}")
    if finite:
        bad = np.isnan(array) if allow_inf else ~np.isfinite(array)
        if bad.any():
            where = np.flatnonzero(bad).tolist()
            raise InvalidInputError(f"{name} has non-finite entries at indices {where}: {array}")
    return contiguous(array)


def as_matrix(value: Any, shape: tuple[int | None, int | None], name: str) -> np.ndarray:
    """Return ``value`` as a finite 2-D float array of the given shape (None = any)."""
    array = _float_array(value, 2, name)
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
    """Parse ``"v1,v2,..."`` (as given on a command line) into a finite float vector.

    An empty entry (``"1,,2"``), a word or a non-finite value (``nan``, ``inf``) is an error.
    """
    items = text.split(",")
    if any(not item.strip() for item in items):
        raise InvalidInputError(
            f"{name} must be comma-separated numbers like 0.5,0,1.5 (no empty entry); got {text!r}"
        )
    try:
        values = [float(item) for item in items]
    except ValueError as exc:
        raise InvalidInputError(
            f"{name} must be comma-separated numbers like 0.5,0,1.5; got {text!r}"
        ) from exc
    return as_vector(values, None, name)


# ------------------------------------------------------------ strict scalar types (TOML, CLI)
def _is_bool(value: Any) -> bool:
    return isinstance(value, (bool, np.bool_))


def check_bool(value: Any, name: str) -> bool:
    """``value`` if it is a boolean (``true``/``false``); a number or a string is an error."""
    if not _is_bool(value):
        raise InvalidInputError(f"{name} must be true or false (a boolean), got {value!r}")
    return bool(value)


def check_number(
    value: Any,
    name: str,
    *,
    minimum: float | None = None,
    strict: bool = False,
    unit: str = "",
) -> float:
    """``value`` as a finite float: a real number (not a bool), ``>= minimum`` (``>`` if strict)."""
    if _is_bool(value) or not isinstance(value, numbers.Real):
        raise InvalidInputError(f"{name} must be a number{unit}, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise InvalidInputError(f"{name} must be finite, got {value!r}")
    if minimum is not None and (number <= minimum if strict else number < minimum):
        raise InvalidInputError(
            f"{name} must be {'>' if strict else '>='} {minimum:g}{unit}, got {value!r}"
        )
    return number


def check_int(value: Any, name: str, *, minimum: int | None = None) -> int:
    """``value`` as an int: an integer (not a bool, not 1.5 nor 1.0), ``>= minimum``."""
    if _is_bool(value) or not isinstance(value, numbers.Integral):
        raise InvalidInputError(f"{name} must be an integer, got {value!r}")
    if minimum is not None and value < minimum:
        raise InvalidInputError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def check_str(value: Any, name: str) -> str:
    """``value`` if it is a non-empty string."""
    if not isinstance(value, str) or not value:
        raise InvalidInputError(f"{name} must be a non-empty string, got {value!r}")
    return value


def check_numbers(value: Any, name: str, size: int | None = None) -> list[float]:
    """A list of finite numbers (no bools, no strings), of ``size`` entries if given."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple, np.ndarray)):
        raise InvalidInputError(f"{name} must be a list of numbers, got {value!r}")
    items = [check_number(v, f"{name}[{i}]") for i, v in enumerate(list(value))]
    if size is not None and len(items) != size:
        raise InvalidInputError(f"{name} must have {size} entries, got {len(items)}")
    return items
