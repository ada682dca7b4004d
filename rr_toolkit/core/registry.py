"""One registry shape for every extension point: name → class or factory.

Solvers, robots, trajectories, plants, adaptation laws and studies are each a :class:`Registry`:
the built-ins are declared as entry points of the toolkit's own distribution
(``[project.entry-points."rr_toolkit.<group>"]`` in ``pyproject.toml``), a third-party package
adds one by declaring an entry point in the same group, and code may register one directly
(:meth:`Registry.register`, what a class decorator such as ``register_trajectory`` calls).
``names()`` lists them, ``get(name)`` loads one; an unknown name raises
:class:`~rr_toolkit.core.errors.UnknownNameError` listing the valid ones, and an entry point
that cannot be imported (or holds something of the wrong kind) raises an
:class:`~rr_toolkit.core.errors.RRToolkitError` naming it: a broken plugin never vanishes.

The built-ins are found through the installed metadata, like a plugin: after a change of the
entry-point tables, reinstall (``python3 dev.py`` does so when ``pyproject.toml`` changed).
"""

from __future__ import annotations

import importlib.metadata
import sys
from collections.abc import Callable, Iterator
from typing import Generic, TypeVar

from rr_toolkit.core._entry_points import entry_points, load_entry_point
from rr_toolkit.core.errors import InvalidInputError, UnknownNameError

__all__ = ["Registry"]

T = TypeVar("T")

class Registry(Generic[T]):
    """Named extension points of one kind: in-code registrations plus an entry-point group.

    Args:
        group: the entry-point group (``"rr_toolkit.plants"``).
        kind: what one entry is, in error messages (``"plant"``, ``"adaptation law"``).
        check: called as ``check(name, entry_point_value, obj)`` on what an entry point
            loaded; returns it (possibly narrowed) or raises an RRToolkitError saying why it is
            the wrong kind of object.
        load_kind: what the load error calls a broken entry point (default ``kind``).
    """

    def __init__(
        self,
        group: str,
        kind: str,
        *,
        check: Callable[[str, str, object], T] | None = None,
        load_kind: str | None = None,
    ) -> None:
        self.group = group
        self.kind = kind
        self._check = check
        self._load_kind = load_kind or kind
        self._registered: dict[str, T] = {}
        self._cache: tuple[tuple[str, ...], dict[str, importlib.metadata.EntryPoint]] | None = None

    def entry_points(self) -> dict[str, importlib.metadata.EntryPoint]:
        """The group's entry points by name (re-read whenever ``sys.path`` changed)."""
        key = tuple(sys.path)
        if self._cache is None or self._cache[0] != key:
            self._cache = (key, entry_points(self.group))
        return self._cache[1]

    @property
    def registered(self) -> dict[str, T]:
        """The in-code registrations by name (the live dict; entry points are not in it)."""
        return self._registered

    def register(self, name: str, obj: T) -> T:
        """Register ``obj`` as ``name`` in code; returns ``obj`` (for decorators).

        An in-code registration takes precedence over an entry point of the same name.

        Raises:
            InvalidInputError: ``name`` is already registered in code for another object.
        """
        taken = self._registered.get(name)
        if taken is not None and taken is not obj:
            raise InvalidInputError(f"{self.kind} {name!r} is already registered")
        self._registered[name] = obj
        return obj

    def unregister(self, name: str) -> None:
        """Forget an in-code registration (tests, or a plugin being reloaded)."""
        self._registered.pop(name, None)

    def names(self) -> list[str]:
        """Every registered name, sorted."""
        return sorted({*self._registered, *self.entry_points()})

    def get(self, name: str, hint: str = "") -> T:
        """The object registered as ``name`` (its entry point loaded and checked).

        Raises:
            UnknownNameError: no such name (the message lists the valid ones, then ``hint``).
            RRToolkitError: the entry point cannot be imported or holds the wrong kind of object.
        """
        if isinstance(name, str) and name in self._registered:
            return self._registered[name]
        points = self.entry_points()
        ep = points.get(name) if isinstance(name, str) else None
        if ep is None:
            raise UnknownNameError(self.kind, str(name), self.names(), hint=hint)
        obj = load_entry_point(ep, self._load_kind)
        return self._check(name, ep.value, obj) if self._check else obj  # type: ignore[return-value]

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and (name in self._registered or name in self.entry_points())

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self.names())

    def __repr__(self) -> str:
        return f"Registry({self.group!r}: {', '.join(self.names())})"
