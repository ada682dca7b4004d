"""Every known solver on the seeded QP family, against u* from the ``exact`` solver.

Parametrized over ``known_solvers()`` at collection: a solver whose backend is missing shows as
skipped with its install hint, never disappears.  Bounds come from ``tests/tolerances.py``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from tolerances import TOLERANCES, tolerance

from rr_toolkit.core.errors import InvalidInputError, UnknownNameError
from rr_toolkit.qp.contract import BaseSolver, Solver
from rr_toolkit.qp.families import FamilyQP
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.registry import get_solver, known_solvers
from rr_toolkit.qp.result import SolveResult, Status

NAMES = [info.name for info in known_solvers()]
WARM_STARTED = ("osqp", "proxsuite")
MakeSolver = Callable[..., BaseSolver]


def _distance(result: SolveResult, u_star: np.ndarray) -> float:
    return float(np.max(np.abs(result.u - u_star)))


def _solver(make_solver: MakeSolver, name: str, **settings: object) -> BaseSolver:
    """The solver as a plain QP solver: skipped where the table says it is not one."""
    reason = tolerance(name).skip
    if reason is not None:
        pytest.skip(reason)
    return make_solver(name, **settings)


# --------------------------------------------------------------------------- the family
def test_every_tolerance_entry_names_a_known_solver() -> None:
    assert set(TOLERANCES) <= set(NAMES), set(TOLERANCES) - set(NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_is_a_solver(name: str, make_solver: MakeSolver) -> None:
    solver = make_solver(name)
    assert isinstance(solver, Solver)
    assert solver.name == name


@pytest.mark.parametrize("name", NAMES)
def test_feasible_family(
    name: str, make_solver: MakeSolver, family: list[FamilyQP], u_star: dict[str, np.ndarray]
) -> None:
    solver = _solver(make_solver, name)
    tol = tolerance(name)
    wrong: list[str] = []
    for item in family:
        if not item.feasible:
            continue
        result = solver.solve(item.qp)
        distance = _distance(result, u_star[item.label])
        if item.category in tol.optimal_on and result.status is not Status.OPTIMAL:
            wrong.append(f"{item.label}: status {result.status}, expected optimal")
        if result.status is Status.OPTIMAL and not distance <= tol.bound(item.category):
            wrong.append(f"{item.label}: optimal but ‖u − u*‖∞ = {distance:.2e}")
        if result.status is Status.INFEASIBLE:
            wrong.append(f"{item.label}: a feasible QP reported infeasible")
    assert not wrong, f"{len(wrong)} problems:\n" + "\n".join(wrong[:10])


@pytest.mark.parametrize("name", NAMES)
def test_infeasible_family_is_not_reported_optimal(
    name: str, make_solver: MakeSolver, family: list[FamilyQP]
) -> None:
    solver = make_solver(name)  # whatever its use, an infeasible QP is never "optimal"
    statuses = [solver.solve(item.qp).status for item in family if not item.feasible]
    assert len(statuses) == 60
    assert Status.OPTIMAL not in statuses


@pytest.mark.parametrize("name", sorted(n for n, t in TOLERANCES.items() if t.tight))
def test_tight_settings_reach_u_star_with_consistent_multipliers(
    name: str, make_solver: MakeSolver, family: list[FamilyQP], u_star: dict[str, np.ndarray]
) -> None:
    """At tight settings the adapters are exact: this checks signs, updates and multipliers."""
    tol = tolerance(name)
    assert tol.tight is not None
    solver = _solver(make_solver, name, **tol.tight)
    wrong: list[str] = []
    for item in family:
        if item.category not in ("box_inactive", "box_active"):
            continue
        result = solver.solve(item.qp)
        distance = _distance(result, u_star[item.label])
        # OSQP may call an answer 1e-9 from u* "solved inaccurate": the distance decides here.
        if result.status not in (Status.OPTIMAL, Status.INACCURATE) or distance > tol.tight_tol:
            wrong.append(f"{item.label}: {result.status}, ‖u − u*‖∞ = {distance:.2e}")
            continue
        assert result.lam is not None and result.z_box is not None
        kkt = item.qp.kkt_residual(result.u, result.lam)
        dual = item.qp.dual_residual(result.u, result.lam, result.z_box)
        if not (kkt <= 1e-5 and dual <= 1e-5):
            wrong.append(f"{item.label}: KKT residual {kkt:.1e}, dual residual {dual:.1e}")
    assert not wrong, f"{len(wrong)} problems:\n" + "\n".join(wrong[:10])


# ---------------------------------------------------------------------------- baselines
def test_jmpi_is_not_optimal_where_the_box_is_active(
    family: list[FamilyQP], u_star: dict[str, np.ndarray]
) -> None:
    jmpi = get_solver("jmpi")
    for item in family:
        if item.category != "box_active":
            continue
        result = jmpi.solve(item.qp)
        assert result.status is Status.INACCURATE, item.label
        assert result.extras["clipped"] > 0, item.label  # J⁺b ∉ Ω by construction
        assert _distance(result, u_star[item.label]) > tolerance("jmpi").well_conditioned
        assert item.qp.box_violation(result.u) == 0.0


def test_dls_is_within_its_damping_bound_where_u_star_is_min_norm(
    family: list[FamilyQP], u_star: dict[str, np.ndarray]
) -> None:
    """On box_inactive u* = J⁺b, and ‖u_dls − J⁺b‖₂ ≤ μ²/(σ_min² + μ²) ‖J⁺b‖₂ (SVD of J)."""
    mu = 0.05
    dls = get_solver("dls", damping=mu)
    for item in family:
        if item.category != "box_inactive":
            continue
        result = dls.solve(item.qp)
        target = u_star[item.label]
        sigma_min = np.linalg.svd(item.qp.J, compute_uv=False)[-1]
        bound = mu**2 / (sigma_min**2 + mu**2) * np.linalg.norm(target)
        assert result.status is Status.INACCURATE, item.label
        assert np.linalg.norm(result.u - target) <= bound + 1e-12, item.label
        assert _distance(result, target) > tolerance("dls").well_conditioned


def test_dls_without_damping_is_jmpi(family: list[FamilyQP], u_star: dict[str, np.ndarray]) -> None:
    dls = get_solver("dls", damping=0.0)
    for item in family:
        if item.category == "box_inactive":
            result = dls.solve(item.qp)
            assert result.status is Status.OPTIMAL, item.label
            assert _distance(result, u_star[item.label]) <= tolerance("jmpi").well_conditioned


@pytest.mark.parametrize("name", ["jmpi", "dls"])
def test_baselines_prove_infeasibility_with_a_checked_certificate(
    name: str, family: list[FamilyQP]
) -> None:
    solver = get_solver(name)
    for item in family:
        if item.feasible:
            continue
        result = solver.solve(item.qp)
        # b/‖b‖ certifies every problem of this category by construction (dᵀb = 1.5 h(d)).
        assert result.status is Status.INFEASIBLE, item.label
        d = result.extras["infeasibility_certificate"]
        c = item.qp.J.T @ d
        support = float(np.sum(np.where(c > 0, c * item.qp.ub, c * item.qp.lb)))
        assert float(d @ item.qp.b) > support


@pytest.mark.parametrize("damping", [-0.1, float("nan"), "0.05"])
def test_dls_rejects_bad_damping(damping: object) -> None:
    with pytest.raises(InvalidInputError, match="damping"):
        get_solver("dls", damping=damping)


# ---------------------------------------------------------------------------- warm start
@pytest.fixture(scope="module")
def nearby_sequence(family: list[FamilyQP]) -> list[tuple[VelocityQP, np.ndarray]]:
    """40 consecutive small perturbations of one box-active JACO2 problem, with their u*."""
    base = next(f for f in family if f.robot == "jaco2" and f.category == "box_active").qp
    exact = get_solver("exact")
    u_feasible = exact.solve(base).u
    rng = np.random.default_rng(3)
    drift = rng.normal(size=base.J.shape)
    out = []
    for k in range(40):
        J = base.J + 2e-3 * k * drift
        b = J @ (u_feasible * (1.0 - 2e-3 * k))  # feasible by construction
        qp = VelocityQP(J, b, base.lb, base.ub)
        reference = exact.solve(qp)
        assert reference.status is Status.OPTIMAL
        out.append((qp, reference.u))
    return out


@pytest.mark.parametrize("name", WARM_STARTED)
def test_warm_start_changes_iterations_not_the_answer(
    name: str, make_solver: MakeSolver, nearby_sequence: list[tuple[VelocityQP, np.ndarray]]
) -> None:
    bound = tolerance(name).well_conditioned
    warm, cold = make_solver(name), make_solver(name, warm_start=False)
    iterations = {"warm": 0, "cold": 0}
    for qp, target in nearby_sequence:
        for label, solver in (("warm", warm), ("cold", cold)):
            result = solver.solve(qp)
            assert result.status is Status.OPTIMAL, (label, result.status)
            assert _distance(result, target) <= bound, label
            iterations[label] += result.iterations
    assert iterations["warm"] != iterations["cold"], iterations


@pytest.mark.parametrize("name", WARM_STARTED)
def test_explicit_warm_start_from_u_star_keeps_the_answer(
    name: str, make_solver: MakeSolver, nearby_sequence: list[tuple[VelocityQP, np.ndarray]]
) -> None:
    exact = get_solver("exact")
    solver = make_solver(name, warm_start=False)
    for qp, target in nearby_sequence[::8]:
        seed = exact.solve(qp)
        result = solver.solve(qp, warm_start=seed)
        assert result.status is Status.OPTIMAL
        assert _distance(result, target) <= tolerance(name).well_conditioned


@pytest.mark.parametrize("name", WARM_STARTED)
def test_reset_drops_the_persistent_state(
    name: str, make_solver: MakeSolver, nearby_sequence: list[tuple[VelocityQP, np.ndarray]]
) -> None:
    warm = make_solver(name)
    for qp, _ in nearby_sequence[:5]:
        warm.solve(qp)
    probe = nearby_sequence[5][0]
    carried = warm.solve(probe).iterations
    warm.reset()
    after_reset = warm.solve(probe).iterations
    fresh = make_solver(name).solve(probe).iterations  # a brand-new solver, same settings
    assert after_reset == fresh
    assert carried != fresh


def test_osqp_keeps_its_sparsity_pattern_when_j_has_exact_zeros(
    make_solver: MakeSolver, nearby_sequence: list[tuple[VelocityQP, np.ndarray]]
) -> None:
    solver = make_solver("osqp", eps_abs=1e-9, eps_rel=0.0, polishing=True)
    exact = get_solver("exact")
    qp0 = nearby_sequence[0][0]
    J = qp0.J.copy()
    J[:, 0] = 0.0  # a joint that does not move the end effector
    J[1, 2] = 0.0
    zeros = VelocityQP(J, J @ (0.5 * qp0.ub), qp0.lb, qp0.ub)
    for k, qp in enumerate((qp0, zeros, qp0, zeros)):
        result = solver.solve(qp)
        assert result.status is Status.OPTIMAL
        if k > 0:  # the same OSQP object was updated in place, not set up again
            assert result.extras["set_up"] is False
        assert _distance(result, exact.solve(qp).u) <= 1e-6


@pytest.mark.parametrize(
    "guess",
    [
        "no_initial_guess",
        "equality_constrained_initial_guess",
        "warm_start_with_previous_result",
        "cold_start_with_previous_result",
    ],
)
def test_proxsuite_initial_guess_modes_all_solve(
    guess: str, make_solver: MakeSolver, nearby_sequence: list[tuple[VelocityQP, np.ndarray]]
) -> None:
    solver = make_solver("proxsuite", initial_guess=guess)
    for qp, target in nearby_sequence[:10]:
        result = solver.solve(qp)
        assert result.status is Status.OPTIMAL
        assert _distance(result, target) <= tolerance("proxsuite").well_conditioned
        assert result.extras["initial_guess"] == guess


def test_proxsuite_checks_its_settings_where_it_is_built(make_solver: MakeSolver) -> None:
    make_solver("proxsuite")  # skips if absent
    with pytest.raises(InvalidInputError, match="contradicts warm_start=False"):
        get_solver("proxsuite", warm_start=False, initial_guess="warm_start_with_previous_result")
    with pytest.raises(UnknownNameError, match="no_initial_guess"):
        get_solver("proxsuite", initial_guess="lukewarm")
    with pytest.raises(UnknownNameError, match="eps_abs"):
        get_solver("proxsuite", eps_abz=1e-6)


def test_osqp_checks_its_settings_where_it_is_built(make_solver: MakeSolver) -> None:
    make_solver("osqp")  # skips if absent
    with pytest.raises(UnknownNameError, match="eps_abs"):
        get_solver("osqp", eps_abz=1e-6)
    with pytest.raises(InvalidInputError, match="warm_start"):
        get_solver("osqp", warm_start="yes")
