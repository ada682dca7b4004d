"""Issue 11, kind 4: runs that do nothing or blow up. Fewer than one cycle is an error; a run
leaving the documented sane range stops and is reported diverged; a log too large for memory is
refused, with the estimate, before anything is allocated."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

from rr_toolkit import InvalidInputError, SolveResult, Status, load_robot
from rr_toolkit.loop.controller import Controller, ControllerConfig
from rr_toolkit.loop.scenarios import load_scenario, run_scenario
from rr_toolkit.loop.simulator import (
    A_HAT_DRIFT_FACTOR,
    THETA_LIMIT_RAD,
    U_LIMIT_FACTOR,
    SimulationConfig,
    SimulationLog,
    log_bytes,
    run_bytes,
    simulate,
)
from rr_toolkit.loop.trajectories import FixedPoint
from rr_toolkit.qp.registry import get_solver


@pytest.mark.parametrize(
    ("duration_s", "dt_s"), [(0.01, 0.5), (0.0004, 0.001), (1e-9, 1e-3), (0.1, 0.25)]
)
def test_fewer_than_one_cycle_is_an_error(duration_s: float, dt_s: float) -> None:
    with pytest.raises(InvalidInputError, match="shorter than one control period"):
        load_scenario("regulation").with_overrides(duration_s=duration_s, dt_s=dt_s)
    robot = load_robot("jaco2")
    controller = Controller(robot, get_solver("exact"), ControllerConfig(dt_s=dt_s))
    target = FixedPoint(np.array([0.3, 0.4, 0.4]))
    with pytest.raises(InvalidInputError, match="no cycle"):
        simulate(controller, target, robot.default_theta, SimulationConfig(duration_s=duration_s))


def test_exactly_one_cycle_runs() -> None:
    log, summary = run_scenario(load_scenario("regulation").with_overrides(duration_s=1e-3), "rnn")
    assert summary["cycles"] == 1 and log.cycles == 1


@pytest.mark.parametrize("gamma", [1e6, 1e9, 1e300, [1e300] * 6])
def test_huge_adaptation_gains_stop_the_run_as_diverged(gamma: Any) -> None:
    scenario = load_scenario("regulation").with_overrides(gamma=gamma, duration_s=1.0)
    log, summary = run_scenario(scenario, "rnn")
    assert summary["diverged"] is True and log.cycles < 1000
    assert "a_hat" in summary["diverged_reason"]
    a0 = load_robot("jaco2").nominal_parameters
    drift = np.abs(log.a_hat - a0).max(initial=0.0)
    assert drift <= A_HAT_DRIFT_FACTOR * max(np.abs(a0).max(), 0.1)  # logged rows: in range
    json.dumps(summary)  # the summary of a stopped run is still plain JSON


class _Scripted:
    """A solver returning a fixed u marked optimal (a misbehaving plugin)."""

    name = "scripted"
    continuous = True  # no fallback: the controller applies u as it is

    def __init__(self, u: np.ndarray) -> None:
        self.u = u

    def solve(self, qp: Any, warm_start: Any = None) -> SolveResult:
        return SolveResult(u=self.u.copy(), lam=None, status=Status.OPTIMAL)

    def reset(self) -> None:
        pass

    def settings_label(self) -> str:
        return ""


@pytest.mark.parametrize(
    ("u", "reason"),
    [
        (np.full(6, np.nan), "non-finite"),
        (np.full(6, np.inf), "non-finite"),
        (np.full(6, 2.0 * U_LIMIT_FACTOR + 1.0), "|u|"),
        (np.full(6, THETA_LIMIT_RAD), "|u|"),
    ],
)
def test_a_command_outside_the_sane_range_stops_the_run(u: np.ndarray, reason: str) -> None:
    robot = load_robot("jaco2")
    controller = Controller(robot, _Scripted(u), ControllerConfig(adapt=False))  # type: ignore[arg-type]
    target = FixedPoint(np.array([0.3, 0.4, 0.4]))
    log = simulate(controller, target, robot.default_theta, SimulationConfig(duration_s=0.1))
    assert log.diverged and log.cycles == 0
    assert reason in log.meta["diverged_reason"]


def test_joint_angles_beyond_the_limit_stop_the_run() -> None:
    robot = load_robot("jaco2")
    controller = Controller(robot, _Scripted(np.full(6, 2.0)), ControllerConfig(adapt=False))  # type: ignore[arg-type]
    target = FixedPoint(np.array([0.3, 0.4, 0.4]))
    theta0 = np.full(6, THETA_LIMIT_RAD - 0.0015)  # 2 rad/s x 1 ms steps cross the limit
    log = simulate(controller, target, theta0, SimulationConfig(duration_s=0.1))
    assert log.diverged and log.cycles == 1
    assert "|theta|" in log.meta["diverged_reason"]


@pytest.mark.parametrize("robot_name", ["jaco2", "panda"])
@pytest.mark.parametrize("cycles", [1, 7, 1000])
def test_the_memory_estimate_is_what_the_log_allocates(robot_name: str, cycles: int) -> None:
    robot = load_robot(robot_name)
    log = SimulationLog(cycles, robot.n, robot.l, robot.m)
    allocated = sum(a.nbytes for a in vars(log).values() if isinstance(a, np.ndarray))
    assert log_bytes(cycles, robot.n, robot.l, robot.m) == allocated


@pytest.mark.parametrize(
    ("duration_s", "max_log_bytes"), [(100000.0, None), (1.0, 1000), (20.0, 10**6)]
)
def test_an_over_large_log_is_refused_with_the_estimate(
    duration_s: float, max_log_bytes: int | None
) -> None:
    robot = load_robot("jaco2")
    controller = Controller(robot, get_solver("exact"))
    target = FixedPoint(np.array([0.3, 0.4, 0.4]))
    config = SimulationConfig(duration_s=duration_s)
    if max_log_bytes is not None:
        config = SimulationConfig(duration_s=duration_s, max_log_bytes=max_log_bytes)
    need = run_bytes(round(duration_s / 1e-3), robot.n, robot.l, robot.m)
    assert need > log_bytes(round(duration_s / 1e-3), robot.n, robot.l, robot.m)
    with pytest.raises(InvalidInputError, match="GiB for its log") as info:
        simulate(controller, target, robot.default_theta, config)
    assert f"{need / 1024**3:.3g} GiB" in str(info.value)
