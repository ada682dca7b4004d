"""The plant option of the closed loop (SPEC §5 "Plants"): kinematic by default, or dynamic."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from rr_toolkit import load_scenario, run_scenario
from rr_toolkit.core.errors import InvalidInputError, UnknownNameError


def test_the_default_plant_is_the_chapters_kinematic_one() -> None:
    """θ(k+1) = θ(k) + u(k)·dt, to the last bit: the same runs as before the plant option."""
    log, summary = run_scenario(load_scenario("circle").with_overrides(duration_s=0.2), "exact")
    dt = log.meta["dt_s"]
    np.testing.assert_array_equal(log.theta[1:], log.theta[:-1] + log.u[:-1] * dt)
    assert summary["plant"] == "kinematic"
    assert summary["plant_statistics"]["inner_steps"] == log.cycles
    assert not log.velocity_error.any()


def test_a_dynamic_run_reports_its_plant() -> None:
    scenario = load_scenario("regulation").with_overrides(
        duration_s=0.1, plant="dynamic", plant_settings={"delay_periods": 1}
    )
    log, summary = run_scenario(scenario, "exact")
    stats = summary["plant_statistics"]
    assert summary["plant"] == "dynamic"
    assert stats["periods"] == log.cycles and stats["inner_steps"] == 10 * log.cycles
    robot = scenario.build_robot()
    limits = robot.dynamics_model(robot.true_parameters).effort_limits_Nm
    assert np.all(np.array(stats["max_abs_torque_Nm"]) <= limits + 1e-9)
    assert log.velocity_error.max() > 0.0  # the arm lags its command (one period, and inertia)
    assert np.isfinite(log.theta).all()


@pytest.mark.parametrize(
    ("overrides", "error"),
    [
        ({"plant": "hydraulic"}, UnknownNameError),
        ({"plant": "dynamic", "plant_settings": {"stiffness": 3}}, UnknownNameError),
        ({"plant": "kinematic", "plant_settings": {"delay_periods": 1}}, InvalidInputError),
        ({"plant": "dynamic", "plant_settings": {"delay_periods": -1}}, InvalidInputError),
    ],
)
def test_bad_plant_options_are_refused(overrides: dict[str, object], error: type) -> None:
    with pytest.raises(error):
        scenario = load_scenario("regulation").with_overrides(duration_s=0.01, **overrides)
        run_scenario(scenario, "exact")


def test_the_cli_runs_a_dynamic_plant_and_refuses_settings_without_it() -> None:
    base = [sys.executable, "-m", "rr_toolkit", "simulate", "--solver", "exact"]
    ok = subprocess.run(
        [*base, "--duration", "0.05", "--plant", "dynamic", "--plant-setting", "gravity=true"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert ok.returncode in (0, 1), ok.stderr  # 1: every cycle fell back (b0 out of reach)
    assert json.loads(ok.stdout)["plant"] == "dynamic"
    bad = subprocess.run(
        [*base, "--duration", "0.05", "--delay-periods", "1"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert bad.returncode == 2 and "--plant dynamic" in bad.stderr and not bad.stdout
