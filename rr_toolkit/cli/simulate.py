"""``rr-toolkit simulate``: one closed-loop scenario with one solver, per-cycle CSV + JSON summary.

The module has two parts: the verb (its description, the run and its exit code), and, apart,
the settings: every flag of a scenario or controller setting and its mapping onto the
:class:`~rr_toolkit.loop.scenarios.Scenario` (:func:`_scenario_from_args`).  The outputs
(``--out``, ``--plot``, ``--animate``) are :mod:`rr_toolkit.cli.simulate_outputs`.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import sys
from typing import Any

from rr_toolkit.cli._parsing import command, is_set_name, output_file, print_json
from rr_toolkit.cli.simulate_outputs import (
    figure_inputs,
    plot_target,
    write_animation,
    write_outputs,
)
from rr_toolkit.core.errors import InvalidInputError, RRToolkitError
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
    plot = None if args.plot is None else plot_target(args.plot)
    animate = (
        None
        if args.animate is None
        else check_output_file(args.animate, what="--animate", suffixes=(".html",))
    )
    outputs = [("--out", out), ("--plot", plot), ("--animate", animate)]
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
        write_outputs(args, (log, summary), out, plot, drawing, figure)
    if animate is not None and log.cycles:
        summary["animation"] = write_animation(args, log, scenario, animate)
    print_json(summary, indent=1)
    failure = _failure(summary)
    if failure:
        print(f"rr-toolkit simulate: {failure} (exit 1)", file=sys.stderr)
        return 1
    return 0


# ============================================================================================
# The settings: the flags of the scenario and controller settings (their --help order is the
# order below), their parsers, and their mapping onto the scenario (_scenario_from_args).
# Kept together so that they can be generated from one declaration of the settings.  The
# run's own flags among them, not settings: --solver, --setting, --accuracy, --out, --plot,
# --animate.
# ============================================================================================


def _simulate_arguments(p: argparse.ArgumentParser) -> None:
    """``simulate``'s flags: scenario, robot, task, perturbation; then the groups below."""
    from rr_toolkit.runner.arguments import add_scenario_arguments

    add_scenario_arguments(p)
    p.add_argument(
        "--task",
        help="position (m = 3, default) or pose: position and orientation (m = 6, n >= 6)",
    )
    p.add_argument("--k-o", type=float, help="orientation gain k_o [1/s] of the pose task")
    p.add_argument(
        "--perturb",
        type=float,
        metavar="SIGMA",
        help="std [m] of the seeded perturbation of the plant's joint placements (default "
        "0.01 on robots whose true parameters equal the nominal ones, i.e. all but jaco2; "
        "0 for none)",
    )
    p.add_argument("--perturb-seed", type=int, help="seed of that perturbation (default 0)")
    _simulate_controller_arguments(p)
    _simulate_plant_arguments(p)
    _simulate_run_arguments(p)


def _simulate_controller_arguments(p: argparse.ArgumentParser) -> None:
    """``simulate``: the solver, the controller, the adaptation law."""
    from rr_toolkit.runner.arguments import repeatable

    p.add_argument("--solver", default="rnn", help="solver name (rr-toolkit solvers); default rnn")
    repeatable(p, "--setting", "solver setting, repeatable (e.g. --setting integrator=rk4)")
    p.add_argument("--dt", type=float, help="control period [s] (default 0.001)")
    p.add_argument("--duration", type=float, help="simulated time [s] (default 20)")
    p.add_argument("--no-adapt", action="store_true", help="switch the adaptation law (2.9) off")
    p.add_argument(
        "--adaptation",
        metavar="NAME",
        help="adaptation law: chapter ((2.9), default), feasible-only, dead-zone, sigma, "
        "projection, off (equations: rr_toolkit.loop.adaptation)",
    )
    repeatable(
        p,
        "--adaptation-setting",
        "adaptation-law setting, repeatable (e.g. --adaptation-setting threshold_m=0.002)",
    )
    p.add_argument("--epsilon", type=float, help="RNN time constant epsilon [s] (default 0.008)")
    p.add_argument("--k", type=float, help="position-loop gain k [1/s] (default 8)")
    p.add_argument("--rho", type=float, help="finite-time exponent rho (default 1 = (2.6))")
    p.add_argument("--gamma", type=float, help="adaptation gain, Gamma = gamma I (default 0.5)")
    p.add_argument(
        "--speed-limit",
        help="speed box: +-VALUE [rad/s], or 'urdf' for the robot's URDF limits (default 2, "
        "the chapter's)",
    )
    p.add_argument(
        "--alpha",
        help="angle-limit gain alpha [1/s] of (2.10c), 'off', or 'auto' (default: 10 on robots "
        "whose URDF has angle limits, off on the others)",
    )
    p.add_argument(
        "--fallback",
        help="fallback policy for unsolved cycles: least_squares (default), box_least_squares, "
        "task_scaling, zero",
    )
    p.add_argument(
        "--baselines-behind-fallback",
        action="store_true",
        help="put the JMPI/DLS baselines behind the fallback policy too (default: they apply "
        "their own clipped answer every cycle, as published)",
    )
    p.add_argument(
        "--outside-omega",
        choices=("clip", "fallback"),
        help="a usable answer outside Omega is clipped onto it and counted (clip, default) or "
        "replaced by the fallback (fallback)",
    )


def _simulate_plant_arguments(p: argparse.ArgumentParser) -> None:
    """``simulate``: â(0), the plant and its parameters."""
    from rr_toolkit.runner.arguments import repeatable

    p.add_argument("--a-hat0", help="initial estimate: set name (nominal, true, ...) or values")
    p.add_argument("--plant-params", help="plant parameters: set name or values (default true)")
    p.add_argument(
        "--plant",
        choices=("kinematic", "dynamic", "mujoco"),
        help="kinematic (default, the chapter's theta <- theta + u dt), dynamic (the true "
        "arm's rigid-body dynamics at 10 kHz under a computed-torque joint servo, URDF torque "
        "limits) or mujoco (the same arm simulated by MuJoCo); see rr_toolkit.loop.plant",
    )
    repeatable(
        p,
        "--plant-setting",
        "dynamic-plant setting, repeatable (inner_rate_hz, integrator=euler|rk4, "
        "bandwidth_hz, gravity=estimated|true|none, torque_limits=urdf|none, ...)",
    )
    p.add_argument(
        "--delay-periods",
        type=int,
        help="dynamic plant: u reaches the joints this many control periods late (default 0)",
    )


def _simulate_run_arguments(p: argparse.ArgumentParser) -> None:
    """``simulate``: θ(0), measurement noise, outputs."""
    p.add_argument("--theta0", help="initial joint angles [rad], comma-separated")
    p.add_argument("--noise", type=float, help="measurement noise std on x [m] (default 0)")
    p.add_argument("--seed", type=int, help="seed of the measurement noise (default 0)")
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


def _parameter_spec(text: str | None, flag: str) -> str | list[float] | None:
    if text is None:
        return None
    if is_set_name(text):
        return text
    from rr_toolkit.core._validation import parse_float_list

    return parse_float_list(text, flag).tolist()


def _speed_limit(text: str) -> float | None:
    """``--speed-limit``: ``urdf`` (None: the robot's URDF limits) or a number [rad/s]."""
    if text.strip().lower() == "urdf":
        return None
    try:
        return float(text)  # a non-finite or non-positive value: the Scenario's check says so
    except ValueError:
        raise RRToolkitError(
            f"--speed-limit takes a number [rad/s] or 'urdf', got {text!r}"
        ) from None


def _alpha(text: str | None) -> float | str | None:
    """``--alpha``: a number [1/s], ``off`` or ``auto`` (``None``: the scenario's)."""
    if text is None or text.strip().lower() in ("off", "auto"):
        return None if text is None else text.strip().lower()
    try:
        return float(text)  # a non-positive value: the Scenario's check says so
    except ValueError:
        raise InvalidInputError(
            f"--alpha takes a number [1/s], 'off' or 'auto', got {text!r}"
        ) from None


def _scenario_from_args(args: argparse.Namespace) -> Any:
    from rr_toolkit.core._validation import parse_float_list
    from rr_toolkit.loop.scenarios import load_scenario
    from rr_toolkit.runner.arguments import parse_setting, robot_from_args

    scenario = load_scenario(args.scenario).with_overrides(
        robot=robot_from_args(args),
        task=args.task,
        k_o=args.k_o,
        perturb_sigma_m=args.perturb,
        perturb_seed=args.perturb_seed,
        dt_s=args.dt,
        duration_s=args.duration,
        epsilon_s=args.epsilon,
        k=args.k,
        rho=args.rho,
        gamma=args.gamma,
        alpha=_alpha(args.alpha),
        fallback=args.fallback,
        a_hat0=_parameter_spec(args.a_hat0, "--a-hat0"),
        plant_params=_parameter_spec(args.plant_params, "--plant-params"),
        theta0_rad=None
        if args.theta0 is None
        else parse_float_list(args.theta0, "--theta0").tolist(),
        noise_std_m=args.noise,
        seed=args.seed,
        adapt=False if args.no_adapt else None,
    )
    if args.speed_limit is not None:
        scenario = dataclasses.replace(scenario, speed_limit_rad_s=_speed_limit(args.speed_limit))
    plant_settings = dict(scenario.plant_settings)
    plant_settings.update(_plant_setting(text) for text in args.plant_setting)
    if args.delay_periods is not None:
        plant_settings["delay_periods"] = args.delay_periods
    scenario = scenario.with_overrides(
        plant=args.plant,
        plant_settings=plant_settings or None,
        fallback_for_baselines=True if args.baselines_behind_fallback else None,
        adaptation=args.adaptation,
        adaptation_settings=dict(parse_setting(t) for t in args.adaptation_setting) or None,
        outside_omega=args.outside_omega,
    )
    if scenario.plant_settings and scenario.plant == "kinematic":
        raise InvalidInputError("--plant-setting and --delay-periods need --plant dynamic")
    scenario.check()
    return scenario


#: Dynamic-plant settings whose values are names (kept as text: ``gravity=true`` names the model).
_PLANT_CHOICE_SETTINGS = ("gravity", "integrator", "torque_limits")


def _plant_setting(text: str) -> tuple[str, Any]:
    """``--plant-setting KEY=VALUE``: numbers parsed, the choice settings kept as names."""
    from rr_toolkit.runner.arguments import parse_setting

    key, value = parse_setting(text)
    if key in _PLANT_CHOICE_SETTINGS:
        return key, text.partition("=")[2].strip()
    return key, value


register = command(
    "simulate",
    _simulate_arguments,
    run_simulate,
    help="run one closed-loop scenario with one solver: per-cycle CSV + JSON summary",
    description=_simulate_description,
)
