"""The RNN (2.12a,b): its vector field, integrator stability bounds, converge use against u*,
and track use (state carried across calls, reset, size changes, u in Ω)."""

from __future__ import annotations

import numpy as np
import pytest
from rr_toolkit.solvers.rnn import RNNSolver, max_stable_step, rnn_vector_field
from tolerances import CORRECTNESS_TIME_LIMIT_S, RNN_CONVERGE_DIST, RNN_NEAR_SINGULAR_FAST_MODES

from rr_toolkit.core.errors import InvalidInputError, UnknownNameError
from rr_toolkit.qp.families import FamilyQP
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.result import SolveResult, Status

EPS = 0.008  # the chapter's ε [s]


def test_vector_field_is_2_12_term_by_term(family: list[FamilyQP]) -> None:
    rng = np.random.default_rng(1)
    for item in family[::7]:
        qp = item.qp
        u = rng.uniform(-3, 3, qp.n)
        lam = rng.normal(size=qp.m) * 5
        du, dlam = rnn_vector_field(qp, u, lam, EPS)
        # (2.12a): ε u̇ = −u + P_Ω(−Jᵀλ), the projection written out component-wise
        drive = -(qp.J.T @ lam)
        projected = np.array(
            [min(max(v, lo), hi) for v, lo, hi in zip(drive, qp.lb, qp.ub, strict=True)]
        )
        np.testing.assert_allclose(EPS * du, -u + projected, rtol=0, atol=1e-12)
        # (2.12b): ε λ̇ = J u − b
        np.testing.assert_allclose(EPS * dlam, qp.J @ u - qp.b, rtol=0, atol=1e-12)


def test_vector_field_with_diagonal_weights_and_rejection_of_full_ones() -> None:
    J = np.array([[1.0, 2.0, 0.5], [0.0, 1.0, -1.0]])
    w = np.array([2.0, 0.5, 4.0])
    qp = VelocityQP(J, [0.1, 0.2], -np.ones(3), np.ones(3), weights=w)
    u, lam = np.array([0.3, -0.2, 0.1]), np.array([0.4, -0.7])
    du, dlam = rnn_vector_field(qp, u, lam, EPS)
    np.testing.assert_allclose(EPS * du, -u + np.clip(-(J.T @ lam) / w, -1, 1), atol=1e-14)
    np.testing.assert_allclose(EPS * dlam, J @ u - qp.b, atol=1e-14)
    full = VelocityQP(J, [0.1, 0.2], -np.ones(3), np.ones(3), weights=np.diag(w) + 0.1)
    with pytest.raises(InvalidInputError, match="diagonal"):
        RNNSolver().solve(full)


def test_euler_bound_is_min_of_2_and_inverse_sigma_max_squared(family: list[FamilyQP]) -> None:
    for item in family[::9]:
        sigma_max = np.linalg.svd(item.qp.J, compute_uv=False)[0]
        expected = EPS * min(2.0, 1.0 / sigma_max**2)  # n > m: the null space gives s = −1
        assert max_stable_step(item.qp.J, EPS, "euler") == pytest.approx(expected, rel=1e-6)
    # Heun's region contains Euler's (both reach −2 on the real axis); RK4's is larger still
    for item in family[::9]:
        euler, heun, rk4 = (max_stable_step(item.qp.J, EPS, k) for k in ("euler", "heun", "rk4"))
        assert euler <= heun * (1 + 1e-9) and heun < rk4


def _interior_growth(J: np.ndarray, integrator: str, factor: float, steps: int = 3000) -> float:
    """‖ξ(steps·h)‖/‖ξ(0)‖ on a problem whose box never binds (b = 0, huge box)."""
    n = J.shape[1]
    qp = VelocityQP(J, np.zeros(J.shape[0]), -1e12 * np.ones(n), 1e12 * np.ones(n))
    h = factor * max_stable_step(J, EPS, integrator)
    solver = RNNSolver(integrator=integrator, step_s=h, horizon_s=steps * h)
    rng = np.random.default_rng(0)
    start = SolveResult(
        np.asarray(rng.normal(size=n)), np.asarray(rng.normal(size=J.shape[0])), Status.OPTIMAL
    )
    out = solver.solve(qp, warm_start=start)
    return float(np.linalg.norm(np.concatenate([out.u, out.lam]))) / float(
        np.linalg.norm(np.concatenate([start.u, start.lam]))
    )


@pytest.mark.parametrize("integrator", ["euler", "heun", "rk4"])
def test_stability_bound_is_sharp(family: list[FamilyQP], integrator: str) -> None:
    J = next(f for f in family if f.robot == "jaco2" and f.category == "box_active").qp.J
    assert _interior_growth(J, integrator, 0.99) <= 1.0
    assert _interior_growth(J, integrator, 1.05, steps=600) >= 1e3


def _euler_converge(qp: VelocityQP, cap: int) -> tuple[RNNSolver, SolveResult]:
    h = 0.9 * max_stable_step(qp.J, EPS, "euler")
    solver = RNNSolver(
        mode="converge", integrator="euler", step_s=h, tol=1e-9, max_steps=cap, check_every=50,
        time_limit=CORRECTNESS_TIME_LIMIT_S,
    )  # fmt: skip
    return solver, solver.solve(qp)


#: Converge use on box_inactive/box_active: Euler at 0.9× its stability bound needs at most
#: 74,200 steps on this family (median 625 / 2,125), so the cap is 100,000.
WELL_CONDITIONED_CAP = 100_000


def test_converge_use_reaches_u_star_on_well_conditioned_problems(
    family: list[FamilyQP], u_star: dict[str, np.ndarray]
) -> None:
    failures = []
    for item in family:
        if item.category not in ("box_inactive", "box_active"):
            continue
        qp = item.qp
        _, result = _euler_converge(qp, WELL_CONDITIONED_CAP)
        dist = float(np.max(np.abs(result.u - u_star[item.label])))
        if result.status is not Status.OPTIMAL or dist > RNN_CONVERGE_DIST:
            failures.append(f"{item.label}: {result.status} after {result.iterations}, {dist:.1e}")
            continue
        # the equilibrium: u = P_Ω(−Jᵀλ) and J u = b
        np.testing.assert_allclose(result.u, qp.project(-(qp.J.T @ result.lam)), atol=1e-9)
        assert qp.equality_residual(result.u) <= 1e-9
        assert result.extras["kkt_residual"] <= 1e-9
    assert not failures, failures


#: near_singular (σ_min/σ_max < 5e-3): the slowest mode decays per Euler step by the factor
#: 1 − σ_min²·h/ε ≈ 1 − 1e-5 (down to 1 − 4e-8), so reaching 1e-6 from u = 0 takes
#: ln(‖u*‖∞/1e-6)/(σ_min² h/ε) ≥ 5.8e5 steps on every one of these 60 problems (up to ~3e8) —
#: not a reasonable cap.  Measured at this cap: ‖u − u*‖∞ between 0.08 and 0.6, all of it along
#: the slowest right singular vector; what is checked instead, for each problem: the predicted
#: count exceeds the cap, the fast modes have converged (error off that direction below
#: RNN_NEAR_SINGULAR_FAST_MODES), and the error is below its initial value ‖u*‖.
NEAR_SINGULAR_CAP = 20_000


def test_converge_use_on_near_singular_problems_is_limited_by_the_slow_mode(
    family: list[FamilyQP], u_star: dict[str, np.ndarray]
) -> None:
    reached = 0
    for item in family:
        if item.category != "near_singular":
            continue
        qp = item.qp
        solver, result = _euler_converge(qp, NEAR_SINGULAR_CAP)
        target = u_star[item.label]
        error = result.u - target
        if float(np.max(np.abs(error))) <= RNN_CONVERGE_DIST:
            reached += 1
            continue
        assert result.status is Status.MAX_ITER
        _, sv, Vt = np.linalg.svd(qp.J)
        rate = sv[-1] ** 2 * solver.settings["step_s"] / EPS
        predicted = np.log(np.max(np.abs(target)) / RNN_CONVERGE_DIST) / rate
        assert predicted > NEAR_SINGULAR_CAP, item.label
        v = Vt[qp.m - 1]
        off_slow = error - v * (v @ error)
        assert float(np.max(np.abs(off_slow))) <= RNN_NEAR_SINGULAR_FAST_MODES, item.label
        assert np.linalg.norm(error) < np.linalg.norm(target), item.label
    assert reached == 0, "update the comment above: some near-singular problem now converges"


@pytest.mark.parametrize("integrator", ["euler", "heun", "rk4"])
def test_track_state_carries_over_two_halves_equal_one_period(
    family: list[FamilyQP], integrator: str
) -> None:
    qp = next(f for f in family if f.category == "box_active").qp
    whole = RNNSolver(integrator=integrator, step_s=2.5e-4, horizon_s=1e-3)
    halves = RNNSolver(integrator=integrator, step_s=2.5e-4, horizon_s=5e-4)
    for _ in range(5):
        a = whole.solve(qp)
        halves.solve(qp)
        b = halves.solve(qp)
        np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-13)
        np.testing.assert_allclose(a.lam, b.lam, rtol=0, atol=1e-13)
    assert a.iterations == 4 and b.iterations == 2
    assert np.max(np.abs(a.u)) > 0.1  # it moved: the comparison is not between zeros


def test_track_reset_and_size_change_start_from_zero(family: list[FamilyQP]) -> None:
    jaco = next(f for f in family if f.robot == "jaco2" and f.category == "box_active").qp
    panda = next(f for f in family if f.robot == "panda" and f.category == "box_active").qp
    solver = RNNSolver()
    first = solver.solve(jaco)
    second = solver.solve(jaco)
    assert not np.allclose(first.u, second.u)  # the state carried over
    solver.reset()
    np.testing.assert_array_equal(solver.solve(jaco).u, first.u)
    np.testing.assert_array_equal(solver.solve(panda).u, RNNSolver().solve(panda).u)
    np.testing.assert_array_equal(solver.solve(jaco).u, first.u)  # back to n = 6: from zero
    # a SolveResult passed as warm_start overrides the carried state
    solver.solve(jaco)
    np.testing.assert_array_equal(solver.solve(jaco, warm_start=first).u, second.u)
    # warm_start=False: every call starts from zero
    cold = RNNSolver(warm_start=False)
    cold.solve(jaco)
    np.testing.assert_array_equal(cold.solve(jaco).u, first.u)


def test_track_use_converges_over_control_periods(
    family: list[FamilyQP], u_star: dict[str, np.ndarray]
) -> None:
    # a problem whose slowest mode decays in ~0.1 s (others need many seconds at ε = 0.008)
    item = next(f for f in family if f.label == "jaco2-box_inactive-0")
    solver = RNNSolver()  # the defaults: ε = 0.008 s, RK4, one 1 ms step per period
    statuses = [solver.solve(item.qp).status for _ in range(2500)]  # 2.5 s
    assert statuses[0] is Status.INACCURATE and statuses[-1] is Status.OPTIMAL
    assert float(np.max(np.abs(solver.state[0] - u_star[item.label]))) <= 1e-6


def _rk4_negative_weight(k: float) -> float:
    """Sum of the negative weights when one RK4 step writes u_new as an affine combination of u
    and the four projected points P_j ∈ Ω (coefficient vectors over [u, P1, P2, P3, P4])."""
    e = np.eye(5)
    u = e[0]
    stages = [u]
    increments = []
    for j, a in enumerate((0.5, 0.5, 1.0, None)):
        inc = k * (e[j + 1] - stages[-1])
        increments.append(inc)
        if a is not None:
            stages.append(u + a * inc)
    new = u + (increments[0] + 2 * increments[1] + 2 * increments[2] + increments[3]) / 6
    assert new.sum() == pytest.approx(1.0)
    return float(-new[new < 0].sum())


@pytest.mark.parametrize(
    ("integrator", "step_s"), [("euler", 1e-3), ("heun", 1e-3), ("rk4", 1e-3), ("rk4", 8e-3)]
)
def test_track_stays_in_the_box(family: list[FamilyQP], integrator: str, step_s: float) -> None:
    """Euler/Heun with h/ε ≤ 1 write u as a convex combination of points of Ω: violation 0 up
    to round-off.  RK4 writes it as an affine combination with negative weights summing to
    ν(h/ε) (= 0.0013 at h/ε = 0.125, 0.083 at 1), so its violation is ≤ ν·max(ub − lb)."""
    k = step_s / EPS
    bound = 1e-12 if integrator != "rk4" else _rk4_negative_weight(k) * 4.0 * 2.6 + 1e-12
    for item in [f for f in family if f.category in ("box_active", "infeasible")][::4]:
        solver = RNNSolver(integrator=integrator, step_s=step_s)
        worst = max(solver.solve(item.qp).extras["box_violation"] for _ in range(200))
        assert worst <= bound, item.label


def test_track_kkt_extra_equals_the_problem_definition(family: list[FamilyQP]) -> None:
    solver = RNNSolver()
    for item in family[::11]:
        result = solver.solve(item.qp)
        assert result.extras["kkt_residual"] == pytest.approx(
            item.qp.kkt_residual(result.u, result.lam), rel=1e-9, abs=1e-15
        )
        assert result.extras["box_violation"] == item.qp.box_violation(result.u)
        assert result.extras["steps"] == result.iterations == 1


def test_settings_are_checked_where_the_solver_is_built() -> None:
    with pytest.raises(UnknownNameError, match="rk4"):
        RNNSolver(integrator="rk5")
    with pytest.raises(UnknownNameError, match="converge"):
        RNNSolver(mode="solve")
    with pytest.raises(InvalidInputError, match="epsilon"):
        RNNSolver(epsilon=0.0)
    with pytest.raises(InvalidInputError, match="max_steps"):
        RNNSolver(max_steps=0)
