"""Every study, one way: the same flags, every file inside --out, the results file guarded.

Parametrized over the study modules (add a new study to ``STUDIES``); each runs once with
``--quick`` (``study_runs.quick_run``, shared with the per-study tests).
"""

from __future__ import annotations

import re
from pathlib import Path
from types import ModuleType

import pytest
from rr_toolkit.studies import (
    adaptation,
    bench_cycle,
    bench_plot,
    circle_convergence,
    controllers_table,
    reproduce_chapter,
    rnn_timescale,
    robustness,
    servo_bandwidth,
    solver_comparison,
)
from study_runs import docs_study, quick_run, results_file, study_name

from rr_toolkit.runner.results_file import read_rows

pytest.importorskip("matplotlib", reason="the studies' figures need matplotlib")

STUDIES = [
    reproduce_chapter,
    solver_comparison,
    robustness,
    rnn_timescale,
    controllers_table,
    adaptation,
    circle_convergence,
    bench_cycle,
    bench_plot,
    servo_bandwidth,
]


def _one_line_error(capsys: pytest.CaptureFixture[str], *words: str) -> None:
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    for word in words:
        assert word in lines[0], lines[0]


@pytest.mark.parametrize("module", STUDIES, ids=study_name)
def test_the_shared_flags_and_exit_status_are_documented(module: ModuleType) -> None:
    parser = module.build_parser()
    argv = ["--out", "d", "--workers", "2", "--scheduler", "tcp://h:1", "--seed", "3"]
    args = parser.parse_args([*argv, "--resume", "--quick", "--no-progress"])
    assert (args.out, args.workers, args.scheduler, args.seed) == (Path("d"), 2, "tcp://h:1", 3)
    assert args.resume and args.quick and args.no_progress and not args.overwrite
    assert parser.parse_args(["--overwrite"]).overwrite
    text = " ".join(parser.format_help().split())
    assert "exit status: 0" in text and "1 every configuration failed" in text
    assert parser.allow_abbrev is False


@pytest.mark.parametrize("module", STUDIES, ids=study_name)
def test_every_file_lands_inside_out(
    module: ModuleType, tmp_path_factory: pytest.TempPathFactory
) -> None:
    root, out = quick_run(module, tmp_path_factory)
    written = [p for p in root.rglob("*") if p.is_file()]
    assert written
    assert [p for p in written if out not in p.parents] == []
    rows = read_rows(results_file(out))
    assert rows and [r["run_key"] for r in rows if r["status"] == "error"] == []
    assert any(p.suffix == ".md" for p in out.iterdir())


@pytest.mark.parametrize("module", STUDIES, ids=study_name)
def test_a_rerun_needs_resume_or_overwrite(
    module: ModuleType, tmp_path_factory: pytest.TempPathFactory, capsys: pytest.CaptureFixture
) -> None:
    _, out = quick_run(module, tmp_path_factory)
    results = results_file(out)
    before = results.read_bytes()
    capsys.readouterr()
    assert module.main(["--quick", "--no-progress", "--out", str(out)]) == 2
    _one_line_error(capsys, "--resume", "--overwrite")
    assert results.read_bytes() == before
    # --resume checks the whole file (header = the study's row dataclass, every row parses)
    assert module.main(["--quick", "--no-progress", "--out", str(out), "--resume"]) == 0
    assert results.read_bytes() == before  # every run was there: nothing added, nothing lost


@pytest.mark.parametrize("module", STUDIES, ids=study_name)
@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (["--workers", "0"], "--workers"),
        (["--seed", "-1"], "--seed"),
        (["--no-such-flag"], "--no-such-flag"),
        (["--resume", "--overwrite"], "exclude each other"),
    ],
)
def test_usage_errors_exit_2_before_any_work(
    module: ModuleType,
    argv: list[str],
    named: str,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path / "out"
    assert module.main(["--quick", "--out", str(out), *argv]) == 2
    _one_line_error(capsys, named)
    assert not out.exists()


@pytest.mark.parametrize("module", STUDIES, ids=study_name)
def test_out_must_be_a_folder(
    module: ModuleType, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    afile = tmp_path / "results.txt"
    afile.write_text("keep me\n")
    assert module.main(["--quick", "--out", str(afile)]) == 2
    _one_line_error(capsys, "not a folder")
    assert afile.read_text() == "keep me\n"
    assert module.main(["--quick", "--out", str(tmp_path / "x.csv")]) == 2
    _one_line_error(capsys, "is a folder")
    assert not (tmp_path / "x.csv").exists()


def test_the_example_of_docs_studies_md_is_a_working_study(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The study docs/studies.md shows, run as it is written, passes the shared checks."""
    module = docs_study(monkeypatch)
    test_the_shared_flags_and_exit_status_are_documented(module)
    out = tmp_path / "out"
    assert module.main(["--quick", "--no-progress", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        ".lock",
        ".study-files.json",
        "damping.csv",
        "damping.md",
        "damping.png",
    ]
    rows = read_rows(results_file(out))
    assert [r["status"] for r in rows] == ["ok"] and float(rows[0]["error_rms_last_half_m"]) > 0


def _report_name(module: ModuleType) -> str:
    return "report.md" if module is reproduce_chapter else f"{study_name(module)}.md"


@pytest.mark.parametrize("module", STUDIES, ids=study_name)
@pytest.mark.parametrize("kind", ["folder", "device", "symlink"])
def test_a_report_destination_that_is_no_file_is_refused_before_any_run(
    module: ModuleType, kind: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Issue 23: found before the first configuration, not after the rows were computed."""
    out = tmp_path / "out"
    out.mkdir()
    report = out / _report_name(module)
    user = tmp_path / "mine.md"
    user.write_text("mine\n")
    if kind == "folder":
        report.mkdir()
    else:
        report.symlink_to("/dev/null" if kind == "device" else user)
    assert module.main(["--quick", "--no-progress", "--out", str(out)]) == 2
    _one_line_error(capsys, str(report))
    assert [p.name for p in out.glob("*.csv")] == []  # no configuration ran, no row written
    assert user.read_text() == "mine\n"


#: The studies whose report has the shared shape (rr_toolkit.viz.report_tables.study_report).
REPORTED = [solver_comparison, robustness, adaptation, servo_bandwidth]
#: A number as a report prints it; its significant digits count from the first non-zero one.
_NUMBER = re.compile(r"\d+(?:\.\d+)?(?:e[+-]?\d+)?")


def _significant(number: str) -> int:
    return len(number.split("e")[0].replace(".", "").lstrip("0"))


@pytest.mark.parametrize("module", REPORTED, ids=study_name)
def test_the_report_opens_with_the_answer_and_one_readable_table(
    module: ModuleType, tmp_path_factory: pytest.TempPathFactory
) -> None:
    """Issue 28.5: title, the answer (a recommendation in bold), one table, the figure."""
    _, out = quick_run(module, tmp_path_factory)
    name = study_name(module)
    lines = (out / f"{name}.md").read_text(encoding="utf-8").splitlines()
    assert lines[0].startswith("# ") and lines[2] == "## The answer"
    details = lines.index("## Details")
    opening = lines[3:details]
    first_table = next(i for i, line in enumerate(opening) if line.startswith("|"))
    answer = [line for line in opening[:first_table] if line]
    assert answer and all(line.endswith(".") for line in answer), answer
    assert any(line.startswith("**") for line in answer), answer  # the recommendation
    rows = [line for line in opening[first_table:] if line.startswith("|")]
    assert len(rows) >= 3 and rows[1].startswith("|---")  # header, rule, at least one row
    assert all(line.startswith(("|", "![")) or not line for line in opening[first_table:])
    numbers = _NUMBER.findall(" ".join([*answer, *rows[2:]]))
    assert numbers and [n for n in numbers if _significant(n) > 4] == []
    assert f"![{lines[0][2:]}]({name}.png)" in opening  # the figure, next to the table
    assert (out / f"{name}.png").stat().st_size > 0
