"""The toolkit's exceptions: one base class, each error naming what was wrong and the choices."""

from __future__ import annotations

from collections.abc import Iterable

__all__ = [
    "InvalidInputError",
    "ModelFileError",
    "RRToolkitError",
    "SolverUnavailableError",
    "UnknownNameError",
]


class RRToolkitError(Exception):
    """Base class of every error rr-toolkit raises on purpose."""


class InvalidInputError(RRToolkitError, ValueError):
    """An argument has the wrong shape, a non-finite value, or is out of its valid range."""


def _plural(kind: str) -> str:
    """English plural of a kind of name: its head noun, before any ``of ...`` qualifier.

    ``"solver"`` → ``"solvers"``, ``"fallback policy"`` → ``"fallback policies"``,
    ``"key of robot"`` → ``"keys of robot"``, ``"setting of the dynamic plant"`` →
    ``"settings of the dynamic plant"``.
    """
    head, of, rest = kind.partition(" of ")
    if head.endswith("y") and head[-2:-1] not in ("a", "e", "i", "o", "u"):
        head = head[:-1] + "ies"
    elif head.endswith(("s", "x", "ch", "sh")):
        head += "es"
    else:
        head += "s"
    return head + of + rest


class UnknownNameError(InvalidInputError, LookupError):
    """A robot, frame, solver, scenario or setting name that does not exist.

    It is an :class:`InvalidInputError` too: a wrong name is a wrong input.
    """

    def __init__(self, kind: str, name: str, choices: Iterable[str], hint: str = "") -> None:
        self.kind = kind
        self.name = name
        self.choices = sorted(choices)
        listed = ", ".join(self.choices) if self.choices else "(none)"
        message = f"unknown {kind} {name!r}; valid {_plural(kind)} are: {listed}"
        if hint:
            message += f". {hint}"
        super().__init__(message)

    def __str__(self) -> str:  # LookupError would otherwise repr() the message
        return str(self.args[0])


class ModelFileError(RRToolkitError):
    """A robot description file is missing or cannot be parsed."""


class SolverUnavailableError(RRToolkitError):
    """A known solver whose backend package is not installed."""
