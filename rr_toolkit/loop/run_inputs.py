"""The files a run reads: what no output of the same run may name (:func:`scenario_inputs`).

A closed-loop run reads its scenario TOML and every file of its ``base`` chain, the robot's
URDF (a registered robot's own file too), and the files its trajectory names (a waypoint CSV,
a Python trajectory module).  :func:`rr_toolkit.core.outputs.refuse_collisions` compares these with
the run's outputs before the run starts.
"""

from __future__ import annotations

import importlib.util
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["MAX_BASE_CHAIN", "scenario_inputs"]

#: The walk along ``base`` stops after this many files (the loader has already refused cycles).
MAX_BASE_CHAIN = 1000


def _toml_chain(spec: str) -> list[tuple[str, Path]]:
    """The scenario file ``spec`` and every file its ``base`` chain names (built-ins skipped)."""
    from rr_toolkit.loop.scenarios import BUILTIN_SCENARIOS

    files: list[tuple[str, Path]] = []
    key: object = spec
    label = "the scenario file (--scenario)"
    while isinstance(key, str) and key not in BUILTIN_SCENARIOS and len(files) < MAX_BASE_CHAIN:
        path = Path(key)
        if not path.is_file() or path.resolve() in {p.resolve() for _, p in files}:
            break
        files.append((label, path))
        try:
            base = tomllib.loads(path.read_text(encoding="utf-8")).get("base")
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
            break
        if isinstance(base, str) and base not in BUILTIN_SCENARIOS:
            other = Path(base)
            base = str(other if other.is_absolute() else path.parent / other)
        key, label = base, f"the 'base' file of {path.name}"
    return files


def _module_file(spec: str) -> Path | None:
    """The file of a ``python`` trajectory's ``file.py:callable`` or ``package.module:callable``."""
    module, sep, _ = spec.rpartition(":")
    if not sep or not module:
        return None
    if module.endswith(".py"):
        return Path(module)
    loaded = sys.modules.get(module)
    origin = getattr(loaded, "__file__", None)
    if origin is None:
        try:
            found = importlib.util.find_spec(module)
        except (ImportError, ValueError):
            return None
        origin = None if found is None else found.origin
    return None if origin is None or not Path(origin).is_file() else Path(origin)


def _trajectory_files(trajectory: Mapping[str, Any]) -> list[tuple[str, Path]]:
    """Files named by the trajectory table's path keys (as :func:`resolve_paths` left them)."""
    from rr_toolkit.loop.trajectories import TRAJECTORY_KINDS

    cls = TRAJECTORY_KINDS.get(str(trajectory.get("kind")))
    files: list[tuple[str, Path]] = []
    for name, key in getattr(cls, "KEYS", {}).items():
        value = trajectory.get(name)
        if key.relative is None or not isinstance(value, str) or not value:
            continue
        path = Path(value) if Path(value).is_file() else _module_file(value)
        if path is not None:
            files.append((f"the trajectory's {name} file", path))
    return files


def _robot_file(robot: str | Mapping[str, Any]) -> list[tuple[str, Path]]:
    """The robot's URDF: the table's ``urdf``, or a registered robot's own file."""
    if isinstance(robot, Mapping):
        return [("the URDF (--robot)", Path(str(robot.get("urdf"))))]
    from rr_toolkit.core.errors import RRToolkitError
    from rr_toolkit.model.registry import robot_definition

    try:
        return [(f"robot {robot}'s URDF", Path(robot_definition(robot).urdf()))]
    except RRToolkitError:  # loading the robot reports it; here it is no input file
        return []


def scenario_inputs(scenario: Any, scenario_spec: str | None = None) -> list[tuple[str, Path]]:
    """``(what, path)`` of every file a run of ``scenario`` reads.

    Args:
        scenario: the loaded :class:`~rr_toolkit.loop.scenarios.Scenario`.
        scenario_spec: the ``--scenario`` value it was loaded from (a file: its ``base`` chain
            is followed); ``None`` or a built-in name adds no scenario file.
    """
    files = [] if scenario_spec is None else _toml_chain(str(scenario_spec))
    files += _robot_file(scenario.robot)
    if isinstance(scenario.trajectory, Mapping):
        files += _trajectory_files(scenario.trajectory)
    return files
