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

from rr_toolkit.reporting import markdown_table, write_text_atomic

__all__ = ["EXPLANATIONS", "explain", "setup_paragraph", "write_reproduction_report"]

SUMMARY_COLUMNS = (
    "scenario",
    "solver",
    "plant",
    "status",
    "convergence_time_s",
    "error_rms_last_half_m",
    "peak_e_x_m",
    "peak_e_y_m",
    "peak_e_z_m",
    "max_abs_u_rad_s",
    "max_box_violation_rad_s",
    "fallback_count",
    "max_dist_to_exact_rad_s",
    "median_step_time_us",
)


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
        f"plant = the true {_one([r.robot for r in ran])} kinematics. Discrete solvers run at "
        "their backends' default settings (the `settings` column of summary.csv). Per-run CSVs "
        f"in runs/ hold every {_one([r.csv_every for r in ran])}th cycle; every number here "
        "comes from all cycles."
    )


# ------------------------------------------------------------------------- explanations
def _explain_convergence(row: Any, rnn: bool) -> str:
    """Slow convergence: the loop's own time scale, the fallback, the RNN's slow mode, â."""
    e0, k = row.e0_m, row.k
    t_k = math.log(max(e0, 1e-3) / 1e-3) / k
    floor = row.model_mismatch_m_s / k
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
    parts.append(
        f"over the last half ‖ẋ − Ĵu‖ ≈ {row.model_mismatch_m_s:.1e} m/s remains (the "
        f"estimate's error, which Γ = {row.gamma} removes slowly), holding the error near "
        f"‖ẋ − Ĵu‖/k = {floor:.1e} m while it lasts: not a floor, the error keeps falling "
        "(studies/circle_convergence.py measures it over 120 s)"
    )
    return "; ".join(parts) + "."


def _explain_corners(row: Any, rnn: bool) -> str:
    """Corner peaks: the jump of ẋ_d against the model-error term (and the RNN's lag)."""
    dv = row.max_xd_jump_m_s
    floor = row.model_mismatch_m_s / row.k
    text = (
        f"ẋ_d jumps by up to Δv = {dv:.3f} m/s at the corners; a solver exact each period "
        f"adds only about dt·Δv = {row.dt_s * dv:.1e} m there, while the model-error term "
        f"‖ẋ − Ĵu‖/k is {floor:.1e} m: the peaks measure the estimate's error (and how fast "
        f"Γ = {row.gamma} removes it) more than the corners"
    )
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


def _disagreements(claims: Sequence[Any], rows: Sequence[Any]) -> list[str]:
    """One paragraph per disagreeing claim: the RNN apart, the discrete solvers together."""
    by_key = {(r.scenario, r.solver): r for r in rows}
    groups: dict[tuple[str, str], list[Any]] = {}
    for claim in claims:
        if claim.verdict != "agrees":
            groups.setdefault((claim.claim_id, claim.scenario), []).append(claim)
    if not groups:
        return ["Nowhere: every claim agrees for every solver."]
    lines: list[str] = []
    for items in groups.values():
        lines += [f"**{items[0].claim}** (chapter: {items[0].chapter_value})", ""]
        others = [c for c in items if c.solver != "rnn"]
        if others:
            rep = next((c for c in others if c.solver == "exact"), others[0])
            measured = "; ".join(f"{c.solver}: {c.measured_value}" for c in others)
            why = explain(rep, by_key[(rep.scenario, rep.solver)])
            lines.append(
                f"- {len(others)} discrete solver(s) measured {measured}. Why (from the "
                f"{rep.solver} run): {why}"
            )
        for c in items:
            if c.solver == "rnn":
                why = explain(c, by_key[(c.scenario, c.solver)])
                lines.append(f"- rnn measured {c.measured_value}. Why: {why}")
        lines.append("")
    return lines


def write_reproduction_report(
    path: Path, rows: Sequence[Any], claims: Sequence[Any], figures: Mapping[str, Sequence[str]]
) -> Path:
    """``report.md``: set-up (from the runs), tables, explained disagreements, figures."""
    rules = {c.claim_id: c.rule for c in claims}
    lines = [
        "# rr-toolkit: the chapter's Sect. 2.4 reproduced",
        "",
        setup_paragraph(rows),
        "",
        "## Summary (one row per scenario × solver)",
        "",
        markdown_table(rows, SUMMARY_COLUMNS),
        "",
        "## Claims",
        "",
        markdown_table(
            claims, ["claim", "solver", "plant", "chapter_value", "measured_value", "verdict"]
        ),
        "",
        "Rules: " + "; ".join(f"*{k}*: {rule}" for k, rule in sorted(rules.items())) + ".",
        "",
        "## Where the measurement disagrees with the chapter",
        "",
        *_disagreements(claims, rows),
    ]
    failed = [r for r in rows if r.status == "error"]
    if failed:
        lines += ["", "## Failed runs", ""]
        lines += [f"- {r.scenario} × {r.solver}: {r.message}" for r in failed]
    lines += ["", "## Figures", ""]
    for scenario, paths in figures.items():
        lines += [f"### {scenario}", "", *[f"![{scenario}]({p})" for p in paths], ""]
    return write_text_atomic(path, "\n".join(lines) + "\n")
