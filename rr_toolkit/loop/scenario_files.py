"""Scenario files: TOML tables read with their limits, ``base`` chains followed.

A file gives the Scenario's keys (:data:`rr_toolkit.loop.settings.SCENARIO_KEYS`) at top level
and the trajectory in a ``[trajectory]`` table; ``base = "other.toml"`` (or a built-in name)
starts from that scenario, a path is read relative to the file that names it, and a cycle of
``base`` files is an error naming the files.  Errors name the file and the key.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rr_toolkit.core.errors import InvalidInputError, RRToolkitError, UnknownNameError
from rr_toolkit.core.limits import (
    MAX_BASE_DEPTH,
    MAX_SCENARIO_FILE_BYTES,
    MAX_TOML_DEPTH,
    nesting_depth,
    toml_nesting_bound,
)
from rr_toolkit.loop.scenario import Scenario
from rr_toolkit.loop.trajectories import resolve_paths

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["scenario_from"]


def scenario_from(
    key: str, builtins: Mapping[str, Scenario], chain: tuple[Path, ...] = ()
) -> Scenario:
    """The scenario ``key`` names: one of ``builtins`` (a copy), or a TOML file's.

    ``chain`` is the files already on the way here through ``base`` (a cycle is an error).
    """
    if key in builtins:
        return dataclasses.replace(builtins[key])
    path = Path(key)
    if not path.suffix and not path.exists():
        raise UnknownNameError("scenario", key, builtins, hint="or give a .toml file")
    if path.is_dir():
        raise InvalidInputError(f"scenario file {path} is a directory; give a .toml file")
    if not path.is_file():
        raise InvalidInputError(f"scenario file not found: {path}")
    resolved = path.resolve()
    if resolved in chain:
        cycle = " -> ".join(str(p) for p in (*chain, resolved))
        raise InvalidInputError(f"scenario files form a cycle through 'base': {cycle}")
    if len(chain) >= MAX_BASE_DEPTH:
        raise _BaseChainTooLong(
            f"scenario file {chain[0]} starts a chain of more than {MAX_BASE_DEPTH} 'base' files "
            f"(reached {path}): the limit is rr_toolkit.core.limits.MAX_BASE_DEPTH"
        )
    data = _read_toml(path)
    try:
        base = data.pop("base", None)
        if base is not None and not isinstance(base, str):
            raise InvalidInputError(f"base must be a scenario name or a file, got {base!r}")
        if base is not None and base not in builtins:
            base = str(_relative_to(path, base))
        if isinstance(data.get("trajectory"), dict):
            data["trajectory"] = resolve_paths(data["trajectory"], path.parent)
        if isinstance(data.get("robot"), dict) and isinstance(data["robot"].get("urdf"), str):
            urdf = _relative_to(path, data["robot"]["urdf"])
            data["robot"] = {**data["robot"], "urdf": str(urdf)}
        data.setdefault("name", path.stem)
    except RRToolkitError as exc:
        raise _in_file(exc, path) from None
    try:
        scenario = (
            scenario_from(base, builtins, (*chain, resolved)) if base else Scenario(name=path.stem)
        )
        scenario = scenario.with_overrides(**data)
        scenario.check()  # lengths against the robot and the trajectory: now, not in a run
    except RRToolkitError as exc:
        raise _in_file(exc, path) from None
    return scenario


def _read_toml(path: Path) -> dict[str, Any]:
    """A scenario file's table, its size and nesting checked against :mod:`~rr_toolkit.core.limits`.

    The size is checked before the file is read, the nesting before it is parsed
    (:func:`~rr_toolkit.core.limits.toml_nesting_bound`: the parser recurses on brackets and is
    quadratic in a dotted key's length) and again, exactly and iteratively, after.
    """
    size = path.stat().st_size
    if size > MAX_SCENARIO_FILE_BYTES:
        raise InvalidInputError(
            f"scenario file {path} has {size} bytes, over the limit of "
            f"{MAX_SCENARIO_FILE_BYTES} (rr_toolkit.core.limits.MAX_SCENARIO_FILE_BYTES)"
        )
    deep = (
        f"scenario file {path} nests tables or arrays deeper than {MAX_TOML_DEPTH} levels "
        "(rr_toolkit.core.limits.MAX_TOML_DEPTH)"
    )
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise InvalidInputError(f"scenario file {path} is not valid TOML: {exc}") from None
    if toml_nesting_bound(text, MAX_TOML_DEPTH) > MAX_TOML_DEPTH:
        raise InvalidInputError(deep)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InvalidInputError(f"scenario file {path} is not valid TOML: {exc}") from None
    except RecursionError:  # the parser recurses on nested inline arrays and tables
        raise InvalidInputError(deep) from None
    if nesting_depth(data, MAX_TOML_DEPTH + 1) > MAX_TOML_DEPTH:
        raise InvalidInputError(deep)
    return data


def _relative_to(path: Path, name: str) -> Path:
    """``name`` read relative to the folder of the file ``path`` (absolute paths kept)."""
    other = Path(name)
    return other if other.is_absolute() else path.parent / other


class _BaseChainTooLong(InvalidInputError):
    """A ``base`` chain over the limit: its message names the first and last file already."""


def _in_file(exc: RRToolkitError, path: Path) -> RRToolkitError:
    """The same error with the file name in front of its message.

    (Not a too long ``base`` chain's: every file of it would be prefixed in turn.)
    """
    if isinstance(exc, _BaseChainTooLong):
        return exc
    located: RRToolkitError
    if isinstance(exc, UnknownNameError):
        located = UnknownNameError(exc.kind, exc.name, exc.choices)
    else:
        located = type(exc)()
    located.args = (f"{path}: {exc}",)
    return located
