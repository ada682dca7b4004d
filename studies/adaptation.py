"""Does the adaptation help?  Every adaptation law against no adaptation, over long runs.

Question (issue 17): with the plant's kinematics different from the controller's model, does
the chapter's law (2.9) track better than no adaptation at all, on which tasks, and which of the
robust variants adaptive control uses (:mod:`rr_toolkit.loop.adaptation`) should one run?

**Grid** (one closed-loop run each): law × task × robot × plant × â(0).

* Laws: every name of :data:`rr_toolkit.loop.adaptation.ADAPTATION_LAWS` at its default settings
  (``dead-zone`` 1 mm, ``sigma`` σ = 0.1, i.e. a leakage time constant 1/(Γσ) = 20 s), except
  ``projection``, whose box must contain the truth to be a fair use of it: radius 0.25 m around
  a⁰ in the ``chapter`` case (‖a − a⁰‖∞ = 0.21 m, a₂) and 4σ in the perturbed ones.  ``sigma``
  and ``projection`` are centred on a⁰ whatever â(0) is (``center_m``).
* Tasks: the chapter's ``regulation``, ``circle`` and ``square`` (SPEC §3) on the ``jaco2``
  (chapter's set-up: Ω = [−2, 2]⁶ rad/s, no angle limits).  On ``panda`` and ``kinova`` the
  same three shapes moved into their workspace (:data:`WORKSPACES`: a circle of radius 0.1 m at
  0.5 rad/s about a reachable centre c — the Panda's is ``solver_comparison.PANDA_SCENARIO``'s —
  a regulation target c + [0, 0.1, 0.1] m, and the chapter's square translated by
  c − [0.3, 0.3, 0.3] m, each side in 3.14 s), with their URDF speed limits and the angle limits
  in Ω (α = 5 1/s, (2.10c)).  k = 8, Γ = 0.5 I, dt = 1 ms everywhere.
* Plants (``case``): ``chapter`` (jaco2 only) — the true JACO2 lengths, a⁰ = the chapter's
  nominal [0.25, 0.2, 0, −0.2, −0.1, −0.2] m; ``perturbed`` — the plant's joint-placement
  translations are the URDF's + N(0, σ²) per parameter (:meth:`rr_toolkit.Robot.perturbed`,
  seeded), a⁰ = the URDF values; σ ∈ {5, 20} mm, 2 seeds each.
* â(0) ∈ {a⁰, a}: the nominal model, or the truth (does the law keep a correct estimate, or
  drive it away during the infeasible start?).
* Solver ``exact`` (the QP's exact optimum; ``--solvers`` adds others), the ``least_squares``
  fallback while (2.10) is infeasible.  **60 s per run** in the full form (``--quick``: 0.6 s,
  windows of 0.2 s, jaco2 and panda, the circle only, σ = 5 mm, one seed).

**Measurements** (one row per run): the RMS of ‖e‖ per ``window_s`` (10 s; regulation: 10 s
runs, 2 s windows, as it settles within a second whatever the law) window
(``error_rms_windows_m``, space-separated, first to last; the last window is the verdict: the
circle's error keeps falling for minutes, issue 14), the fallback cycles and how long the
infeasible start lasted (``infeasible_until_s``: end of the last fallback cycle), and the
parameter error ‖â − a‖ in full and projected onto the subspace the run excited
(:func:`rr_toolkit.loop.identifiability.excitation_from_log`, Y sampled every 10th cycle,
eigenvalues of ∫YᵀY dt ≥ 1e-6 of the largest): (2.9) can move â only there, so that is where
"â converged" is judged.

Written into ``--out`` (a folder): ``adaptation.csv``, ``adaptation.md`` (the answer and one row
per law first, then the answers per task and tables of medians over plants) and
``adaptation.png`` (median window RMS against time per law).

``--robot NAME|FILE.urdf`` (with ``--frame``, ``--lock-joint``, ``--task``) runs that one
robot in place of the ``--robots`` list; giving both is a usage error (exit 2).

Run: ``python studies/adaptation.py --workers 2 --out results/adaptation``.
"""

from __future__ import annotations

import argparse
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
from rr_toolkit.studies._adaptation_verdict import (
    LAW_COLUMNS,
    TABLES,
    LawRow,
    answer,
    group_rows,
    identifiability,
    law_ranking,
    law_table,
    verdict,
)

from rr_toolkit import runner
from rr_toolkit.core.errors import UnknownNameError
from rr_toolkit.loop.adaptation import adaptation_names
from rr_toolkit.loop.controller import Controller
from rr_toolkit.loop.identifiability import excitation_from_log
from rr_toolkit.loop.scenarios import CHAPTER_SCENARIOS, Scenario, load_scenario, make_solver
from rr_toolkit.loop.simulator import SimulationLog, simulate
from rr_toolkit.loop.trajectories import SQUARE_CORNERS
from rr_toolkit.model.registry import load_robot_spec, robot_definition, robot_label
from rr_toolkit.model.robot import Robot
from rr_toolkit.viz.figure_style import pyplot
from rr_toolkit.viz.report_tables import Column, group_identical, table
from rr_toolkit.viz.reporting import (
    markdown_table,
    save_figure,
    to_float,
    write_study_report,
)

__all__ = [
    "WORKSPACES",
    "Config",
    "LawRow",
    "Row",
    "answer",
    "configurations",
    "main",
    "run_one",
    "task",
    "window_rms",
]

ROBOTS = ("jaco2", "panda", "kinova")
TASKS = CHAPTER_SCENARIOS
SIGMAS_MM = (5.0, 20.0)
SEEDS = 2
DURATION_S = 60.0
WINDOW_S = 10.0
#: The regulation settles within a second whatever the law: it runs at most 10 s, 2 s windows.
REGULATION_DURATION_S = 10.0
REGULATION_WINDOW_S = 2.0
QUICK_ROBOTS = ("jaco2", "panda")
QUICK_TASKS = ("circle",)
QUICK_SIGMAS_MM = (5.0,)
QUICK_DURATION_S = 0.6
QUICK_WINDOW_S = 0.2
#: Half-width of the projection box in the chapter case [m] (‖a − a⁰‖∞ = 0.21 m there).
CHAPTER_PROJECTION_RADIUS_M = 0.25
#: Projection half-width in units of σ for perturbed plants.
PROJECTION_SIGMAS = 4.0

#: Circle centre, tilt of its plane about x [rad], and the limits of each robot's tasks.
WORKSPACES: dict[str, dict[str, Any]] = {
    "panda": {"center": (0.4, 0.0, 0.45), "tilt_rad": 0.0, "speed_limit_rad_s": None, "alpha": 5.0},
    "kinova": {
        "center": (-0.25, -0.25, 0.45),
        "tilt_rad": math.pi / 4,
        "speed_limit_rad_s": None,
        "alpha": 5.0,
    },
}


def task(robot: str | dict[str, Any], name: str) -> Scenario:
    """The task ``name`` (regulation, circle, square) for ``robot``: see the module docstring.

    ``robot``: a registered name or a URDF table (``--robot``: the built-in scenario, relative
    to the robot).
    """
    if not isinstance(robot, str) or robot not in WORKSPACES:
        return load_scenario(name).with_overrides(robot=robot)
    space = WORKSPACES[robot]
    c = np.asarray(space["center"])
    trajectories = {
        "regulation": {"kind": "fixed", "point": (c + [0.0, 0.1, 0.1]).tolist()},
        "circle": {
            "kind": "circle",
            "center": c.tolist(),
            "radius_m": 0.1,
            "omega_rad_s": 0.5,
            "tilt_rad": space["tilt_rad"],
        },
        "square": {
            "kind": "waypoints",
            "points": (np.asarray(SQUARE_CORNERS) - 0.3 + c).tolist(),
            "durations_s": [3.14] * 4,
            "loop": True,
        },
    }
    return Scenario(
        name=f"{robot}-{name}",
        robot=robot,
        trajectory=trajectories[name],
        speed_limit_rad_s=space["speed_limit_rad_s"],
        alpha=space["alpha"],
    )


@dataclass(frozen=True)
class Config:
    """One run: the worker rebuilds everything from these fields."""

    robot: str
    scenario: str
    case: str  # "chapter" | "perturbed"
    sigma_m: float
    seed: int
    law: str
    a_hat0: str  # "a0" | "a"
    solver: str
    #: The law's settings (no column: ``law``, ``case`` and ``sigma_m`` make them).
    settings: tuple[tuple[str, float], ...] = dataclasses.field(metadata=runner.NOT_A_COLUMN)
    duration_s: float
    window_s: float
    #: The robot and task of ``--robot``/``--task`` (no column: ``robot`` is its short name).
    choice: runner.RobotChoice = dataclasses.field(
        default=runner.OWN_ROBOTS, metadata=runner.NOT_A_COLUMN
    )

    @property
    def robot_spec(self) -> str | dict[str, Any]:
        """The scenario's ``robot``: ``--robot``'s when given, else :attr:`robot`."""
        return self.robot if self.choice.spec is None else self.choice.spec


@dataclass(frozen=True, kw_only=True)
class Row(Config, runner.RunRow):
    """One run: its configuration, then its measurements (columns: the module docstring)."""

    error_rms_windows_m: str
    error_rms_first_window_m: float
    error_rms_last_window_m: float
    error_max_last_window_m: float
    error_rms_last_half_m: float
    convergence_time_s: float
    fallback_count: int
    fallback_time_s: float
    infeasible_until_s: float
    a_err_initial_m: float
    a_err_final_m: float
    a_err_excited_initial_m: float
    a_err_excited_final_m: float
    excitation_rank: int
    smallest_excited_eigenvalue: float
    unexcited_parameters: str
    max_abs_u_rad_s: float
    wall_time_s: float


def run_key(config: Config) -> str:
    """Unique key of a configuration (the CSV's first column)."""
    sigma = "chapter" if config.case == "chapter" else f"sigma={config.sigma_m * 1e3:g}mm"
    key = (
        f"{config.robot}/{config.scenario}/{sigma}/seed={config.seed}/{config.law}/"
        f"a_hat0={config.a_hat0}/{config.solver}/T={config.duration_s:g}"
    )
    return key if config.choice.default else f"{key}/{config.choice.key}"


def _law_settings(law: str, case: str, sigma_m: float) -> tuple[tuple[str, float], ...]:
    if law != "projection":
        return ()
    radius = CHAPTER_PROJECTION_RADIUS_M if case == "chapter" else PROJECTION_SIGMAS * sigma_m
    return (("radius_m", radius),)


def configurations(
    robots: Sequence[str],
    tasks: Sequence[str],
    laws: Sequence[str],
    sigmas_m: Sequence[float],
    seeds: int,
    base_seed: int,
    duration_s: float,
    window_s: float,
    solvers: Sequence[str] = ("exact",),
    choice: runner.RobotChoice = runner.OWN_ROBOTS,
) -> list[Config]:
    """The grid: robots × plants × tasks × solvers × laws × â(0).

    ``choice`` (``--robot``): its one robot in place of ``robots``.
    """
    if choice.spec is not None:
        robots = [robot_label(choice.spec)]
    configs = []
    for robot in robots:
        plants = [("chapter", math.nan, base_seed)] if robot == "jaco2" else []
        plants += [("perturbed", s, base_seed + i) for s in sigmas_m for i in range(seeds)]
        for (case, sigma, seed), name, solver, law, a_hat0 in itertools.product(
            plants, tasks, solvers, laws, ("a0", "a")
        ):
            settings = _law_settings(law, case, sigma)
            times = (duration_s, window_s)
            if name == "regulation":
                times = (min(duration_s, REGULATION_DURATION_S), min(window_s, REGULATION_WINDOW_S))
            configs.append(
                Config(
                    robot, name, case, sigma, seed, law, a_hat0, solver, settings, *times, choice
                )
            )
    return configs


def window_rms(log: SimulationLog, window_s: float) -> list[tuple[float, float]]:
    """``(RMS, max)`` of ‖e‖ [m] over each whole ``window_s`` window from t = 0."""
    norm = log.error_norm()
    index = np.floor(log.t / window_s + 1e-9).astype(int)
    dt = float(log.t[1] - log.t[0]) if log.cycles > 1 else 0.0
    whole = int(np.floor((log.t[-1] + dt) / window_s + 1e-9)) if log.cycles else 0
    out = []
    for i in range(max(whole, 1)):
        mine = norm[index == i]
        if mine.size:
            out.append((float(np.sqrt(np.mean(mine**2))), float(mine.max())))
    return out


def _plant(config: Config) -> tuple[Robot, np.ndarray]:
    """The plant and a⁰ of the configuration's case."""
    robot = load_robot_spec(config.robot_spec)
    if config.case == "chapter":
        return robot, robot.nominal_parameters
    return robot.perturbed(config.sigma_m, config.seed), robot.urdf_parameters.copy()


def simulate_config(config: Config) -> tuple[SimulationLog, Robot, np.ndarray, np.ndarray]:
    """Run one configuration: the log, the plant, a⁰ and â(0)."""
    plant, a0 = _plant(config)
    a_start = a0 if config.a_hat0 == "a0" else plant.true_parameters
    scenario = task(config.robot_spec, config.scenario).with_overrides(
        duration_s=config.duration_s, task=config.choice.task
    )
    settings: dict[str, Any] = dict(config.settings)
    if config.law in ("sigma", "projection"):
        settings["center_m"] = a0.tolist()
    controller_config = dataclasses.replace(
        scenario.controller_config(), adaptation=config.law, adaptation_settings=settings
    )
    controller = Controller(plant, make_solver(scenario, config.solver), controller_config, a_start)
    trajectory = scenario.build_trajectory()
    log = simulate(controller, trajectory, plant.default_theta, scenario.simulation_config())
    return log, plant, a0, a_start


def run_one(config: Config) -> Row:
    """Run and measure one configuration (module-level: picklable for worker processes)."""
    start = time.perf_counter()
    log, plant, _, a_start = simulate_config(config)
    wall = time.perf_counter() - start
    a_true = plant.true_parameters
    windows = window_rms(log, config.window_s)
    excitation = excitation_from_log(log, plant)
    full0, excited0 = excitation.parameter_errors(a_start, a_true)
    a_final = log.a_hat[-1] if log.cycles else a_start
    full_t, excited_t = excitation.parameter_errors(a_final, a_true)
    summary = log.summary()
    dt = float(log.meta["dt_s"])
    fallback = np.flatnonzero(log.fallback)
    return runner.config_row(
        Row,
        config,
        status="diverged" if log.diverged else "ok",
        error_rms_windows_m=" ".join(f"{rms:.4g}" for rms, _ in windows),
        error_rms_first_window_m=windows[0][0] if windows else math.nan,
        error_rms_last_window_m=windows[-1][0] if windows else math.nan,
        error_max_last_window_m=windows[-1][1] if windows else math.nan,
        error_rms_last_half_m=to_float(summary["error_rms_last_half_m"]),
        convergence_time_s=to_float(summary["convergence_time_s"]),
        fallback_count=int(fallback.size),
        fallback_time_s=fallback.size * dt,
        infeasible_until_s=float(log.t[fallback[-1]] + dt) if fallback.size else 0.0,
        a_err_initial_m=full0,
        a_err_final_m=full_t,
        a_err_excited_initial_m=excited0,
        a_err_excited_final_m=excited_t,
        excitation_rank=excitation.rank,
        smallest_excited_eigenvalue=excitation.smallest_excited_eigenvalue,
        unexcited_parameters=" ".join(excitation.unexcited_parameters),
        max_abs_u_rad_s=to_float(summary["max_abs_u_rad_s"]),
        wall_time_s=wall,
    )


def error_row(config: Config, key: str, message: str) -> Row:
    """The row of a run that raised: status ``error``, the message, measurements empty."""
    return runner.empty_row(
        Row,
        key,
        message,
        config,
        error_rms_windows_m="",
        fallback_count=0,
        excitation_rank=0,
        unexcited_parameters="",
    )


def write_report(
    out: Path, rows: Sequence[dict[str, str]], choice: runner.RobotChoice = runner.OWN_ROBOTS
) -> Path:
    """``adaptation.md`` next to the CSV: the answer, one row per law, then the details.

    ``choice``: the robot and task of ``--robot``, named in the title.
    """
    laws = list(dict.fromkeys(r["law"] for r in rows))
    columns = ["robot", "task", "plant", "a_hat0", "runs", *laws]
    ranked = law_ranking(rows)
    details = [
        f"Windows of {', '.join(sorted({r['window_s'] for r in rows}))} s; set-up in the "
        "study's docstring.",
        "",
        *verdict(rows),
        "",
        *identifiability(rows, choice),
    ]
    for title, column, scale in TABLES:
        details += ["", f"### {title}", "", markdown_table(law_table(rows, column, scale), columns)]
    first = Column("law", lambda r: r.law)
    groups = group_identical(ranked, lambda r: [c.value(r) for c in LAW_COLUMNS])
    return write_study_report(
        out,
        "Does the adaptation help?" + ("" if choice.default else f" On {choice.label()}"),
        answer(rows, ranked),
        table(ranked, LAW_COLUMNS, first, groups)
        if ranked
        else "No run had a run without adaptation.",
        details,
        rows,
    )


def plot(out: Path, rows: Sequence[dict[str, str]]) -> Path:
    """``adaptation.png``: median window RMS against time, per law, robot × task, â(0) = a⁰."""
    plt = pyplot()
    groups = group_rows([r for r in rows if r["a_hat0"] == "a0"], "robot", "scenario")
    robots = list(dict.fromkeys(k[0] for k in groups))
    tasks = list(dict.fromkeys(k[1] for k in groups))
    fig, axes = plt.subplots(
        len(robots), len(tasks), figsize=(4 * len(tasks), 3 * len(robots)), squeeze=False
    )
    for (robot, name), members in groups.items():
        ax = axes[robots.index(robot), tasks.index(name)]
        for law in dict.fromkeys(r["law"] for r in members):
            series = [
                [to_float(v) for v in r["error_rms_windows_m"].split()]
                for r in members
                if r["law"] == law
            ]
            length = min(len(s) for s in series)
            median = np.median(np.array([s[:length] for s in series]), axis=0)
            width = to_float(members[0]["window_s"])
            ax.semilogy(width * np.arange(1, length + 1), np.maximum(median, 1e-9), "o-", label=law)
        ax.set_title(f"{robot} {name}")
        ax.set_xlabel("end of window [s]")
    for ax in axes[:, 0]:
        ax.set_ylabel("median error RMS [m] (floor 1e-9)")
    axes[0, 0].legend(fontsize=7)
    return save_figure(fig, out.with_suffix(".png"))


class _Given(argparse.Action):
    """Store the values and remember that the flag was given (``--robots`` beside ``--robot``)."""

    def __call__(self, parser: Any, namespace: Any, values: Any, option: Any = None) -> None:
        setattr(namespace, self.dest, values)
        setattr(namespace, f"{self.dest}_given", True)


def build_parser() -> runner.StudyParser:
    """The study's command line (the shared study flags plus the grid's)."""
    parser = runner.study_parser("adaptation", __doc__, "results/adaptation")
    what = "robots (not with --robot, which runs its one robot in their place)"
    runner.add_grid_argument(parser, "--robots", ROBOTS, QUICK_ROBOTS, str, what, action=_Given)
    parser.set_defaults(robots_given=False)
    runner.add_robot_arguments(parser)
    runner.add_grid_argument(parser, "--tasks", TASKS, QUICK_TASKS)
    parser.add_argument("--laws", nargs="+", help="default: every adaptation law")
    parser.add_argument("--solvers", nargs="+", default=["exact"], help="default: exact")
    sigma = runner.non_negative_float
    runner.add_grid_argument(parser, "--sigmas-mm", SIGMAS_MM, QUICK_SIGMAS_MM, sigma, "σ [mm]")
    runner.add_grid_argument(parser, "--seeds", SEEDS, 1, runner.positive_int, "seeds per σ")
    add_run_length_arguments(parser, (DURATION_S, QUICK_DURATION_S), (WINDOW_S, QUICK_WINDOW_S))
    return parser


def add_run_length_arguments(
    parser: Any, duration_s: tuple[float, float], window_s: tuple[float, float]
) -> None:
    """``--duration`` and ``--window`` [s] of the long-run studies: (full, --quick) defaults."""
    runner.add_duration_argument(parser, *duration_s)
    runner.add_grid_argument(parser, "--window", *window_s, runner.positive_float, "RMS window [s]")


def _run(args: Any) -> int:
    if args.robot is not None and args.robots_given:
        raise runner.UsageError(
            "--robot and --robots exclude each other: --robot runs its one robot in place of "
            "the --robots list"
        )
    with runner.usage_checks():
        runner.check_solvers(args.solvers)
        for law in args.laws or ():
            if law not in adaptation_names():
                raise UnknownNameError("adaptation law", law, adaptation_names())
        for robot in args.robots:
            robot_definition(robot)
    choice = runner.robot_choice(args)
    configs = configurations(
        args.robots,
        args.tasks,
        args.laws or adaptation_names(),
        [s * 1e-3 for s in args.sigmas_mm],
        args.seeds,
        args.seed,
        args.duration,
        args.window,
        args.solvers,
        choice,
    )
    sweep = runner.Sweep(run_one, configs, run_key, Row, error_row)
    return runner.run_study(sweep, args, partial(write_report, choice=choice), plot)


#: ``main(argv=None) -> int``: run the study (``--help`` lists its flags and exit status).
main = runner.study_entry(build_parser, _run)

if __name__ == "__main__":
    raise SystemExit(runner.run_as_script(__file__))
