"""The pose task (m = 6, issue 12.2, SPEC §5): regressor rows, solvers and the closed loop."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin
import pytest
from rr_toolkit.solvers.rnn import RNNSolver, max_stable_step
from tolerances import CORRECTNESS_TIME_LIMIT_S, RNN_CONVERGE_DIST, tolerance

from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.loop.controller import Controller, ControllerConfig, orientation_error
from rr_toolkit.loop.scenarios import Scenario, load_scenario, run_scenario
from rr_toolkit.loop.simulator import SimulationConfig, simulate
from rr_toolkit.loop.trajectories import FixedPoint, OrientationPath, PoseTrajectory
from rr_toolkit.model.registry import load_robot
from rr_toolkit.model.robot import Robot
from rr_toolkit.qp.contract import BaseSolver
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.registry import get_solver, known_solvers
from rr_toolkit.qp.result import Status

NAMES = [info.name for info in known_solvers()]
EPS = 0.008  # the chapter's ε [s]
#: σ_min/σ_max of the 6×7 Jacobian above this: "well conditioned" (Panda has one redundant
#: joint for a full pose, so random configurations are often close to singular).
CONDITION = 0.05


@pytest.fixture(scope="module")
def panda() -> Robot:
    return load_robot("panda")


def _pose_family(
    robot: Robot, per_category: int = 8, seed: int = 0
) -> list[tuple[str, VelocityQP]]:
    """Seeded m = 6 QPs on the frame Jacobian: box inactive and box active, well conditioned.

    As :func:`rr_toolkit.qp.families.qp_family`, except that a box-active problem's feasible point
    stays 10 % inside the box (not 1-15 %): with m = 6 of n = 7 its feasible set is a segment,
    which a point at the box's edge would shrink to almost nothing (nearly infeasible).
    """
    rng = np.random.default_rng(seed)
    lb, ub = robot.speed_limits.lower, robot.speed_limits.upper
    out: list[tuple[str, VelocityQP]] = []
    for category in ("box_inactive", "box_active"):
        count = 0
        while count < per_category:
            theta = rng.uniform(robot.joint_limits.lower, robot.joint_limits.upper)
            J = robot.frame_jacobian(theta)
            sigma = np.linalg.svd(J, compute_uv=False)
            if sigma[-1] < CONDITION * sigma[0]:
                continue
            if category == "box_inactive":
                b = J @ (rng.uniform(-0.1, 0.1, robot.n) * ub)
                keep = bool(np.all(np.abs(np.linalg.pinv(J) @ b) < 0.9 * ub))
            else:
                b = J @ (rng.choice([-1.0, 1.0], robot.n) * rng.uniform(0.6, 0.9, robot.n) * ub)
                keep = bool(np.any(np.abs(np.linalg.pinv(J) @ b) > ub * (1 + 1e-6)))
            if keep:
                out.append((f"{category}-{count}", VelocityQP(J, b, lb, ub)))
                count += 1
    return out


@pytest.fixture(scope="module")
def pose_family(panda: Robot) -> list[tuple[str, VelocityQP, np.ndarray]]:
    exact = get_solver("exact")
    family = []
    for label, qp in _pose_family(panda):
        star = exact.solve(qp)
        assert star.status is Status.OPTIMAL, f"exact failed on {label}: {star.status}"
        family.append((label, qp, star.u.copy()))
    return family


# ------------------------------------------------------------------- the regressor's rows
@pytest.mark.parametrize("name", ["panda", "kinova", "jaco2"])
def test_translation_parameters_do_not_enter_the_angular_rows(name: str) -> None:
    robot = load_robot(name)
    rng = np.random.default_rng(1)
    for _ in range(5):
        theta = robot.default_theta + rng.normal(0.0, 0.5, robot.n)
        u = rng.normal(size=robot.n)
        a1 = robot.nominal_parameters + rng.normal(0.0, 0.05, robot.l)
        a2 = robot.nominal_parameters + rng.normal(0.0, 0.05, robot.l)
        Y = robot.pose_regressor(theta, u)
        assert Y.shape == (6, robot.l)
        assert np.array_equal(Y[3:], np.zeros((3, robot.l)))
        assert np.allclose(Y[:3], robot.regressor(theta, u), atol=1e-14)
        J1, J2 = robot.frame_jacobian(theta, a1), robot.frame_jacobian(theta, a2)
        # J_ω is the same for any translation parameters (round-off only) ...
        assert np.allclose(J1[3:], J2[3:], atol=1e-14)
        # ... and the whole 6-row velocity is linear in a with [Y_v; 0] (2.3).
        assert np.allclose(J1 @ u - J2 @ u, Y @ (a1 - a2), atol=1e-12)


def test_frame_jacobian_angular_rows_against_finite_differences(panda: Robot) -> None:
    theta = panda.default_theta + 0.1
    J = panda.frame_jacobian(theta)
    h = 1e-7
    R = panda.rotation(theta)
    for i in range(panda.n):
        step = np.zeros(panda.n)
        step[i] = h
        # world angular velocity: log3(R(θ + h e_i) Rᵀ)/h, 1e-6 = O(h) truncation
        omega = pin.log3(panda.rotation(theta + step) @ R.T) / h
        assert np.allclose(omega, J[3:, i], atol=1e-6)


def test_orientation_error_is_the_world_rotation_vector() -> None:
    R = pin.rpy.rpyToMatrix(np.array([0.3, -0.2, 0.5]))
    turn = np.array([0.0, 0.1, -0.05])
    R_d = pin.exp3(turn) @ R
    assert np.allclose(orientation_error(R, R_d), turn, atol=1e-14)


# ---------------------------------------------------------------- every solver with m = 6
def test_rnn_converge_use_agrees_with_the_qp_optimum_on_m6(
    pose_family: list[tuple[str, VelocityQP, np.ndarray]],
) -> None:
    """The m = 3 test of tests/solvers/test_rnn.py on m = 6 problems, with its tolerance."""
    failures = []
    for label, qp, u_star in pose_family:
        h = 0.9 * max_stable_step(qp.J, EPS, "euler")
        solver = RNNSolver(
            mode="converge", integrator="euler", step_s=h, tol=1e-9, max_steps=200_000,
            check_every=50, time_limit=CORRECTNESS_TIME_LIMIT_S,
        )  # fmt: skip
        result = solver.solve(qp)
        dist = float(np.max(np.abs(result.u - u_star)))
        if result.status is not Status.OPTIMAL or dist > RNN_CONVERGE_DIST:
            failures.append(f"{label}: {result.status} after {result.iterations}, {dist:.1e}")
            continue
        np.testing.assert_allclose(result.u, qp.project(-(qp.J.T @ result.lam)), atol=1e-9)
        assert qp.equality_residual(result.u) <= 1e-9
    assert not failures, failures


@pytest.mark.parametrize("name", NAMES)
def test_every_solver_on_m6_problems(
    name: str,
    make_solver: Callable[..., BaseSolver],
    pose_family: list[tuple[str, VelocityQP, np.ndarray]],
) -> None:
    """The bounds of tests/tolerances.py (well conditioned) hold on m = 6 as on m = 3."""
    tol = tolerance(name)
    if tol.skip is not None:
        pytest.skip(tol.skip)
    solver = make_solver(name)
    wrong = []
    for label, qp, u_star in pose_family:
        result = solver.solve(qp)
        category = label.rsplit("-", 1)[0]
        dist = float(np.max(np.abs(result.u - u_star)))
        if category in tol.optimal_on and result.status is not Status.OPTIMAL:
            wrong.append(f"{label}: status {result.status}, expected optimal")
        if result.status is Status.OPTIMAL and not dist <= tol.well_conditioned:
            wrong.append(f"{label}: optimal but ‖u − u*‖∞ = {dist:.2e}")
    assert not wrong, wrong


# ------------------------------------------------------------------------- closed loop
#: Regulation to a pose 5 cm and 0.2 rad from the start, k = k_o = 8 1/s: the errors decay like
#: exp(−8 t) (×e⁻⁸ ≈ 3e-4 by t = 1 s), so after 1.5 s the exact solver must be at round-off
#: of the plant/estimate mismatch: below 0.1 mm and 1 mrad.  The RNN adds its own lag (ε = 8 ms,
#: one RK4 step per period) and the 0.01 m perturbation of the plant: 1 mm and 10 mrad.
POSE_THRESHOLDS = {"exact": (1e-4, 1e-3), "rnn": (1e-3, 1e-2)}


@pytest.mark.parametrize("solver", sorted(POSE_THRESHOLDS))
def test_a_panda_pose_regulation_converges(solver: str, panda: Robot) -> None:
    theta0 = panda.default_theta
    start = panda.rotation(theta0)
    goal = FixedPoint(panda.position(theta0) + np.array([0.03, 0.03, -0.03]))
    turn = pin.exp3(np.array([0.1, -0.1, 0.1])) @ start
    scenario = Scenario(
        robot="panda",
        task="pose",
        duration_s=1.5,
        trajectory={"kind": "fixed", "point": list(goal.point)},
    )
    plant = scenario.build_robot()
    settings = {"epsilon": EPS, "horizon_s": 1e-3} if solver == "rnn" else {}
    controller = Controller(
        plant, get_solver(solver, **settings), scenario.controller_config(plant)
    )
    log = simulate(
        controller, PoseTrajectory(goal, OrientationPath(turn)), theta0,
        SimulationConfig(duration_s=1.5),
    )  # fmt: skip
    assert not log.diverged
    position_tol, orientation_tol = POSE_THRESHOLDS[solver]
    assert np.linalg.norm(log.e[0]) > 0.05 and np.linalg.norm(log.e_o[0]) > 0.15
    assert np.linalg.norm(log.e[-1]) < position_tol
    assert np.linalg.norm(log.e_o[-1]) < orientation_tol
    assert log.b0.shape[1] == 6 and log.J_hat_u.shape[1] == 6
    assert "e_o_z_rad" in log.columns() and "b0_wz_rad_s" in log.columns()


def test_panda_pose_scenario_tracks_with_a_fixed_tool_orientation() -> None:
    scenario = load_scenario("panda-pose").with_overrides(duration_s=2.0)
    _, summary = run_scenario(scenario, "exact")
    assert summary["task"] == "pose"
    # θ(0) is on the circle's start (to 3 decimals of a radian: a few mm off), k = 8 1/s.  The
    # orientation rows have no parameter error (J_ω is exact), so the tool orientation is held
    # to 1e-4 rad; the position lags the circle by the estimate's error (0.01 m on each of 24
    # parameters): within 2 mm over t in [1, 2] s (0.36 mm measured).
    assert summary["orientation_error_max_last_half_rad"] < 1e-4
    assert summary["error_max_last_half_m"] < 2e-3
    assert summary["fallback_count"] == 0


def test_pose_needs_six_joints_and_a_rotation() -> None:
    with pytest.raises(InvalidInputError, match="k_o"):
        ControllerConfig(task="pose", k_o=-1.0)
    with pytest.raises(InvalidInputError, match="valid tasks are: pose, position"):
        ControllerConfig(task="orientation")
    controller = Controller(load_robot("panda"), get_solver("exact"), ControllerConfig(task="pose"))
    with pytest.raises(InvalidInputError, match="rotation"):
        simulate(
            controller, FixedPoint(np.array([0.3, 0.0, 0.5])), load_robot("panda").default_theta
        )


def test_a_rotating_orientation_is_tracked_from_a_toml_file(tmp_path) -> None:
    path = tmp_path / "spin.toml"
    path.write_text(
        'base = "panda-pose"\nangular_velocity_rad_s = [0.0, 0.0, 0.3]\nduration_s = 2.0\n'
        "perturb_sigma_m = 0.0\n",
        encoding="utf-8",
    )
    scenario = load_scenario(path)
    robot = scenario.check()
    trajectory = scenario.build_task_trajectory(robot, scenario.initial_theta(robot))
    R0, w0 = trajectory.rotation(0.0)  # type: ignore[attr-defined]
    R1, _ = trajectory.rotation(1e-6)  # type: ignore[attr-defined]
    # Ṙ_d = [ω_d]× R_d: the finite difference over 1 µs gives ω_d (exact for a constant ω).
    assert np.allclose(pin.log3(R1 @ R0.T) / 1e-6, w0, atol=1e-9)
    assert np.allclose(w0, [0.0, 0.0, 0.3])
    _, summary = run_scenario(scenario, "exact")
    # Exact kinematics (no perturbation), ω_d fed forward, k_o = 8 1/s: what is left is the
    # discretisation of the turn over one 1 ms period, O(|ω|² dt / k_o) ≈ 1e-5 rad (1.2e-6
    # measured); the position, on the circle from θ(0), within 0.1 mm (1.7e-6 m measured).
    assert summary["orientation_error_max_last_half_rad"] < 1e-5
    assert summary["error_max_last_half_m"] < 1e-4


def test_the_pose_task_needs_six_joints() -> None:
    from rr_toolkit.robots import example_robot_data_dir

    ur5 = example_robot_data_dir() / "ur_description" / "urdf" / "ur5_robot.urdf"
    five = {"urdf": str(ur5), "frame": "tool0", "lock_joints": ["wrist_3_joint"]}
    with pytest.raises(InvalidInputError, match="needs n >= 6"):
        Scenario(robot=five, task="pose").check()
