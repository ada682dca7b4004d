"""The robot registry: robots found by name (entry points), or given as a URDF table.

Robots are found by name in one registry: entry points in the group ``rr_toolkit.robots`` whose
value is a :class:`~rr_toolkit.model.definition.RobotDefinition` (the built-ins are listed in
this project's ``pyproject.toml``, exactly as a third-party robot package lists its own).  An
entry point that fails to import raises naming it; it never vanishes from :func:`robot_names`.
Any other URDF is loaded by path: :func:`load_robot_spec` with a table
``{urdf, frame, lock_joints}`` (:data:`ROBOT_TABLE_KEYS`).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import cast

from rr_toolkit.core.errors import InvalidInputError, RRToolkitError, UnknownNameError
from rr_toolkit.core.registry import Registry
from rr_toolkit.model.definition import RobotDefinition
from rr_toolkit.model.robot import Robot

__all__ = [
    "ROBOT_ENTRY_POINT_GROUP",
    "ROBOT_TABLE_KEYS",
    "check_robot_spec",
    "load_robot",
    "load_robot_spec",
    "robot_definition",
    "robot_label",
    "robot_names",
]

#: Entry-point group in which every robot, built-in or third-party, is registered: the value
#: is a :class:`RobotDefinition` (built-ins are listed in this project's ``pyproject.toml``).
ROBOT_ENTRY_POINT_GROUP = "rr_toolkit.robots"


def _definition(name: str, value: str, definition: object) -> RobotDefinition:
    """What a robot entry point must hold: the :class:`RobotDefinition` of that name."""
    if not isinstance(definition, RobotDefinition):
        raise RRToolkitError(
            f"robot entry point {name!r} ({value}) holds a {type(definition).__name__}, "
            "not a RobotDefinition"
        )
    if definition.name != name:
        raise RRToolkitError(
            f"robot entry point {name!r} ({value}) holds the definition of "
            f"{definition.name!r}; the two names must agree"
        )
    return definition


#: The robots by name (:class:`~rr_toolkit.core.registry.Registry` of the group above).
_ROBOTS: Registry[RobotDefinition] = Registry(ROBOT_ENTRY_POINT_GROUP, "robot", check=_definition)


def robot_names() -> list[str]:
    """Names of the registered robots (entry points in ``rr_toolkit.robots``), sorted."""
    return _ROBOTS.names()


def robot_definition(name: str) -> RobotDefinition:
    """The :class:`RobotDefinition` registered as ``name`` (its entry point is loaded).

    Raises:
        UnknownNameError: no robot of that name (lists the registered ones).
        RRToolkitError: the entry point cannot be imported or holds something else.
    """
    return _ROBOTS.get(name)


def load_robot(name: str) -> Robot:
    """Load robot ``name`` (see :func:`robot_names`) with its true parameters."""
    return Robot.from_definition(robot_definition(name))


#: Keys of a robot given as a table (TOML ``robot = { urdf = "...", frame = "..." }``).
ROBOT_TABLE_KEYS = {
    "urdf": "path of the URDF file (in TOML: relative to the scenario file)",
    "frame": "end-effector frame name",
    "lock_joints": "joints held fixed at their neutral value (list of names; default none)",
}


def check_robot_spec(value: object, name: str = "robot") -> str | dict[str, object]:
    """A robot given by name (a string) or as a table ``{urdf, frame, lock_joints}``, checked.

    The table is checked for its keys and their types only; the file is read by
    :func:`load_robot_spec`.  Returns the name, or a new dict with ``lock_joints`` a list.
    """
    if isinstance(value, str) and value:
        return value
    if not isinstance(value, Mapping):
        raise InvalidInputError(
            f"{name} must be a robot name or a table {{urdf = ..., frame = ...}}, got {value!r}"
        )
    for key in value:
        if key not in ROBOT_TABLE_KEYS:
            raise UnknownNameError(f"key of {name}", str(key), ROBOT_TABLE_KEYS)
    for key in ("urdf", "frame"):
        if not isinstance(value.get(key), str) or not value[key]:
            raise InvalidInputError(
                f"{name}.{key} must be a non-empty string, got {value.get(key)!r}"
            )
    locked = value.get("lock_joints", [])
    if (
        isinstance(locked, str)
        or not isinstance(locked, (list, tuple))
        or not all(isinstance(j, str) and j for j in locked)
    ):
        raise InvalidInputError(f"{name}.lock_joints must be a list of joint names, got {locked!r}")
    return {"urdf": value["urdf"], "frame": value["frame"], "lock_joints": list(locked)}


def load_robot_spec(spec: str | Mapping[str, object]) -> Robot:
    """The robot a scenario's ``robot`` value names: a registered name or a URDF table.

    A table ``{urdf, frame, lock_joints}`` is read by :meth:`Robot.from_urdf` (its
    parameters: every joint-placement translation plus the frame's offset).
    """
    checked = check_robot_spec(spec)
    if isinstance(checked, str):
        if checked.lower().endswith(".urdf"):
            raise InvalidInputError(
                f"robot {checked!r} is a URDF file: give it as a table with its end-effector "
                f'frame, robot = {{ urdf = "{checked}", frame = "..." }}'
            )
        return load_robot(checked)
    locked = cast("list[str]", checked["lock_joints"])
    return Robot.from_urdf(str(checked["urdf"]), str(checked["frame"]), locked_joints=tuple(locked))


def robot_label(spec: str | Mapping[str, object]) -> str:
    """A short name for a robot spec: the name, or the URDF file's stem for a table."""
    if isinstance(spec, str):
        return spec
    return Path(str(spec.get("urdf", "robot"))).stem
