"""The main job in miniature: summary/claims CSVs, per-run CSVs, report, error rows."""

from __future__ import annotations

import csv
import dataclasses

from rr_toolkit.studies import reproduce_chapter as study


def read(path):
    with path.open() as handle:
        return list(csv.DictReader(handle))


def test_reproduce_writes_every_table(tmp_path) -> None:
    argv = ["--out", str(tmp_path), "--duration", "0.6", "--solvers", "exact", "rnn", "nope"]
    assert study.main(argv) == 0
    rows = read(tmp_path / "summary.csv")
    assert list(rows[0]) == [f.name for f in dataclasses.fields(study.SummaryRow)]
    assert len(rows) == 3 * 3  # scenarios × solvers, the failing one included
    failed = [r for r in rows if r["solver"] == "nope"]
    assert {r["status"] for r in failed} == {"error"}
    assert all("unknown solver 'nope'" in r["message"] for r in failed)
    exact = {r["scenario"]: r for r in rows if r["solver"] == "exact"}
    assert float(exact["regulation"]["max_box_violation_rad_s"]) == 0.0
    assert int(exact["regulation"]["fallback_count"]) > 0  # the start is infeasible
    claims = read(tmp_path / "claims.csv")
    assert {c["verdict"] for c in claims} <= {"agrees", "disagrees"}
    assert any(c["claim"].startswith("square: corner") for c in claims)
    for row in rows:
        if row["status"] == "ok":
            assert (tmp_path / row["csv"]).is_file()
    report = (tmp_path / "report.md").read_text()
    assert "## Claims" in report and "![regulation]" in report
    assert "nope" in report  # the failed runs are listed, not lost
