"""The damped least-squares fallback near singularities (issue 27.4).

Rule (:func:`rr_toolkit.loop.controller.fallback_damping`): λ² = λ_max²(1 − (σ_min/ε)²) while
σ_min(Ĵ) < ε, else 0 (the undamped fallback, unchanged).  Measured on arms started straight
(θ(0) = 0) toward the JACO2's far point [0.3, 0.4, 0.4] m, where the undamped fallback flipped
joints ±2 rad/s between cycles: mean |Δu| per fallback cycle, undamped → damped (3 s runs):
UR5 1.35 → 0.004 rad/s, xArm7 2.78 → 0.0027 rad/s.
"""

from __future__ import annotations

import numpy as np
import pytest
from rr_toolkit.robots import example_robot_data_dir

from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.loop.controller import ControllerConfig, fallback_damping
from rr_toolkit.loop.scenarios import DEFAULT_FALLBACK_DAMPING_SIGMA, Scenario, run_scenario
from rr_toolkit.model.registry import load_robot

FAR = {"kind": "fixed", "point": [0.3, 0.4, 0.4]}
#: The issue's target for the damped fallback [rad/s per cycle].
CALM_RAD_S = 0.05


def test_the_damping_rule() -> None:
    J = np.diag([1.0, 0.5, 0.1])
    assert fallback_damping(J, 0.1, 0.05) == 0.0  # σ_min = ε: undamped
    assert fallback_damping(J, 0.2, 0.05) == pytest.approx(0.05**2 * (1 - 0.25))
    assert fallback_damping(np.diag([1.0, 0.5, 0.0]), 0.2, 0.05) == pytest.approx(0.05**2)
    assert fallback_damping(np.diag([1.0, 0.5, 0.0]), 0.0, 0.05) == 0.0  # ε = 0: off
    with pytest.raises(InvalidInputError, match="fallback_damping_sigma"):
        ControllerConfig(fallback_damping_sigma=-1.0)


def test_the_chapter_robot_keeps_the_undamped_fallback() -> None:
    jaco2, kinova = load_robot("jaco2"), load_robot("kinova")
    assert Scenario().controller_config(jaco2).fallback_damping_sigma == 0.0
    assert Scenario().controller_config(kinova).fallback_damping_sigma == (
        DEFAULT_FALLBACK_DAMPING_SIGMA
    )
    assert (
        Scenario(fallback_damping_sigma=0.1).controller_config(jaco2).fallback_damping_sigma == 0.1
    )


def _mean_du_on_fallback(urdf: str, frame: str, n: int, sigma: float | None) -> float:
    path = example_robot_data_dir() / urdf
    if not path.is_file():
        pytest.skip(f"example-robot-data has no {urdf}")
    scenario = Scenario(
        robot={"urdf": str(path), "frame": frame},
        theta0_rad=[0.0] * n,
        trajectory=FAR,
        duration_s=0.6,
        fallback_damping_sigma=sigma,
    )
    log, _ = run_scenario(scenario, "exact")
    fallback = log.fallback[1:]
    assert fallback.sum() > 100  # the case is what it claims: the fallback runs
    return float(np.abs(np.diff(log.u, axis=0))[fallback].mean())


@pytest.mark.parametrize(
    ("urdf", "frame", "n"),
    [
        ("ur_description/urdf/ur5_robot.urdf", "tool0", 6),
        ("xarm_description/urdf/xarm7.urdf", "link_eef", 7),
    ],
)
def test_the_damped_fallback_does_not_flip_the_command(urdf: str, frame: str, n: int) -> None:
    assert _mean_du_on_fallback(urdf, frame, n, None) < CALM_RAD_S
    assert _mean_du_on_fallback(urdf, frame, n, 0.0) > 10 * CALM_RAD_S  # undamped: it flips


def test_a_run_that_solved_no_cycle_names_the_likely_cause(tmp_path, capsys) -> None:
    from rr_toolkit.cli import main

    far = tmp_path / "far.toml"
    far.write_text('[trajectory]\nkind = "fixed"\npoint = [3.0, 4.0, 4.0]\n', encoding="utf-8")
    argv = ["simulate", "--scenario", str(far), "--robot", "kinova", "--solver", "exact"]
    assert main([*argv, "--duration", "0.05"]) == 1
    err = capsys.readouterr().err
    assert "every cycle fell back" in err
    assert "m from the first joint, beyond the reach 1.1 m" in err  # 6.3 m away
    assert "--solver dls" in err and "a nearer target" in err


def test_the_hint_sees_an_estimate_that_made_j_hat_singular() -> None:
    """xArm7 from θ = 0 toward the far point: every cycle falls back and the chapter's law
    adapts â until Ĵ = J(θ, â) is singular (σ_min 3.7e-6 m/rad at 1 s, 0.18 with a⁰)."""
    path = example_robot_data_dir() / "xarm_description/urdf/xarm7.urdf"
    if not path.is_file():
        pytest.skip("example-robot-data has no xArm7")
    scenario = Scenario(
        robot={"urdf": str(path), "frame": "link_eef"},
        theta0_rad=[0.0] * 7,
        trajectory=FAR,
        duration_s=1.0,
    )
    _, summary = run_scenario(scenario, "exact")
    assert "ended (near) singular" in summary["failure_hint"]
    assert "--adaptation feasible-only" in summary["failure_hint"]
    _, held = run_scenario(scenario.with_overrides(adaptation="feasible-only"), "exact")
    assert held["fallback_count"] < held["cycles"] and "failure_hint" not in held
