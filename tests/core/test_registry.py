"""rr_toolkit.core.registry: one shape for every extension point (names, get, entry points)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from distributions import write_distribution

from rr_toolkit.core.errors import InvalidInputError, RRToolkitError, UnknownNameError
from rr_toolkit.core.registry import Registry

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

GROUP = "rr_toolkit.test_things"
PYPROJECT = Path(__file__).resolve().parents[2] / "pyproject.toml"


def _things() -> Registry[object]:
    return Registry(GROUP, "thing")


def test_in_code_registrations_are_listed_and_got() -> None:
    things = _things()
    marker = object()
    assert things.register("b", marker) is marker
    things.register("a", int)
    assert things.names() == ["a", "b"] and list(things) == ["a", "b"] and len(things) == 2
    assert things.get("b") is marker and "a" in things and "c" not in things and 3 not in things
    things.register("b", marker)  # the same object again: fine
    with pytest.raises(InvalidInputError, match="thing 'b' is already registered"):
        things.register("b", object())
    things.unregister("b")
    assert things.names() == ["a"]


def test_an_unknown_name_lists_the_valid_ones() -> None:
    things = _things()
    things.register("one", 1)
    with pytest.raises(UnknownNameError, match="unknown thing 'two'; valid things are: one. Hint"):
        things.get("two", hint="Hint")
    with pytest.raises(UnknownNameError, match="unknown thing 'None'"):
        things.get(None)  # type: ignore[arg-type]


def test_entry_points_are_found_loaded_and_checked(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    write_distribution(
        tmp_path,
        "rr_plugin_things",
        "GOOD = 'good'\nBAD = 3\n",
        GROUP,
        "good = rr_plugin_things:GOOD\nbad = rr_plugin_things:BAD\nbroken = rr_plugin_nope:X",
    )

    def check(name: str, value: str, obj: object) -> str:
        if not isinstance(obj, str):
            raise RRToolkitError(f"thing entry point {name!r} ({value}) holds {obj!r}")
        return obj

    things: Registry[str] = Registry(GROUP, "thing", check=check)
    assert things.names() == []
    monkeypatch.syspath_prepend(str(tmp_path))  # a new sys.path: the group is read again
    assert things.names() == ["bad", "broken", "good"]  # a broken one never vanishes
    assert things.get("good") == "good"
    with pytest.raises(RRToolkitError, match=r"thing entry point 'bad' \(rr_plugin_things:BAD\)"):
        things.get("bad")
    with pytest.raises(RRToolkitError, match="thing 'broken' .* is broken and cannot be imported"):
        things.get("broken")


def test_the_built_in_groups_are_pyprojects() -> None:
    """The plants and laws listed are the entry points pyproject.toml declares (found through
    the installed metadata, as a plugin's are), and every one of them loads."""
    from rr_toolkit.loop.adaptation import ADAPTATION_ENTRY_POINT_GROUP, ADAPTATION_LAWS
    from rr_toolkit.loop.plant import PLANT_ENTRY_POINT_GROUP, PLANTS

    declared = tomllib.loads(PYPROJECT.read_text(encoding="utf-8"))["project"]["entry-points"]
    for group, reg in (
        (PLANT_ENTRY_POINT_GROUP, PLANTS),
        (ADAPTATION_ENTRY_POINT_GROUP, ADAPTATION_LAWS),
    ):
        assert set(declared[group]) <= set(reg.names())
        for name in declared[group]:
            reg.get(name)  # every built-in loads


DOT = """
    import numpy as np


    class Dot:
        KIND = "dot"
        KEYS = {}

        @classmethod
        def from_keys(cls):
            return cls()

        def __call__(self, t):
            return np.zeros(3), np.zeros(3)
"""


def test_a_trajectory_kind_from_an_entry_point(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from rr_toolkit.loop.trajectories import build_trajectory, trajectory_kinds
    from rr_toolkit.loop.trajectory_registry import TRAJECTORY_ENTRY_POINT_GROUP

    write_distribution(
        tmp_path, "rr_plugin_dot", DOT, TRAJECTORY_ENTRY_POINT_GROUP, "dot = rr_plugin_dot:Dot"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    assert "dot" in trajectory_kinds()
    assert build_trajectory({"kind": "dot"})(0.0)[0].tolist() == [0.0, 0.0, 0.0]
