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

__all__ = ["markdown_table", "progress", "write_reproduction_report", "write_rows"]

T = TypeVar("T")


def progress(items: Sequence[T], desc: str, unit: str = "it") -> Iterable[T]:
    """``items`` with a tqdm progress bar on stderr (plain iteration without tqdm)."""
    try:
        from tqdm import tqdm
    except ImportError:
        return items
    return tqdm(items, desc=desc, unit=unit, dynamic_ncols=True)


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


def _explain(row: Any, claim: Any, log: SimulationLog | None, k: float) -> str:
    """One sentence per disagreement: what the measurement shows and which setting explains it."""
    if log is None:
        return f"- **{row.solver}**, {claim.claim}: the run failed ({row.message})."
    head = f"- **{row.solver}**, {claim.claim}: measured {claim.measured_value}."
    if "converges" in claim.claim:
        e0 = float(np.linalg.norm(log.e[0]))
        t_k = math.log(max(e0, 1e-3) / 1e-3) / k
        sat = _saturated_time(log)
        floor = _model_mismatch(log) / k
        parts = [
            f"From ‖e(0)‖ = {e0:.3f} m the position loop ė = −k e alone needs "
            f"ln(‖e(0)‖/1 mm)/k = {t_k:.2f} s to reach 1 mm with k = {k:g}",
            f"the command sat on the Ω bound for the first {sat:.2f} s",
        ]
        if row.fallback_count:
            parts.append(
                f"{row.fallback_count} cycles had b₀ out of reach inside Ω and used the fallback"
            )
        parts.append(
            f"after that the model error left ‖ẋ − Ĵu‖ ≈ {floor * k:.2e} m/s over the last half, "
            f"an error floor of about ‖ẋ − Ĵu‖/k = {floor:.1e} m that the adaptation "
            f"(Γ = 0.5 I) erodes only slowly"
        )
        return head + " " + "; ".join(parts) + "."
    if "corner" in claim.claim:
        jumps = np.linalg.norm(np.diff(log.b0 - log.e * k, axis=0), axis=1)
        dv = float(jumps.max()) if jumps.size else 0.0
        dt = float(log.meta.get("dt_s", 1e-3))
        floor = _model_mismatch(log) / k
        lag = (
            "the RNN's ε lag adds about ε·Δv"
            if row.solver == "rnn"
            else "a solver exact each period adds only dt·Δv"
        )
        return (
            f"{head} ẋ_d jumps by up to Δv = {dv:.3f} m/s at the corners; {lag} "
            f"(dt·Δv = {dt * dv:.1e} m, 0.008·Δv = {0.008 * dv:.1e} m) on top of the model-error "
            f"floor ‖ẋ − Ĵu‖/k ≈ {floor:.1e} m, so the peaks measure the estimate's error more "
            f"than the corners."
        )
    if "Omega" in claim.claim:
        return (
            f"{head} the solver returns u to its own tolerance (max ‖u − u*‖∞ = "
            f"{row.max_dist_to_exact_rad_s:.1e} rad/s against the exact solver), so components "
            f"at a bound overshoot it by up to that much ({row.time_outside_omega_s:.3f} s "
            f"outside Ω in all)."
        )
    return head


def write_reproduction_report(
    path: Path,
    rows: Sequence[Any],
    claims: Sequence[Any],
    figures: Mapping[str, Sequence[str]],
    logs: Mapping[str, Mapping[str, SimulationLog]],
    k: float = 8.0,
) -> Path:
    """report.md of ``studies/reproduce_chapter.py``: tables, figures, explained disagreements."""
    lines = [
        "# rr-toolkit: the chapter's Sect. 2.4 reproduced",
        "",
        "Every number below was measured by this run; the chapter's values are quoted for "
        "comparison, never used. Set-up (the chapter's, SPEC §3): θ(0) = [0.5, 0, 1.5, 0, 0, 0] "
        "rad, â(0) = a⁰, Ω = [−2, 2]⁶ rad/s, k = 8, Γ = 0.5 I, ε = 0.008 s, control period "
        "1 ms, 20 s, plant = the TRUE JACO2 kinematics.",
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
    by_key = {(r.scenario, r.solver): r for r in rows}
    disagreements = [c for c in claims if c.verdict != "agrees"]
    if not disagreements:
        lines.append("Nowhere: every claim agrees for every solver.")
    for claim in disagreements:
        row = by_key[(claim.scenario, claim.solver)]
        lines.append(_explain(row, claim, logs.get(claim.scenario, {}).get(claim.solver), k))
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
