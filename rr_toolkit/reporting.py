"""Writing study output: whole-row CSVs from dataclasses, progress bars, Markdown reports."""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from .simulator import SimulationLog

__all__ = [
    "failed_runs",
    "markdown_table",
    "progress",
    "progress_iter",
    "write_markdown",
    "write_reproduction_report",
    "write_rows",
]

T = TypeVar("T")


def progress(items: Sequence[T], desc: str, unit: str = "it") -> Iterable[T]:
    """``items`` with a tqdm progress bar on stderr (plain iteration without tqdm)."""
    try:
        from tqdm import tqdm
    except ImportError:
        return items
    return tqdm(items, desc=desc, unit=unit, dynamic_ncols=True)


def progress_iter(items: Iterable[T], total: int, desc: str = "reproduce") -> Iterable[T]:
    """A progress bar over an iterator of known length (plain iteration without tqdm)."""
    try:
        from tqdm import tqdm
    except ImportError:
        return items
    return tqdm(items, total=total, desc=desc, dynamic_ncols=True)


def _cell(value: Any) -> str:
    if isinstance(value, float):
        if math.isnan(value):
            return ""
        return f"{value:.6g}"
    return str(value)


def write_rows(path: Path, rows: Sequence[Any], row_type: type) -> Path:
    """Write dataclass rows as CSV (header = the dataclass fields), atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    names = [f.name for f in dataclasses.fields(row_type)]
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(names)
            for row in rows:
                writer.writerow([_cell(getattr(row, n)) for n in names])
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def failed_runs(rows: Sequence[dict[str, str]], limit: int = 20) -> list[str]:
    """Markdown bullets for the sweep rows with ``status == "error"`` (the first ``limit``)."""
    return [f"- `{r['run_key']}`: {r['message']}" for r in rows if r["status"] == "error"][:limit]


def write_markdown(out: Path, lines: Sequence[str], figure_alt: str) -> Path:
    """``<out stem>.md`` next to a study's CSV: ``lines`` then the study's figure embedded."""
    path = out.with_suffix(".md")
    body = [*lines, "", f"![{figure_alt}]({out.with_suffix('.png').name})", ""]
    path.write_text("\n".join(body), encoding="utf-8")
    return path


def markdown_table(rows: Sequence[Any], columns: Sequence[str]) -> str:
    """A Markdown table of the given attributes of dataclass rows."""
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for row in rows:
        lines.append("| " + " | ".join(_cell(getattr(row, c)) for c in columns) + " |")
    return "\n".join(lines)


def _saturated_time(log: SimulationLog) -> float:
    """How long from t = 0 some |u_i| stayed at its bound (within 0.1 %) [s]."""
    at_bound = np.any(
        (log.u >= 0.999 * log.ub) & (log.ub > 0) | (log.u <= 0.999 * log.lb) & (log.lb < 0), axis=1
    )
    if not at_bound.any() or not at_bound[0]:
        return 0.0
    first_free = np.flatnonzero(~at_bound)
    return float(log.t[first_free[0]]) if first_free.size else float(log.t[-1])


def _model_mismatch(log: SimulationLog) -> float:
    """Mean ‖ẋ − Ĵu‖ over the last half [m/s]: the velocity the estimate gets wrong."""
    dt = float(log.meta.get("dt_s", log.t[1] - log.t[0]))
    xdot = np.diff(log.x, axis=0) / dt
    half = log.t[:-1] >= log.t[-1] / 2
    return float(np.mean(np.linalg.norm(xdot[half] - log.J_hat_u[:-1][half], axis=1)))


def _explain(
    row: Any, claim: Any, log: SimulationLog | None, k: float, diag: Mapping[str, float] | None
) -> str:
    """What the measurement shows and which setting explains it, from one run's log."""
    if log is None:
        return f"the run failed ({row.message})."
    if "converges" in claim.claim:
        e0 = float(np.linalg.norm(log.e[0]))
        t_k = math.log(max(e0, 1e-3) / 1e-3) / k
        floor = _model_mismatch(log) / k
        parts = [
            f"from ‖e(0)‖ = {e0:.3f} m a pure exponential ė = −k e would need "
            f"ln(‖e(0)‖/1 mm)/k = {t_k:.2f} s to reach 1 mm with k = {k:g} (a solver that is "
            "exact each period gets there sooner only while u rides the speed bounds)"
        ]
        if row.fallback_count:
            parts.append(
                f"the first {row.fallback_count * float(log.meta.get('dt_s', 1e-3)):.2f} s "
                f"({row.fallback_count} cycles) b₀ was out of reach inside Ω and the fallback "
                "policy ran, with u on the bounds"
            )
        if diag:
            parts.append(
                f"the RNN's slowest mode has time constant ε/σ_min(Ĵ)² (the root −σ² of "
                f"s² + s + σ² = 0, in units of 1/ε): σ_min(Ĵ) = {diag['sigma_min_0']:.1e} at θ(0) "
                f"and {diag['sigma_min_median_2s']:.1e} (median) over the first 2 s, i.e. "
                f"{diag['tau_0_s']:.0f} s and {diag['tau_median_s']:.2f} s with ε = "
                f"{diag['epsilon_s']:g} s, so the network lags the QP optimum by far more than the "
                "position loop's 1/k"
            )
        parts.append(
            f"over the last half ‖ẋ − Ĵu‖ ≈ {floor * k:.1e} m/s remains (the estimate's error: "
            f"Γ = 0.5 I adapts â slowly), an error floor of about ‖ẋ − Ĵu‖/k = {floor:.1e} m"
        )
        return "; ".join(parts) + "."
    if "corner" in claim.claim:
        jumps = np.linalg.norm(np.diff(log.b0 - log.e * k, axis=0), axis=1)
        dv = float(jumps.max()) if jumps.size else 0.0
        dt = float(log.meta.get("dt_s", 1e-3))
        floor = _model_mismatch(log) / k
        text = (
            f"ẋ_d jumps by up to Δv = {dv:.3f} m/s at the corners; a solver exact each period "
            f"adds only about dt·Δv = {dt * dv:.1e} m there, while the model-error floor "
            f"‖ẋ − Ĵu‖/k is {floor:.1e} m: the peaks measure the estimate's error (and how fast "
            "Γ = 0.5 I removes it) more than the corners"
        )
        if diag:
            text += (
                f"; the RNN adds its own lag, ε·Δv = {diag['epsilon_s'] * dv:.1e} m at best and "
                f"far more where σ_min(Ĵ) is small (slowest mode ε/σ² ≈ "
                f"{diag['tau_median_s']:.2f} s over the first 2 s)"
            )
        return text + "."
    if "Omega" in claim.claim:
        return (
            f"the solver returns u only to its own tolerance (max ‖u − u*‖∞ = "
            f"{row.max_dist_to_exact_rad_s:.1e} rad/s against the exact solver), so components at "
            f"a bound overshoot it by up to that much ({row.time_outside_omega_s:.3f} s outside Ω "
            "in all); its tolerance setting, not the method, decides this."
        )
    return ""


def _disagreements(
    claims: Sequence[Any],
    rows: Sequence[Any],
    logs: Mapping[str, Mapping[str, SimulationLog]],
    diagnostics: Mapping[tuple[str, str], Mapping[str, float]],
    k: float,
) -> list[str]:
    """One paragraph per disagreeing claim: the RNN apart, the discrete solvers together."""
    by_key = {(r.scenario, r.solver): r for r in rows}
    groups: dict[str, list[Any]] = {}
    for claim in claims:
        if claim.verdict != "agrees":
            groups.setdefault(claim.claim, []).append(claim)
    lines: list[str] = []
    if not groups:
        return ["Nowhere: every claim agrees for every solver."]
    for text, items in groups.items():
        lines.append(f"**{text}** (chapter: {items[0].chapter_value})")
        lines.append("")
        rnn = [c for c in items if c.solver == "rnn"]
        others = [c for c in items if c.solver != "rnn"]
        if others:
            rep = next((c for c in others if c.solver == "exact"), others[0])
            measured = "; ".join(f"{c.solver}: {c.measured_value}" for c in others)
            why = _explain(
                by_key[(rep.scenario, rep.solver)],
                rep,
                logs.get(rep.scenario, {}).get(rep.solver),
                k,
                None,
            )
            lines.append(
                f"- {len(others)} discrete solver(s) measured {measured}. Why "
                f"(from the {rep.solver} run): {why}"
            )
        for c in rnn:
            why = _explain(
                by_key[(c.scenario, c.solver)],
                c,
                logs.get(c.scenario, {}).get("rnn"),
                k,
                diagnostics.get((c.scenario, "rnn")),
            )
            lines.append(f"- rnn measured {c.measured_value}. Why: {why}")
        lines.append("")
    return lines


def write_reproduction_report(
    path: Path,
    rows: Sequence[Any],
    claims: Sequence[Any],
    figures: Mapping[str, Sequence[str]],
    logs: Mapping[str, Mapping[str, SimulationLog]],
    k: float = 8.0,
    diagnostics: Mapping[tuple[str, str], Mapping[str, float]] | None = None,
    csv_every: int = 1,
) -> Path:
    """report.md of ``studies/reproduce_chapter.py``: tables, figures, explained disagreements."""
    lines = [
        "# rr-toolkit: the chapter's Sect. 2.4 reproduced",
        "",
        "Every number below was measured by this run; the chapter's values are quoted for "
        "comparison, never used. Set-up (the chapter's, SPEC §3): θ(0) = [0.5, 0, 1.5, 0, 0, 0] "
        "rad, â(0) = a⁰, Ω = [−2, 2]⁶ rad/s, k = 8, Γ = 0.5 I, ε = 0.008 s, control period "
        "1 ms, 20 s, plant = the TRUE JACO2 kinematics. The RNN is integrated with its default "
        "integrator (RK4, one step per period); discrete solvers run at their backends' "
        f"default settings. Per-run CSVs in runs/ hold every {csv_every}th cycle; every number "
        "here comes from all cycles.",
        "",
        "## Summary (one row per scenario × solver)",
        "",
        markdown_table(
            rows,
            [
                "scenario",
                "solver",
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
            ],
        ),
        "",
        "## Claims",
        "",
        markdown_table(claims, ["claim", "solver", "chapter_value", "measured_value", "verdict"]),
        "",
        "Rules: "
        + "; ".join(sorted({f"*{c.claim.split(':')[-1].strip()}*: {c.rule}" for c in claims}))
        + ".",
        "",
        "## Where the measurement disagrees with the chapter",
        "",
    ]
    lines += _disagreements(claims, rows, logs, diagnostics or {}, k)
    failed = [r for r in rows if r.status == "error"]
    if failed:
        lines += ["", "## Failed runs", ""]
        lines += [f"- {r.scenario} × {r.solver}: {r.message}" for r in failed]
    lines += ["", "## Figures", ""]
    for scenario, paths in figures.items():
        lines.append(f"### {scenario}")
        lines.append("")
        lines += [f"![{scenario}]({p})" for p in paths]
        lines.append("")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
