"""The ``rr-toolkit`` command line: one verb per capability, ``--help`` on each."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ._validation import parse_float_list
from .errors import RRToolkitError
from .robot import load_robot, robot_names

__all__ = ["build_parser", "main"]

Handler = Callable[[argparse.Namespace], int]
_VERBS: list[Callable[[argparse._SubParsersAction], None]] = []


def verb(register: Callable[[argparse._SubParsersAction], None]) -> Callable:
    """Record a function that adds one sub-command to the parser."""
    _VERBS.append(register)
    return register


def _print_json(payload: object) -> None:
    print(json.dumps(payload, indent=2, allow_nan=True))


# ------------------------------------------------------------------------------------ robots
@verb
def _robots(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "robots",
        help="list the robots with n, m, l and end-effector frame",
        description="List the robots load_robot() knows: joints n, task dimension m, "
        "parameters l, end-effector frame. --json prints each robot's full description.",
    )
    p.add_argument("--json", action="store_true", help="print full descriptions as JSON")
    p.set_defaults(handler=_run_robots)


def _run_robots(args: argparse.Namespace) -> int:
    robots = [load_robot(name) for name in robot_names()]
    if args.json:
        _print_json([r.describe() for r in robots])
        return 0
    print(f"{'robot':8} {'n':>2} {'m':>2} {'l':>3}  frame")
    for r in robots:
        print(f"{r.name:8} {r.n:>2} {r.m:>2} {r.l:>3}  {r.frame}")
    return 0


# -------------------------------------------------------------------------------- kinematics
@verb
def _kinematics(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "kinematics",
        help="print x, J (and Y with --u) as JSON",
        description="Forward kinematics of ROBOT at joint angles THETA: end-effector position x "
        "[m], position Jacobian J [m/rad] in the base frame, and with --u the kinematic "
        "regressor Y(theta, u) (J(theta, a) u = Y(theta, u) a).",
    )
    p.add_argument("robot", help=f"robot name: {', '.join(robot_names())}")
    p.add_argument("--theta", required=True, help="joint angles [rad], comma-separated")
    p.add_argument(
        "--params",
        default="true",
        help="parameter set name (true, nominal, or a robot-specific set such as jaco2's "
        "firmware) or comma-separated values [m]; default: true",
    )
    p.add_argument("--u", help="joint velocities [rad/s], comma-separated: also print Y")
    p.set_defaults(handler=_run_kinematics)


def _run_kinematics(args: argparse.Namespace) -> int:
    robot = load_robot(args.robot)
    theta = robot.check_theta(parse_float_list(args.theta, "--theta"))
    if args.params and args.params[0].isalpha():
        params = robot.parameter_set(args.params)
    else:
        params = robot.check_parameters(parse_float_list(args.params, "--params"))
    out: dict[str, object] = {
        "robot": robot.name,
        "frame": robot.frame,
        "theta": theta.tolist(),
        "params": dict(zip(robot.parameter_names, params.tolist(), strict=True)),
        "x": robot.position(theta, params).tolist(),
        "J": robot.jacobian(theta, params).tolist(),
    }
    if args.u is not None:
        u = robot.check_velocity(parse_float_list(args.u, "--u"))
        out["u"] = u.tolist()
        out["Y"] = robot.regressor(theta, u).tolist()
        out["Y_a"] = (robot.regressor(theta, u) @ params).tolist()
    _print_json(out)
    return 0


# ----------------------------------------------------------------------------------- solvers
@verb
def _solvers(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "solvers",
        help="list every known solver: available or not, with the install command",
        description="List the solvers registered in the entry-point group rr_toolkit.solvers "
        "(built-ins and plugins alike): whether the backend is installed, and if not, the "
        "pip command that installs it.",
    )
    p.add_argument("--json", action="store_true", help="print as JSON")
    p.set_defaults(handler=_run_solvers)


def _run_solvers(args: argparse.Namespace) -> int:
    from .solver import known_solvers

    infos = known_solvers()
    if args.json:
        _print_json([info.__dict__ for info in infos])
        return 0
    width = max(len(info.name) for info in infos)
    for info in infos:
        state = "available" if info.available else f"unavailable ({info.install})"
        print(f"{info.name:{width}}  {state:40}  {info.description}")
    return 0


# ---------------------------------------------------------------------------------- simulate
def parse_setting(text: str) -> tuple[str, Any]:
    """Parse ``key=value`` (value: int, float, true/false, none, or a string)."""
    key, sep, raw = text.partition("=")
    if not sep or not key:
        raise RRToolkitError(f"settings are key=value, got {text!r}")
    lowered = raw.strip().lower()
    if lowered in ("true", "false"):
        return key, lowered == "true"
    if lowered in ("none", "null"):
        return key, None
    for kind in (int, float):
        try:
            return key, kind(raw)
        except ValueError:
            pass
    return key, raw


def _parameter_spec(text: str | None) -> str | list[float] | None:
    if text is None:
        return None
    if text[0].isalpha():
        return text
    return parse_float_list(text, "parameters").tolist()


def _speed_limit(text: str) -> float | None:
    """``--speed-limit``: ``urdf`` (None: the robot's URDF limits) or a number [rad/s]."""
    if text.strip().lower() == "urdf":
        return None
    try:
        return float(text)
    except ValueError:
        raise RRToolkitError(
            f"--speed-limit takes a number [rad/s] or 'urdf', got {text!r}"
        ) from None


@verb
def _simulate(sub: argparse._SubParsersAction) -> None:
    from .scenarios import scenario_names

    p = sub.add_parser(
        "simulate",
        help="run one closed-loop scenario with one solver: per-cycle CSV + JSON summary",
        description="Closed loop of the chapter: position loop (2.6), redundancy resolution "
        "(2.10) by SOLVER, adaptation (2.9), the TRUE robot as plant. Writes the per-cycle CSV "
        "(--out) and prints a JSON summary: convergence_time_s (first time after which ||e|| "
        "stays below 1 mm), error RMS/max over the last half, per-axis peaks after the "
        "transient, max |u|, time outside Omega, fallback count, final a_hat, median/p95 "
        "whole-step time. Every scenario value can be overridden here or in a TOML file.",
    )
    p.add_argument(
        "--scenario",
        default="regulation",
        help=f"built-in ({', '.join(scenario_names())}) or a TOML file; default regulation",
    )
    p.add_argument("--robot", help="robot name (default: the scenario's, jaco2)")
    p.add_argument("--solver", default="rnn", help="solver name (rr-toolkit solvers); default rnn")
    p.add_argument(
        "--setting",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="solver setting, repeatable (e.g. --setting integrator=rk4)",
    )
    p.add_argument("--dt", type=float, help="control period [s] (default 0.001)")
    p.add_argument("--duration", type=float, help="simulated time [s] (default 20)")
    p.add_argument("--no-adapt", action="store_true", help="switch the adaptation law (2.9) off")
    p.add_argument("--epsilon", type=float, help="RNN time constant epsilon [s] (default 0.008)")
    p.add_argument("--k", type=float, help="position-loop gain k [1/s] (default 8)")
    p.add_argument("--rho", type=float, help="finite-time exponent rho (default 1 = (2.6))")
    p.add_argument("--gamma", type=float, help="adaptation gain, Gamma = gamma I (default 0.5)")
    p.add_argument(
        "--speed-limit",
        help="speed box: +-VALUE [rad/s], or 'urdf' for the robot's URDF limits (default 2, "
        "the chapter's)",
    )
    p.add_argument("--alpha", type=float, help="angle-limit gain alpha [1/s] (default: off)")
    p.add_argument(
        "--fallback",
        help="fallback policy for unsolved cycles: least_squares (default), box_least_squares, "
        "task_scaling, zero",
    )
    p.add_argument("--a-hat0", help="initial estimate: set name (nominal, true, ...) or values")
    p.add_argument("--plant-params", help="plant parameters: set name or values (default true)")
    p.add_argument("--theta0", help="initial joint angles [rad], comma-separated")
    p.add_argument("--noise", type=float, help="measurement noise std on x [m] (default 0)")
    p.add_argument("--seed", type=int, help="seed of the measurement noise (default 0)")
    p.add_argument(
        "--accuracy", action="store_true", help="also log ||u - u*|| against the exact solver"
    )
    p.add_argument("--out", type=Path, help="write the per-cycle CSV here")
    p.add_argument("--plot", type=Path, help="write the chapter-style figure here (PNG)")
    p.set_defaults(handler=_run_simulate)


def _run_simulate(args: argparse.Namespace) -> int:
    from .scenarios import load_scenario, run_scenario

    scenario = load_scenario(args.scenario).with_overrides(
        robot=args.robot,
        dt_s=args.dt,
        duration_s=args.duration,
        epsilon_s=args.epsilon,
        k=args.k,
        rho=args.rho,
        gamma=args.gamma,
        alpha=args.alpha,
        fallback=args.fallback,
        a_hat0=_parameter_spec(args.a_hat0),
        plant_params=_parameter_spec(args.plant_params),
        theta0_rad=None
        if args.theta0 is None
        else parse_float_list(args.theta0, "--theta0").tolist(),
        noise_std_m=args.noise,
        seed=args.seed,
        adapt=False if args.no_adapt else None,
    )
    if args.speed_limit is not None:
        scenario = dataclasses.replace(scenario, speed_limit_rad_s=_speed_limit(args.speed_limit))
    settings = dict(parse_setting(text) for text in args.setting)
    log, summary = run_scenario(scenario, args.solver, settings, record_accuracy=args.accuracy)
    if args.out:
        log.write_csv(args.out)
        summary["csv"] = str(args.out)
    if args.plot:
        from .plotting import plot_run

        plot_run(log, scenario.build_robot(), args.plot, f"{scenario.name} - {args.solver}")
        summary["plot"] = str(args.plot)
    print(json.dumps(summary, indent=1))
    return 0


# --------------------------------------------------------------------------------- reproduce
@verb
def _reproduce(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "reproduce",
        help="the main job: the chapter's three scenarios for every solver -> CSV, figures",
        description="Run regulation, circle and square (the chapter's Sect. 2.4) for the RNN and "
        "every available discrete solver and baseline; write DIR/summary.csv (scenario x "
        "solver), DIR/claims.csv (claim, chapter value, measured value, verdict), DIR/runs/*.csv "
        "(per-cycle logs), DIR/figures/*.png and DIR/report.md. Same as "
        "'python studies/reproduce_chapter.py'.",
    )
    p.add_argument("--out", type=Path, default=Path("results"), help="output folder (results)")
    p.add_argument("--seed", type=int, default=0, help="seed of the measurement noise")
    p.add_argument("--solvers", nargs="+", help="solver names (default: rnn + every available)")
    p.add_argument("--scenarios", nargs="+", help="subset of regulation circle square")
    p.add_argument("--duration", type=float, help="override the 20 s run length [s]")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    p.add_argument(
        "--csv-every", type=int, default=10, help="keep every k-th cycle in runs/*.csv (10)"
    )
    p.set_defaults(handler=_run_reproduce)


def _run_reproduce(args: argparse.Namespace) -> int:
    from .studies import reproduce_chapter

    argv = ["--out", str(args.out), "--seed", str(args.seed), "--workers", str(args.workers)]
    argv += ["--csv-every", str(args.csv_every)]
    if args.solvers:
        argv += ["--solvers", *args.solvers]
    if args.scenarios:
        argv += ["--scenarios", *args.scenarios]
    if args.duration is not None:
        argv += ["--duration", str(args.duration)]
    if args.no_figures:
        argv.append("--no-figures")
    return reproduce_chapter.main(argv)


# -------------------------------------------------------------------------------- export-qps
@verb
def _export_qps(sub: argparse._SubParsersAction) -> None:
    from .qp_export import add_export_parser

    add_export_parser(sub)


# ------------------------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (every verb registered with :func:`verb`)."""
    parser = argparse.ArgumentParser(
        prog="rr-toolkit",
        description="Velocity-level redundancy resolution under uncertain kinematics: robots, "
        "solvers, the chapter's closed loop, and studies. Run 'rr-toolkit VERB --help'.",
    )
    sub = parser.add_subparsers(dest="verb", metavar="VERB", required=True)
    for register in _VERBS:
        register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``rr-toolkit`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Handler = args.handler
    try:
        return handler(args)
    except RRToolkitError as exc:
        print(f"rr-toolkit {args.verb}: error: {exc}", file=sys.stderr)
        return 2


np.set_printoptions(precision=6, suppress=True)

if __name__ == "__main__":
    raise SystemExit(main())
