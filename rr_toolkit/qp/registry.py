"""The solver registry: every solver found by name through one entry-point group.

Every solver — built-in or third-party — is registered in exactly one place: an entry point in
the group ``rr_toolkit.solvers`` whose value is a :class:`~rr_toolkit.qp.contract.BaseSolver`
subclass (built-ins are listed in this project's ``pyproject.toml``).  Adapter modules import
their backend lazily, so a solver whose backend is missing is still *known* and is listed as
unavailable with the pip command that installs it.  An adapter that fails to import is a bug
and raises; it never vanishes from the list.  Loading an entry point checks the class against
the contract (:data:`~rr_toolkit.qp.contract.CONTRACT`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from rr_toolkit.core.errors import RRToolkitError, SolverUnavailableError, UnknownNameError
from rr_toolkit.core.registry import Registry
from rr_toolkit.qp.contract import CONTRACT, BaseSolver

__all__ = [
    "ENTRY_POINT_GROUP",
    "SolverInfo",
    "available_solvers",
    "get_solver",
    "known_solvers",
    "solver_class",
]

#: Entry-point group in which every solver, built-in or third-party, is registered: the value
#: is a :class:`~rr_toolkit.qp.contract.BaseSolver` subclass.
ENTRY_POINT_GROUP = "rr_toolkit.solvers"


@dataclass(frozen=True)
class SolverInfo:
    """One row of :func:`known_solvers`."""

    name: str
    available: bool
    description: str
    install: str
    missing: str | None
    entry_point: str


def _solver_class(name: str, value: str, cls: object) -> type[BaseSolver]:
    """What a solver entry point must hold: a BaseSolver subclass meeting the contract."""
    if not (isinstance(cls, type) and issubclass(cls, BaseSolver)):
        raise RRToolkitError(
            f"entry point {name!r} ({value}) is not a solver class: it must subclass "
            "rr_toolkit.BaseSolver (see docs/plugins.md)"
        )
    missing = [m for m in CONTRACT if not hasattr(cls, m)]
    if cls._solve is BaseSolver._solve:
        missing.append("_solve")
    if cls.solve is not BaseSolver.solve:
        raise RRToolkitError(
            f"solver {name!r} ({value}) overrides solve(); implement _solve() instead "
            "(BaseSolver.solve times the whole call and checks the answer for every solver)"
        )
    if missing:
        raise RRToolkitError(
            f"solver {name!r} ({value}) lacks {', '.join(missing)} of the solver contract"
        )
    return cls


#: The solvers by name (:class:`~rr_toolkit.core.registry.Registry` of the group above).
_SOLVERS: Registry[type[BaseSolver]] = Registry(
    ENTRY_POINT_GROUP, "solver", check=_solver_class, load_kind="solver adapter"
)


def solver_class(name: str) -> type[BaseSolver]:
    """The class registered as ``name`` (loading its entry point; errors propagate)."""
    if name not in _SOLVERS:
        available = [n for n in _SOLVERS.names() if _SOLVERS.get(n).missing_backend() is None]
        hint = "'rr-toolkit solvers' lists every known one with its install command"
        raise UnknownNameError("solver", name, available, hint=hint)
    return _SOLVERS.get(name)


def known_solvers() -> list[SolverInfo]:
    """Every registered solver, installed or not, sorted by name."""
    infos = []
    points = _SOLVERS.entry_points()
    for name in _SOLVERS.names():
        cls = _SOLVERS.get(name)
        missing = cls.missing_backend()
        infos.append(
            SolverInfo(
                name=name,
                available=missing is None,
                description=cls.description,
                install=cls.install,
                missing=missing,
                entry_point=points[name].value if name in points else cls.__qualname__,
            )
        )
    return infos


def available_solvers() -> list[str]:
    """Names of the solvers whose backends are installed."""
    return [info.name for info in known_solvers() if info.available]


def get_solver(name: str, **settings: Any) -> BaseSolver:
    """A new solver instance by name, with ``settings`` applied.

    Raises:
        UnknownNameError: no solver of that name (lists the available ones), or an unknown
            setting (lists the valid ones).
        InvalidInputError: a setting of the wrong type or out of its range.
        SolverUnavailableError: known, but its backend is not installed (gives the pip command).
    """
    cls = solver_class(name)
    missing = cls.missing_backend()
    if missing is not None:
        raise SolverUnavailableError(
            f"solver {name!r} needs the Python module {missing!r}, which is not installed; "
            f"install it with: {cls.install}"
        )
    solver = cls.__new__(cls)
    solver.name = name  # type: ignore[misc]  # the registry name, e.g. "qpsolvers:daqp"
    solver.__init__(**settings)  # type: ignore[misc]  # errors name the registry name
    return solver
