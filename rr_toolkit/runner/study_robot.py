"""The robot and task a study runs on: ``--robot/--frame/--lock-joint/--task``.

:func:`add_robot_arguments` adds the flags (the command line's own parser of the robot flags,
:mod:`rr_toolkit.runner.arguments`, plus ``--task``); :func:`robot_choice` reads them back into
a :class:`RobotChoice`, checked before any work.  Without them (:data:`OWN_ROBOTS`) a study
runs its own robots and tasks.
"""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any

from rr_toolkit.runner import arguments
from rr_toolkit.runner.exit_status import usage_checks

__all__ = ["OWN_ROBOTS", "RobotChoice", "add_robot_arguments", "robot_choice", "spec_text"]


@dataclasses.dataclass(frozen=True)
class RobotChoice:
    """The robot and task a study's ``--robot/--frame/--lock-joint/--task`` ask for.

    Attributes:
        spec: the scenario's ``robot`` value (a registered name or a URDF table
            ``{urdf, frame, lock_joints}``), ``None`` when ``--robot`` is not given.
        task: ``position`` or ``pose``, ``None`` when ``--task`` is not given.

    Both ``None`` (:attr:`default`): the study runs its own robots and tasks, as without flags.
    """

    spec: str | dict[str, Any] | None = None
    task: str | None = None

    def __hash__(self) -> int:
        return hash((repr(self.spec), self.task))

    @property
    def default(self) -> bool:
        """Whether no flag was given (the study's own robots and tasks)."""
        return self.spec is None and self.task is None

    def label(self, scenario_task: str = "position") -> str:
        """``ur5_robot (tool0), position task``: the robot's short name, frame and task.

        ``scenario_task``: the task named when ``--task`` is not given (the scenarios').
        """
        from rr_toolkit.model.registry import robot_label

        if self.spec is None:
            robot = "the scenario's robot"
        elif isinstance(self.spec, str):
            robot = self.spec
        else:
            robot = f"{robot_label(self.spec)} ({self.spec['frame']})"
        return f"{robot}, {self.task or scenario_task} task"

    @property
    def key(self) -> str:
        """The part of a run key this choice adds: empty when :attr:`default`."""
        if self.default:
            return ""
        spec = self.spec
        robot = spec if isinstance(spec, str) or spec is None else spec_text(spec)
        return f"robot={robot}/task={self.task or 'scenario'}"

    def overrides(self) -> dict[str, Any]:
        """Keyword arguments of ``Scenario.with_overrides`` (``None`` values: left alone)."""
        return {"robot": self.spec, "task": self.task}


#: No ``--robot`` nor ``--task``: every study runs its own robots and tasks.
OWN_ROBOTS = RobotChoice()


def spec_text(spec: dict[str, Any]) -> str:
    """A URDF table as one line: ``urdf#frame`` plus ``-joint`` per locked joint."""
    locked = "".join(f"-{name}" for name in spec.get("lock_joints") or ())
    return f"{spec['urdf']}#{spec['frame']}{locked}"


def add_robot_arguments(parser: Any) -> None:
    """A study's ``--robot/--frame/--lock-joint`` (the CLI's own parser of them) and ``--task``.

    Read back with :func:`robot_choice`.  Without them the study runs its own robots.
    """
    from rr_toolkit.loop.scenarios import TASKS

    arguments.add_robot_arguments(parser)
    parser.add_argument(
        "--task",
        choices=TASKS,
        help="position (m = 3) or pose (m = 6, n >= 6); default: each scenario's",
    )


def robot_choice(args: argparse.Namespace) -> RobotChoice:
    """The :class:`RobotChoice` of :func:`add_robot_arguments`' flags (checked: exit 2)."""
    with usage_checks():
        spec = arguments.robot_from_args(args)
        if spec is not None:
            from rr_toolkit.model.registry import load_robot_spec

            load_robot_spec(spec)  # a bad URDF or frame fails here, before any run
    return RobotChoice(spec, args.task)
