"""RNN time scales: what ε, the integrator and the control period do to the RNN controller.

Question: the chapter's network (2.12a,b) is a continuous-time system with time constant ε,
integrated numerically once per control period dt with some step h.  How do ε, the integrator
(explicit Euler, Heun, RK4), the ratio h/ε and dt change the closed loop's tracking error, the
per-cycle cost, and whether the integration is stable at all — and how does that compare with
an exact QP solve every period on the same scenario?

Grid (full form), on the chapter's ``circle`` and ``regulation`` (20 s, k = 8, Γ = 0.5 I,
Ω = [−2, 2]⁶ rad/s, â(0) = a⁰ — everything the chapter's except the swept settings):

* ε ∈ {0.0003, 0.0004, 0.0005, 0.001, 0.002, 0.004, 0.008, 0.016, 0.032} s, each integrator;
* at dt = 1 ms: s = 1, 2, 4, 8 integration steps per period (h = dt/s, so h/ε = dt/(s ε));
* with one step per period (h = dt): dt ∈ {0.5, 2, 4} ms.

In track use the RNN integrates exactly one control period per call, so h ≤ dt always; h/ε
above the stability bound is reached with small ε (0.0003–0.0005 s at dt = 1 ms) or a long
period.  One ``exact`` reference row per scenario × dt (``solver = exact``) runs the exact QP
controller on the same closed loop; its error is also copied into every RNN row
(``exact_*`` columns).

**Stability.**  ``bound_h_over_eps`` is the smallest over the run (every 500th cycle and the
first) of :func:`rr_toolkit.solvers.rnn.max_stable_step` for the Ĵ the network saw, divided by
ε — the linearised bound (Euler/Heun: 2 when σ_max(Ĵ) < ½, RK4: ≈ 2.785).  ``predicted`` is
``stable`` / ``marginal`` (|h/ε / bound − 1| < 1e-6: on the bound, where the null-space mode
neither grows nor decays) / ``unstable``.  Measured, kept apart because they are different
failures: ``nonfinite`` (the state overflowed and the run stopped); ``integration_diverged`` =
nonfinite, or the applied u left Ω by more than 1 rad/s (half the box; a stable network leaves
it only by an integration error ≪ that) — this is what the bound predicts; ``lost_track`` =
max ‖e‖ over the last half ≥ ‖e(0)‖ (the closed loop made no progress at all: with a slow
network, ε = 0.032 s on the circle, the arm loses the path although the integration is fine);
``diverged`` = either.

Columns (``_s`` seconds, ``_m`` metres, ``_rad_s`` rad/s, ``_us`` microseconds):

* ``run_key``, ``status`` (``ok`` / ``diverged`` (integration) / ``lost_track`` / ``error``),
  ``message``.
* ``scenario``, ``solver`` (``rnn`` or the ``exact`` reference), ``integrator``, ``epsilon_s``
  (ε), ``dt_s`` (control period), ``steps_per_period`` (s), ``step_s`` (h = dt/s),
  ``h_over_eps``, ``bound_h_over_eps``, ``bound_step_s`` (= bound · ε), ``predicted``,
  ``nonfinite``, ``integration_diverged``, ``lost_track``, ``diverged``, ``cycles_run``
  (control periods simulated before a stop).
* ``convergence_time_s`` (‖e‖ < 1 mm from then on; empty if never), ``error_rms_last_half_m``
  and ``error_max_last_half_m`` (‖e‖ over t ≥ T/2), ``max_abs_u_rad_s``,
  ``max_box_violation_rad_s``.
* ``median_solve_time_us``: the per-cycle cost, median solver time per control period (all s
  steps); ``median_step_time_us``: the whole controller step.
* ``exact_convergence_time_s``, ``exact_error_rms_last_half_m``, ``exact_error_max_last_half_m``:
  the exact-QP controller on the same scenario and dt; ``error_rms_ratio_to_exact``.
* ``wall_time_s``: of this run.

Written into ``--out``: ``rnn_timescale.csv`` (the rows), ``rnn_timescale.md`` (stability
check, error and cost per ε) and ``rnn_timescale.png`` (error and cost against ε per
integrator, exact reference dashed).

Run: ``python studies/rnn_timescale.py --workers 2 --out results/rnn_timescale``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from rr_toolkit.solvers.rnn import INTEGRATORS, max_stable_step

from rr_toolkit import runner
from rr_toolkit.loop.scenarios import Scenario, load_scenario, run_scenario
from rr_toolkit.loop.simulator import SimulationLog
from rr_toolkit.viz.figure_style import pyplot
from rr_toolkit.viz.reporting import (
    markdown_table,
    row_from_csv,
    save_figure,
    to_float,
    write_markdown,
)

SCENARIOS = ("circle", "regulation")
EPSILONS_S = (
    0.0003,
    0.00035,
    0.0004,
    0.00045,
    0.0005,
    0.0007,
    0.001,
    0.0014,
    0.002,
    0.0028,
    0.004,
    0.0056,
    0.008,
    0.011,
    0.016,
    0.023,
    0.032,
)
BASE_DT_S = 1e-3
STEPS_PER_PERIOD = (1, 2, 4, 8)
OTHER_DT_S = (0.5e-3, 2e-3, 4e-3)
DURATION_S = 20.0
#: The --quick grid: regulation only, Euler and RK4, ε on both sides of the bound, 1 s.
QUICK_SCENARIOS = ("regulation",)
QUICK_INTEGRATORS = ("euler", "rk4")
QUICK_EPSILONS_S = (0.0004, 0.008)
QUICK_STEPS_PER_PERIOD = (1, 2)
QUICK_OTHER_DT_S = (2e-3,)
QUICK_DURATION_S = 1.0
#: u further than this outside Ω counts as a diverged network [rad/s].
DIVERGED_BOX_VIOLATION_RAD_S = 1.0
#: |h/ε / bound − 1| below this is "marginal".
MARGINAL_RTOL = 1e-6
#: The stability bound is evaluated on Ĵ every this many cycles (and at the first).
BOUND_EVERY = 500


@dataclass(frozen=True)
class Config:
    """One closed-loop run: an RNN setting, or the exact reference (``solver = exact``)."""

    scenario: str
    solver: str
    integrator: str
    epsilon_s: float
    dt_s: float
    steps_per_period: int
    #: The run length (the report states it) and the seed: the same in every run, no columns.
    duration_s: float = dataclasses.field(metadata=runner.NOT_A_COLUMN)
    seed: int = dataclasses.field(default=0, metadata=runner.NOT_A_COLUMN)
    #: The robot and task of ``--robot``/``--task`` (no column; in the key when given).
    choice: runner.RobotChoice = dataclasses.field(
        default=runner.OWN_ROBOTS, metadata=runner.NOT_A_COLUMN
    )


@dataclass(frozen=True, kw_only=True)
class Row(Config, runner.RunRow):
    """One run: its configuration, then its measurements (see the module docstring)."""

    step_s: float
    h_over_eps: float
    bound_h_over_eps: float
    bound_step_s: float
    predicted: str
    nonfinite: bool
    integration_diverged: bool
    lost_track: bool
    diverged: bool
    cycles_run: int
    convergence_time_s: float
    error_rms_last_half_m: float
    error_max_last_half_m: float
    max_abs_u_rad_s: float
    max_box_violation_rad_s: float
    median_solve_time_us: float
    median_step_time_us: float
    exact_convergence_time_s: float
    exact_error_rms_last_half_m: float
    exact_error_max_last_half_m: float
    error_rms_ratio_to_exact: float
    wall_time_s: float


def run_key(config: Config) -> str:
    """Unique key of a configuration (the CSV's first column)."""
    if config.solver == "exact":
        key = f"{config.scenario}/exact/dt={config.dt_s:g}/T={config.duration_s:g}"
    else:
        key = (
            f"{config.scenario}/rnn/{config.integrator}/eps={config.epsilon_s:g}/"
            f"dt={config.dt_s:g}/s={config.steps_per_period}/T={config.duration_s:g}"
        )
    return key if config.choice.default else f"{key}/{config.choice.key}"


def configurations(
    scenarios: Sequence[str],
    integrators: Sequence[str],
    epsilons: Sequence[float],
    steps: Sequence[int],
    other_dt: Sequence[float],
    duration_s: float,
    seed: int = 0,
    choice: runner.RobotChoice = runner.OWN_ROBOTS,
) -> list[Config]:
    """Exact references first (scenario × dt), then the RNN grid (see the module docstring)."""
    dts = [BASE_DT_S, *other_dt]
    configs = [
        Config(sc, "exact", "", math.nan, dt, 1, duration_s, seed, choice)
        for sc in scenarios
        for dt in dts
    ]
    for sc in scenarios:
        for integ in integrators:
            for eps in epsilons:
                configs += [
                    Config(sc, "rnn", integ, eps, BASE_DT_S, s, duration_s, seed, choice)
                    for s in steps
                ]
                configs += [
                    Config(sc, "rnn", integ, eps, dt, 1, duration_s, seed, choice)
                    for dt in other_dt
                ]
    return configs


@functools.lru_cache(maxsize=64)
def exact_reference(
    scenario: str,
    dt_s: float,
    duration_s: float,
    seed: int,
    choice: runner.RobotChoice = runner.OWN_ROBOTS,
) -> dict[str, Any]:
    """The exact-QP controller on the same closed loop (cached per worker process)."""
    sc = load_scenario(scenario).with_overrides(
        **choice.overrides(), dt_s=dt_s, duration_s=duration_s, seed=seed
    )
    start = time.perf_counter()
    log, summary = run_scenario(sc, "exact")
    summary["wall_s"] = time.perf_counter() - start
    return summary


def _measured(summary: dict[str, Any]) -> dict[str, Any]:
    """The columns every row takes from a run's summary."""
    names = (
        "convergence_time_s",
        "error_rms_last_half_m",
        "error_max_last_half_m",
        "max_abs_u_rad_s",
        "max_box_violation_rad_s",
        "median_solve_time_us",
        "median_step_time_us",
    )
    return {"cycles_run": int(summary["cycles"]), **{n: to_float(summary[n]) for n in names}}


def _exact_columns(config: Config) -> tuple[dict[str, Any], dict[str, Any]]:
    """The exact reference's summary and the ``exact_*`` columns it gives every row."""
    ref = exact_reference(
        config.scenario, config.dt_s, config.duration_s, config.seed, config.choice
    )
    return ref, {
        "exact_convergence_time_s": to_float(ref["convergence_time_s"]),
        "exact_error_rms_last_half_m": to_float(ref["error_rms_last_half_m"]),
        "exact_error_max_last_half_m": to_float(ref["error_max_last_half_m"]),
    }


def _exact_row(config: Config) -> Row:
    """The reference row: the exact-QP controller on the scenario at ``config.dt_s``."""
    ref, exact_cols = _exact_columns(config)
    diverged = bool(ref["diverged"])
    return runner.config_row(
        Row,
        config,
        status="ok",
        steps_per_period=0,
        step_s=math.nan,
        h_over_eps=math.nan,
        bound_h_over_eps=math.nan,
        bound_step_s=math.nan,
        predicted="",
        nonfinite=diverged,
        integration_diverged=False,
        lost_track=diverged,
        diverged=diverged,
        error_rms_ratio_to_exact=1.0,
        wall_time_s=ref["wall_s"],
        **_measured(ref),
        **exact_cols,
    )


def stability_bound(scenario: Scenario, log: SimulationLog, integrator: str) -> float:
    """The smallest h/ε bound of ``max_stable_step`` for the Ĵ the network saw.

    Evaluated every ``BOUND_EVERY``-th cycle and at the first (cycle k used â after cycle
    k − 1's update; cycle 0 used â(0)).
    """
    robot = scenario.build_robot()
    a0 = scenario.parameter_values(robot, scenario.a_hat0, "a_hat0")
    bounds = [
        max_stable_step(
            robot.jacobian(log.theta[k], a0 if k == 0 else log.a_hat[k - 1]), 1.0, integrator
        )
        for k in range(0, log.cycles, BOUND_EVERY)
    ]
    return min(bounds) if bounds else math.nan


def _predicted(ratio: float, bound: float) -> str:
    if abs(ratio / bound - 1.0) < MARGINAL_RTOL:
        return "marginal"
    return "stable" if ratio < bound else "unstable"


def run_one(config: Config) -> Row:
    """Run one configuration (module-level: picklable for worker processes)."""
    if config.solver == "exact":
        return _exact_row(config)
    _, exact_cols = _exact_columns(config)
    sc = load_scenario(config.scenario).with_overrides(
        **config.choice.overrides(),
        dt_s=config.dt_s,
        duration_s=config.duration_s,
        seed=config.seed,
        epsilon_s=config.epsilon_s,
    )
    step = config.dt_s / config.steps_per_period
    start = time.perf_counter()
    with np.errstate(over="ignore", invalid="ignore"):
        log, summary = run_scenario(sc, "rnn", {"integrator": config.integrator, "step_s": step})
    wall = time.perf_counter() - start
    bound = stability_bound(sc, log, config.integrator)
    measured = _measured(summary)
    norm = log.error_norm()
    nonfinite = bool(summary["diverged"])
    integration_diverged = nonfinite or not (
        measured["max_box_violation_rad_s"] <= DIVERGED_BOX_VIOLATION_RAD_S
    )
    lost_track = bool(norm.size > 0 and not measured["error_max_last_half_m"] < float(norm[0]))
    status = "diverged" if integration_diverged else "lost_track" if lost_track else "ok"
    ref_rms = exact_cols["exact_error_rms_last_half_m"]
    return runner.config_row(
        Row,
        config,
        status=status,
        step_s=step,
        h_over_eps=step / config.epsilon_s,
        bound_h_over_eps=bound,
        bound_step_s=bound * config.epsilon_s,
        predicted=_predicted(step / config.epsilon_s, bound),
        nonfinite=nonfinite,
        integration_diverged=integration_diverged,
        lost_track=lost_track,
        diverged=integration_diverged or lost_track,
        error_rms_ratio_to_exact=(
            measured["error_rms_last_half_m"] / ref_rms if ref_rms > 0 else math.nan
        ),
        wall_time_s=wall,
        **measured,
        **exact_cols,
    )


def error_row(config: Config, key: str, message: str) -> Row:
    """The row of a run that raised: status ``error``, the message, measurements empty."""
    values = {
        "predicted": "",
        "nonfinite": False,
        "integration_diverged": False,
        "lost_track": False,
        "diverged": False,
        "cycles_run": 0,
    }
    return runner.empty_row(Row, key, message, config, **values)


# ------------------------------------------------------------------------------ the writer
@dataclass
class StabilityRow:
    """Predicted against measured stability of the integration, counted per integrator."""

    integrator: str
    predicted: str
    runs: int
    integration_diverged: int
    integration_stable: int
    lost_track: int


@dataclass
class BestRow:
    """Per scenario × integrator: the cheapest stable setting within 2× the exact error."""

    scenario: str
    integrator: str
    epsilon_s: float
    dt_s: float
    steps_per_period: int
    h_over_eps: float
    error_rms_last_half_m: float
    exact_error_rms_last_half_m: float
    median_solve_time_us: float


def stability_table(rows: Sequence[dict[str, str]]) -> list[StabilityRow]:
    """Count measured divergence per integrator × predicted class."""
    table: dict[tuple[str, str], StabilityRow] = {}
    for row in rows:
        if row["solver"] != "rnn" or row["status"] == "error":
            continue
        key = (row["integrator"], row["predicted"])
        entry = table.setdefault(key, StabilityRow(*key, 0, 0, 0, 0))
        entry.runs += 1
        if row["integration_diverged"] == "True":
            entry.integration_diverged += 1
        else:
            entry.integration_stable += 1
        entry.lost_track += row["lost_track"] == "True"
    return sorted(table.values(), key=lambda r: (r.integrator, r.predicted))


def best_table(rows: Sequence[dict[str, str]]) -> list[BestRow]:
    """The cheapest non-diverged RNN setting whose error is within 2× the exact controller's."""
    best: dict[tuple[str, str], BestRow] = {}
    for row in rows:
        if row["solver"] != "rnn" or row["status"] != "ok":
            continue
        cand = row_from_csv(BestRow, row)
        if not cand.error_rms_last_half_m <= 2.0 * max(cand.exact_error_rms_last_half_m, 1e-6):
            continue
        key = (cand.scenario, cand.integrator)
        if key not in best or cand.median_solve_time_us < best[key].median_solve_time_us:
            best[key] = cand
    return sorted(best.values(), key=lambda r: (r.scenario, r.integrator))


def write_report(
    out: Path, rows: Sequence[dict[str, str]], duration_s: float, robot: str | None = None
) -> Path:
    """``<stem>.md``: stability check, the best settings, the dt = 1 ms one-step rows.

    ``robot``: the robot and task ``--robot`` chose, named in the title (``None``: the
    scenarios' own).
    """

    @dataclass
    class Line:
        """One RNN run in the report's table (the settings as the CSV writes them)."""

        scenario: str
        integrator: str
        epsilon_s: str
        dt_s: str
        steps_per_period: str
        h_over_eps: float
        predicted: str
        status: str
        convergence_time_s: float
        error_rms_last_half_m: float
        exact_error_rms_last_half_m: float
        median_solve_time_us: float

    lines_rnn = [
        row_from_csv(Line, r) for r in rows if r["solver"] == "rnn" and r["status"] != "error"
    ]
    errors = [r for r in rows if r["status"] == "error"]
    disagreements = [
        r
        for r in rows
        if r["solver"] == "rnn"
        and (r["predicted"], r["integration_diverged"])
        in (("stable", "True"), ("unstable", "False"))
    ]
    text = [
        "# RNN time scales: ε, integrator, h/ε and dt" + ("" if robot is None else f" on {robot}"),
        "",
        f"{duration_s:g} s per run, the chapter's set-up otherwise (see the study's docstring).",
        "",
        "## Stability: predicted (max_stable_step) against measured",
        "",
        markdown_table(stability_table(rows), [f.name for f in dataclasses.fields(StabilityRow)]),
        "",
        "Disagreements (predicted stable but the integration diverged, or predicted unstable "
        "but it did not): "
        + (", ".join(f"`{r['run_key']}`" for r in disagreements) or "none")
        + ".",
        "",
        "## Cheapest stable setting within 2× the exact controller's RMS error (last half)",
        "",
        markdown_table(
            best_table(rows),
            [f.name for f in dataclasses.fields(BestRow)],
        ),
        "",
        "## Every RNN run",
        "",
        markdown_table(lines_rnn, [f.name for f in dataclasses.fields(Line)]),
        "",
        f"{len(rows)} rows, {len(errors)} failed.",
    ]
    return write_markdown(out, text, "rnn timescale", rows)


def plot(out: Path, rows: Sequence[dict[str, str]]) -> Path:
    """``<stem>.png``: per scenario, error and cost against ε at dt = 1 ms, one step/period."""
    plt = pyplot()

    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    fig, axes = plt.subplots(2, len(scenarios), figsize=(5.5 * len(scenarios), 7), squeeze=False)
    for col, scenario in enumerate(scenarios):
        mine = [r for r in rows if r["scenario"] == scenario and r["status"] != "error"]
        one_step = [
            r
            for r in mine
            if r["solver"] == "rnn"
            and to_float(r["dt_s"]) == BASE_DT_S
            and r["steps_per_period"] == "1"
        ]
        for integ in dict.fromkeys(r["integrator"] for r in one_step):
            pts = sorted(
                (r for r in one_step if r["integrator"] == integ),
                key=lambda r: to_float(r["epsilon_s"]),
            )
            eps = [to_float(r["epsilon_s"]) for r in pts]
            err = [to_float(r["error_rms_last_half_m"]) for r in pts]
            (line,) = axes[0, col].loglog(eps, err, "o-", label=integ)
            bad = [(e, v) for e, v, r in zip(eps, err, pts, strict=True) if r["diverged"] == "True"]
            if bad:
                axes[0, col].loglog(*zip(*bad, strict=True), "x", color=line.get_color(), ms=10)
            axes[1, col].semilogx(
                eps, [to_float(r["median_solve_time_us"]) for r in pts], "o-", label=integ
            )
        for r in mine:
            if r["solver"] == "exact" and to_float(r["dt_s"]) == BASE_DT_S:
                axes[0, col].axhline(
                    to_float(r["error_rms_last_half_m"]), ls="--", color="k", label="exact QP"
                )
                axes[1, col].axhline(
                    to_float(r["median_solve_time_us"]), ls="--", color="k", label="exact QP"
                )
        axes[0, col].set_title(f"{scenario}: dt = 1 ms, 1 step/period (x: diverged or lost track)")
        axes[0, col].set_ylabel("RMS ‖e‖, last half [m]")
        axes[1, col].set_ylabel("median solver time per period [µs]")
        axes[1, col].set_xlabel("ε [s]")
        axes[0, col].legend(fontsize=8)
    return save_figure(fig, out.with_suffix(".png"))


def build_parser() -> runner.StudyParser:
    """The study's command line."""
    parser = runner.study_parser("rnn_timescale", __doc__, "results/rnn_timescale")
    runner.add_grid_argument(parser, "--scenarios", SCENARIOS, QUICK_SCENARIOS)
    integrators = (INTEGRATORS, QUICK_INTEGRATORS)
    runner.add_grid_argument(parser, "--integrators", *integrators, choices=INTEGRATORS)
    eps = (EPSILONS_S, QUICK_EPSILONS_S)
    runner.add_grid_argument(parser, "--epsilons", *eps, runner.positive_float, "ε values [s]")
    runner.add_duration_argument(parser, DURATION_S, QUICK_DURATION_S)
    runner.add_robot_arguments(parser)
    return parser


def _run(args: Any) -> int:
    choice = runner.robot_choice(args)
    with runner.usage_checks():
        for name in args.scenarios:
            load_scenario(name)  # unknown names fail here, before any run
        task = load_scenario(args.scenarios[0]).with_overrides(**choice.overrides()).task
    q = args.quick
    configs = configurations(
        args.scenarios,
        args.integrators,
        args.epsilons,
        QUICK_STEPS_PER_PERIOD if q else STEPS_PER_PERIOD,
        QUICK_OTHER_DT_S if q else OTHER_DT_S,
        args.duration,
        args.seed,
        choice,
    )
    sweep = runner.Sweep(run_one, configs, run_key, Row, error_row)
    robot = None if choice.default else choice.label(task)
    write = partial(write_report, duration_s=args.duration, robot=robot)
    return runner.run_study(sweep, args, write, plot)


#: ``main(argv=None) -> int``: run the study (``--help`` lists its flags and exit status).
main = runner.study_entry(build_parser, _run)

if __name__ == "__main__":
    raise SystemExit(runner.run_as_script(__file__))
