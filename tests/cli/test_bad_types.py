"""Issue 11, kind 3: types in TOML and on the command line. Strict types (a bool is a bool, a
number is not a bool), lengths checked against the robot, paths relative to the file that names
them, cycles in ``base`` detected; every error names the key and the file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rr_toolkit import InvalidInputError, RRToolkitError, UnknownNameError
from rr_toolkit.loop.scenarios import SCENARIO_KEYS, Scenario, load_scenario
from rr_toolkit.loop.simulator import SimulationConfig
from rr_toolkit.loop.trajectories import TRAJECTORY_KINDS, build_trajectory, trajectory_kinds

WAYPOINTS = "[trajectory]\nkind = 'waypoints'\npoints = [[0.3, 0.4, 0.4], [0.3, 0.3, 0.4]]\n"

# (TOML text, a fragment of the message); the message must also name the file.
BAD_TOML: list[tuple[str, str]] = [
    ('adapt = "no"', "adapt must be true or false"),
    ("adapt = 1", "adapt must be true or false"),
    ("duration_s = true", "duration_s must be a number"),
    ('duration_s = "5"', "duration_s must be a number"),
    ("k = true", "k must be a number"),
    ("k = -8", "k must be > 0"),
    ("k = nan", "k must be finite"),
    ("gamma = [1, 2]", "gamma must be one number or 6"),
    ("gamma = [0.5, 0.5, 0.5, 0.5, 0.5, false]", "gamma[5] must be a number"),
    ("gamma = inf", "gamma must be finite"),
    ("seed = 1.5", "seed must be an integer"),
    ("seed = -1", "seed must be an integer >= 0"),
    ("seed = true", "seed must be an integer"),
    ("perturb_seed = 2.0", "perturb_seed must be an integer"),
    ("noise_std_m = -0.1", "noise_std_m must be >= 0"),
    ("theta0_rad = [0.5, 0, 1.5]", "theta0_rad must have 6 entries"),
    ('theta0_rad = [0.5, 0, 1.5, 0, 0, "0"]', "theta0_rad[5] must be a number"),
    ("a_hat0 = [0.2, 0.4]", "a_hat0 must have 6 entries"),
    ("theta0_rad = [0.5, 0, 1.5, 0, 0, 1e300]", "theta0_rad must lie within +-10000 rad"),
    ('a_hat0 = "best"', "unknown parameter set 'best'"),
    ("plant_params = 3", "plant_params must be a parameter-set name"),
    ('robot = "ur5"', "unknown robot 'ur5'"),
    ("name = 7", "name must be a non-empty string"),
    ('fallback = "pray"', "valid fallbacks are: box_least_squares"),
    ('speed_limit_rad_s = "fast"', "speed_limit_rad_s must be a number > 0"),
    ("dt_s = 0.5\nduration_s = 0.1", "shorter than one control period"),
    ("dt_s = 2.0", "dt_s must be at most 1 s"),
    ("a_hat0 = [1e300, 0.4, 0, 0.25, 0.09, 0.2]", "a_hat0 is 1e+300 m from jaco2's nominal"),
    ("plant_params = [0.2, 40, 0, 0.25, 0.09, 0.2]", "beyond the sane range"),
    ("trajectory = 3", "trajectory must be a table"),
    ("[trajectory]\npoint = [0.3, 0.4, 0.4]", "trajectory must be a table with a 'kind'"),
    ('[trajectory]\nkind = "spiral"', "unknown trajectory kind 'spiral'"),
    ('[trajectory]\nkind = "fixed"\npoint = [0.3, 0.4]', "point must have 3 entries"),
    ('[trajectory]\nkind = "fixed"\npoint = [0.3, 0.4, true]', "point[2] must be a number"),
    ('[trajectory]\nkind = "circle"\ncenter = [0.3, 0.3, 0.3]', "needs the key 'radius_m'"),
    ('[trajectory]\nkind = "square"\nperiod_s = false', "period_s must be a number"),
    ('[trajectory]\nkind = "square"\nperiod = 3', "unknown key of trajectory kind 'square'"),
    (WAYPOINTS + "durations_s = [1.0]\nloop = 'false'", "loop must be true or false"),
    (WAYPOINTS + "durations_s = [1.0]\nloop = 0", "loop must be true or false"),
    (WAYPOINTS.replace("0.4]]", "0.4, 9, 9, 9]]") + "durations_s = [1.0, 1.0]", "points[1]"),
    (WAYPOINTS.replace("0.3, 0.4]]", "0.3]]") + "durations_s = [1.0, 1.0]", "points[1]"),
    (WAYPOINTS + "durations_s = [1.0, -1.0]", "durations_s[1] must be > 0"),
    ('[trajectory]\nkind = "python"\nfunction = "no_such_module:f"', "cannot import"),
    ('[trajectory]\nkind = "python"\nfunction = "math:pi"', "is not callable"),
    ('[trajectory]\nkind = "python"\nfunction = "math:sin"', "must return (x_d, xd_dot)"),
    ('[trajectory]\nkind = "python"\nfunction = "math"', "package.module:callable"),
    ('[trajectory]\nkind = "csv"\npath = "missing.csv"', "waypoint file not found"),
    ("base = 3", "base must be a scenario name or a file"),
    ('base = "nowhere.toml"', "scenario file not found"),
    ("duration_s = [", "not valid TOML"),
]


@pytest.mark.parametrize(("text", "fragment"), BAD_TOML)
def test_bad_toml_is_a_one_line_error_naming_key_and_file(
    text: str, fragment: str, tmp_path: Path
) -> None:
    path = tmp_path / "bad_scenario.toml"
    path.write_text(text + "\n")
    with pytest.raises(RRToolkitError) as info:
        load_scenario(path)
    message = str(info.value)
    assert fragment in message
    assert "bad_scenario.toml" in message
    assert "\n" not in message


@pytest.mark.parametrize(
    ("overrides", "fragment"),
    [
        ({"adapt": "no"}, "adapt must be true or false"),
        ({"adapt": 0}, "adapt must be true or false"),
        ({"duration_s": True}, "duration_s must be a number"),
        ({"seed": -1}, "seed must be an integer >= 0"),
        ({"seed": 1.0}, "seed must be an integer"),
        ({"gamma": [0.5, "x"]}, "gamma[1] must be a number"),
        ({"theta0_rad": "0,0,0"}, "theta0_rad must be a list of numbers"),
        ({"speed_limit_rad_s": 0}, "speed_limit_rad_s must be > 0"),
        ({"alpha": False}, "alpha must be a number"),
        ({"durations": 3}, "unknown scenario key 'durations'"),
    ],
)
def test_the_python_api_is_as_strict(overrides: dict, fragment: str) -> None:
    with pytest.raises(RRToolkitError) as info:
        load_scenario("regulation").with_overrides(**overrides)
    assert fragment in str(info.value)


@pytest.mark.parametrize(
    ("values", "fragment"),
    [
        ({"seed": -1}, "seed must be an integer >= 0"),
        ({"seed": 2.5}, "seed must be an integer"),
        ({"duration_s": True}, "duration_s must be a number"),
        ({"duration_s": float("nan")}, "duration_s must be finite"),
        ({"noise_std_m": -1.0}, "noise_std_m must be >= 0"),
        ({"record_accuracy": "yes"}, "record_accuracy must be true or false"),
        ({"max_log_bytes": 0}, "max_log_bytes must be an integer >= 1"),
    ],
)
def test_simulation_config_is_strict(values: dict, fragment: str) -> None:
    with pytest.raises(InvalidInputError, match=fragment.replace("(", r"\(")):
        SimulationConfig(**values)


def test_lengths_are_checked_against_the_robot_of_the_scenario() -> None:
    base = load_scenario("regulation").with_overrides(robot="panda")  # n = 7
    with pytest.raises(InvalidInputError, match="theta0_rad must have 7 entries"):
        base.with_overrides(theta0_rad=[0.0] * 6).check()
    l = base.check().l
    with pytest.raises(InvalidInputError, match=f"gamma must be one number or {l}"):
        base.with_overrides(gamma=[0.5] * (l + 1)).check()
    with pytest.raises(InvalidInputError, match=f"a_hat0 must have {l} entries"):
        base.with_overrides(a_hat0=[0.1] * (l - 1)).check()
    assert base.with_overrides(gamma=[0.5] * l).check().name == "panda"


def test_base_and_waypoint_paths_are_relative_to_the_file_naming_them(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    shared = tmp_path / "shared"
    shared.mkdir()
    (shared / "path.csv").write_text("x,y,z,duration_s\n0.3,0.4,0.4,1\n0.3,0.3,0.4,\n")
    (shared / "base.toml").write_text("k = 4.0\n[trajectory]\nkind = 'csv'\npath = 'path.csv'\n")
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "run.toml").write_text("base = '../shared/base.toml'\nseed = 3\n")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    scenario = load_scenario(tmp_path / "mine" / "run.toml")
    assert (scenario.k, scenario.seed, scenario.name) == (4.0, 3, "run")
    x_d, _ = scenario.build_trajectory()(0.0)
    np.testing.assert_array_equal(x_d, [0.3, 0.4, 0.4])


@pytest.mark.parametrize("length", [1, 2, 3])
def test_cycles_of_base_files_are_detected(length: int, tmp_path: Path) -> None:
    names = [f"s{i}.toml" for i in range(length)]
    for i, name in enumerate(names):
        (tmp_path / name).write_text(f"base = '{names[(i + 1) % length]}'\n")
    with pytest.raises(InvalidInputError, match="cycle through 'base'") as info:
        load_scenario(tmp_path / names[0])
    chain = str(info.value).split("cycle through 'base': ")[1].split(" -> ")
    assert [Path(p).name for p in chain] == [*names, names[0]]


@pytest.mark.parametrize(
    ("rows", "fragment"),
    [
        (b"0.3,0.4,0.4,1\n0.3,0.3,0.4,1,5,6\n", "line 3: more than 4 values"),
        (b"0.3,0.4,0.4,1\n0.3,0.3\n", "line 3: fewer than 3 values"),
        (b"0.3,0.4,x,1\n0.3,0.3,0.4,1\n", "non-numeric"),
        (b"0.3,0.4,nan,1\n0.3,0.3,0.4,1\n", "non-finite"),
        (b"0.3,0.4,0.4,1\n", "(k >= 2, 3)"),
        (b"0.3,0.4,0.4,\xff\xfe\n0.3,0.3,0.4,1\n", "not a readable CSV text file"),
    ],
)
def test_waypoint_rows_with_extra_or_missing_values(
    rows: bytes, fragment: str, tmp_path: Path
) -> None:
    (tmp_path / "w.csv").write_bytes(b"x,y,z,duration_s\n" + rows)
    (tmp_path / "s.toml").write_text("[trajectory]\nkind = 'csv'\npath = 'w.csv'\n")
    with pytest.raises(InvalidInputError) as info:
        load_scenario(tmp_path / "s.toml")
    assert fragment in str(info.value) and "s.toml" in str(info.value)


def test_a_waypoint_file_with_a_byte_order_mark_is_read(tmp_path: Path) -> None:
    rows = "x,y,z,duration_s\n0.3,0.4,0.4,1\n0.3,0.3,0.4,\n"
    (tmp_path / "w.csv").write_text(rows, encoding="utf-8-sig")
    (tmp_path / "s.toml").write_text("[trajectory]\nkind = 'csv'\npath = 'w.csv'\n")
    assert load_scenario(tmp_path / "s.toml").build_trajectory()(5.0)[0].tolist() == [0.3, 0.3, 0.4]


@pytest.mark.parametrize(
    ("source", "function", "fragment"),
    [
        ("def f(t):\n    return (\n", "user.py:f", "running"),
        ("raise RuntimeError('no')\n", "user.py:f", "RuntimeError: no"),
        ("def f(t):\n    return 1 / 0\n", "user.py:f", "ZeroDivisionError"),
        ("def f():\n    return [0, 0, 0], [0, 0, 0]\n", "user.py:f", "failed at t = 0"),
        ("def f(t):\n    return [0, 0], [0, 0, 0]\n", "user.py:f", "x_d at t=0"),
        ("", "user.py:f", "has no attribute 'f'"),
        ("", "missing.py:f", "Python file not found"),
        ("", "time:time", "failed at t = 0 s: TypeError"),
    ],
)
def test_python_trajectories_that_fail_are_one_clear_error(
    source: str, function: str, fragment: str, tmp_path: Path
) -> None:
    (tmp_path / "user.py").write_text(source)
    (tmp_path / "s.toml").write_text(f"[trajectory]\nkind = 'python'\nfunction = '{function}'\n")
    with pytest.raises(InvalidInputError) as info:
        load_scenario(tmp_path / "s.toml")
    assert fragment in str(info.value) and "s.toml" in str(info.value)


def test_a_python_trajectory_from_a_file_next_to_the_scenario(tmp_path: Path) -> None:
    (tmp_path / "paths.py").write_text(
        "def line(t):\n    return [0.3, 0.3 + 0.01 * t, 0.4], [0.0, 0.01, 0.0]\n"
    )
    (tmp_path / "s.toml").write_text("[trajectory]\nkind = 'python'\nfunction = 'paths.py:line'\n")
    trajectory = load_scenario(tmp_path / "s.toml").build_trajectory()
    x_d, xd_dot = trajectory(2.0)
    np.testing.assert_allclose(x_d, [0.3, 0.32, 0.4])
    np.testing.assert_allclose(xd_dot, [0.0, 0.01, 0.0])


def test_every_kind_declares_typed_keys_and_is_reachable_from_a_table() -> None:
    assert {"fixed", "circle", "square", "waypoints", "csv", "python"} <= set(TRAJECTORY_KINDS)
    listed = trajectory_kinds()
    for kind, cls in TRAJECTORY_KINDS.items():
        assert set(listed[kind]) == set(cls.KEYS)  # type: ignore[attr-defined]
        with pytest.raises(UnknownNameError, match=f"trajectory kind '{kind}'"):
            build_trajectory({"kind": kind, "no_such_key": 1})
    square = build_trajectory({"kind": "square"})
    assert square(0.0)[0].tolist() == [0.3, 0.4, 0.4]


def test_every_scenario_key_is_checked() -> None:
    fields = {f for f in Scenario.__dataclass_fields__}
    assert set(SCENARIO_KEYS) == fields


@pytest.mark.parametrize(
    ("trajectory", "fragment"),
    [
        ({"kind": "spiral"}, "unknown trajectory kind 'spiral'"),
        ({"kind": "fixed", "point": [0.3, 0.4]}, "trajectory.point must have 3 entries"),
        ({"kind": "circle", "center": [0, 0, 0], "radius_m": -1, "omega_rad_s": 1}, "radius_m"),
        (
            {"kind": "waypoints", "points": [[0, 0, 0]] * 2, "durations_s": [1], "loop": "no"},
            "loop",
        ),
        ({"point": [0.3, 0.4, 0.4]}, "table with a 'kind'"),
    ],
)
def test_a_scenario_built_in_python_checks_its_trajectory_table(
    trajectory: dict, fragment: str
) -> None:
    with pytest.raises(RRToolkitError, match=fragment):
        Scenario(trajectory=trajectory)


def _npy(path: Path) -> None:
    with path.open("wb") as handle:
        np.save(handle, np.zeros(3))


def _npz(path: Path, **arrays: np.ndarray) -> None:
    with path.open("wb") as handle:
        np.savez(handle, **arrays)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("write", "fragment"),
    [
        (lambda p: p.write_bytes(bytes(range(256))), "not a readable recorded-QP file"),
        (lambda p: p.write_text("a,b\n1,2\n"), "not a readable recorded-QP file"),
        (_npy, "an .npy array"),
        (lambda p: _npz(p, x=np.zeros(3)), "no 'meta' entry"),
        (lambda p: _npz(p, meta=np.array("[1, 2]")), "found [1, 2]"),
        (lambda p: _npz(p, meta=np.array('{"format": "other/1"}')), "found 'other/1'"),
        (
            lambda p: _npz(
                p,
                meta=np.array(
                    '{"format": "rr-toolkit-recorded-qps/1", '
                    '"groups": [{"scenario": "s", "robot": "r"}]}'
                ),
            ),
            "KeyError",
        ),
    ],
)
def test_a_file_that_is_not_recorded_qps_is_a_clear_error(write, fragment: str, tmp_path) -> None:
    from rr_toolkit.analysis.recording import load_records

    path = tmp_path / "records.npz"
    write(path)
    with pytest.raises(InvalidInputError) as info:
        load_records(path)
    assert fragment in str(info.value) and "records.npz" in str(info.value)


@pytest.mark.parametrize("every", [0, -1, True, 1.0, "1"])
def test_recording_period_is_a_positive_integer(every: object) -> None:
    from rr_toolkit.analysis.recording import RecordingSolver

    with pytest.raises(InvalidInputError, match="every must be an integer >= 1"):
        RecordingSolver(object(), every)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kind", "plural"),
    [
        ("solver", "solvers"),
        ("fallback policy", "fallback policies"),
        ("outside-Omega policy", "outside-Omega policies"),
        ("key of robot", "keys of robot"),
        ("setting of the dynamic plant", "settings of the dynamic plant"),
        ("trajectory kind", "trajectory kinds"),
        ("OSQP setting", "OSQP settings"),
        ("key of trajectory kind 'circle'", "keys of trajectory kind 'circle'"),
    ],
)
def test_an_unknown_name_lists_the_valid_ones_in_plain_english(kind: str, plural: str) -> None:
    """The plural is of the head noun, before any "of ..." qualifier (not "key of robots")."""
    from rr_toolkit.core.errors import UnknownNameError

    message = str(UnknownNameError(kind, "nope", ["b", "a"]))
    assert message == f"unknown {kind} 'nope'; valid {plural} are: a, b"


# The compiled kernels index their arrays by the arrays' own lengths, without bounds checks: a
# public entry point handed a wrong length must raise, never read or write past an array.
BAD_STEP_ARGUMENTS = [
    ({"x": np.zeros(10)}, "x must have 3 entries, got 10"),
    ({"x_d": np.zeros(2)}, "x_d must have 3 entries, got 2"),
    ({"xd_dot": np.zeros((3, 1))}, "xd_dot must be a 1-D vector"),
    ({"xd_dot": "fast"}, "xd_dot must be a vector of numbers"),
    ({"theta": np.zeros(7)}, "theta must have 6 entries, got 7"),
]


@pytest.mark.parametrize(("bad", "fragment"), BAD_STEP_ARGUMENTS)
def test_a_controller_step_checks_its_arguments(bad: dict, fragment: str) -> None:
    from rr_toolkit.loop.controller import Controller
    from rr_toolkit.loop.scenarios import make_solver

    scenario = load_scenario("circle")
    robot = scenario.build_robot()
    controller = Controller(robot, make_solver(scenario, "exact"), scenario.controller_config())
    x = robot.position(robot.default_theta)
    args = {"theta": robot.default_theta, "x": x, "x_d": x + 0.01, "xd_dot": np.zeros(3)}
    with pytest.raises(InvalidInputError, match=fragment):
        controller.step(**{**args, **bad})
    lists: list[Any] = [list(v) for v in args.values()]
    out = controller.step(*lists)  # lists are taken as vectors
    assert out.u.shape == (robot.n,) and controller.cycles == 1


@pytest.mark.parametrize("robot_name", ["jaco2", "panda"])
def test_a_kinematic_model_checks_lengths_before_its_compiled_calls(robot_name: str) -> None:
    from rr_toolkit.model.registry import load_robot

    robot = load_robot(robot_name)
    model = robot.model(robot.nominal_parameters)
    for theta in (np.zeros(robot.n + 4), np.zeros(2), np.zeros((robot.n, 1))):
        with pytest.raises(InvalidInputError, match="theta must have shape"):
            model.position(theta)
        with pytest.raises(InvalidInputError, match="theta must have shape"):
            model.jacobian(theta)
    for params in (np.zeros(robot.l + 5), np.zeros(1)):
        with pytest.raises(InvalidInputError, match="params must have shape"):
            model.set_parameters(params)
    scaled: Any = list(robot.nominal_parameters * 1.01)
    model.set_parameters(scaled)  # converted, then written
    np.testing.assert_array_equal(model.parameters, robot.nominal_parameters * 1.01)
    angles: Any = list(robot.default_theta)
    np.testing.assert_array_equal(model.position(angles), model.position(robot.default_theta))


def test_a_qp_residual_and_the_regressor_pass_check_their_lengths() -> None:
    from rr_toolkit.model.registry import load_robot
    from rr_toolkit.qp.problem import VelocityQP

    qp = VelocityQP(np.eye(3, 6), np.ones(3), -np.ones(6), np.ones(6))
    for u in (np.zeros(2), np.zeros(9)):
        with pytest.raises(InvalidInputError, match=r"u must have shape \(6,\)"):
            qp.residuals(u)
        with pytest.raises(InvalidInputError, match=r"u must have shape \(6,\)"):
            qp.residuals_and_scale(u)
    as_list: Any = [0.0] * 6
    assert qp.residuals(as_list) == qp.residuals(np.zeros(6)) == (1.0, 0.0)
    robot = load_robot("jaco2")
    theta, u = robot.default_theta, np.full(robot.n, 0.1)
    for e in (np.zeros(10), np.zeros(2), np.zeros((3, 1))):
        with pytest.raises(InvalidInputError, match="e must be a position"):
            robot.regressor_transpose_times(theta, u, e)
    e = np.array([0.01, -0.02, 0.03])
    np.testing.assert_allclose(
        robot.regressor_transpose_times(theta, u, e), robot.regressor(theta, u).T @ e, atol=1e-15
    )
