"""The adaptation and circle-convergence studies in ``--quick`` form, and their measurements.

Each study's ``main(argv)`` runs once per module into a temporary folder (``--out`` is the
study's folder); the tests check the files, the CSV's columns and properties of the rows that a
wrong study (or a wrong adaptation law) would break.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from rr_toolkit.studies import adaptation, circle_convergence

from rr_toolkit.loop.simulator import SimulationLog
from rr_toolkit.runner.sweep import columns, read_rows

pytest.importorskip("matplotlib", reason="the studies' figures need matplotlib")

Rows = list[dict[str, str]]


def _run(module, tmp_path_factory: pytest.TempPathFactory, name: str) -> tuple[Path, Rows]:
    out: Path = tmp_path_factory.mktemp(name)
    assert module.main(["--quick", "--no-progress", "--out", str(out)]) == 0
    assert (out / f"{name}.md").read_text(encoding="utf-8").startswith("# ")
    assert (out / f"{name}.png").stat().st_size > 1000
    return out, read_rows(out / f"{name}.csv")


def _check_grid(module, rows: Rows, runs: int, failed: set[str]) -> None:
    """The header is the row type's, ``runs`` rows, none with a status in ``failed``, and each
    row's window RMS list as long as the quick run has windows."""
    assert list(rows[0]) == columns(module.Row)
    assert len(rows) == runs
    assert [r for r in rows if r["status"] in failed] == []
    windows = round(module.QUICK_DURATION_S / module.QUICK_WINDOW_S)
    assert {len(r["error_rms_windows_m"].split()) for r in rows} == {windows}


def _f(value: str) -> float:
    return math.nan if value == "" else float(value)


# ------------------------------------------------------------------------------ helpers
def test_window_rms_uses_whole_windows_only() -> None:
    log = SimulationLog(2500, 6, 6)
    log.cycles = 2500
    log.t[:] = 1e-3 * np.arange(2500)
    log.e[:, 0] = np.repeat([3.0, 2.0, 1.0], [1000, 1000, 500])  # the last window is half
    windows = adaptation.window_rms(log, 1.0)
    assert windows == [(3.0, 3.0), (2.0, 2.0)]


def test_decay_time_of_an_exponential() -> None:
    tau = 25.0
    rms = [0.5, *np.exp(-10.0 * np.arange(6) / tau)]
    assert circle_convergence.decay_time(rms, 10.0) == pytest.approx(tau, rel=1e-9)
    assert math.isnan(circle_convergence.decay_time([1.0, 1.0, 2.0], 10.0))


# ------------------------------------------------------------------------------ adaptation
@pytest.fixture(scope="module")
def adaptation_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Rows]:
    return _run(adaptation, tmp_path_factory, "adaptation")


def test_adaptation_grid_and_columns(adaptation_run: tuple[Path, Rows]) -> None:
    _, rows = adaptation_run
    laws = len(adaptation.adaptation_names())
    # jaco2: chapter case + σ = 5 mm; panda: σ = 5 mm; one task, every law, â(0) ∈ {a⁰, a}
    _check_grid(adaptation, rows, 3 * len(adaptation.QUICK_TASKS) * laws * 2, {"error", "diverged"})


def test_adaptation_rows_measure_what_they_say(adaptation_run: tuple[Path, Rows]) -> None:
    _, rows = adaptation_run
    for r in rows:
        assert _f(r["a_err_excited_final_m"]) <= _f(r["a_err_final_m"]) + 1e-12
        if r["law"] == "off":  # â never moves
            assert r["a_err_final_m"] == r["a_err_initial_m"]
        else:
            assert r["a_err_final_m"] != r["a_err_initial_m"]
        if r["a_hat0"] == "a":
            assert _f(r["a_err_initial_m"]) == 0.0
        if r["robot"] == "jaco2":
            assert r["unexcited_parameters"] == "d1"
            assert int(r["excitation_rank"]) == 5
            assert int(r["fallback_count"]) > 0  # the start of the chapter's tasks is infeasible
            assert _f(r["infeasible_until_s"]) >= int(r["fallback_count"]) * 1e-3


def test_adaptation_summary_answers(adaptation_run: tuple[Path, Rows]) -> None:
    out, _ = adaptation_run
    text = (out / "adaptation.md").read_text(encoding="utf-8")
    for heading in ("Does (2.9) help?", "Which law?", "What is identifiable", "never excited: d1"):
        assert heading in text


# ------------------------------------------------------------------------ circle convergence
@pytest.fixture(scope="module")
def circle_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Rows]:
    return _run(circle_convergence, tmp_path_factory, "circle_convergence")


def test_circle_convergence_grid(circle_run: tuple[Path, Rows]) -> None:
    out, rows = circle_run
    runs = len(circle_convergence.SOLVERS) * len(circle_convergence.QUICK_GAMMAS)
    _check_grid(circle_convergence, rows, runs, {"error"})
    for r in rows:
        if _f(r["gamma"]) == 0:  # no adaptation: â stays at a⁰
            assert r["a_err_excited_final_m"] == r["a_err_excited_initial_m"]
        last = float(r["error_rms_windows_m"].split()[-1])
        assert _f(r["error_rms_last_window_m"]) == pytest.approx(last, rel=1e-3)  # 4 digits
    assert "## Answer" in (out / "circle_convergence.md").read_text(encoding="utf-8")


def test_robot_and_robots_together_are_a_usage_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--robot`` runs its one robot in place of ``--robots``: both given is exit 2, one line."""
    out = tmp_path / "never"
    argv = ["--robot", "kinova", "--robots", "jaco2", "--quick", "--out", str(out)]
    assert adaptation.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "--robot and --robots exclude each other" in err
    assert not out.exists()
    help_text = adaptation.build_parser().format_help()
    assert "not with --robot, which runs its one robot in their place" in " ".join(
        help_text.split()
    )
