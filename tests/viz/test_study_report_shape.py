"""The shared report shape (issue 28.5): report_tables.study_report and its writer.

The four studies' ``--quick`` reports are checked in tests/runner/test_every_study.py; here
the layout itself, one value in its own unit, and the answers of cases a ``--quick`` run never
reaches (no bandwidth meeting a claim, no controller converging, no law beating ``off``).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from rr_toolkit.studies import adaptation, robustness, servo_bandwidth

from rr_toolkit.viz.report_tables import quantity, study_report
from rr_toolkit.viz.reporting import write_study_report


def test_the_shape_is_title_answer_table_figure_details() -> None:
    lines = study_report("T", ["It works."], "| a |\n|---|\n| 1 |", ["more"], "t.png")
    assert lines == [
        "# T",
        "",
        "## The answer",
        "",
        "It works.",
        "",
        "| a |\n|---|\n| 1 |",
        "",
        "![T](t.png)",
        "",
        "## Details",
        "",
        "more",
    ]
    assert "![" not in "\n".join(study_report("T", ["a."], "", [], None))


def test_the_writer_adds_the_figure_and_the_failed_runs(tmp_path: Path) -> None:
    rows = [
        {"run_key": "a", "status": "ok", "message": ""},
        {"run_key": "b", "status": "error", "message": "boom"},
    ]
    path = write_study_report(tmp_path / "s.csv", "S", ["Found."], "", ["d"], rows)
    text = path.read_text(encoding="utf-8")
    assert path == tmp_path / "s.md" and "![S](s.png)" in text
    assert text.endswith("## Failed runs\n\n- `b`: boom\n")
    again = write_study_report(tmp_path / "s.csv", "S", ["Found."], "", ["d"], rows[:1], False)
    assert "Failed runs" not in again.read_text() and "![" not in again.read_text()


@pytest.mark.parametrize(
    ("value", "family", "shown"),
    [
        (1.79e-6, "m", "1.79 µm"),
        (0.735, "s", "735 ms"),
        (2.5, "s", "2.50 s"),
        (0.0, "m", "0 m"),
        (math.nan, "m", "–"),
    ],
)
def test_one_value_in_its_own_unit(value: float, family: str, shown: str) -> None:
    assert quantity(value, family) == shown


def _servo(bw: str, conv: str, plant: str = "dynamic") -> dict[str, str]:
    return {
        "solver": "exact",
        "scenario": "regulation",
        "servo": "computed-torque",
        "plant": plant,
        "delay_periods": "0",
        "status": "ok",
        "error_rms_last_half_m": "0",
        "bandwidth_hz": bw,
        "convergence_time_s": conv,
    }


def test_servo_answer_names_the_demanding_and_the_failing_settings() -> None:
    rows = [_servo("10", "0.9"), _servo("30", "0.6"), _servo("10", "", "mujoco")]
    text = " ".join(servo_bandwidth.answer(servo_bandwidth.lowest_bandwidths(rows)))
    assert "**A servo of 30 Hz or faster" in text and "1 of 2" in text
    failing = "No bandwidth of the grid meets the claim for: regulation with computed-torque on "
    assert f"{failing}mujoco, delay 0." in text
    assert "No exact-solver run" in servo_bandwidth.answer([])[0]


def _robust(solver: str, converged: bool, time_s: str, final_m: str) -> dict[str, str]:
    return {
        "solver": solver,
        "adapt": "True",
        "status": "ok",
        "case": "perturbed",
        "scenario": "regulation",
        "duration_s": "1.5",
        "sigma_m": "0.01",
        "converged": str(converged),
        "convergence_time_s": time_s,
        "final_error_m": final_m,
        "fallback_count": "0",
        "max_box_violation_rad_s": "0.0",
        "a_err_proj_initial_m": "0.0",
        "moved_toward_a": "False",
    }


def test_robustness_answer_ranks_by_runs_converged_then_time() -> None:
    rows = [
        _robust("fast", True, "0.5", "1e-6"),
        _robust("fast", False, "", "2e-3"),
        _robust("sure", True, "0.9", "1e-6"),
        _robust("sure", True, "0.8", "1e-6"),
    ]
    ranked = robustness.by_controller(rows)
    assert [r.solver for r in ranked] == ["sure", "fast"]  # 2 of 2 beats 1 of 2
    text = " ".join(robustness.answer(rows, ranked))
    assert "**Recommendation: sure with adaptation on.**" in text and "850 ms" in text
    assert "moved â toward a" not in text  # no adaptive run started with an error there
    rows[0]["a_err_proj_initial_m"] = "0.01"
    assert "in 0 of 1 adaptive runs" in " ".join(robustness.answer(rows, ranked))
    assert "Every controller kept u inside Ω." in text
    rows[1]["max_box_violation_rad_s"] = "0.1"
    text = " ".join(robustness.answer(rows, robustness.by_controller(rows)))
    assert "u left Ω with: fast." in text and "inside Ω" not in text
    never = [_robust("a", False, "", "0.2"), _robust("b", False, "", "0.1")]
    text = " ".join(robustness.answer(never, robustness.by_controller(never)))
    assert "**No controller converged below 1 mm" in text and "b with adaptation on, 100 mm" in text


def test_adaptation_recommends_no_law_when_none_beats_off() -> None:
    better = adaptation.LawRow("chapter", 0.5, 3, 3, 0.9)
    tied = adaptation.LawRow("dead-zone", 0.5, 3, 3, 0.9)
    worse = adaptation.LawRow("sigma", 1.2, 0, 3, 1.1)
    text = " ".join(adaptation.answer([], [better, tied, worse]))
    assert "**Recommendation: `chapter`**" in text and "`dead-zone` as good" in text
    text = " ".join(adaptation.answer([], [worse]))
    assert "**Recommendation: no adaptation**" in text
