"""Issue 27: the per-cycle CSV names its run in a sidecar ``<csv name>.meta.json``.

The CSV stays plain (one header line, pandas and ``csv.DictReader`` read it as before); the
sidecar holds the run's identity (robot, frame, θ(0), trajectory, solver...), strict JSON,
written with the CSV's output rules by ``SimulationLog.write_csv(..., meta=True)``,
``rr-toolkit simulate --out`` and the reproduce study's ``runs/*.csv``.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rr_toolkit.studies import reproduce_chapter

from rr_toolkit import InvalidInputError
from rr_toolkit.cli import main
from rr_toolkit.loop.log import CSV_META_KEYS, STATUSES, SimulationLog, csv_meta_path


def _strict(text: str) -> Any:
    """``json.loads`` that refuses NaN / Infinity tokens (RFC 8259)."""

    def refuse(token: str) -> None:
        raise AssertionError(f"non-finite token {token} in strict JSON")

    return json.loads(text, parse_constant=refuse)


def _log(cycles: int = 5) -> SimulationLog:
    log = SimulationLog(cycles, 6, 6)
    log.cycles = cycles
    log.t[:] = np.arange(cycles) * 1e-3
    return log


# ---------------------------------------------------------------------- SimulationLog
def test_the_sidecar_is_the_csv_name_plus_meta_json() -> None:
    assert csv_meta_path("out/run.csv") == Path("out/run.csv.meta.json")
    assert csv_meta_path(Path("run.json")) != Path("run.json")  # never the summary's name


def test_write_csv_meta_writes_the_identity_strict_and_the_columns(tmp_path: Path) -> None:
    log = _log()
    log.meta.update(robot="jaco2", frame="end_effector", theta0_rad=[0.5, math.nan, math.inf])
    path = log.write_csv(tmp_path / "run.csv", every=2, meta=True)
    meta = _strict(csv_meta_path(path).read_text())
    assert list(meta)[: len(CSV_META_KEYS)] == list(CSV_META_KEYS)
    assert meta["robot"] == "jaco2" and meta["frame"] == "end_effector"
    assert meta["theta0_rad"] == [0.5, None, None]  # non-finite -> null
    assert meta["solver"] is None  # not set by this log: null, the key still there
    assert (meta["cycles"], meta["csv_every"]) == (5, 2)
    with path.open() as handle:
        assert meta["columns"] == next(csv.reader(handle)) == log.columns()


def test_without_meta_no_sidecar_and_with_a_path_there(tmp_path: Path) -> None:
    _log().write_csv(tmp_path / "plain.csv")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plain.csv"]
    _log().write_csv(tmp_path / "b.csv", meta=tmp_path / "elsewhere.json")
    assert _strict((tmp_path / "elsewhere.json").read_text())["cycles"] == 5
    assert not csv_meta_path(tmp_path / "b.csv").exists()


def test_a_bad_sidecar_path_writes_neither_file(tmp_path: Path) -> None:
    csv_meta_path(tmp_path / "run.csv").mkdir()
    with pytest.raises(InvalidInputError, match="sidecar .* is a directory"):
        _log().write_csv(tmp_path / "run.csv", meta=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.csv.meta.json"]


# ------------------------------------------------------------------ rr-toolkit simulate
SIMULATE = ["simulate", "--scenario", "circle", "--solver", "dls", "--duration", "0.05"]


@pytest.fixture(scope="module")
def simulated(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """``simulate --out run.csv``: the folder and the printed summary."""
    folder = tmp_path_factory.mktemp("simulate")
    with pytest.MonkeyPatch.context() as patch:
        lines: list[str] = []
        patch.setattr("rr_toolkit.runner.arguments.say", lines.append)
        assert main([*SIMULATE, "--out", str(folder / "run.csv")]) == 0
    return folder, json.loads("\n".join(lines))


def test_simulate_out_writes_the_sidecar_the_summary_names(
    simulated: tuple[Path, dict[str, Any]],
) -> None:
    folder, summary = simulated
    assert sorted(p.name for p in folder.iterdir()) == ["run.csv", "run.csv.meta.json"]
    assert summary["csv_meta"] == str(folder / "run.csv.meta.json")
    meta = _strict((folder / "run.csv.meta.json").read_text())
    for key in ("theta0_rad", "frame", "trajectory", "robot", "task", "scenario", "solver"):
        assert meta[key] == summary[key], key
    assert meta["solver_settings"] == summary["solver_settings"]
    assert (meta["dt_s"], meta["plant"]) == (summary["dt_s"], summary["plant"])
    assert meta["adaptation"] == summary["adaptation"] and meta["cycles"] == summary["cycles"]
    assert meta["trajectory"]["kind"] == "circle" and len(meta["theta0_rad"]) == 6


def test_the_csv_reads_as_before_with_pandas_and_dictreader(
    simulated: tuple[Path, dict[str, Any]],
) -> None:
    pandas = pytest.importorskip("pandas")
    folder, summary = simulated
    meta = _strict((folder / "run.csv.meta.json").read_text())
    frame = pandas.read_csv(folder / "run.csv")
    assert list(frame.columns) == meta["columns"] and len(frame) == summary["cycles"]
    assert frame["t_s"].iloc[0] == 0.0 and frame["theta_1_rad"].dtype.kind == "f"
    assert set(frame["status"]) <= {status.value for status in STATUSES}
    with (folder / "run.csv").open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert list(rows[0]) == meta["columns"] and len(rows) == summary["cycles"]
    assert not (folder / "run.csv").read_text().startswith("#")


@pytest.mark.parametrize("kind", ["directory", "read-only file"])
def test_a_bad_sidecar_path_exits_2_before_the_run(
    kind: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    def no_run(*args: object, **kwargs: object) -> None:
        raise AssertionError("the run started")

    monkeypatch.setattr("rr_toolkit.loop.scenarios.run_scenario", no_run)
    sidecar = tmp_path / "run.csv.meta.json"
    if kind == "directory":
        sidecar.mkdir()
    else:
        sidecar.write_text("{}\n")
        sidecar.chmod(0o444)
    assert main([*SIMULATE, "--out", str(tmp_path / "run.csv")]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and "--out's sidecar" in lines[0] and str(sidecar) in lines[0]
    assert captured.out == ""  # no run: no summary
    assert not (tmp_path / "run.csv").exists()
    if kind != "directory":
        assert sidecar.read_text() == "{}\n"


# ------------------------------------------------------------------- the reproduce study
REPRODUCE = ["--quick", "--scenarios", "regulation", "--solvers", "exact", "rnn", "--no-figures"]


def _rows(out: Path) -> list[dict[str, str]]:
    with (out / "summary.csv").open(newline="") as handle:
        return list(csv.DictReader(handle))


def test_reproduce_writes_one_sidecar_per_run_csv(tmp_path: Path) -> None:
    out = tmp_path / "out"
    argv = [*REPRODUCE, "--robot", "kinova", "--no-progress", "--out", str(out)]
    assert reproduce_chapter.main(argv) == 0
    rows = _rows(out)
    names = sorted(p.name for p in (out / "runs").iterdir())
    csvs = [Path(row["csv"]).name for row in rows]
    assert names == sorted([*csvs, *(f"{name}.meta.json" for name in csvs)])
    for row in rows:
        meta = _strict((out / f"{row['csv']}.meta.json").read_text())
        assert (meta["robot"], meta["solver"]) == ("kinova", row["solver"])
        assert (meta["scenario"], meta["solver_settings"]) == ("regulation", row["settings"])
        assert meta["csv_every"] == int(row["csv_every"]) and meta["cycles"] == int(row["cycles"])
        with (out / row["csv"]).open(newline="") as handle:
            assert next(csv.reader(handle)) == meta["columns"]
    before = {name: (out / "runs" / name).read_bytes() for name in names}
    # --resume: every run is there, nothing rerun: the CSVs and their sidecars as they were
    assert reproduce_chapter.main([*argv, "--resume"]) == 0
    assert {name: (out / "runs" / name).read_bytes() for name in names} == before
    # --overwrite: every run again, every sidecar written anew (as its CSV)
    stamps = {name: (out / "runs" / name).stat().st_mtime_ns for name in names}
    assert reproduce_chapter.main([*argv, "--overwrite"]) == 0
    assert sorted(p.name for p in (out / "runs").iterdir()) == names
    assert all((out / "runs" / n).stat().st_mtime_ns != stamps[n] for n in names)
