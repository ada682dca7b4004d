"""Bounded time for every backend (issue 25, item 2; issue 23's ProxSuite and HiGHS cases).

Every solver, driven on infeasible and degenerate QPs, returns within its time limit: through
the backend's own limit where it has one (OSQP, DAQP, Clarabel, HiGHS and their qpsolvers
forms), through iteration caps derived from the limit where it has none (ProxSuite,
``qpsolvers:proxqp``, the RNN in converge use), through its own finite caps otherwise
(``exact``, quadprog, PIQP, the baselines: held to the default limit,
:data:`~rr_toolkit.solvers.osqp_.TIME_LIMIT_S`).  ``solve_time_s <= 1.2 × limit`` is this
file's one wall-clock assertion, which the issue asks for; the limit is 0.5 s, long against
these solves when they end properly (< 10 ms) and short against the 20-87 s they took before.

Each solver is warmed up on a benign QP of the same size first: a process's first call also
loads or compiles the toolkit's numba kernels (about 1-2 s once), which no time limit bounds.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from rr_toolkit.solvers._backend import iteration_budget, proxqp_caps
from rr_toolkit.solvers.osqp_ import TIME_LIMIT_S
from rr_toolkit.solvers.proxsuite_ import ProxSuiteSolver

from rr_toolkit.qp.contract import BaseSolver
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.registry import get_solver, known_solvers, solver_class
from rr_toolkit.qp.result import Status

MakeSolver = Callable[..., BaseSolver]
NAMES = [info.name for info in known_solvers()]
LIMIT_S = 0.5
#: The one timing tolerance: 20 % over the limit (the issue's "no call exceeds its time limit
#: by more than 20 %"), for a backend's last iteration after its clock said stop.
SLACK = 1.2

_J = np.array(
    [
        [0.3, -0.2, 0.1, 0.0, 0.05, 0.0],
        [0.1, 0.4, -0.1, 0.2, 0.0, 0.05],
        [0.0, 0.1, 0.3, -0.1, 0.2, 0.1],
    ]
)
#: ProxSuite ran 7.1 M iterations (20 s here; 35-87 s in the issue) on this lb = ub QP, whose
#: fixed u = 1.89 rad/s gives J u ≈ 3 m/s against b ≈ 0: infeasible.
_SLOW_J = np.array(
    [
        [-0.6615280218152191, 0.9350499881140221, 0.04905461382531166, 2.002392583645255,
         0.18851919251246557, -0.6331940901922267],
        [-0.37756350523280824, -1.0911461176191954, -1.277680166386608, 0.6304114907682319,
         0.5811658124128057, 1.294558819441117],
        [-0.7546057912599311, 1.689107452443673, -0.2873877078086663, 1.5744082788445868,
         -0.4327858471825968, -0.735483292342275],
    ]
)  # fmt: skip
_SLOW_B = [1.6100957671534466e-07, -5.8552882412333657e-07, -1.3412197140766691e-06]
_SLOW_U = np.full(6, 1.8905152552918199)

#: name -> (QP, has a solution).
QPS: dict[str, tuple[VelocityQP, bool]] = {
    "lb-equals-ub-slow": (VelocityQP(_SLOW_J, _SLOW_B, _SLOW_U, _SLOW_U), False),
    "lb-equals-ub": (VelocityQP(_J, [1.0, 0.0, 0.0], np.full(6, 0.5), np.full(6, 0.5)), False),
    "lb-equals-ub-zero": (VelocityQP(_J, [0.1, 0.0, 0.0], np.zeros(6), np.zeros(6)), False),
    "J-times-1e150": (VelocityQP(1e150 * _J, [1.0, 0.0, 0.0], -np.ones(6), np.ones(6)), True),
    "J-times-1e-150": (VelocityQP(1e-150 * _J, [1.0, 0.0, 0.0], -np.ones(6), np.ones(6)), False),
    "b-1e30": (VelocityQP(_J, [1e30, 0.0, 0.0], -np.ones(6), np.ones(6)), False),
    "zero-J": (VelocityQP(np.zeros((3, 6)), [1.0, 0.0, 0.0], -np.ones(6), np.ones(6)), False),
}
BENIGN = VelocityQP(_J, [0.01, 0.0, 0.0], -np.ones(6), np.ones(6))


def _time_limit_key(name: str) -> str | None:
    """The solver's time-limit setting (its own or one its iteration caps derive from)."""
    cls = solver_class(name)
    if "time_limit" in cls.defaults:
        return "time_limit"
    backend = getattr(cls, "backend", None)  # a qpsolvers:<backend> adapter
    if backend is None:
        return None
    if backend.time_limit:
        return str(backend.time_limit)  # time_limit, or SCS's time_limit_secs
    return "time_limit" if backend.caps is not None else None


def _limited(name: str, make_solver: MakeSolver) -> tuple[BaseSolver, float]:
    """The solver with the test's time limit where it takes one, and the limit it is held to."""
    settings: dict[str, object] = {"mode": "converge"} if name == "rnn" else {}
    key = _time_limit_key(name)
    if key is not None:
        return make_solver(name, **{key: LIMIT_S}, **settings), LIMIT_S
    return make_solver(name, **settings), TIME_LIMIT_S


@pytest.mark.parametrize("name", NAMES)
def test_every_solver_returns_within_its_time_limit(name: str, make_solver: MakeSolver) -> None:
    solver, limit = _limited(name, make_solver)
    solver.solve(BENIGN)  # loads/compiles the kernels (see the module docstring)
    slow = []
    for label, (qp, solvable) in QPS.items():
        solver.reset()  # a persistent backend starts each QP afresh, as after a failure
        result = solver.solve(qp)
        if result.solve_time_s > SLACK * limit:
            slow.append(f"{label}: {result.solve_time_s:.3f} s, {result.status}")
        assert result.u.shape == (qp.n,), (label, result.u.shape)
        if not solvable:
            assert result.status is not Status.OPTIMAL, (label, result.extras)
    assert not slow, f"{name} over {SLACK} x its {limit} s time limit: " + "; ".join(slow)


@pytest.mark.parametrize("name", ["proxsuite", "qpsolvers:proxqp"])
def test_proxqp_hits_its_derived_cap_not_millions_of_iterations(
    name: str, make_solver: MakeSolver
) -> None:
    qp = QPS["lb-equals-ub-slow"][0]
    result = make_solver(name, time_limit=LIMIT_S).solve(qp)
    assert result.status is Status.MAX_ITER
    assert 0 < result.iterations < 10_000  # 7 136 677 with ProxQP's own caps


def test_the_derived_caps_fit_the_budget() -> None:
    for limit in (0.01, 0.2, 0.5, 30.0):
        for n, m in ((6, 3), (7, 6), (30, 6), (100, 6)):
            outer, inner = proxqp_caps(limit, n, m)
            assert 1 <= outer <= 10_000 and 10 <= inner <= 1500
            # the worst case, every outer iteration using all its inner ones, fits the budget
            assert outer * (inner + 1) <= max(iteration_budget(limit, n, m), 11)
    assert proxqp_caps(0.2, 6, 3) == (99, 100)
    assert proxqp_caps(30.0, 6, 3) == (999, 1500)
    assert iteration_budget(0.2, 100, 6) < iteration_budget(0.2, 6, 3)


def test_an_explicit_cap_replaces_the_derived_one() -> None:
    pytest.importorskip("proxsuite")
    solver = get_solver("proxsuite", max_iter=50)
    assert isinstance(solver, ProxSuiteSolver)
    assert solver.caps(6, 3) == (50, proxqp_caps(TIME_LIMIT_S, 6, 3)[1])
    assert get_solver("proxsuite", max_iter_in=7).caps(6, 3) == (99, 7)  # type: ignore[attr-defined]


def test_the_rnn_stops_at_its_time_limit_in_converge_use() -> None:
    """2 M steps take well over a second; a 0.02 s limit stops the integration early."""
    rnn = get_solver("rnn", mode="converge", max_steps=2_000_000, time_limit=0.02)
    rnn.solve(BENIGN)
    result = rnn.solve(QPS["lb-equals-ub-slow"][0])
    assert result.status is Status.MAX_ITER
    assert result.extras["time_limit_reached"] is True
    assert 0 < result.iterations < 2_000_000
    track = get_solver("rnn").solve(QPS["lb-equals-ub-slow"][0])  # one horizon: no limit needed
    assert "time_limit_reached" not in track.extras


def test_highs_without_a_solution_vector_is_an_error_with_its_reason(
    make_solver: MakeSolver,
) -> None:
    """J × 1e150: HiGHS drops the "infinite" coefficients and returns u of shape (0,)."""
    result = make_solver("highs").solve(QPS["J-times-1e150"][0])
    assert result.status is Status.ERROR
    assert result.u.shape == (6,) and np.isnan(result.u).all()
    assert "HiGHS returned 0 values for n = 6" in result.extras["reason"]
