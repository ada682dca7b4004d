"""Command-line arguments shared by the ``rr-toolkit`` verbs and the studies.

The robot and scenario flags (``--robot NAME|FILE.urdf``, ``--frame``, ``--lock-joint``,
``--scenario``), their reading back into a robot spec, ``key=value`` settings and
:func:`say`, the one way a verb or a study prints its documented output.  It sits below the
command line (:mod:`rr_toolkit.cli`) so that the study runner and the QP export use the same
parsers without importing it.
"""

from __future__ import annotations

import argparse
import io
import os
from typing import Any

from rr_toolkit.core.errors import InvalidInputError, UnknownNameError
from rr_toolkit.core.text_values import parse_setting

__all__ = [
    "HELD_OUTPUT",
    "add_robot_arguments",
    "add_scenario_arguments",
    "looks_like_path",
    "parse_setting",
    "repeatable",
    "robot_from_args",
    "say",
]

#: The running verb's documented output, held until it is done (:func:`say`; the command
#: line's dispatcher pushes one buffer per verb and writes it to stdout once the verb is done).
HELD_OUTPUT: list[io.StringIO] = []


def say(text: str = "") -> None:
    """Print one line of the verb's documented output.

    Inside :func:`rr_toolkit.cli.main` it is held and written to stdout once the verb is done,
    while anything else printed meanwhile (a plugin, a library) goes to stderr and cannot
    corrupt it.
    """
    if HELD_OUTPUT:
        HELD_OUTPUT[-1].write(text + "\n")
    else:
        print(text)


def repeatable(
    p: argparse.ArgumentParser, flag: str, help: str, metavar: str = "KEY=VALUE"
) -> None:
    """Add ``flag``, one value each time it is given, collected in a list (``[]`` if never)."""
    p.add_argument(flag, action="append", default=[], metavar=metavar, help=help)


# ------------------------------------------------------------------------- robot arguments
def add_robot_arguments(p: argparse.ArgumentParser, required: bool = False) -> None:
    """Add ``--robot NAME|FILE.urdf`` (positional if ``required``), ``--frame``, ``--lock-joint``.

    A registered robot by name, or any URDF by path with its end-effector frame.
    """
    from rr_toolkit.model.registry import robot_names

    robot_help = (
        f"robot name ({', '.join(robot_names())}) or a URDF file, given as a path: with a '/' "
        "or ending in .urdf (a registered name always wins; then --frame is needed)"
    )
    if required:
        p.add_argument("robot", help=robot_help)
    else:
        p.add_argument("--robot", help=f"{robot_help}; default: the scenario's")
    p.add_argument("--frame", help="end-effector frame of a URDF given by path")
    repeatable(
        p,
        "--lock-joint",
        "hold this joint of a URDF given by path at its neutral value (repeatable, each "
        "joint once)",
        metavar="NAME",
    )


def add_scenario_arguments(p: argparse.ArgumentParser, repeatable: bool = False) -> None:
    """Add ``--scenario NAME|FILE`` (given once, or ``repeatable``) and the robot arguments.

    A built-in scenario by name or a TOML file, default ``regulation`` (when ``repeatable``,
    the list is ``None`` if the flag is never given); then :func:`add_robot_arguments`.
    """
    from rr_toolkit.loop.scenarios import scenario_names

    names = ", ".join(scenario_names())
    if repeatable:
        p.add_argument(
            "--scenario",
            action="append",
            metavar="NAME|FILE",
            help=f"built-in scenario ({names}) or a TOML file; repeatable; default regulation",
        )
    else:
        p.add_argument(
            "--scenario",
            default="regulation",
            help=f"built-in ({names}) or a TOML file; default regulation",
        )
    add_robot_arguments(p)


def looks_like_path(text: str) -> bool:
    """Whether a ``--robot`` value is a URDF path: it holds a folder separator or ends in .urdf.

    A registered robot's name always wins: a stray file ``./jaco2`` in the current folder does
    not turn ``--robot jaco2`` into a path; write ``./jaco2`` to mean the file.
    """
    separators = {os.sep} | ({os.altsep} if os.altsep else set())
    return text.lower().endswith(".urdf") or any(sep in text for sep in separators)


def _lock_joints(names: list[str]) -> list[str]:
    """``--lock-joint`` values, each given once."""
    seen: set[str] = set()
    for name in names:
        if name in seen:
            raise InvalidInputError(f"--lock-joint {name} is given twice; name each joint once")
        seen.add(name)
    return list(names)


def robot_from_args(args: argparse.Namespace) -> str | dict[str, Any] | None:
    """The robot spec of ``--robot/--frame/--lock-joint``: a name, a URDF table, or ``None``.

    A registered robot's name is that robot; any other value must look like a path
    (:func:`looks_like_path`: a ``/`` in it or a ``.urdf`` ending) and is a URDF file (made
    absolute: it is relative to the current folder); ``--frame`` is required with it and
    refused without it.  A joint given twice to ``--lock-joint`` is refused.
    """
    from rr_toolkit.model.registry import robot_names

    text = args.robot
    if text is None:
        if args.frame is not None or args.lock_joint:
            raise InvalidInputError("--frame and --lock-joint need --robot FILE.urdf")
        return None
    names = robot_names()
    if text not in names and not looks_like_path(text):
        raise UnknownNameError(
            "robot",
            text,
            names,
            hint="A URDF file is given by a path with a '/' in it or ending in .urdf "
            f"(e.g. ./{text})",
        )
    if text not in names:
        if args.frame is None:
            raise InvalidInputError(
                f"--robot {text} is a URDF file: name its end-effector frame with --frame"
            )
        locked = _lock_joints(args.lock_joint)
        return {"urdf": os.path.abspath(text), "frame": args.frame, "lock_joints": locked}
    if args.frame is not None or args.lock_joint:
        raise InvalidInputError(
            f"--frame and --lock-joint apply to a URDF given by path, not to robot {text!r}"
        )
    return text
