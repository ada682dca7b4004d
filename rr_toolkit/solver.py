"""The one solver interface: the :class:`Solver` protocol, a base class, and the registry.

Every solver — built-in or third-party — is registered in exactly one place: an entry point in
the group ``rr_toolkit.solvers`` whose value is a :class:`BaseSolver` subclass (built-ins are
listed in this project's ``pyproject.toml``).  Adapter modules import their backend lazily, so
a solver whose backend is missing is still *known* and is listed as unavailable with the pip
command that installs it.  An adapter that fails to import is a bug and raises; it never
vanishes from the list.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol, runtime_checkable

from .errors import RRToolkitError, SolverUnavailableError, UnknownNameError
from .problem import VelocityQP
from .result import SolveResult

__all__ = [
    "ENTRY_POINT_GROUP",
    "BaseSolver",
    "Solver",
    "SolverInfo",
    "available_solvers",
    "get_solver",
    "known_solvers",
    "solver_class",
]

ENTRY_POINT_GROUP = "rr_toolkit.solvers"


@runtime_checkable
class Solver(Protocol):
    """What the controller, the studies and the tests call.

    ``solve(qp, warm_start)`` returns a :class:`SolveResult`.  ``warm_start`` is a previous
    result whose ``u``/``lam`` seed the solve; with ``None`` a persistent solver warm-starts
    from its own previous call when its ``warm_start`` setting is on (the default) and starts
    cold otherwise.  ``reset()`` forgets all carried state (RNN state, backend objects,
    previous active sets).
    """

    name: str

    def solve(self, qp: VelocityQP, warm_start: SolveResult | None = None) -> SolveResult:
        """Solve ``qp``."""
        ...

    def reset(self) -> None:
        """Forget carried state."""
        ...


class BaseSolver:
    """Convenience base for adapters: settings with defaults, availability, description.

    Subclasses set ``defaults`` (every accepted setting and its default; unknown settings are
    rejected with the valid list), ``requires`` (import names of the backend), ``install``
    (the pip command) and ``description``.  ``passthrough = True`` forwards settings not in
    ``defaults`` to the backend unchanged (the backend validates them).
    """

    name: ClassVar[str] = ""
    description: ClassVar[str] = ""
    requires: ClassVar[tuple[str, ...]] = ()
    install: ClassVar[str] = ""
    defaults: ClassVar[Mapping[str, Any]] = {}
    passthrough: ClassVar[bool] = False
    #: True for a solver that is a dynamical system whose state *is* the command (the RNN in
    #: track use): the controller applies its u every period and never substitutes a fallback,
    #: and scenarios hand it their ε and control period.  Instances may override it.
    continuous: bool = False

    def __init__(self, **settings: Any) -> None:
        unknown = set(settings) - set(self.defaults)
        if unknown and not self.passthrough:
            raise UnknownNameError(
                f"setting of solver {self.name!r}", sorted(unknown)[0], self.defaults
            )
        self.settings: dict[str, Any] = {**self.defaults, **settings}

    @classmethod
    def missing_backend(cls) -> str | None:
        """Name of the first backend module that is not importable, or ``None``."""
        for module in cls.requires:
            if importlib.util.find_spec(module) is None:
                return module
        return None

    def settings_label(self) -> str:
        """Settings as a compact ``key=value;...`` string for CSV columns."""
        return ";".join(f"{k}={v}" for k, v in sorted(self.settings.items()))

    def reset(self) -> None:
        """Forget carried state (default: nothing carried)."""

    def solve(self, qp: VelocityQP, warm_start: SolveResult | None = None) -> SolveResult:
        """Solve ``qp`` (implemented by each adapter)."""
        raise NotImplementedError


@dataclass(frozen=True)
class SolverInfo:
    """One row of :func:`known_solvers`."""

    name: str
    available: bool
    description: str
    install: str
    missing: str | None
    entry_point: str


def _entry_points() -> dict[str, importlib.metadata.EntryPoint]:
    found: dict[str, importlib.metadata.EntryPoint] = {}
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        found.setdefault(ep.name, ep)
    return found


def solver_class(name: str) -> type[BaseSolver]:
    """The class registered as ``name`` (loading its entry point; errors propagate)."""
    points = _entry_points()
    if name not in points:
        available = [n for n in sorted(points) if _load(points[n]).missing_backend() is None]
        hint = "'rr-toolkit solvers' lists every known one with its install command"
        raise UnknownNameError("solver", name, available, hint=hint)
    return _load(points[name])


def _load(ep: importlib.metadata.EntryPoint) -> type[BaseSolver]:
    try:
        cls = ep.load()
    except Exception as exc:  # noqa: BLE001 - re-raised with the entry point named
        raise RRToolkitError(
            f"solver adapter {ep.name!r} ({ep.value}) is broken and cannot be imported: {exc!r}"
        ) from exc
    if not isinstance(cls, type) or not callable(getattr(cls, "solve", None)):
        raise RRToolkitError(f"entry point {ep.name!r} ({ep.value}) is not a solver class")
    return cls


def known_solvers() -> list[SolverInfo]:
    """Every registered solver, installed or not, sorted by name."""
    infos = []
    for name, ep in sorted(_entry_points().items()):
        cls = _load(ep)
        missing = cls.missing_backend() if hasattr(cls, "missing_backend") else None
        infos.append(
            SolverInfo(
                name=name,
                available=missing is None,
                description=getattr(cls, "description", ""),
                install=getattr(cls, "install", ""),
                missing=missing,
                entry_point=ep.value,
            )
        )
    return infos


def available_solvers() -> list[str]:
    """Names of the solvers whose backends are installed."""
    return [info.name for info in known_solvers() if info.available]


def get_solver(name: str, **settings: Any) -> BaseSolver:
    """A new solver instance by name, with ``settings`` applied.

    Raises:
        UnknownNameError: no solver of that name (lists the available ones).
        SolverUnavailableError: known, but its backend is not installed (gives the pip command).
    """
    cls = solver_class(name)
    missing = cls.missing_backend() if hasattr(cls, "missing_backend") else None
    if missing is not None:
        raise SolverUnavailableError(
            f"solver {name!r} needs the Python module {missing!r}, which is not installed; "
            f"install it with: {cls.install}"
        )
    solver = cls(**settings)
    solver.name = name  # type: ignore[misc]  # the registry name, e.g. "qpsolvers:daqp"
    return solver
