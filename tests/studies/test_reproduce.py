"""The main job in miniature: summary/claims CSVs, per-run CSVs, a report true to its run."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from rr_toolkit.studies import reproduce_chapter as study
from rr_toolkit.studies.chapter_report import EXPLANATIONS

from rr_toolkit.runner.sweep import Sweep


def read(path: Path) -> list[dict[str, str]]:
    with path.open() as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope="module")
def short(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two solvers, 0.3 s (not the chapter's 20 s), a noise level and seed of its own."""
    out = tmp_path_factory.mktemp("reproduce")
    argv = ["--out", str(out), "--duration", "0.3", "--solvers", "exact", "rnn", "--seed", "3"]
    assert study.main([*argv, "--noise", "1e-4", "--csv-every", "7", "--no-progress"]) == 0
    return out


def test_reproduce_writes_every_table(short: Path) -> None:
    rows = read(short / "summary.csv")
    sweep = Sweep(study.run_one, [], study.run_key, study.SummaryRow, study.error_row)
    assert list(rows[0]) == sweep.columns
    assert len(rows) == 3 * 2  # scenarios × solvers
    assert {r["status"] for r in rows} == {"ok"}
    exact = {r["scenario"]: r for r in rows if r["solver"] == "exact"}
    assert float(exact["regulation"]["max_box_violation_rad_s"]) == 0.0
    assert int(exact["regulation"]["fallback_count"]) > 0  # the start is infeasible
    claims = read(short / "claims.csv")
    assert {c["verdict"] for c in claims} <= {"agrees", "disagrees"}
    assert {c["claim_id"] for c in claims} == set(EXPLANATIONS)  # every kind has its why
    for row in rows:
        cycles = read(short / row["csv"])
        assert len(cycles) == -(-int(row["cycles"]) // 7)  # --csv-every 7 honoured
    report = (short / "report.md").read_text()
    assert "## Claims" in report and "![regulation]" in report


def test_report_setup_is_the_runs(short: Path) -> None:
    report = (short / "report.md").read_text()
    setup = next(p for p in report.split("\n\n") if p.startswith("Every number below"))
    assert "duration 0.3 s" in setup and "20 s" not in setup
    assert "solvers exact, rnn" in setup
    assert "seed 3" in setup
    assert "noise σ = 0.0001 m" in setup
    assert "every 7th cycle" in setup
    assert "rk4" in setup  # the RNN's integrator, read from its settings
    for row in read(short / "summary.csv"):
        assert float(row["duration_s"]) == 0.3 and row["seed"] == "3"


def test_resume_adds_nothing_and_keeps_the_rows(short: Path) -> None:
    before = (short / "summary.csv").read_bytes()
    argv = ["--out", str(short), "--duration", "0.3", "--solvers", "exact", "rnn", "--seed", "3"]
    assert study.main([*argv, "--noise", "1e-4", "--resume", "--no-figures"]) == 0
    assert (short / "summary.csv").read_bytes() == before


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (["--solvers", "nosuch"], "unknown solver 'nosuch'"),
        (["--workers", "0"], "--workers"),
        (["--duration", "-1"], "--duration"),
        (["--duration", "nan"], "--duration"),
        (["--scenarios", "nosuch"], "unknown scenario 'nosuch'"),
        (["--duration", "0.0001"], "shorter than one control period"),
        (["--csv-every", "0"], "--csv-every"),
        (["--seed", "-1"], "--seed"),
        (["--resume", "--overwrite"], "exclude each other"),
        (["--wor", "2"], "unrecognized arguments"),  # no abbreviated flags
    ],
)
def test_usage_errors_exit_2_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], named: str
) -> None:
    out = tmp_path / "never"
    assert study.main(["--out", str(out), *argv]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and named in lines[0], captured.err
    assert captured.out == ""
    assert not out.exists()


def test_reproduce_runs_the_pose_scenario(tmp_path: Path) -> None:
    """``--scenarios panda-pose``: m = 6 runs, their one applicable claim (u inside Ω)."""

    out = tmp_path / "pose"
    argv = ["--quick", "--scenarios", "panda-pose", "--solvers", "exact", "--no-figures"]
    assert study.main([*argv, "--no-progress", "--out", str(out)]) == 0
    text = (out / "summary.csv").read_text()
    assert "panda-pose/exact" in text and ",error," not in text
    assert "panda-pose: u never leaves Omega" in (out / "claims.csv").read_text()


# ------------------------------------------------- another arm: its file names, its thresholds
def test_the_chapters_own_run_keeps_its_names_and_verdicts(short: Path) -> None:
    """Without --robot: runs/SCENARIO-SOLVER.csv and the chapter's claims, as before."""
    rows = read(short / "summary.csv")
    assert {r["csv"] for r in rows if r["solver"] == "exact"} == {
        f"runs/{s}-exact.csv" for s in ("regulation", "circle", "square")
    }
    assert (short / "figures" / "regulation-comparison.png").is_file()
    report = (short / "report.md").read_text()
    assert "## Where the measurement disagrees with the chapter" in report
    assert "JACO2 threshold" not in report + (short / "claims.csv").read_text()


def test_another_arm_names_its_files_and_applies_the_chapters_thresholds(tmp_path: Path) -> None:
    """--robot kinova: the files carry robot and task; the claims are JACO2 thresholds."""
    out = tmp_path / "kinova"
    argv = ["--robot", "kinova", "--quick", "--scenarios", "regulation", "--solvers", "exact"]
    assert study.main([*argv, "--no-progress", "--out", str(out)]) == 0
    (row,) = read(out / "summary.csv")
    assert row["csv"] == "runs/regulation-kinova-position-exact.csv"
    assert (out / row["csv"]).is_file() and not (out / "runs" / "regulation-exact.csv").exists()
    figures = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert figures == [
        "regulation-kinova-position-comparison.png",
        "regulation-kinova-position-exact.png",
    ]
    claims = read(out / "claims.csv")
    assert claims and {c["verdict"] for c in claims} <= {"meets", "misses"}
    assert all(c["chapter_value"].endswith("(on the JACO2)") for c in claims)
    assert all("the chapter's JACO2 threshold" in c["claim"] for c in claims)
    assert all(c["rule"].endswith("applied to kinova, position task") for c in claims)
    report = (out / "report.md").read_text()
    assert report.startswith("# rr-toolkit: the chapter's scenarios (regulation) on kinova")
    assert "## Claims: the chapter's JACO2 thresholds applied to kinova, position task" in report
    assert "disagrees with the chapter" not in report and "agrees" not in report
    assert "(figures/regulation-kinova-position-comparison.png)" in report


@pytest.mark.parametrize(
    ("robot", "task", "tag"),
    [
        ("jaco2", None, ""),  # --robot jaco2: the chapter's arm and task, today's names
        ("jaco2", "pose", "-jaco2-pose"),
        ({"urdf": "/arms/ur5_robot.urdf", "frame": "tool0", "lock_joints": ()}, None, None),
    ],
)
def test_file_tag_names_robot_frame_and_task(robot: object, task: str | None, tag: str) -> None:
    from rr_toolkit.studies._reproduce_run import file_tag, on_chapter_arm

    from rr_toolkit.loop.scenarios import load_scenario
    from rr_toolkit.runner import RobotChoice

    choice = RobotChoice(robot, task)  # type: ignore[arg-type]
    scenario = load_scenario("circle").with_overrides(**choice.overrides())
    expected = "-ur5_robot_tool0-position" if tag is None else tag
    assert file_tag(scenario, choice) == expected
    assert on_chapter_arm(scenario) == (expected == "")
    assert file_tag(load_scenario("circle"), RobotChoice()) == ""
