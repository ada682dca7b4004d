"""Any URDF by path (issue 12.1) and uncertainty on every robot (issue 12.3).

The URDF is example-robot-data's UR5 (not one of the built-ins), read from where the installed
package puts it; the closed loop runs through the real command line in a subprocess.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rr_toolkit.robots import example_robot_data_dir

from rr_toolkit.cli import main
from rr_toolkit.core.errors import InvalidInputError, ModelFileError, UnknownNameError
from rr_toolkit.loop.scenarios import DEFAULT_PERTURB_SIGMA_M, Scenario, load_scenario, run_scenario
from rr_toolkit.model.registry import load_robot_spec
from rr_toolkit.model.robot import Robot

#: A UR5 configuration away from the stretched-out (singular) zero pose [rad].
THETA0 = [0.0, -1.0, 1.0, -1.5, -1.5, 0.0]


@pytest.fixture(scope="module")
def ur5() -> Path:
    path = example_robot_data_dir() / "ur_description" / "urdf" / "ur5_robot.urdf"
    if not path.is_file():
        pytest.skip(f"example-robot-data has no UR5 at {path}")
    return path


def _cli(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "rr_toolkit", *argv], capture_output=True, text=True, timeout=120
    )


def test_a_urdf_by_path_runs_a_short_closed_loop_from_the_cli(ur5: Path, tmp_path: Path) -> None:
    robot = Robot.from_urdf(ur5, "tool0")
    target = robot.position(THETA0) + np.array([0.03, -0.02, 0.02])
    point = ",".join(f"{v:.6f}" for v in target)
    scenario = tmp_path / "reach.toml"
    scenario.write_text(f'[trajectory]\nkind = "fixed"\npoint = [{point}]\n', encoding="utf-8")
    out = tmp_path / "run.csv"
    done = _cli(
        "simulate", "--scenario", str(scenario), "--robot", str(ur5), "--frame", "tool0",
        "--theta0", ",".join(map(str, THETA0)), "--duration", "1.0", "--solver", "exact",
        "--out", str(out),
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["robot"] == "ur5_robot"
    assert summary["diverged"] is False
    # 3.9 cm away, k = 8 1/s: e(t) = e(0) exp(-8 t) falls below 1 mm by t = 0.46 s.
    assert summary["convergence_time_s"] is not None and summary["convergence_time_s"] < 0.8
    assert summary["perturb_sigma_m"] == DEFAULT_PERTURB_SIGMA_M
    assert summary["perturb_seed"] == 0
    # The plant is the perturbed UR5, not the URDF's: there is something to adapt to.
    assert not np.allclose(summary["true_parameters_m"], robot.nominal_parameters)
    header = out.read_text(encoding="utf-8").splitlines()[0].split(",")
    assert "theta_6_rad" in header and "theta_7_rad" not in header


def test_kinematics_by_path_matches_the_python_model(ur5: Path) -> None:
    done = _cli("kinematics", str(ur5), "--frame", "tool0", "--theta", ",".join(map(str, THETA0)))
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    robot = Robot.from_urdf(ur5, "tool0")
    assert np.allclose(out["x"], robot.position(THETA0), atol=1e-12)
    assert np.allclose(out["J"], robot.jacobian(THETA0), atol=1e-12)
    assert np.allclose(out["R"], robot.rotation(THETA0), atol=1e-12)
    assert np.allclose(out["J_pose"], robot.frame_jacobian(THETA0), atol=1e-12)
    assert robot.l == 3 * robot.n + 3  # every joint-placement translation + the frame offset


def test_a_toml_robot_table_is_read_relative_to_the_file(ur5: Path, tmp_path: Path) -> None:
    folder = tmp_path / "robots"
    folder.mkdir()
    shutil.copy(ur5, folder / "my_ur5.urdf")
    path = tmp_path / "mine.toml"
    path.write_text(
        'robot = { urdf = "robots/my_ur5.urdf", frame = "tool0" }\n'
        f"theta0_rad = {THETA0}\nperturb_seed = 3\nduration_s = 0.05\n",
        encoding="utf-8",
    )
    scenario = load_scenario(path)
    assert scenario.robot_name == "my_ur5"
    _, summary = run_scenario(scenario, "exact")
    assert summary["cycles"] == 50
    assert summary["perturb_seed"] == 3
    expected = load_robot_spec(scenario.robot).perturbed(DEFAULT_PERTURB_SIGMA_M, 3)
    assert np.allclose(summary["true_parameters_m"], expected.true_parameters)


def test_lock_joint_removes_a_joint(ur5: Path) -> None:
    spec = {"urdf": str(ur5), "frame": "tool0", "lock_joints": ["wrist_3_joint"]}
    assert load_robot_spec(spec).n == 5
    with pytest.raises(UnknownNameError, match="valid joints are: .*elbow_joint"):
        load_robot_spec({**spec, "lock_joints": ["no_such_joint"]})


def test_bad_urdfs_are_clear_errors(ur5: Path, tmp_path: Path) -> None:
    with pytest.raises(ModelFileError, match="not found"):
        load_robot_spec({"urdf": str(tmp_path / "missing.urdf"), "frame": "tool0"})
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='a'></robot>", encoding="utf-8")
    with pytest.raises(ModelFileError, match="not well-formed"):
        load_robot_spec({"urdf": str(broken), "frame": "a"})
    with pytest.raises(UnknownNameError, match="valid frames are: .*tool0"):
        load_robot_spec({"urdf": str(ur5), "frame": "tool9"})
    with pytest.raises(InvalidInputError, match="fixed to the base"):
        load_robot_spec({"urdf": str(ur5), "frame": "base_link"})
    with pytest.raises(InvalidInputError, match="give it as a table with its end-effector frame"):
        load_robot_spec(str(ur5))
    with pytest.raises(UnknownNameError, match="valid keys of robot are"):
        Scenario(robot={"urdf": str(ur5), "frame": "tool0", "colour": "red"})


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--robot", "UR5.urdf"], "--frame"),
        (["--robot", "panda", "--frame", "tool0"], "apply to a URDF given by path"),
        (["--frame", "tool0"], "need --robot FILE.urdf"),
        (["--robot", "missing.urdf", "--frame", "tool0"], "not found"),
    ],
)
def test_bad_robot_flags_exit_2(argv: list[str], message: str, capsys) -> None:
    assert main(["simulate", "--duration", "0.01", *argv]) == 2
    assert message in capsys.readouterr().err


# ---------------------------------------------------------------- uncertainty on every robot
@pytest.mark.parametrize(
    ("robot", "overrides", "sigma"),
    [
        ("panda", {}, DEFAULT_PERTURB_SIGMA_M),
        ("kinova", {}, DEFAULT_PERTURB_SIGMA_M),
        ("panda", {"perturb_sigma_m": 0.0}, 0.0),
        ("kinova", {"plant_params": "nominal"}, 0.0),  # an explicit plant: no draw
        ("jaco2", {}, 0.0),  # the chapter's true parameters already differ from a0
    ],
)
def test_the_default_perturbation(robot: str, overrides: dict, sigma: float) -> None:
    scenario = Scenario(robot=robot, **overrides)
    plant = scenario.build_robot()
    assert scenario.perturbation_sigma_m(load_robot_spec(robot)) == sigma
    drawn = not np.allclose(plant.true_parameters, plant.urdf_parameters)
    assert drawn == (sigma > 0)
    if sigma > 0:  # seeded: the same draw twice, another with another seed
        again = Scenario(robot=robot, **overrides).build_robot()
        other = Scenario(robot=robot, perturb_seed=1, **overrides).build_robot()
        assert np.array_equal(plant.true_parameters, again.true_parameters)
        assert not np.allclose(plant.true_parameters, other.true_parameters)


def test_perturb_flags_reach_the_summary(capsys) -> None:
    # k = 0.5 1/s keeps b0 within Panda's reach from the first cycle (no fallback, exit 0).
    argv = ["simulate", "--robot", "panda", "--solver", "exact", "--duration", "0.02", "--k", "0.5"]
    assert main([*argv, "--perturb", "0.02", "--perturb-seed", "5"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert (summary["perturb_sigma_m"], summary["perturb_seed"]) == (0.02, 5)
    assert main([*argv, "--perturb", "0"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["perturb_sigma_m"] == 0.0
    assert np.allclose(summary["true_parameters_m"], load_robot_spec("panda").urdf_parameters)
