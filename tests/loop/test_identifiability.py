"""What a run can identify: the excitation matrix ∫YᵀY dt (rr_toolkit.loop.identifiability)."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from rr_toolkit import InvalidInputError, Robot, load_robot
from rr_toolkit.loop import identifiability
from rr_toolkit.loop.controller import Controller, ControllerConfig
from rr_toolkit.loop.identifiability import Excitation, ExcitationAccumulator, excitation_from_log
from rr_toolkit.loop.scenarios import load_scenario
from rr_toolkit.loop.simulator import SimulationConfig, SimulationLog, simulate
from rr_toolkit.qp.registry import get_solver


def test_accumulator_names_a_zero_column() -> None:
    rng = np.random.default_rng(2)
    acc = ExcitationAccumulator([f"p{i}" for i in range(4)])
    for _ in range(50):
        Y = rng.normal(size=(3, 4))
        Y[:, 2] = 0.0
        acc.add(Y, 0.01)
    excitation = acc.result()
    assert excitation.rank == 3
    assert excitation.unexcited_parameters == ["p2"]
    assert excitation.eigenvalues[-1] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(excitation.projector() @ np.eye(4)[2], 0.0, atol=1e-12)


@pytest.fixture(scope="module")
def circle_run() -> tuple[SimulationLog, Robot]:
    robot = load_robot("jaco2")
    controller = Controller(robot, get_solver("exact"), ControllerConfig())
    log = simulate(
        controller,
        load_scenario("circle").build_trajectory(),
        robot.default_theta,
        SimulationConfig(duration_s=0.5),
    )
    return log, robot


def test_d1_is_not_excited_on_jaco2(circle_run: tuple[SimulationLog, Robot]) -> None:
    log, robot = circle_run
    excitation = excitation_from_log(log, robot)
    assert excitation.unexcited_parameters == ["d1"]
    assert excitation.rank == 5
    assert excitation.smallest_excited_eigenvalue > 0
    full, projected = excitation.parameter_errors(log.a_hat[-1], robot.true_parameters)
    assert projected <= full
    # d1's error (0.2755 - 0.25 m, never adapted) is outside the excited subspace
    d1_error = abs(log.a_hat[-1][0] - robot.true_parameters[0])
    assert projected**2 <= full**2 - d1_error**2 + 1e-12


def test_excitation_matches_a_stacked_regressor_svd(
    circle_run: tuple[SimulationLog, Robot],
) -> None:
    """M = AᵀA for A the stacked √(every·dt)·Y, with Y from the independent reference."""
    log, robot = circle_run
    every = 5
    excitation = excitation_from_log(log, robot, every=every)
    weight = np.sqrt(every * (log.t[1] - log.t[0]))
    stacked = np.vstack(
        [
            weight * robot.regressor_reference(log.theta[k], log.u[k])
            for k in range(0, log.cycles, every)
        ]
    )
    _, sv, vt = np.linalg.svd(stacked, full_matrices=False)
    np.testing.assert_allclose(excitation.eigenvalues, sv**2, rtol=1e-8, atol=1e-12 * sv[0] ** 2)
    rank = int(np.sum(sv >= 1e-3 * sv[0]))
    assert rank == excitation.rank
    basis = vt[:rank].T
    np.testing.assert_allclose(excitation.projector(), basis @ basis.T, atol=1e-8)


def test_excitation_rejects_bad_arguments(circle_run: tuple[SimulationLog, Robot]) -> None:
    log, robot = circle_run
    with pytest.raises(InvalidInputError, match="every"):
        excitation_from_log(log, robot, every=0)
    with pytest.raises(InvalidInputError, match="rtol"):
        Excitation.from_matrix(np.eye(2), ["a", "b"], rtol=0.0)


def test_module_names_exist_and_are_documented() -> None:
    for name in identifiability.__all__:
        obj = getattr(identifiability, name)
        if inspect.isclass(obj) or inspect.isfunction(obj):
            assert inspect.getdoc(obj), name


def test_simulate_summary_reports_what_the_run_identified() -> None:
    """run_scenario's summary: rank, smallest excited eigenvalue, d1 unexcited, strict JSON.

    The excited-subspace error is the full error projected, so never larger than it; with
    adaptation off â stays at a⁰, so both errors are ‖a⁰ − a‖ projected (not zero).
    """
    import json

    from rr_toolkit.loop.scenarios import load_scenario, run_scenario

    scenario = load_scenario("circle").with_overrides(duration_s=0.5)
    log, summary = run_scenario(scenario, "exact")
    block = summary["excitation"]
    json.dumps(block, allow_nan=False)
    assert block["excitation_rank"] == 5 and block["unexcited_parameters"] == ["d1"]
    assert block["smallest_excited_eigenvalue_per_s"] > 0.0
    assert 0.0 < block["excited_parameter_error_m"] <= block["parameter_error_m"]
    off_log, off = run_scenario(scenario.with_overrides(adapt=False), "exact")
    a0_error = float(np.linalg.norm(off_log.a_hat[-1] - np.array(summary["true_parameters_m"])))
    assert off["excitation"]["parameter_error_m"] == pytest.approx(a0_error, rel=1e-12)
