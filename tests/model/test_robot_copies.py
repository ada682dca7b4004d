"""A robot, a kinematic model or a controller that is pickled or copied computes what the
original does: the views the hot path keeps into Pinocchio's memory (placements, the regressor's
velocity and dJ) are rebuilt on load, never copied as stale arrays."""

from __future__ import annotations

import copy
import pickle
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from rr_toolkit.loop.controller import Controller, ControllerConfig
from rr_toolkit.model.registry import load_robot
from rr_toolkit.qp.registry import get_solver

COPIES: dict[str, Callable[[Any], Any]] = {
    "pickle": lambda obj: pickle.loads(pickle.dumps(obj)),
    "deepcopy": copy.deepcopy,
}


@pytest.mark.parametrize("how", COPIES)
@pytest.mark.parametrize("name", ["jaco2", "panda"])
def test_a_copied_robot_computes_what_the_original_does(name: str, how: str) -> None:
    robot = load_robot(name)
    rng = np.random.default_rng(3)
    theta, u, e = rng.uniform(-2, 2, robot.n), rng.uniform(-1, 1, robot.n), rng.normal(size=3)
    robot.regressor_transpose_times(theta, u, e)  # the compiled kernels loaded before copying
    robot.position(theta)
    twin = COPIES[how](robot)
    for _ in range(3):  # several calls: a stale view would show from the second on
        theta, u = rng.uniform(-2, 2, robot.n), rng.uniform(-1, 1, robot.n)
        np.testing.assert_array_equal(twin.position(theta), robot.position(theta))
        np.testing.assert_array_equal(twin.jacobian(theta), robot.jacobian(theta))
        np.testing.assert_array_equal(twin.regressor(theta, u), robot.regressor(theta, u))
        np.testing.assert_array_equal(
            twin.regressor_transpose_times(theta, u, e),
            robot.regressor_transpose_times(theta, u, e),
        )


@pytest.mark.parametrize("how", COPIES)
def test_a_copied_model_takes_new_parameters(how: str) -> None:
    robot = load_robot("jaco2")
    model = robot.model(robot.nominal_parameters)
    twin = COPIES[how](model)
    moved = robot.nominal_parameters + 0.02
    model.set_parameters(moved)
    twin.set_parameters(moved)
    theta = robot.default_theta + 0.3
    np.testing.assert_array_equal(twin.jacobian(theta), model.jacobian(theta))
    np.testing.assert_array_equal(twin.parameters, moved)
    assert np.abs(twin.jacobian(theta) - robot.jacobian(theta)).max() > 1e-3  # it moved


@pytest.mark.parametrize("how", COPIES)
def test_a_copied_controller_steps_as_the_original(how: str) -> None:
    robot = load_robot("jaco2")
    controller = Controller(robot, get_solver("exact"), ControllerConfig())
    theta = robot.default_theta.copy()
    x = robot.position(theta)
    target = x + np.array([0.05, -0.02, 0.03])
    controller.step(theta, x, target, np.zeros(3))
    twin = COPIES[how](controller)
    for _ in range(5):
        a = controller.step(theta, x, target, np.zeros(3))
        b = twin.step(theta, x, target, np.zeros(3))
        np.testing.assert_array_equal(a.u, b.u)
        np.testing.assert_array_equal(a.a_hat, b.a_hat)
        theta = theta + 1e-3 * a.u
        x = robot.position(theta)
