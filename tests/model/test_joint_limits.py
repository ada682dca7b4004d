"""Joint-angle limits of URDF robots in Ω through (2.10c), on by default (issue 12.4)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rr_toolkit.cli import main
from rr_toolkit.loop.scenarios import DEFAULT_ALPHA_PER_S, Scenario, load_scenario, run_scenario
from rr_toolkit.loop.simulator import JOINT_LIMIT_BAND_RAD
from rr_toolkit.model.registry import load_robot

#: Per cycle θ ← θ + u dt with u ≤ α (θ_max − θ) and α dt = 0.01 < 1, so θ_max − θ never
#: changes sign: a limit is never crossed, up to the round-off of one addition.
ROUND_OFF_RAD = 1e-12


def test_alpha_auto_is_on_where_the_urdf_has_angle_limits() -> None:
    panda, jaco2 = load_robot("panda"), load_robot("jaco2")
    assert panda.has_position_limits and not jaco2.has_position_limits
    assert Scenario(robot="panda").controller_config().alpha == DEFAULT_ALPHA_PER_S
    assert Scenario(robot="jaco2").controller_config().alpha is None  # the chapter's set-up
    assert Scenario(robot="panda", alpha="off").controller_config().alpha is None
    assert Scenario(robot="panda", alpha=4.0).controller_config().alpha == 4.0


def test_panda_limits_scenario_holds_joint_1_at_its_limit() -> None:
    scenario = load_scenario("panda-limits")
    upper = load_robot("panda").joint_limits.upper[0]
    log, summary = run_scenario(scenario, "exact")
    assert not log.diverged
    assert 1 in summary["joints_at_limit"]
    assert summary["time_at_joint_limit_s"] > 2.0  # joint 1 gets there at t ~ 12 s of 16
    assert log.theta[:, 0].max() >= upper - JOINT_LIMIT_BAND_RAD
    assert summary["max_joint_limit_violation_rad"] <= ROUND_OFF_RAD
    # Without the angle term the same run turns joint 1 far past its limit.
    _, free = run_scenario(scenario.with_overrides(alpha="off"), "exact")
    assert free["max_joint_limit_violation_rad"] > 0.5


@pytest.mark.parametrize("solver", ["exact", "rnn", "jmpi"])
def test_a_joint_held_at_its_limit_never_leaves_it(solver: str) -> None:
    """Joint 4 starts on its upper limit and the target pulls it outward (off: it leaves)."""
    robot = load_robot("panda")
    theta0 = robot.default_theta.copy()
    theta0[3] = robot.joint_limits.upper[3]
    target = robot.position(theta0) + np.array([0.05, 0.0, 0.1])
    scenario = Scenario(
        robot="panda",
        theta0_rad=theta0.tolist(),
        trajectory={"kind": "fixed", "point": target.tolist()},
        duration_s=1.0,
    )
    log, summary = run_scenario(scenario, solver)
    assert not log.diverged
    assert np.all(log.theta[:, 3] <= robot.joint_limits.upper[3] + ROUND_OFF_RAD)
    assert np.all(log.theta >= robot.joint_limits.lower - ROUND_OFF_RAD)
    assert summary["time_at_joint_limit_s"] > 0.0
    if solver == "exact":
        _, free = run_scenario(scenario.with_overrides(alpha="off"), solver)
        assert free["max_joint_limit_violation_rad"] > 0.01


def test_alpha_flag(capsys) -> None:
    # k = 0.5 1/s keeps b0 within reach from the first cycle (no fallback, exit 0).
    argv = ["simulate", "--robot", "panda", "--solver", "exact", "--duration", "0.01", "--k", "0.5"]
    for flag, expected in (
        ([], DEFAULT_ALPHA_PER_S),
        (["--alpha", "off"], None),
        (["--alpha", "3"], 3.0),
    ):
        assert main([*argv, *flag]) == 0
        assert json.loads(capsys.readouterr().out)["alpha_per_s"] == expected
    assert main([*argv, "--alpha", "fast"]) == 2
    assert "'off' or 'auto'" in capsys.readouterr().err
    assert main([*argv, "--alpha", "-1"]) == 2
