"""Reproduce the chapter's Sect. 2.4 for every solver, side by side.

Question: do the chapter's claims (regulation and circle converge in ≈ 0.5 s; square-corner error
peaks ≈ [4e-3, 2e-3, 1.5e-3] m; u never leaves Ω; u saturates at the start of regulation) hold
for the RNN — and for every discrete QP solver and the JMPI/DLS baselines — on the same closed
loop?

Writes into ``--out``:

* ``summary.csv`` — the study's results file (:mod:`rr_toolkit.runner.results_file`: ``--resume``,
  ``--overwrite``, the folder lock): one row per scenario × solver (:class:`SummaryRow`; units
  in the column names: ``_s`` seconds, ``_m`` metres, ``_rad_s`` rad/s, ``_us``
  microseconds), with the settings the run used and every measurement the claims and the
  report need (computed from all cycles in the worker).  A run that raises becomes a row with
  ``status = error`` and the message.
* ``claims.csv`` — claim, chapter value, measured value per solver, verdict (:class:`ClaimRow`).
* ``runs/SCENARIO-SOLVER.csv`` — the per-cycle logs (columns: ``SimulationLog.columns``),
  each with its sidecar ``runs/SCENARIO-SOLVER.csv.meta.json`` (robot, frame, task, θ(0),
  trajectory, solver, dt, plant, adaptation law, columns: ``SimulationLog.describe``).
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
Off the chapter's arm and task (the JACO2, position) the files name them too:
``runs/SCENARIO-ROBOT-TASK-SOLVER.csv``, ``figures/SCENARIO-ROBOT-TASK-SOLVER.png`` and
``figures/SCENARIO-ROBOT-TASK-comparison.png`` (ROBOT: the short name, and the frame of a URDF
by path, e.g. ``circle-ur5_robot_tool0-position-exact.csv``); without the flags, or with
``--robot jaco2`` and the position task, today's names.  The chapter's claims are claims about
the JACO2: on another arm or task (by ``--robot``/``--task`` or a scenario file's ``robot``)
each is reported as the chapter's JACO2 threshold applied to that arm, with the verdict
``meets``/``misses`` (not ``agrees``/``disagrees``), in claims.csv and report.md alike.

Run: ``python studies/reproduce_chapter.py --out results`` (same as ``rr-toolkit reproduce``).
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial
from pathlib import Path
from typing import Any

from rr_toolkit.studies._reproduce_claims import ClaimRow, claim_rows
from rr_toolkit.studies._reproduce_outputs import OUTPUTS, write_outputs
from rr_toolkit.studies._reproduce_run import (
    Config,
    SummaryRow,
    arm_label,
    error_row,
    file_tag,
    on_chapter_arm,
    panel_solvers,
    run_one,
)

from rr_toolkit import runner
from rr_toolkit.loop.plant import PLANTS
from rr_toolkit.loop.scenarios import CHAPTER_SCENARIOS, Scenario, load_scenario
from rr_toolkit.qp.registry import available_solvers, get_solver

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


# -------------------------------------------------------------------------------- the CLI
def build_parser() -> runner.StudyParser:
    """The study's command line (also ``rr-toolkit reproduce``)."""
    parser = runner.StudyParser(
        prog="reproduce_chapter",
        description=__doc__.split("\n\n")[0] + " Writes summary.csv, claims.csv, runs/, "
        "figures/ and report.md into --out. With --robot/--task off the chapter's arm and task "
        "(the JACO2, position), the run and figure files are named SCENARIO-ROBOT-TASK-SOLVER "
        "and the claims are reported as the chapter's JACO2 thresholds applied to that robot "
        "(verdict meets/misses).",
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
    built = {c.scenario: c.build() for c in configs}
    write = partial(
        write_outputs,
        order=[run_key(c) for c in configs],
        figures=not args.no_figures,
        robot=None if choice.default else choice.label(configs[0].build().task),
        tags={name: file_tag(s, choice) for name, s in built.items()},
        applied_to={name: arm_label(s) for name, s in built.items() if not on_chapter_arm(s)},
    )
    return runner.run_study(sweep, args, write, lambda results, rows: None, outputs=OUTPUTS)


#: ``main(argv=None) -> int``: run the study (``--help`` lists its flags and exit status).
main = runner.study_entry(build_parser, _run)

if __name__ == "__main__":
    raise SystemExit(runner.run_as_script(__file__))
