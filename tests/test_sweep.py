"""The shared sweep runner: error rows, kill-then-resume, partial lines, executors."""

from __future__ import annotations

import csv
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
from study_runs import ToyRow

from rr_toolkit.errors import InvalidInputError
from rr_toolkit.sweep import Sweep, UsageError, output_lock, read_rows, run_sweep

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
from rr_toolkit.sweep import UsageError, output_lock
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
