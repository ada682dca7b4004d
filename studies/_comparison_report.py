"""The report of ``studies/solver_comparison.py``: the ranking per tier, the answer, the figure.

Read from the CSV rows only: :func:`ranking` ranks per tier each solver in its fastest mode
that succeeds on every feasible QP, :func:`answer` says which solver to use, and
:func:`write_summary` / :func:`write_figure` write ``solver_comparison.md`` / ``.png``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from rr_toolkit.studies._comparison_configs import TIERS

from rr_toolkit.viz.report_tables import Column, quantity, readable, study_report, table
from rr_toolkit.viz.reporting import markdown_table, to_float, write_text_atomic


@dataclass
class RankRow:
    """One line of a tier's ranking in the Markdown summary (the label's fastest mode)."""

    rank: int
    label: str
    mode: str
    run_at: str
    shgeom_time_us: float
    median_solve_time_us: float
    p95_solve_time_us: float
    max_dist_to_exact_rad_s: float
    median_iterations: float
    cold_shgeom_time_us: float
    modes_succeeding: str


def ranking(rows: Sequence[dict[str, str]], tier: str) -> tuple[list[RankRow], list[str]]:
    """Per label, its fastest mode succeeding on every feasible QP at ``tier``, ranked by time.

    Rows run at ``tier`` or at defaults are candidates.  A label is ranked by the fastest of
    its modes (by ``shgeom_time_us``) with success rate 1: the mode a control loop would run
    it in; the line also gives the cold time and every mode that succeeded.  Returns the
    ranking and one line per candidate row that did not succeed.
    """
    key = f"success_rate_{tier}"
    candidates = [r for r in rows if r["status"] == "ok" and r["tier"] in (tier, "default")]
    passed = [r for r in candidates if to_float(r[key]) >= 1.0]
    best: dict[str, dict[str, str]] = {}
    for r in sorted(passed, key=lambda r: to_float(r["shgeom_time_us"])):
        best.setdefault(r["label"], r)
    cold = {r["label"]: to_float(r["shgeom_time_us"]) for r in candidates if r["mode"] == "cold"}
    out = [
        RankRow(
            i + 1,
            r["label"],
            r["mode"],
            r["tier"],
            to_float(r["shgeom_time_us"]),
            to_float(r["median_solve_time_us"]),
            to_float(r["p95_solve_time_us"]),
            to_float(r["max_dist_to_exact_rad_s"]),
            to_float(r["median_iterations"]),
            cold.get(r["label"], math.nan),
            ",".join(p["mode"] for p in passed if p["label"] == r["label"]),
        )
        for i, r in enumerate(best.values())
    ]
    failed = [
        f"{r['label']} ({r['tier']}, {r['mode']}): {100 * to_float(r[key]):.1f} %"
        for r in candidates
        if not to_float(r[key]) >= 1.0
    ]
    return out, failed


#: The tier the answer and the main table rank at (a control loop's accuracy: 1e-6).
ANSWER_TIER = "mid"
#: The main table's columns (units chosen per column).
RANK_COLUMNS = (
    Column("mode", lambda r: r.mode),
    Column("time per QP, shifted geometric mean", lambda r: 1e-6 * r.shgeom_time_us, "s"),
    Column("median", lambda r: 1e-6 * r.median_solve_time_us, "s"),
    Column("95th percentile", lambda r: 1e-6 * r.p95_solve_time_us, "s"),
    Column("cold (a fresh object per QP)", lambda r: 1e-6 * r.cold_shgeom_time_us, "s"),
    Column("largest ‖u − u*‖∞", lambda r: r.max_dist_to_exact_rad_s, unit="rad/s"),
)


def answer(rows: Sequence[dict[str, str]]) -> list[str]:
    """What the comparison found: the fastest solver succeeding at each tier, the recommendation."""
    fastest = {tier: ranking(rows, tier)[0] for tier in TIERS}
    tolerance = readable(TIERS[ANSWER_TIER], 1)
    lines: list[str] = []
    ranked = fastest[ANSWER_TIER]
    if ranked:
        best = ranked[0]
        text = (
            f"**Recommendation: {best.label} ({best.mode} mode)** for a control loop that needs "
            f"{tolerance}: it solves every feasible recorded QP to that tolerance in "
            f"{quantity(1e-6 * best.shgeom_time_us, 's')} (shifted geometric mean; "
            f"{quantity(1e-6 * best.median_solve_time_us, 's')} median), "
            f"{len(ranked)} solvers succeed there"
        )
        if len(ranked) > 1:
            second = ranked[1]
            text += (
                f"; next: {second.label} ({second.mode}, "
                f"{quantity(1e-6 * second.shgeom_time_us, 's')})"
            )
        lines.append(text + ".")
    else:
        lines.append(f"**No solver succeeded on every feasible QP at {tolerance}.**")
    others = [
        f"at {readable(tol, 1)}, {top[0].label} ({quantity(1e-6 * top[0].shgeom_time_us, 's')})"
        if top
        else f"at {readable(tol, 1)}, none succeeds"
        for (tier, tol), top in zip(TIERS.items(), fastest.values(), strict=True)
        if tier != ANSWER_TIER
    ]
    lines += ["", "Fastest at the other tiers: " + "; ".join(others) + "."]
    lines += [
        "",
        "The table ranks every solver that succeeds at "
        f"{tolerance}, each in its fastest mode (`hot` = one backend object reused, "
        "`warm` = reused and warm-started, `cold` = a fresh object per QP).",
    ]
    return lines


def write_summary(
    path: Path, rows: Sequence[dict[str, str]], header: Sequence[str], robot: str | None = None
) -> Path:
    """The Markdown summary: the answer and the ranking at 1e-6, then the details.

    Details: per-tier rankings, the RNN's track use, failed configurations, settings.
    ``robot``: the robot and task ``--robot`` chose, named in the title (``None``: the
    study's own, the JACO2 and the Panda).
    """
    ranked, _ = ranking(rows, ANSWER_TIER)
    first = Column("rank: solver", lambda r: f"{r.rank}. {r.label}")
    main = table(ranked, RANK_COLUMNS, first) if ranked else ""
    lines = [*header, ""]
    for tier, tol in TIERS.items():
        ranked, failed = ranking(rows, tier)
        lines += [
            f"### Tier {tier} ({tol:g}): success rate 1, ranked by shifted geometric mean time",
            "",
            "Each solver in its fastest mode that succeeds (`mode`: `hot` = one backend object "
            "reused, no starting point; `warm` = reused and warm-started; `cold` = a fresh "
            "object per QP); `cold_shgeom_time_us` is its cold time for comparison.",
            "",
            markdown_table(ranked, [f.name for f in dataclasses.fields(RankRow)])
            if ranked
            else "No solver succeeded on every feasible QP.",
            "",
        ]
        if failed:
            lines += ["Success rate below 1 at this tier: " + "; ".join(failed) + ".", ""]
    track = [r for r in rows if r["use"] == "track" and r["status"] == "ok"]
    if track:
        r = track[0]
        lines += [
            "### The RNN in track use (the chapter's controller)",
            "",
            f"Per control period: median {to_float(r['median_solve_time_us']):.1f} µs, p95 "
            f"{to_float(r['p95_solve_time_us']):.1f} µs; lag behind u*: median "
            f"{to_float(r['median_dist_to_exact_rad_s']):.2e} rad/s, max "
            f"{to_float(r['max_dist_to_exact_rad_s']):.2e} rad/s (state carried through each "
            f"run, {r['periods_per_solve']} periods integrated per recorded QP).",
            "",
        ]
    errors = [r for r in rows if r["status"] == "error"]
    if errors:
        lines += ["### Failed configurations", ""]
        lines += [f"- {r['run_key']}: {r['message']}" for r in errors]
        lines.append("")
    lines += ["### Settings", "", "| run_key | settings |", "|---|---|"]
    lines += [f"| {r['run_key']} | {r['settings']} |" for r in rows]
    figure = path.with_suffix(".png").name if any(r["status"] == "ok" for r in rows) else None
    title = "Which solver should my control loop use?"
    if robot is not None:
        title += f" On {robot}"
    page = study_report(title, answer(rows), main, lines, figure)
    return write_text_atomic(path, "\n".join(page) + "\n")


def write_figure(path: Path, rows: Sequence[dict[str, str]]) -> Path | None:
    """Solve time against accuracy and success rate, one colour and marker per solver.

    :func:`rr_toolkit.viz.solver_figure.plot_solver_comparison` of the modes a control loop runs
    (``hot`` unfilled, ``warm`` filled; ``cold`` only for a solver with no other mode);
    ``None`` when no configuration ran.
    """
    from rr_toolkit.viz.solver_figure import plot_solver_comparison

    if not any(r["status"] == "ok" for r in rows):
        return None
    looped = {r["label"] for r in rows if r["status"] == "ok" and r["mode"] != "cold"}
    shown = [
        {**r, "warm_start": str(r["mode"] == "warm")}
        for r in rows
        if r["mode"] != "cold" or r["label"] not in looped
    ]
    plot_solver_comparison(shown, path)
    return path
