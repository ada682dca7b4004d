"""The closed loop on short horizons: convergence, boundedness, Ω, V₃, logs, errors, fallback."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from tolerances import RNN_BOX_TOL_RAD_S

from rr_toolkit import InvalidInputError, RRToolkitError, UnknownNameError, load_robot
from rr_toolkit.cli import main
from rr_toolkit.loop.controller import Controller, ControllerConfig
from rr_toolkit.loop.scenarios import Scenario, load_scenario, run_scenario
from rr_toolkit.loop.simulator import SimulationConfig, simulate
from rr_toolkit.loop.trajectories import (
    FunctionTrajectory,
    Waypoints,
    chapter_square,
    waypoints_from_csv,
)
from rr_toolkit.qp.registry import get_solver

SUMMARY_KEYS = {
    "convergence_time_s",
    "error_rms_last_half_m",
    "error_max_last_half_m",
    "peak_abs_error_after_transient_m",
    "max_abs_u_rad_s",
    "time_outside_omega_s",
    "fallback_count",
    "final_a_hat_m",
    "median_step_time_us",
    "p95_step_time_us",
}


def short(name: str, **overrides: object) -> Scenario:
    return load_scenario(name).with_overrides(**{"duration_s": 2.0, **overrides})


@pytest.mark.parametrize(("solver", "duration_s"), [("exact", 2.0), ("rnn", 10.0)])
def test_regulation_converges(solver: str, duration_s: float) -> None:
    """Below 1 mm and staying there, at the chapter's settings.

    The RNN gets a longer horizon: at θ(0) the estimated Jacobian has σ_min ≈ 2.7e-3, and the
    network's slowest mode has time constant ε/σ² (the root −σ² of s² + s + σ² = 0 in units of
    1/ε), so with ε = 0.008 s it lags the exact solver by seconds (6.2 s measured over 20 s).
    """
    log, summary = run_scenario(short("regulation", duration_s=duration_s), solver)
    assert summary["convergence_time_s"] is not None
    assert summary["convergence_time_s"] < duration_s - 1.0
    assert np.linalg.norm(log.e[-1]) < 1e-3


def test_regulation_with_known_parameters_and_no_adaptation_goes_below_1_mm() -> None:
    log, summary = run_scenario(short("regulation", a_hat0="true", adapt=False), "exact")
    assert np.linalg.norm(log.e[-1]) < 1e-3
    np.testing.assert_array_equal(log.a_hat[-1], load_robot("jaco2").true_parameters)


@pytest.mark.parametrize(("solver", "fraction"), [("exact", 0.05), ("rnn", 1.0)])
def test_circle_error_stays_bounded(solver: str, fraction: float) -> None:
    """After 1 s, ‖e‖ stays below ``fraction`` of ‖e(0)‖ = 0.40 m.

    The exact QP settles within 1 s to the model-error floor (≈ 6 mm measured).  The RNN at the
    chapter's ε = 0.008 s does not settle in 2 s (its slow modes ε/σ² near the start
    configuration, where σ_min(Ĵ) ≈ 2.7e-3): bounded is all that holds, and all that is asserted
    (0.23 m max after 1 s measured; 20 s runs are in the reproduction report).
    """
    log, _ = run_scenario(short("circle"), solver)
    norm = log.error_norm()
    assert np.isfinite(norm).all()
    assert norm[log.t >= 1.0].max() < fraction * norm[0]


@pytest.mark.parametrize(
    ("solver", "tol"), [("exact", 0.0), ("jmpi", 0.0), ("dls", 0.0), ("rnn", RNN_BOX_TOL_RAD_S)]
)
def test_box_never_violated(solver: str, tol: float) -> None:
    for name in ("regulation", "square"):
        log, summary = run_scenario(short(name), solver)
        assert summary["max_box_violation_rad_s"] <= tol, name


def test_lyapunov_v3_is_non_increasing_when_the_qp_is_solved_exactly() -> None:
    """(2.28): V̇₃ = −k|e|² ≤ 0 when Ĵu = b₀ holds; checked cycle by cycle on feasible cycles.

    The discrete loop holds u over each 1 ms period and adapts with explicit Euler, so V₃'s
    increment is −k dt |e|² + O(dt²); on the smooth circle it must never increase.
    """
    scenario = short("circle", duration_s=3.0)
    log, _ = run_scenario(scenario, "exact")
    robot = scenario.build_robot()
    v3 = log.lyapunov_v3(robot.true_parameters, np.full(robot.l, scenario.gamma))
    feasible = ~log.fallback[:-1] & ~log.fallback[1:]
    increments = np.diff(v3)[feasible]
    assert feasible.sum() > 2000
    assert increments.max() <= 1e-12
    assert v3[-1] < 0.7 * v3[0]


def test_infeasible_cycles_engage_and_count_the_fallback() -> None:
    # At the start of regulation b₀ = 8 e(0) is out of reach inside the ±2 rad/s box.
    log, summary = run_scenario(short("regulation"), "exact")
    assert summary["fallback_count"] == int(log.fallback.sum()) > 0
    assert log.fallback[0]
    assert np.all(log.box_violation[log.fallback] == 0.0)
    assert summary["status_counts"]["infeasible"] == summary["fallback_count"]


@pytest.mark.parametrize("policy", ["task_scaling", "zero"])
def test_fallback_policies_are_configurable(policy: str) -> None:
    _, summary = run_scenario(short("regulation", fallback=policy, duration_s=0.03), "exact")
    assert summary["fallback_count"] > 0 and summary["max_box_violation_rad_s"] == 0.0


def test_the_rnn_never_uses_the_fallback() -> None:
    _, summary = run_scenario(short("regulation", duration_s=0.5), "rnn")
    assert summary["fallback_count"] == 0


def test_csv_columns_and_summary_keys(tmp_path) -> None:
    log, summary = run_scenario(short("square", duration_s=0.2), "exact")
    assert SUMMARY_KEYS <= set(summary)
    path = log.write_csv(tmp_path / "run.csv")
    with path.open() as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == log.columns()
    assert len(rows) == 1 + log.cycles == 201
    assert {"t_s", "u_6_rad_s", "a_hat_6_m", "status", "fallback", "step_time_us"} <= set(rows[0])
    assert not list(tmp_path.glob(".*tmp"))


def test_identical_seeds_give_identical_runs() -> None:
    scenario = short("circle", duration_s=0.3, noise_std_m=1e-4, seed=3)
    one, _ = run_scenario(scenario, "exact")
    two, _ = run_scenario(scenario, "exact")
    other, _ = run_scenario(scenario.with_overrides(seed=4), "exact")
    np.testing.assert_array_equal(one.u, two.u)
    np.testing.assert_array_equal(one.a_hat, two.a_hat)
    assert not np.array_equal(one.u, other.u)


def test_user_defined_callable_trajectory() -> None:
    robot = load_robot("jaco2")
    x0 = robot.position(robot.default_theta)

    def line(t: float) -> tuple[np.ndarray, np.ndarray]:
        v = np.array([0.0, 0.0, 0.05])
        return x0 + v * t, v

    controller = Controller(robot, get_solver("exact"), ControllerConfig(), robot.true_parameters)
    log = simulate(
        controller, FunctionTrajectory(line), robot.default_theta, SimulationConfig(duration_s=0.5)
    )
    assert log.cycles == 500 and log.error_norm().max() < 1e-3


def test_waypoints_from_csv(tmp_path) -> None:
    path = tmp_path / "wp.csv"
    path.write_text("x,y,z,duration_s\n0.3,0.4,0.4,1.0\n0.3,0.35,0.4,1.0\n0.3,0.35,0.35,\n")
    traj = waypoints_from_csv(path)
    np.testing.assert_allclose(traj(0.5)[0], [0.3, 0.375, 0.4])
    np.testing.assert_allclose(traj(5.0)[0], [0.3, 0.35, 0.35])
    toml = tmp_path / "wp.toml"
    toml.write_text(f'duration_s = 0.3\n[trajectory]\nkind = "csv"\npath = "{path}"\n')
    _, summary = run_scenario(load_scenario(toml), "exact")
    assert summary["cycles"] == 300


def test_square_corners_at_quarter_periods() -> None:
    square = chapter_square()
    for i, corner in enumerate([(0.4, 0.3, 0.4), (0.3, 0.2, 0.2), (0.2, 0.3, 0.3)], start=1):
        np.testing.assert_allclose(square(3.14 * i)[0], corner, atol=1e-12)


# --------------------------------------------------------------------------------- errors
def test_nan_in_a_trajectory_is_a_clear_error() -> None:
    robot = load_robot("jaco2")
    bad = FunctionTrajectory(lambda t: ([0.3, float("nan"), 0.4], [0, 0, 0]))
    controller = Controller(robot, get_solver("exact"))
    with pytest.raises(InvalidInputError, match="x_d at t=0"):
        simulate(controller, bad, robot.default_theta, SimulationConfig(duration_s=0.1))


@pytest.mark.parametrize(
    ("text", "error", "message"),
    [
        ("duration_s = [", InvalidInputError, "not valid TOML"),
        ("durations = 3\n", UnknownNameError, "unknown scenario key 'durations'"),
        ('[trajectory]\nkind = "spiral"\n', UnknownNameError, "trajectory kind 'spiral'"),
        (
            '[trajectory]\nkind = "circle"\ncenter = [0.3, 0.3, 0.3]\n',
            InvalidInputError,
            "radius_m",
        ),
        ('[trajectory]\nkind = "fixed"\npoint = [0.3, 0.4]\n', InvalidInputError, "3 entries"),
        ('fallback = "pray"\n', UnknownNameError, "box_least_squares"),
    ],
)
def test_bad_scenario_files(tmp_path, text: str, error: type, message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(error, match=message):
        scenario = load_scenario(path)
        scenario.controller_config()


def test_unknown_scenario_and_solver() -> None:
    with pytest.raises(
        UnknownNameError, match="circle, panda-limits, panda-pose, regulation, square"
    ):
        load_scenario("figure8")
    with pytest.raises(UnknownNameError, match="unknown solver 'osq'"):
        run_scenario(short("regulation"), "osq")


def test_waypoints_validate() -> None:
    with pytest.raises(InvalidInputError, match="durations"):
        Waypoints(np.zeros((3, 3)), np.array([1.0, -1.0, 1.0]))


def test_simulate_cli_writes_csv_and_prints_summary(tmp_path, capsys) -> None:
    out = tmp_path / "run.csv"
    argv = [
        "simulate",
        "--scenario",
        "regulation",
        "--solver",
        "exact",
        "--duration",
        "0.5",  # past the first 0.32 s, where b0 is out of reach and every cycle falls back
        "--no-adapt",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert SUMMARY_KEYS <= set(summary) and out.is_file()
    assert summary["adapt"] is False


def test_simulate_cli_reports_errors(capsys) -> None:
    assert main(["simulate", "--solver", "nope", "--duration", "0.1"]) == 2
    assert "unknown solver 'nope'" in capsys.readouterr().err
    assert issubclass(UnknownNameError, RRToolkitError)


def test_angle_limits_shrink_omega_with_alpha() -> None:
    """(2.10c): u_max = min(α(θ_max − θ), θ̇_max); near a limit the box keeps θ inside."""
    from rr_toolkit.qp.problem import velocity_box

    robot = load_robot("panda")
    theta = robot.default_theta.copy()
    upper = robot.joint_limits.upper
    theta[3] = upper[3] - 1e-4  # joint 4 just below its upper limit
    lb, ub = velocity_box(theta, robot.speed_limits, robot.joint_limits, alpha=10.0)
    assert ub[3] == pytest.approx(10.0 * 1e-4)
    np.testing.assert_array_equal(lb <= ub, True)
    assert np.all(ub <= robot.speed_limits.upper) and np.all(lb >= robot.speed_limits.lower)
    config = ControllerConfig(alpha=10.0, speed_limit_rad_s=None)
    controller = Controller(robot, get_solver("exact"), config, robot.true_parameters)
    x = robot.position(theta)
    push = x + np.array([0.05, 0.0, 0.05])  # a target that asks for more than Ω allows
    out = controller.step(theta, x, push, np.zeros(3))
    assert out.qp.box_violation(out.u) == 0.0
    assert theta[3] + out.u[3] * config.dt_s <= upper[3]
    with pytest.raises(InvalidInputError, match="alpha"):
        ControllerConfig(alpha=-1.0)


def test_simulate_cli_speed_limit_from_the_urdf(capsys, tmp_path) -> None:
    # --perturb 0: the URDF's Panda, whose 173 infeasible start cycles end within the 0.3 s.
    # The target is the chapter's JACO2 point [0.3, 0.4, 0.4] m, far from Panda's home (the
    # built-in regulation is relative to the robot now), so that u saturates.
    far = tmp_path / "far.toml"
    far.write_text('[trajectory]\nkind = "fixed"\npoint = [0.3, 0.4, 0.4]\n', encoding="utf-8")
    argv = [
        "simulate",
        "--scenario",
        str(far),
        "--robot",
        "panda",
        "--solver",
        "exact",
        "--duration",
        "0.3",
        "--perturb",
        "0",
    ]
    assert main([*argv, "--speed-limit", "urdf"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["max_abs_u_rad_s"] > 2.0  # Panda's wrist joints may reach 2.61 rad/s
    assert summary["max_abs_u_rad_s"] <= 2.61 + 1e-9
    # Inside +-1 rad/s, b0 stays out of reach for all 0.3 s: every cycle falls back (exit 1).
    assert main([*argv, "--speed-limit", "1.0"]) == 1
    captured = capsys.readouterr()
    assert json.loads(captured.out)["max_abs_u_rad_s"] <= 1.0 + 1e-9
    assert "every cycle fell back" in captured.err
    assert main([*argv, "--speed-limit", "fast"]) == 2
    assert "'urdf'" in capsys.readouterr().err


# ------------------------------------------------- the public closed-loop API (issue 10.5, 10.6)
def test_a_new_trajectory_kind_is_one_class_reachable_from_toml_and_the_cli(
    tmp_path, capsys
) -> None:
    from rr_toolkit.loop.trajectories import (
        TRAJECTORY_KINDS,
        Key,
        number,
        register_trajectory,
        vector3,
    )

    @register_trajectory
    class Line:
        """x_d = start + v t along y."""

        KIND = "test-line"
        KEYS = {"start": Key(vector3, "start [m]"), "speed_m_s": Key(number, "[m/s]", 0.01)}

        def __init__(self, start: np.ndarray, speed_m_s: float) -> None:
            self.start, self.v = start, np.array([0.0, speed_m_s, 0.0])

        @classmethod
        def from_keys(cls, start: np.ndarray, speed_m_s: float) -> Line:
            return cls(start, speed_m_s)

        def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
            return self.start + self.v * t, self.v

    try:
        path = tmp_path / "line.toml"
        path.write_text("[trajectory]\nkind = 'test-line'\nstart = [0.3, 0.3, 0.4]\n")
        trajectory = load_scenario(path).build_trajectory()
        assert isinstance(trajectory, Line) and trajectory(2.0)[0][1] == pytest.approx(0.32)
        assert main(["trajectories", "--json"]) == 0
        listed = json.loads(capsys.readouterr().out)
        assert listed["test-line"] == {
            "start": "vector3: start [m]",
            "speed_m_s": "number: [m/s] (default 0.01)",
        }
        assert main(["simulate", "--scenario", str(path), "--duration", "0.01"]) == 0
        assert json.loads(capsys.readouterr().out)["scenario"] == "line"
        path.write_text("[trajectory]\nkind = 'test-line'\nstart = [0.3, 0.3]\n")
        with pytest.raises(InvalidInputError, match="trajectory.start must have 3 entries"):
            load_scenario(path)
    finally:
        TRAJECTORY_KINDS.pop("test-line")


def test_log_to_dict_matches_the_csv(tmp_path) -> None:
    from rr_toolkit.loop.simulator import STATUSES

    log, _ = run_scenario(short("regulation", duration_s=0.05), "exact")
    table = log.to_dict()
    assert list(table) == log.columns()
    assert all(len(column) == log.cycles for column in table.values())
    with log.write_csv(tmp_path / "run.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert [r["status"] for r in rows] == list(table["status"])
    assert set(table["status"]) <= {s.value for s in STATUSES}
    np.testing.assert_allclose([float(r["u_3_rad_s"]) for r in rows], table["u_3_rad_s"], rtol=1e-8)
    np.testing.assert_array_equal(table["theta_2_rad"], log.theta[:, 1])


def test_log_to_dataframe_or_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    log, _ = run_scenario(short("regulation", duration_s=0.01), "rnn")
    monkeypatch.setitem(sys.modules, "pandas", None)  # as if pandas were not installed
    with pytest.raises(ImportError, match="pip install pandas"):
        log.to_dataframe()
    monkeypatch.undo()
    pandas = pytest.importorskip("pandas")
    frame = log.to_dataframe()
    assert isinstance(frame, pandas.DataFrame) and list(frame.columns) == log.columns()
    assert frame.attrs["solver"] == "rnn"


def test_status_codes_are_public_and_round_trip() -> None:
    from rr_toolkit.loop.simulator import STATUS_CODES, STATUSES
    from rr_toolkit.qp.result import Status

    assert list(STATUSES) == list(Status)
    assert all(STATUSES[STATUS_CODES[s]] is s for s in Status)


def test_parameter_values_is_public_and_the_old_name_still_works() -> None:
    robot = load_robot("jaco2")
    nominal = Scenario.parameter_values(robot, "nominal")
    np.testing.assert_array_equal(nominal, robot.nominal_parameters)
    np.testing.assert_array_equal(Scenario._params(robot, "nominal", "a_hat0"), nominal)
    with pytest.raises(InvalidInputError, match="a_hat0 must have 6 entries"):
        Scenario.parameter_values(robot, [0.1, 0.2], "a_hat0")
    with pytest.raises(UnknownNameError, match=r"'best'.*given as plant_params"):
        Scenario.parameter_values(robot, "best", "plant_params")


def test_progress_bar_only_on_a_terminal(monkeypatch: pytest.MonkeyPatch) -> None:
    import io
    import sys

    from rr_toolkit.core.progress import terminal_progress

    with terminal_progress(100, "quiet") as update:
        assert update is None  # pytest's stderr is no terminal

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    fake = Terminal()
    monkeypatch.setattr(sys, "stderr", fake)
    pytest.importorskip("tqdm")
    seen: list[int] = []
    with terminal_progress(1000, "run") as update:
        assert update is not None
        bar = update

        def progress(done: int) -> None:
            seen.append(done)
            bar(done)

        log = simulate(
            Controller(load_robot("jaco2"), get_solver("rnn")),
            FunctionTrajectory(lambda t: ([0.3, 0.4, 0.4], [0, 0, 0])),
            load_robot("jaco2").default_theta,
            SimulationConfig(duration_s=0.6),
            progress=progress,
        )
    assert seen[-1] == log.cycles == 600 and seen == sorted(seen)


def test_python_m_rr_toolkit_is_the_cli() -> None:
    import subprocess
    import sys

    import rr_toolkit

    done = subprocess.run(
        [sys.executable, "-m", "rr_toolkit", "--version"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert (done.returncode, done.stdout.strip()) == (0, f"rr-toolkit {rr_toolkit.__version__}")


@pytest.mark.parametrize("every", [1, 2, 3, 7, 50])
def test_csv_written_in_chunks_has_every_kth_row_once(every: int, tmp_path, monkeypatch) -> None:
    from rr_toolkit.loop import log as log_module
    from rr_toolkit.loop.log import SimulationLog

    monkeypatch.setattr(log_module, "_CSV_CHUNK_ROWS", 4)  # many chunk boundaries in 45 rows
    log = SimulationLog(45, 6, 6)
    log.cycles = 45
    log.t[:] = np.arange(45) * 1e-3
    log.iterations[:] = np.arange(45)
    with log.write_csv(tmp_path / "log.csv", every=every).open() as handle:
        rows = list(csv.DictReader(handle))
    assert [int(r["iterations"]) for r in rows] == list(range(0, 45, every))
