"""studies/solver_comparison.py in --quick form: columns, the reference, success claims."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from rr_toolkit.studies import _comparison_configs as configs
from rr_toolkit.studies import _comparison_replay as replay
from rr_toolkit.studies import solver_comparison as study
from study_runs import quick_run

from rr_toolkit.analysis.recording import load_records
from rr_toolkit.qp.registry import available_solvers
from rr_toolkit.runner.sweep import columns


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return quick_run(study, tmp_path_factory)[1]  # shared with test_every_study


def _rows(folder: Path) -> list[dict[str, str]]:
    with (folder / "solver_comparison.csv").open(newline="") as handle:
        return list(csv.DictReader(handle))


def _f(row: dict[str, str], key: str) -> float:
    return float(row[key]) if row[key] != "" else float("nan")


def test_columns_are_the_row_dataclass(quick: Path) -> None:
    with (quick / "solver_comparison.csv").open(newline="") as handle:
        header = next(csv.reader(handle))
    assert header == columns(study.ComparisonRow)
    assert "solver_settings" not in header and "data" not in header  # no columns
    for column in (
        "solver",
        "settings",
        "tier",
        "mode",
        "problems",
        "success_rate",
        "median_solve_time_us",
        "p95_solve_time_us",
        "shgeom_time_us",
        "median_dist_to_exact_rad_s",
        "max_dist_to_exact_rad_s",
        "max_equality_residual_m_s",
        "max_box_violation_rad_s",
        "max_primal_residual",
        "max_dual_residual",
        "max_duality_gap",
        "no_multiplier",
        "median_iterations",
    ):
        assert column in header


def test_every_available_solver_ran_without_error(quick: Path) -> None:
    rows = _rows(quick)
    assert [r["run_key"] for r in rows if r["status"] != "ok"] == []
    assert {r["solver"] for r in rows} == set(available_solvers())
    keys = [r["run_key"] for r in rows]
    assert len(keys) == len(set(keys))
    if "rnn" in available_solvers():
        uses = {r["label"]: r["use"] for r in rows if r["solver"] == "rnn"}
        assert uses == {"rnn[converge]": "converge", "rnn[track]": "track"}
        assert all(
            f"max_steps={configs.RNN_MAX_STEPS_QUICK}" in r["settings"]
            for r in rows
            if r["label"] == "rnn[converge]"
        )


def test_problem_counts_match_the_recorded_qps(quick: Path) -> None:
    records = load_records(quick / "qps" / "recorded_qps.npz")
    with np.load(quick / "qps" / "reference.npz") as ref:
        feasible = ref["feasible"]
    assert len(records) == len(feasible)
    assert {r.robot for r in records} == {"jaco2", "panda"}
    assert 0 < feasible.sum() < len(feasible)  # the runs start infeasible, then solve
    for row in _rows(quick):
        stride = int(row["stride"])
        assert int(row["problems"]) == int(feasible[::stride].sum())
        assert int(row["infeasible_problems"]) == int((~feasible[::stride]).sum())


def test_exact_is_its_own_reference(quick: Path) -> None:
    rows = [r for r in _rows(quick) if r["solver"] == "exact"]
    assert {r["mode"] for r in rows} == {"cold", "hot", "warm"}
    for r in rows:
        assert _f(r, "max_dist_to_exact_rad_s") <= 1e-12
        assert _f(r, "success_rate_high") == 1.0
        assert int(r["infeasible_reported"]) == int(r["infeasible_problems"])


@pytest.mark.parametrize(
    ("solver", "tier"), [("qpsolvers:daqp", "low"), ("qpsolvers:quadprog", "default")]
)
def test_active_set_solvers_succeed_at_low_tolerance(quick: Path, solver: str, tier: str) -> None:
    if solver not in available_solvers():
        pytest.skip(f"{solver} not installed")
    rows = [r for r in _rows(quick) if r["solver"] == solver and r["tier"] == tier]
    assert rows
    for r in rows:
        assert _f(r, "success_rate_low") == 1.0, r["run_key"]
        assert int(r["problems"]) > 0


def test_success_is_never_claimed_above_the_residuals(quick: Path) -> None:
    for r in _rows(quick):
        no_lam = r["max_dual_residual"] == study.NOT_APPLICABLE
        assert no_lam == (r["max_duality_gap"] == study.NOT_APPLICABLE)
        assert no_lam == (int(r["no_multiplier"]) == int(r["problems"]) > 0), r["run_key"]
        if no_lam:  # judged by the primal residual and the distance to u* (module docstring)
            worst = max(_f(r, "max_primal_residual"), _f(r, "max_dist_to_exact_rad_s"))
        else:
            worst = max(
                _f(r, "max_primal_residual"), _f(r, "max_dual_residual"), _f(r, "max_duality_gap")
            )
        for tier, tol in study.TIERS.items():
            rate = _f(r, f"success_rate_{tier}")
            assert 0.0 <= rate <= _f(r, "optimal_rate"), r["run_key"]
            if rate == 1.0:
                assert worst <= tol, (r["run_key"], tier, worst)
            if r["tier"] == tier:
                assert _f(r, "success_rate") == rate
        if r["solver"] in ("jmpi", "dls"):
            assert no_lam, r["run_key"]


def test_baselines_without_multipliers_are_judged_not_failed(quick: Path) -> None:
    """JMPI is optimal (u = J⁺b = u*) wherever the box is inactive: it succeeds there."""
    rows = {r["solver"]: r for r in _rows(quick) if r["solver"] in ("jmpi", "dls")}
    assert _f(rows["jmpi"], "optimal_rate") > 0.5  # the recorded QPs are mostly box-inactive
    assert _f(rows["jmpi"], "success_rate_high") == _f(rows["jmpi"], "optimal_rate")
    assert _f(rows["dls"], "optimal_rate") == 0.0  # damped: never the optimum, never success
    assert _f(rows["dls"], "success_rate_low") == 0.0


@pytest.mark.parametrize("solver", ["quadprog", "piqp", "clarabel", "highs", "daqp", "osqp"])
def test_reused_object_mode_is_reported(quick: Path, solver: str) -> None:
    if solver not in available_solvers():
        pytest.skip(f"{solver} not installed")
    modes = {r["mode"] for r in _rows(quick) if r["solver"] == solver}
    assert {"cold", "hot"} <= modes
    assert ("warm" in modes) == (solver not in ("quadprog", "piqp", "clarabel"))


def test_stateless_solvers_run_one_mode(quick: Path) -> None:
    for r in _rows(quick):
        if r["solver"] in ("jmpi", "dls") or r["solver"].startswith("qpsolvers:"):
            assert r["mode"] in ("cold", "warm"), r["run_key"]  # hot = cold: nothing reused


def test_summary_and_figure(quick: Path) -> None:
    text = (quick / "solver_comparison.md").read_text()
    for tier, tol in study.TIERS.items():
        assert f"## Tier {tier} ({tol:g})" in text
    assert "| 1 | " in text  # at least one ranked solver
    assert "| rank | label | mode | run_at |" in text
    assert (quick / "solver_comparison.png").stat().st_size > 0


def test_shgeom_is_qpbenchmarks_formula() -> None:
    times = np.array([1.0, 10.0, 100.0])
    expected = np.exp(np.mean(np.log(times + 10.0))) - 10.0
    assert replay.shgeom(times) == pytest.approx(expected, rel=1e-15)
    assert replay.shgeom(np.full(4, 7.0)) == pytest.approx(7.0, rel=1e-12)


def test_resume_keeps_rows_and_recorded_qps(
    quick: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = _rows(quick)
    recorded = quick / "qps" / "recorded_qps.npz"
    stamp = recorded.stat().st_mtime_ns
    assert study.main(["--quick", "--out", str(quick), "--resume", "--no-progress"]) == 0
    assert recorded.stat().st_mtime_ns == stamp
    assert _rows(quick) == before
    argv = ["--quick", "--seed", "1", "--out", str(quick), "--resume", "--no-progress"]
    assert study.main(argv) == 2  # the QPs were recorded with another seed: refused
    assert "cannot resume" in capsys.readouterr().err
    assert _rows(quick) == before
    assert recorded.stat().st_mtime_ns == stamp


def test_solvers_option_restricts_and_validates(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "restricted"
    assert study.main(["--quick", "--out", str(out), "--solvers", "exact", "--no-progress"]) == 0
    assert {r["solver"] for r in _rows(out)} == {"exact"}
    capsys.readouterr()
    assert study.main(["--quick", "--out", str(tmp_path / "bad"), "--solvers", "osq"]) == 2
    err = capsys.readouterr().err
    assert "unknown solver 'osq'" in err and "osqp" in err  # names the choices
    assert not (tmp_path / "bad").exists()
