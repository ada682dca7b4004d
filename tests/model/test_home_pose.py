"""Home poses and robot-relative scenarios (issue 27.1, 27.2), with the JACO2 held unchanged.

The reference files ``tests/data/jaco2_chapter/SCENARIO-SOLVER.csv`` are every 50th row (t = 0,
0.05, ..., 0.45 s) of the per-cycle CSVs of ``rr-toolkit simulate --scenario S --solver X``,
without the two timing columns, as the code before the robot-relative scenarios wrote them
(commit b1193ba; when the files were made, the first 501 rows of the new code's CSVs were
byte for byte those of that commit).  A 0.5 s run must give the same θ(0), the same path and
the same results: the numbers to the CSV's own 9 significant digits (``rtol`` 1e-7 allows the
last printed digit to flip on a CPU whose BLAS or compiled kernels round differently), the
statuses exactly.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from rr_toolkit.robots import example_robot_data_dir

from rr_toolkit.cli import main
from rr_toolkit.core.errors import UnknownNameError
from rr_toolkit.loop.robot_paths import (
    CIRCLE_RADIUS_PER_REACH,
    REGULATION_OFFSET_PER_REACH,
    robot_trajectory,
)
from rr_toolkit.loop.scenarios import load_scenario, run_scenario
from rr_toolkit.loop.trajectories import CHAPTER_TRAJECTORIES
from rr_toolkit.model import home_pose as hp
from rr_toolkit.model.registry import load_robot
from rr_toolkit.model.robot import Robot
from rr_toolkit.qp.registry import available_solvers

#: The JACO2 chapter runs held unchanged (scenario, solver).
JACO2_RUNS = [
    (scenario, solver)
    for scenario in ("regulation", "circle", "square")
    for solver in ("exact", "daqp", "rnn")
]
TIMING_COLUMNS = ("solve_time_us", "step_time_us")


REFERENCE = Path(__file__).parents[1] / "data" / "jaco2_chapter"
#: The CSV's own precision (9 significant digits): its last digit may flip on another CPU.
REFERENCE_RTOL = 1e-7


def _kept_rows(path: Path) -> tuple[list[str], list[list[str]]]:
    """Header and every 50th row of a per-cycle CSV, without the timing columns."""
    with path.open(encoding="utf-8", newline="") as handle:
        table = list(csv.reader(handle))
    keep = [i for i, c in enumerate(table[0]) if c not in TIMING_COLUMNS]
    rows = [[r[i] for i in keep] for k, r in enumerate(table[1:]) if k % 50 == 0]
    return [table[0][i] for i in keep], rows


@pytest.mark.parametrize(("scenario", "solver"), JACO2_RUNS)
def test_the_jaco2_chapter_runs_are_unchanged(scenario: str, solver: str, tmp_path: Path) -> None:
    if solver not in available_solvers():
        pytest.skip(f"{solver} is not installed")
    log, summary = run_scenario(load_scenario(scenario).with_overrides(duration_s=0.5), solver)
    header, rows = _kept_rows(log.write_csv(tmp_path / "run.csv"))
    with (REFERENCE / f"{scenario}-{solver}.csv").open(encoding="utf-8", newline="") as handle:
        expected = list(csv.reader(handle))
    assert header == expected[0] and len(rows) == len(expected) - 1 == 10
    status = header.index("status")
    assert [r[status] for r in rows] == [r[status] for r in expected[1:]]

    def numbers(table: list[list[str]]) -> np.ndarray:
        return np.array(
            [[float(v) if v else math.nan for i, v in enumerate(r) if i != status] for r in table]
        )

    np.testing.assert_allclose(
        numbers(rows), numbers(expected[1:]), rtol=REFERENCE_RTOL, atol=1e-12, equal_nan=True
    )
    assert summary["theta0_rad"] == [0.5, 0.0, 1.5, 0.0, 0.0, 0.0]
    assert summary["theta0_source"] == "registered"
    assert summary["frame"] == "end_effector"
    assert summary["trajectory"] == CHAPTER_TRAJECTORIES[scenario]


def test_the_jaco2_carries_the_chapters_numbers_as_its_own() -> None:
    robot = load_robot("jaco2")
    theta0 = load_scenario("regulation").initial_theta(robot)
    assert theta0.tolist() == [0.5, 0.0, 1.5, 0.0, 0.0, 0.0]
    assert robot_trajectory(robot, theta0, "regulation") == {
        "kind": "fixed",
        "point": [0.3, 0.4, 0.4],
    }
    circle = robot_trajectory(robot, theta0, "circle")
    assert (circle["center"], circle["radius_m"], circle["omega_rad_s"]) == ([0.3] * 3, 0.1732, 0.5)
    assert circle["tilt_rad"] == math.pi / 4
    assert robot_trajectory(robot, theta0, "square") == {"kind": "square", "period_s": 12.56}
    robot_trajectory(robot, theta0, "circle")["center"][0] = 9.0  # a copy: the robot's stays
    assert robot_trajectory(robot, theta0, "circle")["center"] == [0.3, 0.3, 0.3]


def test_other_robots_get_the_paths_derived_from_their_home_and_reach() -> None:
    robot = load_robot("kinova")
    theta0 = robot.default_theta
    x0 = robot.position(theta0, robot.nominal_parameters)
    reach = hp.reach_m(robot)
    assert 0.5 < reach < 2.0
    point = np.array(robot_trajectory(robot, theta0, "regulation")["point"])
    assert np.linalg.norm(point - x0) == pytest.approx(REGULATION_OFFSET_PER_REACH * reach)
    for name in ("circle", "square"):
        path = load_scenario(name).with_overrides(robot="kinova").build_trajectory(robot, theta0)
        np.testing.assert_allclose(path(0.0)[0], x0, atol=1e-12)  # both start at x(θ(0))
    circle = robot_trajectory(robot, theta0, "circle")
    assert circle["radius_m"] == pytest.approx(CIRCLE_RADIUS_PER_REACH * reach)
    with pytest.raises(UnknownNameError, match="unknown robot-relative scenario 'spiral'"):
        robot_trajectory(robot, theta0, "spiral")


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(hp, "_MEMO", {})
    return tmp_path / "rr-toolkit" / "home_pose"


def _erd(relative: str) -> Path:
    path = example_robot_data_dir() / relative
    if not path.is_file():
        pytest.skip(f"example-robot-data has no {relative}")
    return path


def test_a_singular_srdf_state_is_skipped_and_the_search_is_cached(cache: Path) -> None:
    xarm = _erd("xarm_description/urdf/xarm7.urdf")
    names = [name for name, _ in hp.srdf_states(xarm)]
    assert names == ["home", "hold-up"]  # home is all zero: straight up, singular
    robot = Robot.from_urdf(xarm, "link_eef")
    assert robot.default_theta_source == "manipulability search"
    theta = robot.default_theta
    lower, upper = robot.joint_limits.lower, robot.joint_limits.upper
    margin = hp.LIMIT_MARGIN * (upper - lower) - 1e-4  # rounded to 1e-4 rad
    assert np.all(theta >= lower + margin) and np.all(theta <= upper - margin)
    sigma = np.linalg.svd(hp.scaled_jacobian(robot, theta), compute_uv=False)
    assert sigma[-1] > 3 * hp.SRDF_MIN_SIGMA  # far from a singularity (measured 0.1998)
    zero = np.linalg.svd(hp.scaled_jacobian(robot, np.zeros(7)), compute_uv=False)
    assert zero[-1] < 1e-9  # what the old default θ(0) = 0 was
    entries = list(cache.glob("*.json"))
    assert len(entries) == 1
    assert json.loads(entries[0].read_text())["theta_rad"] == theta.tolist()
    # Deterministic: the search again, from nothing, gives the same angles.
    entries[0].unlink()
    hp._MEMO.clear()
    assert Robot.from_urdf(xarm, "link_eef").default_theta.tolist() == theta.tolist()
    # The cache is read: a valid entry is used as it stands, a corrupt one is ignored.
    hp._MEMO.clear()
    entries[0].write_text(json.dumps({"theta_rad": [0.1] * 7}))
    assert Robot.from_urdf(xarm, "link_eef").default_theta.tolist() == [0.1] * 7
    hp._MEMO.clear()
    entries[0].write_text(json.dumps({"theta_rad": [9.0] * 7}))  # beyond the limits: ignored
    assert Robot.from_urdf(xarm, "link_eef").default_theta.tolist() == theta.tolist()
    hp._MEMO.clear()
    entries[0].write_text("{not json")
    assert Robot.from_urdf(xarm, "link_eef").default_theta.tolist() == theta.tolist()
    assert json.loads(entries[0].read_text())["theta_rad"] == theta.tolist()  # rewritten


def test_an_srdf_state_far_from_singularities_is_taken(cache: Path) -> None:
    panda = _erd("panda_description/urdf/panda.urdf")
    robot = Robot.from_urdf(
        panda, "panda_hand_tcp", locked_joints=("panda_finger_joint1", "panda_finger_joint2")
    )
    assert robot.default_theta_source == "srdf:default"
    np.testing.assert_array_equal(
        robot.default_theta, [0.0, -0.785398, 0.0, -2.35619, 0.0, 1.5707, 0.785398]
    )
    assert not list(cache.glob("*.json"))  # nothing searched, nothing cached
    assert robot.perturbed(0.01, 0).default_theta_source == "srdf:default"


def test_the_summary_says_where_theta0_came_from(cache: Path, capsys) -> None:
    ur5 = _erd("ur_description/urdf/ur5_robot.urdf")
    argv = ["simulate", "--robot", str(ur5), "--frame", "tool0", "--solver", "exact"]
    assert main([*argv, "--duration", "0.7"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["theta0_source"] == "manipulability search"
    assert summary["frame"] == "tool0"
    robot = Robot.from_urdf(ur5, "tool0")
    assert summary["theta0_rad"] == robot.default_theta.tolist()
    assert summary["trajectory"]["kind"] == "fixed"
    assert summary["convergence_time_s"] is not None  # the default regulation, from home
    given = ["--duration", "0.01", "--k", "0.5", "--theta0", "0,-1,1,-1.5,-1.5,0"]
    assert main([*argv, *given]) == 0  # k = 0.5 1/s: b0 within reach from the first cycle
    summary = json.loads(capsys.readouterr().out)
    assert (summary["theta0_source"], summary["theta0_rad"]) == ("given", [0, -1, 1, -1.5, -1.5, 0])


def test_a_registered_robot_without_default_theta_gets_the_home_pose(cache: Path) -> None:
    from rr_toolkit.model.definition import RobotDefinition

    ur5 = _erd("ur_description/urdf/ur5_robot.urdf")
    definition = RobotDefinition(
        name="ur5", description="UR5 (test)", urdf=lambda: ur5, frame="tool0", default_theta=None
    )
    robot = Robot.from_definition(definition)
    assert robot.default_theta_source == "manipulability search"
    assert robot.default_theta.tolist() == Robot.from_urdf(ur5, "tool0").default_theta.tolist()
    assert robot.describe()["default_theta_source"] == "manipulability search"
    assert load_robot("panda").default_theta_source == "registered"
    assert load_robot("jaco2").describe()["default_theta_source"] == "registered"
