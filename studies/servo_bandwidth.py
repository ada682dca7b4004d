"""Servo bandwidth: how fast the joint servo must be for the chapter's claims to hold.

Question: on an arm with mass (``--plant dynamic``, Pinocchio, or ``mujoco``), the controllers
of the chapter command joint velocities u that a joint servo tracks (:mod:`rr_toolkit.loop.servo`).
From which servo bandwidth on does each claim of Sect. 2.4 hold (regulation below 1 mm within
about 0.5 s, the circle's error small after its transient, the square's corner peaks), for
which servo law, and does the ranking of the solvers change against the kinematic plant?

Grid (every dimension a flag): servo bandwidth 5 … 500 Hz × servo law (``computed-torque``,
the default, and ``pi-diagonal-legacy``, the former design) × controller (exact, DAQP, OSQP,
the RNN, JMPI, DLS) × scenario (regulation, circle, square) × plant (``dynamic``,
``mujoco``) × actuation delay (0 or 1 control period).  Everything else is the chapter's
set-up (k = 8, Γ = 0.5 I, Ω = [−2, 2]⁶ rad/s, ε = 0.008 s, dt = 1 ms, 10 kHz inner rate) on
jaco2, 20 s per run.  ``pi-diagonal-legacy`` is integrated explicitly, and refuses bandwidths
its 10 kHz inner step cannot integrate (an ``error`` row naming the needed rate).

Columns (``_s`` seconds, ``_m`` metres, ``_rad_s`` rad/s):

* ``run_key``, ``status`` (``ok``, ``diverged``, ``error``), ``message``;
* the configuration: ``scenario``, ``plant``, ``servo``, ``bandwidth_hz``, ``delay_periods``,
  ``solver``, ``duration_s``;
* ``convergence_time_s``: first time after which ‖e‖ stays below 1 mm (empty if never);
  ``error_rms_last_half_m``, ``error_max_last_half_m``;
* ``infeasible_fraction``: cycles whose QP the solver could not solve (the fallback replaced
  u) over all cycles;
* ``velocity_error_rms_rad_s``: ‖θ̇ − u‖ RMS over the inner steps (the servo's tracking);
* ``time_at_torque_limit_s``: how long the largest joint sat at its effort limit.

Written into ``--out``: ``servo_bandwidth.csv`` (the rows), ``servo_bandwidth.md`` (the answer
first: per scenario × servo × plant × delay the lowest bandwidth whose exact-solver run meets
the claim, then every run as a table) and ``servo_bandwidth.png`` (convergence time and
final RMS against the bandwidth).  ``--quick`` (two bandwidths, exact, regulation, both
plants, 0.8 s) takes well under a minute.

Run: ``python studies/servo_bandwidth.py --workers 2 --out results/servo_bandwidth``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

from rr_toolkit import runner
from rr_toolkit.loop.scenarios import load_scenario, run_scenario
from rr_toolkit.loop.servo import SERVO_LAWS
from rr_toolkit.viz.figure_style import pyplot
from rr_toolkit.viz.report_tables import Column, table
from rr_toolkit.viz.reporting import save_figure, to_float, write_study_report

BANDWIDTHS_HZ = (5.0, 10.0, 20.0, 30.0, 50.0, 100.0, 200.0, 500.0)
QUICK_BANDWIDTHS_HZ = (10.0, 30.0)
SOLVERS = ("exact", "qpsolvers:daqp", "osqp", "rnn", "jmpi", "dls")
QUICK_SOLVERS = ("exact",)
SCENARIOS = ("regulation", "circle", "square")
QUICK_SCENARIOS = ("regulation",)
PLANTS = ("dynamic", "mujoco")
DELAYS = (0, 1)
DURATION_S = 20.0
QUICK_DURATION_S = 0.8
#: The claims checked in the report, per scenario: (what, test on a row) — the chapter's
#: regulation "about 0.5 s" read as within 0.7 s, the circle within 7 mm RMS over the last half.
CLAIMS = {
    "regulation": ("converges below 1 mm within 0.7 s", lambda r: _conv(r) <= 0.7),
    "circle": ("error RMS over the last half <= 7 mm", lambda r: _rms(r) <= 7e-3),
    "square": ("error RMS over the last half <= 7 mm", lambda r: _rms(r) <= 7e-3),
}


def _conv(row: dict[str, str]) -> float:
    value = to_float(row["convergence_time_s"])
    return math.inf if math.isnan(value) else value


def _rms(row: dict[str, str]) -> float:
    value = to_float(row["error_rms_last_half_m"])
    return math.inf if math.isnan(value) else value


@dataclass(frozen=True)
class Config:
    """One closed-loop run of the sweep."""

    scenario: str
    plant: str
    servo: str
    bandwidth_hz: float
    delay_periods: int
    solver: str
    duration_s: float
    #: The robot and task of ``--robot``/``--task`` (no column; in the key when given).
    choice: runner.RobotChoice = dataclasses.field(
        default=runner.OWN_ROBOTS, metadata=runner.NOT_A_COLUMN
    )


@dataclass(frozen=True, kw_only=True)
class Row(Config, runner.RunRow):
    """One run: its configuration, then its measurements (module docstring)."""

    convergence_time_s: float
    error_rms_last_half_m: float
    error_max_last_half_m: float
    infeasible_fraction: float
    velocity_error_rms_rad_s: float
    time_at_torque_limit_s: float
    wall_time_s: float


def run_key(config: Config) -> str:
    """Unique key of a configuration (the CSV's first column)."""
    key = (
        f"{config.scenario}/{config.plant}/{config.servo}/bw={config.bandwidth_hz:g}Hz/"
        f"delay={config.delay_periods}/{config.solver}/T={config.duration_s:g}"
    )
    return key if config.choice.default else f"{key}/{config.choice.key}"


def configurations(args: Any, choice: runner.RobotChoice = runner.OWN_ROBOTS) -> list[Config]:
    """The grid of the parsed flags (on ``choice``'s robot and task when given)."""
    return [
        Config(scenario, plant, servo, float(bw), int(delay), solver, args.duration, choice)
        for scenario in args.scenarios
        for plant in args.plants
        for servo in args.servos
        for delay in args.delays
        for bw in args.bandwidths_hz
        for solver in args.solvers
    ]


def run_one(config: Config) -> Row:
    """Run one configuration and measure it (module-level: picklable for worker processes)."""
    settings = {
        "servo": config.servo,
        "bandwidth_hz": config.bandwidth_hz,
        "delay_periods": config.delay_periods,
    }
    scenario = load_scenario(config.scenario).with_overrides(
        **config.choice.overrides(),
        duration_s=config.duration_s,
        plant=config.plant,
        plant_settings=settings,
    )
    start = time.perf_counter()
    log, summary = run_scenario(scenario, config.solver)
    stats = log.meta["plant_statistics"]
    return runner.config_row(
        Row,
        config,
        status="diverged" if summary["diverged"] else "ok",
        convergence_time_s=to_float(summary["convergence_time_s"]),
        error_rms_last_half_m=to_float(summary["error_rms_last_half_m"]),
        error_max_last_half_m=to_float(summary["error_max_last_half_m"]),
        infeasible_fraction=int(summary["fallback_count"]) / max(1, log.cycles),
        velocity_error_rms_rad_s=float(stats["velocity_error_rms_rad_s"]),
        time_at_torque_limit_s=max(stats["time_at_torque_limit_s"], default=0.0),
        wall_time_s=time.perf_counter() - start,
    )


def error_row(config: Config, key: str, message: str) -> Row:
    """The row of a run that raised: status ``error``, the message, measurements empty."""
    return runner.empty_row(Row, key, message, config)


# ------------------------------------------------------------------------------ the writer
@dataclass
class Lowest:
    """The lowest bandwidth at which the exact solver's run meets a scenario's claim."""

    scenario: str
    claim: str
    servo: str
    plant: str
    delay_periods: str
    lowest_bandwidth_hz: str


def lowest_bandwidths(rows: Sequence[dict[str, str]]) -> list[Lowest]:
    """The lowest bandwidth per scenario × servo × plant × delay at which the claim holds.

    The smallest bandwidth whose ``exact`` run holds the claim and every higher bandwidth's
    too (``none`` if no bandwidth does).  ``error`` rows (a bandwidth the legacy servo's
    explicit step refuses) measured nothing and are left out; a diverged run fails the claim.
    """
    groups: dict[tuple[str, str, str, str], list[dict[str, str]]] = {}
    for row in rows:
        if row["solver"] == "exact" and row["scenario"] in CLAIMS:
            key = (row["scenario"], row["servo"], row["plant"], row["delay_periods"])
            groups.setdefault(key, []).append(row)
    table = []
    for (scenario, servo, plant, delay), members in groups.items():
        what, holds = CLAIMS[scenario]
        measured = [r for r in members if r["status"] != "error"]
        ordered = sorted(measured, key=lambda r: float(r["bandwidth_hz"]))
        lowest = "none"
        for i, row in enumerate(ordered):
            if all(r["status"] == "ok" and holds(r) for r in ordered[i:]):
                lowest = f"{float(row['bandwidth_hz']):g}"
                break
        table.append(Lowest(scenario, what, servo, plant, delay, lowest))
    return table


#: The main table: per scenario × servo × plant × delay, the lowest bandwidth meeting the claim.
LOWEST_COLUMNS = (
    Column("scenario", lambda r: r.scenario),
    Column("claim", lambda r: r.claim),
    Column("servo", lambda r: r.servo),
    Column("plant", lambda r: r.plant),
    Column("delay", lambda r: r.delay_periods, unit="periods"),
    Column("lowest bandwidth", lambda r: r.lowest_bandwidth_hz, unit="Hz"),
)
#: Every run, readable (the CSV holds every value at full precision).
RUN_COLUMNS = (
    Column("scenario", lambda r: r["scenario"]),
    Column("plant", lambda r: r["plant"]),
    Column("servo", lambda r: r["servo"]),
    Column("bandwidth", lambda r: to_float(r["bandwidth_hz"]), unit="Hz"),
    Column("delay", lambda r: r["delay_periods"], unit="periods"),
    Column("solver", lambda r: r["solver"]),
    Column("status", lambda r: r["status"]),
    Column("converged after", lambda r: to_float(r["convergence_time_s"]), "s"),
    Column("RMS error, last half", lambda r: to_float(r["error_rms_last_half_m"]), "m"),
    Column("infeasible cycles", lambda r: 100 * to_float(r["infeasible_fraction"]), unit="%"),
    Column(
        "joint velocity error RMS", lambda r: to_float(r["velocity_error_rms_rad_s"]), unit="rad/s"
    ),
    Column("at the torque limit", lambda r: to_float(r["time_at_torque_limit_s"]), "s"),
)


def answer(lowest: Sequence[Lowest]) -> list[str]:
    """What the study found: from which bandwidth on each claim holds, where it never does."""
    if not lowest:
        return ["No exact-solver run measured a claim (every run failed, or no exact solver)."]
    held = [r for r in lowest if r.lowest_bandwidth_hz != "none"]
    never = [r for r in lowest if r.lowest_bandwidth_hz == "none"]
    lines: list[str] = []
    if held:
        need = max(held, key=lambda r: float(r.lowest_bandwidth_hz))
        lines.append(
            f"**A servo of {need.lowest_bandwidth_hz} Hz or faster meets every claim that holds "
            f"at all here** ({len(held)} of {len(lowest)} scenario × servo × plant × delay "
            f"settings; the most demanding: {need.scenario} with {need.servo} on "
            f"{need.plant}, delay {need.delay_periods}, claim: {need.claim})."
        )
    if never:
        lines.append("")
        lines.append(
            "No bandwidth of the grid meets the claim for: "
            + "; ".join(
                f"{r.scenario} with {r.servo} on {r.plant}, delay {r.delay_periods}" for r in never
            )
            + "."
        )
    lines += [
        "",
        "The lowest bandwidth is the smallest whose exact-solver run holds the claim and every "
        "higher bandwidth's run too.",
    ]
    return lines


def write_report(out: Path, rows: Sequence[dict[str, str]], robot: str | None = None) -> Path:
    """``<stem>.md`` next to the CSV: the answer, the lowest bandwidths, then every run.

    ``robot``: the robot and task ``--robot`` chose, named in the title (``None``: the JACO2).
    """
    lowest = lowest_bandwidths(rows)
    details = [
        f"{robot or 'jaco2'}, {', '.join(sorted({r['duration_s'] for r in rows}))} s per run, "
        "the chapter's set-up otherwise (see the study's docstring). Every value at full "
        "precision: "
        f"{out.with_suffix('.csv').name}.",
        "",
        "### Every run",
        "",
        table(rows, RUN_COLUMNS),
    ]
    return write_study_report(
        out,
        "Servo bandwidth: the chapter's claims on an arm with mass"
        + ("" if robot is None else f", on {robot}"),
        answer(lowest),
        table(lowest, LOWEST_COLUMNS) if lowest else "",
        details,
        rows,
    )


def plot(out: Path, rows: Sequence[dict[str, str]]) -> Path:
    """``<stem>.png``: convergence time and last-half RMS against the bandwidth.

    The ``exact`` solver's runs, one line per scenario × plant × servo × delay; a grid run
    without ``exact`` draws each solver's.
    """
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    series: dict[str, list[dict[str, str]]] = {}
    # The exact solver's runs; a grid without it (--solvers other ones) draws every solver's.
    drawn = {"exact"} if any(r["solver"] == "exact" for r in rows) else {r["solver"] for r in rows}
    for row in rows:
        if row["solver"] in drawn and row["status"] != "error":
            label = f"{row['scenario']} {row['plant']} {row['servo']} delay={row['delay_periods']}"
            if drawn != {"exact"}:
                label += f" {row['solver']}"
            series.setdefault(label, []).append(row)
    for label, members in series.items():
        members.sort(key=lambda r: float(r["bandwidth_hz"]))
        bandwidth = [float(r["bandwidth_hz"]) for r in members]
        axes[0].semilogx(bandwidth, [to_float(r["convergence_time_s"]) for r in members], "o-")
        rms = [max(to_float(r["error_rms_last_half_m"]), 1e-16) for r in members]
        axes[1].loglog(bandwidth, rms, "o-", label=label)
    axes[0].set_ylabel("convergence time [s] (1 mm)")
    axes[1].set_ylabel("error RMS over the last half [m] (floor 1e-16)")
    for ax in axes:
        ax.set_xlabel("servo bandwidth [Hz]")
    axes[1].legend(fontsize=7)
    return save_figure(fig, out.with_suffix(".png"))


def build_parser() -> runner.StudyParser:
    """The study's command line."""
    parser = runner.study_parser("servo_bandwidth", __doc__, "results/servo_bandwidth")
    positive = runner.positive_float
    bandwidths = (BANDWIDTHS_HZ, QUICK_BANDWIDTHS_HZ)
    runner.add_grid_argument(parser, "--bandwidths-hz", *bandwidths, positive, "bandwidths [Hz]")
    runner.add_grid_argument(parser, "--servos", SERVO_LAWS, SERVO_LAWS[:1], choices=SERVO_LAWS)
    runner.add_grid_argument(parser, "--solvers", SOLVERS, QUICK_SOLVERS)
    runner.add_grid_argument(parser, "--scenarios", SCENARIOS, QUICK_SCENARIOS, choices=SCENARIOS)
    runner.add_grid_argument(parser, "--plants", PLANTS, PLANTS, choices=PLANTS)
    delays = runner.non_negative_int
    runner.add_grid_argument(parser, "--delays", DELAYS, (0,), delays, "delays [periods]")
    runner.add_duration_argument(parser, DURATION_S, QUICK_DURATION_S)
    runner.add_robot_arguments(parser)
    return parser


def _run(args: Any) -> int:
    runner.check_solvers(args.solvers)
    choice = runner.robot_choice(args)
    sweep = runner.Sweep(run_one, configurations(args, choice), run_key, Row, error_row)
    task = load_scenario(args.scenarios[0]).with_overrides(**choice.overrides()).task
    robot = None if choice.default else choice.label(task)
    return runner.run_study(sweep, args, partial(write_report, robot=robot), plot)


#: ``main(argv=None) -> int``: run the study (``--help`` lists its flags and exit status).
main = runner.study_entry(build_parser, _run)

if __name__ == "__main__":
    raise SystemExit(runner.run_as_script(__file__))
