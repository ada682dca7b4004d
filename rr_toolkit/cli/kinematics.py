"""``rr-toolkit kinematics``: x, J, R, J_pose (and Y with ``--u``) of a robot, as JSON."""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from rr_toolkit.cli._parsing import command, is_set_name, print_json
from rr_toolkit.core.errors import InvalidInputError

__all__ = ["register", "run_kinematics"]


def _kinematics_arguments(p: argparse.ArgumentParser) -> None:
    from rr_toolkit.runner.arguments import add_robot_arguments

    add_robot_arguments(p, required=True)
    p.add_argument("--theta", required=True, help="joint angles [rad], comma-separated")
    p.add_argument(
        "--params",
        default="true",
        help="parameter set name (true, nominal, or a robot-specific set such as jaco2's "
        "firmware) or comma-separated values [m]; default: true",
    )
    p.add_argument("--u", help="joint velocities [rad/s], comma-separated: also print Y")


def run_kinematics(args: argparse.Namespace) -> int:
    """The ``kinematics`` handler: the JSON of the robot's kinematics at ``--theta``."""
    import numpy as np

    from rr_toolkit.core._validation import parse_float_list
    from rr_toolkit.model.registry import load_robot_spec
    from rr_toolkit.runner.arguments import robot_from_args

    spec = robot_from_args(args)
    robot = load_robot_spec(spec if spec is not None else args.robot)
    theta = robot.check_theta(parse_float_list(args.theta, "--theta"))
    if is_set_name(args.params):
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
        "R": robot.rotation(theta, params).tolist(),
        "J_pose": robot.frame_jacobian(theta, params).tolist(),
    }
    if args.u is not None:
        u = robot.check_velocity(parse_float_list(args.u, "--u"))
        out["u"] = u.tolist()
        out["Y"] = robot.regressor(theta, u).tolist()
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow is refused below
            out["Y_a"] = (robot.regressor(theta, u) @ params).tolist()
    _refuse_non_finite(out, ("x", "J", "R", "J_pose", "Y", "Y_a"))
    print_json(out)
    return 0


def _refuse_non_finite(out: dict[str, object], keys: Sequence[str]) -> None:
    """Refuse a result that overflowed (``--params 1e308,...``): name the entries affected."""
    import numpy as np

    bad = [key for key in keys if key in out and not np.isfinite(np.asarray(out[key])).all()]
    if bad:
        raise InvalidInputError(
            f"the kinematics overflow for these --theta/--params/--u: {', '.join(bad)} not "
            "finite; give values of a physical size (lengths in metres)"
        )


register = command(
    "kinematics",
    _kinematics_arguments,
    run_kinematics,
    help="print x, J, R, the 6-row J_pose (and Y with --u) as JSON",
    description="Forward kinematics of ROBOT at joint angles THETA: end-effector position x "
    "[m], position Jacobian J [m/rad] in the base frame, orientation R, the pose task's "
    "6-row frame Jacobian J_pose = [J_v; J_omega] (world-aligned), and with --u the "
    "kinematic regressor Y(theta, u) (J(theta, a) u = Y(theta, u) a). ROBOT is a name or "
    "a URDF file (with --frame).",
)
