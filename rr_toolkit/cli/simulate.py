"""``rr-toolkit simulate``: one closed-loop scenario with one solver, per-cycle CSV + JSON summary.

The module has two parts: the verb (its description, the run and its exit code), and, apart,
the settings: every flag of a scenario or controller setting (from
:data:`rr_toolkit.loop.settings.SETTINGS`) and its mapping onto the
:class:`~rr_toolkit.loop.scenario.Scenario` (:func:`_scenario_from_args`).  The outputs
(``--out``, ``--plot``, ``--animate``) are :mod:`rr_toolkit.cli.simulate_outputs`.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from typing import Any

from rr_toolkit.cli._parsing import command, output_file, print_json
from rr_toolkit.cli.simulate_outputs import (
    csv_meta_target,
    figure_inputs,
    plot_target,
    write_animation,
    write_outputs,
)
from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.core.outputs import (
    check_output_file,
    existing_folders,
    refuse_collisions,
    refuse_vanished,
)

__all__ = ["register", "run_simulate"]


# ---------------------------------------------------------------------------------- the verb
def _simulate_description() -> str:
    """``rr-toolkit simulate --help``'s text (it quotes the simulator's divergence limits)."""
    from rr_toolkit.loop.simulator import A_HAT_DRIFT_FACTOR, THETA_LIMIT_RAD, U_LIMIT_FACTOR

    return (
        "Closed loop of the chapter: position loop (2.6), redundancy resolution "
        "(2.10) by SOLVER, adaptation (2.9), the TRUE robot as plant. Writes the per-cycle CSV "
        "(--out) and prints a JSON summary: convergence_time_s (first time after which ||e|| "
        "stays below 1 mm), error RMS/max over the last half, per-axis peaks after the "
        "transient, max |u|, time outside Omega, fallback count, final a_hat, median/p95 "
        "whole-step time; a pose task (--task pose, m = 6) adds the orientation error, a robot "
        "with angle limits the time at a limit. --robot takes a name or any URDF file "
        "(with --frame). Every scenario value can be overridden here or in a TOML file. "
        "Exit 1 if the run diverged (u, theta or a_hat non-finite or beyond the sane range: "
        f"|a_hat - a_nominal| > {A_HAT_DRIFT_FACTOR:g} max(|a_nominal|, 0.1 m), |theta| > "
        f"{THETA_LIMIT_RAD:g} rad, |u| > {U_LIMIT_FACTOR:g} x max(largest speed bound, 1 rad/s); "
        "the summary says "
        "where) or if every cycle fell back; exit 2 on bad input, before the run."
    )


def _failure(summary: dict[str, Any]) -> str:
    """Why a finished run counts as failed (exit 1), or ``""``."""
    if summary.get("diverged"):
        return f"the run diverged ({summary.get('diverged_reason', 'non-finite state')})"
    cycles = summary.get("cycles", 0)
    if cycles and summary.get("fallback_count", 0) >= cycles:
        hint = summary.get("failure_hint", "")  # the likely cause and what to try
        return f"the solver solved none of the {cycles} cycles: every cycle fell back{hint}"
    return ""


def run_simulate(args: argparse.Namespace) -> int:
    """The ``simulate`` handler: outputs and inputs checked, the run, its outputs, exit 0 or 1."""
    out = None if args.out is None else check_output_file(args.out, what="--out")
    out_meta = None if args.out is None else csv_meta_target(args.out)
    plot = None if args.plot is None else plot_target(args.plot)
    animate = (
        None
        if args.animate is None
        else check_output_file(args.animate, what="--animate", suffixes=(".html",))
    )
    outputs = [("--out", out), ("--out's sidecar", out_meta), ("--plot", plot)]
    outputs.append(("--animate", animate))
    refuse_collisions([], outputs)
    folders = existing_folders(outputs)
    from rr_toolkit.core.progress import terminal_progress
    from rr_toolkit.loop.run_inputs import scenario_inputs
    from rr_toolkit.loop.scenarios import run_scenario
    from rr_toolkit.runner.arguments import parse_setting

    figure = None
    if plot is not None:  # started (or taken from main) before the run: it imports meanwhile
        from rr_toolkit.viz.figure_process import RunFigureProcess

        figure = RunFigureProcess.start()
    with figure or contextlib.nullcontext():
        scenario = _scenario_from_args(args)
        refuse_collisions(scenario_inputs(scenario, args.scenario), outputs)
        settings = dict(parse_setting(text) for text in args.setting)
        cycles = max(1, round(scenario.duration_s / scenario.dt_s))
        drawing = figure_inputs(args, scenario, cycles, figure) if plot is not None else (None, "")
        with terminal_progress(cycles, f"{scenario.name} / {args.solver}") as progress:
            log, summary = run_scenario(
                scenario, args.solver, settings, record_accuracy=args.accuracy, progress=progress
            )
        refuse_vanished(folders)
        write_outputs(args, (log, summary), (out, out_meta), plot, drawing, figure)
    if animate is not None and log.cycles:
        summary["animation"] = write_animation(args, log, scenario, animate)
    print_json(summary, indent=1)
    failure = _failure(summary)
    if failure:
        print(f"rr-toolkit simulate: {failure} (exit 1)", file=sys.stderr)
        return 1
    return 0


# ============================================================================================
# The settings: the flags of the scenario and controller settings, generated from their one
# declaration (rr_toolkit.loop.settings.SETTINGS: flag, help, parser), and their mapping onto
# the scenario (_scenario_from_args).  The run's own flags, not settings: --solver, --setting,
# --accuracy, --out, --plot, --animate.
# ============================================================================================


def _simulate_arguments(p: argparse.ArgumentParser) -> None:
    """``simulate``'s flags: scenario and robot, every setting of the table, the run's own.

    The settings' flags and their help come from :data:`rr_toolkit.loop.settings.SETTINGS`
    (:func:`~rr_toolkit.loop.setting_flags.add_setting_flags`); the run's: solver, outputs.
    """
    from rr_toolkit.loop.setting_flags import add_setting_flags
    from rr_toolkit.runner.arguments import add_scenario_arguments, repeatable

    add_scenario_arguments(p)
    add_setting_flags(p)
    p.add_argument("--solver", default="rnn", help="solver name (rr-toolkit solvers); default rnn")
    repeatable(p, "--setting", "solver setting, repeatable (e.g. --setting integrator=rk4)")
    p.add_argument(
        "--accuracy", action="store_true", help="also log ||u - u*|| against the exact solver"
    )
    p.add_argument("--out", type=output_file, help="write the per-cycle CSV here")
    p.add_argument(
        "--plot",
        type=output_file,
        help="write the chapter-style figure here (.png, .pdf, .svg: any matplotlib format)",
    )
    p.add_argument(
        "--animate",
        type=output_file,
        metavar="PATH",
        help="write a self-contained 3-D animation of the run here (.html, opens offline; "
        "needs rr-toolkit[viz])",
    )


def _scenario_from_args(args: argparse.Namespace) -> Any:
    """The ``--scenario`` with every setting flag given in place (and the robot flags')."""
    from rr_toolkit.loop.scenarios import load_scenario
    from rr_toolkit.loop.setting_flags import apply_settings, settings_from_args
    from rr_toolkit.runner.arguments import robot_from_args

    values = settings_from_args(args)
    robot = robot_from_args(args)
    if robot is not None:
        values["robot"] = robot
    scenario = apply_settings(load_scenario(args.scenario), values)
    if scenario.plant_settings and scenario.plant == "kinematic":
        raise InvalidInputError("--plant-setting and --delay-periods need --plant dynamic")
    scenario.check()
    return scenario


register = command(
    "simulate",
    _simulate_arguments,
    run_simulate,
    help="run one closed-loop scenario with one solver: per-cycle CSV + JSON summary",
    description=_simulate_description,
)
