"""The studies in ``--quick`` form: robustness, rnn_timescale, controllers_table.

Each study's ``main(argv)`` runs once per session (``study_runs.quick_run``) into a temporary
folder; the tests check the CSV's columns against the row dataclass, the Markdown summary and
figure next to it, and properties of the measurements that a wrong study (or a wrong toolkit)
would break.
"""

from __future__ import annotations

import dataclasses
import math
import pickle

import pytest
from rr_toolkit.studies import controllers_table, rnn_timescale, robustness
from study_runs import quick_run

from rr_toolkit.runner.sweep import read_rows

pytest.importorskip("matplotlib", reason="the studies' figures need matplotlib")

Rows = list[dict[str, str]]


def _run(module, tmp_path_factory: pytest.TempPathFactory, name: str) -> Rows:
    _, folder = quick_run(module, tmp_path_factory)  # shared with test_every_study
    out = folder / f"{name}.csv"
    assert out.with_suffix(".md").read_text(encoding="utf-8").startswith("# ")
    assert out.with_suffix(".png").stat().st_size > 1000
    return read_rows(out)


def _f(value: str) -> float:
    return math.nan if value == "" else float(value)


# ------------------------------------------------------------------------------ robustness
@pytest.fixture(scope="module")
def robustness_rows(tmp_path_factory: pytest.TempPathFactory) -> Rows:
    return _run(robustness, tmp_path_factory, "robustness")


def test_robustness_columns_and_grid(robustness_rows: Rows) -> None:
    for column in (
        "solver",
        "adapt",
        "sigma_m",
        "seed",
        "status",
        "convergence_time_s",
        "final_error_m",
        "error_rms_m",
        "fallback_count",
        "max_box_violation_rad_s",
        "a_err_proj_initial_m",
        "a_err_proj_final_m",
        "moved_toward_a",
    ):
        assert column in robustness_rows[0]
    # quick grid: (chapter case + σ = 0 + σ = 10 mm, one seed) × 3 solvers × adaptation on/off
    # × plant (kinematic, dynamic with one period of delay)
    assert len(robustness_rows) == 3 * len(robustness.QUICK_SOLVERS) * 2 * 2
    assert {r["case"] for r in robustness_rows} == {"chapter", "perturbed"}
    assert {r["plant"] for r in robustness_rows} == {"kinematic", "dynamic-delay1"}


def test_robustness_exact_with_true_parameters_converges(robustness_rows: Rows) -> None:
    rows = [
        r
        for r in robustness_rows
        if r["solver"] == "exact" and r["sigma_m"] == "0.0" and r["plant"] == "kinematic"
    ]
    assert len(rows) == 2  # adaptation on and off
    for row in rows:
        assert _f(row["a_err_initial_m"]) == 0.0  # σ = 0: â(0) = URDF = the plant
        assert row["converged"] == "True", row
        assert _f(row["final_error_m"]) < 1e-3


def test_robustness_box_and_clipping(robustness_rows: Rows) -> None:
    for row in robustness_rows:
        if row["solver"] in ("exact", "jmpi", "rnn"):
            # exact solves to Ω, JMPI clips to Ω, the RNN's Euler/RK4 track use stays inside
            assert _f(row["max_box_violation_rad_s"]) <= 1e-9, row["run_key"]
        if row["solver"] == "rnn":
            assert row["fallback_count"] == "0"  # the network never needs the fallback


def test_robustness_identifiable_part(robustness_rows: Rows) -> None:
    for row in robustness_rows:
        # d1's regressor column is identically zero: at most l − 1 = 5 directions excited
        assert 1 <= int(row["identifiable_rank"]) <= 5, row["run_key"]
        proj0, proj_t = _f(row["a_err_proj_initial_m"]), _f(row["a_err_proj_final_m"])
        assert proj0 <= _f(row["a_err_initial_m"]) + 1e-12
        assert (row["moved_toward_a"] == "True") == (proj_t < proj0)
        if row["adapt"] == "False":
            assert row["a_err_final_m"] == row["a_err_initial_m"]
            assert row["moved_toward_a"] == "False"


def test_robustness_run_is_picklable_and_keys_unique() -> None:
    configs = robustness.configurations(["exact"], [0.0, 0.005], 3, 7, 1.0)
    assert len(configs) == (1 + 1 + 3) * 2
    assert len({robustness.run_key(c) for c in configs}) == len(configs)
    assert pickle.loads(pickle.dumps(robustness.run_one)) is robustness.run_one
    assert {c.seed for c in configs if c.sigma_m == 0.005} == {7, 8, 9}


# --------------------------------------------------------------------------- rnn_timescale
@pytest.fixture(scope="module")
def timescale_rows(tmp_path_factory: pytest.TempPathFactory) -> Rows:
    return _run(rnn_timescale, tmp_path_factory, "rnn_timescale")


def test_timescale_columns_and_references(timescale_rows: Rows) -> None:
    exact = {(r["scenario"], r["dt_s"]): r for r in timescale_rows if r["solver"] == "exact"}
    assert set(exact) == {("regulation", "0.001"), ("regulation", "0.002")}
    for row in timescale_rows:
        ref = exact[(row["scenario"], row["dt_s"])]
        assert row["exact_error_rms_last_half_m"] == ref["error_rms_last_half_m"]
        if row["solver"] == "rnn":
            assert _f(row["median_solve_time_us"]) > 0
            h = _f(row["dt_s"]) / int(row["steps_per_period"])
            assert _f(row["h_over_eps"]) == pytest.approx(h / _f(row["epsilon_s"]))


def test_timescale_stability_matches_max_stable_step(timescale_rows: Rows) -> None:
    rnn = [r for r in timescale_rows if r["solver"] == "rnn"]
    unstable = [r for r in rnn if r["predicted"] == "unstable"]
    stable = [r for r in rnn if r["predicted"] == "stable"]
    # the quick grid has steps above the bound (Euler at h/ε = 2.5, both at 5) and below it
    assert unstable and stable
    for row in unstable:
        assert _f(row["h_over_eps"]) > _f(row["bound_h_over_eps"])
        assert row["integration_diverged"] == "True", row["run_key"]
        assert row["diverged"] == "True" and row["status"] == "diverged"
    for row in stable:
        assert row["integration_diverged"] == "False", row["run_key"]
    # RK4's region is larger than Euler's: the same h/ε = 2.5 is stable for RK4 only
    at = {(r["integrator"], r["h_over_eps"]): r["predicted"] for r in rnn if r["dt_s"] == "0.001"}
    assert at[("euler", "2.5")] == "unstable"
    assert at[("rk4", "2.5")] == "stable"


# ----------------------------------------------------------------------- controllers_table
@pytest.fixture(scope="module")
def table_rows(tmp_path_factory: pytest.TempPathFactory) -> Rows:
    return _run(controllers_table, tmp_path_factory, "controllers_table")


def test_table_columns_and_grid(table_rows: Rows) -> None:
    cells = {(r["controller"], r["task"], r["start"]) for r in table_rows}
    assert len(cells) == len(table_rows) == 3 * 2 * 2


def test_table_omega_and_pseudo_inverse(table_rows: Rows) -> None:
    for row in table_rows:
        if row["controller"] in ("exact", "jmpi"):
            # exact solves (2.10) inside Ω; JMPI clips to Ω: both exactly
            assert _f(row["max_box_violation_rad_s"]) == 0.0, row["run_key"]
            assert row["respects_omega"] == "True"
        expected = {"jmpi": "True", "dls": "True"}.get(row["controller"], "False")
        assert row["pseudo_inverse"] == expected


def test_table_starts(table_rows: Rows) -> None:
    for row in table_rows:
        if row["start"] == "on":
            assert _f(row["e0_m"]) < 1e-9, row["run_key"]  # x(θ(0)) = x_d(0), true model
        else:
            assert _f(row["e0_m"]) > 0.1
    # the exact QP controller with the true model converges in regulation from the chapter's θ(0)
    reg = next(
        r
        for r in table_rows
        if (r["controller"], r["task"], r["start"]) == ("exact", "regulation", "off")
    )
    assert reg["converges_true"] == "True"
    assert _f(reg["convergence_time_true_s"]) < 1.5
    assert reg["needs_exact_model"] in ("no", "yes", "fails with both")


def test_every_study_records_a_failed_run_as_a_labelled_error_row() -> None:

    from rr_toolkit.studies import controllers_table, rnn_timescale, robustness

    configs = {
        robustness: robustness.configurations(["exact"], [0.0], 1, 0, 1.0, "regulation"),
        rnn_timescale: rnn_timescale.configurations(
            ["regulation"], ["euler"], [0.008], [1], [], 1.0, 0
        ),
        controllers_table: controllers_table.configurations(
            ["exact"], ["regulation"], ["off"], 1.0, [True], 0
        ),
    }
    for module, grid in configs.items():
        config = grid[0]
        row = module.error_row(config, "key-0", "ValueError: boom")
        assert (row.run_key, row.status, row.message) == ("key-0", "error", "ValueError: boom")
        shared = {f.name for f in dataclasses.fields(config)} & {
            f.name for f in dataclasses.fields(row)
        }
        assert shared, module.__name__
        for name in shared:
            value, expected = getattr(row, name), getattr(config, name)
            same = value == expected or (value != value and expected != expected)  # NaN == NaN
            assert same, (module.__name__, name)
