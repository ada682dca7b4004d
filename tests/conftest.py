"""Session fixtures shared by the solver tests: the seeded QP family and its exact optima u*."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from tolerances import CORRECTNESS_TIME_LIMIT_S

from rr_toolkit.qp.contract import BaseSolver
from rr_toolkit.qp.families import FamilyQP, qp_family
from rr_toolkit.qp.registry import get_solver, known_solvers, solver_class
from rr_toolkit.qp.result import Status


@pytest.fixture(scope="session")
def family() -> list[FamilyQP]:
    """The default family: 2 robots × 4 categories × 30 = 240 QPs (seed 0)."""
    return qp_family()


@pytest.fixture(scope="session")
def u_star(family: list[FamilyQP]) -> dict[str, np.ndarray]:
    """u* per feasible problem label, from the ``exact`` solver (which must say OPTIMAL)."""
    exact = get_solver("exact")
    out: dict[str, np.ndarray] = {}
    for item in family:
        if not item.feasible:
            continue
        result = exact.solve(item.qp)
        assert result.status is Status.OPTIMAL, f"exact failed on {item.label}: {result.status}"
        out[item.label] = result.u.copy()
    return out


def _solver_or_skip(name: str, **settings: Any) -> BaseSolver:
    info = {i.name: i for i in known_solvers()}[name]
    if not info.available:
        pytest.skip(f"{name}: Python module {info.missing!r} not installed ({info.install})")
    if "time_limit" in getattr(solver_class(name), "defaults", {}):
        settings.setdefault("time_limit", CORRECTNESS_TIME_LIMIT_S)
    return get_solver(name, **settings)


@pytest.fixture
def make_solver() -> Callable[..., BaseSolver]:
    """``make_solver(name, **settings)``: the solver, or ``pytest.skip`` with its install hint."""
    return _solver_or_skip
