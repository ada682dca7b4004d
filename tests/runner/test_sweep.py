"""The shared sweep runner: error rows, kill-then-resume, partial lines, executors."""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from study_runs import ToyRow

from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.runner.exit_status import UsageError
from rr_toolkit.runner.flags import (
    add_duration_argument,
    add_grid_argument,
    check_solvers,
    positive_float,
    study_parser,
)
from rr_toolkit.runner.results_file import read_rows
from rr_toolkit.runner.study import study_main
from rr_toolkit.runner.study_files import output_lock
from rr_toolkit.runner.sweep import (
    NOT_A_COLUMN,
    RunRow,
    Sweep,
    columns,
    config_row,
    empty_row,
    run_sweep,
)
from rr_toolkit.viz.reporting import row_from_csv

CONFIGS = list(range(8))
FAILING = 3


Row = ToyRow


def compute(config: int) -> list[Row]:
    """Two rows per configuration; configuration FAILING raises."""
    if config == FAILING:
        raise ValueError(f"config {config} is broken, by design")
    return [
        Row("", "ok", "", config, float(config) ** 2, True, "a, with comma"),
        Row("", "ok", "", config, -float(config), False, 'b "quoted"'),
    ]


def error_row(config: int, key: str, message: str) -> Row:
    return Row(key, "error", message, config, math.nan, False, "")


def key(config: int) -> str:
    return f"c{config}"


def sweep(configs: list[int] = CONFIGS) -> Sweep:
    return Sweep(compute, configs, key, Row, error_row)


def _sorted(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return sorted(rows, key=lambda r: (r["run_key"], r["label"]))


@pytest.fixture
def serial_rows(tmp_path: Path) -> list[dict[str, str]]:
    return run_sweep(sweep(), tmp_path / "serial.csv", progress=False)


def test_a_run_that_raises_becomes_an_error_row_and_the_sweep_goes_on(
    serial_rows: list[dict[str, str]],
) -> None:
    by_key: dict[str, list[dict[str, str]]] = {}
    for row in serial_rows:
        by_key.setdefault(row["run_key"], []).append(row)
    assert sorted(by_key) == sorted(key(c) for c in CONFIGS)
    failed = by_key[key(FAILING)]
    assert len(failed) == 1
    assert failed[0]["status"] == "error"
    assert "ValueError" in failed[0]["message"]
    assert "broken, by design" in failed[0]["message"]
    for config in CONFIGS:
        if config != FAILING:
            rows = by_key[key(config)]
            assert [r["status"] for r in rows] == ["ok", "ok"]
            assert float(rows[0]["y"]) == config**2
    assert {r["label"] for r in serial_rows if r["status"] == "ok"} == {
        "a, with comma",
        'b "quoted"',
    }


def test_kill_then_resume_yields_every_row_exactly_once(
    tmp_path: Path, serial_rows: list[dict[str, str]]
) -> None:
    out = tmp_path / "resumed.csv"
    first = run_sweep(sweep(), out, progress=False, max_new_runs=3)
    assert {r["run_key"] for r in first} == {"c0", "c1", "c2"}
    second = run_sweep(sweep(), out, progress=False, resume=True, max_new_runs=2)
    assert {r["run_key"] for r in second} == {"c0", "c1", "c2", "c3", "c4"}
    final = run_sweep(sweep(), out, progress=False, resume=True)
    assert _sorted(final) == _sorted(serial_rows)
    keys = [(r["run_key"], r["label"]) for r in final]
    assert len(keys) == len(set(keys))


def test_resume_cuts_a_partial_last_line(tmp_path: Path, serial_rows: list[dict[str, str]]) -> None:
    out = tmp_path / "partial.csv"
    run_sweep(sweep(), out, progress=False, max_new_runs=5)
    with out.open("ab") as handle:  # a crash in the middle of writing c5's rows
        handle.write(b"c5,ok,,5,25.0,True,a wi")
    assert not out.read_bytes().endswith(b"\n")
    final = run_sweep(sweep(), out, progress=False, resume=True)
    assert _sorted(final) == _sorted(serial_rows)
    c5 = [r for r in final if r["run_key"] == "c5"]
    assert [r["label"] for r in c5] == ["a, with comma", 'b "quoted"']
    with out.open(newline="") as handle:
        lines = list(csv.reader(handle))
    assert all(len(line) == len(lines[0]) for line in lines)


def test_without_resume_an_existing_file_is_refused_unless_overwrite(tmp_path: Path) -> None:
    out = tmp_path / "replaced.csv"
    run_sweep(sweep([0, 1]), out, progress=False)
    before = out.read_bytes()
    with pytest.raises(UsageError, match="already holds results"):
        run_sweep(sweep([5]), out, progress=False)
    assert out.read_bytes() == before
    rows = run_sweep(sweep([5]), out, progress=False, overwrite=True)
    assert {r["run_key"] for r in rows} == {"c5"}
    assert read_rows(out) == rows


def test_a_second_run_on_the_same_folder_is_refused(tmp_path: Path) -> None:
    with output_lock(tmp_path):
        other = subprocess.run(
            [sys.executable, "-c", LOCK_PROBE, str(tmp_path)], capture_output=True, text=True
        )
    assert other.returncode == 3, other.stderr
    assert "in use by another run" in other.stdout
    assert f"process {os.getpid()}" in other.stdout
    with output_lock(tmp_path):  # released: this process takes it again
        pass


LOCK_PROBE = """
import sys
from pathlib import Path
from rr_toolkit.runner.exit_status import UsageError
from rr_toolkit.runner.study_files import output_lock
try:
    with output_lock(Path(sys.argv[1])):
        raise SystemExit(0)
except UsageError as exc:
    print(exc)
    raise SystemExit(3)
"""


def test_duplicate_keys_are_rejected() -> None:
    with pytest.raises(InvalidInputError, match="share the key"):
        Sweep(compute, [1, 1], key, Row, error_row)


def test_process_pool_gives_the_same_rows(
    tmp_path: Path, serial_rows: list[dict[str, str]]
) -> None:
    rows = run_sweep(sweep(), tmp_path / "pool.csv", workers=2, progress=False)
    assert _sorted(rows) == _sorted(serial_rows)


def test_dask_local_cluster_gives_the_same_rows(
    tmp_path: Path, serial_rows: list[dict[str, str]]
) -> None:
    distributed = pytest.importorskip(
        "distributed", reason="Dask distributed not installed (pip install 'rr-toolkit[dask]')"
    )
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        rows = run_sweep(sweep(), tmp_path / "dask.csv", scheduler=client, progress=False)
    assert _sorted(rows) == _sorted(serial_rows)


# ------------------------------------------------------------- rows that carry their Config
@dataclasses.dataclass(frozen=True)
class _Config:
    gain: float
    out: str = dataclasses.field(default="here", metadata=NOT_A_COLUMN)
    seed: int = 0


@dataclasses.dataclass(frozen=True, kw_only=True)
class _Row(_Config, RunRow):
    error_m: float


def test_a_row_derived_from_its_config_has_the_config_columns_and_not_the_hidden_ones() -> None:
    assert columns(_Row) == ["run_key", "status", "message", "gain", "seed", "error_m"]
    config = _Config(2.0, "/somewhere", 7)
    row = config_row(_Row, config, status="ok", error_m=0.5)
    assert (row.gain, row.out, row.seed, row.error_m, row.message) == (
        2.0,
        "/somewhere",
        7,
        0.5,
        "",
    )
    failed = empty_row(_Row, "k", "boom", config)
    assert (failed.status, failed.gain, failed.seed) == ("error", 2.0, 7)
    assert math.isnan(failed.error_m)
    # read back from its CSV cells: the hidden field takes its default
    cells = {"run_key": "k", "status": "ok", "message": "", "gain": "2.0", "seed": "7"}
    back = row_from_csv(_Row, {**cells, "error_m": ""})
    assert (back.gain, back.seed, back.out) == (2.0, 7, "here") and math.isnan(back.error_m)


def test_the_hidden_column_is_not_written(tmp_path: Path) -> None:
    configs = [_Config(1.0, "/a"), _Config(3.0, "/b")]
    study = Sweep(
        _gain_run,
        configs,
        lambda c: f"g={c.gain:g}",
        _Row,
        lambda c, k, m: empty_row(_Row, k, m, c),
    )
    rows = run_sweep(study, tmp_path / "r.csv", progress=False)
    assert list(rows[0]) == columns(_Row)
    assert [r["error_m"] for r in rows] == ["2.0", "6.0"]


def _gain_run(config: _Config) -> _Row:
    return config_row(_Row, config, status="ok", error_m=2 * config.gain)


def test_quick_defaults_resolve_after_parsing() -> None:
    parser = study_parser("toy", "A toy study.", "results/toy")
    add_grid_argument(parser, "--gains", (1.0, 2.0), (1.0,), positive_float, "gains")
    add_duration_argument(parser, 6.0, 0.5)
    add_grid_argument(parser, "--tasks", ("a", "b"), ("a",), choices=("a", "b"))
    seen: list[Any] = []

    def body(args: Any) -> int:
        seen.append((args.gains, args.duration, args.tasks))
        return 0

    assert study_main(parser, [], body) == 0
    assert study_main(parser, ["--quick"], body) == 0
    assert study_main(parser, ["--quick", "--gains", "3", "--duration", "2"], body) == 0
    assert seen == [
        ((1.0, 2.0), 6.0, ("a", "b")),
        ((1.0,), 0.5, ("a",)),
        ([3.0], 2.0, ("a",)),
    ]
    text = " ".join(parser.format_help().split())
    assert "gains (default 1 2; with --quick 1)" in text
    assert "run length [s] (default 6; with --quick 0.5)" in text
    assert study_main(parser, ["--tasks", "c"], body) == 2  # choices still checked


def test_check_solvers_is_a_usage_error_naming_the_solver() -> None:
    check_solvers(["exact"])
    with pytest.raises(UsageError, match="no-such-solver"):
        check_solvers(["exact", "no-such-solver"])
