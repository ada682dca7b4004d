"""The ``exact`` solver: optimality, agreement with quadprog, infeasibility certificates, warm
starts across sizes, weights, rank-deficient J, and the box least-squares fallback."""

from __future__ import annotations

import numpy as np
import pytest
from rr_toolkit.solvers.exact import ExactSolver, box_least_squares, infeasibility_margin
from tolerances import EXACT_VS_QUADPROG_NEAR_SINGULAR, EXACT_VS_QUADPROG_WELL

from rr_toolkit.core.errors import UnknownNameError
from rr_toolkit.qp.families import FamilyQP
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.result import Status


def _quadprog_u(qp: VelocityQP) -> np.ndarray:
    quadprog = pytest.importorskip(
        "quadprog", reason="quadprog not installed: pip install quadprog"
    )
    n = qp.n
    C = np.hstack([qp.J.T, np.eye(n), -np.eye(n)])
    rhs = np.concatenate([qp.b, qp.lb, -qp.ub])
    return quadprog.solve_qp(qp.P.copy(), np.zeros(n), C, rhs, qp.m)[0]


def _support(qp: VelocityQP, d: np.ndarray) -> float:
    """max_{u∈Ω} dᵀJu computed independently of the solver module (finite boxes)."""
    c = qp.J.T @ d
    return float(np.sum(np.maximum(c * qp.lb, c * qp.ub)))


def test_feasible_family_is_optimal_kkt_exact_and_matches_quadprog(family: list[FamilyQP]) -> None:
    solver = ExactSolver(warm_start=False)
    failures = []
    for item in family:
        if not item.feasible:
            continue
        qp = item.qp
        result = solver.solve(qp)
        if result.status is not Status.OPTIMAL:
            failures.append(f"{item.label}: {result.status}")
            continue
        kkt = qp.kkt_residual(result.u, result.lam)
        bound = (
            EXACT_VS_QUADPROG_NEAR_SINGULAR
            if item.category == "near_singular"
            else EXACT_VS_QUADPROG_WELL
        )
        dist = float(np.max(np.abs(result.u - _quadprog_u(qp))))
        if kkt > 1e-10 or dist > bound or qp.box_violation(result.u) > 0.0:
            failures.append(f"{item.label}: kkt={kkt:.1e} dist={dist:.1e}")
    assert not failures, failures


def test_infeasible_family_is_infeasible_with_a_verified_certificate(
    family: list[FamilyQP],
) -> None:
    solver = ExactSolver()
    for item in family:
        if item.feasible:
            continue
        result = solver.solve(item.qp)
        assert result.status is Status.INFEASIBLE, item.label
        assert np.all(np.isnan(result.u)), "an infeasible solve returns NaN u (documented)"
        d = result.extras["certificate"]
        margin = float(d @ item.qp.b) - _support(item.qp, d)
        assert margin > 0.0, item.label
        assert margin == pytest.approx(result.extras["certificate_margin"], rel=1e-9, abs=1e-12)


def test_warm_start_across_robots_and_sizes_gives_the_cold_answers(
    family: list[FamilyQP],
) -> None:
    by = {
        (f.robot, f.category): [g for g in family if (g.robot, g.category) == (f.robot, f.category)]
        for f in family
    }
    sequence = []
    for k in range(5):
        sequence += [
            by["jaco2", "box_active"][k],
            by["panda", "box_active"][k],
            by["panda", "infeasible"][k],
            by["jaco2", "near_singular"][k],
            by["jaco2", "infeasible"][k],
        ]
    warm = ExactSolver()
    for item in sequence:
        got = warm.solve(item.qp)
        cold = ExactSolver(warm_start=False).solve(item.qp)
        assert got.status is cold.status, item.label
        if cold.ok:
            np.testing.assert_allclose(got.u, cold.u, rtol=0, atol=1e-12, err_msg=item.label)


def test_warm_pattern_is_used_and_reset_forgets_it(family: list[FamilyQP]) -> None:
    cold = ExactSolver(warm_start=False)
    # a box-active QP where the cold start needs more than one Newton step
    item = next(f for f in family if f.category == "box_active" and cold.solve(f.qp).iterations > 1)
    solver = ExactSolver()
    first = solver.solve(item.qp)
    again = solver.solve(item.qp)
    assert again.iterations == 1 < first.iterations
    solver.reset()
    assert solver.solve(item.qp).iterations == first.iterations
    # a SolveResult passed as warm_start seeds the pattern too
    assert ExactSolver(warm_start=False).solve(item.qp, warm_start=first).iterations == 1


@pytest.mark.parametrize("m", [1, 2, 4, 6])
def test_other_task_sizes_match_quadprog(m: int) -> None:
    rng = np.random.default_rng(m)
    solver = ExactSolver()
    for _ in range(20):
        n = 7
        J = rng.normal(size=(m, n))
        u0 = rng.uniform(-1, 1, n) * 0.95
        qp = VelocityQP(J, J @ u0, -np.ones(n), np.ones(n))
        result = solver.solve(qp)
        assert result.status is Status.OPTIMAL
        assert qp.kkt_residual(result.u, result.lam) <= 1e-10
        np.testing.assert_allclose(result.u, _quadprog_u(qp), atol=1e-9)


@pytest.mark.parametrize("kind", ["diagonal", "spd"])
def test_weighted_problems_match_quadprog(family: list[FamilyQP], kind: str) -> None:
    rng = np.random.default_rng(7)
    solver = ExactSolver()
    for item in [f for f in family if f.category in ("box_inactive", "box_active")][::4]:
        n = item.qp.n
        if kind == "diagonal":
            weights: np.ndarray = np.asarray(rng.uniform(0.2, 5.0, n))
        else:
            A = rng.normal(size=(n, n))
            weights = A @ A.T + 0.5 * np.eye(n)
        qp = VelocityQP(item.qp.J, item.qp.b, item.qp.lb, item.qp.ub, weights=weights)
        result = solver.solve(qp)
        assert result.status is Status.OPTIMAL, item.label
        assert qp.kkt_residual(result.u, result.lam) <= 1e-10, item.label
        np.testing.assert_allclose(result.u, _quadprog_u(qp), atol=1e-8, err_msg=item.label)


def test_rank_deficient_jacobian(family: list[FamilyQP]) -> None:
    item = next(f for f in family if f.robot == "jaco2" and f.category == "box_active")
    J2, b2 = item.qp.J[:2], item.qp.b[:2]
    reduced = VelocityQP(J2, b2, item.qp.lb, item.qp.ub)  # m = 2: the vectorised path
    duplicated = VelocityQP(np.vstack([J2, J2[0]]), np.append(b2, b2[0]), item.qp.lb, item.qp.ub)
    solver = ExactSolver()
    ref = solver.solve(reduced)
    got = solver.solve(duplicated)  # rank 2 with m = 3: the robust path
    assert ref.ok and got.ok
    assert duplicated.kkt_residual(got.u, got.lam) <= 1e-10
    np.testing.assert_allclose(got.u, ref.u, atol=1e-10)
    inconsistent = VelocityQP(duplicated.J, np.append(b2, b2[0] + 0.1), item.qp.lb, item.qp.ub)
    bad = solver.solve(inconsistent)
    assert bad.status is Status.INFEASIBLE
    assert infeasibility_margin(inconsistent, bad.extras["certificate"]) > 0.0


def _projected_gradient_ls(qp: VelocityQP, iterations: int = 20000) -> np.ndarray:
    """An independent, slow method: projected gradient on ½‖Ju − b‖² over the box."""
    step = 1.0 / np.linalg.norm(qp.J, 2) ** 2
    u = np.zeros(qp.n)
    for _ in range(iterations):
        u = np.clip(u - step * (qp.J.T @ (qp.J @ u - qp.b)), qp.lb, qp.ub)
    return u


def test_box_least_squares_on_infeasible_problems(family: list[FamilyQP]) -> None:
    for item in [f for f in family if not f.feasible][::6]:
        qp = item.qp
        u = box_least_squares(qp)
        assert qp.box_violation(u) == 0.0
        # first-order optimality of min ½‖Ju − b‖² over Ω, checked here from scratch
        g = qp.J.T @ (qp.J @ u - qp.b)
        at_lb, at_ub = u <= qp.lb, u >= qp.ub
        free = ~(at_lb | at_ub)
        scale = 1e-9 * (1 + np.abs(g).max())
        assert np.all(np.abs(g[free]) <= scale) and np.all(g[at_lb] >= -scale)
        assert np.all(g[at_ub] <= scale), item.label
        # and against an independent method
        ref = _projected_gradient_ls(qp)
        value = float(np.sum((qp.J @ u - qp.b) ** 2))
        assert value <= float(np.sum((qp.J @ ref - qp.b) ** 2)) * (1 + 1e-9) + 1e-14, item.label


def test_box_least_squares_puts_active_variables_exactly_on_their_bounds(
    family: list[FamilyQP],
) -> None:
    """An active-set answer has no entry a few ulp off a bound: it is on it or clearly off it.

    Checked on every QP of the family (infeasible and feasible): no entry lies strictly
    between a bound and 1e-12·max(1, |bound|) from it (the method's round-off band).  Before
    the answer was put onto its bounds, three infeasible QPs ended 4e-16 to 6e-15 off lb
    with the gradient saying the bound was active (the result of the free columns' solve).
    """
    for item in family:
        qp = item.qp
        u = box_least_squares(qp)
        for bound in (qp.lb, qp.ub):
            gap = np.abs(u - bound)
            band = 1e-12 * np.maximum(1.0, np.abs(bound))
            assert not np.any((gap > 0.0) & (gap <= band)), (item.label, gap[gap <= band])


def test_box_least_squares_is_the_optimum_when_feasible(family: list[FamilyQP]) -> None:
    solver = ExactSolver()
    for item in [f for f in family if f.feasible][::5]:
        np.testing.assert_allclose(
            box_least_squares(item.qp), solver.solve(item.qp).u, atol=1e-9, err_msg=item.label
        )


@pytest.mark.parametrize(
    ("weights", "expected"),
    [(None, [1.0, 0.25, 0.25]), ([1.0, 1.0, 3.0], [1.0, 0.375, 0.125])],
)
def test_box_least_squares_breaks_ties_by_least_weighted_norm(
    weights: list[float] | None, expected: list[float]
) -> None:
    # row 1 cannot reach 5 (u0 ≤ 1): every minimiser has u0 = 1 and u1 + u2 = 0.5
    qp = VelocityQP([[1.0, 0, 0], [0, 1.0, 1.0]], [5.0, 0.5], -np.ones(3), np.ones(3), weights)
    np.testing.assert_allclose(box_least_squares(qp), expected, atol=1e-10)
    assert ExactSolver().solve(qp).status is Status.INFEASIBLE


def test_unknown_setting_is_rejected() -> None:
    with pytest.raises(UnknownNameError, match="warm_start"):
        ExactSolver(warmstart=True)


def test_regularised_box_least_squares_matches_the_exact_one(family: list[FamilyQP]) -> None:
    """The controller's default fallback equals the lexicographic box least squares.

    Same task residual up to what its δ = 1e-8‖J‖²_F/m regularisation allows, inside Ω, and
    never refused on the family.  Unconstrained, the regularised residual is
    ``δ (JJᵀ + δI)⁻¹ b``, of norm ≤ δ‖b‖/σ_min²; the bound is ten times that plus 1e-9 (the free
    columns of a box-active problem can have a smaller σ_min than J).
    """
    from rr_toolkit.solvers.exact import regularised_box_least_squares

    for item in family:
        qp = item.qp
        u = regularised_box_least_squares(qp.J, qp.b, qp.lb, qp.ub)
        assert u is not None, item.label
        assert qp.box_violation(u) == 0.0
        reference = box_least_squares(qp)
        gap = np.linalg.norm(qp.J @ u - qp.b) - np.linalg.norm(qp.J @ reference - qp.b)
        delta = 1e-8 * float(np.sum(qp.J**2)) / qp.m
        sigma_min = np.linalg.svd(qp.J, compute_uv=False)[-1]
        assert abs(gap) <= 10 * delta * np.linalg.norm(qp.b) / sigma_min**2 + 1e-9, item.label
