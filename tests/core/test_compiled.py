"""Every numba-compiled kernel equals its NumPy reference (the readable code it replaces).

Where the two do the same operations in the same order the answers agree to round-off
(1e-12, relative to the size of the numbers); where they cannot (a different summation order
repeated over many steps, a Cholesky solve where the reference uses LU) the tolerance is
derived next to the test.  Over the seeded QP family (conftest ``family``), both uses of the
RNN and its three integrators, the exact solver's statuses and answers, the infeasibility
margin and the controller's arithmetic (the compiled box least squares of rr_toolkit/qp/boxqp.py
is held to its reference in tests/qp/test_kernels.py).
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from rr_toolkit.solvers import _rnn_kernels
from rr_toolkit.solvers.exact import ExactSolver, _pdas3, _pdas_np
from rr_toolkit.solvers.rnn import INTEGRATORS, RNNSolver
from tolerances import CORRECTNESS_TIME_LIMIT_S

from rr_toolkit.core.compiled import (
    adaptation_step,
    adaptation_step_reference,
    columns_times,
    columns_times_reference,
    cos_sin_reference,
    euler_step_reference,
    finite_reference,
    in_range_reference,
    kernel,
    scatter_reference,
    task_velocity,
    task_velocity_reference,
    velocity_box,
)
from rr_toolkit.core.errors import UnknownNameError
from rr_toolkit.model.definition import Limits
from rr_toolkit.model.registry import load_robot
from rr_toolkit.qp import _box_kernels
from rr_toolkit.qp.families import FamilyQP
from rr_toolkit.qp.kernels import infeasibility_margin_arrays, infeasibility_margin_compiled
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.problem import velocity_box as velocity_box_reference
from rr_toolkit.qp.result import SolveResult

EPS = float(np.finfo(float).eps)

#: Same operations, same order up to the summation order of dot products of length ≤ n + m:
#: differences of a few ulp of the largest number involved.
SAME_OPS = 1e-12


def _scale(*arrays: np.ndarray) -> float:
    return max(1.0, *(float(np.max(np.abs(a))) for a in arrays))


# ----------------------------------------------------------------------------------- RNN
def _rnn_pair(**settings: object) -> tuple[RNNSolver, RNNSolver]:
    settings.setdefault("time_limit", CORRECTNESS_TIME_LIMIT_S)  # converge use: the answer
    return RNNSolver(kernel="compiled", **settings), RNNSolver(kernel="numpy", **settings)


def _assert_same_result(a: SolveResult, b: SolveResult, tol: float, label: str) -> None:
    assert a.lam is not None and b.lam is not None, label
    assert a.status is b.status, label
    assert a.iterations == b.iterations, label
    np.testing.assert_allclose(a.u, b.u, rtol=0, atol=tol, err_msg=label)
    np.testing.assert_allclose(a.lam, b.lam, rtol=0, atol=tol, err_msg=label)
    kkt_a, kkt_b = a.extras["kkt_residual"], b.extras["kkt_residual"]
    assert abs(kkt_a - kkt_b) <= tol, label


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_rnn_track_use_equals_the_numpy_reference(family: list[FamilyQP], integrator: str) -> None:
    """Three periods of 4 steps each, the state carried between calls, on every family QP."""
    for item in family:
        compiled, reference = _rnn_pair(integrator=integrator, step_s=2.5e-4)
        for _ in range(3):
            a, b = compiled.solve(item.qp), reference.solve(item.qp)
            tol = SAME_OPS * _scale(b.u, b.lam)
            _assert_same_result(a, b, tol, f"{item.label} {integrator}")
        assert b.iterations == 4


#: Converge use on every 4th family QP (all four categories, both robots), 1,500 steps at most.
CONVERGE_CAP = 1500


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_rnn_converge_use_equals_the_numpy_reference(
    family: list[FamilyQP], integrator: str
) -> None:
    """Same stopping step, same answer to a tolerance that grows with the step count.

    Per step the two kernels round the same operations in a different order (dot products of
    length ≤ n + m): a difference of at most (n + m)·ε·(1 + ‖ξ‖∞) per step.  The integrator
    is stable at these steps (|R(τs)| ≤ 1 on every mode, see rnn.max_stable_step) and the
    projection is non-expansive, so earlier differences are not amplified: after N steps the
    difference is ≤ N·(n + m)·ε·(1 + ‖ξ‖∞).  (Measured: below 0.5 % of that bound.)
    """
    for item in family[::4]:
        compiled, reference = _rnn_pair(
            integrator=integrator, mode="converge", max_steps=CONVERGE_CAP, check_every=10
        )
        a, b = compiled.solve(item.qp), reference.solve(item.qp)
        steps = max(1, b.iterations)
        tol = steps * (item.qp.n + item.qp.m) * EPS * (1.0 + _scale(b.u, b.lam))
        _assert_same_result(a, b, tol, f"{item.label} {integrator}")


def test_rnn_with_diagonal_weights_equals_the_numpy_reference(family: list[FamilyQP]) -> None:
    rng = np.random.default_rng(3)
    for item in [f for f in family if f.category == "box_active"][::6]:
        qp = item.qp
        weights = rng.uniform(0.5, 2.0, qp.n)
        weighted = VelocityQP(qp.J, qp.b, qp.lb, qp.ub, weights=weights)
        for mode in ("track", "converge"):
            compiled, reference = _rnn_pair(mode=mode, max_steps=CONVERGE_CAP)
            a, b = compiled.solve(weighted), reference.solve(weighted)
            steps = max(1, b.iterations)
            tol = steps * (qp.n + qp.m) * EPS * (1.0 + _scale(b.u, b.lam))
            _assert_same_result(a, b, tol, f"{item.label} {mode}")


def test_rnn_kernel_integrator_codes_follow_the_integrator_names() -> None:
    codes = (_rnn_kernels.EULER, _rnn_kernels.HEUN, _rnn_kernels.RK4)
    assert [INTEGRATORS[c] for c in codes] == ["euler", "heun", "rk4"]


# --------------------------------------------------------------------------------- exact
def _newton_tols(qp: VelocityQP, u: np.ndarray, lam: np.ndarray) -> tuple[float, float]:
    """Tolerances on (u, λ) between two factorisations of the same semismooth Newton step.

    λ solves ``H λ = r`` with ``H = J_F J_Fᵀ`` on the free set F.  A backward-stable solve
    gives ``(H + δH) λ̃ = r`` with ‖δH‖ ≤ c·ε·‖H‖, so ``λ̃ − λ = −H⁻¹ δH λ̃``: ≤ c·κ·ε·‖λ‖
    (κ = κ(H), up to 1e12 for the near-singular category: the hot path's pivot limit).
    ``u_F = −J_Fᵀλ`` sees it through ``J_Fᵀ H⁻¹`` (norm 1/σ_min) with ‖λ‖ ≤ ‖u‖/σ_min:
    ≤ c·κ·ε·‖u‖.  c = m (the length of the factorised system); never below SAME_OPS.
    """
    free = (u > qp.lb) & (u < qp.ub)
    JF = qp.J[:, free]
    kappa = float(np.linalg.cond(JF @ JF.T)) if free.sum() >= qp.m else 1.0
    rel = max(SAME_OPS, qp.m * kappa * EPS)
    return rel * _scale(u), rel * _scale(lam)


def test_exact_statuses_and_answers_equal_the_reference(family: list[FamilyQP]) -> None:
    """Same status, same path, same u (1e-12) on every family QP, warm and cold."""
    for warm in (True, False):
        compiled = ExactSolver(kernel="compiled", warm_start=warm)
        reference = ExactSolver(kernel="numpy", warm_start=warm)
        for item in family + family[::-1]:  # the second pass starts from other patterns
            a, b = compiled.solve(item.qp), reference.solve(item.qp)
            assert a.status is b.status, item.label
            assert a.extras.get("path") == b.extras.get("path"), item.label
            assert a.iterations == b.iterations, item.label
            if item.feasible:
                assert a.lam is not None and b.lam is not None, item.label
                np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-12, err_msg=item.label)
                tol = _newton_tols(item.qp, b.u, b.lam)[1]
                np.testing.assert_allclose(a.lam, b.lam, rtol=0, atol=tol, err_msg=item.label)
            else:
                assert np.isnan(a.u).all() and np.isnan(b.u).all()


def _pdas_case(
    qp: VelocityQP, start: list[int]
) -> tuple[tuple[np.ndarray, np.ndarray], tuple[int, float], np.ndarray]:
    m, n = qp.m, qp.n
    s = np.array(start, dtype=np.int64)
    u, lam = np.empty(n), np.empty(m)
    out = _box_kernels.pdas(
        qp.J, qp.b, qp.lb, qp.ub, s, 20, 1e-12, np.empty((m, m)), np.empty(m), u, lam
    )
    return (u, lam), out, s


def test_pdas_kernel_equals_both_references_from_the_same_start(family: list[FamilyQP]) -> None:
    """m = 3 against ``_pdas3`` and ``_pdas_np``; success, iterations, u, λ, final pattern."""
    for item in family:
        qp = item.qp
        for start in ([0] * qp.n, [1] * qp.n):
            (u, lam), (iterations, res), s = _pdas_case(qp, start)
            cols, b, lo, hi = (a.tolist() for a in (qp.J.T, qp.b, qp.lb, qp.ub))
            three = _pdas3(cols, b, lo, hi, list(start), 20, 1e-12)
            vectorised = _pdas_np(qp.J, qp.b, qp.lb, qp.ub, np.array(start), 20, 1e-12)
            # _pdas3 does the same operations (Cholesky by hand); _pdas_np factorises by LAPACK
            u_tol, lam_tol = _newton_tols(qp, u, lam)
            same = (SAME_OPS * _scale(u), SAME_OPS * _scale(lam))
            for found, (ut, lt) in ((three, same), (vectorised, (u_tol, lam_tol))):
                assert (iterations > 0) == (found is not None), item.label
                if found is not None:
                    assert found[2] == iterations, item.label
                    np.testing.assert_allclose(u, found[0], rtol=0, atol=ut, err_msg=item.label)
                    np.testing.assert_allclose(lam, found[1], rtol=0, atol=lt)
                    # ‖Ju − b‖∞ at two u that far apart: ≤ ‖J‖∞ times as far apart
                    assert abs(found[3] - res) <= ut * _scale(np.abs(qp.J).sum(axis=1))


@pytest.mark.parametrize("m", [1, 2, 4, 6])
def test_exact_other_task_sizes_equal_the_reference(m: int) -> None:
    rng = np.random.default_rng(m)
    compiled, reference = ExactSolver(kernel="compiled"), ExactSolver(kernel="numpy")
    for _ in range(20):
        J = rng.normal(size=(m, 7))
        u0 = rng.uniform(-1, 1, 7) * 0.95
        qp = VelocityQP(J, J @ u0, -np.ones(7), np.ones(7))
        a, b = compiled.solve(qp), reference.solve(qp)
        assert a.status is b.status and a.iterations == b.iterations
        np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-12)


def test_exact_diagonal_weights_equal_the_reference(family: list[FamilyQP]) -> None:
    rng = np.random.default_rng(5)
    compiled, reference = ExactSolver(kernel="compiled"), ExactSolver(kernel="numpy")
    for item in family[::5]:
        qp = item.qp
        weighted = VelocityQP(qp.J, qp.b, qp.lb, qp.ub, weights=rng.uniform(0.2, 5.0, qp.n))
        a, b = compiled.solve(weighted), reference.solve(weighted)
        assert a.status is b.status, item.label
        if item.feasible:
            np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-12, err_msg=item.label)


def test_kernel_setting_is_checked_where_the_solver_is_built() -> None:
    with pytest.raises(UnknownNameError, match="numpy"):
        ExactSolver(kernel="fortran")
    with pytest.raises(UnknownNameError, match="compiled"):
        RNNSolver(kernel="fortran")


# ------------------------------------------------------------------------------ margin
def test_infeasibility_margin_equals_the_reference(family: list[FamilyQP]) -> None:
    rng = np.random.default_rng(2)
    for item in family:
        qp = item.qp
        d = np.asarray(rng.normal(size=qp.m))
        a = infeasibility_margin_compiled(qp.J, qp.b, qp.lb, qp.ub, d)
        b = infeasibility_margin_arrays(qp.J, qp.b, qp.lb, qp.ub, d)
        scale = float(np.abs(d) @ np.abs(qp.b) + np.abs(qp.J.T @ d) @ np.abs(qp.ub))
        assert abs(a - b) <= SAME_OPS * max(1.0, scale), item.label


# ----------------------------------------------------------------- controller arithmetic
@pytest.mark.parametrize("rho", [1.0, 0.6])
def test_task_velocity_equals_the_reference(rho: float) -> None:
    rng = np.random.default_rng(4)
    for _ in range(50):
        x_d, x, xd_dot = rng.normal(size=(3, 3)) * 0.3
        x[0] = x_d[0]  # e = 0 exactly on one axis: sgn(0) = 0
        e_a, b_a = task_velocity(x_d, x, xd_dot, 8.0, rho)
        e_b, b_b = task_velocity_reference(x_d, x, xd_dot, 8.0, rho)
        np.testing.assert_array_equal(e_a, e_b)  # one subtraction: bit for bit
        np.testing.assert_allclose(b_a, b_b, rtol=0, atol=SAME_OPS * _scale(b_b))
        assert b_a[0] == xd_dot[0]


@pytest.mark.parametrize("name", ["jaco2", "panda"])
def test_adaptation_step_equals_the_reference_on_the_regressor(name: str) -> None:
    """With dJ from Pinocchio (the regressor's), and against ``Y(θ, u)ᵀ e`` itself."""
    robot = load_robot(name)
    regressor = robot._regressor
    rng = np.random.default_rng(6)
    dt_gamma = 1e-3 * rng.uniform(0.1, 1.0, robot.l)
    for _ in range(20):
        theta = rng.uniform(-2, 2, robot.n)
        u, e = rng.uniform(-1, 1, robot.n), rng.normal(size=3) * 1e-2
        dJ = regressor._dJ(theta, u)
        a = robot.nominal_parameters.copy()
        b = a.copy()
        adaptation_step(a, dt_gamma, dJ, regressor._param_v, e)
        adaptation_step_reference(b, dt_gamma, dJ, regressor._param_v, e)
        np.testing.assert_allclose(a, b, rtol=0, atol=SAME_OPS * _scale(b))
        expected = robot.nominal_parameters - dt_gamma * (robot.regressor(theta, u).T @ e)
        np.testing.assert_allclose(a, expected, rtol=0, atol=SAME_OPS * _scale(b))
        assert np.max(np.abs(a - robot.nominal_parameters)) > 0.0


@pytest.mark.parametrize("name", ["jaco2", "panda"])
def test_velocity_box_equals_the_reference(name: str) -> None:
    """Bit for bit (the same max/min/clip on the same numbers), with the robot's own angle
    limits (the JACO2's are infinite) and with finite ones (±π where infinite) crossed by up
    to 1 rad, so that empty boxes (collapsed onto one speed) occur."""
    robot = load_robot(name)
    speed, own = robot.speed_limits, robot.joint_limits
    finite = Limits(
        np.where(np.isfinite(own.lower), own.lower, -np.pi),
        np.where(np.isfinite(own.upper), own.upper, np.pi),
    )
    rng = np.random.default_rng(9)
    collapsed = 0
    for joints in (own, finite):
        for _ in range(100):
            theta = rng.uniform(finite.lower - 1.0, finite.upper + 1.0)
            alpha = float(rng.uniform(0.5, 20.0))
            box = velocity_box(theta, speed.lower, speed.upper, joints.lower, joints.upper, alpha)
            reference = velocity_box_reference(theta, speed, joints, alpha)
            np.testing.assert_array_equal(box[0], reference[0])
            np.testing.assert_array_equal(box[1], reference[1])
            collapsed += int(np.sum(box[0] == box[1]))
    assert collapsed > 0  # the empty-box branch was exercised


@pytest.mark.parametrize("name", ["jaco2", "panda"])
def test_columns_times_and_the_live_dJ_equal_the_regressor(name: str) -> None:
    """Yᵀe from Pinocchio's dJ, compiled, equals its reference and ``Y(θ, u)ᵀ e`` formed from
    a fresh regressor; the dJ the robot hands out is the live matrix of the latest call."""
    robot = load_robot(name)
    rng = np.random.default_rng(11)
    for _ in range(20):
        theta = rng.uniform(-2, 2, robot.n)
        u, e = rng.uniform(-1, 1, robot.n), rng.normal(size=3) * 1e-2
        dJ, columns = robot.regressor_time_variation(theta, u)
        a = columns_times(dJ, columns, e)
        b = columns_times_reference(dJ, columns, e)
        np.testing.assert_allclose(a, b, rtol=0, atol=SAME_OPS * _scale(b))
        formed = robot.regressor(theta, u)  # the compiled chain's: 1e-16 from Pinocchio's
        np.testing.assert_allclose(dJ[:3, columns], formed, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a, formed.T @ e, rtol=0, atol=1e-12 * _scale(b))
        np.testing.assert_array_equal(robot.regressor_transpose_times(theta, u, e), a)
        again, _ = robot.regressor_time_variation(-theta, u)  # a second Pinocchio call
        np.testing.assert_array_equal(dJ, again)  # dJ is the live matrix: it holds its values


def test_cos_sin_equals_the_reference_and_the_angle_map() -> None:
    rng = np.random.default_rng(12)
    cos_sin = kernel("cos_sin")
    for start, stride, n in ((0, 2, 6), (1, 3, 4), (0, 2, 1)):
        theta = rng.uniform(-7, 7, n)
        a, b = np.zeros(start + stride * n + 1), np.zeros(start + stride * n + 1)
        cos_sin(theta, a, start, stride)
        cos_sin_reference(theta, b, start, stride)
        np.testing.assert_allclose(a, b, rtol=0, atol=2 * EPS)  # libm vs NumPy's cos/sin
    robot = load_robot("jaco2")  # every joint continuous: the compiled map
    model = robot.model()
    theta = rng.uniform(-3, 3, robot.n)
    q = model.configuration(theta)
    np.testing.assert_allclose(q[0::2], np.cos(theta), rtol=0, atol=2 * EPS)
    np.testing.assert_allclose(q[1::2], np.sin(theta), rtol=0, atol=2 * EPS)


def test_scatter_equals_the_reference() -> None:
    rng = np.random.default_rng(13)
    scatter = kernel("scatter")
    values = rng.normal(size=7)
    first_at = np.array([[0, 12, 25, 38], [3, 0, 6, 1]], dtype=np.int64)
    second_at = np.array([[2, 0, 1], [2, 5, 4]], dtype=np.int64)
    out = [np.zeros(40), np.zeros(3), np.zeros(7)]
    ref = [np.zeros(40), np.zeros(3), np.zeros(7)]
    scatter(values, out[0], first_at, out[1], second_at, out[2])
    scatter_reference(values, [(ref[0], first_at), (ref[1], second_at)], ref[2])
    for a, b in zip(out, ref, strict=True):
        np.testing.assert_array_equal(a, b)  # stores only: bit for bit
    assert np.count_nonzero(out[0]) == 4 and np.array_equal(out[2], values)


@pytest.mark.parametrize("name", ["jaco2", "kinova", "panda"])
def test_the_compiled_parameter_write_equals_one_store_per_parameter(name: str) -> None:
    """The placements' blocks hold every parameter where Pinocchio's own accessors read it."""
    robot = load_robot(name)
    compiled_model, plain = robot.model(), robot.model()
    assert compiled_model._blocks is not None  # every shipped robot takes the compiled write
    plain._blocks = None  # the plain stores: one per parameter
    rng = np.random.default_rng(14)
    for _ in range(5):
        params = robot.nominal_parameters + rng.normal(0, 0.02, robot.l)
        compiled_model.set_parameters(params)
        plain.set_parameters(params)
        np.testing.assert_array_equal(compiled_model.parameters, params)
        model = compiled_model._model
        for c, slot in enumerate(compiled_model._slots):
            placement = (
                model.frames[slot.index].placement
                if slot.is_frame
                else model.jointPlacements[slot.index]
            )
            assert placement.translation[slot.axis] == params[c]
        theta = rng.uniform(-2, 2, robot.n)
        np.testing.assert_array_equal(compiled_model.jacobian(theta), plain.jacobian(theta))
        np.testing.assert_array_equal(compiled_model.position(theta), plain.position(theta))


def test_euler_step_equals_the_reference_and_the_plant() -> None:
    from rr_toolkit.loop.kinematic_plant import KinematicPlant

    rng = np.random.default_rng(15)
    step = kernel("euler_step")
    theta, u = rng.normal(size=6), rng.normal(size=6)
    v_a, v_b, theta_a, theta_b = np.zeros(6), np.zeros(6), theta.copy(), theta.copy()
    step(theta_a, u, 1e-3, v_a)
    euler_step_reference(theta_b, u, 1e-3, v_b)
    np.testing.assert_array_equal(theta_a, theta_b)
    np.testing.assert_array_equal(v_a, v_b)
    robot = load_robot("jaco2")
    plant = KinematicPlant(robot)
    plant.reset(theta)
    strided = np.repeat(u, 2)[::2]  # float64, not contiguous: the kernel takes it as it is
    for command in (u, strided, u.astype(np.float32)):  # float32 is converted first
        expected = plant.theta + np.asarray(command, dtype=float) * 1e-3
        np.testing.assert_array_equal(plant.step(command, 1e-3), expected)
        np.testing.assert_array_equal(plant.velocity, np.asarray(command, dtype=float))
    returned = plant.step(u, 1e-3)
    held = returned.copy()
    returned += 1.0  # the state is updated in place: what step returns must be a copy
    np.testing.assert_array_equal(plant.theta, held)


def test_in_range_equals_the_reference_at_its_edges() -> None:
    inside = kernel("in_range")
    a0 = np.array([0.1, -0.2])
    base = (np.zeros(3), np.zeros(3), a0.copy())
    cases = [base]
    for which, index, value in (
        (0, 1, 5.0),  # θ at the limit: inside
        (0, 1, 5.0 + 1e-9),
        (1, 2, -2.0),  # u at the limit: inside
        (1, 0, 2.0 + 1e-9),
        (2, 0, 0.1 + 1.0),  # â drift at the limit: inside
        (2, 1, -0.2 - 1.0 - 1e-9),
        (0, 0, np.nan),
        (1, 1, np.inf),
        (2, 0, np.nan),
    ):
        case = [arr.copy() for arr in base]
        case[which][index] = value
        cases.append(tuple(case))
    answers = []
    for theta, u, a_hat in cases:
        limits = np.array([1.0, 5.0, 2.0])  # |â − a⁰|, |θ|, |u|
        got = inside(theta, u, a_hat, a0, limits)
        assert got == in_range_reference(theta, u, a_hat, a0, limits)
        answers.append(got)
    assert answers == [True, True, False, True, False, True, False, False, False, False]


def test_finite_equals_the_reference() -> None:
    """The public step's check of its measurements: any NaN or ±inf in any of the four."""
    finite = kernel("finite")
    base = [np.linspace(-1.0, 1.0, 6), np.ones(3), np.zeros(3), np.full(3, -2.0)]
    answers = []
    for which, value in [(None, 0.0), (0, 1.7e308), (3, -1.7e308)] + [
        (which, value) for which in range(4) for value in (np.nan, np.inf, -np.inf)
    ]:
        case = [arr.copy() for arr in base]
        if which is not None:
            case[which][-1] = value
        got = finite(*case)
        assert got == finite_reference(*case)
        answers.append(got)
    assert answers == [True, True, True] + [False] * 12


# ------------------------------------------------------------------------- lazy import
def test_numba_is_not_imported_until_a_compiled_kernel_runs() -> None:
    code = (
        "import sys\n"
        "import rr_toolkit.cli\n"
        "from rr_toolkit.qp.registry import get_solver, known_solvers\n"
        "known_solvers(); get_solver('rnn'); get_solver('exact')\n"
        "from rr_toolkit.loop.scenarios import load_scenario\n"
        "robot = load_scenario('circle').build_robot(); robot.model(robot.nominal_parameters)\n"
        "assert 'numba' not in sys.modules, 'numba imported at start-up'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
