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


class UnknownNameError(InvalidInputError, LookupError):
    """A robot, frame, solver, scenario or setting name that does not exist.

    It is an :class:`InvalidInputError` too: a wrong name is a wrong input.
    """

    def __init__(self, kind: str, name: str, choices: Iterable[str], hint: str = "") -> None:
        self.kind = kind
        self.name = name
        self.choices = sorted(choices)
        listed = ", ".join(self.choices) if self.choices else "(none)"
        message = f"unknown {kind} {name!r}; valid {kind}s are: {listed}"
        if hint:
            message += f". {hint}"
        super().__init__(message)

    def __str__(self) -> str:  # LookupError would otherwise repr() the message
        return str(self.args[0])


class ModelFileError(RRToolkitError):
    """A robot description file is missing or cannot be parsed."""


class SolverUnavailableError(RRToolkitError):
    """A known solver whose backend package is not installed."""
