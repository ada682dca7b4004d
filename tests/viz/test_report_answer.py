"""report.md opens with the answer: the claim × controller matrix, the ranking, readable numbers.

The rows are made by hand (no simulation): each test sets exactly the values its check is about,
including runs where an explanation's condition does not hold.
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path
from typing import Any

import pytest
from rr_toolkit.studies import reproduce_chapter as study
from rr_toolkit.studies.chapter_report import answer_section, explain, write_reproduction_report

from rr_toolkit.viz.report_tables import (
    choose_unit,
    group_identical,
    group_label,
    readable,
)

# The numbers a report may print: at most four significant digits (three, plus the zeros of
# "1230"); the pattern counts the digits of a number from its first non-zero one.
NUMBER = re.compile(r"\d+(?:\.\d+)?(?:e[+-]?\d+)?")


def significant(number: str) -> int:
    mantissa = number.split("e")[0].replace(".", "").lstrip("0")
    return len(mantissa)


def template() -> study.SummaryRow:
    """A SummaryRow whose every field has a plain value (NaN for the measurements)."""
    values: dict[str, Any] = {}
    for f in dataclasses.fields(study.SummaryRow):
        if f.default is not dataclasses.MISSING:
            continue
        kind = f.type if isinstance(f.type, str) else f.type.__name__
        values[f.name] = {"float": math.nan, "int": 0, "bool": False}.get(kind, "")
    values.update(scenario="regulation", solver="exact", duration_s=20.0, noise_std_m=0.0)
    values.update(seed=0, csv_every=10, status="ok", k=8.0, dt_s=1e-3, epsilon_s=0.008)
    values.update(gamma="0.5 I", speed_limit_rad_s=2.0, e0_m=0.273, robot="jaco2")
    return study.SummaryRow(**values)


def run(solver: str, scenario: str = "regulation", **values: Any) -> study.SummaryRow:
    measured = {
        "convergence_time_s": 0.6,
        "error_rms_last_half_m": 4.39135e-6,
        "error_max_last_half_m": 9.1e-6,
        "max_abs_u_rad_s": 2.0,
        "early_max_abs_u_rad_s": 2.0,
        "max_box_violation_rad_s": 0.0,
        "max_dist_to_exact_rad_s": 0.0,
        "median_step_time_us": 64.9365,
        "model_mismatch_m_s": 1e-7,
    }
    measured.update(values)
    key = f"{scenario}/{solver}"
    return dataclasses.replace(
        template(), scenario=scenario, solver=solver, run_key=key, **measured
    )


@pytest.mark.parametrize(
    ("value", "shown"),
    [
        (4.39135e-15, "4.39e-15"),
        (0.0385814, "0.0386"),
        (64.9365, "64.9"),
        (1234.5, "1230"),
        (999.6, "1000"),
        (2.0, "2.00"),
        (0.0, "0"),
        (math.nan, "–"),
        (307, "307"),
    ],
)
def test_numbers_have_three_significant_digits(value: float, shown: str) -> None:
    assert readable(value) == shown


def test_units_are_chosen_per_column() -> None:
    assert choose_unit([0.0386, 0.0949, 0.11], "m") == ("mm", 1e-3)
    assert choose_unit([3e-15, 2e-15], "m") == ("nm", 1e-9)  # the smallest the family has
    assert choose_unit([64.9e-6, 28.7e-6], "s") == ("µs", 1e-6)
    assert choose_unit([1.2, 0.9, 3.0], "s") == ("s", 1.0)
    assert choose_unit([math.nan], "m") == ("m", 1.0)


def test_rows_identical_to_1e9_are_grouped_and_others_not() -> None:
    values = [1.0, 1.0 + 1e-12, 1.0 + 1e-6, 1.0]
    groups = group_identical(list(range(4)), lambda i: [values[i], "ok"])
    assert groups == [[0, 1, 3], [2]]
    assert group_label(["exact", "daqp"]) == "exact, daqp — identical to 1e-9"


def solvers_four() -> list[study.SummaryRow]:
    """exact, daqp and quadprog agree to 1e-12; jmpi is faster and less accurate."""
    rows = []
    for scenario in ("regulation", "circle"):
        rows += [
            run("exact", scenario, median_step_time_us=64.9),
            run(
                "daqp", scenario, median_step_time_us=41.3, error_rms_last_half_m=4.39135e-6 + 1e-15
            ),
            run("quadprog", scenario, median_step_time_us=52.0),
            run(
                "jmpi",
                scenario,
                median_step_time_us=28.7,
                error_rms_last_half_m=3.2e-3,
                convergence_time_s=math.nan,
            ),
        ]
    return rows


def claims_of(rows: list[study.SummaryRow]) -> list[study.ClaimRow]:
    return [c for r in rows for c in study.claim_rows(r)]


def test_the_answer_groups_identical_controllers_and_ranks_them(tmp_path: Path) -> None:
    rows = solvers_four()
    text = "\n".join(answer_section(rows, claims_of(rows), tmp_path))
    header = next(line for line in text.splitlines() if line.startswith("| chapter's claim"))
    assert header == "| chapter's claim | exact, daqp, quadprog — identical to 1e-9 | jmpi |"
    ranking = [
        line.split("|")[1].strip() for line in text.splitlines() if re.match(r"\| \d\.", line)
    ]
    # most claims met, then the error (exact, daqp, quadprog tie to 1e-9), then time: daqp first
    assert ranking == ["1. daqp", "2. quadprog", "3. exact", "4. jmpi"]
    assert "**Recommendation: daqp.**" in text
    assert "quadprog, exact are as accurate" in text
    assert "jmpi is faster (28.7 µs)" in text
    assert "✗ never < 1 mm" in text and "✓ 0.600 s" in text
    assert "No solver comparison was run" in text
    for number in NUMBER.findall(re.sub(r"1e-9|Sect\. 2\.4", "", text)):
        assert significant(number) <= 4, number


@pytest.mark.parametrize(
    "where", ["solver_comparison.md", "../solver_comparison/solver_comparison.md"]
)
def test_the_answer_links_the_solver_comparison_when_there_is_one(
    tmp_path: Path, where: str
) -> None:
    folder = tmp_path / "results"
    (folder / where).parent.mkdir(parents=True, exist_ok=True)
    (folder / where).write_text("# solvers\n", encoding="utf-8")
    rows = solvers_four()
    text = "\n".join(answer_section(rows, claims_of(rows), folder))
    assert f"[{where}]({where})" in text and "No solver comparison" not in text


def test_the_model_error_floor_is_explained_only_where_it_holds() -> None:
    """JMPI regulation at 3e-15 m: no "not a floor" sentence; a run held at 1 mm: one."""
    exact_tiny = run("jmpi", convergence_time_s=0.9, error_rms_last_half_m=3e-15)
    held = run(
        "rnn",
        convergence_time_s=math.nan,
        error_rms_last_half_m=2e-3,
        model_mismatch_m_s=0.012,
        sigma_min_0=0.05,
        sigma_min_median_2s=0.1,
    )
    (tiny_claim,) = [c for c in study.claim_rows(exact_tiny) if c.claim_id == "convergence"]
    (held_claim,) = [c for c in study.claim_rows(held) if c.claim_id == "convergence"]
    assert tiny_claim.verdict == held_claim.verdict == "disagrees"
    assert "not a floor" not in explain(tiny_claim, exact_tiny)
    assert "circle_convergence" not in explain(tiny_claim, exact_tiny)
    assert "not a floor" in explain(held_claim, held)
    early = run("exact", convergence_time_s=0.12)
    (early_claim,) = [c for c in study.claim_rows(early) if c.claim_id == "convergence"]
    assert "sooner than the chapter" in explain(early_claim, early)
    assert "not a floor" not in explain(early_claim, early)


def test_the_report_opens_with_the_answer_and_prints_no_raw_floats(tmp_path: Path) -> None:
    rows = solvers_four()
    path = write_reproduction_report(tmp_path / "report.md", rows, claims_of(rows), {})
    text = path.read_text(encoding="utf-8")
    sections = re.findall(r"^## (.*)$", text, flags=re.M)
    assert sections[0] == "The answer" and "Set-up" in sections
    assert "4.39135" not in text and "e-06" not in text  # 4.39 µm, in its column's unit
    results = text.split("## Results per scenario")[1].split("## Claims")[0]
    assert "| exact, daqp, quadprog — identical to 1e-9 | ok |" in results
    assert "RMS error, last half [µm]" in results
    assert "snake" not in results and "error_rms" not in results


def test_a_verdict_matrix_for_any_study() -> None:
    """report_tables.matrix: the group's first member fills the cell; a missing cell says so."""
    from rr_toolkit.viz.report_tables import matrix

    cells = {
        ("fast", "a"): (True, "3 µs"),
        ("exact", "a"): (False, "1e-3"),
        ("fast", "c"): (False, "9 ms"),
    }
    text = matrix("claim", ["fast", "exact"], [["a", "b"], ["c"]], cells, "– (failed)")
    assert text.splitlines() == [
        "| claim | a, b — identical to 1e-9 | c |",
        "|---|---|---|",
        "| fast | ✓ 3 µs | ✗ 9 ms |",
        "| exact | ✗ 1e-3 | – (failed) |",
    ]


def _corner_claim(row: study.SummaryRow) -> study.ClaimRow:
    (claim,) = [c for c in study.claim_rows(row) if c.claim_id == "corner_peaks"]
    return claim


def test_corner_explanations_follow_what_the_run_measured() -> None:
    """A run that ends before the first corner is not told about corners; a model-error
    term below dt·Δv is not said to set the peaks."""
    peaks = {"peak_e_x_m": 1.5e-3, "peak_e_y_m": 1.5e-3, "peak_e_z_m": 1.4e-4}
    short = run("exact", "square", duration_s=3.0, max_xd_jump_m_s=1.4e-17, **peaks)
    text = explain(_corner_claim(short), short)
    assert "before the first corner" in text and "more than the corners" not in text
    modelled = run("exact", "square", max_xd_jump_m_s=0.05, model_mismatch_m_s=0.016, **peaks)
    assert "more than the corners" in explain(_corner_claim(modelled), modelled)
    exact_model = run("exact", "square", max_xd_jump_m_s=0.05, model_mismatch_m_s=1e-7, **peaks)
    text = explain(_corner_claim(exact_model), exact_model)
    assert "more than the corners" not in text and "corners' own jump" in text
    none = run("exact", "square", duration_s=0.5, max_xd_jump_m_s=1e-17)
    assert "no peak was measured" in explain(_corner_claim(none), none)
