"""Issue 23: URDFs that Pinocchio reads silently wrong are refused, and large robots' regressor.

A mimic joint (Pinocchio would make it independent), a joint axis of length zero, limits with
lower > upper and, with ``speed_limit_rad_s = "urdf"``, a speed limit of 0 (URDF's "no
limit") are refused naming the joint, exit 2 from the command line.  Robots with
``n + l`` above :data:`rr_toolkit.model.regressor.AUGMENTED_REGRESSOR_MAX_NV` form Y body by body
(:class:`rr_toolkit.model.regressor._BodyRegressor`); both forms satisfy (2.3) and agree.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest
from urdfs import chain_urdf

from rr_toolkit.cli import main
from rr_toolkit.core.errors import InvalidInputError, ModelFileError, RRToolkitError
from rr_toolkit.core.limits import MAX_URDF_BYTES
from rr_toolkit.loop.scenarios import Scenario, load_scenario, run_scenario
from rr_toolkit.model.registry import load_robot
from rr_toolkit.model.regressor import AUGMENTED_REGRESSOR_MAX_NV, _BodyRegressor, _Regressor
from rr_toolkit.model.robot import Robot

#: A three-joint chain whose second joint (j1) is edited per case.
CHAIN = chain_urdf(3)
J1 = '<joint name="j1" type="revolute">'


def _write(tmp_path: Path, text: str, name: str = "arm.urdf") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


BAD_URDFS = {
    "mimic": (
        CHAIN.replace(J1, J1 + '<mimic joint="j0" multiplier="2"/>'),
        "joint 'j1' of .* mimics joint 'j0'",
    ),
    "zero axis": (
        CHAIN.replace('<axis xyz="0 1 0"/>', '<axis xyz="0 0 0"/>', 1),
        "the axis of joint 'j1' of .* is 0 0 0",
    ),
    "axis not numbers": (
        CHAIN.replace('<axis xyz="0 1 0"/>', '<axis xyz="0 one 0"/>', 1),
        "<axis xyz> in .* must be 3 finite numbers, got '0 one 0'",
    ),
    "origin not finite": (
        CHAIN.replace(
            '<origin xyz="0 0 0.1"/><axis xyz="0 1 0"/>',
            '<origin xyz="nan 0 0.1"/><axis xyz="0 1 0"/>',
            1,
        ),
        "<origin xyz> in .* must be 3 finite numbers, got 'nan 0 0.1'",
    ),
    "origin far away": (
        CHAIN.replace(
            '<origin xyz="0 0 0.1"/><axis xyz="0 1 0"/>',
            '<origin xyz="1e308 0 0.1"/><axis xyz="0 1 0"/>',
            1,
        ),
        "joint 'j1' of .* sits 1e308 0 0.1 m from its parent, beyond 1000 m",
    ),
    "mass not a number": (
        CHAIN.replace('<mass value="1"/>', '<mass value="heavy"/>', 1),
        "<mass value> in .* must be a finite number, got 'heavy'",
    ),
    "lower > upper": (
        CHAIN.replace('lower="-3" upper="3"', 'lower="1" upper="-1"', 2),
        "joint 'j0' of .* has lower limit 1 > upper limit -1",
    ),
}


@pytest.mark.parametrize("case", BAD_URDFS)
def test_a_urdf_pinocchio_would_read_wrong_is_refused_naming_the_joint(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text, pattern = BAD_URDFS[case]
    path = _write(tmp_path, text)
    with pytest.raises(InvalidInputError, match=pattern):
        Robot.from_urdf(path, "ee")
    out = tmp_path / "run.csv"
    argv = ["simulate", "--robot", str(path), "--frame", "ee", "--out", str(out)]
    assert main([*argv, "--duration", "0.01"]) == 2
    captured = capsys.readouterr()
    assert len(captured.err.splitlines()) == 1 and "Traceback" not in captured.err
    assert not out.exists()


def test_the_limits_themselves_and_a_point_range_are_accepted(tmp_path: Path) -> None:
    # lower == upper is a joint held by its limits, not an inverted range.
    path = _write(tmp_path, CHAIN.replace('lower="-3" upper="3"', 'lower="0.5" upper="0.5"', 1))
    robot = Robot.from_urdf(path, "ee")
    assert robot.joint_limits.lower[0] == robot.joint_limits.upper[0] == 0.5


def test_a_mimic_joint_locked_with_the_joint_it_copies_is_accepted(tmp_path: Path) -> None:
    path = _write(tmp_path, BAD_URDFS["mimic"][0])
    with pytest.raises(InvalidInputError, match="lock both"):
        Robot.from_urdf(path, "ee", locked_joints=("j1",))  # its master still moves
    robot = Robot.from_urdf(path, "ee", locked_joints=("j1", "j0"))
    assert robot.n == 1 and robot.joint_names == ["j2"]
    # panda's finger joint 2 mimics joint 1: the registered robot locks both.
    assert load_robot("panda").n == 7


def test_a_joint_locked_twice_is_refused(tmp_path: Path) -> None:
    path = _write(tmp_path, CHAIN)
    with pytest.raises(InvalidInputError, match="joint 'j0' is locked twice"):
        Robot.from_urdf(path, "ee", locked_joints=("j0", "j0"))


def _scenario_file(tmp_path: Path, urdf: Path, speed: str) -> Path:
    path = tmp_path / "arm.toml"
    path.write_text(
        f"speed_limit_rad_s = {speed}\nduration_s = 0.01\n"
        f'robot = {{ urdf = "{urdf.name}", frame = "ee" }}\n'
        "[trajectory]\nkind = 'fixed'\npoint = [0.0, 0.0, 0.35]\n",
        encoding="utf-8",
    )
    return path


def test_a_zero_urdf_speed_limit_with_speed_limit_urdf_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # velocity="0" is URDF's "no limit": taken as the box, joint j1 would be unbounded.
    urdf = _write(tmp_path, CHAIN.replace('velocity="2"', 'velocity="0"', 2))
    text = urdf.read_text(encoding="utf-8")
    assert text.count('velocity="0"') == 2  # j0 and j1
    with pytest.raises(InvalidInputError, match=r"no speed limit .* for joints \['j0', 'j1'\]"):
        load_scenario(_scenario_file(tmp_path, urdf, "'urdf'"))
    assert main(["simulate", "--robot", str(urdf), "--frame", "ee", "--speed-limit", "urdf"]) == 2
    err = capsys.readouterr().err
    assert "give a number instead (--speed-limit 2.0" in err and len(err.splitlines()) == 1
    # A numeric box is the way round, and the robot itself still loads.
    assert load_scenario(_scenario_file(tmp_path, urdf, "1.5")).speed_limit_rad_s == 1.5
    assert np.isinf(Robot.from_urdf(urdf, "ee").speed_limits.upper[:2]).all()


def test_finite_urdf_speed_limits_are_taken_as_the_box(tmp_path: Path) -> None:
    urdf = _write(tmp_path, CHAIN)
    scenario = load_scenario(_scenario_file(tmp_path, urdf, "'urdf'"))
    assert scenario.speed_limit_rad_s is None
    jaco2 = Scenario(robot="jaco2").with_overrides(speed_limit_rad_s="urdf")
    assert jaco2.check().speed_limits.upper[0] == 2.0


def test_wrong_adaptation_settings_are_refused_when_the_file_is_loaded(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text("adaptation = 'dead-zone'\n[adaptation_settings]\nfoo = 1\n", "utf-8")
    with pytest.raises(InvalidInputError, match="foo"):
        load_scenario(path)
    path.write_text("adaptation = 'dead-zone'\n[adaptation_settings]\nthreshold_m = true\n")
    with pytest.raises(InvalidInputError, match="threshold_m"):
        load_scenario(path)


# ------------------------------------------------------------------------------- the regressor
def _chain_robot(tmp_path: Path, joints: int) -> Robot:
    return Robot.from_urdf(_write(tmp_path, chain_urdf(joints), f"c{joints}.urdf"), "ee")


@pytest.mark.parametrize("name", ["jaco2", "kinova", "panda"])
def test_the_body_regressor_equals_the_augmented_one_on_the_built_in_robots(name: str) -> None:
    robot = load_robot(name)
    assert isinstance(robot._regressor, _Regressor)
    assert not isinstance(robot._regressor, _BodyRegressor)  # the fast one-call form
    body = _BodyRegressor(robot._model, robot._slots)
    rng = np.random.default_rng(3)
    for _ in range(10):
        theta, u, e = rng.uniform(-2, 2, robot.n), rng.uniform(-2, 2, robot.n), rng.normal(size=3)
        # Both are sums of a few products of unit-size terms: agreement to round-off.
        np.testing.assert_allclose(body(theta, u), robot.regressor(theta, u), atol=1e-13)
        np.testing.assert_allclose(body(theta, u, rows=6)[3:], 0.0, atol=0.0)
        np.testing.assert_allclose(
            body.transpose_times(theta, u, e), robot.regressor(theta, u).T @ e, atol=1e-13
        )


@pytest.mark.parametrize("joints", [20, 60])
def test_a_large_robot_regressor_satisfies_the_linearity_identity(
    joints: int, tmp_path: Path
) -> None:
    robot = _chain_robot(tmp_path, joints)
    assert robot.n + robot.l > AUGMENTED_REGRESSOR_MAX_NV
    assert isinstance(robot._regressor, _BodyRegressor)
    rng = np.random.default_rng(joints)
    for _ in range(5):
        theta, u = rng.uniform(-2, 2, robot.n), rng.uniform(-1, 1, robot.n)
        a = robot.true_parameters + rng.normal(0.0, 0.05, robot.l)
        Y = robot.regressor(theta, u)
        # (2.3): J(θ, a) u = Y(θ, u) a for any a; |J u| ~ n * 0.1 m * 1 rad/s, round-off 1e-13.
        np.testing.assert_allclose(robot.jacobian(theta, a) @ u, Y @ a, atol=1e-12)
        np.testing.assert_allclose(Y, robot.regressor_reference(theta, u), atol=1e-12)
        # and against finite differences of the position along θ + h u (central, h = 1e-6).
        h = 1e-6
        ahead = robot.position(theta + h * u, a) - robot.position(theta - h * u, a)
        np.testing.assert_allclose(ahead / (2 * h), Y @ a, atol=1e-6)
    with pytest.raises(RRToolkitError, match="no raw call to time"):
        robot.regressor_pinocchio(robot.default_theta, np.zeros(robot.n))


def test_a_large_robot_runs_a_closed_loop_with_adaptation(tmp_path: Path) -> None:
    urdf = _write(tmp_path, chain_urdf(20), "c20.urdf")
    robot = Robot.from_urdf(urdf, "ee")
    theta0 = np.full(robot.n, 0.1)
    target = robot.position(theta0) + np.array([0.01, -0.01, 0.0])
    scenario = Scenario(
        robot={"urdf": str(urdf), "frame": "ee"},
        theta0_rad=theta0.tolist(),
        trajectory={"kind": "fixed", "point": target.tolist()},
        duration_s=0.2,
    )
    log, summary = run_scenario(scenario, "exact")
    assert summary["diverged"] is False
    # The estimate moved (adaptation ran through the body regressor) and stayed finite.
    assert np.isfinite(log.a_hat).all()
    assert np.abs(log.a_hat[-1] - log.a_hat[0]).max() > 0.0


def test_a_large_robot_survives_pickling_with_its_body_regressor(tmp_path: Path) -> None:
    robot = _chain_robot(tmp_path, 20)
    twin = pickle.loads(pickle.dumps(robot))
    assert isinstance(twin._regressor, _BodyRegressor)
    theta, u, e = np.full(20, 0.3), np.linspace(-1, 1, 20), np.array([0.1, -0.2, 0.3])
    expected = robot.regressor(theta, u).copy()
    np.testing.assert_array_equal(twin.regressor(theta, u), expected)
    # The twin has its own Pinocchio data: a call on it leaves the original's answer alone.
    twin.regressor(theta + 1.0, u)
    # Yᵀe: sums of three O(1) products, so equal to round-off (the kernel's order, not BLAS's).
    np.testing.assert_allclose(
        robot.regressor_transpose_times(theta, u, e), expected.T @ e, rtol=0, atol=1e-14
    )


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ('<?xml version="1.0"?>\n<robot><link name="a"/></robot>\n', "got <robot>"),
        ('<?xml version="1.0"?>\n<html/>\n', "got <html>"),
    ],
)
def test_a_file_that_is_not_a_urdf_is_refused_before_pinocchio_reads_it(
    text: str, fragment: str, tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(
        ModelFileError, match="is not a URDF: its root element must be <robot"
    ) as info:
        Robot.from_urdf(path, "ee")
    assert fragment in str(info.value)
    # urdfdom, had it read the file, would have printed lines of its own on stderr.
    assert capfd.readouterr().err == ""


def test_a_urdf_over_the_size_limit_is_refused_before_it_is_read(tmp_path: Path) -> None:
    path = tmp_path / "huge.urdf"
    with path.open("wb") as handle:
        handle.truncate(MAX_URDF_BYTES + 1)  # sparse: nothing is written, nothing read
    with pytest.raises(InvalidInputError, match="MAX_URDF_BYTES"):
        Robot.from_urdf(path, "ee")
