"""Reproduce the chapter's Sect. 2.4 for every solver, side by side.

Question: do the chapter's claims (regulation and circle converge in ≈ 0.5 s; square-corner error
peaks ≈ [4e-3, 2e-3, 1.5e-3] m; u never leaves Ω; u saturates at the start of regulation) hold
for the RNN — and for every discrete QP solver and the JMPI/DLS baselines — on the same closed
loop?

Writes into ``--out``:

* ``summary.csv`` — one row per scenario × solver (:class:`SummaryRow`; units in the column
  names: ``_s`` seconds, ``_m`` metres, ``_rad_s`` rad/s, ``_us`` microseconds).  A run that
  raises becomes a row with ``status = error`` and the message.
* ``claims.csv`` — claim, chapter value, measured value per solver, verdict (:class:`ClaimRow`).
* ``runs/SCENARIO-SOLVER.csv`` — the per-cycle logs (columns: ``SimulationLog.columns``).
* ``figures/`` — per scenario, the chapter-style panels for the RNN (Figs 2.3–2.5) and a
  comparison of ‖e(t)‖ and max |u| across solvers.
* ``report.md`` — the tables, the figures, and a sentence for every disagreement saying what
  the measurement shows and which setting explains it.

Run: ``python studies/reproduce_chapter.py --out results`` (same as ``rr-toolkit reproduce``).
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import dataclasses
import math
import time
import traceback
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rr_toolkit.reporting import progress, progress_iter, write_rows
from rr_toolkit.scenarios import Scenario, load_scenario, run_scenario
from rr_toolkit.simulator import SimulationLog
from rr_toolkit.solver import available_solvers

SCENARIOS = ("regulation", "circle", "square")
CHAPTER_CONVERGENCE_S = 0.5
CHAPTER_SQUARE_PEAKS_M = (4e-3, 2e-3, 1.5e-3)
#: "about 0.5 s" is read as 0.25–0.75 s; "peaks about [...]" as each axis within a factor 2.
CONVERGENCE_AGREE_S = (0.25, 0.75)
PEAK_AGREE_FACTOR = 2.0
#: u counts as inside Ω when no component exceeds a bound by more than this [rad/s].
BOX_TOL_RAD_S = 1e-9


@dataclass
class SummaryRow:
    """One scenario × solver run."""

    scenario: str
    solver: str
    settings: str
    adapt: bool
    status: str
    message: str
    cycles: int
    convergence_time_s: float
    error_rms_last_half_m: float
    error_max_last_half_m: float
    peak_e_x_m: float
    peak_e_y_m: float
    peak_e_z_m: float
    max_abs_u_rad_s: float
    max_box_violation_rad_s: float
    time_outside_omega_s: float
    max_equality_residual_m_s: float
    max_dist_to_exact_rad_s: float
    fallback_count: int
    final_a_hat_m: str
    median_step_time_us: float
    p95_step_time_us: float
    median_solve_time_us: float
    wall_time_s: float
    csv: str


@dataclass
class ClaimRow:
    """One chapter claim measured for one solver."""

    claim: str
    scenario: str
    solver: str
    chapter_value: str
    measured_value: str
    verdict: str
    rule: str


def solvers_to_run(requested: Sequence[str] | None = None) -> list[str]:
    """The RNN first, then every available discrete solver and baseline (or ``requested``)."""
    if requested:
        return list(requested)
    names = available_solvers()
    return ["rnn", *[n for n in names if n != "rnn"]] if "rnn" in names else names


def _nan(value: Any) -> float:
    return math.nan if value is None else float(value)


def summary_row(scenario: Scenario, solver: str, summary: dict[str, Any], csv: str) -> SummaryRow:
    """Turn a run's JSON summary into a table row."""
    peaks = summary["peak_abs_error_after_transient_m"] or [math.nan] * 3
    return SummaryRow(
        scenario=scenario.name,
        solver=solver,
        settings=summary.get("solver_settings", ""),
        adapt=scenario.adapt,
        status="diverged" if summary["diverged"] else "ok",
        message="",
        cycles=summary["cycles"],
        convergence_time_s=_nan(summary["convergence_time_s"]),
        error_rms_last_half_m=_nan(summary["error_rms_last_half_m"]),
        error_max_last_half_m=_nan(summary["error_max_last_half_m"]),
        peak_e_x_m=peaks[0],
        peak_e_y_m=peaks[1],
        peak_e_z_m=peaks[2],
        max_abs_u_rad_s=_nan(summary["max_abs_u_rad_s"]),
        max_box_violation_rad_s=_nan(summary["max_box_violation_rad_s"]),
        time_outside_omega_s=summary["time_outside_omega_s"],
        max_equality_residual_m_s=_nan(summary["max_equality_residual_m_s"]),
        max_dist_to_exact_rad_s=_nan(summary["max_dist_to_exact_rad_s"]),
        fallback_count=summary["fallback_count"],
        final_a_hat_m=";".join(f"{v:.5f}" for v in summary["final_a_hat_m"] or []),
        median_step_time_us=_nan(summary["median_step_time_us"]),
        p95_step_time_us=_nan(summary["p95_step_time_us"]),
        median_solve_time_us=_nan(summary["median_solve_time_us"]),
        wall_time_s=summary["wall_time_s"],
        csv=csv,
    )


def error_row(scenario: Scenario, solver: str, exc: BaseException) -> SummaryRow:
    """The row of a run that raised: status error and the message, everything else empty."""
    values: dict[str, Any] = {f.name: math.nan for f in dataclasses.fields(SummaryRow)}
    values.update(
        scenario=scenario.name,
        solver=solver,
        settings="",
        adapt=scenario.adapt,
        status="error",
        message=f"{type(exc).__name__}: {exc}".replace("\n", " "),
        cycles=0,
        fallback_count=0,
        final_a_hat_m="",
        csv="",
    )
    return SummaryRow(**values)


def claim_rows(row: SummaryRow, log: SimulationLog | None) -> Iterator[ClaimRow]:
    """The chapter's claims that concern this row's scenario, measured on this run."""
    if row.status == "error":
        return
    lo, hi = CONVERGENCE_AGREE_S
    if row.scenario in ("regulation", "circle"):
        t = row.convergence_time_s
        yield ClaimRow(
            f"{row.scenario}: error converges in about 0.5 s",
            row.scenario,
            row.solver,
            f"{CHAPTER_CONVERGENCE_S} s",
            "never below 1 mm" if math.isnan(t) else f"{t:.3f} s",
            "agrees" if lo <= t <= hi else "disagrees",
            f"convergence_time_s (||e|| stays < 1 mm) in [{lo}, {hi}] s",
        )
    if row.scenario == "square":
        peaks = (row.peak_e_x_m, row.peak_e_y_m, row.peak_e_z_m)
        ok = all(
            c / PEAK_AGREE_FACTOR <= p <= c * PEAK_AGREE_FACTOR
            for p, c in zip(peaks, CHAPTER_SQUARE_PEAKS_M, strict=True)
        )
        yield ClaimRow(
            "square: corner error peaks per axis",
            row.scenario,
            row.solver,
            "[4e-3, 2e-3, 1.5e-3] m",
            "[" + ", ".join(f"{p:.2e}" for p in peaks) + "] m",
            "agrees" if ok else "disagrees",
            f"each axis' max |e| after t = 1 s within a factor {PEAK_AGREE_FACTOR} of the "
            "chapter's",
        )
    yield ClaimRow(
        f"{row.scenario}: u never leaves Omega",
        row.scenario,
        row.solver,
        "0 rad/s",
        f"{row.max_box_violation_rad_s:.2e} rad/s",
        "agrees" if row.max_box_violation_rad_s <= BOX_TOL_RAD_S else "disagrees",
        f"max box violation <= {BOX_TOL_RAD_S} rad/s at every cycle",
    )
    if row.scenario == "regulation" and log is not None:
        early = log.t <= 0.2
        limit = float(np.min(log.ub[0]))
        peak = float(np.abs(log.u[early]).max()) if early.any() else math.nan
        yield ClaimRow(
            "regulation: u saturates at the start",
            row.scenario,
            row.solver,
            "|u_i| reaches the limit",
            f"max |u| in first 0.2 s = {peak:.3f} rad/s (limit {limit:g})",
            "agrees" if peak >= 0.999 * limit else "disagrees",
            "max |u_i| over t <= 0.2 s reaches 99.9 % of the speed limit",
        )


def _run_one(
    job: tuple[str, str, dict[str, Any], Path, int],
) -> tuple[SummaryRow, SimulationLog | None]:
    """One scenario × solver run (module-level, so worker processes can run it)."""
    name, solver, overrides, out, csv_every = job
    scenario = load_scenario(name).with_overrides(**overrides)
    try:
        log, summary = run_scenario(scenario, solver, record_accuracy=True)
    except Exception as exc:  # noqa: BLE001 - a failed run becomes an error row
        traceback.print_exc()
        return error_row(scenario, solver, exc), None
    path = out / "runs" / f"{scenario.name}-{solver.replace(':', '_')}.csv"
    log.write_csv(path, every=csv_every)
    return summary_row(scenario, solver, summary, str(path.relative_to(out))), log


def rnn_diagnostics(scenario: Scenario, log: SimulationLog, epsilon_s: float) -> dict[str, float]:
    """σ_min(Ĵ) along the first 2 s and the RNN's slowest time constant ε/σ² it implies."""
    robot = scenario.build_robot()
    estimate = robot.model(robot.nominal_parameters)
    index = np.flatnonzero(log.t <= 2.0)
    index = index[np.linspace(0, index.size - 1, min(50, index.size)).astype(int)]
    sigmas = []
    for k in index:
        estimate.set_parameters(log.a_hat[k])
        sigmas.append(np.linalg.svd(estimate.jacobian(log.theta[k]), compute_uv=False)[-1])
    sigma0 = float(sigmas[0])
    median = float(np.median(sigmas))
    return {
        "sigma_min_0": sigma0,
        "sigma_min_median_2s": median,
        "tau_0_s": epsilon_s / sigma0**2,
        "tau_median_s": epsilon_s / median**2,
        "epsilon_s": epsilon_s,
    }


def run_all(
    out: Path,
    solvers: Sequence[str],
    scenarios: Sequence[str] = SCENARIOS,
    overrides: dict[str, Any] | None = None,
    figures: bool = True,
    workers: int = 1,
    csv_every: int = 10,
) -> tuple[list[SummaryRow], list[ClaimRow]]:
    """Run every scenario × solver, write runs/, figures/, summary.csv, claims.csv, report.md."""
    out.mkdir(parents=True, exist_ok=True)
    overrides = {k: v for k, v in (overrides or {}).items() if v is not None}
    jobs = [(name, solver, overrides, out, csv_every) for name in scenarios for solver in solvers]
    if workers > 1:
        with cf.ProcessPoolExecutor(max_workers=workers) as pool:
            results = list(progress_iter(pool.map(_run_one, jobs), len(jobs)))
    else:
        results = [_run_one(job) for job in progress(jobs, desc="reproduce", unit="run")]
    rows: list[SummaryRow] = []
    claims: list[ClaimRow] = []
    logs: dict[str, dict[str, SimulationLog]] = {}
    diagnostics: dict[tuple[str, str], dict[str, float]] = {}
    for (name, solver, *_), (row, log) in zip(jobs, results, strict=True):
        rows.append(row)
        claims.extend(claim_rows(row, log))
        if log is not None:
            logs.setdefault(name, {})[solver] = log
            scenario = load_scenario(name).with_overrides(**overrides)
            if solver == "rnn":
                diagnostics[(name, solver)] = rnn_diagnostics(scenario, log, scenario.epsilon_s)
    write_rows(out / "summary.csv", rows, SummaryRow)
    write_rows(out / "claims.csv", claims, ClaimRow)
    figure_paths: dict[str, list[str]] = {}
    if figures:
        from rr_toolkit.plotting import plot_comparison, plot_run

        for name, by_solver in logs.items():
            scenario = load_scenario(name).with_overrides(**overrides)
            robot = scenario.build_robot()
            paths = []
            shown = [s for s in ("rnn", "exact") if s in by_solver] or list(by_solver)[:1]
            for chapter in shown:
                paths.append(
                    plot_run(
                        by_solver[chapter],
                        robot,
                        out / "figures" / f"{name}-{chapter.replace(':', '_')}.png",
                        f"{name}: {chapter} (cf. the chapter's Figs 2.3-2.5)",
                    )
                )
            paths.append(
                plot_comparison(
                    by_solver, out / "figures" / f"{name}-comparison.png", f"{name}: every solver"
                )
            )
            figure_paths[name] = [str(p.relative_to(out)) for p in paths]
    from rr_toolkit.reporting import write_reproduction_report

    write_reproduction_report(
        out / "report.md",
        rows,
        claims,
        figure_paths,
        logs,
        diagnostics=diagnostics,
        csv_every=csv_every,
    )
    return rows, claims


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``--out``, ``--seed``, ``--solvers``, ``--scenarios``, ``--duration``."""
    parser = argparse.ArgumentParser(
        prog="reproduce_chapter",
        description=__doc__.split("\n\n")[0] + " Writes summary.csv, claims.csv, runs/, "
        "figures/ and report.md into --out.",
    )
    parser.add_argument("--out", type=Path, default=Path("results"), help="output folder")
    parser.add_argument("--seed", type=int, default=0, help="seed of the measurement noise")
    parser.add_argument("--solvers", nargs="+", help="solver names (default: rnn + all available)")
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), help="scenarios")
    parser.add_argument("--duration", type=float, help="override the 20 s run length [s]")
    parser.add_argument("--noise", type=float, help="measurement noise std [m] (default 0)")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument(
        "--workers",
        type=int,
        default=1,
        help="worker processes (default 1: timing columns "
        "are cleanest when runs do not share the cores)",
    )
    parser.add_argument(
        "--csv-every",
        type=int,
        default=10,
        help="write every k-th cycle to runs/*.csv (default 10; summaries use every cycle)",
    )
    args = parser.parse_args(argv)
    overrides = {"seed": args.seed, "duration_s": args.duration, "noise_std_m": args.noise}
    start = time.perf_counter()
    rows, claims = run_all(
        args.out,
        solvers_to_run(args.solvers),
        args.scenarios,
        overrides,
        figures=not args.no_figures,
    )
    failed = sum(r.status == "error" for r in rows)
    print(
        f"{len(rows)} runs ({failed} failed), {len(claims)} claims measured in "
        f"{time.perf_counter() - start:.1f} s -> {args.out}/report.md"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
