"""``--robot/--frame/--lock-joint/--task`` on the studies (issue 27, item 3).

A study given a robot runs its scenarios on that robot and titles its report by it; without
the flags it runs exactly its own robots (same run keys, so old results files still resume).
The UR5 is example-robot-data's, loaded by path as a user would.
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from rr_toolkit.robots import example_robot_data_dir
from rr_toolkit.studies import (
    adaptation,
    circle_convergence,
    controllers_table,
    reproduce_chapter,
    rnn_timescale,
    robustness,
    servo_bandwidth,
    solver_comparison,
)

from rr_toolkit.analysis.recording import load_records
from rr_toolkit.runner import study_robot

UR5 = example_robot_data_dir() / "ur_description" / "urdf" / "ur5_robot.urdf"
UR5_FLAGS = ["--robot", str(UR5), "--frame", "tool0"]
UR5_TITLE = "ur5_robot (tool0), position task"


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def _first_line(path: Path) -> str:
    return path.read_text(encoding="utf-8").splitlines()[0]


# ------------------------------------------------------------------------- the shared hook
def test_no_flag_is_the_studies_own_robots() -> None:
    parser = reproduce_chapter.build_parser()
    choice = study_robot.robot_choice(parser.parse_args([]))
    assert choice == study_robot.OWN_ROBOTS
    assert choice.default and choice.key == ""


def test_a_urdf_by_path_is_a_table_with_its_frame() -> None:
    parser = reproduce_chapter.build_parser()
    choice = study_robot.robot_choice(parser.parse_args([*UR5_FLAGS, "--task", "pose"]))
    assert choice.spec == {"urdf": str(UR5), "frame": "tool0", "lock_joints": []}
    assert choice.label() == "ur5_robot (tool0), pose task"
    assert choice.key == f"robot={UR5}#tool0/task=pose"
    assert hash(choice) == hash(study_robot.RobotChoice(dict(choice.spec), "pose"))


def test_a_registered_robot_by_name() -> None:
    parser = reproduce_chapter.build_parser()
    choice = study_robot.robot_choice(parser.parse_args(["--robot", "kinova"]))
    assert choice.spec == "kinova"
    assert choice.label("pose") == "kinova, pose task"


@pytest.mark.parametrize(
    ("flags", "says"),
    [
        (["--robot", "nonsense"], "unknown robot 'nonsense'; valid robots are: jaco2"),
        (["--robot", str(UR5)], "name its end-effector frame with --frame"),
        (["--frame", "tool0"], "--frame and --lock-joint need --robot FILE.urdf"),
        ([*UR5_FLAGS[:3], "nope"], "unknown frame 'nope'; valid frames are: "),
        (["--task", "both"], "invalid choice: 'both'"),
    ],
)
def test_a_bad_robot_is_one_line_and_exit_2(
    flags: list[str], says: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert reproduce_chapter.main([*flags, "--quick", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert says in err and "Traceback" not in err and len(err.splitlines()) == 1
    assert not (tmp_path / "out" / "summary.csv").exists()


# ------------------------------------------------------------------------------ reproduce
def test_reproduce_keys_without_flags_are_todays() -> None:
    configs = reproduce_chapter.configurations(
        Path("out"), ["exact"], ["regulation"], None, 0.0, 0, 10, False
    )
    assert [reproduce_chapter.run_key(c) for c in configs] == [
        "regulation/exact/T=20/noise=0/seed=0"
    ]
    assert configs[0].build().robot == "jaco2"


def test_reproduce_on_the_ur5_by_path(tmp_path: Path) -> None:
    out = tmp_path / "ur5"
    argv = [*UR5_FLAGS, "--quick", "--no-figures", "--no-progress", "--out", str(out)]
    assert reproduce_chapter.main([*argv, "--solvers", "exact", "rnn"]) == 0
    rows = _rows(out / "summary.csv")
    assert [(r["scenario"], r["solver"]) for r in rows] == [
        (s, solver) for s in ("regulation", "circle", "square") for solver in ("exact", "rnn")
    ]
    assert {r["status"] for r in rows} == {"ok"}
    assert {r["robot"] for r in rows} == {"ur5_robot"}
    assert all(r["run_key"].endswith(f"/robot={UR5}#tool0/task=scenario") for r in rows)
    title = _first_line(out / "report.md")
    assert (
        title
        == f"# rr-toolkit: the chapter's scenarios (regulation, circle, square) on {UR5_TITLE}"
    )


# ---------------------------------------------------------------------- solver_comparison
def test_solver_comparison_records_its_own_robots_without_flags() -> None:
    runs = solver_comparison.scenarios(0, quick=True)
    assert [(r.name, r.robot) for r in runs] == [
        ("regulation", "jaco2"),
        ("circle", "jaco2"),
        ("square", "jaco2"),
        ("panda-circle", "panda"),
        ("panda-pose", "panda"),
    ]


def test_solver_comparison_on_the_ur5_by_path(tmp_path: Path) -> None:
    out = tmp_path / "ur5"
    argv = [*UR5_FLAGS, "--quick", "--no-progress", "--out", str(out), "--solvers", "exact"]
    assert solver_comparison.main([*argv, "daqp"]) == 0
    rows = _rows(out / "solver_comparison.csv")
    assert {r["label"] for r in rows} == {"exact", "daqp"}
    assert {r["status"] for r in rows} == {"ok"}
    assert all(int(r["problems"]) > 0 for r in rows)
    recorded = {r.scenario: r.robot for r in load_records(out / "qps" / "recorded_qps.npz")}
    assert recorded == dict.fromkeys(("regulation", "circle", "square"), "ur5_robot")
    title = _first_line(out / "solver_comparison.md")
    assert title == f"# Which solver should my control loop use? On {UR5_TITLE}"
    # another robot in the same folder is not the recorded one: --resume refuses it
    again = ["--robot", "kinova", "--quick", "--out", str(out), "--solvers", "exact", "--resume"]
    assert solver_comparison.main(again) == 2


# ----------------------------------------------------------------------------- robustness
def test_robustness_keys_without_flags_are_todays() -> None:
    (config,) = robustness.configurations(["exact"], [], 1, 0, 6.0)[:1]
    assert robustness.run_key(config) == "chapter/regulation/jaco2/sigma=nan/seed=0/exact/adapt/T=6"


def test_robustness_on_the_ur5_by_path(tmp_path: Path) -> None:
    out = tmp_path / "rob"
    argv = [*UR5_FLAGS, "--solvers", "exact", "--sigmas-mm", "0", "--duration", "0.3"]
    assert robustness.main([*argv, "--no-progress", "--out", str(out)]) == 0
    rows = _rows(out / "robustness.csv")
    assert [r["case"] for r in rows] == ["chapter", "chapter", "perturbed", "perturbed"]
    assert {r["status"] for r in rows} == {"ok"}
    assert all(f"/{UR5}#tool0/" in r["run_key"] for r in rows)
    title = _first_line(out / "robustness.md")
    assert title == f"# Robustness: each controller as the model gets worse, on {UR5_TITLE}"


# ----------------------------------------------------------------------------- adaptation
def test_adaptation_robot_replaces_its_list_of_robots() -> None:
    own = adaptation.configurations(["jaco2", "panda"], ["circle"], ["off"], [0.005], 1, 0, 1, 1)
    assert {c.robot for c in own} == {"jaco2", "panda"}
    assert all("/robot=" not in adaptation.run_key(c) for c in own)
    kinova = study_robot.RobotChoice("kinova")
    mine = adaptation.configurations(
        ["jaco2", "panda"], ["circle"], ["off"], [0.005], 1, 0, 1, 1, choice=kinova
    )
    assert {c.robot for c in mine} == {"kinova"}
    assert all(adaptation.run_key(c).endswith("/robot=kinova/task=scenario") for c in mine)


def test_adaptation_on_the_ur5_by_path(tmp_path: Path) -> None:
    out = tmp_path / "adapt"
    argv = [*UR5_FLAGS, "--quick", "--laws", "off", "chapter", "--tasks", "regulation"]
    assert adaptation.main([*argv, "--no-progress", "--out", str(out)]) == 0
    rows = _rows(out / "adaptation.csv")
    assert len(rows) == 4 and {r["status"] for r in rows} == {"ok"}
    assert {r["robot"] for r in rows} == {"ur5_robot"}
    report = (out / "adaptation.md").read_text(encoding="utf-8")
    assert report.splitlines()[0] == f"# Does the adaptation help? On {UR5_TITLE}"
    assert "- ur5_robot: rank " in report


# -------------------------------------------------------------------------- rnn_timescale
def test_rnn_timescale_keys_without_flags_are_todays() -> None:
    configs = rnn_timescale.configurations(["regulation"], ["euler"], [0.008], [1], [], 1.0)
    assert [rnn_timescale.run_key(c) for c in configs] == [
        "regulation/exact/dt=0.001/T=1",
        "regulation/rnn/euler/eps=0.008/dt=0.001/s=1/T=1",
    ]


def test_rnn_timescale_on_the_ur5_by_path(tmp_path: Path) -> None:
    out = tmp_path / "rnn"
    argv = [*UR5_FLAGS, "--quick", "--integrators", "rk4", "--epsilons", "0.008"]
    assert rnn_timescale.main([*argv, "--duration", "0.3", "--no-progress", "--out", str(out)]) == 0
    rows = _rows(out / "rnn_timescale.csv")
    assert {r["solver"] for r in rows} == {"exact", "rnn"}
    assert all(r["status"] != "error" for r in rows)
    assert {r["status"] for r in rows if r["solver"] == "exact"} == {"ok"}
    assert all(r["run_key"].endswith(f"/robot={UR5}#tool0/task=scenario") for r in rows)
    title = _first_line(out / "rnn_timescale.md")
    assert title == f"# RNN time scales: ε, integrator, h/ε and dt on {UR5_TITLE}"


# ---------------------------------------------------------------------- controllers_table
def test_controllers_table_keys_without_flags_are_todays() -> None:
    (config,) = controllers_table.configurations(["exact"], ["circle"], ["on"], 2.0, (True,))
    assert controllers_table.run_key(config) == "exact/adapt/circle/on/T=2"
    assert config.scenario().robot == "jaco2"


def test_controllers_table_on_the_ur5_by_path(tmp_path: Path) -> None:
    out = tmp_path / "table"
    argv = [*UR5_FLAGS, "--quick", "--controllers", "exact", "--tasks", "regulation"]
    assert controllers_table.main([*argv, "--duration", "0.3", "--out", str(out)]) == 0
    rows = _rows(out / "controllers_table.csv")
    assert [r["start"] for r in rows] == ["off", "on"]
    assert {r["status"] for r in rows} == {"ok"}
    assert all(r["run_key"].endswith(f"/robot={UR5}#tool0/task=scenario") for r in rows)
    title = _first_line(out / "controllers_table.md")
    assert title == f"# The chapter's Table 2.2, measured on {UR5_TITLE}"


# --------------------------------------------------------------------- circle_convergence
def test_circle_convergence_keys_without_flags_are_todays() -> None:
    (config,) = circle_convergence.configurations(["exact"], [8.0], [0.5], 20.0, 2.0)
    assert circle_convergence.run_key(config) == "exact/k=8/gamma=0.5/T=20"


def test_circle_convergence_on_the_ur5_by_path(tmp_path: Path) -> None:
    out = tmp_path / "circle"
    argv = [*UR5_FLAGS, "--quick", "--solvers", "exact", "--gammas", "0.5", "--ks", "8"]
    assert circle_convergence.main([*argv, "--no-progress", "--out", str(out)]) == 0
    rows = _rows(out / "circle_convergence.csv")
    assert len(rows) == 1 and rows[0]["status"] == "ok"
    assert rows[0]["run_key"].endswith(f"/robot={UR5}#tool0/task=scenario")
    title = _first_line(out / "circle_convergence.md")
    assert title == f"# The chapter's circle over a long run on {UR5_TITLE}"


# ------------------------------------------------------------------------ servo_bandwidth
def test_servo_bandwidth_on_the_ur5_by_path(tmp_path: Path) -> None:
    out = tmp_path / "servo"
    argv = [*UR5_FLAGS, "--quick", "--plants", "dynamic", "--bandwidths-hz", "30"]
    assert (
        servo_bandwidth.main([*argv, "--duration", "0.3", "--no-progress", "--out", str(out)]) == 0
    )
    rows = _rows(out / "servo_bandwidth.csv")
    assert len(rows) == 1 and rows[0]["status"] == "ok"
    assert rows[0]["run_key"] == (
        f"regulation/dynamic/computed-torque/bw=30Hz/delay=0/exact/T=0.3/robot={UR5}#tool0/"
        "task=scenario"
    )
    title = _first_line(out / "servo_bandwidth.md")
    assert title == f"# Servo bandwidth: the chapter's claims on an arm with mass, on {UR5_TITLE}"
