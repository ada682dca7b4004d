"""Compiled kernels against their NumPy references.

The kernels: rr_toolkit/core/compiled.py and rr_toolkit/qp/boxqp.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from rr_toolkit.core.compiled import residuals, residuals_reference
from rr_toolkit.qp.boxqp import box_qp
from rr_toolkit.qp.families import FamilyQP
from rr_toolkit.qp.kernels import (
    LS_REGULARISATION,
    regularised_box_least_squares,
    regularised_box_least_squares_reference,
)


def test_residuals_equal_the_reference(family: list[FamilyQP]) -> None:
    """The same sums in the same order: equal to round-off (1e-12 relative)."""
    rng = np.random.default_rng(0)
    for item in family:
        qp = item.qp
        u = rng.uniform(-1.5, 1.5, qp.n) * qp.ub
        got = residuals(qp.J, u, qp.b, qp.lb, qp.ub)
        want = residuals_reference(qp.J, u, qp.b, qp.lb, qp.ub)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)
    nan = residuals(qp.J, np.full(qp.n, np.nan), qp.b, qp.lb, qp.ub)
    assert np.isnan(nan[0]) and np.isnan(nan[1])


def _objective(J: np.ndarray, b: np.ndarray, u: np.ndarray, delta: float) -> float:
    return 0.5 * float(np.sum((J @ u - b) ** 2) + delta * u @ u)


@pytest.mark.parametrize("scale", [1.0, 3.0], ids=["as-is", "b-scaled-out-of-reach"])
def test_compiled_box_least_squares_matches_the_reference(
    family: list[FamilyQP], scale: float
) -> None:
    """Same strictly convex QP: same optimal objective; the points agree up to its conditioning.

    The Hessian JᵀJ + δI has condition ~‖J‖²/δ = 1e8, so two exact methods may differ in x by
    round-off × 1e8 along the weakly curved directions while the objective agrees to ~1e-15
    relative; the test holds the objective to 1e-12 relative and x to 1e-6 rad/s.
    """
    for item in family:
        qp = item.qp
        b = scale * qp.b
        got = regularised_box_least_squares(qp.J, b, qp.lb, qp.ub)
        want = regularised_box_least_squares_reference(qp.J, b, qp.lb, qp.ub)
        assert got is not None, item.label
        assert qp.box_violation(got) == 0.0
        if want is None:  # the NumPy reference gave up: the compiled one must still be optimal
            continue
        delta = LS_REGULARISATION * float(np.sum(qp.J * qp.J)) / qp.m
        f_got, f_want = _objective(qp.J, b, got, delta), _objective(qp.J, b, want, delta)
        assert f_got <= f_want + 1e-12 * max(1.0, f_want), item.label
        assert np.max(np.abs(got - want)) <= 1e-6, item.label


def test_box_qp_finds_the_vertex_and_the_interior_optimum() -> None:
    H = np.array([[2.0, 0.5], [0.5, 1.0]])
    lb, ub = np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    x, residual, _ = box_qp(H, np.array([-10.0, -10.0]), lb, ub)
    np.testing.assert_allclose(x, [1.0, 1.0])  # pulled far outside: the corner
    inner, _, _ = box_qp(H, np.array([-0.1, 0.2]), lb, ub)
    np.testing.assert_allclose(inner, np.linalg.solve(H, [0.1, -0.2]), atol=1e-14)
    assert residual == 0.0
    bad, residual, _ = box_qp(-H, np.zeros(2), lb, ub)
    assert np.isnan(bad).all() and residual == np.inf


def test_box_qp_keeps_fixed_variables_fixed() -> None:
    """lb = ub: the variable is fixed; the iteration must not cycle releasing it (it did)."""
    H = np.array([[2.0, 0.5, 0.0], [0.5, 1.0, 0.2], [0.0, 0.2, 1.5]])
    lb = np.array([0.5, -1.0, 0.5])
    ub = np.array([0.5, 1.0, 0.5])
    x, residual, iterations = box_qp(H, np.array([1.0, -0.3, 2.0]), lb, ub)
    assert x[0] == 0.5 and x[2] == 0.5
    free = (0.3 - 0.5 * 0.5 - 0.2 * 0.5) / 1.0  # ∂/∂x₁: 0.5·x₀ + x₁ + 0.2·x₂ − 0.3 = 0
    assert x[1] == pytest.approx(free, abs=1e-14)
    assert residual <= 1e-14 and iterations < 10
