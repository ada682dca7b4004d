"""The chapter's circle over a long run: which Γ and k reach sub-millimetre tracking, how fast.

Question (issue 14, item 2): on the chapter's circle (SPEC §3, jaco2, â(0) = a⁰, Ω = [−2, 2]⁶
rad/s, ε = 0.008 s, dt = 1 ms) the error after the first 20 s is millimetres, not the
sub-millimetre the chapter shows, and it keeps falling slowly.  This study measures how it
falls: the RMS of ‖e‖ per 10 s window over **120 s** (``--quick``: 2 s, 0.5 s windows), for the
``exact`` QP solver and the RNN (``rnn``, track use), for Γ = γ I with γ ∈ {0.5, 5, 50} (a decade
apart; 0.5 is the chapter's) and without adaptation (``gamma = 0`` in the CSV: the law ``off``),
and for k ∈ {4, 8, 16} 1/s (8 is the chapter's).

Columns (one row per solver × k × γ):

* ``run_key``, ``status`` (``ok``, ``diverged``: the state went non-finite, the log stops
  there; ``error``), ``message``, ``solver``, ``k``, ``gamma`` (0 = no adaptation),
  ``duration_s``, ``window_s``.
* ``error_rms_windows_m``: RMS of ‖e‖ per window, space-separated; ``error_rms_last_window_m``,
  ``error_max_last_window_m``.
* ``sub_mm_window_end_s``: end of the first window whose RMS is below 1 mm (empty: none);
  ``convergence_time_s``: first time after which ‖e‖ stays below 1 mm to the end of the run.
* ``decay_time_s``: time constant of the windows' RMS, a least-squares fit of log RMS against
  time over the windows after the first (empty when it does not fall); ``fallback_count``.
* ``a_err_excited_initial_m``, ``a_err_excited_final_m``: ‖P(â − a)‖ in the subspace the run
  excited (:func:`rr_toolkit.loop.identifiability.excitation_from_log`), at the start and the end;
  ``smallest_excited_eigenvalue``: of ∫YᵀY dt [1/s]; ``wall_time_s``.

Written into ``--out`` (a folder): ``circle_convergence.csv``, ``.md`` (the answer and the table)
and ``.png`` (window RMS against time, a panel per solver × k).

Run: ``python studies/circle_convergence.py --out results/circle_convergence``.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from rr_toolkit.studies.adaptation import add_run_length_arguments, window_rms

from rr_toolkit import runner
from rr_toolkit.loop.identifiability import excitation_from_log
from rr_toolkit.loop.scenarios import load_scenario, run_scenario
from rr_toolkit.viz.figure_style import pyplot
from rr_toolkit.viz.reporting import markdown_table, save_figure, to_float, write_markdown

__all__ = ["Config", "Row", "configurations", "main", "run_one"]

SOLVERS = ("exact", "rnn")
GAMMAS = (0.0, 0.5, 5.0, 50.0)
KS = (4.0, 8.0, 16.0)
DURATION_S = 120.0
WINDOW_S = 10.0
QUICK_GAMMAS = (0.0, 5.0)
QUICK_KS = (8.0,)
QUICK_DURATION_S = 2.0
QUICK_WINDOW_S = 0.5
#: The chapter's tracking goal [m].
SUB_MM_M = 1e-3


@dataclass(frozen=True)
class Config:
    """One run of the chapter's circle."""

    solver: str
    k: float
    gamma: float  # 0: no adaptation
    duration_s: float
    window_s: float
    #: The robot and task of ``--robot``/``--task`` (no column; in the key when given).
    choice: runner.RobotChoice = dataclasses.field(
        default=runner.OWN_ROBOTS, metadata=runner.NOT_A_COLUMN
    )


@dataclass(frozen=True, kw_only=True)
class Row(Config, runner.RunRow):
    """One run: its configuration, then its measurements (columns: the module docstring)."""

    error_rms_windows_m: str
    error_rms_last_window_m: float
    error_max_last_window_m: float
    sub_mm_window_end_s: float
    convergence_time_s: float
    decay_time_s: float
    fallback_count: int
    a_err_excited_initial_m: float
    a_err_excited_final_m: float
    smallest_excited_eigenvalue: float
    wall_time_s: float


def run_key(config: Config) -> str:
    """Unique key of a configuration (the CSV's first column)."""
    key = f"{config.solver}/k={config.k:g}/gamma={config.gamma:g}/T={config.duration_s:g}"
    return key if config.choice.default else f"{key}/{config.choice.key}"


def configurations(
    solvers: Sequence[str],
    ks: Sequence[float],
    gammas: Sequence[float],
    duration_s: float,
    window_s: float,
    choice: runner.RobotChoice = runner.OWN_ROBOTS,
) -> list[Config]:
    """The grid: solvers × k × γ (on ``choice``'s robot when given)."""
    return [
        Config(solver, float(k), float(gamma), duration_s, window_s, choice)
        for solver, k, gamma in itertools.product(solvers, ks, gammas)
    ]


def decay_time(rms: Sequence[float], window_s: float) -> float:
    """Time constant [s] of ``rms`` per window (log-linear fit after the first); NaN if flat."""
    values = np.asarray(rms[1:], dtype=float)
    if values.size < 2 or np.any(values <= 0):
        return math.nan
    t = window_s * np.arange(values.size)
    slope = np.polyfit(t, np.log(values), 1)[0]
    return float(-1.0 / slope) if slope < 0 else math.nan


def run_one(config: Config) -> Row:
    """Run and measure one configuration (module-level: picklable for worker processes)."""
    scenario = load_scenario("circle").with_overrides(
        **config.choice.overrides(),
        k=config.k,
        duration_s=config.duration_s,
        adapt=config.gamma > 0,
    )
    if config.gamma > 0:
        scenario = scenario.with_overrides(gamma=config.gamma)
    start = time.perf_counter()
    log, summary = run_scenario(scenario, config.solver)
    wall = time.perf_counter() - start
    robot = scenario.build_robot()
    windows = window_rms(log, config.window_s)
    rms = [w[0] for w in windows]
    below = [i for i, value in enumerate(rms) if value < SUB_MM_M]
    excitation = excitation_from_log(log, robot)
    a_true = robot.true_parameters
    _, excited0 = excitation.parameter_errors(robot.nominal_parameters, a_true)
    _, excited_t = excitation.parameter_errors(log.a_hat[-1], a_true)
    conv = summary["convergence_time_s"]
    return runner.config_row(
        Row,
        config,
        status="diverged" if log.diverged else "ok",
        error_rms_windows_m=" ".join(f"{v:.4g}" for v in rms),
        error_rms_last_window_m=rms[-1] if rms else math.nan,
        error_max_last_window_m=windows[-1][1] if windows else math.nan,
        sub_mm_window_end_s=(below[0] + 1) * config.window_s if below else math.nan,
        convergence_time_s=math.nan if conv is None else float(conv),
        decay_time_s=decay_time(rms, config.window_s),
        fallback_count=int(summary["fallback_count"]),
        a_err_excited_initial_m=excited0,
        a_err_excited_final_m=excited_t,
        smallest_excited_eigenvalue=excitation.smallest_excited_eigenvalue,
        wall_time_s=wall,
    )


def error_row(config: Config, key: str, message: str) -> Row:
    """The row of a run that raised: status ``error``, the message, measurements empty."""
    return runner.empty_row(Row, key, message, config, error_rms_windows_m="", fallback_count=0)


# ------------------------------------------------------------------------------ the writer
@dataclass
class TableRow:
    """One run in the Markdown table (lengths in mm)."""

    solver: str
    k: float
    gamma: str
    status: str
    first_window_mm: float
    last_window_mm: float
    last_window_max_mm: float
    sub_mm_window_end_s: float
    convergence_time_s: float
    decay_time_s: float
    fallback_cycles: int
    a_err_excited_final_mm: float


def table(rows: Sequence[dict[str, str]]) -> list[TableRow]:
    """The runs as table rows, in grid order."""
    out = []
    for r in rows:
        windows = [to_float(v) for v in r["error_rms_windows_m"].split()]
        out.append(
            TableRow(
                solver=r["solver"],
                k=to_float(r["k"]),
                gamma="off" if to_float(r["gamma"]) == 0 else r["gamma"],
                status=r["status"],
                first_window_mm=1e3 * windows[0] if windows else math.nan,
                last_window_mm=1e3 * to_float(r["error_rms_last_window_m"]),
                last_window_max_mm=1e3 * to_float(r["error_max_last_window_m"]),
                sub_mm_window_end_s=to_float(r["sub_mm_window_end_s"]),
                convergence_time_s=to_float(r["convergence_time_s"]),
                decay_time_s=to_float(r["decay_time_s"]),
                fallback_cycles=int(to_float(r["fallback_count"])),
                a_err_excited_final_mm=1e3 * to_float(r["a_err_excited_final_m"]),
            )
        )
    return out


def answer(rows: Sequence[TableRow]) -> list[str]:
    """Which (solver, k, Γ) reach sub-millimetre tracking, and how fast."""
    reached = [r for r in rows if r.status == "ok" and r.last_window_max_mm < SUB_MM_M * 1e3]
    lines = ["## Answer", ""]
    if not reached:
        lines.append("No configuration keeps ‖e‖ below 1 mm over its last window.")
    else:
        lines.append("Below 1 mm over the whole last window (max of ‖e‖), fastest first:")
        for r in sorted(reached, key=lambda r: _sort_time(r.convergence_time_s)):
            lines.append(
                f"- `{r.solver}`, k = {r.k:g}, Γ = {r.gamma}: ‖e‖ < 1 mm for good from "
                f"t = {r.convergence_time_s:.3g} s; last-window RMS {r.last_window_mm:.3g} mm"
            )
    for solver in dict.fromkeys(r.solver for r in rows):
        chapter = [r for r in rows if r.solver == solver and r.k == 8 and r.gamma == "0.5"]
        for r in chapter:
            lines.append(
                f"- The chapter's set-up (`{solver}`, k = 8, Γ = 0.5 I): RMS "
                f"{r.first_window_mm:.3g} mm in the first window, {r.last_window_mm:.3g} mm "
                f"in the last; fitted decay time {r.decay_time_s:.3g} s."
            )
    groups = {
        "Not ok (diverged or failed)": [r for r in rows if r.status != "ok"],
        "Lost the path (last window's RMS above the first's)": [
            r for r in rows if r.last_window_mm > r.first_window_mm
        ],
    }
    for title, members in groups.items():
        if members:
            lines.append(
                f"- {title}: "
                + ", ".join(
                    f"`{r.solver}` k={r.k:g} Γ={r.gamma} ({r.fallback_cycles} fallback cycles)"
                    for r in members
                )
            )
    return lines


def _sort_time(value: float) -> float:
    return math.inf if math.isnan(value) else value


def write_report(out: Path, rows: Sequence[dict[str, str]], robot: str | None = None) -> Path:
    """``circle_convergence.md`` next to the CSV: the answer and the table.

    ``robot``: the robot and task ``--robot`` chose, named in the title (``None``: the JACO2).
    """
    runs = table(rows)
    durations = ", ".join(sorted({r["duration_s"] for r in rows}))
    lines = [
        "# The chapter's circle over a long run" + ("" if robot is None else f" on {robot}"),
        "",
        f"{len(rows)} runs of {durations} s (set-up in the study's docstring); RMS of ‖e‖ per "
        f"{', '.join(sorted({r['window_s'] for r in rows}))} s window.",
        "",
        *answer(runs),
        "",
        markdown_table(runs, [f.name for f in dataclasses.fields(TableRow)]),
    ]
    return write_markdown(out, lines, "circle convergence", rows)


def plot(out: Path, rows: Sequence[dict[str, str]]) -> Path:
    """``circle_convergence.png``: window RMS against time, a panel per solver × k."""
    plt = pyplot()
    solvers = list(dict.fromkeys(r["solver"] for r in rows))
    ks = list(dict.fromkeys(r["k"] for r in rows))
    fig, axes = plt.subplots(
        len(solvers), len(ks), figsize=(4 * len(ks), 3.2 * len(solvers)), squeeze=False
    )
    for r in rows:
        windows = [to_float(v) for v in r["error_rms_windows_m"].split()]
        if not windows:
            continue
        ax = axes[solvers.index(r["solver"]), ks.index(r["k"])]
        t = to_float(r["window_s"]) * np.arange(1, len(windows) + 1)
        label = "off" if to_float(r["gamma"]) == 0 else f"Γ = {r['gamma']}"
        ax.semilogy(t, np.maximum(windows, 1e-9), "o-", ms=3, label=label)
        ax.set_title(f"{r['solver']}, k = {to_float(r['k']):g}")
    for ax in axes.flat:
        ax.axhline(SUB_MM_M, color="k", lw=0.8, ls="--")
        ax.set_xlabel("end of window [s]")
        ax.legend(fontsize=7)
    for ax in axes[:, 0]:
        ax.set_ylabel("error RMS per window [m]")
    return save_figure(fig, out.with_suffix(".png"))


def build_parser() -> runner.StudyParser:
    """The study's command line (the shared study flags plus the grid's)."""
    parser = runner.study_parser("circle_convergence", __doc__, "results/circle_convergence")
    runner.add_grid_argument(parser, "--solvers", SOLVERS, SOLVERS)
    gamma, k = runner.non_negative_float, runner.positive_float
    runner.add_grid_argument(parser, "--gammas", GAMMAS, QUICK_GAMMAS, gamma, "γ values, 0 = off")
    runner.add_grid_argument(parser, "--ks", KS, QUICK_KS, k, "position gains k [1/s]")
    add_run_length_arguments(parser, (DURATION_S, QUICK_DURATION_S), (WINDOW_S, QUICK_WINDOW_S))
    runner.add_robot_arguments(parser)
    return parser


def _run(args: Any) -> int:
    runner.check_solvers(args.solvers)
    choice = runner.robot_choice(args)
    configs = configurations(args.solvers, args.ks, args.gammas, args.duration, args.window, choice)
    sweep = runner.Sweep(run_one, configs, run_key, Row, error_row)
    robot = None if choice.default else choice.label(load_scenario("circle").task)
    return runner.run_study(sweep, args, partial(write_report, robot=robot), plot)


#: ``main(argv=None) -> int``: run the study (``--help`` lists its flags and exit status).
main = runner.study_entry(build_parser, _run)

if __name__ == "__main__":
    raise SystemExit(runner.run_as_script(__file__))
