"""What ``studies/adaptation.py``'s rows say: each law against no adaptation, what is identifiable.

Read from the CSV rows only: a run's score (:func:`_score`: error RMS over its last window, or
the regulation's 1 mm convergence time) divided by the same run's with ``off``
(:func:`_ratio_to_off`); per law its ranking (:func:`law_ranking`), the answer and
recommendation (:func:`answer`), the answers per task (:func:`verdict`), the rank of ∫YᵀY dt
per robot (:func:`identifiability`) and the tables of medians (:data:`TABLES`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from types import SimpleNamespace

from rr_toolkit import runner
from rr_toolkit.model.registry import load_robot, load_robot_spec, robot_label
from rr_toolkit.model.robot import Robot
from rr_toolkit.viz.report_tables import Column, readable
from rr_toolkit.viz.reporting import nan_median, to_float


def _plant_label(row: dict[str, str]) -> str:
    return "chapter" if row["case"] == "chapter" else f"σ={to_float(row['sigma_m']) * 1e3:g} mm"


def group_rows(
    rows: Sequence[dict[str, str]], *fields: str
) -> dict[tuple[str, ...], list[dict[str, str]]]:
    """The rows that ran, grouped by ``fields`` (``plant``: chapter or σ in mm), in order."""
    out: dict[tuple[str, ...], list[dict[str, str]]] = {}
    for row in rows:
        if row["status"] == "error":
            continue
        key = tuple(_plant_label(row) if f == "plant" else row[f] for f in fields)
        out.setdefault(key, []).append(row)
    return out


def law_table(
    rows: Sequence[dict[str, str]], column: str, scale: float = 1e3
) -> list[SimpleNamespace]:
    """Median of ``column`` (× ``scale``) per robot × task × plant × â(0), a column per law."""
    laws = list(dict.fromkeys(r["law"] for r in rows))
    table = []
    for (robot, name, plant, a_hat0), members in group_rows(
        rows, "robot", "scenario", "plant", "a_hat0"
    ).items():
        values = {
            law: nan_median(scale * to_float(r[column]) for r in members if r["law"] == law)
            for law in laws
        }
        runs = len(members) // len(laws)
        table.append(
            SimpleNamespace(robot=robot, task=name, plant=plant, a_hat0=a_hat0, runs=runs, **values)
        )
    return table


def _run_identity(r: dict[str, str]) -> tuple[str, ...]:
    """Everything of a run but its law."""
    keys = ("robot", "scenario", "case", "sigma_m", "seed", "a_hat0", "solver")
    return tuple(r[k] for k in keys)


def _score(r: dict[str, str]) -> float:
    """What a run is judged by: the error RMS over its last window [m], or its time to 1 mm [s].

    The regulation's error reaches rounding level within a second whatever the law, so window
    RMS ratios there are noise: it is judged by its 1 mm convergence time.
    """
    if r["scenario"] == "regulation":
        return to_float(r["convergence_time_s"])
    return to_float(r["error_rms_last_window_m"])


def _ratio_to_off(rows: Sequence[dict[str, str]]) -> dict[str, list[float]]:
    """Per law: :func:`_score` of each run divided by that of the same run with ``off``."""
    ok = [r for r in rows if r["status"] != "error"]
    off = {_run_identity(r): _score(r) for r in ok if r["law"] == "off"}
    ratios: dict[str, list[float]] = {}
    for r in ok:
        base = off.get(_run_identity(r), math.nan)
        if base > 0:
            ratios.setdefault(r["law"], []).append(_score(r) / base)
    return ratios


def verdict(rows: Sequence[dict[str, str]]) -> list[str]:
    """The answers, computed: (2.9) against off per task, and the law to use."""
    lines = [
        "### Answers per law and task",
        "",
        "Each run is scored by its error RMS over the last window (circle, square) or its 1 mm "
        "convergence time (regulation), and divided by the score of the same plant, task and "
        "â(0) without adaptation (`off`): < 1 means the law helped.",
        "",
    ]
    start = [r for r in rows if r["a_hat0"] == "a0"]
    ratios = _ratio_to_off(start)
    chapter = ratios.get("chapter", [])
    if chapter:
        lines.append(
            f"- **Does (2.9) help?** With â(0) = a⁰, the chapter's law beats no adaptation in "
            f"{sum(v < 1 for v in chapter)} of {len(chapter)} runs; median ratio "
            f"{nan_median(chapter):.3g}. Per robot and task (median ratio, runs better):"
        )
    for (robot, name), members in group_rows(start, "robot", "scenario").items():
        per_task = _ratio_to_off(members).get("chapter", [])
        if per_task:
            lines.append(
                f"  - {robot} {name}: {nan_median(per_task):.3g}, "
                f"{sum(v < 1 for v in per_task)} of {len(per_task)}"
            )
    ranking = sorted(
        ((law, nan_median(v), sum(x < 1 for x in v), len(v)) for law, v in ratios.items()),
        key=lambda item: item[1],
    )
    lines += ["", "- **Which law?** Median ratio to `off` over every run with â(0) = a⁰:"]
    lines += [f"  - `{law}`: {m:.3g} (better than off in {b} of {n})" for law, m, b, n in ranking]
    for name in dict.fromkeys(r["scenario"] for r in start):
        per = _ratio_to_off([r for r in start if r["scenario"] == name])
        best = min(per.items(), key=lambda item: nan_median(item[1]), default=None)
        if best is not None:
            lines.append(f"  - best on the {name}: `{best[0]}` ({nan_median(best[1]):.3g})")
    truth = _ratio_to_off([r for r in rows if r["a_hat0"] == "a"])
    lines += ["", "- **Started at the truth** (â(0) = a), median ratio to `off` (> 1: it hurts):"]
    lines += [f"  - `{law}`: {nan_median(v):.3g}" for law, v in truth.items()]
    return lines


def _robot(name: str, choice: runner.RobotChoice) -> Robot:
    """The robot a row's ``robot`` names: ``--robot``'s when it is its short name."""
    if choice.spec is not None and name == robot_label(choice.spec):
        return load_robot_spec(choice.spec)
    return load_robot(name)


def identifiability(
    rows: Sequence[dict[str, str]], choice: runner.RobotChoice = runner.OWN_ROBOTS
) -> list[str]:
    """Per robot: rank of ∫YᵀY dt, the parameters never excited, the smallest eigenvalue.

    ``choice``: the ``--robot`` the rows ran on (its rows name it by its short name).
    """
    lines = ["### What is identifiable", ""]
    for (robot,), members in group_rows(rows, "robot").items():
        unexcited = dict.fromkeys(r["unexcited_parameters"] or "(none)" for r in members)
        ranks = sorted({int(to_float(r["excitation_rank"])) for r in members})
        smallest = nan_median(to_float(r["smallest_excited_eigenvalue"]) for r in members)
        lines.append(
            f"- {robot}: rank {'–'.join(str(k) for k in (ranks[0], ranks[-1]))} of "
            f"l = {_robot(robot, choice).l} parameters over the runs; never excited: "
            f"{'; '.join(unexcited)}; median smallest excited eigenvalue {smallest:.3g} 1/s."
        )
    lines += [
        "",
        "The parameter error table below is ‖P(â(T) − a)‖, P onto the excited subspace of that "
        "run; the unexcited directions keep their initial error whatever the law.",
    ]
    return lines


#: The Markdown tables of medians: title, CSV column, scale to the title's unit.
TABLES = (
    ("Error RMS over the last window [mm] (medians over plants)", "error_rms_last_window_m", 1e3),
    (
        "Convergence time: ‖e‖ < 1 mm from then to the end [s] (empty: never)",
        "convergence_time_s",
        1.0,
    ),
    (
        "Parameter error in the excited subspace at the end, ‖P(â(T) − a)‖ [mm]",
        "a_err_excited_final_m",
        1e3,
    ),
    (
        "How long (2.10) was infeasible: end of the last fallback cycle [s]",
        "infeasible_until_s",
        1.0,
    ),
)


@dataclass
class LawRow:
    """One law against no adaptation: the ratios of its scores to ``off`` (:func:`_score`)."""

    law: str
    median_ratio: float
    better: int
    runs: int
    median_ratio_at_truth: float


def law_ranking(rows: Sequence[dict[str, str]]) -> list[LawRow]:
    """Per law, from â(0) = a⁰ and from â(0) = a; best (smallest median ratio) first."""
    start = _ratio_to_off([r for r in rows if r["a_hat0"] == "a0"])
    truth = _ratio_to_off([r for r in rows if r["a_hat0"] == "a"])
    laws = list(dict.fromkeys([*start, *truth]))
    table = [
        LawRow(
            law,
            nan_median(start.get(law, [])),
            sum(v < 1 for v in start.get(law, [])),
            len(start.get(law, [])),
            nan_median(truth.get(law, [])),
        )
        for law in laws
    ]
    return sorted(table, key=lambda r: math.inf if math.isnan(r.median_ratio) else r.median_ratio)


#: The main table's columns: ratios to ``off`` (< 1: the law helped), no unit.
LAW_COLUMNS = (
    Column("median ratio to off, â(0) = a⁰", lambda r: r.median_ratio),
    Column("better than off, â(0) = a⁰", lambda r: f"{r.better} of {r.runs}"),
    Column("median ratio to off, â(0) = a (> 1: it hurts)", lambda r: r.median_ratio_at_truth),
)


def answer(rows: Sequence[dict[str, str]], ranked: Sequence[LawRow]) -> list[str]:
    """What the study found: does (2.9) help, and the law to run."""
    errors = [r for r in rows if r["status"] == "error"]
    lines = [
        f"{len(rows)} runs ({len(errors)} failed), "
        f"{', '.join(sorted({r['duration_s'] for r in rows}))} s each; every run's score (error "
        "RMS over its last window, or the regulation's 1 mm convergence time) divided by that "
        "of the same run without adaptation (`off`): < 1 means the law helped.",
        "",
    ]
    chapter = next((r for r in ranked if r.law == "chapter"), None)
    if chapter is not None and chapter.runs:
        lines += [
            f"The chapter's law (2.9) beats no adaptation in {chapter.better} of {chapter.runs} "
            f"runs from â(0) = a⁰ (median ratio {readable(chapter.median_ratio)}).",
            "",
        ]
    best = next((r for r in ranked if r.law != "off" and r.runs), None)
    if best is None:
        return lines
    if not best.median_ratio < 1:
        return [*lines, "**Recommendation: no adaptation** (no law's median ratio is below 1)."]
    tied = [
        f"`{r.law}`"
        for r in ranked
        if r is not best and math.isclose(r.median_ratio, best.median_ratio, rel_tol=1e-9)
    ]
    lines.append(
        f"**Recommendation: `{best.law}`** (median ratio {readable(best.median_ratio)}, "
        f"better than off in {best.better} of {best.runs} runs; started at the truth: "
        f"{readable(best.median_ratio_at_truth)})"
        + (f"; {', '.join(tied)} as good (to 1e-9)." if tied else ".")
    )
    return lines
