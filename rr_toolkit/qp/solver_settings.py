"""The rules every solver setting obeys: its type from its default's, its range from its name.

:class:`~rr_toolkit.qp.contract.BaseSolver` checks each setting it is given where the solver is
built: :func:`check_setting` against the type of the setting's default, then
:func:`check_numeric_name` by what its name says it is (:func:`setting_kind`: a tolerance, an
iteration cap or a time limit), integers within ``±int_max`` (:data:`INT64_MAX`, or
:data:`INT32_MAX` for a backend with a C ``int``).  Adapters call the same functions for the
settings they pass through to their backend.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rr_toolkit.core.errors import InvalidInputError

__all__ = [
    "INT32_MAX",
    "INT64_MAX",
    "MAX_TIME_LIMIT_S",
    "check_numeric_name",
    "check_setting",
    "setting_kind",
]


def _number(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )


#: Largest integer setting by default: a signed 64-bit integer (numba's and ProxSuite's ints).
INT64_MAX = 2**63 - 1
#: Largest integer setting of a backend whose C interface takes a 32-bit ``int`` (DAQP,
#: HiGHS, OSQP, Clarabel's ``u32``, and the qpsolvers backends): passed as ``int_max``.
INT32_MAX = 2**31 - 1
#: Largest time limit a solver setting may have [s]: finite, and short of "no limit at all".
MAX_TIME_LIMIT_S = 3600.0


#: Fragments of a setting name that make it an iteration or step cap (:func:`setting_kind`).
_ITERATION_WORDS = ("max_iter", "maxiter", "iter_limit", "iteration_limit", "max_steps")


def setting_kind(key: str) -> str:
    """What a setting's name says it is: ``"tolerance"``, ``"iterations"``, ``"time"`` or ``""``.

    ``tol``/``eps`` in the name: a tolerance (>= 0); an iteration or step cap (``max_iter``,
    ``iter_limit``, ``iteration_limit``, ``max_steps``, ``max_iters``, CVXOPT's
    ``maxiters``): >= 1; a time limit (``time_limit``, ``max_time``, ``time_limit_secs``):
    > 0 [s].
    """
    lowered = key.lower()
    if "time_limit" in lowered or "max_time" in lowered:
        return "time"
    if any(word in lowered for word in _ITERATION_WORDS):
        return "iterations"
    if "tol" in lowered or "eps" in lowered:
        return "tolerance"
    return ""


def check_setting(
    solver: str, key: str, value: Any, default: Any, *, int_max: int = INT64_MAX
) -> None:
    """Check ``value`` against the type of ``default`` and the range its name implies; raise.

    bool defaults take bools only; int defaults take integers (not bools, not 2.5); float
    defaults take finite real numbers (not bools); str defaults take strings; a ``None``
    default takes anything the name rules allow (:func:`check_numeric_name`: integers within
    ``±int_max``, tolerances >= 0, iteration caps >= 1, time limits > 0 and finite).
    """
    where = f"setting {key!r} of solver {solver!r}"
    if isinstance(default, bool):
        if not isinstance(value, (bool, np.bool_)):
            raise InvalidInputError(f"{where} must be true or false, got {value!r}")
        return
    if isinstance(default, int) and not isinstance(value, bool):
        if not (isinstance(value, (int, np.integer)) and not isinstance(value, bool)):
            raise InvalidInputError(f"{where} must be an integer, got {value!r}")
    elif isinstance(default, float):
        if not _number(value) or not math.isfinite(float(value)):
            raise InvalidInputError(f"{where} must be a finite number, got {value!r}")
    elif isinstance(default, str) and not isinstance(value, str):
        raise InvalidInputError(f"{where} must be a string, got {value!r}")
    check_numeric_name(solver, key, value, int_max=int_max)


def check_numeric_name(solver: str, key: str, value: Any, *, int_max: int = INT64_MAX) -> None:
    """The range rules every solver setting obeys, by type and by name (:func:`setting_kind`).

    An integer must lie within ``[−int_max − 1, int_max]`` (signed 64-bit by default, 32-bit
    for C ``int`` backends): ``max_iter=10**30`` is refused here, not by a backend's
    ``OverflowError`` or numba's ``TypingError`` later.  A float must be finite.  Tolerances
    must be >= 0, iteration caps >= 1 and integers, time limits > 0 [s]; a string or a bool
    where the name asks for a number is refused.
    """
    where = f"setting {key!r} of solver {solver!r}"
    kind = setting_kind(key)
    if isinstance(value, str):
        if kind:
            raise InvalidInputError(f"{where} must be a number, got the string {value!r}")
        return
    if kind and isinstance(value, (bool, np.bool_)):
        raise InvalidInputError(f"{where} must be a number, got {value!r}")
    if not _number(value):
        return
    if kind == "iterations" and not isinstance(value, (int, np.integer)):
        raise InvalidInputError(f"{where} is an iteration cap: an integer, got {value!r}")
    if isinstance(value, (int, np.integer)):
        low = 1 if kind == "iterations" else -int_max - 1
        if not low <= value <= int_max:
            what = "an iteration cap: an integer" if kind == "iterations" else "an integer"
            raise InvalidInputError(
                f"{where} is {what} from {low} to {int_max}, got {value!r}"
                if kind == "iterations"
                else f"{where} must be {what} from {low} to {int_max}, got {value!r}"
            )
    elif not math.isfinite(float(value)):
        raise InvalidInputError(f"{where} must be finite, got {value!r}")
    if kind == "tolerance" and value < 0:
        raise InvalidInputError(f"{where} is a tolerance and must be >= 0, got {value!r}")
    if kind == "time" and not 0 < value <= MAX_TIME_LIMIT_S:
        raise InvalidInputError(
            f"{where} is a time limit and must be > 0 and <= {MAX_TIME_LIMIT_S:g} s, got {value!r}"
        )
