"""The public ``Controller.step`` refuses a NaN or infinite input and keeps its state.

A NaN measurement handed to the step used to run the period on it: â, the estimate's
placements and every later command became NaN, silently.  Now the step raises
InvalidInputError naming the input and its indices, on either engine and for a solver with or
without a compiled period, and the controller is as it was: â, the estimate, the period count,
and the next valid step's command equal a twin controller's that never saw the bad input.  A
closed loop whose third-party plant hands it a NaN θ stops as diverged before the step, with
the built-in controller and with a subclass's public step (no LAPACK call on the NaN state, which
printed OpenBLAS's "DLASCL parameter number 4" complaint to the terminal).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.loop.controller import Controller, ControllerConfig
from rr_toolkit.loop.kinematic_plant import KinematicPlant
from rr_toolkit.loop.scenarios import load_scenario
from rr_toolkit.loop.simulator import SimulationConfig, simulate
from rr_toolkit.model.registry import load_robot
from rr_toolkit.qp.registry import get_solver

NAMES = ("theta", "x", "x_d", "xd_dot")
BAD = (np.nan, np.inf, -np.inf)


def _twins(solver: str, engine: str, task: str = "position", robot: str = "jaco2") -> tuple:
    arm = load_robot(robot)

    def one() -> Controller:
        return Controller(arm, get_solver(solver), ControllerConfig(task=task), engine=engine)

    return arm, one(), one()


def _inputs(arm: Any) -> list[np.ndarray]:
    theta = arm.default_theta + 0.05
    x = arm.position(theta)
    return [theta, x, x + np.array([1e-3, -1e-3, 5e-4]), np.zeros(3)]  # a feasible period


def _state(controller: Controller, theta: np.ndarray) -> tuple:
    return (
        controller.a_hat.copy(),
        controller.estimate.position(theta).copy(),
        controller.cycles,
        controller.fallback_count,
    )


@pytest.mark.parametrize("engine", ["compiled", "python"])
@pytest.mark.parametrize("solver", ["exact", "rnn", "daqp"])
def test_a_non_finite_input_is_refused_and_changes_nothing(solver: str, engine: str) -> None:
    arm, controller, twin = _twins(solver, engine)
    good = _inputs(arm)
    for _ in range(3):  # both have run a few periods (the RNN its carried state)
        controller.step(*good)
        twin.step(*good)
    before = _state(controller, good[0])
    for index, name in enumerate(NAMES):
        for value in BAD:
            for as_list in (False, True):
                bad = [v.copy() for v in good]
                bad[index][index % bad[index].size] = value
                args: list[Any] = [v.tolist() if as_list else v for v in bad]
                with pytest.raises(InvalidInputError, match=f"^{name} has non-finite entries"):
                    controller.step(*args)
    after = _state(controller, good[0])
    for was, now in zip(before, after, strict=True):
        np.testing.assert_array_equal(now, was)
    ours, theirs = controller.step(*good), twin.step(*good)
    np.testing.assert_array_equal(ours.u, theirs.u)
    np.testing.assert_array_equal(ours.a_hat, theirs.a_hat)


@pytest.mark.parametrize("engine", ["compiled", "python"])
@pytest.mark.parametrize("part", [0, 1, 2])
def test_the_pose_tasks_orientation_is_checked_too(engine: str, part: int) -> None:
    arm, controller, twin = _twins("exact", engine, task="pose", robot="panda")
    good = _inputs(arm)
    rotation = arm.rotation(good[0])
    orientation = [rotation, rotation.copy(), np.zeros(3)]
    controller.step(*good, tuple(orientation))
    twin.step(*good, tuple(orientation))
    bad = [v.copy() for v in orientation]
    bad[part][(0, 0) if part < 2 else 0] = np.nan
    names = ("orientation R", "orientation R_d", "omega_d")
    with pytest.raises(InvalidInputError, match=f"^{names[part]} has non-finite entries"):
        controller.step(*good, tuple(bad))
    np.testing.assert_array_equal(controller.a_hat, twin.a_hat)
    np.testing.assert_array_equal(
        controller.step(*good, tuple(orientation)).u, twin.step(*good, tuple(orientation)).u
    )


class _NaNAfter(KinematicPlant):
    """The kinematic plant, but θ becomes NaN from its fifth step on (a broken plant)."""

    fresh_state = False

    def __init__(self, robot: Any) -> None:
        super().__init__(robot)
        self.steps = 0

    def step(self, u: np.ndarray, dt_s: float) -> np.ndarray:
        self.steps += 1
        theta = super().step(u, dt_s)
        return theta * np.nan if self.steps >= 5 else theta


class _Subclass(Controller):
    """A user's controller around the public step (the simulator then calls ``step``)."""

    def step(self, *args: Any, **kwargs: Any) -> Any:
        return super().step(*args, **kwargs)


@pytest.mark.parametrize("cls", [Controller, _Subclass])
def test_a_plants_nan_state_ends_the_run_as_diverged(
    cls: type[Controller], capfd: pytest.CaptureFixture[str]
) -> None:
    scenario = load_scenario("regulation")
    robot = scenario.build_robot()
    controller = cls(robot, get_solver("exact"), scenario.controller_config())
    log = simulate(
        controller,
        scenario.build_trajectory(),
        scenario.initial_theta(robot),
        SimulationConfig(duration_s=0.02),
        plant=_NaNAfter(robot),
    )
    assert log.diverged
    reason = "cycle 5 (t = 0.005 s): non-finite theta or x before the controller step"
    assert log.meta["diverged_reason"] == reason
    assert "DLASCL" not in "".join(capfd.readouterr())  # no LAPACK call on the NaN state


@pytest.mark.parametrize(
    ("index", "value", "message"),
    [
        (0, np.zeros(20), "theta must have 7 entries, got 20"),
        (0, np.zeros(3), "theta must have 7 entries, got 3"),
        (1, np.zeros(7), "e must have 3 entries, got 7"),
        (2, np.array([0.0, np.inf, 0.0]), "xd_dot has non-finite entries at indices [1]"),
        (0, np.full(7, np.nan), "theta has non-finite entries"),
        (1, "abc", "e must be a vector of numbers"),
    ],
)
def test_build_qp_checks_what_its_unchecked_qp_is_built_from(
    index: int, value: Any, message: str
) -> None:
    """build_qp returns a trusted (unchecked) QP: its own inputs are checked instead.

    (Panda with angle limits: a θ longer than n reached the compiled Ω unchecked, a NaN θ an
    exact solve that raised LinAlgError, a wrong e a NumPy broadcast error.)
    """
    arm = load_robot("panda")
    controller = Controller(arm, get_solver("exact"), ControllerConfig(alpha=5.0))
    theta = arm.default_theta.copy()
    args: list[Any] = [theta, np.array([1e-3, 0.0, 0.0]), np.zeros(3)]
    good = controller.build_qp(*args)
    assert get_solver("exact").solve(good).status.name == "OPTIMAL"
    as_lists: list[Any] = [a.tolist() for a in args]
    np.testing.assert_array_equal(controller.build_qp(*as_lists).b, good.b)
    args[index] = value
    with pytest.raises(InvalidInputError) as refused:
        controller.build_qp(*args)
    assert message in str(refused.value)
