"""studies/engine_equality.py's comparison: what counts as the same row (no study is run)."""

from __future__ import annotations

from rr_toolkit.studies.engine_equality import compare_rows

REFERENCE = [
    {"run_key": "a", "status": "ok", "error_m": "0.5", "windows_m": "0.1 0.2", "wall_time_s": "1"},
    {"run_key": "b", "status": "ok", "error_m": "nan", "windows_m": "", "wall_time_s": "2"},
]


def _changed(key: str, **cells: str) -> list[dict[str, str]]:
    """REFERENCE with the given cells of row ``key`` replaced."""
    return [dict(row, **cells) if row["run_key"] == key else dict(row) for row in REFERENCE]


def test_a_row_differing_by_2e_9_is_reported_and_1e_12_is_not() -> None:
    found = compare_rows(_changed("a", error_m="0.500000002"), REFERENCE)
    assert not found.ok
    assert found.beyond == ["a error_m: '0.500000002' vs '0.5'"]
    assert found.worst()[0] == "error_m" and found.worst()[1] > 1e-9
    assert compare_rows(_changed("a", error_m=repr(0.5 + 1e-12)), REFERENCE).ok


def test_lists_of_numbers_text_and_nan_are_compared() -> None:
    assert not compare_rows(_changed("a", windows_m="0.1 0.2000001"), REFERENCE).ok
    assert not compare_rows(_changed("a", windows_m="0.1"), REFERENCE).ok
    assert not compare_rows(_changed("b", status="error"), REFERENCE).ok
    assert not compare_rows(_changed("b", error_m="0.0"), REFERENCE).ok
    assert compare_rows([dict(row) for row in REFERENCE], REFERENCE).ok


def test_timing_columns_are_skipped_and_missing_rows_reported() -> None:
    found = compare_rows(_changed("a", wall_time_s="99"), REFERENCE)
    assert found.ok and found.rows == 2 and "wall_time_s" not in found.columns
    missing = compare_rows(REFERENCE[:1], REFERENCE)
    assert missing.problems == ["row 'b' only in the reference"]
