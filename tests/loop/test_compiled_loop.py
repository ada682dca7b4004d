"""The compiled closed loop (rr_toolkit.loop.compiled_loop) against the Python loop.

The same scenario run with ``engine = "compiled"`` and ``engine = "python"`` gives the same log
every cycle: θ, x, â, e_o and Ω to 1e-12 (issue 29.3), and u, b₀, Ĵu to
``SOLVE_TOLERANCE · (1 + their size)`` — the bound tests/loop/test_compiled_step.py justifies for
one period: the compiled Ĵ and Pinocchio's are a few ulps apart and the solve amplifies them.  A
wrong term (a sign, a missing noise row, a stale Ω) costs 1e-6 or more within a cycle.  Every
built-in scenario, both tasks, with and without adaptation, the baselines, noise, angle limits.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from rr_toolkit import load_robot
from rr_toolkit.loop.controller import Controller
from rr_toolkit.loop.scenario_run import make_solver, run_scenario
from rr_toolkit.loop.scenarios import load_scenario, scenario_names
from rr_toolkit.loop.simulator import SimulationConfig, simulate

#: Largest difference of a state between the engines [rad, m].
TOLERANCE = 1e-12
#: u, b₀ and Ĵu: relative to 1 + their size (the module docstring).
SOLVE_TOLERANCE = 1e-10
#: Run length of the comparisons [s]: the infeasible start and a second of tracking.
DURATION_S = 1.5

STATES = ("x", "theta", "a_hat", "e_o", "lb", "ub", "t", "x_d", "e")
SOLVES = ("u", "b0", "J_hat_u")
EXACT_FIELDS = ("status", "fallback", "iterations", "cycles")


def _runs(scenario: Any, solver: str = "exact", **settings: Any) -> tuple[Any, Any]:
    """``(python log, compiled log)`` of ``scenario`` with ``settings`` replaced."""
    logs = []
    for engine in ("python", "compiled"):
        case = dataclasses.replace(scenario, engine=engine, **settings)
        logs.append(run_scenario(case, solver)[0])
    return logs[0], logs[1]


def _same(python: Any, compiled: Any) -> None:
    assert python.cycles == compiled.cycles and python.diverged == compiled.diverged
    k = python.cycles
    for name in EXACT_FIELDS:
        np.testing.assert_array_equal(getattr(compiled, name), getattr(python, name), name)
    for name in STATES:
        mine, theirs = getattr(compiled, name)[:k], getattr(python, name)[:k]
        np.testing.assert_allclose(mine, theirs, rtol=0, atol=TOLERANCE, err_msg=name)
    for name in SOLVES:
        mine, theirs = getattr(compiled, name)[:k], getattr(python, name)[:k]
        atol = SOLVE_TOLERANCE * (1.0 + float(np.max(np.abs(theirs), initial=0.0)))
        np.testing.assert_allclose(mine, theirs, rtol=0, atol=atol, err_msg=name)
    np.testing.assert_allclose(compiled.clip[:k], python.clip[:k], rtol=0, atol=TOLERANCE)


def _covered(log: Any, at_least: float = 0.5) -> None:
    """The compiled loop ran (most of) the cycles: the test fails if it silently stops."""
    assert log.meta["loop"] == "compiled", log.meta["loop"]
    assert log.meta["compiled_loop_cycles"] >= at_least * log.cycles


@pytest.mark.parametrize("name", scenario_names())
@pytest.mark.parametrize("adapt", [True, False])
def test_every_scenario_same_run(name: str, adapt: bool) -> None:
    python, compiled = _runs(load_scenario(name), duration_s=DURATION_S, adapt=adapt)
    _same(python, compiled)
    _covered(compiled)
    assert python.meta["loop"] == "python (engine = python)"


@pytest.mark.parametrize(
    ("name", "solver", "settings"),
    [
        ("circle", "jmpi", {}),
        ("panda-limits", "dls", {}),
        ("panda-pose", "dls", {}),
        ("circle", "exact", {"noise_std_m": 1e-4, "seed": 3}),
        ("square", "exact", {"rho": 0.7}),
        ("panda-pose", "exact", {"adaptation": "dead-zone"}),
        ("circle", "rnn", {}),
        ("panda-pose", "rnn", {}),
        ("panda-limits", "rnn", {"adaptation": "sigma"}),
    ],
)
def test_solvers_noise_and_laws_same_run(name: str, solver: str, settings: dict) -> None:
    python, compiled = _runs(load_scenario(name), solver, duration_s=DURATION_S, **settings)
    _same(python, compiled)
    assert compiled.meta["loop"] == "compiled"


def test_whole_chapter_circle_same_run() -> None:
    """20 s: the comparison holds over the chapter's whole run, not only its start."""
    python, compiled = _runs(load_scenario("circle"))
    _same(python, compiled)
    _covered(compiled, 0.95)


def test_noise_rows_are_the_per_cycle_draws() -> None:
    """The run's noise drawn at once equals 3 draws per cycle from the same seed."""
    rng = np.random.default_rng(7)
    per_cycle = np.array([rng.normal(0.0, 1e-3, 3) for _ in range(50)])
    np.testing.assert_array_equal(np.random.default_rng(7).normal(0.0, 1e-3, (50, 3)), per_cycle)


def test_log3_matches_pinocchio() -> None:
    from rr_toolkit.loop._loop_kernels import log3

    rng = np.random.default_rng(0)
    out = np.empty(3)
    angles = [0.0, 1e-9, 1e-6, 2e-5, 0.3, 1.0, 2.0, 3.0, np.pi - 0.1001]
    for angle in angles + list(rng.uniform(0.0, np.pi - 0.1001, 40)):
        axis = rng.normal(size=3)
        rotation = pin.exp3(angle * axis / np.linalg.norm(axis))
        assert log3(rotation, out)
        np.testing.assert_allclose(out, pin.log3(rotation), rtol=0, atol=1e-12)
    near_pi = pin.exp3(np.array([0.0, 0.0, np.pi - 0.09]))
    assert not log3(near_pi, out)  # left to Pinocchio (the Python cycle)


def _controller(name: str = "jaco2", solver: str = "exact", **config: Any) -> Controller:
    scenario = dataclasses.replace(load_scenario("circle"), **config)
    robot = load_robot(name)
    return Controller(robot, make_solver(scenario, solver), scenario.controller_config(robot))


def test_where_it_does_not_apply_says_why() -> None:
    scenario = load_scenario("circle")
    cases = {
        "engine = python": dataclasses.replace(scenario, engine="python"),
        "not 'kinematic'": dataclasses.replace(scenario, plant="dynamic"),
        "the period is not compiled": scenario,  # with osqp below
    }
    for why, case in cases.items():
        solver = "osqp" if why.startswith("the period") else "exact"
        log = run_scenario(dataclasses.replace(case, duration_s=0.05), solver)[0]
        assert log.meta["loop"].startswith("python (") and why in log.meta["loop"], why
        assert log.meta["compiled_loop_cycles"] == 0
    log = run_scenario(dataclasses.replace(scenario, duration_s=0.05), "exact", None, True)[0]
    assert "record_accuracy" in log.meta["loop"]
    short = dataclasses.replace(scenario, duration_s=0.05)
    log = run_scenario(short, "rnn", {"mode": "converge"})[0]
    assert "converge use" in log.meta["loop"]

    class Own(Controller):
        def step(self, *args: Any, **kwargs: Any) -> Any:
            return super().step(*args, **kwargs)

    robot = load_robot("jaco2")
    own = Own(robot, make_solver(scenario, "exact"), scenario.controller_config(robot))
    log = simulate(own, scenario.build_task_trajectory(robot, robot.default_theta),
                   robot.default_theta, SimulationConfig(duration_s=0.05))  # fmt: skip
    assert "step() is its own" in log.meta["loop"]


def test_divergence_is_the_python_loops() -> None:
    """A run that leaves the sane range stops at the same cycle with the same reason."""
    python, compiled = _runs(load_scenario("circle"), duration_s=2.0, gamma=1e5)
    assert python.diverged and compiled.diverged
    assert compiled.meta["diverged_reason"] == python.meta["diverged_reason"]
    _same(python, compiled)


def test_step_times_come_from_inside_the_loop() -> None:
    log = run_scenario(dataclasses.replace(load_scenario("circle"), duration_s=2.0), "exact")[0]
    times = log.step_time_s[: log.cycles]
    assert np.all(times > 0.0) and log.meta["compiled_loop_cycles"] >= 1500
    # The tracking half is all compiled cycles: there the period is one call, solve = step.
    np.testing.assert_array_equal(log.solve_time_s[1000:2000], log.step_time_s[1000:2000])
    assert float(np.sum(times)) <= log.meta["wall_time_s"]


def test_progress_is_reported_up_to_the_end() -> None:
    seen: list[int] = []
    scenario = dataclasses.replace(load_scenario("circle"), duration_s=10.0)
    log = run_scenario(scenario, "exact", progress=seen.append)[0]
    assert seen == sorted(seen) and seen[-1] == log.cycles == 10_000
    assert len(seen) >= 3  # between the compiled calls, not only at the end


def test_loop_object_counts_and_plant_state() -> None:
    """The kinematic plant's θ and period count after a compiled run are the log's."""
    from rr_toolkit.loop.kinematic_plant import KinematicPlant

    controller = _controller()
    robot = controller.robot
    plant = KinematicPlant(robot)
    scenario = load_scenario("circle")
    trajectory = scenario.build_task_trajectory(robot, robot.default_theta)
    log = simulate(controller, trajectory, robot.default_theta,
                   SimulationConfig(duration_s=0.5), plant=plant)  # fmt: skip
    assert plant.statistics().periods == log.cycles == controller.cycles
    last = log.theta[log.cycles - 1] + log.u[log.cycles - 1] * controller.config.dt_s
    np.testing.assert_allclose(plant.theta, last, rtol=0, atol=1e-15)


def test_environment_engine_override(monkeypatch: pytest.MonkeyPatch) -> None:
    from rr_toolkit.core.errors import UnknownNameError
    from rr_toolkit.loop.setting_kinds import ENGINE_ENVIRONMENT

    scenario = dataclasses.replace(load_scenario("circle"), duration_s=0.05)
    monkeypatch.setenv(ENGINE_ENVIRONMENT, "python")
    assert run_scenario(scenario, "exact")[0].meta["loop"] == "python (engine = python)"
    assert _controller().engine == "python"
    robot = load_robot("jaco2")
    mine = Controller(robot, make_solver(scenario, "exact"), engine="compiled")
    assert mine.engine == "compiled"  # an explicit engine wins over the environment
    monkeypatch.setenv(ENGINE_ENVIRONMENT, "fast")
    with pytest.raises(UnknownNameError, match="'fast'.*compiled, python.*RR_TOOLKIT_ENGINE"):
        _controller()
    monkeypatch.setenv(ENGINE_ENVIRONMENT, "")
    assert _controller().engine == "compiled"


def test_study_engine_flag_sets_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    import os

    from rr_toolkit.loop.setting_kinds import ENGINE_ENVIRONMENT
    from rr_toolkit.runner.exit_status import UsageError
    from rr_toolkit.runner.flags import parse_study_args, study_parser

    monkeypatch.setenv(ENGINE_ENVIRONMENT, "")  # recorded: undone after the test, whatever it sets
    monkeypatch.delenv(ENGINE_ENVIRONMENT)
    parser = study_parser("a-study", "A study.", "results/x")
    parse_study_args(parser, [])
    assert ENGINE_ENVIRONMENT not in os.environ  # without the flag: each scenario's engine
    parse_study_args(parser, ["--engine", "python"])
    assert os.environ[ENGINE_ENVIRONMENT] == "python"
    with pytest.raises(UsageError, match="invalid choice: 'numba'"):
        parse_study_args(parser, ["--engine", "numba"])


def test_step_times_without_the_counter(monkeypatch: pytest.MonkeyPatch) -> None:
    """Where the time-stamp counter is not read, a call's cycles share its mean time."""
    from rr_toolkit.loop import compiled_loop

    monkeypatch.setattr(compiled_loop, "USE_TICKS", False)
    log = run_scenario(dataclasses.replace(load_scenario("circle"), duration_s=2.0), "exact")[0]
    tracking = log.step_time_s[1000:2000]  # one compiled call (CHUNK_CYCLES > 1603)
    assert log.meta["compiled_loop_cycles"] >= 1500 and np.all(tracking > 0.0)
    assert np.unique(tracking).size == 1


def test_an_orientation_error_near_pi_is_left_to_pinocchio() -> None:
    """A pose target 3.1 rad away: those cycles run on the Python loop (Pinocchio's log3)."""
    from rr_toolkit.loop.trajectories import FixedPoint, OrientationPath, PoseTrajectory

    logs = []
    for engine in ("python", "compiled"):
        robot = load_robot("panda")
        theta0 = robot.default_theta
        turn = pin.exp3(np.array([0.0, 0.0, 3.1])) @ robot.rotation(theta0)
        target = PoseTrajectory(FixedPoint(robot.position(theta0)), OrientationPath(turn))
        scenario = dataclasses.replace(load_scenario("panda-pose"), engine=engine)
        controller = Controller(robot, make_solver(scenario, "exact"),
                                scenario.controller_config(robot))  # fmt: skip
        logs.append(simulate(controller, target, theta0, SimulationConfig(duration_s=1.5)))
    python, compiled = logs
    _same(python, compiled)
    near_pi = np.linalg.norm(compiled.e_o[: compiled.cycles], axis=1) >= np.pi - 0.1
    assert near_pi[0] and not near_pi[-1]  # it starts near π and turns away from it
    assert 0 < compiled.meta["compiled_loop_cycles"] <= compiled.cycles - int(near_pi.sum())
