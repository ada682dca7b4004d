"""Reproduce the chapter's Sect. 2.4 for every solver, side by side.

Question: do the chapter's claims (regulation and circle converge in ≈ 0.5 s; square-corner error
peaks ≈ [4e-3, 2e-3, 1.5e-3] m; u never leaves Ω; u saturates at the start of regulation) hold
for the RNN — and for every discrete QP solver and the JMPI/DLS baselines — on the same closed
loop?

Writes into ``--out``:

* ``summary.csv`` — the study's results file (:mod:`rr_toolkit.runner.sweep`: ``--resume``,
  ``--overwrite``, the folder lock): one row per scenario × solver (:class:`SummaryRow`; units
  in the column names: ``_s`` seconds, ``_m`` metres, ``_rad_s`` rad/s, ``_us``
  microseconds), with the settings the run used and every measurement the claims and the
  report need (computed from all cycles in the worker).  A run that raises becomes a row with
  ``status = error`` and the message.
* ``claims.csv`` — claim, chapter value, measured value per solver, verdict (:class:`ClaimRow`).
* ``runs/SCENARIO-SOLVER.csv`` — the per-cycle logs (columns: ``SimulationLog.columns``).
* ``figures/`` — per scenario, the chapter-style panels for the RNN and ``exact`` (Figs
  2.3–2.5, drawn by the worker from the full log) and ``SCENARIO-comparison.png`` across
  controllers (from runs/*.csv): ‖e(t)‖ and max |u| (identical trajectories drawn once), the
  time per cycle as box plots (first call apart) and accuracy against time.
* ``report.md`` — the answer first (claim × controller matrix, ranking, recommendation, link
  to a solver comparison in the folder), then the set-up as the runs recorded it, the results
  per scenario, the figures, and a sentence for every disagreement saying what the
  measurement shows and which setting explains it (:mod:`chapter_report`).

``--quick``: :data:`QUICK_SOLVERS`, :data:`QUICK_DURATION_S` s runs.

``--robot NAME|FILE.urdf`` (with ``--frame``, ``--lock-joint``) and ``--task position|pose``:
the same scenarios, relative to that robot, on that robot and task; the report's title names
them and the run keys end in ``robot=.../task=...`` (without the flags: the JACO2, as above).

Run: ``python studies/reproduce_chapter.py --out results`` (same as ``rr-toolkit reproduce``).
"""

from __future__ import annotations

import csv
import dataclasses
import importlib.util
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from rr_toolkit.studies.chapter_report import write_reproduction_report

from rr_toolkit import runner
from rr_toolkit.loop.plant import PLANTS
from rr_toolkit.loop.scenarios import CHAPTER_SCENARIOS, Scenario, load_scenario, run_scenario
from rr_toolkit.loop.simulator import SimulationLog
from rr_toolkit.qp.solver import available_solvers, get_solver
from rr_toolkit.viz.reporting import row_from_csv, to_float, write_rows

__all__ = [
    "ClaimRow",
    "Config",
    "OUTPUTS",
    "SummaryRow",
    "build_parser",
    "claim_rows",
    "configurations",
    "main",
    "run_key",
    "run_one",
    "solvers_to_run",
]

SCENARIOS = CHAPTER_SCENARIOS
#: ``--quick``: these solvers (those installed), runs of this length [s].
QUICK_SOLVERS = ("rnn", "exact", "jmpi")
QUICK_DURATION_S = 0.5
CHAPTER_CONVERGENCE_S = 0.5
CHAPTER_SQUARE_PEAKS_M = (4e-3, 2e-3, 1.5e-3)
#: "about 0.5 s" is read as 0.25–0.75 s; "peaks about [...]" as each axis within a factor 2.
CONVERGENCE_AGREE_S = (0.25, 0.75)
PEAK_AGREE_FACTOR = 2.0
#: u counts as inside Ω when no component exceeds a bound by more than this [rad/s].
BOX_TOL_RAD_S = 1e-9
#: "u saturates at the start": max |u_i| over t ≤ this [s] reaches 99.9 % of the bound.
SATURATION_WINDOW_S = 0.2
#: σ_min(Ĵ) is sampled at this many cycles over the first DIAGNOSTIC_WINDOW_S [s].
DIAGNOSTIC_WINDOW_S = 2.0
DIAGNOSTIC_SAMPLES = 50


@dataclass(frozen=True)
class Config:
    """One scenario × solver run (plain values: picklable for worker processes).

    Attributes:
        scenario, solver: built-in scenario and registry name.
        duration_s, noise_std_m, seed: the simulation settings of the run.
        csv_every: keep every k-th cycle in runs/*.csv.
        figure: draw the chapter's panels of this run (no column).
        out: the output folder (no column: the rows name files relative to it).
        plant: ``kinematic`` (the chapter's), ``dynamic`` (rr_toolkit.loop.plant.DynamicPlant) or
            ``mujoco`` (rr_toolkit.loop.mujoco_plant.MujocoPlant).
        choice: the robot and task of ``--robot/--frame/--lock-joint/--task`` (no column:
            the ``robot`` column names the robot; in the run key when given).
    """

    scenario: str
    solver: str
    duration_s: float
    noise_std_m: float
    seed: int
    csv_every: int
    figure: bool = dataclasses.field(default=False, metadata=runner.NOT_A_COLUMN)
    out: str = dataclasses.field(default=".", metadata=runner.NOT_A_COLUMN)
    plant: str = "kinematic"
    choice: runner.RobotChoice = dataclasses.field(
        default=runner.OWN_ROBOTS, metadata=runner.NOT_A_COLUMN
    )

    def build(self) -> Scenario:
        """The scenario with this run's settings (and the robot and task of ``--robot``)."""
        return load_scenario(self.scenario).with_overrides(
            **self.choice.overrides(),
            duration_s=self.duration_s,
            noise_std_m=self.noise_std_m,
            seed=self.seed,
            plant=self.plant,
        )


@dataclass(frozen=True, kw_only=True)
class SummaryRow(Config, runner.RunRow):
    """One scenario × solver run: its configuration, the settings it ran with, its measurements.

    (All cycles; a row read back from ``summary.csv`` has ``figure`` and ``out`` at their
    defaults: they are no columns.)
    """

    settings: str
    adapt: bool
    robot: str
    dt_s: float
    k: float
    gamma: str
    epsilon_s: float
    speed_limit_rad_s: float
    theta0_rad: str
    a_hat0: str
    cycles: int
    convergence_time_s: float
    error_rms_last_half_m: float
    error_max_last_half_m: float
    peak_e_x_m: float
    peak_e_y_m: float
    peak_e_z_m: float
    max_abs_u_rad_s: float
    early_max_abs_u_rad_s: float
    max_box_violation_rad_s: float
    time_outside_omega_s: float
    max_equality_residual_m_s: float
    max_dist_to_exact_rad_s: float
    fallback_count: int
    e0_m: float
    model_mismatch_m_s: float
    max_xd_jump_m_s: float
    sigma_min_0: float
    sigma_min_median_2s: float
    final_a_hat_m: str
    median_step_time_us: float
    p95_step_time_us: float
    median_solve_time_us: float
    wall_time_s: float
    csv: str


@dataclass
class ClaimRow:
    """One chapter claim measured for one solver; ``claim_id`` names the kind of claim."""

    claim_id: str
    claim: str
    scenario: str
    solver: str
    chapter_value: str
    measured_value: str
    verdict: str
    rule: str
    plant: str = "kinematic"


def solvers_to_run(requested: Sequence[str] | None = None, quick: bool = False) -> list[str]:
    """``requested`` (each checked: unknown or uninstalled is an error), or the default list.

    The default: the RNN first, then every available discrete solver and baseline
    (``quick``: those of :data:`QUICK_SOLVERS` that are installed).
    """
    if requested:
        for name in requested:
            get_solver(name)  # unknown or not installed: fails here, before any run
        return list(dict.fromkeys(requested))
    names = available_solvers()
    if quick:
        names = [n for n in QUICK_SOLVERS if n in names]
    if not names:
        raise runner.UsageError("no solver is installed ('rr-toolkit solvers' lists them)")
    return ["rnn", *[n for n in names if n != "rnn"]] if "rnn" in names else names


def panel_solvers(solvers: Sequence[str]) -> list[str]:
    """The solvers whose runs get the chapter's panels: the RNN and exact (else the first)."""
    return [s for s in ("rnn", "exact") if s in solvers] or list(solvers[:1])


def run_key(config: Config) -> str:
    """``SCENARIO/SOLVER/T=../noise=../seed=..``: the settings that make the run."""
    key = (
        f"{config.scenario}/{config.solver}/T={config.duration_s:g}/"
        f"noise={config.noise_std_m:g}/seed={config.seed}"
    )
    key = key if config.plant == "kinematic" else f"{key}/plant={config.plant}"
    return key if config.choice.default else f"{key}/{config.choice.key}"


def configurations(
    out: Path,
    solvers: Sequence[str],
    scenarios: Sequence[str],
    duration_s: float | None,
    noise_std_m: float,
    seed: int,
    csv_every: int,
    figures: bool,
    plants: Sequence[str] = ("kinematic",),
    choice: runner.RobotChoice = runner.OWN_ROBOTS,
) -> list[Config]:
    """Plant × scenario × solver; the runs of :func:`panel_solvers` draw the chapter's panels."""
    shown = panel_solvers(solvers)
    configs = []
    for plant in plants:
        for name in scenarios:
            duration = duration_s or load_scenario(name).duration_s
            configs += [
                Config(
                    name,
                    s,
                    duration,
                    noise_std_m,
                    seed,
                    csv_every,
                    figures and s in shown,
                    str(out.absolute()),  # workers elsewhere (Dask) need no working directory
                    plant,
                    choice,
                )
                for s in solvers
            ]
    return configs


# ------------------------------------------------------------------------------ the worker
def _sigma_min(scenario: Scenario, log: SimulationLog) -> tuple[float, float]:
    """σ_min(Ĵ) at the first cycle and its median over the first DIAGNOSTIC_WINDOW_S."""
    robot = scenario.build_robot()
    estimate = robot.model(robot.nominal_parameters)
    index = np.flatnonzero(log.t <= DIAGNOSTIC_WINDOW_S)
    index = index[np.linspace(0, index.size - 1, min(DIAGNOSTIC_SAMPLES, index.size)).astype(int)]
    sigmas = []
    for k in index:
        estimate.set_parameters(log.a_hat[k])
        sigmas.append(np.linalg.svd(estimate.jacobian(log.theta[k]), compute_uv=False)[-1])
    return float(sigmas[0]), float(np.median(sigmas))


def _measurements(scenario: Scenario, log: SimulationLog) -> dict[str, float]:
    """What the claims and the report need beyond the run's summary (from all cycles)."""
    if log.cycles < 2:
        return {}
    xdot = np.diff(log.x, axis=0) / scenario.dt_s
    half = log.t[:-1] >= log.t[-1] / 2
    early = log.t <= SATURATION_WINDOW_S
    b0, j_hat_u = log.b0[:, :3], log.J_hat_u[:, :3]  # the position rows (a pose task has 6)
    xd_dot = b0 - scenario.k * log.e  # ẋ_d (ρ = 1)
    sigma0, sigma_median = _sigma_min(scenario, log)
    return {
        "e0_m": float(np.linalg.norm(log.e[0])),
        "early_max_abs_u_rad_s": float(np.abs(log.u[early]).max()),
        "speed_limit_rad_s": float(np.min(log.ub[0])),
        "model_mismatch_m_s": float(
            np.mean(np.linalg.norm(xdot[half] - j_hat_u[:-1][half], axis=1))
        ),
        "max_xd_jump_m_s": float(np.linalg.norm(np.diff(xd_dot, axis=0), axis=1).max()),
        "sigma_min_0": sigma0,
        "sigma_min_median_2s": sigma_median,
    }


def _settings_columns(scenario: Scenario) -> dict[str, Any]:
    gamma = scenario.gamma
    robot = scenario.build_robot()
    theta0 = robot.default_theta if scenario.theta0_rad is None else scenario.theta0_rad
    a_hat0 = scenario.a_hat0
    return {
        "robot": scenario.robot_name,
        "dt_s": scenario.dt_s,
        "k": scenario.k,
        "gamma": f"{gamma:g} I" if isinstance(gamma, (int, float)) else str(list(gamma)),
        "epsilon_s": scenario.epsilon_s,
        "theta0_rad": ", ".join(f"{v:g}" for v in theta0),
        "a_hat0": f"the {a_hat0!r} set" if isinstance(a_hat0, str) else str(list(a_hat0)),
        "adapt": scenario.adapt,
    }


def summary_row(
    config: Config, scenario: Scenario, summary: dict[str, Any], log: SimulationLog, csv: str
) -> SummaryRow:
    """Turn a run's summary and log into a table row."""
    peaks = summary["peak_abs_error_after_transient_m"] or [math.nan] * 3
    measured: dict[str, Any] = dict.fromkeys(_MEASURED, math.nan)
    measured.update(_measurements(scenario, log))
    measured.update(
        (name, to_float(summary[name]))
        for name in (
            "convergence_time_s",
            "error_rms_last_half_m",
            "error_max_last_half_m",
            "max_abs_u_rad_s",
            "max_box_violation_rad_s",
            "time_outside_omega_s",
            "max_equality_residual_m_s",
            "max_dist_to_exact_rad_s",
            "median_step_time_us",
            "p95_step_time_us",
            "median_solve_time_us",
            "wall_time_s",
        )
    )
    return runner.config_row(
        SummaryRow,
        config,
        status="diverged" if summary["diverged"] else "ok",
        settings=summary.get("solver_settings", ""),
        cycles=summary["cycles"],
        peak_e_x_m=peaks[0],
        peak_e_y_m=peaks[1],
        peak_e_z_m=peaks[2],
        fallback_count=summary["fallback_count"],
        final_a_hat_m=";".join(f"{v:.5f}" for v in summary["final_a_hat_m"] or []),
        csv=csv,
        **_settings_columns(scenario),
        **measured,
    )


_MEASURED = (
    "e0_m",
    "early_max_abs_u_rad_s",
    "speed_limit_rad_s",
    "model_mismatch_m_s",
    "max_xd_jump_m_s",
    "sigma_min_0",
    "sigma_min_median_2s",
)


def run_one(config: Config) -> SummaryRow:
    """One scenario × solver run: its per-cycle CSV, its panels, its row (picklable)."""
    scenario = config.build()
    log, summary = run_scenario(scenario, config.solver, record_accuracy=True)
    out = Path(config.out)
    stem = f"{scenario.name}-{config.solver.replace(':', '_')}"
    if config.plant != "kinematic":
        stem += f"-{config.plant}"
    path = log.write_csv(out / "runs" / f"{stem}.csv", every=config.csv_every)
    if config.figure and log.cycles:
        from rr_toolkit.viz.plotting import plot_run

        robot = scenario.build_robot()
        plot_run(
            log,
            robot,
            out / "figures" / f"{stem}.png",
            f"{scenario.name}: {config.solver} (cf. the chapter's Figs 2.3-2.5)",
        )
        if importlib.util.find_spec("meshcat") is not None:  # the viz extra
            from rr_toolkit.viz.animation import mesh_source, write_animation

            write_animation(
                log,
                robot,
                out / "figures" / f"{stem}.html",
                title=f"{scenario.name}: {config.solver}",
                **mesh_source(scenario.robot),  # a robot by path: its URDF's meshes
            )
    return summary_row(config, scenario, summary, log, str(path.relative_to(out)))


def error_row(config: Config, key: str, message: str) -> SummaryRow:
    """The row of a run that raised: status error and the message, measurements empty."""
    values = {
        "settings": "",
        "robot": "",
        "gamma": "",
        "theta0_rad": "",
        "a_hat0": "",
        "cycles": 0,
        "fallback_count": 0,
        "final_a_hat_m": "",
        "csv": "",
    }
    return runner.empty_row(SummaryRow, key, message, config, **values)


# ------------------------------------------------------------------------------ the claims
def claim_rows(row: SummaryRow) -> Iterator[ClaimRow]:
    """The chapter's claims that concern this row's scenario, measured on this run.

    Runs on the dynamic plant say so in the claim's text and ``plant`` column, so their
    verdicts are grouped apart from the chapter's kinematic plant.
    """
    for claim in _claims(row):
        if row.plant == "kinematic":
            yield claim
        else:
            yield dataclasses.replace(
                claim, claim=f"{claim.claim} [{row.plant} plant]", plant=row.plant
            )


def _claims(row: SummaryRow) -> Iterator[ClaimRow]:
    if row.status == "error":
        return
    lo, hi = CONVERGENCE_AGREE_S
    if row.scenario in ("regulation", "circle"):
        t = row.convergence_time_s
        yield ClaimRow(
            "convergence",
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
            "corner_peaks",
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
        "inside_omega",
        f"{row.scenario}: u never leaves Omega",
        row.scenario,
        row.solver,
        "0 rad/s",
        f"{row.max_box_violation_rad_s:.2e} rad/s",
        "agrees" if row.max_box_violation_rad_s <= BOX_TOL_RAD_S else "disagrees",
        f"max box violation <= {BOX_TOL_RAD_S} rad/s at every cycle",
    )
    if row.scenario == "regulation":
        peak, limit = row.early_max_abs_u_rad_s, row.speed_limit_rad_s
        yield ClaimRow(
            "saturation",
            "regulation: u saturates at the start",
            row.scenario,
            row.solver,
            "|u_i| reaches the limit",
            f"max |u| in first {SATURATION_WINDOW_S} s = {peak:.3f} rad/s (limit {limit:g})",
            "agrees" if peak >= 0.999 * limit else "disagrees",
            f"max |u_i| over t <= {SATURATION_WINDOW_S} s reaches 99.9 % of the speed limit",
        )


# ------------------------------------------------------------------------------ the writer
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


def _figures(folder: Path, rows: Sequence[SummaryRow]) -> dict[str, list[str]]:
    """Per scenario: the panels the workers drew, and the comparison across solvers."""
    from rr_toolkit.viz.plotting import plot_comparison

    figures: dict[str, list[str]] = {}
    for scenario in dict.fromkeys(r.scenario for r in rows):
        ran = [r for r in rows if r.scenario == scenario and r.status != "error"]
        if not ran:
            continue
        shown = panel_solvers([r.solver for r in rows if r.scenario == scenario])
        stems = [f"{scenario}-{r.solver.replace(':', '_')}" for r in ran if r.solver in shown]
        panels = [f"figures/{s}.png" for s in stems if (folder / "figures" / f"{s}.png").exists()]
        logs = {r.solver: read_run(folder / r.csv) for r in ran if (folder / r.csv).is_file()}
        path = folder / "figures" / f"{scenario}-comparison.png"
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
) -> Path:
    """claims.csv, the comparison figures and report.md from summary.csv's rows.

    ``robot``: the label of the robot and task ``--robot`` chose (the report's title says it).
    """
    folder = results.parent
    rank = {key: i for i, key in enumerate(order)}
    rows = sorted(
        (row_from_csv(SummaryRow, r) for r in table), key=lambda r: rank.get(r.run_key, -1)
    )
    claims = [c for row in rows for c in claim_rows(row)]
    write_rows(folder / "claims.csv", claims, ClaimRow)
    shown = _figures(folder, rows) if figures else {}
    firsts = first_call_times(folder, rows)
    report = write_reproduction_report(
        folder / "report.md", rows, claims, shown, firsts, robot=robot
    )
    if importlib.util.find_spec("markdown") is not None:  # the viz extra
        from rr_toolkit.viz.html_report import write_html_report

        write_html_report(report)
    return report


#: Every file and folder the study writes in --out besides summary.csv (checked before it runs).
OUTPUTS = ("claims.csv", "report.md", "report.html", "runs/", "figures/")


# -------------------------------------------------------------------------------- the CLI
def build_parser() -> runner.StudyParser:
    """The study's command line (also ``rr-toolkit reproduce``)."""
    parser = runner.StudyParser(
        prog="reproduce_chapter",
        description=__doc__.split("\n\n")[0] + " Writes summary.csv, claims.csv, runs/, "
        "figures/ and report.md into --out.",
    )
    runner.add_study_arguments(parser, "results")
    parser.add_argument("--solvers", nargs="+", help="solver names (default: rnn + all available)")
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), help="scenarios")
    runner.add_robot_arguments(parser)
    runner.add_duration_argument(parser, None, QUICK_DURATION_S)
    parser.add_argument(
        "--noise", type=runner.non_negative_float, default=0.0, help="measurement noise std [m] (0)"
    )
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument(
        "--plant",
        nargs="+",
        choices=PLANTS,
        default=["kinematic"],
        help="plants to run every scenario on: kinematic (default, the chapter's) and/or "
        "dynamic (Pinocchio) or mujoco (MuJoCo), the true arm's dynamics under the "
        "computed-torque joint servo (a set of rows per plant, its claims marked "
        "'[dynamic plant]' / '[mujoco plant]')",
    )
    parser.add_argument(
        "--csv-every",
        type=runner.positive_int,
        default=10,
        help="write every k-th cycle to runs/*.csv (default 10; summaries use every cycle)",
    )
    return parser


def check_settings(scenario: Scenario) -> None:
    """Raise (before any run) if a scenario's settings cannot make a run of one cycle or more."""
    scenario.simulation_config()
    scenario.controller_config()
    if scenario.duration_s < scenario.dt_s:
        raise runner.UsageError(
            f"--duration {scenario.duration_s:g} s is shorter than one control period "
            f"({scenario.dt_s:g} s)"
        )


def _run(args: Any) -> int:
    choice = runner.robot_choice(args)
    with runner.usage_checks():
        solvers = solvers_to_run(args.solvers, args.quick)
        for name in args.scenarios:
            load_scenario(name)  # unknown names fail here, before any run
        configs = configurations(
            Path(args.out),
            solvers,
            list(dict.fromkeys(args.scenarios)),
            args.duration,
            args.noise,
            args.seed,
            args.csv_every,
            not args.no_figures,
            list(dict.fromkeys(args.plant)),
            choice,
        )
        for config in configs[:: len(solvers)]:  # one per scenario: its settings checked now
            check_settings(config.build())
    sweep = runner.Sweep(run_one, configs, run_key, SummaryRow, error_row, name="summary")
    write = partial(
        write_outputs,
        order=[run_key(c) for c in configs],
        figures=not args.no_figures,
        robot=None if choice.default else choice.label(configs[0].build().task),
    )
    return runner.run_study(sweep, args, write, lambda results, rows: None, outputs=OUTPUTS)


#: ``main(argv=None) -> int``: run the study (``--help`` lists its flags and exit status).
main = runner.study_entry(build_parser, _run)

if __name__ == "__main__":
    raise SystemExit(runner.run_as_script(__file__))
