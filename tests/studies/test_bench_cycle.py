"""studies/bench_cycle.py on the shared runner: its rows, its configurations, its own flags.

No timing is asserted (a benchmark's figures are not a test's): only that each group of rows
is produced, that every ratio's figures come from one configuration, that a failing
configuration is an error row, and that the bench's own flags are checked before any work.
The quick run is the session's (``study_runs.quick_run``, shared with test_every_study.py).
"""

from __future__ import annotations

import importlib.util
import math
import re
import shutil
from pathlib import Path

import pytest
from rr_toolkit.studies import bench_cycle
from rr_toolkit.studies._bench_kernel import circle_rows
from rr_toolkit.studies._bench_recording import scenario_for
from rr_toolkit.studies._bench_solver import overhead_rows, scenario_rows
from study_runs import quick_run, results_file

from rr_toolkit.qp.registry import available_solvers
from rr_toolkit.runner.sweep import read_rows

pytest.importorskip("matplotlib", reason="the bench's figure needs matplotlib")


def _quick_rows(factory: pytest.TempPathFactory) -> list[dict[str, str]]:
    if "daqp" not in available_solvers():
        pytest.skip("daqp not installed (pip install daqp)")
    _, out = quick_run(bench_cycle, factory)
    return read_rows(results_file(out))


def test_quick_run_writes_every_group(tmp_path_factory: pytest.TempPathFactory) -> None:
    rows = _quick_rows(tmp_path_factory)
    assert {row["status"] for row in rows} == {"ok"}
    groups = {row["group"] for row in rows}
    assert {"raw", "piece", "solver", "step", "infeasible", "kernel", "scenario"} <= groups
    assert {"overhead", "baseline"} <= groups
    by_name = {row["name"]: row for row in rows}
    daqp = by_name["daqp"]
    assert math.isfinite(float(daqp["ratio"])) and float(daqp["ratio"]) > 0
    assert 0 < float(daqp["backend_us"]) <= float(daqp["median_us"])
    assert "daqp: Model.update+solve" in by_name and "daqp: raw+conv" in by_name
    assert math.isfinite(float(by_name["infeasible step: exact"]["ratio"]))
    targets = [  # issue 16: each target's ratio is printed
        *(f"rnn track {i}: numpy" for i in ("euler", "heun", "rk4")),
        *(f"rnn integration step {i}: numpy" for i in ("euler", "heun", "rk4")),
        "rnn converge: numpy",
        "exact (compiled) vs daqp.solve",
        "controller step: exact (compiled kernel, python engine)",
        "controller step: exact / every raw call it makes",
        # issue 29: the public kinematics against the raw calls they wrap, both engines' steps
        "Robot.position (checked)",
        "Robot.jacobian (checked)",
        "Robot.regressor (checked)",
        "controller step: exact",
        "controller step: exact (python)",
    ]
    for name in targets:
        assert float(by_name[name]["ratio"]) > 0, name
    assert all(row["machine"] for row in rows)


def _fk_jacobian_us(row: dict[str, str]) -> float:
    """The FK + frame Jacobian reference [µs] a row's note names (issue 29's one call)."""
    found = re.findall(r"FK\+J ([0-9.]+) us \(this configuration's reference\)", row["note"])
    assert len(found) == 1, row["note"]
    return float(found[0])


def _run_ratio_holds(row: dict[str, str], per: float) -> None:
    """The row's ratio is its median over ``per`` FK+J calls, its reference from its note."""
    ratio = float(row["ratio"])
    assert math.isfinite(ratio) and ratio > 0, row["name"]
    fk_j = _fk_jacobian_us(row)
    assert ratio == pytest.approx(float(row["median_us"]) / (per * fk_j), rel=2e-3), row["name"]


def test_issue_29_rows_share_one_reference(tmp_path_factory: pytest.TempPathFactory) -> None:
    """The exact step (both engines), the circle (both engines) and the in-loop step of one
    configuration against the same FK + frame Jacobian call; the engine and loop in the notes.
    """
    rows = _quick_rows(tmp_path_factory)
    seconds = f"circle {bench_cycle.QUICK_SCENARIO_S:g} s"
    key = next(r["run_key"] for r in rows if r["run_key"].startswith("jaco2/solver/exact/"))
    mine = {r["name"]: r for r in rows if r["run_key"] == key}
    compiled, python = (mine[f"{seconds}: exact, {e} engine"] for e in ("compiled", "python"))
    in_loop = mine[f"{seconds}: exact step in the compiled loop"]
    steps = [mine["controller step: exact"], mine["controller step: exact (python)"]]
    whole = [mine[f"Controller.step whole call: exact{e}"] for e in ("", " (python)")]
    assert len({_fk_jacobian_us(r) for r in [compiled, python, in_loop, *steps, *whole]}) == 1
    for call, step in zip(whole, steps, strict=True):
        _run_ratio_holds(call, 1)  # the whole call over one FK+J call
        assert float(call["median_us"]) >= 0.9 * float(step["median_us"])  # it holds the step
    for run in (compiled, python):
        _run_ratio_holds(run, 4)
        assert "warm-up run" in run["note"] and int(run["calls"]) > 0
    assert "engine=compiled; loop: compiled; compiled_loop_cycles " in compiled["note"]
    cycles = int(re.findall(r"compiled_loop_cycles (\d+) of", compiled["note"])[0])
    assert 0 < cycles < int(compiled["calls"])  # the infeasible start ran on the Python loop
    assert "loop: python (engine = python); compiled_loop_cycles 0 of" in python["note"]
    _run_ratio_holds(in_loop, 1)
    assert int(in_loop["calls"]) == cycles
    for public in ("Robot.position", "Robot.jacobian", "Robot.regressor"):  # issue 29 (e)
        row = next(r for r in rows if r["name"] == f"{public} (checked)")
        paired = re.findall(r"timed as a pair, alternating: ([0-9.]+) vs ([0-9.]+) us", row["note"])
        ratio = float(paired[0][0]) / float(paired[0][1])
        assert float(row["ratio"]) == pytest.approx(ratio, rel=2e-2), public
    kernel = {r["name"]: r for r in rows if r["group"] == "kernel"}
    for label in ("compiled kernel, compiled engine", "compiled kernel, python engine"):
        _run_ratio_holds(kernel[f"{seconds}: exact, {label}"], 4)
    numpy_run = kernel[f"{seconds}: exact, numpy kernel, python engine"]
    _run_ratio_holds(numpy_run, 4)
    assert "loop: python" in numpy_run["note"]


def test_the_rnn_circle_runs_on_both_engines() -> None:
    """The chapter's method: its whole run per engine, and its step in the compiled loop."""
    rows = bench_cycle.Rows("jaco2")
    scenario_rows(rows, scenario_for("jaco2"), ["rnn"], 0.3, 2.0)
    by_name = {row.name: row for row in rows}
    assert list(by_name) == [
        "circle 0.3 s: rnn, compiled engine",
        "circle 0.3 s: rnn step in the compiled loop",
        "circle 0.3 s: rnn, python engine",
    ]
    compiled = by_name["circle 0.3 s: rnn, compiled engine"]
    assert "loop: compiled; compiled_loop_cycles 300 of 300" in compiled.note
    assert "loop: python (engine = python)" in by_name["circle 0.3 s: rnn, python engine"].note
    for row in rows:
        assert math.isfinite(row.ratio) and row.ratio > 0, row.name
    in_loop = by_name["circle 0.3 s: rnn step in the compiled loop"]
    assert in_loop.calls == 300 and in_loop.ratio == pytest.approx(in_loop.median_us / 2.0)
    assert compiled.ratio == pytest.approx(compiled.median_us / (4 * 2.0))


def test_a_forced_engine_names_the_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    """Under --engine python (RR_TOOLKIT_ENGINE) every run is python's, and named so."""
    monkeypatch.setenv("RR_TOOLKIT_ENGINE", "python")
    rows = bench_cycle.Rows("jaco2")
    run = scenario_for("jaco2").with_overrides(duration_s=0.05)
    scenario_rows(rows, run, ["exact"], 0.05, 2.0)
    circle_rows(rows, run, 2.0)
    assert [row.name for row in rows] == [
        "circle 0.05 s: exact, python engine",
        "circle 0.05 s: exact, compiled kernel, python engine",
        "circle 0.05 s: exact, numpy kernel, python engine",
    ]
    assert all("loop: python (engine = python)" in row.note for row in rows)


@pytest.mark.parametrize("peer", ["pink", "mink"])
def test_peers_are_timed_on_equal_boundaries(
    tmp_path_factory: pytest.TempPathFactory, peer: str
) -> None:
    """Each peer: its whole call, its ratio to each toolkit step's whole call, its answers."""
    if importlib.util.find_spec(peer) is None:
        pytest.skip(f"{peer} not installed (pip install 'rr-toolkit[peers]')")
    rows = [r for r in _quick_rows(tmp_path_factory) if r["group"] == "peers"]
    by_name = {r["name"]: r for r in rows}
    assert len({r["run_key"] for r in rows}) == 1  # every ratio within one configuration
    for step in ("daqp", "exact"):
        whole = by_name[f"Controller.step whole call: {step}"]
        own = by_name[f"Controller.step step_time_s: {step}"]
        assert float(whole["ratio"]) == pytest.approx(
            float(whole["median_us"]) / float(own["median_us"]), rel=1e-9
        )
        ratio = by_name[f"{peer} / Controller.step {step}"]
        assert float(ratio["ratio"]) == pytest.approx(
            float(ratio["median_us"]) / float(whole["median_us"]), rel=1e-9
        )
    note = by_name[f"{peer} solve_ik whole call (daqp)"]["note"]
    assert "|v-u*|inf median" in note and "|Jv-b0|inf max" in note


def test_overhead_and_baseline_rows(tmp_path_factory: pytest.TempPathFactory) -> None:
    rows = _quick_rows(tmp_path_factory)
    by_name = {r["name"]: r for r in rows}
    overhead = by_name["daqp: solve_time_s - raw call"]
    assert overhead["run_key"] == by_name["daqp"]["run_key"]  # timed with its raw call
    assert "p10" in overhead["note"] and "p90" in overhead["note"]
    assert float(overhead["ratio"]) > 0
    for baseline in ("jmpi", "dls"):
        for qps in ("feasible", "infeasible"):
            row = by_name[f"{baseline} / exact ({qps} QPs)"]
            assert float(row["ratio"]) > 0 and "exact median" in row["note"]


def test_overhead_distribution_is_over_the_qps() -> None:
    """Per QP the median over its reps, then percentiles over the QPs (µs from ns)."""
    rows = bench_cycle.Rows("jaco2")
    solve = [3000.0, 5000.0, 3000.0, 5000.0, 3000.0, 5000.0]  # items 0, 1, 0, 1, 0, 1
    raw = [1000.0, 1000.0, 1000.0, 1000.0, 1000.0, 1000.0]
    overhead_rows(rows, "x", solve, raw, 2)
    (row,) = rows
    assert row.median_us == pytest.approx(3.0)  # QP 0: 2 µs, QP 1: 4 µs
    assert row.ratio == pytest.approx(4.0)  # per-QP ratios 3 and 5
    assert "max 5.00" in row.note


def test_a_solver_its_raw_calls_and_its_step_share_one_configuration(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    """A ratio's figures are timed in one process: the adapter, its raw calls, its step."""
    rows = _quick_rows(tmp_path_factory)
    solvers = [row for row in rows if row["group"] == "solver"]
    assert {row["name"] for row in solvers} == {"daqp", "exact"}
    for solver in solvers:
        name, key = solver["name"], solver["run_key"]
        assert key.startswith(f"jaco2/solver/{name}/")
        mine = [row for row in rows if row["run_key"] == key]
        assert {row["group"] for row in mine} >= {"solver", "step", "infeasible", "scenario"}
        raws = [r for r in rows if r["group"] == "raw" and r["name"].startswith(f"{name}: ")]
        assert all(row["run_key"] == key for row in raws)
        engines = [""] + ([" (python)"] if name == "exact" else [])  # exact: both engines
        expected = []
        for engine in engines:  # exact: its step_time_s, then the whole public call
            expected.append(f"controller step: {name}{engine}")
            if name == "exact":
                expected.append(f"Controller.step whole call: {name}{engine}")
        assert [row["name"] for row in mine if row["group"] == "step"] == expected
    assert len({row["run_key"] for row in rows}) == len(
        bench_cycle.configurations(
            bench_cycle.QUICK_ROBOTS,
            bench_cycle.QUICK_SOLVERS,
            bench_cycle.QUICK_REPS,
            bench_cycle.QUICK_QPS,
            bench_cycle.QUICK_SCENARIO_S,
        )
    )


def test_workers_above_one_warn_on_stderr_and_still_run(
    tmp_path_factory: pytest.TempPathFactory, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--workers 2 runs (here: one configuration missing from a resumed file) with a warning."""
    rows = _quick_rows(tmp_path_factory)
    _, out = quick_run(bench_cycle, tmp_path_factory)
    mine = tmp_path / "out"
    shutil.copytree(out, mine)
    for report in ("bench_cycle.md", "bench_cycle.png"):  # a copy is not the study's own file
        (mine / report).unlink()
    results = results_file(mine)
    lines = results.read_text().splitlines(keepends=True)
    missing = next(r["run_key"] for r in rows if r["run_key"].startswith("jaco2/solver/exact/"))
    kept = [line for line in lines if not line.startswith(f"{missing},")]
    results.write_text("".join(kept))
    capsys.readouterr()
    argv = ["--quick", "--no-progress", "--out", str(mine), "--resume", "--workers", "2"]
    assert bench_cycle.main(argv) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--workers 2" in err[0] and "perturbed" in err[0], err
    after = results.read_text()
    assert after.startswith("".join(kept))  # the runs kept are untouched, the missing one added
    assert {r["run_key"] for r in read_rows(results)} == {r["run_key"] for r in rows}
    assert "--workers N > 1" in " ".join(bench_cycle.build_parser().format_help().split())


#: The bench's own flags, a bad value each -> what its one-line error must name.
BAD_FLAGS = {
    "--robots kinova": "valid robots are: jaco2, panda",
    "--solvers osq": "valid solvers are: clarabel, daqp",
    "--reps 0": "--reps",
    "--qps -1": "--qps",
    "--scenario-s 0": "--scenario-s",
}


@pytest.mark.parametrize(("flags", "named"), BAD_FLAGS.items())
def test_the_bench_flags_are_checked_before_any_work(
    flags: str, named: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert bench_cycle.main(["--quick", "--out", str(out), *flags.split()]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("bench_cycle: error: ") and named in lines[0]
    assert not out.exists()


def _boom(rows: bench_cycle.Rows, config: bench_cycle.Config) -> None:
    raise RuntimeError(f"no {config.part} today")


def _one_row(rows: bench_cycle.Rows, config: bench_cycle.Config) -> None:
    rows.add("solver", config.solvers[0], [1000.0, 2000.0, 3000.0])


def _nothing(rows: bench_cycle.Rows, config: bench_cycle.Config) -> None:
    """A part that times nothing (its configuration writes no row)."""


def test_a_failing_configuration_is_an_error_row(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    for part in bench_cycle.PARTS:
        monkeypatch.setitem(bench_cycle.PARTS, part, _nothing)
    monkeypatch.setitem(bench_cycle.PARTS, "pieces", _boom)
    monkeypatch.setitem(bench_cycle.PARTS, "solver", _one_row)
    out = tmp_path / "out"
    argv = ["--quick", "--no-progress", "--solvers", "exact", "--out", str(out)]
    assert bench_cycle.main(argv) == 0
    rows = read_rows(out / "bench_cycle.csv")
    assert [(r["group"], r["status"]) for r in rows] == [("pieces", "error"), ("solver", "ok")]
    assert "RuntimeError: no pieces today" in rows[0]["message"]
    assert float(rows[1]["median_us"]) == 2.0  # the median of 1, 2, 3 µs (exact in binary)
    assert "no pieces today" in (out / "bench_cycle.md").read_text()
    assert "ERROR: RuntimeError: no pieces today" in capsys.readouterr().out
    monkeypatch.setitem(bench_cycle.PARTS, "solver", _boom)
    assert bench_cycle.main([*argv, "--overwrite"]) == 1  # every configuration failed
