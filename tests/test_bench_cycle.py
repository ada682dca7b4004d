"""studies/bench_cycle.py in its quick form: the rows the issue asks for are there.

No timing is asserted (a benchmark's figures are not a test's): only that each group of rows
is produced, with a finite ratio where the row has one.
"""

from __future__ import annotations

import csv
import importlib.util
import math
from pathlib import Path

import pytest
from rr_toolkit.studies import bench_cycle

from rr_toolkit.solver import available_solvers


def test_quick_run_writes_every_group(tmp_path: Path) -> None:
    if "daqp" not in available_solvers():
        pytest.skip("daqp not installed (pip install daqp)")
    out = tmp_path / "bench.csv"
    argv = ["--quick", "--solvers", "daqp", "exact", "--out", str(out)]
    assert bench_cycle.main(argv) == 0
    with out.open() as handle:
        rows = list(csv.DictReader(handle))
    groups = {row["group"] for row in rows}
    assert {"raw", "piece", "solver", "step", "infeasible", "scenario"} <= groups
    by_name = {row["name"]: row for row in rows}
    daqp = by_name["daqp"]
    assert math.isfinite(float(daqp["ratio"])) and float(daqp["ratio"]) > 0
    assert 0 < float(daqp["backend_us"]) <= float(daqp["median_us"])
    assert "daqp: Model.update+solve" in by_name and "daqp: raw+conv" in by_name
    assert math.isfinite(float(by_name["infeasible step: exact"]["ratio"]))
    pink = [row for row in rows if row["group"] == "pink"]
    if importlib.util.find_spec("pink") is None:
        assert not pink
    else:
        assert pink and all(float(row["ratio"]) > 0 for row in pink)
