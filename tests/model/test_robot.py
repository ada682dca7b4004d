"""Kinematics of every robot: DH cross-check, Jacobians, the regressor identity, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rr_toolkit.robots import jaco2 as jaco2_dh
from rr_toolkit.robots.generate_jaco2_urdf import DEFAULT_PATH
from rr_toolkit.robots.generate_jaco2_urdf import main as generate_urdf

import rr_toolkit
from rr_toolkit import InvalidInputError, ModelFileError, Robot, UnknownNameError, load_robot

ROBOTS = rr_toolkit.robot_names()
# Central differences with step 1e-6 on functions with O(1) second derivatives: truncation
# ~1e-12, roundoff ~1e-16/1e-6 = 1e-10; 1e-7 leaves an order of magnitude of margin.
FD_STEP = 1e-6
FD_TOL = 1e-7
# Identities that hold exactly in real arithmetic, evaluated in double precision on O(1) values.
EXACT_TOL = 1e-12


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request: pytest.FixtureRequest) -> Robot:
    return load_robot(request.param)


def random_theta(robot: Robot, rng: np.random.Generator) -> np.ndarray:
    lower = np.where(np.isfinite(robot.joint_limits.lower), robot.joint_limits.lower, -math.pi)
    upper = np.where(np.isfinite(robot.joint_limits.upper), robot.joint_limits.upper, math.pi)
    return rng.uniform(lower, upper)


def dh_position(theta: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Classic DH product T_i = Rz(θ_i) Tz(d_i) Tx(a_i) Rx(α_i), with a = [d1,a2,d3,d4,d5,d6]."""
    d = [row.d for row in jaco2_dh.DH_TABLE]
    a = [row.a for row in jaco2_dh.DH_TABLE]
    d[0], a[1], d[2], d[3], d[4], d[5] = lengths
    T = np.eye(4)
    for i, row in enumerate(jaco2_dh.DH_TABLE):
        c, s = math.cos(theta[i]), math.sin(theta[i])
        ca, sa = math.cos(row.alpha), math.sin(row.alpha)
        T = T @ np.array(
            [
                [c, -s * ca, s * sa, a[i] * c],
                [s, c * ca, -c * sa, a[i] * s],
                [0.0, sa, ca, d[i]],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
    return T[:3, 3]


@pytest.mark.parametrize("params", ["true", "nominal", "firmware"])
def test_jaco2_matches_dh_product(params: str) -> None:
    robot = load_robot("jaco2")
    lengths = robot.parameter_set(params)
    rng = np.random.default_rng(1)
    for _ in range(150):
        theta = rng.uniform(-math.pi, math.pi, 6)
        np.testing.assert_allclose(
            robot.position(theta, lengths), dh_position(theta, lengths), atol=EXACT_TOL, rtol=0
        )


def test_jaco2_parameter_sets_are_the_chapters() -> None:
    robot = load_robot("jaco2")
    assert robot.parameter_names == ("d1", "a2", "d3", "d4", "d5", "d6")
    np.testing.assert_array_equal(robot.true_parameters, jaco2_dh.TRUE_LENGTHS)
    np.testing.assert_array_equal(robot.nominal_parameters, [0.25, 0.2, 0, -0.2, -0.1, -0.2])
    np.testing.assert_allclose(
        robot.position(robot.default_theta), [0.0771, 0.3244, 0.2623], atol=5e-5
    )


def test_committed_urdf_is_the_generators_output(tmp_path) -> None:
    out = tmp_path / "jaco2.urdf"
    assert generate_urdf(["--out", str(out)]) == 0
    assert out.read_text() == DEFAULT_PATH.read_text()


def test_jacobian_matches_central_differences(robot: Robot) -> None:
    rng = np.random.default_rng(2)
    for _ in range(20):
        theta = random_theta(robot, rng)
        params = robot.true_parameters + rng.uniform(-0.05, 0.05, robot.l)
        J = robot.jacobian(theta, params)
        assert J.shape == (3, robot.n)
        fd = np.empty_like(J)
        for k in range(robot.n):
            step = np.zeros(robot.n)
            step[k] = FD_STEP
            fd[:, k] = (
                robot.position(theta + step, params) - robot.position(theta - step, params)
            ) / (2 * FD_STEP)
        np.testing.assert_allclose(J, fd, atol=FD_TOL, rtol=0)


def test_regressor_identity(robot: Robot) -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        theta = random_theta(robot, rng)
        u = rng.normal(size=robot.n)
        a = robot.true_parameters + rng.uniform(-0.1, 0.1, robot.l)
        Y = robot.regressor(theta, u)
        assert Y.shape == (3, robot.l)
        np.testing.assert_allclose(robot.jacobian(theta, a) @ u, Y @ a, atol=EXACT_TOL, rtol=0)


def test_fast_regressor_equals_reference(robot: Robot) -> None:
    rng = np.random.default_rng(4)
    for _ in range(50):
        theta = random_theta(robot, rng)
        u = rng.normal(size=robot.n)
        np.testing.assert_allclose(
            robot.regressor(theta, u), robot.regressor_reference(theta, u), atol=EXACT_TOL, rtol=0
        )


def test_position_is_linear_in_parameters(robot: Robot) -> None:
    rng = np.random.default_rng(5)
    for _ in range(20):
        theta = random_theta(robot, rng)
        a1 = robot.true_parameters + rng.uniform(-0.1, 0.1, robot.l)
        a2 = rng.uniform(-0.3, 0.3, robot.l)
        alpha, beta = rng.normal(size=2)
        np.testing.assert_allclose(
            robot.position(theta, alpha * a1 + beta * a2),
            alpha * robot.position(theta, a1) + beta * robot.position(theta, a2),
            atol=EXACT_TOL,
            rtol=0,
        )


def test_jaco2_d1_column_is_identically_zero() -> None:
    """d1 translates along joint 1's axis: it shifts the whole workspace (SPEC §1)."""
    robot = load_robot("jaco2")
    rng = np.random.default_rng(6)
    for _ in range(50):
        Y = robot.regressor(rng.uniform(-3, 3, 6), rng.normal(size=6))
        assert np.all(Y[:, 0] == 0.0)
        assert np.linalg.norm(Y[:, 1:]) > 1e-3


def test_estimated_model_is_separate_from_the_plant() -> None:
    robot = load_robot("jaco2")
    theta = robot.default_theta
    x_true = robot.position(theta)
    estimate = robot.model(robot.nominal_parameters)
    x_nominal = estimate.position(theta)
    estimate.set_parameters(robot.nominal_parameters + 0.05)
    assert np.linalg.norm(estimate.position(theta) - x_nominal) > 1e-3
    np.testing.assert_array_equal(robot.position(theta), x_true)
    np.testing.assert_array_equal(robot.true_model.parameters, robot.true_parameters)
    # A query with explicit params leaves the true model untouched as well.
    robot.position(theta, robot.nominal_parameters)
    np.testing.assert_array_equal(robot.position(theta), x_true)


def test_perturbed_draws_true_parameters_around_the_urdf() -> None:
    robot = load_robot("panda")
    one = robot.perturbed(0.01, seed=7)
    again = robot.perturbed(0.01, seed=7)
    other = robot.perturbed(0.01, seed=8)
    np.testing.assert_array_equal(one.true_parameters, again.true_parameters)
    assert not np.array_equal(one.true_parameters, other.true_parameters)
    deviation = one.true_parameters - robot.urdf_parameters
    assert 0.003 < deviation.std() < 0.03
    np.testing.assert_array_equal(one.nominal_parameters, robot.nominal_parameters)
    theta = robot.default_theta
    assert np.linalg.norm(one.position(theta) - robot.position(theta)) > 1e-4


def test_continuous_joints_take_plain_angles() -> None:
    robot = load_robot("kinova")  # three continuous joints: Pinocchio nq = 9, nv = 6
    assert robot.n == 6
    theta = robot.default_theta
    turned = theta.copy()
    turned[0] += 2 * math.pi
    np.testing.assert_allclose(robot.position(turned), robot.position(theta), atol=EXACT_TOL)
    assert np.isinf(robot.joint_limits.lower[0]) and np.isfinite(robot.joint_limits.lower[1])


def test_limits_come_from_the_urdf() -> None:
    panda = load_robot("panda")
    np.testing.assert_allclose(panda.speed_limits.upper, [2.175] * 4 + [2.61] * 3)
    np.testing.assert_allclose(panda.joint_limits.upper[3], -0.0698)
    np.testing.assert_allclose(load_robot("jaco2").speed_limits.upper, 2.0)


# ------------------------------------------------------------------------------- bad input
def test_unknown_robot_lists_the_valid_ones() -> None:
    with pytest.raises(UnknownNameError, match="jaco2, kinova, panda"):
        load_robot("ur5")


def test_unknown_frame_lists_the_frames() -> None:
    with pytest.raises(UnknownNameError, match="end_effector"):
        Robot.from_urdf(DEFAULT_PATH, "tool0")


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda r: r.position([0.1, 0.2]), "must have 6 entries, got 2"),
        (lambda r: r.jacobian([0, 0, 0, 0, 0, float("nan")]), "non-finite"),
        (lambda r: r.position(np.zeros((2, 3))), "1-D"),
        (lambda r: r.regressor(np.zeros(6), [0, 0, float("inf"), 0, 0, 0]), "non-finite"),
        (lambda r: r.position(np.zeros(6), params=[0.1]), "l=6 parameters"),
        (lambda r: r.position("abc"), "vector of numbers"),
        (lambda r: r.parameter_set("calibrated"), "firmware, nominal, true"),
        (lambda r: r.perturbed(-1.0, 0), "sigma_m"),
    ],
)
def test_bad_vectors_raise_clear_errors(call, message: str) -> None:
    with pytest.raises(rr_toolkit.RRToolkitError, match=message):
        call(load_robot("jaco2"))


def test_invalid_input_is_also_a_value_error() -> None:
    with pytest.raises(ValueError):
        load_robot("jaco2").position([1.0])
    assert issubclass(InvalidInputError, rr_toolkit.RRToolkitError)


def test_missing_urdf(tmp_path) -> None:
    with pytest.raises(ModelFileError, match="not found"):
        Robot.from_urdf(tmp_path / "nothing.urdf", "ee")


def test_malformed_xml(tmp_path) -> None:
    path = tmp_path / "broken.urdf"
    path.write_text("<robot name='x'><link name='a'></robot")
    with pytest.raises(ModelFileError, match="not well-formed"):
        Robot.from_urdf(path, "a")


def test_xml_that_is_not_a_urdf(tmp_path) -> None:
    path = tmp_path / "odd.urdf"
    path.write_text(
        "<robot name='x'><joint name='j' type='revolute'><parent link='a'/></joint></robot>"
    )
    with pytest.raises(ModelFileError, match="Pinocchio cannot read"):
        Robot.from_urdf(path, "a")


def test_regressor_transpose_times_is_y_transpose_e(robot: Robot) -> None:
    rng = np.random.default_rng(9)
    for _ in range(20):
        theta, u, e = random_theta(robot, rng), rng.normal(size=robot.n), rng.normal(size=3)
        np.testing.assert_allclose(
            robot.regressor_transpose_times(theta, u, e),
            robot.regressor(theta, u).T @ e,
            atol=EXACT_TOL,
            rtol=0,
        )


def test_buffers_do_not_leak_between_robots_and_sizes() -> None:
    """Reused q/v buffers: interleaving robots and configurations changes no answer."""
    rng = np.random.default_rng(10)
    robots = [load_robot(name) for name in ROBOTS]
    cases = [(r, random_theta(r, rng), rng.normal(size=r.n)) for r in robots for _ in range(5)]
    first = [(r.jacobian(t), r.regressor(t, u), r.position(t)) for r, t, u in cases]
    for (r, t, u), (J, Y, x) in zip(reversed(cases), reversed(first), strict=True):
        np.testing.assert_array_equal(r.jacobian(t), J)
        np.testing.assert_array_equal(r.regressor(t, u), Y)
        np.testing.assert_array_equal(r.position(t), x)


# ------------------------------------------------------------------------------- dynamics
def test_jaco2_carries_the_documented_inertias_and_efforts() -> None:
    robot = load_robot("jaco2")
    model = robot.dynamics_model(robot.true_parameters)
    inertias = model.model.inertias
    for i, body in enumerate(jaco2_dh.LINK_INERTIAS, start=1):
        # Pinocchio rebuilds the inertia from the URDF's values: a few ulps of O(0.1) numbers.
        assert inertias[i].mass == pytest.approx(body.mass_kg, abs=EXACT_TOL)
        np.testing.assert_allclose(inertias[i].lever, body.com_m, atol=EXACT_TOL, rtol=0)
        np.testing.assert_allclose(
            np.diag(inertias[i].inertia), body.principal_kg_m2, atol=EXACT_TOL, rtol=0
        )
    np.testing.assert_array_equal(model.effort_limits_Nm, [40, 80, 40, 20, 20, 20])
    assert np.all(np.isinf(robot.joint_limits.upper))  # still continuous joints


def test_every_robot_has_mass_on_every_moving_link(robot: Robot) -> None:
    model = robot.dynamics_model(robot.true_parameters)
    masses = [model.model.inertias[j].mass for j in range(1, model.model.njoints)]
    assert min(masses) > 0, masses
    assert np.all(np.isfinite(model.effort_limits_Nm))
    # M(θ) is positive definite wherever the arm is: every link has inertia about its joint.
    rng = np.random.default_rng(12)
    for _ in range(10):
        assert np.linalg.eigvalsh(model.mass_matrix(random_theta(robot, rng))).min() > 0


def test_dynamics_model_carries_the_given_placements(robot: Robot) -> None:
    rng = np.random.default_rng(13)
    params = robot.true_parameters + rng.uniform(-0.02, 0.02, robot.l)
    theta = random_theta(robot, rng)
    model = robot.dynamics_model(params)
    np.testing.assert_array_equal(model.position(theta), robot.position(theta, params))
    np.testing.assert_array_equal(robot.true_model.parameters, robot.true_parameters)
    with pytest.raises(InvalidInputError, match="parameters"):
        robot.dynamics_model(params[:-1])
