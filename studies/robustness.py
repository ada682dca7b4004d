"""Robustness: how each controller holds up as the model gets worse.

Question: with the plant's kinematics different from the controller's model, how fast does each
controller (every solver of (2.10) plus the JMPI/DLS baselines, all inside the same closed loop
(2.6)/(2.9)/(2.10)) still converge, how small does the error get, how often does the fallback
fire, does the command stay in Ω — and does the adaptation (2.9) move â toward the true a, in
the part of a the run can identify at all?

The parameter error is swept two ways (``case`` column):

* ``chapter`` — the chapter's case: plant = the true JACO2 lengths, â(0) = a⁰ =
  [0.25, 0.2, 0, −0.2, −0.1, −0.2] m (‖â(0) − a‖ ≈ 0.21 m, mostly a₂: 0.2 vs 0.41 m).
* ``perturbed`` — manufacturing error: the plant's joint-placement translations are drawn as
  URDF value + N(0, σ²) per parameter (:meth:`Robot.perturbed`, seed = ``seed``), and â(0) is
  the URDF value — the controller believes the data sheet.  For the ``jaco2`` the URDF carries
  the DH table of SPEC §2 (the chapter's *true* lengths), so â(0) = [0.2755, 0.41, −0.0098,
  −0.2502, −0.0858, −0.2116] m and **not** the robot's ``nominal`` set a⁰ (that is the
  ``chapter`` case).  σ = 0 is therefore "true parameters known" (one row, no seeds).

Task: the chapter's regulation to x_d = [0.3, 0.4, 0.4] m from θ(0) = [0.5, 0, 1.5, 0, 0, 0]
rad (``--scenario`` picks another built-in), everything else the chapter's set-up (k = 8,
Γ = 0.5 I, Ω = [−2, 2]⁶ rad/s, ε = 0.008 s, dt = 1 ms), one fallback policy (the scenario
default, ``least_squares``) for every discrete solver.  **Run length: 6 s** in the full form (the
chapter runs 20 s; ``--duration`` changes it): the discrete solvers converge in < 1 s and the
RNN at ε = 0.008 s with â(0) = URDF in ≈ 2.5 s.  In the ``chapter`` case the RNN's slow mode
(time constant ≈ ε/σ², σ_min(Ĵ(θ(0))) ≈ 2.7e-3) brings ‖e‖ below 1 mm only near the end: the
convergence time is measured within the run, so an excursion above 1 mm after T is not seen
(that run shows 5.77 s at T = 6 s but 6.23 s at T = 10 s).  6 s keeps the full study
(82 plants × 2 adaptation settings × 7 controllers = 1148 runs) within about 10 minutes on 2
cores (18.8 minutes were measured with ``--workers 2`` on a 2-core machine shared with other
jobs, when the fallback was still the slower lexicographic box least squares).
Sigmas 0, 2, 5, 10, 20 mm with 20 seeds each (σ = 0 once).

**Identifiable part.**  The adaptation (2.9) can only learn the directions of a that the
regressor excites along the run: â̇ = −Γ Yᵀe lies in the row space of the stacked
Y(θ_k, u_k).  The study stacks Y(θ_k, u_k) over every ``REGRESSOR_EVERY``-th cycle (10 ms), takes
its SVD, keeps the right singular vectors with singular value ≥ ``RANK_RTOL`` × the largest
(10⁻³), and projects with P onto their span.  ``a_err_proj_initial_m`` = ‖P(â(0) − a)‖,
``a_err_proj_final_m`` = ‖P(â(T) − a)‖; ``moved_toward_a`` is True when the final one is
smaller (so always False without adaptation, and False when there was no error to remove).
d1's column of Y is identically zero (SPEC §1), so d1 is never in the span.
Nothing guarantees True: V₃ = ½eᵀe + ½ãᵀΓ⁻¹ã of (2.26) is non-increasing only while Ĵu = b₀,
so it bounds ã but lets the initial ½‖e(0)‖² move into it, and the fallback cycles (Ĵu ≠ b₀)
are outside that argument altogether.

Columns (one row per case × σ × seed × solver × adaptation; ``_s`` seconds, ``_m`` metres,
``_rad_s`` rad/s, ``_us`` microseconds):

* ``run_key``, ``status`` (``ok``, ``diverged`` — the state went non-finite — or ``error``),
  ``message`` (the exception of an ``error`` row).
* ``plant``: ``kinematic`` (the chapter's θ ← θ + u·dt, the default), ``dynamic`` (the arm's
  rigid-body dynamics under the computed-torque joint servo, :mod:`rr_toolkit.loop.servo`) or
  ``dynamic-delay1`` (the same, the command one control period late): ``--plants``.
* ``case``, ``scenario``, ``solver``, ``adapt`` (adaptation (2.9) on/off), ``sigma_m`` (σ of
  the perturbation; empty in the ``chapter`` case), ``seed`` (perturbation seed), ``duration_s``.
* ``a_err_initial_m`` ‖â(0) − a‖, ``a_err_final_m`` ‖â(T) − a‖.
* ``convergence_time_s``: first time after which ‖e‖ stays < 1 mm to the end (empty if never);
  ``converged``: it exists.
* ``final_error_m`` ‖e(T)‖; ``error_rms_m`` RMS of ‖e‖ over the whole run;
  ``error_rms_last_half_m`` over t ≥ T/2; ``error_max_last_half_m``.
* ``fallback_count``: cycles whose QP the solver could not solve (the fallback replaced u).
* ``max_box_violation_rad_s``: max over the run of the distance of the applied u outside Ω.
* ``identifiable_rank``, ``a_err_proj_initial_m``, ``a_err_proj_final_m``, ``moved_toward_a``:
  see above.
* ``median_solve_time_us``: median solver time per control period; ``wall_time_s`` of the run.

Written into ``--out``: ``robustness.csv`` (the rows), ``robustness.md`` (the answer, one row
per solver × adaptation, then the medians per solver × adaptation × σ) and ``robustness.png``
(final error, convergence time, the identifiable-part ratio and the fallback count against σ).

Run: ``python studies/robustness.py --workers 2 --out results/robustness``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from rr_toolkit import runner
from rr_toolkit.loop.scenarios import load_scenario, run_scenario
from rr_toolkit.loop.simulator import SimulationLog
from rr_toolkit.model.registry import load_robot_spec
from rr_toolkit.viz.figure_style import pyplot
from rr_toolkit.viz.report_tables import Column, quantity, table
from rr_toolkit.viz.reporting import (
    markdown_table,
    nan_median,
    save_figure,
    to_float,
    write_study_report,
)

DEFAULT_SOLVERS = ("exact", "rnn", "osqp", "proxsuite", "qpsolvers:daqp", "jmpi", "dls")
QUICK_SOLVERS = ("exact", "rnn", "jmpi")
SIGMAS_MM = (0.0, 2.0, 5.0, 10.0, 20.0)
QUICK_SIGMAS_MM = (0.0, 10.0)
SEEDS = 20
DURATION_S = 6.0
QUICK_DURATION_S = 1.5
#: Regressor rows are sampled every this many control cycles for the identifiable subspace.
REGRESSOR_EVERY = 10
#: Singular values of the stacked regressor below this fraction of the largest are "not excited".
RANK_RTOL = 1e-3
#: ‖e‖ threshold of the convergence time [m].
CONVERGENCE_THRESHOLD_M = 1e-3


@dataclass(frozen=True)
class Config:
    """One closed-loop run of the sweep (everything the worker needs to rebuild it)."""

    case: str  # "chapter" | "perturbed"
    scenario: str
    solver: str
    adapt: bool
    sigma_m: float
    seed: int
    duration_s: float
    #: The robot (the chapter's JACO2 unless ``--robot``; named in the key): no column.
    robot: str = dataclasses.field(default="jaco2", metadata=runner.NOT_A_COLUMN)
    plant: str = "kinematic"  # one of PLANT_CHOICES
    #: The robot and task of ``--robot``/``--task`` (in place of ``robot``; in the key): no column.
    choice: runner.RobotChoice = dataclasses.field(
        default=runner.OWN_ROBOTS, metadata=runner.NOT_A_COLUMN
    )

    @property
    def robot_spec(self) -> str | dict[str, Any]:
        """The scenario's ``robot``: ``--robot``'s when given, else :attr:`robot`."""
        return self.robot if self.choice.spec is None else self.choice.spec


#: The plant dimension: the chapter's kinematic plant, the dynamic one (rr_toolkit.loop.plant), and
#: the dynamic one with the command arriving one control period late.
PLANT_CHOICES: dict[str, tuple[str, dict[str, int]]] = {
    "kinematic": ("kinematic", {}),
    "dynamic": ("dynamic", {}),
    "dynamic-delay1": ("dynamic", {"delay_periods": 1}),
}


@dataclass(frozen=True, kw_only=True)
class Row(Config, runner.RunRow):
    """One run: its configuration, then its measurements (see the module docstring)."""

    a_err_initial_m: float
    a_err_final_m: float
    convergence_time_s: float
    converged: bool
    final_error_m: float
    error_rms_m: float
    error_rms_last_half_m: float
    error_max_last_half_m: float
    fallback_count: int
    max_box_violation_rad_s: float
    identifiable_rank: int
    a_err_proj_initial_m: float
    a_err_proj_final_m: float
    moved_toward_a: bool
    median_solve_time_us: float
    wall_time_s: float


def _robot_key(config: Config) -> str:
    """The robot's part of the key: its name or ``URDF#frame``, then ``/task=`` if given."""
    spec = config.robot_spec
    robot = spec if isinstance(spec, str) else runner.spec_text(spec)
    return robot if config.choice.task is None else f"{robot}/task={config.choice.task}"


def run_key(config: Config) -> str:
    """Unique key of a configuration (the CSV's first column)."""
    sigma = "nan" if math.isnan(config.sigma_m) else f"{config.sigma_m * 1e3:g}mm"
    adapt = "adapt" if config.adapt else "fixed"
    key = (
        f"{config.case}/{config.scenario}/{_robot_key(config)}/sigma={sigma}/seed={config.seed}/"
        f"{config.solver}/{adapt}/T={config.duration_s:g}"
    )
    return key if config.plant == "kinematic" else f"{key}/plant={config.plant}"


def configurations(
    solvers: Sequence[str],
    sigmas_m: Sequence[float],
    seeds: int,
    base_seed: int,
    duration_s: float,
    scenario: str = "regulation",
    robot: str = "jaco2",
    plant_choices: Sequence[str] = ("kinematic",),
    choice: runner.RobotChoice = runner.OWN_ROBOTS,
) -> list[Config]:
    """The grid: the chapter's case, then σ × seeds (σ = 0 once), × solvers × adaptation × plant."""
    plants: list[tuple[str, float, int]] = [("chapter", math.nan, base_seed)]
    for sigma in sigmas_m:
        if sigma == 0:
            plants.append(("perturbed", 0.0, base_seed))
        else:
            plants += [("perturbed", float(sigma), base_seed + i) for i in range(seeds)]
    return [
        Config(case, scenario, solver, adapt, sigma, seed, duration_s, robot, plant, choice)
        for plant in plant_choices
        for case, sigma, seed in plants
        for solver in solvers
        for adapt in (True, False)
    ]


def identifiable_projector(log: SimulationLog, regressor: Any) -> tuple[np.ndarray, int]:
    """P onto the row space of the stacked Y(θ_k, u_k) (every ``REGRESSOR_EVERY``-th cycle)."""
    cycles = range(0, log.cycles, REGRESSOR_EVERY)
    stacked = np.vstack([regressor(log.theta[k], log.u[k]) for k in cycles])
    _, sv, vt = np.linalg.svd(stacked, full_matrices=False)
    if sv.size == 0 or sv[0] == 0.0:
        return np.zeros((vt.shape[1], vt.shape[1])), 0
    basis = vt[sv >= RANK_RTOL * sv[0]]
    return basis.T @ basis, int(basis.shape[0])


def run_one(config: Config) -> Row:
    """Run one configuration and measure it (module-level: picklable for worker processes)."""
    robot = load_robot_spec(config.robot_spec)
    kind, plant_settings = PLANT_CHOICES[config.plant]
    scenario = load_scenario(config.scenario).with_overrides(
        robot=config.robot_spec,
        task=config.choice.task,
        adapt=config.adapt,
        duration_s=config.duration_s,
        plant=kind,
        plant_settings=plant_settings or None,
    )
    if config.case == "chapter":
        scenario = scenario.with_overrides(a_hat0="nominal", plant_params="true")
    else:
        scenario = scenario.with_overrides(
            a_hat0=robot.urdf_parameters.tolist(),
            perturb_sigma_m=config.sigma_m,
            perturb_seed=config.seed,
        )
    start = time.perf_counter()
    log, summary = run_scenario(scenario, config.solver)
    wall = time.perf_counter() - start
    a_true = np.asarray(summary["true_parameters_m"])
    # log.a_hat[k] is â after cycle k's update; â(0) is the configured start.
    a0 = (
        robot.parameter_set("nominal") if config.case == "chapter" else robot.urdf_parameters.copy()
    )
    a_final = log.a_hat[-1] if log.cycles else a0
    projector, rank = identifiable_projector(log, robot.regressor)
    proj0 = float(np.linalg.norm(projector @ (a0 - a_true)))
    proj_t = float(np.linalg.norm(projector @ (a_final - a_true)))
    norm = log.error_norm()
    conv = summary["convergence_time_s"]
    return runner.config_row(
        Row,
        config,
        status="diverged" if summary["diverged"] else "ok",
        a_err_initial_m=float(np.linalg.norm(a0 - a_true)),
        a_err_final_m=float(np.linalg.norm(a_final - a_true)),
        convergence_time_s=to_float(conv),
        converged=conv is not None and not summary["diverged"],
        final_error_m=float(norm[-1]) if norm.size else math.nan,
        error_rms_m=float(np.sqrt(np.mean(norm**2))) if norm.size else math.nan,
        error_rms_last_half_m=to_float(summary["error_rms_last_half_m"]),
        error_max_last_half_m=to_float(summary["error_max_last_half_m"]),
        fallback_count=int(summary["fallback_count"]),
        max_box_violation_rad_s=to_float(summary["max_box_violation_rad_s"]),
        identifiable_rank=rank,
        a_err_proj_initial_m=proj0,
        a_err_proj_final_m=proj_t,
        moved_toward_a=proj_t < proj0,
        median_solve_time_us=to_float(summary["median_solve_time_us"]),
        wall_time_s=wall,
    )


def error_row(config: Config, key: str, message: str) -> Row:
    """The row of a run that raised: status ``error``, the message, measurements empty."""
    values = {
        "converged": False,
        "fallback_count": 0,
        "identifiable_rank": 0,
        "moved_toward_a": False,
    }
    return runner.empty_row(Row, key, message, config, **values)


# ------------------------------------------------------------------------------ the writer
@dataclass
class SummaryRow:
    """Medians over seeds of one case × σ × solver × adaptation (the Markdown table)."""

    case: str
    sigma_mm: str
    solver: str
    adapt: bool
    plant: str
    runs: int
    converged_fraction: float
    median_convergence_time_s: float
    median_final_error_m: float
    median_error_rms_last_half_m: float
    median_fallback_count: float
    max_box_violation_rad_s: float
    moved_toward_a_fraction: float
    median_proj_ratio: float


def summarise(rows: Sequence[dict[str, str]]) -> Iterator[SummaryRow]:
    """Group the CSV rows by case × σ × solver × adaptation, in first-seen order."""
    groups: dict[tuple[str, str, str, str, str], list[dict[str, str]]] = {}
    for row in rows:
        sigma = "" if row["sigma_m"] in ("", "nan") else f"{float(row['sigma_m']) * 1e3:g}"
        key = (row["case"], sigma, row["solver"], row["adapt"], row.get("plant", "kinematic"))
        groups.setdefault(key, []).append(row)
    for (case, sigma, solver, adapt, plant), members in groups.items():
        ok = [r for r in members if r["status"] != "error"]
        ratios = [
            to_float(r["a_err_proj_final_m"]) / to_float(r["a_err_proj_initial_m"])
            for r in ok
            if to_float(r["a_err_proj_initial_m"]) > 0
        ]
        yield SummaryRow(
            case=case,
            sigma_mm=sigma,
            solver=solver,
            adapt=adapt == "True",
            plant=plant,
            runs=len(members),
            converged_fraction=sum(r["converged"] == "True" for r in ok) / max(1, len(members)),
            median_convergence_time_s=nan_median([to_float(r["convergence_time_s"]) for r in ok]),
            median_final_error_m=nan_median([to_float(r["final_error_m"]) for r in ok]),
            median_error_rms_last_half_m=nan_median(
                [to_float(r["error_rms_last_half_m"]) for r in ok]
            ),
            median_fallback_count=nan_median([to_float(r["fallback_count"]) for r in ok]),
            max_box_violation_rad_s=max(
                (to_float(r["max_box_violation_rad_s"]) for r in ok), default=math.nan
            ),
            moved_toward_a_fraction=sum(r["moved_toward_a"] == "True" for r in ok)
            / max(1, len(ok)),
            median_proj_ratio=nan_median(ratios),
        )


@dataclass
class ControllerRow:
    """One controller with and without adaptation, over every case, σ, seed and plant."""

    solver: str
    adapt: bool
    runs: int
    converged: int
    median_convergence_time_s: float
    median_final_error_m: float
    median_fallback_count: float
    max_box_violation_rad_s: float


def by_controller(rows: Sequence[dict[str, str]]) -> list[ControllerRow]:
    """The main table: per solver × adaptation, medians over the runs that did not fail.

    Ranked by runs converged (most first), then median convergence time.
    """
    groups: dict[tuple[str, str], list[dict[str, str]]] = {}
    for row in rows:
        groups.setdefault((row["solver"], row["adapt"]), []).append(row)
    table = []
    for (solver, adapt), members in groups.items():
        ok = [r for r in members if r["status"] != "error"]
        table.append(
            ControllerRow(
                solver=solver,
                adapt=adapt == "True",
                runs=len(members),
                converged=sum(r["converged"] == "True" for r in ok),
                median_convergence_time_s=nan_median(
                    [to_float(r["convergence_time_s"]) for r in ok]
                ),
                median_final_error_m=nan_median([to_float(r["final_error_m"]) for r in ok]),
                median_fallback_count=nan_median([to_float(r["fallback_count"]) for r in ok]),
                max_box_violation_rad_s=max(
                    (to_float(r["max_box_violation_rad_s"]) for r in ok), default=math.nan
                ),
            )
        )

    def order(r: ControllerRow) -> tuple[float, float]:
        return (-r.converged / max(1, r.runs), _or_inf(r.median_convergence_time_s))

    return sorted(table, key=order)


#: The main table's columns (units chosen per column).
CONTROLLER_COLUMNS = (
    Column("adaptation (2.9)", lambda r: "on" if r.adapt else "off"),
    Column("converged (< 1 mm to the end)", lambda r: f"{r.converged} of {r.runs}"),
    Column("median convergence time", lambda r: r.median_convergence_time_s, "s"),
    Column("median final error", lambda r: r.median_final_error_m, "m"),
    Column("median fallback", lambda r: r.median_fallback_count, unit="cycles"),
    Column("largest excess over Ω", lambda r: r.max_box_violation_rad_s, unit="rad/s"),
)


def answer(rows: Sequence[dict[str, str]], ranked: Sequence[ControllerRow]) -> list[str]:
    """What the study found: the controller that holds up best, Ω, the adaptation's effect."""
    errors = [r for r in rows if r["status"] == "error"]
    lines = [
        f"{len(rows)} runs ({len(errors)} failed): scenario "
        f"{', '.join(sorted({r['scenario'] for r in rows}))}, "
        f"{', '.join(sorted({r['duration_s'] for r in rows}))} s each, plants "
        f"{', '.join(dict.fromkeys(r.get('plant', 'kinematic') for r in rows))}, "
        f"σ = {', '.join(dict.fromkeys(_sigma_mm(r) for r in rows if r['case'] == 'perturbed'))}"
        " mm and the chapter's â(0) = a⁰.",
        "",
    ]
    if ranked and ranked[0].converged:
        best = ranked[0]
        lines.append(
            f"**Recommendation: {best.solver} with adaptation {'on' if best.adapt else 'off'}.** "
            f"It converged below 1 mm in {best.converged} of {best.runs} runs, after "
            f"{quantity(best.median_convergence_time_s, 's')} (median), to a final error of "
            f"{quantity(best.median_final_error_m, 'm')} (median)."
        )
    elif ranked:
        best = min(ranked, key=lambda r: _or_inf(r.median_final_error_m))
        lines.append(
            "**No controller converged below 1 mm within the run.** The smallest median final "
            f"error: {best.solver} with adaptation {'on' if best.adapt else 'off'}, "
            f"{quantity(best.median_final_error_m, 'm')}."
        )
    outside = [r for r in ranked if r.max_box_violation_rad_s > 0]
    lines += [
        "",
        "Every controller kept u inside Ω."
        if not outside
        else "u left Ω with: " + ", ".join(sorted({r.solver for r in outside})) + ".",
    ]
    adaptive = [
        r
        for r in rows
        if r["adapt"] == "True"
        and r["status"] != "error"
        and to_float(r["a_err_proj_initial_m"]) > 0
    ]
    if adaptive:
        lines += [
            "",
            f"The adaptation moved â toward a in the identifiable part in "
            f"{sum(r['moved_toward_a'] == 'True' for r in adaptive)} of {len(adaptive)} "
            "adaptive runs that started with an error there.",
        ]
    return lines


def _or_inf(value: float) -> float:
    return math.inf if math.isnan(value) else value


def _sigma_mm(row: dict[str, str]) -> str:
    return "" if row["sigma_m"] in ("", "nan") else f"{float(row['sigma_m']) * 1e3:g}"


def write_report(out: Path, rows: Sequence[dict[str, str]], robot: str | None = None) -> Path:
    """``<stem>.md`` next to the CSV: the answer, one row per controller, then the medians.

    ``robot``: the robot and task ``--robot`` chose, named in the title (``None``: the JACO2).
    """
    ranked = by_controller(rows)
    first = Column("controller", lambda r: r.solver)
    details = [
        "`case = chapter`: â(0) = a⁰ against the true JACO2; `perturbed`: plant = URDF + "
        "N(0, σ²) per parameter, â(0) = URDF (see the study's docstring for the set-up). "
        "Medians over seeds; `median_proj_ratio` = median of ‖P(â(T) − a)‖ / ‖P(â(0) − a)‖ in "
        "the identifiable subspace (< 1: the adaptation moved â toward a there).",
        "",
        markdown_table(
            list(summarise(rows)),
            [
                "case",
                "sigma_mm",
                "solver",
                "adapt",
                "plant",
                "runs",
                "converged_fraction",
                "median_convergence_time_s",
                "median_final_error_m",
                "median_error_rms_last_half_m",
                "median_fallback_count",
                "max_box_violation_rad_s",
                "moved_toward_a_fraction",
                "median_proj_ratio",
            ],
        ),
        "",
        f"Converged within the run: {sum(r['converged'] == 'True' for r in rows)} of {len(rows)}.",
    ]
    return write_study_report(
        out,
        "Robustness: each controller as the model gets worse"
        + ("" if robot is None else f", on {robot}"),
        answer(rows, ranked),
        table(ranked, CONTROLLER_COLUMNS, first) if ranked else "",
        details,
        rows,
    )


def plot(out: Path, rows: Sequence[dict[str, str]]) -> Path:
    """``<stem>.png``: medians against σ per solver (error, convergence, â ratio, fallback)."""
    plt = pyplot()

    table = [r for r in summarise(rows) if r.case == "perturbed"]
    fig, axes = plt.subplots(3, 2, figsize=(11, 10), sharex=True)
    for col, adapt in enumerate((True, False)):
        for solver in dict.fromkeys(r.solver for r in table):
            mine = [r for r in table if r.solver == solver and r.adapt == adapt]
            sigma = [float(r.sigma_mm) for r in mine]
            final = [max(r.median_final_error_m, 1e-16) for r in mine]
            axes[0, col].semilogy(sigma, final, "o-", label=solver)
            axes[1, col].plot(sigma, [r.median_convergence_time_s for r in mine], "o-")
            if adapt:
                axes[2, 0].semilogy(sigma, [r.median_proj_ratio for r in mine], "o-")
            else:
                axes[2, 1].plot(sigma, [r.median_fallback_count for r in mine], "o-")
        axes[0, col].set_title(f"adaptation {'on' if adapt else 'off'}")
        axes[2, col].set_xlabel("σ of the joint-placement perturbation [mm]")
    axes[0, 0].set_ylabel("median final ‖e‖ [m] (floor 1e-16)")
    axes[1, 0].set_ylabel("median convergence time [s]")
    axes[2, 0].set_ylabel("median ‖P(â(T) − a)‖ / ‖P(â(0) − a)‖")
    axes[2, 0].axhline(1.0, color="k", lw=0.8, ls="--")
    axes[2, 1].set_ylabel("median fallback cycles")
    axes[0, 0].legend(fontsize=8)
    return save_figure(fig, out.with_suffix(".png"))


def build_parser() -> runner.StudyParser:
    """The study's command line."""
    parser = runner.study_parser("robustness", __doc__, "results/robustness")
    runner.add_grid_argument(parser, "--solvers", DEFAULT_SOLVERS, QUICK_SOLVERS)
    sigma = runner.non_negative_float
    runner.add_grid_argument(parser, "--sigmas-mm", SIGMAS_MM, QUICK_SIGMAS_MM, sigma, "σ [mm]")
    runner.add_grid_argument(parser, "--seeds", SEEDS, 1, runner.positive_int, "seeds per σ > 0")
    runner.add_duration_argument(parser, DURATION_S, QUICK_DURATION_S)
    parser.add_argument("--scenario", default="regulation", help="built-in scenario (regulation)")
    runner.add_robot_arguments(parser)
    plants = (("kinematic",), ("kinematic", "dynamic-delay1"))
    what = "plants to run each configuration on"
    runner.add_grid_argument(parser, "--plants", *plants, what=what, choices=tuple(PLANT_CHOICES))
    return parser


def _run(args: Any) -> int:
    runner.check_solvers(args.solvers)
    choice = runner.robot_choice(args)
    with runner.usage_checks():
        scenario = load_scenario(args.scenario).with_overrides(**choice.overrides())
    sigmas = [s * 1e-3 for s in args.sigmas_mm]
    configs = configurations(
        args.solvers,
        sigmas,
        args.seeds,
        args.seed,
        args.duration,
        args.scenario,
        plant_choices=args.plants,
        choice=choice,
    )
    sweep = runner.Sweep(run_one, configs, run_key, Row, error_row)
    robot = None if choice.default else choice.label(scenario.task)
    return runner.run_study(sweep, args, partial(write_report, robot=robot), plot)


#: ``main(argv=None) -> int``: run the study (``--help`` lists its flags and exit status).
main = runner.study_entry(build_parser, _run)

if __name__ == "__main__":
    raise SystemExit(runner.run_as_script(__file__))
