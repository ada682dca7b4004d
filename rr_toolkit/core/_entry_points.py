"""Reading one entry-point group: the one mechanism behind the solver and robot registries."""

from __future__ import annotations

import importlib.metadata

from rr_toolkit.core.errors import RRToolkitError

__all__ = ["entry_points", "load_entry_point"]


def entry_points(group: str) -> dict[str, importlib.metadata.EntryPoint]:
    """The entry points of ``group`` by name (the first distribution on ``sys.path`` wins)."""
    found: dict[str, importlib.metadata.EntryPoint] = {}
    for ep in importlib.metadata.entry_points(group=group):
        found.setdefault(ep.name, ep)
    return found


def load_entry_point(ep: importlib.metadata.EntryPoint, kind: str) -> object:
    """``ep.load()``, re-raising any failure as an :class:`RRToolkitError` naming ``ep``.

    ``kind`` says what the entry point registers ("solver adapter", "robot").  A broken plugin
    must fail loudly with its name, never vanish from a registry.
    """
    try:
        return ep.load()
    except Exception as exc:  # noqa: BLE001 - re-raised with the entry point named
        raise RRToolkitError(
            f"{kind} {ep.name!r} ({ep.value}) is broken and cannot be imported: {exc!r}"
        ) from exc
