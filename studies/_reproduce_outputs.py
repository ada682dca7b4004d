"""What ``studies/reproduce_chapter.py`` writes from its rows: claims.csv, figures, report.md.

:func:`write_outputs` reads ``summary.csv``'s rows, writes the claims, the comparison figures
across solvers (from ``runs/*.csv``, read back by :func:`read_run`) and the report
(:mod:`rr_toolkit.studies.chapter_report`), with each run's first call timed apart
(:func:`first_call_times`).
"""

from __future__ import annotations

import csv
import importlib.util
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from rr_toolkit.studies._reproduce_claims import ClaimRow, claim_rows
from rr_toolkit.studies._reproduce_run import SummaryRow, panel_solvers, run_stem
from rr_toolkit.studies.chapter_report import write_reproduction_report

from rr_toolkit.loop.simulator import SimulationLog
from rr_toolkit.viz.reporting import row_from_csv, write_rows


def read_run(path: Path) -> SimulationLog:
    """t, e, u and step times of a per-run CSV (runs/*.csv) as a log, for the comparison."""
    with path.open(newline="") as handle:
        table = list(csv.DictReader(handle))
    columns = list(table[0]) if table else []
    e_cols = [c for c in columns if c.startswith("e_") and c.endswith("_m")]
    u_cols = [c for c in columns if c.startswith("u_") and c.endswith("_rad_s")]
    log = SimulationLog(len(table), len(u_cols), 0, len(e_cols))
    log.t = np.array([float(r["t_s"]) for r in table])
    log.e = np.array([[float(r[c]) for c in e_cols] for r in table]).reshape(-1, len(e_cols))
    log.u = np.array([[float(r[c]) for c in u_cols] for r in table]).reshape(-1, len(u_cols))
    if "step_time_us" in columns:
        log.step_time_s = np.array([float(r["step_time_us"] or "nan") * 1e-6 for r in table])
    log.cycles = len(table)
    return log


def _figures(
    folder: Path, rows: Sequence[SummaryRow], tags: Mapping[str, str]
) -> dict[str, list[str]]:
    """Per scenario: the panels the workers drew, and the comparison across solvers.

    ``tags``: per scenario, what its file names add (:func:`~._reproduce_run.file_tag`).
    """
    from rr_toolkit.viz.comparison_figure import plot_comparison

    figures: dict[str, list[str]] = {}
    for scenario in dict.fromkeys(r.scenario for r in rows):
        ran = [r for r in rows if r.scenario == scenario and r.status != "error"]
        if not ran:
            continue
        shown = panel_solvers([r.solver for r in rows if r.scenario == scenario])
        tag = tags.get(scenario, "")
        stems = [run_stem(scenario, tag, r.solver) for r in ran if r.solver in shown]
        panels = [f"figures/{s}.png" for s in stems if (folder / "figures" / f"{s}.png").exists()]
        logs = {r.solver: read_run(folder / r.csv) for r in ran if (folder / r.csv).is_file()}
        path = folder / "figures" / f"{scenario}{tag}-comparison.png"
        plot_comparison(logs, path, f"{scenario}: every solver")
        figures[scenario] = [*panels, str(path.relative_to(folder))]
    return figures


def first_call_times(folder: Path, rows: Sequence[SummaryRow]) -> dict[tuple[str, str], float]:
    """``(solver, scenario)`` -> the first cycle's controller step time [µs] (runs/*.csv).

    The first call holds imports and set-up (up to a second): reported apart from the median.
    """
    times = {}
    for row in rows:
        path = folder / row.csv
        if row.status == "error" or not row.csv or not path.is_file():
            continue
        with path.open(newline="") as handle:
            first = next(csv.DictReader(handle), None)
        if first is not None and first.get("step_time_us"):
            times[(row.solver, _label(row))] = float(first["step_time_us"])
    return times


def _label(row: SummaryRow) -> str:
    return row.scenario if row.plant == "kinematic" else f"{row.scenario}-{row.plant}"


def write_outputs(
    results: Path,
    table: list[dict[str, str]],
    order: Sequence[str],
    figures: bool,
    robot: str | None = None,
    tags: Mapping[str, str] | None = None,
    applied_to: Mapping[str, str] | None = None,
) -> Path:
    """claims.csv, the comparison figures and report.md from summary.csv's rows.

    ``robot``: the label of the robot and task ``--robot`` chose (the report's title says it).
    ``tags``: per scenario, what its file names add for ``--robot``/``--task``.
    ``applied_to``: per scenario off the chapter's arm and task, that arm's label: its claims
    are the chapter's (JACO2) thresholds applied to it (:func:`~._reproduce_claims.claim_rows`).
    """
    applied_to = applied_to or {}
    folder = results.parent
    rank = {key: i for i, key in enumerate(order)}
    rows = sorted(
        (row_from_csv(SummaryRow, r) for r in table), key=lambda r: rank.get(r.run_key, -1)
    )
    claims = [c for row in rows for c in claim_rows(row, applied_to.get(row.scenario))]
    write_rows(folder / "claims.csv", claims, ClaimRow)
    shown = _figures(folder, rows, tags or {}) if figures else {}
    firsts = first_call_times(folder, rows)
    arms = ", ".join(dict.fromkeys(applied_to.values())) or None
    report = write_reproduction_report(
        folder / "report.md", rows, claims, shown, firsts, robot=robot or arms, applied_to=arms
    )
    if importlib.util.find_spec("markdown") is not None:  # the viz extra
        from rr_toolkit.viz.html_report import write_html_report

        write_html_report(report)
    return report


#: Every file and folder the study writes in --out besides summary.csv (checked before it runs).
OUTPUTS = ("claims.csv", "report.md", "report.html", "runs/", "figures/")
