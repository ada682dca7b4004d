"""The joint servo laws (rr_toolkit.loop.servo): modes at the design bandwidth at any pose, the
implicit step, the saturation that scales the whole demand, and the legacy design's failure."""

from __future__ import annotations

import math

import numpy as np
import pytest

import rr_toolkit
from rr_toolkit.loop.dynamic_plant import DynamicPlant
from rr_toolkit.loop.servo import (
    ComputedTorqueServo,
    implicit_acceleration,
    legacy_gains,
    saturation_scale,
    servo_gains,
)
from rr_toolkit.model.registry import load_robot
from rr_toolkit.model.robot import Robot

ROBOTS = rr_toolkit.robot_names()
DT_S = 1e-3


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request: pytest.FixtureRequest) -> Robot:
    return load_robot(request.param)


def _linearised_loop(robot: Robot, theta: np.ndarray, torque: object) -> np.ndarray:
    """The 2n×2n Jacobian of (θ̇, z) ↦ (θ̈, ż) at rest (u = 0, z = ∫(u − θ̇)), θ frozen.

    θ̈ is the TRUE arm's ABA under ``torque(v, z)``; central differences with step 1e-6
    (truncation ~ 1e-12·|f'''|, roundoff ~ 1e-16/1e-6: both far under the tolerances below).
    """
    true = robot.dynamics_model(robot.true_parameters)
    n = robot.n

    def field(x: np.ndarray) -> np.ndarray:
        v, z = x[:n], x[n:]
        tau = torque(v, z)  # type: ignore[operator]
        return np.concatenate([true.forward_dynamics(theta, v, tau), -v])

    jac = np.zeros((2 * n, 2 * n))
    step = 1e-6
    for i in range(2 * n):
        dx = np.zeros(2 * n)
        dx[i] = step
        jac[:, i] = (field(dx) - field(-dx)) / (2 * step)
    return jac


@pytest.mark.parametrize("bandwidth_hz", [5.0, 30.0, 500.0])
def test_every_mode_sits_at_the_design_bandwidth_at_random_poses(
    robot: Robot, bandwidth_hz: float
) -> None:
    """With M̂ = M every one of the 2n modes is the critically damped pole −ω (ζ = 1).

    The pole is double per joint (a Jordan block), so its computed eigenvalues spread as the
    square root of the Jacobian's error (~1e-10 relative here): the eigenvalue check allows
    2e-3, and the stronger check is that (A + ωI)² vanishes (to 1e-4 ω²), which holds only if
    every mode is at −ω (in the scaled state (θ̇, ωz)).  The servo's implicit step is taken
    with h = 1e-9 s, i.e. the continuous law K_v e + K_i z (it differs by h·K_v ≤ 7e-6
    relative, plus eps/(h·K_v) ≤ 4e-6 of cancellation: both under the tolerances).
    """
    omega = 2.0 * math.pi * bandwidth_hz
    model = robot.dynamics_model(robot.true_parameters)
    servo = ComputedTorqueServo(model, bandwidth_hz, 1.0, np.full(robot.n, np.inf))
    rng = np.random.default_rng(7)
    zero = np.zeros(robot.n)
    for _ in range(4):
        theta = rng.uniform(-math.pi, math.pi, robot.n)
        jac = _linearised_loop(
            robot,
            theta,
            lambda v, z: servo.torque(theta, v, zero, z, 1e-9)[0],  # noqa: B023
        )
        eigenvalues = np.linalg.eigvals(jac)
        np.testing.assert_allclose(eigenvalues, -omega, rtol=2e-3)
        # In the scaled state (θ̇, ωz) every entry of A is O(ω), so its error is relative.
        scale = np.concatenate([np.ones(robot.n), np.full(robot.n, omega)])
        shifted = scale[:, None] * jac / scale[None, :] + omega * np.eye(2 * robot.n)
        assert np.max(np.abs(shifted @ shifted)) <= 1e-4 * omega**2


def test_the_legacy_design_puts_a_mode_far_below_its_bandwidth() -> None:
    """The same check fails for the former per-joint PI: a slow, badly damped wrist mode.

    Issue 24 measured, at jaco2's θ(0) and 20 Hz: a 2.6 Hz mode with damping ratio 0.13.
    """
    robot = load_robot("jaco2")
    theta = robot.default_theta
    kp, ki = legacy_gains(robot, 20.0)
    jac = _linearised_loop(robot, theta, lambda v, z: -kp * v + ki * z)
    eigenvalues = np.linalg.eigvals(jac)
    slowest = eigenvalues[np.argmin(np.abs(eigenvalues))]
    frequency_hz = abs(slowest) / (2.0 * math.pi)
    damping = -slowest.real / abs(slowest)
    assert frequency_hz == pytest.approx(2.6, abs=0.1)
    assert damping == pytest.approx(0.13, abs=0.01)


def _recursion(error0: np.ndarray, kv: float, ki: float, h: float, steps: int) -> np.ndarray:
    """e_k of the backward-Euler servo from e₀ with z₀ = 0 (the law in closed form)."""
    e, z = error0.copy(), np.zeros_like(error0)
    out = np.empty((steps, error0.size))
    for k in range(steps):
        e = (e - h * ki * z) / (1.0 + h * kv + h * h * ki)
        z = z + h * e
        out[k] = e
    return out


@pytest.mark.parametrize("bandwidth_hz", [30.0, 500.0, 5000.0])
def test_the_plant_follows_the_decoupled_implicit_servo_at_any_pose(
    robot: Robot, bandwidth_hz: float
) -> None:
    """With the true model, θ̇ of the whole arm equals the per-joint recursion, to roundoff.

    τ = M(θ)a + h(θ, θ̇) makes ABA return θ̈ = a exactly, whatever θ and the coupling, so the
    velocity error after a step of u is the backward-Euler recursion of ë + 2ωė + ω²e = 0 on
    every joint: 1e-9 rad/s covers ABA's roundoff (~cond(M)·eps·|τ| / λ_min(M) per step,
    about 1e-12 rad/s² here) over the 2000 steps.  At 500 Hz and 10 kHz, h·ω = 0.31; at 5 kHz,
    h·ω = 3.1, where forward Euler (|1 − hω| > 1) would diverge: the implicit step does not.
    """
    plant = DynamicPlant(  # no friction: the servo's model has none (panda's URDF has 0.003)
        robot,
        bandwidth_hz=bandwidth_hz,
        gravity="true",
        torque_limits="none",
        inner_rate_hz=1e4,
        friction_Nms_per_rad=0.0,
    )
    rng = np.random.default_rng(3)
    theta0 = rng.uniform(-1.0, 1.0, robot.n)
    plant.reset(theta0)
    u = rng.uniform(-0.5, 0.5, robot.n)
    kv, ki = servo_gains(bandwidth_hz)
    expected = _recursion(u, kv, ki, 1e-4, 2000)
    for k in range(200):
        plant.step(u, DT_S)
        np.testing.assert_allclose(u - plant.velocity, expected[10 * k + 9], rtol=0, atol=1e-9)
    assert np.max(np.abs(plant.velocity - u)) <= 1e-9  # settled
    assert np.max(np.abs(plant.theta - theta0)) > 0.01  # and it moved


def test_the_implicit_step_is_stable_at_500_hz_on_the_estimated_model(robot: Robot) -> None:
    """500 Hz at 10 kHz with the controller's nominal estimate (M̂ ≠ M) and the URDF limits.

    The arm moves, so M̂ − M and ĥ − h change under the loop: the error is not zero but the
    loop holds it, with integral action, near d/ω² for a disturbance acceleration d.  Jaco2's
    nominal estimate is 0.21 m short on a2: |d| ≲ 1e2 rad/s² gives 1e2/(2π·500)² ≈ 1e-5, so
    1e-4 rad/s over the last 0.1 s; and it never exceeds the initial error ‖u‖ (no ringing).
    """
    plant = DynamicPlant(robot, bandwidth_hz=500.0)
    plant.reset(robot.default_theta)
    u = np.where(np.arange(robot.n) % 2 == 0, 0.3, -0.3)
    late = 0.0
    for k in range(300):
        plant.step(u, DT_S)
        if k >= 200:
            late = max(late, float(np.max(np.abs(plant.velocity - u))))
    assert late <= 1e-4
    assert plant.statistics().velocity_error_max_rad_s <= float(np.linalg.norm(u)) + 1e-9


def test_implicit_acceleration_tends_to_the_continuous_law() -> None:
    e, z = np.array([0.3, -1.0]), np.array([0.01, 0.02])
    kv, ki = servo_gains(30.0)
    np.testing.assert_allclose(
        implicit_acceleration(e, z, kv, ki, 1e-9), kv * e + ki * z, rtol=1e-6
    )  # h·K_v = 4e-7 of truncation, eps/(h·K_v) = 6e-10 of cancellation
    # and it is the backward-Euler solution: a = K_v e⁺ + K_i z⁺ with e⁺ = e − h a.
    h = 1e-3
    a = implicit_acceleration(e, z, kv, ki, h)
    after = e - h * a
    np.testing.assert_allclose(a, kv * after + ki * (z + h * after), rtol=1e-12)


def test_saturation_scales_the_whole_demand_to_the_largest_feasible_factor() -> None:
    rng = np.random.default_rng(5)
    limit = np.array([40.0, 80.0, 40.0, 20.0, 20.0, 20.0])
    for _ in range(200):
        demand = rng.normal(scale=60.0, size=6)
        bias = rng.uniform(-0.9, 0.9, 6) * limit
        s = saturation_scale(demand, bias, limit)
        assert 0.0 <= s <= 1.0
        assert np.all(np.abs(bias + s * demand) <= limit * (1 + 1e-12))
        if s < 1.0:  # maximal: a joint sits at its limit, any larger s breaks one
            assert np.max(np.abs(bias + s * demand) / limit) == pytest.approx(1.0, abs=1e-12)
            assert np.any(np.abs(bias + min(1.0, s * 1.001) * demand) > limit)
    assert saturation_scale(np.ones(6), np.zeros(6), limit) == 1.0
    assert saturation_scale(np.ones(6), limit * 1.1, limit) == 0.0  # the bias alone is over


def test_scaled_torque_keeps_the_direction_of_the_demand() -> None:
    """Within the limits τ − ĥ = s·M̂a: the joints stay decoupled, unlike per-joint clipping."""
    robot = load_robot("jaco2")
    model = robot.dynamics_model(robot.true_parameters)
    limits = model.effort_limits_Nm
    servo = ComputedTorqueServo(model, 30.0, 1.0, limits)
    theta, v = robot.default_theta, np.full(robot.n, 0.2)
    u = np.array([2.0, -2.0, 2.0, -2.0, 2.0, -2.0])
    tau, scaled = servo.torque(theta, v, u, np.zeros(robot.n), 1e-4)
    assert scaled and np.all(np.abs(tau) <= limits * (1 + 1e-12))
    bias = model.nonlinear_effects(theta, v)
    a = implicit_acceleration(u - v, np.zeros(robot.n), servo.kv, servo.ki, 1e-4)
    demand = model.inverse_dynamics(theta, v, a) - bias
    ratio = (tau - bias) / demand
    np.testing.assert_allclose(ratio, ratio[0], rtol=1e-9)
    assert 0.0 < ratio[0] < 1.0
