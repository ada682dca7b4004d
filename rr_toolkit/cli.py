"""The ``rr-toolkit`` command line: one verb per capability, ``--help`` on each."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence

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
