"""The cuts of the adapters' own per-call cost keep the solver contract (issue 25, item 4).

* ``trusted_results`` skips :func:`~rr_toolkit.qp.result.malformed` only for the toolkit's own
  adapters that declare it: it is not inherited and a plugin cannot claim it; a trusted
  adapter's u is still checked, and a wrong "optimal" is still demoted;
* the fused answer check computes the residuals and the acceptance tolerance of
  :meth:`~rr_toolkit.BaseSolver.acceptance_terms` in one compiled pass, equal to their
  references;
* DAQP's writable J buffer (:func:`~rr_toolkit.solvers._direct.copy_and_stack`) equals its
  NumPy reference and leaves the answers unchanged.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from rr_toolkit.solvers.daqp_ import DAQPSolver
from rr_toolkit.solvers.exact import ExactSolver

from rr_toolkit import BaseSolver, VelocityQP, get_solver
from rr_toolkit.core.compiled import residuals_reference
from rr_toolkit.qp.contract import SOLVER_ERROR
from rr_toolkit.qp.registry import solver_class
from rr_toolkit.qp.result import SolveResult, Status

#: The toolkit's direct and persistent adapters that declare ``trusted_results``.
TRUSTED = ("daqp", "quadprog", "piqp", "clarabel", "highs", "osqp", "proxsuite")

RNG = np.random.default_rng(25)
QP = VelocityQP(RNG.uniform(-1.0, 1.0, (3, 7)), RNG.uniform(-0.2, 0.2, 3), -np.ones(7), np.ones(7))


def _installed(name: str) -> Any:
    cls = solver_class(name)
    missing = cls.missing_backend()
    if missing is not None:
        pytest.skip(f"{name}: Python module {missing!r} not installed ({cls.install})")
    return cls


@pytest.mark.parametrize("name", TRUSTED)
def test_the_built_in_adapters_are_trusted(name: str) -> None:
    assert solver_class(name)._trusted


@pytest.mark.parametrize("name", ["exact", "jmpi", "dls", "rnn", "qpsolvers:daqp"])
def test_solvers_that_do_not_declare_it_are_checked_in_full(name: str) -> None:
    assert not solver_class(name)._trusted


def test_trust_is_not_inherited_and_cannot_be_claimed_by_a_plugin() -> None:
    class Subclass(DAQPSolver):
        pass

    class Claims(ExactSolver):
        trusted_results = True  # a plugin's module is not under rr_toolkit.solvers

    assert DAQPSolver._trusted and not Subclass._trusted and not Claims._trusted


def test_a_subclass_of_a_trusted_adapter_gets_the_full_check() -> None:
    """A wrong lam shape (m + 1) passes the u check but not :func:`malformed`."""
    _installed("daqp")

    class BadLam(DAQPSolver):
        def _solve(self, qp: VelocityQP, warm_start: SolveResult | None) -> SolveResult:
            result = super()._solve(qp, warm_start)
            result.lam = np.zeros(qp.m + 1)
            return result

    result = BadLam().solve(QP)
    assert result.status is Status.ERROR
    assert "lam has shape (4,)" in result.extras[SOLVER_ERROR]


def test_a_trusted_adapter_s_u_is_still_checked() -> None:
    _installed("daqp")
    solver = get_solver("daqp")
    solver._solve = lambda qp, warm_start: SolveResult(np.zeros(qp.n + 1), None, Status.OPTIMAL)  # type: ignore[method-assign]
    result = solver.solve(QP)
    assert result.status is Status.ERROR
    assert "shape (8,)" in result.extras[SOLVER_ERROR]
    assert np.isnan(result.u).all() and result.u.shape == (7,)


def test_a_trusted_adapter_s_wrong_optimal_is_demoted() -> None:
    """u = 0 leaves J u − b = −b: an equality residual far above the tolerance."""
    _installed("daqp")
    solver = get_solver("daqp")
    solver._solve = lambda qp, warm_start: SolveResult(np.zeros(qp.n), None, Status.OPTIMAL)  # type: ignore[method-assign]
    result = solver.solve(QP)
    assert result.status is Status.ERROR
    assert "equality residual" in result.extras["check_failed"]
    assert result.residuals is not None
    assert result.residuals[0] == pytest.approx(np.abs(QP.b).max(), rel=1e-12)


@pytest.mark.parametrize("name", [*TRUSTED, "exact"])
def test_the_fused_check_equals_its_references(name: str) -> None:
    """Residuals as :func:`residuals_reference`, tolerance as ``acceptance_tolerance``.

    Tolerances: the compiled loop sums J u − b in another order than NumPy's matmul (a few
    ulps of ‖J u‖ ≈ 1: 1e-15); the tolerance is the same three floating-point operations.
    """
    _installed(name)
    solver = get_solver(name)
    result = solver.solve(QP)
    assert result.status is Status.OPTIMAL
    a, r, floor = solver.acceptance_terms()
    eq, box, tol = BaseSolver._answer_check(QP.J, result.u, QP.b, QP.lb, QP.ub, a, r, floor)
    ref_eq, ref_box = residuals_reference(QP.J, result.u, QP.b, QP.lb, QP.ub)
    assert eq == pytest.approx(ref_eq, abs=1e-15) and box == pytest.approx(ref_box, abs=1e-15)
    assert tol == pytest.approx(solver.acceptance_tolerance(QP), rel=1e-15)
    assert result.residuals == (eq, box)


def test_the_fused_check_propagates_nan() -> None:
    u = np.full(7, np.nan)
    eq, box, _ = BaseSolver._answer_check(QP.J, u, QP.b, QP.lb, QP.ub, 1e-6, 1e-6, 0.0)
    assert np.isnan(eq) and np.isnan(box)
    solver = ExactSolver()
    solver._solve = lambda qp, warm_start: SolveResult(u.copy(), None, Status.OPTIMAL)
    result = solver.solve(QP)
    assert result.status is Status.ERROR and result.extras["check_failed"] == "u is not finite"


def test_copy_and_stack_equals_its_reference() -> None:
    from rr_toolkit.solvers._direct import copy_and_stack

    J, b = QP.J, QP.b
    ub = np.array([1.0, np.inf, 0.5, 2.0, 1.0, 1.0, 3.0])
    lb = -ub
    J_out, upper, lower = np.empty((3, 7)), np.empty(10), np.empty(10)
    assert not copy_and_stack(J, J_out, ub, lb, upper, b, lower)
    assert np.array_equal(J_out, J)
    assert np.array_equal(upper, np.concatenate([ub, b]))
    assert np.array_equal(lower, np.concatenate([lb, b]))
    assert copy_and_stack(J, J_out, QP.ub, QP.lb, upper, b, lower)


def test_daqp_on_its_writable_buffer_matches_exact() -> None:
    """The J buffer is rewritten every call: answers to successive QPs stay right.

    Tolerance: DAQP's primal_tol is 1e-6; ``exact`` solves the KKT system to round-off.
    """
    _installed("daqp")
    daqp, exact = get_solver("daqp"), get_solver("exact")
    for k in range(5):
        qp = VelocityQP(
            RNG.uniform(-1.0, 1.0, (3, 7)), RNG.uniform(-0.3, 0.3, 3), -np.ones(7), np.ones(7)
        )
        assert not qp.J.flags.writeable
        got, want = daqp.solve(qp), exact.solve(qp)
        assert got.status is Status.OPTIMAL and want.status is Status.OPTIMAL, k
        np.testing.assert_allclose(got.u, want.u, atol=1e-6)


def test_osqp_fill_equals_its_reference() -> None:
    _installed("osqp")
    from rr_toolkit.solvers.osqp_ import _fill_update, _Slot

    slot = _Slot(None, True, QP.m, QP.n)
    _fill_update(QP, slot)
    assert np.array_equal(slot.lower, np.concatenate([QP.b, QP.lb]))
    assert np.array_equal(slot.upper, np.concatenate([QP.b, QP.ub]))
    assert np.array_equal(slot.a_data[:, : QP.m], QP.J.T)
    assert np.array_equal(slot.a_data[:, QP.m], np.ones(QP.n))  # the identity's entries kept
    assert np.shares_memory(slot.a_flat, slot.a_data) and slot.a_flat.shape == (QP.n * 4,)


@pytest.mark.parametrize("name", ["osqp", "proxsuite"])
def test_persistent_adapters_still_match_exact_with_and_without_a_seed(name: str) -> None:
    """Successive QPs on one object, then one with an explicit warm_start result.

    Tolerance: 10 × the adapters' eps_abs at the 1e-6 tier (OSQP/ProxQP stop there).
    """
    _installed(name)
    solver = get_solver(name, **(solver_class(name).tolerance_settings(1e-6) or {}))
    exact = get_solver("exact")
    previous = None
    for k in range(4):
        qp = VelocityQP(
            RNG.uniform(-1.0, 1.0, (3, 7)), RNG.uniform(-0.3, 0.3, 3), -np.ones(7), np.ones(7)
        )
        want = exact.solve(qp)
        got = solver.solve(qp, warm_start=previous if k == 3 else None)
        assert got.status is Status.OPTIMAL, (k, got.extras)
        np.testing.assert_allclose(got.u, want.u, atol=1e-5)
        previous = want
