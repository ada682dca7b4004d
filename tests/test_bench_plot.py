"""studies/bench_plot.py in its quick form: one row per duration, every figure measured.

No timing is asserted (a benchmark's figures are not a test's): only that the row is there
with finite, positive process times, and that a failed run or a bad option is reported.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import pytest
from rr_toolkit.studies import bench_plot

pytest.importorskip("matplotlib", reason="simulate --plot needs matplotlib")


def test_quick_run_times_both_commands(tmp_path: Path) -> None:
    out = tmp_path / "bench.csv"
    assert bench_plot.main(["--quick", "--out", str(out)]) == 0
    with out.open() as handle:
        reader = csv.DictReader(handle)
        rows = list(reader)
    assert reader.fieldnames == [f.name for f in dataclasses.fields(bench_plot.PlotCostRow)]
    assert [(r["scenario"], float(r["duration_s"]), r["solver"], r["reps"]) for r in rows] == [
        ("circle", 0.2, "rnn", "1")
    ]
    row = rows[0]
    for name in ("simulate_wall_s", "plot_wall_s", "simulate_cpu_s", "plot_cpu_s"):
        assert float(row[name]) > 0, name
    for name in ("added_wall_s", "added_cpu_s", "added_ratio_wall", "added_ratio_cpu"):
        assert math.isfinite(float(row[name])), name
    assert float(row["added_ratio_cpu"]) == pytest.approx(
        float(row["added_cpu_s"]) / float(row["simulate_cpu_s"])  # one round: its own ratio
    )


def test_a_failed_run_is_one_line_and_exit_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["--quick", "--solver", "no-such-solver", "--out", str(tmp_path / "b.csv")]
    assert bench_plot.main(argv) == 1
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "no-such-solver" in lines[0], lines
    assert not (tmp_path / "b.csv").exists()


@pytest.mark.parametrize("argv", [["--reps", "0"], ["--durations", "-5"], ["--reps", "x"]])
def test_bad_options_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as stop:
        bench_plot.main(argv)
    assert stop.value.code == 2
    assert argv[0] in capsys.readouterr().err
