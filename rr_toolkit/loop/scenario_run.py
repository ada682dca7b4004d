"""Running a scenario: :func:`run_scenario` (one scenario, one solver -> log and summary)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from rr_toolkit.loop.controller import Controller
from rr_toolkit.loop.identifiability import excitation_summary
from rr_toolkit.loop.scenario import Scenario
from rr_toolkit.loop.simulator import SimulationLog, simulate
from rr_toolkit.model.registry import load_robot_spec
from rr_toolkit.model.robot import Robot
from rr_toolkit.qp.registry import get_solver, solver_class

__all__ = ["failure_hint", "make_solver", "run_scenario"]


def make_solver(scenario: Scenario, solver: str, settings: dict[str, Any] | None = None) -> Any:
    """The solver for a run: continuous solvers get ε and one control period as horizon."""
    settings = dict(settings or {})
    if solver_class(solver).continuous:
        settings.setdefault("epsilon", scenario.epsilon_s)
        settings.setdefault("horizon_s", scenario.dt_s)
    return get_solver(solver, **settings)


def run_scenario(
    scenario: Scenario,
    solver: str,
    settings: dict[str, Any] | None = None,
    record_accuracy: bool = False,
    progress: Callable[[int], None] | None = None,
) -> tuple[SimulationLog, dict[str, Any]]:
    """Run one scenario with one solver; returns the log and its summary.

    ``progress`` is called now and then with the cycles done (see :func:`simulate`).
    """
    robot = scenario.check()
    theta0 = scenario.initial_theta(robot)
    trajectory = scenario.build_task_trajectory(robot, theta0)
    qp_solver = make_solver(scenario, solver, settings)
    config = scenario.controller_config(robot)
    controller = Controller(robot, qp_solver, config, scenario.initial_estimate(robot))
    log = simulate(
        controller,
        trajectory,
        theta0,
        scenario.simulation_config(record_accuracy),
        progress,
        plant=scenario.build_plant(robot),
    )
    log.meta.update(
        scenario=scenario.name,
        frame=robot.frame,
        theta0_rad=np.asarray(theta0).tolist(),
        theta0_source="given" if scenario.theta0_rad is not None else robot.default_theta_source,
        trajectory=scenario.resolved_trajectory(robot, theta0),
        solver=solver,
        solver_settings=qp_solver.settings_label(),
        adapt=scenario.adapt,
        adaptation=controller.config.adaptation_law,
        robot=robot.name,
        task=scenario.task,
        perturb_sigma_m=scenario.perturbation_sigma_m(load_robot_spec(scenario.robot)),
        perturb_seed=scenario.perturb_seed,
        alpha_per_s=config.alpha,
    )
    log.meta.update(
        fallback_damping_sigma=config.fallback_damping_sigma,
        fallback_damping_max=config.fallback_damping_max,
        damped_fallback_count=controller.damped_fallback_count,
    )
    summary = log.summary()
    summary["true_parameters_m"] = robot.true_parameters.tolist()
    summary["excitation"] = excitation_summary(log, robot)
    if log.cycles and summary.get("fallback_count", 0) >= log.cycles:
        last = log.cycles - 1
        summary["failure_hint"] = failure_hint(
            robot, theta0, (log.theta[last], log.a_hat[last]), trajectory(0.0)[0][:3]
        )
    return log, summary


def failure_hint(
    robot: Robot,
    theta0: np.ndarray,
    end: tuple[np.ndarray, np.ndarray],
    x_d0: np.ndarray,
) -> str:
    """Why every cycle may have fallen back, and what to try (one sentence, for the CLI).

    Looks at θ(0) (the smallest singular value of the nominal position Jacobian, against 1 %
    of the reach per radian), at the last ``(θ, â)`` (the same for Ĵ = J(θ, â)), and at x_d(0)
    (its distance from the first joint against the reach).
    """
    from rr_toolkit.model.home_pose import reach_m

    length = reach_m(robot)

    def sigma_min(theta: np.ndarray, params: np.ndarray) -> float:
        return float(np.linalg.svd(robot.jacobian(theta, params), compute_uv=False)[-1])

    start, last = sigma_min(theta0, robot.nominal_parameters), sigma_min(*end)
    first_joint = robot.true_model.joint_positions(theta0)[1]
    distance = float(np.linalg.norm(np.asarray(x_d0) - first_joint))
    causes = []
    if start < 0.01 * length:
        causes.append(f"theta(0) is (near) singular: sigma_min(J) = {start:.2g} m/rad")
    elif last < 0.01 * length:
        causes.append(
            f"J_hat = J(theta, a_hat) ended (near) singular, sigma_min = {last:.2g} m/rad, the "
            "estimate adapted while no cycle was solved (--adaptation feasible-only holds it)"
        )
    if distance > length:
        causes.append(
            f"the target is {distance:.3g} m from the first joint, beyond the reach {length:.3g} m"
        )
    cause = "; ".join(causes) or "the target asks for more than Omega allows from theta(0)"
    return (
        f" (likely cause: {cause}; try another --theta0 or none for the robot's home pose, "
        "--solver dls, --fallback task_scaling, a nearer target or a smaller --k)"
    )
