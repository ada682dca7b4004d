"""The compiled period (rr_toolkit.loop.compiled_step) against the Python Controller._advance.

Two controllers of the same robot, solver settings and configuration see the same inputs every
period of a closed loop (a kinematic plant driven by the Python controller's command): the
compiled one's b₀, Ĵ, Ω, iterations, â and counters equal the Python one's to 1e-12, u and
the multiplier λ to 1e-10 · (1 + their size): the two Ĵ (numba's and Pinocchio's) are a few
ulps apart, and (ĴĴᵀ)⁻¹ amplifies that near a singularity (1.1e-12 seen here on u = 1.7 rad/s,
jaco2's square pose task); numba compiles for the host CPU (whether a multiply-add is fused
differs between CPUs), so another machine's last bits differ more. A wrong term costs >= 1e-6.
A circle from a far start (infeasible periods, which the compiled step hands to the Python
path), the position and pose tasks, with and without adaptation, with the angle limits of
(2.10c), and the fallback clip policy.
"""

from __future__ import annotations

import dataclasses
import pickle
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from rr_toolkit import get_solver, load_robot
from rr_toolkit.core.errors import UnknownNameError
from rr_toolkit.loop.compiled_step import CompiledStep
from rr_toolkit.loop.controller import Controller, ControllerConfig
from rr_toolkit.qp.kernels import infeasibility_margin
from rr_toolkit.qp.result import SolveResult, malformed

#: Largest difference accepted between the two paths [m, rad, rad/s, m/s].
TOLERANCE = 1e-12
#: The same for u and λ, relative to 1 + their size: the solve amplifies Ĵ's last bits
#: (module docstring); 90x the largest difference seen on this machine.
SOLVE_TOLERANCE = 1e-10
#: Periods per run (0.4 s at 1 kHz): the far start's infeasible periods, then tracking.
PERIODS = 400

#: Case -> (robot, controller settings, solver, solver settings).
CASES: dict[str, tuple[str, dict[str, Any], str, dict[str, Any]]] = {
    "jaco2-position-adapt": ("jaco2", {"task": "position"}, "exact", {}),
    "jaco2-position-off": ("jaco2", {"task": "position", "adapt": False}, "exact", {}),
    "panda-position-adapt": ("panda", {"task": "position"}, "exact", {}),
    "panda-pose-adapt": ("panda", {"task": "pose"}, "exact", {}),
    "jaco2-pose-off": ("jaco2", {"task": "pose", "adapt": False}, "exact", {}),
    "panda-angle-limits": ("panda", {"task": "position", "alpha": 5.0}, "exact", {}),
    "kinova-rho": ("kinova", {"task": "position", "rho": 0.7}, "exact", {}),
    "panda-no-clip": ("panda", {"task": "position", "outside_omega": "fallback"}, "exact", {}),
    "jaco2-jmpi": ("jaco2", {"task": "position"}, "jmpi", {}),
    "panda-jmpi-limits": ("panda", {"task": "position", "alpha": 5.0}, "jmpi", {}),
    "panda-dls": ("panda", {"task": "position"}, "dls", {}),
    "panda-dls-pose": ("panda", {"task": "pose"}, "dls", {}),
    "jaco2-dls-undamped": ("jaco2", {"task": "position"}, "dls", {"damping": 0.0}),
}


def _pair(
    name: str, settings: dict[str, Any], solver: str = "exact", options: dict | None = None
) -> tuple[Any, Controller, Controller]:
    robot = load_robot(name)
    config = ControllerConfig(**settings)
    options = options or {}
    python = Controller(robot, get_solver(solver, **options), config, engine="python")
    compiled = Controller(robot, get_solver(solver, **options), ControllerConfig(**settings))
    return robot, python, compiled


def circle_inputs(
    robot: Any, theta: np.ndarray, t: float, centre: np.ndarray, rotation_d: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The closed loops' inputs at t: ``(x, x_d, ẋ_d, (R, R_d, ω_d = 0))``.

    x_d runs a 0.1 m circle about ``centre`` at 2 rad/s; R is the measured rotation at θ.
    """
    x_d = centre + 0.1 * np.array([np.cos(2 * t), np.sin(2 * t), 0.0])
    xd_dot = 0.2 * np.array([-np.sin(2 * t), np.cos(2 * t), 0.0])
    orientation = (robot.rotation(theta), rotation_d, np.zeros(3))
    return robot.position(theta), x_d, xd_dot, orientation


def closed_loops(
    robot: Any,
    python: Controller,
    compiled: Controller,
    periods: int,
    between: Callable[[int, Controller], None] | None = None,
) -> tuple[list[Any], list[Any]]:
    """Both controllers' public step outputs over the circle loop, θ moved by the Python one's u.

    ``between(k, controller)`` acts on each controller before period k (then on the other).
    Returns ``(compiled's outputs, Python's outputs)``, nothing read from them.
    """
    theta = robot.default_theta.copy()
    centre = robot.position(theta) + np.array([0.0, 0.0, -0.15])
    rotation_d = robot.rotation(theta)
    ours: list[Any] = []
    theirs: list[Any] = []
    for k in range(periods):
        if between is not None:
            between(k, python)
            between(k, compiled)
        t = k * python.config.dt_s
        x, x_d, xd_dot, orientation = circle_inputs(robot, theta, t, centre, rotation_d)
        theirs.append(python.step(theta, x, x_d, xd_dot, orientation))
        ours.append(compiled.step(theta, x, x_d, xd_dot, orientation))
        theta = theta + python.config.dt_s * theirs[-1].u
    return ours, theirs


def _close(mine: Any, reference: Any, what: str, relative: bool = False) -> None:
    """Equal to TOLERANCE, or (``relative``) to SOLVE_TOLERANCE · (1 + ‖reference‖∞)."""
    if relative:
        atol = SOLVE_TOLERANCE * (1.0 + float(np.max(np.abs(reference))))
    else:
        atol = TOLERANCE
    np.testing.assert_allclose(mine, reference, rtol=0, atol=atol, err_msg=what)


def _compare(step: tuple, reference: tuple, ours: Controller, theirs: Controller) -> None:
    u, qp, result, fallback, clip, _ = step
    u_ref, qp_ref, result_ref, fallback_ref, clip_ref, _ = reference
    assert fallback == fallback_ref and result.status is result_ref.status
    assert result.iterations == result_ref.iterations
    _close(u, u_ref, "u", relative=True)
    _close(result.u, result_ref.u, "result.u", relative=True)
    _close(qp.J, qp_ref.J, "J")
    _close(qp.b, qp_ref.b, "b0")
    _close(qp.lb, qp_ref.lb, "lb")
    _close(qp.ub, qp_ref.ub, "ub")
    if result_ref.lam is not None:
        _close(result.lam, result_ref.lam, "lambda", relative=True)
    assert result.extras.keys() == result_ref.extras.keys()
    for key, value in result_ref.extras.items():
        if key == "infeasibility_certificate" and value is not None:
            # both proofs, not one vector: b − J u_raw is 1e-14 here, and normalising it
            # turns the two Ĵ's 1e-16 difference into another direction (either may prove)
            assert infeasibility_margin(qp, result.extras[key]) > 0.0
        elif isinstance(value, int | str):
            assert result.extras[key] == value, key
        elif value is not None:
            _close(result.extras[key], value, key, relative=True)
    assert (result.residuals is None) == (result_ref.residuals is None)
    _close(clip, clip_ref, "clip")
    _close(ours.a_hat, theirs.a_hat, "a_hat")
    _close(ours.estimate.parameters, theirs.estimate.parameters, "estimate")
    assert (ours.fallback_count, ours.clipped_count, ours.cycles) == (
        theirs.fallback_count,
        theirs.clipped_count,
        theirs.cycles,
    )


def closed_loop(robot: Any, python: Controller, compiled: Controller, periods: int) -> list[bool]:
    """A closed loop of both engines on the far-start circle, compared every period.

    The plant follows the Python controller's command; returns, per period, whether the
    compiled call ran it (every period tries it first).
    """
    fast = compiled.compiled_step
    assert fast is not None and compiled.engine_note == ""
    ran: list[bool] = []  # per period: did the compiled call run it
    advance = fast.advance

    def counted(*args: Any) -> Any:
        done = advance(*args)
        ran.append(done is not None)
        return done

    fast.advance = counted  # type: ignore[method-assign,assignment]
    theta = robot.default_theta.copy()
    x0 = robot.position(theta)
    rotation_d = robot.rotation(theta)
    centre = x0 + np.array([0.0, 0.0, -0.15])  # a far start: infeasible periods first
    dt = python.config.dt_s
    for k in range(periods):
        x, x_d, xd_dot, orientation = circle_inputs(robot, theta, k * dt, centre, rotation_d)
        reference = python._advance(theta, x, x_d, xd_dot, orientation)
        step = compiled._advance(theta, x, x_d, xd_dot, orientation)
        _compare(step, reference, compiled, python)
        theta = theta + dt * reference[0]
    assert len(ran) == periods  # every period tried the compiled path first
    return ran


@pytest.mark.parametrize("case", CASES)
def test_the_compiled_period_equals_the_python_period(case: str) -> None:
    """Every period of a closed loop: the same command, QP, result and estimate."""
    name, settings, solver, options = CASES[case]
    robot, python, compiled = _pair(name, settings, solver, options)
    ran = closed_loop(robot, python, compiled, PERIODS)
    assert sum(ran) > PERIODS // 10  # and it ran them (the rest: infeasible periods)
    assert python.compiled_step is None and python.engine_note == "engine = python"
    assert python.fallback_count > 0 or case.endswith(("off", "limits", "rho")) or solver != "exact"


def test_the_compiled_result_has_every_field_of_a_solve_result() -> None:
    """The compiled period builds its SolveResult field by field: none may be missing."""
    robot, _, compiled = _pair("panda", {"task": "position"})
    theta = robot.default_theta
    x = robot.position(theta)
    step = CompiledStep.for_controller(compiled).advance(
        theta, x, x + 1e-3, np.zeros(3), None, None
    )
    assert step is not None
    result = step[2]
    assert set(vars(result)) == {f.name for f in dataclasses.fields(SolveResult)}
    assert malformed(result, robot.n, 3) is None


def test_another_solver_says_why_it_is_not_compiled() -> None:
    robot = load_robot("jaco2")
    controller = Controller(robot, get_solver("daqp"), ControllerConfig())
    assert controller.compiled_step is None and "not 'exact'" in controller.engine_note
    behind = Controller(robot, get_solver("dls"), ControllerConfig(fallback_for_baselines=True))
    assert "behind the fallback policy" in behind.engine_note
    numpy_kernel = Controller(robot, get_solver("exact", kernel="numpy"), ControllerConfig())
    assert "NumPy kernel" in numpy_kernel.engine_note


def test_an_unknown_engine_names_the_choices() -> None:
    with pytest.raises(UnknownNameError, match="compiled"):
        Controller(load_robot("jaco2"), get_solver("exact"), engine="numba")


def test_a_controller_that_ran_compiled_periods_pickles() -> None:
    robot, _, compiled = _pair("jaco2", {"task": "position"})
    theta = robot.default_theta
    x = robot.position(theta)
    compiled.step(theta, x, x + 1e-3, np.zeros(3))
    copy = pickle.loads(pickle.dumps(compiled))
    one, two = (
        compiled.step(theta, x, x + 2e-3, np.zeros(3)),
        copy.step(theta, x, x + 2e-3, np.zeros(3)),
    )
    np.testing.assert_array_equal(one.u, two.u)
