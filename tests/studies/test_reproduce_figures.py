"""reproduce writes, per scenario, the comparison figure: errors, time per cycle, accuracy."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("matplotlib")

from PIL import Image  # noqa: E402
from rr_toolkit.studies import reproduce_chapter as study  # noqa: E402
from rr_toolkit.studies._reproduce_outputs import first_call_times  # noqa: E402


def test_each_scenario_gets_its_timing_and_accuracy_figure(tmp_path: Path) -> None:
    argv = ["--quick", "--no-progress", "--solvers", "exact", "jmpi", "--duration", "0.2"]
    assert study.main([*argv, "--scenarios", "circle", "square", "--out", str(tmp_path)]) == 0
    report = (tmp_path / "report.md").read_text(encoding="utf-8")
    for scenario in ("circle", "square"):
        figure = tmp_path / "figures" / f"{scenario}-comparison.png"
        width, height = Image.open(figure).size
        assert height > 0.6 * width  # two rows of panels: the timing row is there
        assert f"(figures/{scenario}-comparison.png)" in report
    firsts = first_call_times(tmp_path, study_rows(tmp_path))
    assert set(firsts) == {(s, c) for s in ("exact", "jmpi") for c in ("circle", "square")}
    assert all(v > 0 for v in firsts.values())


def study_rows(folder: Path) -> list[study.SummaryRow]:
    import csv

    from rr_toolkit.viz.reporting import row_from_csv

    with (folder / "summary.csv").open(newline="") as handle:
        return [row_from_csv(study.SummaryRow, r) for r in csv.DictReader(handle)]
