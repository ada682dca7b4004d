"""Settings passed through to a backend are typed and ranged by one shared rule (issue 23, 5).

:func:`rr_toolkit.qp.solver_settings.check_numeric_name` holds for every adapter: integers
within a signed 64-bit range (32-bit for the C ``int`` backends: DAQP, HiGHS, OSQP, Clarabel,
the qpsolvers backends), iteration caps integers >= 1, tolerances >= 0, time limits in
(0, 3600] s, floats finite.  A value outside is an ``InvalidInputError`` naming the setting
when the solver is built, never a numba ``TypingError``, an ``OverflowError`` or a pybind11
``TypeError`` later.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.qp.contract import BaseSolver
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.result import Status
from rr_toolkit.qp.solver_settings import INT32_MAX, check_numeric_name, setting_kind

MakeSolver = Callable[..., BaseSolver]

REFUSED: list[tuple[str, dict[str, Any], str]] = [
    # integers beyond what the backend's integer type holds
    ("exact", {"max_iter": 10**30}, "from 1 to 9223372036854775807"),
    ("exact", {"max_iter": 2**63}, "from 1 to 9223372036854775807"),
    ("rnn", {"mode": "converge", "max_steps": 10**30}, "max_steps"),
    ("daqp", {"iter_limit": 2**40}, "from 1 to 2147483647"),
    ("osqp", {"max_iter": 2**40}, "from 1 to 2147483647"),
    ("clarabel", {"max_iter": 2**40}, "from 1 to 2147483647"),
    ("highs", {"qp_iteration_limit": 2**40}, "from 1 to 2147483647"),
    ("piqp", {"max_iter": 10**30}, "max_iter"),
    ("proxsuite", {"max_iter": 10**30}, "max_iter"),
    ("qpsolvers:osqp", {"max_iter": 10**30}, "iteration cap"),
    ("qpsolvers:osqp", {"max_iter": 2**40}, "from 1 to 2147483647"),
    ("qpsolvers:proxqp", {"max_iter": 2**40}, "from 1 to 2147483647"),
    # iteration caps: integers >= 1
    ("piqp", {"max_iter": 10.0}, "iteration cap: an integer"),
    ("osqp", {"max_iter": True}, "must be a number"),
    ("proxsuite", {"max_iter": -5}, "from 1 to"),
    ("qpsolvers:daqp", {"iter_limit": 0}, "from 1 to"),
    # tolerances >= 0
    ("clarabel", {"tol_feas": -1e-8}, "tolerance"),
    ("piqp", {"eps_abs": -1e-9}, "tolerance"),
    ("daqp", {"primal_tol": -1.0}, "tolerance"),
    ("proxsuite", {"eps_abs": -1.0}, "tolerance"),
    ("qpsolvers:clarabel", {"tol_feas": -1.0}, "tolerance"),
    ("qpsolvers:piqp", {"eps_abs": float("nan")}, "finite"),
    # time limits: finite, > 0, and a bound (<= 3600 s)
    ("osqp", {"time_limit": 1e300}, "time limit"),
    ("osqp", {"time_limit": 0.0}, "time limit"),
    ("clarabel", {"time_limit": 0}, "time limit"),
    ("daqp", {"time_limit": -1.0}, "time limit"),
    ("highs", {"time_limit": float("inf")}, "time_limit"),
    ("proxsuite", {"time_limit": 7200.0}, "time limit"),
    ("qpsolvers:highs", {"time_limit": 1e9}, "time limit"),
    ("qpsolvers:osqp", {"time_limit": "0.2"}, "string"),
]


@pytest.mark.parametrize(
    ("name", "settings", "says"), REFUSED, ids=[f"{n}-{next(iter(s))}" for n, s, _ in REFUSED]
)
def test_an_out_of_range_setting_is_refused_when_the_solver_is_built(
    name: str, settings: dict[str, Any], says: str, make_solver: MakeSolver
) -> None:
    key = [k for k in settings if k != "mode"][0]
    with pytest.raises(InvalidInputError, match=key) as caught:
        make_solver(name, **settings)
    assert says in str(caught.value)
    assert name in str(caught.value)  # the message names the solver too


ACCEPTED: list[tuple[str, dict[str, Any]]] = [
    ("exact", {"max_iter": 2**31}),
    ("daqp", {"iter_limit": INT32_MAX}),
    ("osqp", {"time_limit": 3600.0, "max_iter": 4000}),
    ("clarabel", {"time_limit": 1}),  # an integer number of seconds
    ("piqp", {"eps_rel": 0.0}),  # a relative tolerance of 0 is the tiers' setting
    ("proxsuite", {"max_iter": 2**40}),  # ProxSuite's isize is 64-bit
]


@pytest.mark.parametrize(("name", "settings"), ACCEPTED)
def test_the_edges_of_the_ranges_are_accepted_and_solve(
    name: str, settings: dict[str, Any], make_solver: MakeSolver
) -> None:
    solver = make_solver(name, **settings)
    qp = VelocityQP(np.eye(3, 6), [0.1, 0.2, 0.3], -np.ones(6), np.ones(6))
    assert solver.solve(qp).status is Status.OPTIMAL


@pytest.mark.parametrize(
    ("key", "kind"),
    [
        ("max_iter", "iterations"),
        ("max_iter_in", "iterations"),
        ("iter_limit", "iterations"),
        ("qp_iteration_limit", "iterations"),
        ("max_steps", "iterations"),
        ("eps_abs", "tolerance"),
        ("tol_gap_rel", "tolerance"),
        ("primal_feasibility_tolerance", "tolerance"),
        ("time_limit", "time"),
        ("time_limit_secs", "time"),
        ("max_time", "time"),
        ("verbose", ""),
        ("rho", ""),
    ],
)
def test_a_setting_name_says_its_kind(key: str, kind: str) -> None:
    assert setting_kind(key) == kind


def test_the_shared_rule_by_type() -> None:
    check_numeric_name("s", "rho", 0.1)
    check_numeric_name("s", "rho", -3)  # no rule by name: any finite number or integer
    with pytest.raises(InvalidInputError, match="finite"):
        check_numeric_name("s", "rho", float("inf"))
    with pytest.raises(InvalidInputError, match="from -2147483648 to 2147483647"):
        check_numeric_name("s", "seed", 2**31, int_max=INT32_MAX)
    with pytest.raises(InvalidInputError, match="string"):
        check_numeric_name("s", "eps_abs", "1e-6")
