"""The direct adapters (``daqp``, ``quadprog``, ``piqp``, ``clarabel``, ``highs``).

The family tests of ``tests/solvers/test_solvers.py`` and the contract of
``tests/qp/test_contract.py`` run over them like over every solver; this file checks what is
particular to them: the multiplier signs against ``exact``, persistence (one backend object per
size, updated), warm starts, unaliased results, infinite bounds, weighted QPs, settings checked when
built, and HiGHS's silence on stdout.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from tolerances import tolerance

from rr_toolkit.core.errors import InvalidInputError, UnknownNameError
from rr_toolkit.qp.contract import BaseSolver
from rr_toolkit.qp.families import FamilyQP
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.registry import get_solver
from rr_toolkit.qp.result import Status

DIRECT = ("daqp", "quadprog", "piqp", "clarabel", "highs")
#: Adapters whose backend takes a starting point (the others: see their docstrings).
WARM = ("daqp", "highs")
#: Those where it saves iterations.  HiGHS 1.16's QP solver takes 7 iterations on these QPs
#: whatever it is given (a valid basis and solution, even an unchanged solved model).
FEWER_ITERATIONS = ("daqp",)
#: Adapters with one persistent backend object per (m, n).
PERSISTENT = ("daqp", "piqp", "clarabel", "highs")
MakeSolver = Callable[..., BaseSolver]

#: Multipliers at tight settings vs exact's: the KKT system's round-off (active-set backends)
#: or the interior-point tolerance 1e-10 times the conditioning of J_F J_Fᵀ.
MULTIPLIER_TOL = 1e-5


def _tight(make_solver: MakeSolver, name: str, **settings: Any) -> BaseSolver:
    return make_solver(name, **(tolerance(name).tight or {}), **settings)


def _well_conditioned(family: list[FamilyQP]) -> list[FamilyQP]:
    return [f for f in family if f.category in ("box_inactive", "box_active")]


@pytest.mark.parametrize("name", DIRECT)
def test_multipliers_have_the_toolkits_sign_convention(
    name: str, make_solver: MakeSolver, family: list[FamilyQP]
) -> None:
    """λ and z_box equal exact's (W u + Jᵀλ + z_box = 0, z_box > 0 at an upper bound)."""
    solver = _tight(make_solver, name)
    exact = get_solver("exact")
    wrong = []
    for item in _well_conditioned(family):
        ref = exact.solve(item.qp)
        result = solver.solve(item.qp)
        assert result.status is Status.OPTIMAL, (item.label, result.status)
        assert ref.lam is not None and result.lam is not None and result.z_box is not None
        z_ref = item.qp.box_multiplier(ref.u, ref.lam)
        scale = 1.0 + float(np.abs(ref.lam).max())
        lam_err = float(np.abs(result.lam - ref.lam).max()) / scale
        z_err = float(np.abs(result.z_box - z_ref).max()) / scale
        if not (lam_err <= MULTIPLIER_TOL and z_err <= MULTIPLIER_TOL):
            wrong.append(f"{item.label}: λ off by {lam_err:.1e}, z_box by {z_err:.1e}")
    assert not wrong, "\n".join(wrong[:5])


@pytest.mark.parametrize("name", PERSISTENT)
def test_one_backend_object_per_size_updated_in_place(
    name: str, make_solver: MakeSolver, family: list[FamilyQP], u_star: dict[str, np.ndarray]
) -> None:
    solver = make_solver(name)
    jaco2 = [f for f in family if f.robot == "jaco2" and f.feasible][:10]
    first = None
    for item in jaco2:
        result = solver.solve(item.qp)
        assert result.ok, result.status
        assert np.abs(result.u - u_star[item.label]).max() <= tolerance(name).bound(item.category)
        slot = solver.slots[(item.qp.m, item.qp.n)]  # type: ignore[attr-defined]
        first = slot if first is None else first
        assert slot is first  # the same backend object: updated, never set up again
    solver.reset()
    assert not solver.slots  # type: ignore[attr-defined]


@pytest.mark.parametrize("name", DIRECT)
def test_results_are_not_overwritten_by_the_next_solve(
    name: str, make_solver: MakeSolver, family: list[FamilyQP]
) -> None:
    solver = make_solver(name)
    items = [f for f in family if f.robot == "jaco2" and f.category == "box_active"][:2]
    first = solver.solve(items[0].qp)
    assert first.lam is not None and first.z_box is not None
    kept = (first.u.copy(), np.array(first.lam), np.array(first.z_box))
    solver.solve(items[1].qp)
    assert np.array_equal(first.u, kept[0])
    assert np.array_equal(first.lam, kept[1])
    assert np.array_equal(first.z_box, kept[2])


@pytest.fixture(scope="module")
def nearby(family: list[FamilyQP]) -> list[tuple[VelocityQP, np.ndarray]]:
    """30 consecutive small perturbations of one box-active JACO2 QP (a control loop's QPs)."""
    base = next(f for f in family if f.robot == "jaco2" and f.category == "box_active").qp
    exact = get_solver("exact")
    u0 = exact.solve(base).u
    drift = np.random.default_rng(5).normal(size=base.J.shape)
    out = []
    for k in range(30):
        J = base.J + 2e-3 * k * drift
        qp = VelocityQP(J, J @ (u0 * (1.0 - 2e-3 * k)), base.lb, base.ub)
        out.append((qp, exact.solve(qp).u))
    return out


@pytest.mark.parametrize("name", WARM)
def test_warm_start_changes_iterations_not_the_answer(
    name: str, make_solver: MakeSolver, nearby: list[tuple[VelocityQP, np.ndarray]]
) -> None:
    solvers = {"warm": make_solver(name), "cold": make_solver(name, warm_start=False)}
    bound = tolerance(name).well_conditioned
    iterations = dict.fromkeys(solvers, 0)
    for qp, target in nearby:
        results = {label: solver.solve(qp) for label, solver in solvers.items()}
        for label, result in results.items():
            assert result.ok and np.abs(result.u - target).max() <= bound, label
            iterations[label] += result.iterations
    if name in FEWER_ITERATIONS:
        assert iterations["warm"] < iterations["cold"], iterations


@pytest.mark.parametrize("name", DIRECT)
def test_an_explicit_warm_start_keeps_the_answer(
    name: str, make_solver: MakeSolver, nearby: list[tuple[VelocityQP, np.ndarray]]
) -> None:
    exact = get_solver("exact")
    solver = make_solver(name)
    for qp, target in nearby[::6]:
        result = solver.solve(qp, warm_start=exact.solve(qp))
        assert result.status is Status.OPTIMAL
        assert np.abs(result.u - target).max() <= tolerance(name).well_conditioned


def test_daqp_seeded_with_the_optimal_working_set_needs_no_more_iterations(
    make_solver: MakeSolver, nearby: list[tuple[VelocityQP, np.ndarray]]
) -> None:
    exact = get_solver("exact")
    for qp, _ in nearby[::6]:
        seeded = make_solver("daqp").solve(qp, warm_start=exact.solve(qp))
        fresh = make_solver("daqp").solve(qp)
        assert seeded.iterations <= fresh.iterations


@pytest.mark.parametrize("name", DIRECT)
def test_infinite_bounds_and_weights(name: str, make_solver: MakeSolver) -> None:
    """A free joint (±inf bounds) and a diagonal W: the same optimum as exact."""
    rng = np.random.default_rng(11)
    J = rng.normal(size=(3, 6))
    lb, ub = -0.5 * np.ones(6), 0.5 * np.ones(6)
    lb[2], ub[4] = -np.inf, np.inf
    b = J @ rng.uniform(-0.6, 0.6, 6)
    exact = get_solver("exact")
    solver = make_solver(name)
    for weights in (None, np.linspace(1.0, 3.0, 6), None):
        qp = VelocityQP(J, b, lb, ub, weights)
        ref = exact.solve(qp)
        result = solver.solve(qp)
        assert ref.ok and result.ok, (ref.status, result.status)
        assert np.abs(result.u - ref.u).max() <= tolerance(name).well_conditioned


@pytest.mark.parametrize("name", DIRECT)
def test_infeasible_family_is_reported_infeasible(
    name: str, make_solver: MakeSolver, family: list[FamilyQP]
) -> None:
    solver = make_solver(name)
    statuses = {solver.solve(f.qp).status for f in family if not f.feasible}
    assert statuses == {Status.INFEASIBLE}


BAD: list[tuple[str, dict[str, Any], type[Exception], str]] = [
    ("daqp", {"primal_tol": "abc"}, InvalidInputError, "primal_tol"),
    ("daqp", {"iter_limit": 2.5}, InvalidInputError, "iter_limit"),
    ("daqp", {"primal_tolerance": 1e-6}, UnknownNameError, "primal_tol"),
    ("daqp", {"warm_start": "yes"}, InvalidInputError, "warm_start"),
    ("quadprog", {"eps_abs": 1e-6}, UnknownNameError, "eps_abs"),
    ("piqp", {"eps_abs": float("nan")}, InvalidInputError, "eps_abs"),
    ("piqp", {"max_iter": 0}, InvalidInputError, "max_iter"),
    ("piqp", {"eps_absolute": 1e-6}, UnknownNameError, "eps_abs"),
    ("clarabel", {"tol_feas": -1.0}, InvalidInputError, "tol_feas"),
    ("clarabel", {"max_iter": "many"}, InvalidInputError, "max_iter"),
    ("clarabel", {"tolerance": 1e-6}, UnknownNameError, "tol_feas"),
    ("highs", {"time_limit": 0.0}, InvalidInputError, "time_limit"),
    ("highs", {"primal_feasibility_tolerance": "x"}, InvalidInputError, "primal_feasibility"),
    ("highs", {"primal_tol": 1e-6}, UnknownNameError, "primal_feasibility_tolerance"),
]


@pytest.mark.parametrize(("name", "settings", "error", "named"), BAD)
def test_bad_settings_are_refused_when_built(
    name: str, settings: dict[str, Any], error: type[Exception], named: str, make_solver: MakeSolver
) -> None:
    make_solver(name)  # skips if the backend is absent
    with pytest.raises(error, match=named):
        get_solver(name, **settings)


def test_highs_prints_nothing_on_stdout(
    make_solver: MakeSolver, family: list[FamilyQP], capfd: pytest.CaptureFixture[str]
) -> None:
    solver = make_solver("highs")
    for item in family[:5]:
        solver.solve(item.qp)
    assert capfd.readouterr().out == ""


def test_compiled_buffer_kernels_equal_their_numpy_references() -> None:
    from rr_toolkit.solvers._direct import columns_and_rhs, split_multipliers, stack_bounds

    rng = np.random.default_rng(2)
    for finite in (True, False):
        J = rng.normal(size=(3, 7))
        lb, ub, b = -rng.uniform(0.5, 2, 7), rng.uniform(0.5, 2, 7), rng.normal(size=3)
        if not finite:
            lb[1], ub[5] = -np.inf, np.inf
        qp = VelocityQP(J, b, lb, ub)
        upper, lower = np.empty(10), np.empty(10)
        assert stack_bounds(ub, lb, upper, b, lower) is finite
        assert np.array_equal(upper, np.r_[ub, b]) and np.array_equal(lower, np.r_[lb, b])
        for sign in (1.0, -1.0):
            values, rhs = np.zeros((7, 5)), np.empty(3 + 14)
            assert columns_and_rhs(qp, values[:, :3], rhs, sign) is finite
            assert np.array_equal(values[:, :3], J.T) and not values[:, 3:].any()
            assert np.array_equal(rhs, np.r_[b, sign * ub, -sign * lb])
        z = rng.normal(size=17)
        lam, box = split_multipliers(z, 3, 7, -1.0)
        assert np.array_equal(lam, -z[:3]) and np.array_equal(box, z[3:10] - z[10:])


def test_highs_keeps_solving_after_the_infeasible_start_of_a_closed_loop() -> None:
    """The chapter's circle starts with ≈ 0.4 s of infeasible QPs; HiGHS must solve the rest.

    A persistent model kept after those runs stopped at its iteration cap on feasible QPs
    (98 % of a 20 s run fell back); now a failed run drops it and the next one starts fresh.
    """
    pytest.importorskip("highspy")
    from rr_toolkit import load_scenario, run_scenario

    _, summary = run_scenario(load_scenario("circle").with_overrides(duration_s=1.0), "highs")
    counts = summary["status_counts"]
    assert counts.get("optimal", 0) >= 550  # of the ≈ 600 feasible cycles
    assert summary["fallback_count"] <= counts.get("infeasible", 0) + 10
