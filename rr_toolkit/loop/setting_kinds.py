"""The kinds of setting values: one parser per kind, for TOML, Python and flags alike.

A :class:`ValueKind`'s ``check`` takes a TOML or Python value (an error naming the key), its
``from_text`` (or argparse's ``flag_type``) a flag's text; a flag's value goes through both, so
the command line and a scenario file accept and refuse the same values with the same words.
The settings themselves are :data:`rr_toolkit.loop.settings.SETTINGS`.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable, Collection
from dataclasses import dataclass
from typing import Any

import numpy as np

from rr_toolkit.core._validation import (
    check_bool,
    check_int,
    check_number,
    check_numbers,
    check_str,
    parse_float_list,
)
from rr_toolkit.core.errors import InvalidInputError, UnknownNameError
from rr_toolkit.core.text_values import is_set_name, parse_setting
from rr_toolkit.loop.dynamic_plant import DYNAMIC_PLANT_SETTINGS
from rr_toolkit.loop.fallbacks import FALLBACK_POLICIES
from rr_toolkit.loop.plant import PLANTS
from rr_toolkit.loop.trajectories import check_trajectory_table
from rr_toolkit.model.registry import check_robot_spec

__all__ = [
    "MAX_DT_S",
    "ENGINE",
    "ENGINES",
    "ENGINE_ENVIRONMENT",
    "engine_override",
    "OMEGA_POLICIES",
    "TASKS",
    "TASK_DIMENSIONS",
    "ValueKind",
    "plant_setting",
]

#: Task name -> its dimension m: ``position`` (the chapter's) and ``pose`` (SPEC §5).
TASK_DIMENSIONS = {"position": 3, "pose": 6}

#: The tasks a scenario can name: ``position`` (m = 3) and ``pose`` (m = 6).
TASKS = tuple(TASK_DIMENSIONS)

#: What the controller does with a usable answer outside Ω (see ``ControllerConfig``).
OMEGA_POLICIES = ("clip", "fallback")

#: How a run's periods and cycles run: ``compiled`` (one compiled call per period where it
#: applies, and many cycles per call on the kinematic plant: :mod:`rr_toolkit.loop.compiled_step`,
#: :mod:`rr_toolkit.loop.compiled_loop`) or ``python`` (the Python path, the reference).
ENGINES = ("compiled", "python")

#: The environment variable that, when set, gives every controller of the process (and of the
#: worker processes it starts) its engine, over the configured one: ``python`` checks a whole
#: study against the reference path (a study's ``--engine`` sets it).  An explicit
#: ``Controller(engine=...)`` still wins.
ENGINE_ENVIRONMENT = "RR_TOOLKIT_ENGINE"


def engine_override() -> str | None:
    """The engine :data:`ENGINE_ENVIRONMENT` names, or ``None`` when it is unset or empty.

    Raises:
        UnknownNameError: it names no engine (the error lists :data:`ENGINES`).
    """
    value = os.environ.get(ENGINE_ENVIRONMENT, "")
    if not value:
        return None
    if value not in ENGINES:
        raise UnknownNameError(
            "engine",
            value,
            ENGINES,
            f"(set by the environment variable {ENGINE_ENVIRONMENT}: unset it or name one)",
        )
    return value


#: Longest control period a scenario accepts [s] (the chapter's is 1 ms; a period over a second
#: is no velocity control loop, and a continuous solver would integrate for that long a cycle).
MAX_DT_S = 1.0


@dataclass(frozen=True)
class ValueKind:
    """One kind of value, parsed the same way from a TOML file, Python and a flag.

    Attributes:
        name: what it is, for the docs (``"number > 0"``, ``"speed limit"``...).
        check: ``check(value, key) -> value``: the TOML/Python value checked (an error naming
            ``key``), e.g. ``"urdf"`` -> ``None`` for a speed limit.
        flag_type: argparse's ``type`` for a flag of this kind (``float``, ``int``; ``None``:
            the text is handed to ``from_text``); argparse's own message names a bad value.
        from_text: ``from_text(text, flag) -> value`` for ``check`` (``None``: the text as is).
        choices: the valid names of a choice kind (read when needed: registries can grow).
    """

    name: str
    check: Callable[[Any, str], Any]
    flag_type: Callable[[str], Any] | None = None
    from_text: Callable[[str, str], Any] | None = None
    choices: Callable[[], Collection[str]] | None = None


def _positive(value: Any, name: str) -> float:
    return check_number(value, name, minimum=0.0, strict=True)


def _non_negative(value: Any, name: str) -> float:
    return check_number(value, name, minimum=0.0)


def _period(value: Any, name: str) -> float:
    period = _positive(value, name)
    if period > MAX_DT_S:
        raise InvalidInputError(f"{name} must be at most {MAX_DT_S:g} s, got {value!r}")
    return period


def _seed(value: Any, name: str) -> int:
    return check_int(value, name, minimum=0)


def _optional(check: Callable[[Any, str], Any]) -> Callable[[Any, str], Any]:
    def optional(value: Any, name: str) -> Any:
        return None if value is None else check(value, name)

    return optional


def _numbers(value: Any, name: str) -> list[float]:
    return check_numbers(value, name)


def _vector3(value: Any, name: str) -> list[float]:
    return check_numbers(value, name, 3)


def _parameter_spec(value: Any, name: str) -> str | list[float]:
    if isinstance(value, str):
        return check_str(value, name)
    if isinstance(value, (list, tuple, np.ndarray)):
        return check_numbers(value, name)
    raise InvalidInputError(
        f"{name} must be a parameter-set name (a string) or a list of numbers [m], got {value!r}"
    )


def _parameter_text(text: str, flag: str) -> str | list[float]:
    """A flag's parameter spec: a set name, or comma-separated values [m]."""
    return text if is_set_name(text) else parse_float_list(text, flag).tolist()


def _float_list_text(text: str, flag: str) -> list[float]:
    return parse_float_list(text, flag).tolist()


def _gamma(value: Any, name: str) -> float | list[float]:
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_positive(v, f"{name}[{i}]") for i, v in enumerate(list(value))]
    return _positive(value, name)


def _speed_limit(value: Any, name: str) -> float | None:
    if value is None or (isinstance(value, str) and value.lower() == "urdf"):
        return None
    if isinstance(value, str):
        raise InvalidInputError(f"{name} must be a number > 0 [rad/s] or 'urdf', got {value!r}")
    return _positive(value, name)


def _speed_limit_text(text: str, flag: str) -> float | str:
    """``--speed-limit``: ``urdf`` (the robot's URDF limits) or a number [rad/s]."""
    if text.strip().lower() == "urdf":
        return "urdf"
    try:
        return float(text)  # a non-finite or non-positive value: the check says so
    except ValueError:
        raise InvalidInputError(f"{flag} takes a number [rad/s] or 'urdf', got {text!r}") from None


def _alpha(value: Any, name: str) -> float | str:
    if value is None:
        return "off"
    if isinstance(value, str):
        if value.lower() in ("auto", "off"):
            return value.lower()
        raise InvalidInputError(
            f"{name} must be a number > 0 [1/s], 'off' or 'auto', got {value!r}"
        )
    return _positive(value, name)


def _alpha_text(text: str, flag: str) -> float | str:
    """``--alpha``: a number [1/s], ``off`` or ``auto``."""
    if text.strip().lower() in ("off", "auto"):
        return text.strip().lower()
    try:
        return float(text)  # a non-positive value: the check says so
    except ValueError:
        raise InvalidInputError(
            f"{flag} takes a number [1/s], 'off' or 'auto', got {text!r}"
        ) from None


def _one_of(choices: Callable[[], Collection[str]]) -> Callable[[Any, str], str]:
    """A check: a string among ``choices()`` (read when checked: registries can grow)."""

    def check(value: Any, name: str) -> str:
        valid = choices()
        if not isinstance(value, str) or value not in valid:
            raise UnknownNameError(name, str(value), valid)
        return value

    return check


def _choice(name: str, choices: Callable[[], Collection[str]]) -> ValueKind:
    return ValueKind(name, _one_of(choices), choices=choices)


@functools.cache
def _adaptation_names() -> tuple[str, ...]:
    from rr_toolkit.loop.adaptation import adaptation_names

    return tuple(adaptation_names())


def _settings_table(value: Any, name: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise InvalidInputError(f"{name} must be a table of settings, got {value!r}")
    return dict(value)


def _plant_settings(value: Any, name: str) -> dict[str, Any]:
    table = _settings_table(value, name)
    unknown = sorted(set(table) - set(DYNAMIC_PLANT_SETTINGS))
    if unknown:
        raise UnknownNameError(f"key of {name}", unknown[0], DYNAMIC_PLANT_SETTINGS)
    return table


def _trajectory_table(value: Any, name: str) -> dict[str, Any]:
    if not isinstance(value, dict) or "kind" not in value:
        raise InvalidInputError(f"{name} must be a table with a 'kind' key, got {value!r}")
    check_trajectory_table(value, name)  # kind, keys and types; files are read by check()
    return dict(value)


#: Dynamic-plant settings whose values are names (kept as text: ``gravity=true`` names the model).
_PLANT_CHOICE_SETTINGS = ("gravity", "integrator", "torque_limits")


def plant_setting(text: str) -> tuple[str, Any]:
    """``--plant-setting KEY=VALUE``: numbers parsed, the choice settings kept as names."""
    key, value = parse_setting(text)
    if key in _PLANT_CHOICE_SETTINGS:
        return key, text.partition("=")[2].strip()
    return key, value


POSITIVE = ValueKind("number > 0", _positive, float)
NON_NEGATIVE = ValueKind("number >= 0", _non_negative, float)
SEED = ValueKind("integer >= 0", _seed, int)
BOOL = ValueKind("true or false", check_bool)
TEXT = ValueKind("text", check_str)
PARAMETERS = ValueKind("set name or l numbers [m]", _parameter_spec, None, _parameter_text)


def _key_value_text(text: str, flag: str) -> tuple[str, Any]:
    """One ``KEY=VALUE`` of a table flag (``--adaptation-setting``)."""
    return parse_setting(text)


def _plant_setting_text(text: str, flag: str) -> tuple[str, Any]:
    """One ``KEY=VALUE`` of ``--plant-setting`` (:func:`plant_setting`)."""
    return plant_setting(text)


TABLE = ValueKind("table", _settings_table, None, _key_value_text)

TASK = _choice("task", lambda: TASKS)
FALLBACK = _choice("fallback policy", lambda: tuple(FALLBACK_POLICIES))
OMEGA = _choice("outside-Omega policy", lambda: OMEGA_POLICIES)
ENGINE = _choice("engine", lambda: ENGINES)
PLANT = _choice("plant", lambda: tuple(PLANTS))
LAW = _choice("adaptation law", _adaptation_names)
SPEED_LIMIT = ValueKind("number > 0 [rad/s] or 'urdf'", _speed_limit, None, _speed_limit_text)
ALPHA = ValueKind("number > 0 [1/s], 'off' or 'auto'", _alpha, None, _alpha_text)
ROBOT = ValueKind("robot name or URDF table", check_robot_spec)
ORIENTATION = ValueKind("3 numbers [rad]", _optional(_vector3))
ANGULAR_VELOCITY = ValueKind("3 numbers [rad/s]", _optional(_vector3))
TRAJECTORY = ValueKind("trajectory table", _trajectory_table)
JOINT_ANGLES = ValueKind("n numbers [rad]", _optional(_numbers), None, _float_list_text)
OPTIONAL_SIGMA = ValueKind("number >= 0 [m]", _optional(_non_negative), float)
GAMMA = ValueKind("number > 0 or l of them", _gamma, float)
OPTIONAL_DAMPING = ValueKind("number >= 0 [m/rad]", _optional(_non_negative))
PERIOD = ValueKind(f"number in (0, {MAX_DT_S:g}] [s]", _period, float)
PLANT_SETTINGS = ValueKind(
    "table of dynamic-plant settings", _plant_settings, None, _plant_setting_text
)

# The kinds of the lower-level dataclasses' fields where they differ from the Scenario's
# (ControllerConfig takes a resolved alpha and damping, and its Controller checks gamma
# against the robot's l).
OPTIONAL_POSITIVE = ValueKind("number > 0 or None", _optional(_positive), float)
CHECKED_LATER = ValueKind("checked where it is used", lambda value, name: value)
