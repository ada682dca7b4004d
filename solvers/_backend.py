"""What the adapters read from a backend library's own objects: status codes and settings.

Each adapter of a library with a status enum (OSQP, ProxSuite, Clarabel, HiGHS, PIQP)
declares, as a class constant, which members of that enum mean which
:class:`~rr_toolkit.result.Status`, by name (so the class does not import the backend);
:class:`StatusTable` resolves the names when the solver is built.  Adapters that check their
settings against the library's settings object read its defaults with :func:`settings_of`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rr_toolkit.result import Status

__all__ = ["StatusNames", "StatusTable", "settings_of"]

#: Status -> the names of the backend's status-enum members that mean it.
StatusNames = Mapping[Status, tuple[str, ...]]


class StatusTable(dict[Any, Status]):
    """``table[code]``: the :class:`Status` of a backend status code; an unlisted code is ERROR.

    Built from the backend's enum and the adapter's :data:`StatusNames` (a member the
    installed library lacks is an AttributeError when the solver is built, not a silent
    error status).  A plain dict look-up per solve.
    """

    def __init__(self, enum: Any, names: StatusNames) -> None:
        super().__init__(
            (getattr(enum, member), status)
            for status, members in names.items()
            for member in members
        )

    def __missing__(self, code: Any) -> Status:
        """Any code the table does not list: the backend failed (:attr:`Status.ERROR`)."""
        return Status.ERROR


def settings_of(reference: Any) -> dict[str, Any]:
    """The public attributes of a backend's settings object: setting name -> default value."""
    return {k: getattr(reference, k) for k in dir(reference) if not k.startswith("_")}
