"""CVXOPT and ECOS through qpsolvers: their iteration caps, statuses and ECOS's empty matrix.

Neither takes a time limit: ``time_limit`` derives their iteration caps (``maxiters``,
``max_iters``) as for ``qpsolvers:proxqp``.  CVXOPT reports a stop at its cap only as
"unknown", ECOS in words ("Maximum number of iterations reached", "Close to optimal solution
found"); both must read as ``max_iter`` / ``inaccurate``, not ``error``.  ECOS crashes the
process on an equality matrix with no stored entry (a J of zeros), so the adapter stores its
zeros.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable

import numpy as np
import pytest
from rr_toolkit.solvers._backend import iteration_budget
from rr_toolkit.solvers._qpsolvers_table import (
    BACKENDS,
    CVXOPT_ITERATION_S,
    ECOS_ITERATION_S,
)

from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.qp.contract import BaseSolver
from rr_toolkit.qp.families import FamilyQP
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.result import Status
from rr_toolkit.qp.solver_settings import setting_kind

MakeSolver = Callable[..., BaseSolver]
#: qpsolvers name -> (its iteration-cap setting, its default, the bound of one iteration [s]).
CAPS = {
    "cvxopt": ("maxiters", 100, CVXOPT_ITERATION_S),
    "ecos": ("max_iters", 100, ECOS_ITERATION_S),
}


@pytest.mark.parametrize("backend", sorted(CAPS))
def test_the_caps_are_the_defaults_at_the_default_limit_and_shrink_with_it(backend: str) -> None:
    key, default, per_iteration = CAPS[backend]
    caps = BACKENDS[backend].caps
    assert caps is not None and BACKENDS[backend].max_iter == key
    assert caps(0.2, 6, 3) == {key: default}  # the 0.2 s default fits the backend's own cap
    assert caps(0.02, 6, 3) == {key: max(30, iteration_budget(0.02, 6, 3, per_iteration))}
    assert caps(0.02, 6, 3)[key] < default
    assert caps(1e-4, 6, 3) == {key: 30}  # the floor: the feasible family needs <= 17
    assert caps(0.2, 40, 6)[key] <= caps(0.2, 6, 3)[key]  # bigger QPs, dearer iterations


@pytest.mark.parametrize(
    ("name", "key", "raw"),
    [
        ("qpsolvers:cvxopt", "maxiters", "unknown"),
        ("qpsolvers:ecos", "max_iters", "Maximum number of iterations reached"),
    ],
)
def test_a_solve_stopped_by_its_cap_is_max_iter(
    name: str, key: str, raw: str, make_solver: MakeSolver, family: list[FamilyQP]
) -> None:
    """An explicit cap wins over the derived one; the stop at it is max_iter, not error."""
    solver = make_solver(name, **{key: 3}, time_limit=0.5)
    feasible = [item for item in family if item.feasible][:20]
    for item in feasible:
        result = solver.solve(item.qp)
        assert result.status is Status.MAX_ITER, (item.label, result.status, result.extras)
        assert result.iterations == 3
        assert result.extras["raw_status"] == raw


def test_cvxopt_giving_up_before_its_cap_is_still_an_error(make_solver: MakeSolver) -> None:
    """lb = ub off the task: CVXOPT stops 'unknown' after 9 iterations, far below 100."""
    J = np.array(
        [
            [0.3, -0.2, 0.1, 0.0, 0.05, 0.0],
            [0.1, 0.4, -0.1, 0.2, 0.0, 0.05],
            [0.0, 0.1, 0.3, -0.1, 0.2, 0.1],
        ]
    )
    qp = VelocityQP(J, [1.0, 0.0, 0.0], np.full(6, 0.5), np.full(6, 0.5))
    result = make_solver("qpsolvers:cvxopt").solve(qp)
    assert result.extras["raw_status"] == "unknown"
    assert 0 < result.iterations < 100
    assert result.status is Status.ERROR


def test_ecos_close_to_optimal_is_inaccurate(
    make_solver: MakeSolver, family: list[FamilyQP]
) -> None:
    """At 6 iterations ECOS ends part of the family 'Close to optimal solution found'."""
    solver = make_solver("qpsolvers:ecos", max_iters=6)
    statuses = {}
    for item in family:
        if item.feasible:
            result = solver.solve(item.qp)
            statuses[result.extras["raw_status"]] = result.status
    assert statuses["Close to optimal solution found"] is Status.INACCURATE
    assert statuses["Maximum number of iterations reached"] is Status.MAX_ITER


def test_ecos_on_a_zero_jacobian_answers_and_keeps_the_process_alive() -> None:
    """Without the stored zeros ECOS raised "Internal problem occurred in ECOS while setting up
    the problem" and, a few calls later, crashed the process (SIGSEGV or SIGABRT); hence a
    child process here, so that a crash fails this test instead of ending the session."""
    pytest.importorskip("ecos")
    code = (
        "import numpy as np\n"
        "from rr_toolkit.qp.problem import VelocityQP\n"
        "from rr_toolkit.qp.registry import get_solver\n"
        "solver = get_solver('qpsolvers:ecos')\n"
        "box = (-np.ones(6), np.ones(6))\n"
        "for _ in range(25):\n"
        "    off = solver.solve(VelocityQP(np.zeros((3, 6)), [1.0, 0.0, 0.0], *box))\n"
        "    on = solver.solve(VelocityQP(np.zeros((3, 6)), [0.0, 0.0, 0.0], *box))\n"
        "    assert off.status.value == 'infeasible', off.extras\n"
        "    assert on.status.value == 'optimal' and np.abs(on.u).max() < 1e-6, on.u\n"
        "print('alive')\n"
    )
    done = subprocess.run(
        [sys.executable, "-W", "ignore", "-c", code], capture_output=True, text=True, check=False
    )
    assert done.returncode == 0 and done.stdout.strip() == "alive", done.stderr[-2000:]


@pytest.mark.parametrize(
    ("name", "key"), [("qpsolvers:cvxopt", "maxiters"), ("qpsolvers:ecos", "max_iters")]
)
def test_a_numpy_integer_cap_is_taken_as_the_integer(
    name: str, key: str, make_solver: MakeSolver, family: list[FamilyQP]
) -> None:
    """CVXOPT itself refused ``maxiters=np.int64(3)`` ("must be a positive integer")."""
    item = next(item for item in family if item.feasible)
    result = make_solver(name, **{key: np.int64(3)}).solve(item.qp)
    assert result.status is Status.MAX_ITER and result.iterations == 3, result.extras


def test_cvxopt_maxiters_is_an_iteration_cap(make_solver: MakeSolver) -> None:
    assert setting_kind("maxiters") == "iterations"
    for bad in (0, -5, 2.5):
        with pytest.raises(InvalidInputError, match="maxiters"):
            make_solver("qpsolvers:cvxopt", maxiters=bad)
