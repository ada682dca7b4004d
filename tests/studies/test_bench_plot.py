"""studies/bench_plot.py in its quick form: one row per duration, every figure measured.

No timing is asserted (a benchmark's figures are not a test's): only that the row is there
with finite, positive process times, and that a failed run becomes an error row.  The shared
flags, ``--out`` containment and ``--resume`` are tests/runner/test_every_study.py's.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import study_runs
from rr_toolkit.studies import bench_plot

from rr_toolkit import runner

pytest.importorskip("matplotlib", reason="simulate --plot needs matplotlib")


def test_quick_run_times_both_commands(tmp_path_factory: pytest.TempPathFactory) -> None:
    out = study_runs.quick_run(bench_plot, tmp_path_factory)[1]
    rows = runner.read_rows(out / "bench_plot.csv")
    assert [(r["scenario"], float(r["duration_s"]), r["solver"], r["reps"]) for r in rows] == [
        ("circle", 0.2, "rnn", "1")
    ]
    row = rows[0]
    assert row["status"] == "ok" and row["machine"]
    for name in ("simulate_wall_s", "plot_wall_s", "simulate_cpu_s", "plot_cpu_s"):
        assert float(row[name]) > 0, name
    for name in ("added_wall_s", "added_cpu_s", "added_ratio_wall", "added_ratio_cpu"):
        assert math.isfinite(float(row[name])), name
    assert float(row["added_ratio_cpu"]) == pytest.approx(
        float(row["added_cpu_s"]) / float(row["simulate_cpu_s"])  # one round: its own ratio
    )
    assert "added / simulate" in (out / "bench_plot.md").read_text()


def test_a_failed_run_is_an_error_row_and_exit_1(tmp_path: Path) -> None:
    """A simulate that fails (here: a duration it refuses) is the row's message, exit 1."""
    argv = ["--quick", "--durations", "1e9", "--out", str(tmp_path / "b"), "--no-progress"]
    assert bench_plot.main(argv) == 1
    (row,) = runner.read_rows(tmp_path / "b" / "bench_plot.csv")
    assert row["status"] == "error" and "exited" in row["message"]


@pytest.mark.parametrize(
    "argv",
    [["--reps", "0"], ["--durations", "-5"], ["--reps", "x"], ["--solver", "no-such-solver"]],
)
def test_bad_options_exit_2(
    argv: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert bench_plot.main([*argv, "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and (argv[0] in err[0] or argv[1] in err[0]), err
    assert not (tmp_path / "b" / "bench_plot.csv").exists()
