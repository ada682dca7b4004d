"""VelocityQP: validation at construction, and the self-checks at and off the optimum.

The self-checks (residuals, KKT, duality gap) are defined once on the problem; here they are
checked on random feasible QPs with u* from the ``exact`` solver: ~0 at u*, > 0 off it.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.registry import get_solver
from rr_toolkit.qp.result import Status

J0 = np.array([[1.0, 0.0, 0.5, 0.2], [0.0, 1.0, -0.3, 0.1], [0.2, 0.1, 1.0, 0.4]])
B0 = np.array([0.1, -0.2, 0.05])
LB0, UB0 = -np.ones(4), np.ones(4)


# --------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"J": np.ones(4)}, "J must be 2-D"),
        ({"J": np.zeros((0, 4)), "b": np.zeros(0)}, "J must be non-empty"),
        ({"b": np.ones(4)}, r"b \(one entry per row of J, m=3\) must have 3 entries, got 4"),
        ({"b": np.ones((3, 1))}, "b .* must be a 1-D vector"),
        ({"lb": -np.ones(3)}, r"lb \(one entry per column of J, n=4\) must have 4 entries"),
        ({"ub": np.ones(5)}, r"ub \(one entry per column of J, n=4\) must have 4 entries"),
        ({"J": np.where(np.eye(3, 4) > 0, np.nan, J0)}, "J has non-finite entries"),
        ({"J": np.where(np.eye(3, 4) > 0, np.inf, J0)}, "J has non-finite entries"),
        ({"b": np.array([0.1, np.nan, 0.0])}, r"b .* non-finite entries at indices \[1\]"),
        ({"b": np.array([0.1, np.inf, 0.0])}, r"b .* non-finite entries at indices \[1\]"),
        (
            {"lb": np.array([-1.0, np.nan, -1.0, -1.0])},
            r"lb .* non-finite entries at indices \[1\]",
        ),
        ({"lb": np.array([-1.0, 2.0, -1.0, -1.0])}, r"lb must be <= ub; violated at indices \[1\]"),
        ({"lb": np.array([-1.0, np.inf, -1.0, -1.0])}, "lb must be <= ub"),
        ({"ub": np.array([1.0, -np.inf, 1.0, 1.0])}, "lb must be <= ub"),
        ({"J": [["a", "b"]]}, "J must be a matrix of numbers"),
        ({"weights": np.array([1.0, -1.0, 1.0, 1.0])}, "diagonal weights must be > 0"),
        ({"weights": np.array([[1.0, 2.0], [2.0, 1.0]])}, r"weights must have shape \(4, 4\)"),
        ({"weights": np.diag([1.0, 1.0, 1.0, -1.0])}, "symmetric positive definite"),
    ],
)
def test_invalid_inputs_are_rejected_with_a_clear_message(kwargs: dict, message: str) -> None:
    args = {"J": J0, "b": B0, "lb": LB0, "ub": UB0, **kwargs}
    with pytest.raises(InvalidInputError, match=message):
        VelocityQP(args.pop("J"), args.pop("b"), args.pop("lb"), args.pop("ub"), **args)


def test_infinite_bounds_are_allowed() -> None:
    qp = VelocityQP(J0, B0, np.full(4, -np.inf), np.full(4, np.inf))
    assert qp.box_violation(np.full(4, 1e6)) == 0.0


# ----------------------------------------------------------------------- property tests
@st.composite
def feasible_qps(draw: st.DrawFn) -> VelocityQP:
    """Random feasible QPs: J (m=3, n=4..7) of full row rank, b = J u0 with u0 in Ω."""
    n = draw(st.integers(4, 7))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    J = rng.uniform(-1.0, 1.0, (3, n))
    singular_values = np.linalg.svd(J, compute_uv=False)
    if singular_values[-1] < 0.05 * singular_values[0]:
        J += 0.5 * np.eye(3, n)  # keep cond(J) moderate so 1e-9 checks are meaningful
    ub = rng.uniform(0.3, 2.0, n)
    lb = -rng.uniform(0.3, 2.0, n)
    scale = draw(st.floats(0.05, 1.0))  # small: box inactive; near 1: box active
    u0 = lb + (ub - lb) * rng.uniform(0.5 - scale / 2, 0.5 + scale / 2, n)
    return VelocityQP(J, J @ u0, lb, ub)


def _optimum(qp: VelocityQP) -> tuple[np.ndarray, np.ndarray]:
    result = get_solver("exact").solve(qp)
    assert result.status is Status.OPTIMAL
    assert result.lam is not None
    return result.u, result.lam


@settings(max_examples=60, deadline=None)
@given(feasible_qps())
def test_self_checks_vanish_at_the_optimum(qp: VelocityQP) -> None:
    u, lam = _optimum(qp)
    assert qp.equality_residual(u) <= 1e-9
    assert qp.box_violation(u) <= 1e-12
    assert qp.primal_residual(u) <= 1e-9
    assert qp.stationarity_residual(u, lam) <= 1e-9
    assert qp.kkt_residual(u, lam) <= 1e-9
    assert qp.dual_residual(u, lam) <= 1e-8
    scale = 1.0 + abs(qp.objective(u)) + float(np.abs(qp.b) @ np.abs(lam))
    assert qp.duality_gap(u, lam) <= 1e-8 * scale


@settings(max_examples=60, deadline=None)
@given(feasible_qps(), st.floats(1e-4, 0.5), st.integers(0, 6))
def test_self_checks_are_positive_off_the_optimum(qp: VelocityQP, step: float, index: int) -> None:
    u, lam = _optimum(qp)
    i = index % qp.n
    # Along a row of J: the equality breaks.
    off_equality = u + step * qp.J[0] / np.linalg.norm(qp.J[0])
    assert qp.equality_residual(off_equality) > 0.0
    assert qp.primal_residual(off_equality) > 0.0
    assert qp.kkt_residual(off_equality, lam) > 0.0
    # Past a bound: the box breaks.
    past_bound = u.copy()
    past_bound[i] = qp.ub[i] + step
    assert qp.box_violation(past_bound) == pytest.approx(step)
    assert qp.primal_residual(past_bound) > 0.0
    # Along the null space of J, staying in Ω: feasible, but not optimal (strict convexity).
    null = np.linalg.svd(qp.J)[2][-1]
    best = 0.0
    for direction in (null, -null):
        with np.errstate(divide="ignore", invalid="ignore"):
            room = np.where(
                direction > 0,
                (qp.ub - u) / direction,
                np.where(direction < 0, (qp.lb - u) / direction, np.inf),
            )
        if float(np.min(room)) > best:
            best, null = float(np.min(room)), direction
    t = min(step, 0.5 * best)
    if t > 1e-6:  # some room to move inside Ω along the null space
        moved = u + t * null
        assert qp.equality_residual(moved) <= 1e-9
        assert qp.box_violation(moved) == 0.0
        assert qp.objective(moved) > qp.objective(u)
