"""``report.md`` of ``studies/reproduce_chapter.py``: set-up, tables, explained disagreements.

Everything here is read from the study's rows (:class:`~reproduce_chapter.SummaryRow`, one per
scenario × solver, and :class:`~reproduce_chapter.ClaimRow`): the set-up paragraph from the
settings each run recorded, the explanation of a disagreeing claim from the measurements of
that run, chosen by the claim's ``claim_id`` (never by the wording of the claim).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from rr_toolkit.studies._reproduce_claims import PASSING

from rr_toolkit.viz.report_tables import (
    Column,
    group_identical,
    matrix,
    readable,
    table,
)
from rr_toolkit.viz.reporting import write_text_atomic

__all__ = [
    "EXPLANATIONS",
    "answer_section",
    "explain",
    "setup_paragraph",
    "write_reproduction_report",
]

#: The chapter's convergence time [s] (below it, a disagreement is converging sooner).
CHAPTER_CONVERGENCE_S = 0.5

#: The results table, per scenario: what a run measured (its timing is in the ranking).
RESULT_COLUMNS = (
    Column("status", lambda r: r.status),
    Column("converged after", lambda r: r.convergence_time_s, "s"),
    Column("RMS error, last half", lambda r: r.error_rms_last_half_m, "m"),
    Column("peak error x", lambda r: r.peak_e_x_m, "m"),
    Column("peak error y", lambda r: r.peak_e_y_m, "m"),
    Column("peak error z", lambda r: r.peak_e_z_m, "m"),
    Column("largest |u|", lambda r: r.max_abs_u_rad_s, unit="rad/s"),
    Column("largest excess over Ω", lambda r: r.max_box_violation_rad_s, unit="rad/s"),
    Column("fallback", lambda r: r.fallback_count, unit="cycles"),
    Column("largest ‖u − u*‖∞", lambda r: r.max_dist_to_exact_rad_s, unit="rad/s"),
)
#: The values two runs of one scenario must share to be one row ("identical to 1e-9").
IDENTITY = (
    "status",
    "convergence_time_s",
    "error_rms_last_half_m",
    "error_max_last_half_m",
    "peak_e_x_m",
    "peak_e_y_m",
    "peak_e_z_m",
    "max_abs_u_rad_s",
    "max_box_violation_rad_s",
    "fallback_count",
)
#: Where the full solver comparison may have been run, relative to the report's folder.
SOLVER_COMPARISON = ("solver_comparison.md", "../solver_comparison/solver_comparison.md")


def _one(values: Sequence[Any], show: Callable[[Any], str] = str) -> str:
    """The value the runs share, or every distinct value when they differ."""
    distinct = list(dict.fromkeys(v for v in values if not (isinstance(v, float) and v != v)))
    if not distinct:
        return "(not recorded: every run failed)"
    if len(distinct) == 1:
        return show(distinct[0])
    return "differs between runs: " + ", ".join(show(v) for v in distinct)


def _setting(settings: str, key: str) -> str:
    """``value`` of ``key=value`` in a solver's ``k=v;k=v`` settings label ("" if absent)."""
    found = dict(item.split("=", 1) for item in settings.split(";") if "=" in item)
    return found.get(key, "")


def setup_paragraph(rows: Sequence[Any]) -> str:
    """The set-up as these runs recorded it (one value each, or the values that differ)."""
    ran = [r for r in rows if r.status != "error"] or list(rows)
    rnn = [r for r in ran if r.solver == "rnn" and r.settings]
    integrator = (
        _one(
            [
                f"{_setting(r.settings, 'integrator')}, step "
                f"{1e3 * float(_setting(r.settings, 'step_s') or 'nan'):g} ms per "
                f"{1e3 * r.dt_s:g} ms period"
                for r in rnn
            ]
        )
        if rnn
        else "(no RNN run)"
    )
    noise = _one([r.noise_std_m for r in ran], lambda v: "none" if v == 0 else f"σ = {v:g} m")
    return (
        "Every number below was measured by this run; the chapter's values are quoted for "
        "comparison, never used. Set-up, as the runs recorded it: "
        f"duration {_one([r.duration_s for r in ran], lambda v: f'{v:g} s')}; "
        f"control period {_one([r.dt_s for r in ran], lambda v: f'{1e3 * v:g} ms')}; "
        f"solvers {', '.join(dict.fromkeys(r.solver for r in rows))}; "
        f"ε = {_one([r.epsilon_s for r in ran], lambda v: f'{v:g} s')}; "
        f"k = {_one([r.k for r in ran], lambda v: f'{v:g}')}; "
        f"Γ = {_one([r.gamma for r in ran])}; "
        f"seed {_one([r.seed for r in ran])}; "
        f"RNN integrator {integrator}; measurement noise {noise}; "
        f"θ(0) = {_one([r.theta0_rad for r in ran], lambda v: f'[{v}] rad')}; "
        f"â(0) = {_one([r.a_hat0 for r in ran])}; "
        f"Ω = ±{_one([r.speed_limit_rad_s for r in ran], lambda v: f'{v:g}')} rad/s; "
        f"plant = {_one([_plant_words(r.robot, r.plant) for r in ran])}. Discrete solvers run at "
        "their backends' default settings (the `settings` column of summary.csv). Per-run CSVs "
        f"in runs/ hold every {_one([r.csv_every for r in ran])}th cycle; every number here "
        "comes from all cycles."
    )


def _plant_words(robot: str, plant: str) -> str:
    """What the plant of a run is, in words, for the set-up paragraph."""
    if plant == "kinematic":
        return f"the true {robot} kinematics (θ ← θ + u·dt)"
    engine = "MuJoCo" if plant == "mujoco" else "Pinocchio"
    return f"the true {robot} dynamics ({engine}) under the computed-torque joint servo"


# ------------------------------------------------------------------------- explanations
def _explain_convergence(row: Any, rnn: bool) -> str:
    """Slow convergence: the loop's own time scale, the fallback, the RNN's slow mode, â."""
    e0, k = row.e0_m, row.k
    t_k = math.log(max(e0, 1e-3) / 1e-3) / k
    floor = row.model_mismatch_m_s / k
    if row.convergence_time_s < CHAPTER_CONVERGENCE_S:
        return (
            f"it converged in {row.convergence_time_s:.3g} s, sooner than the chapter's 0.5 s: "
            f"from ‖e(0)‖ = {e0:.3f} m a pure exponential ė = −k e needs "
            f"ln(‖e(0)‖/1 mm)/k = {t_k:.2f} s with k = {k:g}, and u on the speed bounds "
            "closes the distance faster than that."
        )
    parts = [
        f"from ‖e(0)‖ = {e0:.3f} m a pure exponential ė = −k e would need ln(‖e(0)‖/1 mm)/k = "
        f"{t_k:.2f} s to reach 1 mm with k = {k:g} (a solver that is exact each period gets "
        "there sooner only while u rides the speed bounds)"
    ]
    if row.fallback_count:
        parts.append(
            f"the first {row.fallback_count * row.dt_s:.2f} s ({row.fallback_count} cycles) b₀ "
            "was out of reach inside Ω and the fallback policy ran, with u on the bounds"
        )
    if rnn:
        eps = row.epsilon_s
        parts.append(
            f"the RNN's slowest mode has time constant ε/σ_min(Ĵ)² (the root −σ² of "
            f"s² + s + σ² = 0, in units of 1/ε): σ_min(Ĵ) = {row.sigma_min_0:.1e} at θ(0) and "
            f"{row.sigma_min_median_2s:.1e} (median) over the first 2 s, i.e. "
            f"{eps / row.sigma_min_0**2:.0f} s and {eps / row.sigma_min_median_2s**2:.2f} s "
            f"with ε = {eps:g} s, so the network lags the QP optimum by far more than the "
            "position loop's 1/k"
        )
    if _floor_holds(row):
        parts.append(
            f"over the last half ‖ẋ − Ĵu‖ ≈ {row.model_mismatch_m_s:.1e} m/s remains (the "
            f"estimate's error, which Γ = {row.gamma} removes slowly), holding the error near "
            f"‖ẋ − Ĵu‖/k = {floor:.1e} m while it lasts: not a floor, the error keeps falling "
            "(studies/circle_convergence.py measures it over 120 s)"
        )
    return "; ".join(parts) + "."


#: The model-error term explains a remaining error only where the error is at least this [m]
#: (a micrometre: far above round-off, e.g. JMPI's 3e-15 m on regulation) ...
FLOOR_MIN_ERROR_M = 1e-6
#: ... and the term ‖ẋ − Ĵu‖/k is at least this fraction of the RMS error of the last half.
FLOOR_MIN_SHARE = 0.1


def _floor_holds(row: Any) -> bool:
    """Whether ‖ẋ − Ĵu‖/k accounts for the error of the last half (so saying so is true)."""
    error, floor = row.error_rms_last_half_m, row.model_mismatch_m_s / row.k
    return bool(error >= FLOOR_MIN_ERROR_M and floor >= FLOOR_MIN_SHARE * error)


#: A jump of ẋ_d below this [m/s] is no corner (the run ended before the first one).
NO_CORNER_M_S = 1e-9


def _explain_corners(row: Any, rnn: bool) -> str:
    """Corner peaks: the jump of ẋ_d against the model-error term (and the RNN's lag)."""
    dv = row.max_xd_jump_m_s
    floor = row.model_mismatch_m_s / row.k
    if math.isnan(row.peak_e_x_m):
        return "the run ended before the transient did (t = 1 s): no peak was measured."
    if not dv >= NO_CORNER_M_S:
        return (
            f"the run ended at {row.duration_s:g} s, before the first corner, so the peaks are "
            f"the tail of the transient and the model-error term ‖ẋ − Ĵu‖/k = {floor:.1e} m, "
            "not corner spikes."
        )
    text = (
        f"ẋ_d jumps by up to Δv = {dv:.3f} m/s at the corners; a solver exact each period "
        f"adds only about dt·Δv = {row.dt_s * dv:.1e} m there, while the model-error term "
        f"‖ẋ − Ĵu‖/k is {floor:.1e} m"
    )
    if floor >= row.dt_s * dv:
        text += (
            f": the peaks measure the estimate's error (and how fast Γ = {row.gamma} removes "
            "it) more than the corners"
        )
    else:
        text += ": the corners' own jump, not the estimate's error, sets the peaks"
    if rnn:
        text += (
            f"; the RNN adds its own lag, ε·Δv = {row.epsilon_s * dv:.1e} m at best and far "
            f"more where σ_min(Ĵ) is small (slowest mode ε/σ² ≈ "
            f"{row.epsilon_s / row.sigma_min_median_2s**2:.2f} s over the first 2 s)"
        )
    return text + "."


def _explain_omega(row: Any, rnn: bool) -> str:
    """Why u leaves Ω: the solver's tolerance, measured against the exact solver."""
    return (
        f"the solver returns u only to its own tolerance (max ‖u − u*‖∞ = "
        f"{row.max_dist_to_exact_rad_s:.1e} rad/s against the exact solver), so components at "
        f"a bound overshoot it by up to that much ({row.time_outside_omega_s:.3f} s outside Ω "
        "in all); its tolerance setting, not the method, decides this."
    )


def _explain_saturation(row: Any, rnn: bool) -> str:
    """Why u stays below its bound at the start: the peak, ‖e(0)‖, the fallback cycles."""
    task_speed_m_s = row.k * row.e0_m
    return (
        f"max |u| over the first 0.2 s was {row.early_max_abs_u_rad_s:.3f} rad/s against the "
        f"bound {row.speed_limit_rad_s:g} rad/s, with ‖e(0)‖ = {row.e0_m:.3f} m (task velocity "
        f"k‖e(0)‖ = {task_speed_m_s:.2f} m/s) and {row.fallback_count} fallback cycles."
    )


#: Per claim id (``ClaimRow.claim_id``), the explanation of a disagreement from the run's row.
EXPLANATIONS: dict[str, Callable[[Any, bool], str]] = {
    "convergence": _explain_convergence,
    "corner_peaks": _explain_corners,
    "inside_omega": _explain_omega,
    "saturation": _explain_saturation,
}


def explain(claim: Any, row: Any) -> str:
    """What the run's measurements show about a disagreeing claim (by its ``claim_id``)."""
    if row.status == "error":
        return f"the run failed ({row.message})."
    return EXPLANATIONS[claim.claim_id](row, row.solver == "rnn")


def _disagreements(
    claims: Sequence[Any], rows: Sequence[Any], applied_to: str | None = None
) -> list[str]:
    """One paragraph per disagreeing claim: the RNN apart, the discrete solvers together.

    ``applied_to``: the arm the chapter's (JACO2) thresholds were applied to, if not its own.
    """
    by_key = {(r.scenario, r.solver): r for r in rows}
    groups: dict[tuple[str, str], list[Any]] = {}
    for claim in claims:
        if claim.verdict not in PASSING:
            groups.setdefault((claim.claim_id, claim.scenario), []).append(claim)
    if not groups:
        if applied_to is not None:
            return ["Nowhere: every solver meets every threshold of the chapter's."]
        return ["Nowhere: every claim agrees for every solver."]
    source = "chapter" if applied_to is None else "the chapter, on the JACO2"
    lines: list[str] = []
    for items in groups.values():
        lines += [f"**{items[0].claim}** ({source}: {items[0].chapter_value})", ""]
        others = [c for c in items if c.solver != "rnn"]
        if others:
            rep = next((c for c in others if c.solver == "exact"), others[0])
            values: dict[str, list[str]] = {}
            for c in others:
                value = claim_value(c, by_key[(c.scenario, c.solver)])
                values.setdefault(value, []).append(c.solver)
            measured = "; ".join(f"{', '.join(names)}: {v}" for v, names in values.items())
            why = explain(rep, by_key[(rep.scenario, rep.solver)])
            lines.append(
                f"- {len(others)} discrete solver(s) measured {measured}. Why (from the "
                f"{rep.solver} run): {why}"
            )
        for c in items:
            if c.solver == "rnn":
                why = explain(c, by_key[(c.scenario, c.solver)])
                value = claim_value(c, by_key[(c.scenario, c.solver)])
                lines.append(f"- rnn measured {value}. Why: {why}")
        lines.append("")
    return lines


# ------------------------------------------------------------------------- the answer
def _scenario_label(row: Any) -> str:
    return row.scenario if row.plant == "kinematic" else f"{row.scenario} [{row.plant} plant]"


def _mm(values: Sequence[float]) -> str:
    return "[" + ", ".join(readable(1e3 * v) for v in values) + "] mm"


def claim_value(claim: Any, row: Any) -> str:
    """What the run measured for ``claim``, short and in a readable unit (a matrix cell)."""
    if claim.claim_id == "convergence":
        t = row.convergence_time_s
        return "never < 1 mm" if math.isnan(t) else f"{readable(t)} s"
    if claim.claim_id == "corner_peaks":
        peaks = (row.peak_e_x_m, row.peak_e_y_m, row.peak_e_z_m)
        if all(math.isnan(p) for p in peaks):
            return "none measured (run ends before the transient does)"
        return _mm(peaks)
    if claim.claim_id == "inside_omega":
        excess = row.max_box_violation_rad_s
        return "0" if excess == 0 else f"{readable(excess)} rad/s out"
    if claim.claim_id == "saturation":
        return f"{readable(row.early_max_abs_u_rad_s)} rad/s"
    return str(claim.measured_value)


def _controller_groups(rows: Sequence[Any]) -> list[list[str]]:
    """Controllers whose runs agree to 1e-9 in every scenario (one column, one row of them)."""
    solvers = list(dict.fromkeys(r.solver for r in rows))
    by_key = {(r.scenario, r.plant, r.solver): r for r in rows}
    keys = list(dict.fromkeys((r.scenario, r.plant) for r in rows))

    def values(solver: str) -> list[Any]:
        found = [by_key.get((*key, solver)) for key in keys]
        return [getattr(r, f) if r else "missing" for r in found for f in IDENTITY]

    return group_identical(solvers, values)


def _matrix(
    claims: Sequence[Any],
    rows: Sequence[Any],
    groups: Sequence[Sequence[str]],
    applied_to: str | None = None,
) -> str:
    """Claim × controller: ✓ or ✗ and the measured value (controllers agreeing share a column).

    ``applied_to``: the arm the chapter's (JACO2) thresholds were applied to, if not its own.
    """
    by_key = {(r.scenario, r.plant, r.solver): r for r in rows}
    cells = {
        (c.claim, c.solver): (
            c.verdict in PASSING,
            claim_value(c, by_key[(c.scenario, c.plant, c.solver)]),
        )
        for c in claims
    }
    labels = list(dict.fromkeys(c.claim for c in claims))
    corner = "chapter's claim" if applied_to is None else "the chapter's JACO2 threshold"
    return matrix(corner, labels, groups, cells, "– (run failed)")


def _ranking(
    rows: Sequence[Any], claims: Sequence[Any], first_call_us: Mapping[tuple[str, str], float]
) -> list[dict[str, Any]]:
    """Per controller: claims met, worst RMS error, time per cycle; best first.

    Sorted by claims met, then accuracy (errors equal to 1e-9 tie), then median time.
    """
    ranked = []
    for solver in dict.fromkeys(r.solver for r in rows):
        mine = [r for r in rows if r.solver == solver and r.status != "error"]
        met = [c for c in claims if c.solver == solver]
        errors = [r.error_rms_last_half_m for r in mine if not math.isnan(r.error_rms_last_half_m)]
        times = [r.median_step_time_us for r in mine if not math.isnan(r.median_step_time_us)]
        firsts = [v for (s, _), v in first_call_us.items() if s == solver]
        ranked.append(
            {
                "solver": solver,
                "met": sum(c.verdict in PASSING for c in met),
                "claims": len(met),
                "error_m": max(errors) if errors else math.nan,
                "time_s": 1e-6 * float(sorted(times)[len(times) // 2]) if times else math.nan,
                "first_s": 1e-6 * max(firsts) if firsts else math.nan,
            }
        )
    levels = sorted({r["error_m"] for r in ranked if not math.isnan(r["error_m"])})

    def level(error: float) -> int:
        if math.isnan(error):
            return len(levels)
        return next(i for i, v in enumerate(levels) if math.isclose(error, v, rel_tol=1e-9))

    ranked.sort(key=lambda r: (-r["met"], level(r["error_m"]), r["time_s"]))
    return ranked


def _ranking_table(ranked: Sequence[dict[str, Any]], applied_to: str | None = None) -> str:
    met = "claims met" if applied_to is None else "JACO2 thresholds met"
    columns = (
        Column(met, lambda r: f"{r['met']} of {r['claims']}"),
        Column("RMS error, last half, worst scenario", lambda r: r["error_m"], "m"),
        Column("median time per cycle", lambda r: r["time_s"], "s"),
        Column("first call (not in the median)", lambda r: r["first_s"], "s"),
    )
    numbered = [dict(r, rank=i + 1) for i, r in enumerate(ranked)]
    first = Column("rank: controller", lambda r: f"{r['rank']}. {r['solver']}")
    return table(numbered, columns, first)


def _recommendation(ranked: Sequence[dict[str, Any]], applied_to: str | None = None) -> str:
    best = ranked[0]
    claims = "claims" if applied_to is None else "of the chapter's JACO2 thresholds"
    tied = [
        r["solver"]
        for r in ranked[1:]
        if r["met"] == best["met"] and math.isclose(r["error_m"], best["error_m"], rel_tol=1e-9)
    ]
    text = (
        f"**Recommendation: {best['solver']}.** It meets {best['met']} of {best['claims']} "
        f"{claims}, its RMS error over the last half is {readable(1e3 * best['error_m'])} mm in "
        f"its worst scenario, and a cycle takes it {readable(1e6 * best['time_s'])} µs (median)"
    )
    if tied:
        text += f"; {', '.join(tied)} are as accurate (to 1e-9) and slower"
    fastest = min(ranked, key=lambda r: r["time_s"])
    if fastest is not best and not math.isnan(fastest["time_s"]):
        text += (
            f". {fastest['solver']} is faster ({readable(1e6 * fastest['time_s'])} µs) but "
            f"meets {fastest['met']} of {fastest['claims']} with an error of "
            f"{readable(1e3 * fastest['error_m'])} mm"
        )
    return text + "."


def _comparison_link(folder: Path | None) -> str:
    if folder is not None:
        for candidate in SOLVER_COMPARISON:
            if (folder / candidate).is_file():
                return (
                    "Every solver at three tolerances on the recorded QPs, timed alike: the full "
                    f"solver comparison, [{candidate}]({candidate})."
                )
    return (
        "No solver comparison was run into this folder (or a sibling `solver_comparison/`): "
        "`python studies/solver_comparison.py --out DIR` compares every solver on the recorded "
        "QPs at three tolerances."
    )


def answer_section(
    rows: Sequence[Any],
    claims: Sequence[Any],
    folder: Path | None = None,
    first_call_us: Mapping[tuple[str, str], float] | None = None,
    applied_to: str | None = None,
) -> list[str]:
    """The report's opening: what the run found, the claim × controller matrix, the ranking.

    ``first_call_us`` maps ``(solver, scenario)`` to the first cycle's time [µs], reported
    apart from the median (it holds the imports and set-up); ``folder`` is searched for the
    solver comparison (:data:`SOLVER_COMPARISON`) to link to.  ``applied_to``: the arm the
    runs were on when it is not the chapter's (the claims are then the chapter's JACO2
    thresholds applied to it, verdict ``meets``/``misses``).
    """
    ran = [r for r in rows if r.status != "error"]
    groups = _controller_groups(rows)
    ranked = _ranking(rows, claims, first_call_us or {})
    everyone = [
        c
        for c in dict.fromkeys(c.claim for c in claims)
        if all(x.verdict in PASSING for x in claims if x.claim == c)
    ]
    durations = sorted({r.duration_s for r in ran})
    found = [
        f"- {len(rows)} runs ({len(dict.fromkeys(map(_scenario_label, rows)))} scenarios × "
        f"{len(dict.fromkeys(r.solver for r in rows))} controllers, "
        f"{', '.join(f'{d:g}' for d in durations)} s each): {len(ran)} ran, "
        f"{len(rows) - len(ran)} failed.",
        f"- {len(everyone)} of {len(dict.fromkeys(c.claim for c in claims))} claims hold for "
        "every controller; ✗ below marks where a measurement disagrees (explained further down).",
    ]
    if applied_to is not None:
        found[-1] = (
            f"- The chapter's claims are about the JACO2: here its thresholds are applied to "
            f"{applied_to}, not claims the chapter made about it. {len(everyone)} of "
            f"{len(dict.fromkeys(c.claim for c in claims))} are met by every controller; ✗ "
            "below marks where one is missed (explained further down)."
        )
    merged = [g for g in groups if len(g) > 1]
    if merged:
        found.append(
            "- Identical results (to 1e-9) in every scenario: "
            + "; ".join(", ".join(g) for g in merged)
            + " (one column and one row each)."
        )
    return [
        "## The answer",
        "",
        _recommendation(ranked, applied_to)
        if ranked and not math.isnan(ranked[0]["time_s"])
        else "",
        "",
        *found,
        f"- {_comparison_link(folder)}",
        "",
        _matrix(claims, rows, groups, applied_to)
        if claims
        else "No claim was measured (every run failed).",
        "",
        _ranking_table(ranked, applied_to) if ranked else "",
        "",
    ]


def _results_tables(rows: Sequence[Any]) -> list[str]:
    """Per scenario, one row per group of controllers with identical results."""
    lines: list[str] = []
    for label in dict.fromkeys(map(_scenario_label, rows)):
        mine = [r for r in rows if _scenario_label(r) == label]
        groups = group_identical(mine, lambda r: [getattr(r, f) for f in IDENTITY])
        first = Column("controllers", lambda r: r.solver)
        lines += [f"### {label}", "", table(mine, RESULT_COLUMNS, first, groups), ""]
    return lines


def _claim_sections(
    claims: Sequence[Any], rows: Sequence[Any], applied_to: str | None
) -> list[str]:
    """The claims' rules and where a measurement disagrees (or misses a JACO2 threshold)."""
    rules = {c.claim_id: c.rule for c in claims}
    chapter = applied_to is None
    head = "the rules" if chapter else f"the chapter's JACO2 thresholds applied to {applied_to}"
    where = "the measurement disagrees with the chapter"
    if not chapter:
        where = f"{applied_to} misses the chapter's JACO2 thresholds"
    value = "the chapter's value" if chapter else "the chapter's value on the JACO2"
    return [
        f"## Claims: {head}",
        "",
        f"Per claim and controller, with {value} and the measured one: claims.csv.",
        "",
        *[f"- *{k}*: {rule}." for k, rule in sorted(rules.items())],
        "",
        f"## Where {where}",
        "",
        *_disagreements(claims, rows, applied_to),
    ]


def write_reproduction_report(
    path: Path,
    rows: Sequence[Any],
    claims: Sequence[Any],
    figures: Mapping[str, Sequence[str]],
    first_call_us: Mapping[tuple[str, str], float] | None = None,
    robot: str | None = None,
    applied_to: str | None = None,
) -> Path:
    """``report.md``: the answer first, then set-up, results, explained disagreements, figures.

    ``robot``: the robot and task ``--robot`` chose (``ur5_robot (tool0), position task``),
    named in the title; ``None``: the chapter's own (the JACO2).  ``applied_to``: the arm the
    runs were on when it is not the chapter's: the claims are the chapter's JACO2 thresholds
    applied to it, and the report says so wherever it names them.
    """
    scenarios = ", ".join(dict.fromkeys(r.scenario for r in rows))
    title = (
        "rr-toolkit: the chapter's Sect. 2.4 reproduced"
        if robot is None
        else f"rr-toolkit: the chapter's scenarios ({scenarios}) on {robot}"
    )
    lines = [
        f"# {title}",
        "",
        *answer_section(rows, claims, Path(path).parent, first_call_us, applied_to),
        "## Set-up",
        "",
        setup_paragraph(rows),
        "",
        "## Results per scenario",
        "",
        "Controllers with identical results (to 1e-9) share a row; their time per cycle "
        "differs, and is in the ranking above. Every value in summary.csv, at full precision.",
        "",
        *_results_tables(rows),
        *_claim_sections(claims, rows, applied_to),
    ]
    failed = [r for r in rows if r.status == "error"]
    if failed:
        lines += ["", "## Failed runs", ""]
        lines += [f"- {r.scenario} × {r.solver}: {r.message}" for r in failed]
    lines += ["", "## Figures", ""]
    for scenario, paths in figures.items():
        lines += [f"### {scenario}", "", *[f"![{scenario}]({p})" for p in paths], ""]
    return write_text_atomic(path, "\n".join(lines) + "\n")
