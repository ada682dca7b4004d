"""The solver contract, held for every registered solver (plugins included, via the registry).

* timing: ``0 < backend_time_s <= solve_time_s <= `` a ``perf_counter`` taken around ``solve()``
  by the test itself (the timing contract of ``SolveResult``);
* honesty: ``OPTIMAL`` only for answers that pass the QP's own checks;
* settings: a wrong name, type or range is an ``InvalidInputError`` raised when the solver is
  built, naming the setting; the tier settings each adapter declares are accepted by it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from rr_toolkit.core.errors import InvalidInputError, UnknownNameError
from rr_toolkit.qp.contract import CONTRACT, BaseSolver
from rr_toolkit.qp.families import FamilyQP
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.registry import known_solvers, solver_class
from rr_toolkit.qp.result import Status

NAMES = [info.name for info in known_solvers()]
MakeSolver = Callable[..., BaseSolver]


def _sample(family: list[FamilyQP]) -> list[FamilyQP]:
    """Five problems of each category and robot (feasible and infeasible alike)."""
    seen: dict[tuple[str, str], int] = {}
    out = []
    for item in family:
        key = (item.robot, item.category)
        if seen.get(key, 0) < 5:
            seen[key] = seen.get(key, 0) + 1
            out.append(item)
    return out


@pytest.mark.parametrize("name", NAMES)
def test_every_solver_class_has_every_member_of_the_contract(name: str) -> None:
    cls = solver_class(name)
    assert issubclass(cls, BaseSolver)
    for member in CONTRACT:
        assert hasattr(cls, member), member
    assert cls.solve is BaseSolver.solve, "solve() is BaseSolver's: adapters implement _solve()"


@pytest.mark.parametrize("name", NAMES)
def test_timing_contract(name: str, make_solver: MakeSolver, family: list[FamilyQP]) -> None:
    solver = make_solver(name)
    wrong = []
    for item in _sample(family):
        t0 = time.perf_counter()
        result = solver.solve(item.qp)
        outside = time.perf_counter() - t0
        if not 0.0 < result.backend_time_s <= result.solve_time_s <= outside:
            wrong.append(
                f"{item.label}: backend {result.backend_time_s:.3g} s, solve "
                f"{result.solve_time_s:.3g} s, around the call {outside:.3g} s"
            )
    assert not wrong, "\n".join(wrong[:5])


@pytest.mark.parametrize("name", NAMES)
def test_optimal_answers_pass_the_qp_checks(
    name: str, make_solver: MakeSolver, family: list[FamilyQP]
) -> None:
    solver = make_solver(name)
    for item in _sample(family):
        result = solver.solve(item.qp)
        if result.status is Status.OPTIMAL:
            tol = solver.acceptance_tolerance(item.qp)
            assert item.qp.equality_residual(result.u) <= tol, item.label
            assert item.qp.box_violation(result.u) <= tol * (1 + item.qp.bound_scale())


_J = np.array(
    [
        [0.3, -0.2, 0.1, 0.0, 0.05, 0.0],
        [0.1, 0.4, -0.1, 0.2, 0.0, 0.05],
        [0.0, 0.1, 0.3, -0.1, 0.2, 0.1],
    ]
)
#: QPs at the backends' edges (issue 11, kind 9) that have no solution: lb = ub off the task;
#: a tiny J; an astronomically large b.  Every solver must say so (or fail), none claim OPTIMAL.
NO_SOLUTION = {
    "lb-equals-ub": VelocityQP(_J, [1.0, 0.0, 0.0], np.full(6, 0.5), np.full(6, 0.5)),
    "J-times-1e-80": VelocityQP(1e-80 * _J, [1.0, 0.0, 0.0], -np.ones(6), np.ones(6)),
    "b-1e30": VelocityQP(_J, [1e30, 0.0, 0.0], -np.ones(6), np.ones(6)),
}
#: Solvable, but badly scaled: J × 1e80 (OSQP raises OSQPException on it), u* ≈ 1e-80.
BADLY_SCALED = VelocityQP(1e80 * _J, [1.0, 0.0, 0.0], -np.ones(6), np.ones(6))


@pytest.mark.parametrize("edge", sorted(NO_SOLUTION))
@pytest.mark.parametrize("name", NAMES)
def test_backends_at_their_edges_never_claim_optimal(
    name: str, edge: str, make_solver: MakeSolver
) -> None:
    result = make_solver(name).solve(NO_SOLUTION[edge])
    assert result.status is not Status.OPTIMAL, (result.status, result.extras)
    assert 0.0 < result.backend_time_s <= result.solve_time_s


@pytest.mark.parametrize("name", NAMES)
def test_a_badly_scaled_qp_gives_a_result_not_an_exception(
    name: str, make_solver: MakeSolver
) -> None:
    """Whatever the backend makes of it, the call returns; an OPTIMAL answer passes the checks."""
    result = make_solver(name).solve(BADLY_SCALED)
    if result.status is Status.OPTIMAL:
        eq, box = BADLY_SCALED.residuals(result.u)
        assert eq <= make_solver(name).acceptance_tolerance(BADLY_SCALED) and box <= 1e-6


UNSOLVABLE = VelocityQP(np.zeros((3, 6)), [1.0, 0.0, 0.0], -2 * np.ones(6), 2 * np.ones(6))
#: J has rank 1 along x only: b asks for motion along y, which no u produces.
RANK_ONE = VelocityQP(
    np.vstack([np.ones(6), np.zeros(6), np.zeros(6)]), [0.1, 0.2, 0.0], -np.ones(6), np.ones(6)
)


@pytest.mark.parametrize("qp", [UNSOLVABLE, RANK_ONE], ids=["zero-J", "rank-one-J"])
@pytest.mark.parametrize("name", NAMES)
def test_a_qp_without_solution_is_never_optimal(
    name: str, qp: VelocityQP, make_solver: MakeSolver
) -> None:
    result = make_solver(name).solve(qp)
    assert result.status is not Status.OPTIMAL, result.extras


@pytest.mark.parametrize("name", NAMES)
def test_tier_settings_are_accepted_by_the_solver(name: str, make_solver: MakeSolver) -> None:
    settings = solver_class(name).tolerance_settings(1e-6)
    if settings is None:
        pytest.skip(f"{name} has no tolerance setting (runs at its defaults)")
    solver = make_solver(name, **settings)
    assert all(solver.settings[k] == v for k, v in settings.items())


BAD_SETTINGS: list[tuple[str, dict[str, Any], str]] = [
    ("osqp", {"eps_abs": "abc"}, "eps_abs"),
    ("osqp", {"eps_abs": float("nan")}, "eps_abs"),
    ("osqp", {"eps_abs": -1.0}, "eps_abs"),
    ("osqp", {"max_iter": 0}, "max_iter"),
    ("osqp", {"polishing": "yes"}, "polishing"),
    ("osqp", {"eps_absolute": 1e-3}, "eps_absolute"),
    ("proxsuite", {"eps_abs": "abc"}, "eps_abs"),
    ("proxsuite", {"max_iter": 2.5}, "max_iter"),
    ("proxsuite", {"verbose": 1}, "verbose"),
    ("proxsuite", {"warm_start": "no"}, "warm_start"),
    ("qpsolvers:daqp", {"eps_abs": "abc"}, "eps_abs"),
    ("qpsolvers:daqp", {"primal_tol": float("inf")}, "primal_tol"),
    ("exact", {"tol": -1.0}, "tol"),
    ("exact", {"tol": 0.1}, "tol"),
    ("exact", {"max_iter": 0}, "max_iter"),
    ("exact", {"warm_start": 1}, "warm_start"),
    ("rnn", {"epsilon": "0.008"}, "epsilon"),
    ("rnn", {"epsilon": 0.0}, "epsilon"),
    ("rnn", {"max_steps": 1.5}, "max_steps"),
    ("rnn", {"integrator": "rk5"}, "rk5"),
    ("dls", {"damping": True}, "damping"),
    ("jmpi", {"damping": 0.1}, "damping"),
]


@pytest.mark.parametrize(("name", "settings", "named"), BAD_SETTINGS)
def test_bad_settings_are_refused_when_the_solver_is_built(
    name: str, settings: dict[str, Any], named: str, make_solver: MakeSolver
) -> None:
    with pytest.raises(InvalidInputError, match=named):
        make_solver(name, **settings)


def test_an_unknown_setting_lists_the_valid_ones(make_solver: MakeSolver) -> None:
    with pytest.raises(UnknownNameError) as caught:
        make_solver("exact", tolerance=1e-9)
    for valid in ("warm_start", "tol", "max_iter"):
        assert valid in str(caught.value)


def test_a_backend_exception_is_status_error(make_solver: MakeSolver) -> None:
    """OSQP raises OSQPException on a J scaled by 1e80; the adapter reports status error."""
    result = make_solver("osqp").solve(BADLY_SCALED)
    assert result.status is Status.ERROR
    assert "exception" in result.extras


def test_the_answer_check_uses_an_overridden_acceptance_tolerance() -> None:
    """The check reads ‖b‖∞ from its own compiled pass only while the tolerance is the base
    formula; a subclass's or an instance's own ``acceptance_tolerance`` is always called."""
    from rr_toolkit.solvers.exact import ExactSolver

    class Strict(ExactSolver):
        def acceptance_tolerance(self, qp: VelocityQP) -> float:
            return -1.0  # no answer can pass

    qp = VelocityQP(np.eye(3, 6), [0.1, 0.2, 0.3], -np.ones(6), np.ones(6))
    assert ExactSolver().solve(qp).status is Status.OPTIMAL
    assert ExactSolver._relative_tolerance and not Strict._relative_tolerance
    strict = Strict().solve(qp)
    assert strict.status is Status.ERROR and "acceptance tolerance" in strict.extras["check_failed"]
    instance = ExactSolver()
    instance.acceptance_tolerance = lambda qp: -1.0
    assert instance.solve(qp).status is Status.ERROR
    base = ExactSolver()
    result = base.solve(qp)
    tol = base.check_tolerance * (1.0 + 0.3)
    assert result.residuals is not None and result.residuals[0] <= tol
