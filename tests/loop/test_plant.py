"""The plants: the dynamic plant against the kinematic one, gravity, ABA vs RNEA, torque limits,
and the settings refused before a run."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

import rr_toolkit
from rr_toolkit.cli import main
from rr_toolkit.core.errors import InvalidInputError, RRToolkitError, UnknownNameError
from rr_toolkit.loop.dynamic_plant import MAX_DELAY_PERIODS, MAX_INNER_STEPS_PER_RUN, DynamicPlant
from rr_toolkit.loop.kinematic_plant import KinematicPlant
from rr_toolkit.loop.plant import Plant, make_plant
from rr_toolkit.loop.servo import SERVO_LAWS
from rr_toolkit.model.registry import load_robot
from rr_toolkit.model.robot import Robot

ROBOTS = rr_toolkit.robot_names()
DT_S = 1e-3  # the controller's default period
INNER_HZ = 10_000.0


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request: pytest.FixtureRequest) -> Robot:
    return load_robot(request.param)


def _command(robot: Robot, t_s: float) -> tuple[np.ndarray, np.ndarray]:
    """A smooth test command u(t) [rad/s] starting at 0, and its derivative u̇ [rad/s²]."""
    phase = np.linspace(0.0, 2.0 * math.pi, robot.n, endpoint=False)
    u = 0.5 * np.sin(math.pi * t_s + phase) - 0.5 * np.sin(phase)
    return u, 0.5 * math.pi * np.cos(math.pi * t_s + phase)


def _impulse_l1(mu: float, omega: float) -> float:
    """∫₀^∞ |g(t)| dt for g the impulse response of 1 / (μ s² + 2ω s + ω²)."""
    t = np.linspace(0.0, 40.0 * (mu + 1.0) / omega, 200_001)
    disc = omega * omega * (1.0 - mu)  # sign decides over-, critically or under-damped
    decay = np.exp(-omega / mu * t) / mu
    if abs(disc) < 1e-12 * omega * omega:
        g = t * decay
    elif disc > 0:
        beta = math.sqrt(disc) / mu
        g = decay * np.sinh(beta * t) / beta
    else:
        beta = math.sqrt(-disc) / mu
        g = decay * np.sin(beta * t) / beta
    return float(np.trapezoid(np.abs(g), t))


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_stiff_legacy_loop_follows_the_kinematic_plant(robot: Robot, integrator: str) -> None:
    """``pi-diagonal-legacy``: θ_dyn − θ_kin is bounded by the linearised velocity loop's response
    to the needed torque.

    Derivation.  The integral state of the PI loops is exactly ∫u − (θ − θ₀) = θ_kin − θ_dyn =: e
    (both plants start together and the kinematic plant integrates the held u exactly).  With
    the true gravity compensated, the loops must supply τ_need = M(θ)u̇ + C(θ, u)u (RNEA minus
    gravity, along the commanded motion), and with M frozen at M₀ = M(θ₀) the error obeys
    M₀ë + K_p ė + K_i e = τ_need.  The default gains are K_p = 2ω D, K_i = ω² D with D
    diagonal, so the generalised eigenvectors Φ of (M₀, D) (ΦᵀDΦ = I, ΦᵀM₀Φ = diag μ) decouple
    it into modes μ_j q̈ + 2ω q̇ + ω² q = φ_jᵀτ_need, each bounded by ‖g_j‖₁ max|φ_jᵀτ_need|
    (g_j its impulse response).  So |e_i| ≤ Σ_j |Φ_ij| ‖g_j‖₁ max_t |φ_jᵀτ_need|.  M changes
    along the 0.35 rad path and u is held per period: a factor 2 covers both (the measured
    deviation is at most 0.73 of the bound without it, on every built-in robot).
    """
    bandwidth_hz = 200.0  # the stiffest default-design loop the 10 kHz inner rate accepts
    plant = DynamicPlant(
        robot,
        servo="pi-diagonal-legacy",
        bandwidth_hz=bandwidth_hz,
        gravity="true",
        torque_limits="none",
        integrator=integrator,
        inner_rate_hz=INNER_HZ,
    )
    kinematic = KinematicPlant(robot)
    model = robot.dynamics_model(robot.true_parameters)
    omega = 2.0 * math.pi * bandwidth_hz
    theta0 = robot.default_theta
    mu, phi = scipy.linalg.eigh(model.mass_matrix(theta0), np.diag(plant.ki_Nm_per_rad / omega**2))
    plant.reset(theta0)
    kinematic.reset(theta0)
    deviation = np.zeros(robot.n)
    forcing = np.zeros(robot.n)
    for k in range(500):
        u, u_dot = _command(robot, k * DT_S)
        theta = kinematic.theta
        need = model.inverse_dynamics(theta, u, u_dot) - model.gravity(theta)
        forcing = np.maximum(forcing, np.abs(phi.T @ need))
        deviation = np.maximum(deviation, np.abs(plant.step(u, DT_S) - kinematic.step(u, DT_S)))
    l1 = np.array([_impulse_l1(m, omega) for m in mu])
    bound = 2.0 * np.abs(phi) @ (l1 * forcing)
    assert np.all(deviation <= bound), (deviation, bound)
    assert np.max(deviation) > 0.0  # the plants are different plants


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_true_gravity_compensation_holds_the_pose(robot: Robot, integrator: str) -> None:
    # With τ = g(θ) exactly, ABA returns θ̈ = 0 up to roundoff (~1e-16 relative), which over
    # 0.2 s cannot move the arm by anything near 1e-9 rad.
    held = DynamicPlant(robot, gravity="true", integrator=integrator)
    theta0 = robot.default_theta
    held.reset(theta0)
    for _ in range(200):
        theta = held.step(np.zeros(robot.n), DT_S)
    assert np.max(np.abs(theta - theta0)) <= 1e-9
    assert np.max(np.abs(held.velocity)) <= 1e-9
    falling = DynamicPlant(robot, gravity="none", integrator=integrator)
    falling.reset(theta0)
    for _ in range(200):
        theta = falling.step(np.zeros(robot.n), DT_S)
    assert np.max(np.abs(theta - theta0)) > 1e-3  # without it the integral term lags: it sags


def test_the_estimate_feeds_the_gravity_compensation(robot: Robot) -> None:
    plant = DynamicPlant(robot, gravity="estimated", estimate=robot.nominal_parameters)
    plant.set_estimate(robot.true_parameters)
    plant.reset(robot.default_theta)
    for _ in range(100):
        theta = plant.step(np.zeros(robot.n), DT_S)
    # Same justification as the hold test: the estimate is now the true model.
    assert np.max(np.abs(theta - robot.default_theta)) <= 1e-9


def test_aba_agrees_with_rnea(robot: Robot) -> None:
    # ABA and RNEA are independent O(n) recursions; their mismatch is ~ cond(M)·eps·|τ| with
    # |τ| ≲ 1e2 N·m and cond(M) ≲ 2e4 on these robots (measured at random poses):
    # 1e-16·2e4·1e2 = 2e-10 N·m, so 1e-8 leaves a factor 50.
    rng = np.random.default_rng(11)
    model = robot.dynamics_model(robot.true_parameters + rng.uniform(-0.02, 0.02, robot.l))
    for _ in range(30):
        theta = rng.uniform(-math.pi, math.pi, robot.n)
        v, tau = rng.normal(size=robot.n), rng.normal(scale=5.0, size=robot.n)
        a = model.forward_dynamics(theta, v, tau)
        np.testing.assert_allclose(model.inverse_dynamics(theta, v, a), tau, atol=1e-8, rtol=0)
        inertia = model.mass_matrix(theta)
        np.testing.assert_allclose(inertia, inertia.T, atol=0, rtol=0)
        np.testing.assert_allclose(
            inertia @ a + model.nonlinear_effects(theta, v), tau, atol=1e-8, rtol=0
        )


@pytest.mark.parametrize("servo", SERVO_LAWS)
def test_torque_limits_are_never_exceeded(robot: Robot, servo: str) -> None:
    """The torque the arm actually received, recovered by RNEA, stays within the URDF limits."""
    plant = DynamicPlant(robot, servo=servo, gravity="estimated", friction_Nms_per_rad=0.05)
    model = robot.dynamics_model(robot.true_parameters)
    limits = plant.torque_limits_Nm
    h = 1.0 / plant.inner_rate_hz  # one inner step per call: the step's θ̈ is (v' − v) / h
    plant.reset(robot.default_theta)
    command = np.where(np.arange(robot.n) % 2 == 0, 2.0, -2.0)
    worst = np.zeros(robot.n)
    for _ in range(1500):
        theta, v = plant.theta, plant.velocity
        plant.step(command, h)
        a = (plant.velocity - v) / h
        applied = model.inverse_dynamics(theta, v, a) + plant.friction_Nms_per_rad * v
        worst = np.maximum(worst, np.abs(applied))
    # (v' − v)/h carries roundoff ~eps·|v|/h ≈ 1e-11 rad/s², times M ≲ 1 kg·m²: 1e-9 N·m margin.
    assert np.all(worst <= limits + 1e-9), (worst, limits)
    stats = plant.statistics()
    assert max(stats.time_at_torque_limit_s) > 0  # the limits were reached, not just respected
    at_limit = np.array(stats.time_at_torque_limit_s) > 0
    np.testing.assert_allclose(np.array(stats.max_abs_torque_Nm)[at_limit], limits[at_limit])


def test_a_delay_shifts_the_command_by_whole_periods() -> None:
    robot = load_robot("jaco2")
    late = DynamicPlant(robot, delay_periods=2)
    prompt = DynamicPlant(robot)
    late.reset(robot.default_theta)
    prompt.reset(robot.default_theta)
    commands = [_command(robot, 0.05 + k * DT_S)[0] for k in range(30)]
    zero = np.zeros(robot.n)
    for k, u in enumerate(commands):
        np.testing.assert_array_equal(
            late.step(u, DT_S), prompt.step(commands[k - 2] if k >= 2 else zero, DT_S)
        )


def test_statistics_count_steps_and_tracking_error() -> None:
    robot = load_robot("panda")
    plant = DynamicPlant(robot, inner_rate_hz=5_000.0)
    plant.reset(robot.default_theta)
    for k in range(40):
        plant.step(_command(robot, 0.2 + k * DT_S)[0], DT_S)
    stats = plant.statistics()
    assert (stats.periods, stats.inner_steps) == (40, 200)
    assert 0 < stats.velocity_error_rms_rad_s <= stats.velocity_error_max_rad_s
    assert set(stats.to_dict()) >= {"velocity_error_max_rad_s", "time_at_torque_limit_s"}
    kinematic = KinematicPlant(robot)
    kinematic.reset(robot.default_theta)
    u = _command(robot, 0.3)[0]
    np.testing.assert_array_equal(kinematic.step(u, DT_S), robot.default_theta + u * DT_S)
    np.testing.assert_array_equal(kinematic.velocity, u)
    kinematic.set_estimate(robot.nominal_parameters)  # accepted, as by every plant
    assert kinematic.statistics().velocity_error_max_rad_s == 0.0


@pytest.mark.parametrize(
    ("settings", "error", "message"),
    [
        ({"integrator": "rk45"}, UnknownNameError, "valid integrators are: euler, rk4"),
        ({"gravity": "firmware"}, UnknownNameError, "estimated, none, true"),
        ({"torque_limits": "soft"}, UnknownNameError, "none, urdf"),
        ({"delay_periods": -1}, InvalidInputError, "delay_periods"),
        ({"delay_periods": 0.5}, InvalidInputError, "delay_periods"),
        ({"inner_rate_hz": 0.0}, InvalidInputError, "inner_rate_hz"),
        ({"bandwidth_hz": float("nan")}, InvalidInputError, "bandwidth_hz"),
        (
            {"kp_Nms_per_rad": [1.0, 2.0], "servo": "pi-diagonal-legacy"},
            InvalidInputError,
            "kp_Nms_per_rad must have 6",
        ),
        ({"friction_Nms_per_rad": -0.1}, InvalidInputError, "friction_Nms_per_rad must be >= 0"),
        (
            {"bandwidth_hz": 2000.0, "servo": "pi-diagonal-legacy"},
            InvalidInputError,
            "too stiff.*inner_rate_hz >=",
        ),
        ({"bandwidth_hz": True}, InvalidInputError, "bandwidth_hz must be a number.*bool"),
        ({"inner_rate_hz": "fast"}, InvalidInputError, "inner_rate_hz must be a number.*str"),
        ({"damping_ratio": 0.0}, InvalidInputError, "damping_ratio must be a finite value > 0"),
        ({"delay_periods": 10**9}, InvalidInputError, f"in \\[0, {MAX_DELAY_PERIODS}\\]"),
        ({"delay_periods": True}, InvalidInputError, "delay_periods"),
        ({"servo": "pid"}, UnknownNameError, "computed-torque, pi-diagonal-legacy"),
        ({"kp_Nms_per_rad": 1.0}, InvalidInputError, "gains of servo='pi-diagonal-legacy'"),
        ({"armature_kg_m2": -1.0}, InvalidInputError, "armature_kg_m2 must be >= 0"),
        ({"friction_Nms_per_rad": True}, InvalidInputError, "friction_Nms_per_rad.*bool"),
    ],
)
def test_settings_are_checked_where_the_plant_is_built(
    settings: dict[str, object], error: type[Exception], message: str
) -> None:
    with pytest.raises(error, match=message):
        DynamicPlant(load_robot("jaco2"), **settings)  # type: ignore[arg-type]


def test_a_diverging_plant_raises_instead_of_returning_nan() -> None:
    robot = load_robot("panda")
    # K_i h² / m ≫ 4: the discrete PI loop is unstable (the construction check covers K_p only).
    plant = DynamicPlant(robot, servo="pi-diagonal-legacy", ki_Nm_per_rad=1e9, torque_limits="none")
    with pytest.raises(RRToolkitError, match="diverged after .* periods"):
        for _ in range(1000):
            plant.step(np.full(robot.n, 0.1), DT_S)


def test_make_plant_names_the_valid_choices() -> None:
    robot = load_robot("jaco2")
    plants: list[Plant] = [make_plant("kinematic", robot), make_plant("dynamic", robot)]
    assert isinstance(plants[0], KinematicPlant) and isinstance(plants[1], DynamicPlant)
    dynamic = make_plant("dynamic", robot, delay_periods=1)
    assert isinstance(dynamic, DynamicPlant) and dynamic.delay_periods == 1
    with pytest.raises(UnknownNameError, match="valid plants are: dynamic, kinematic, mujoco"):
        make_plant("rigid", robot)
    with pytest.raises(UnknownNameError, match="'delay'.*delay_periods"):
        make_plant("dynamic", robot, delay=1)
    with pytest.raises(UnknownNameError, match="kinematic plant"):
        make_plant("kinematic", robot, delay_periods=1)
    with pytest.raises(InvalidInputError, match="dt_s"):
        make_plant("dynamic", robot).step(np.zeros(6), 0.0)


def test_a_run_the_plant_cannot_do_is_refused_before_it_starts() -> None:
    plant = DynamicPlant(load_robot("jaco2"), inner_rate_hz=500.0)
    with pytest.raises(InvalidInputError, match="below the control rate 1000 Hz"):
        plant.check_run(1e-3, 100)
    DynamicPlant(load_robot("jaco2"), inner_rate_hz=1000.0).check_run(1e-3, 100)  # once a period
    fast = DynamicPlant(load_robot("jaco2"), inner_rate_hz=1e9)
    # 20 s at 1 kHz, 1e6 inner steps per period: 2e10 steps, about 83 h at 15 µs.
    with pytest.raises(InvalidInputError, match=r"2e\+10 inner steps \(about 83.3 h.*1e\+08"):
        fast.check_run(1e-3, 20_000)
    DynamicPlant(load_robot("jaco2")).check_run(1e-3, MAX_INNER_STEPS_PER_RUN // 10)  # at the cap


_MASSLESS_URDF = """<robot name="two">
  <link name="base"/>
  <link name="l1"><inertial><mass value="1"/><origin xyz="0 0 0.1"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"/>
  <link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="10" velocity="2"/></joint>
  <joint name="tip_joint" type="fixed"><parent link="l2"/><child link="tip"/>
    <origin xyz="0.2 0 0"/></joint>
</robot>
"""


def test_a_massless_link_is_refused_by_the_dynamic_plant(tmp_path: object) -> None:
    from pathlib import Path

    urdf = Path(str(tmp_path)) / "two.urdf"
    urdf.write_text(_MASSLESS_URDF)
    robot = Robot.from_urdf(urdf, "tip")
    with pytest.raises(InvalidInputError, match="mass on every moving link.*joint\\(s\\) j2"):
        DynamicPlant(robot)
    KinematicPlant(robot)  # the kinematic plant needs no mass


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["--plant-setting", "bandwidth_hz=true"], "bandwidth_hz must be a number"),
        (["--plant-setting", "inner_rate_hz=500"], "below the control rate"),
        (["--plant-setting", "inner_rate_hz=1e9"], "inner steps .* over the cap"),
        (["--delay-periods", "1000000000"], "delay_periods must be an integer in"),
        (["--plant-setting", "servo=pid"], "unknown servo law 'pid'"),
    ],
)
def test_bad_plant_settings_exit_2_before_the_run(
    arguments: list[str], message: str, capsys: pytest.CaptureFixture[str], tmp_path: object
) -> None:
    # The default 20 s run: the inner-step cap counts the whole run's steps.
    code = main(["simulate", "--plant", "dynamic", "--out", f"{tmp_path}/run.csv", *arguments])
    captured = capsys.readouterr()
    assert code == 2
    assert captured.out == ""
    assert len(captured.err.strip().splitlines()) == 1
    assert message.split(" .* ")[0] in captured.err
