"""Robot definitions loadable by name with :func:`rr_toolkit.load_robot`.

Each :class:`RobotDefinition` says where the URDF is, which frame is the end effector, which
joint-placement translation components are the uncertain kinematic parameters, and the named
parameter sets.  ``jaco2`` is generated from the chapter's DH table (committed URDF +
``generate_jaco2_urdf.py``); ``kinova`` and ``panda`` are example-robot-data's URDFs, found where
the installed wheel puts them (never copied).
"""

from __future__ import annotations

import importlib.metadata
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import ModelFileError, UnknownNameError
from . import jaco2

__all__ = [
    "ROBOTS",
    "ParameterSpec",
    "RobotDefinition",
    "example_robot_data_dir",
    "get_definition",
]


@dataclass(frozen=True)
class ParameterSpec:
    """One uncertain parameter: component ``axis`` (0=x, 1=y, 2=z) of a placement translation.

    ``owner`` is a joint name (the joint's placement in its parent joint's frame) or the
    end-effector frame's name (its placement on its parent joint).  ``label`` is the name users
    see, e.g. ``"d4"`` or ``"panda_joint3.y"``.
    """

    label: str
    owner: str
    axis: int


@dataclass(frozen=True)
class RobotDefinition:
    """Everything needed to build a :class:`rr_toolkit.Robot` from a URDF."""

    name: str
    description: str
    urdf: Callable[[], Path]
    frame: str
    default_theta: tuple[float, ...]
    #: Explicit parameter list, or ``None`` for "every joint-placement translation component plus
    #: the end-effector frame offset" (the scheme of ``kinova`` and ``panda``).
    parameters: tuple[ParameterSpec, ...] | None = None
    #: Named parameter sets besides ``true``; ``nominal`` defaults to the URDF values.
    parameter_sets: Mapping[str, tuple[float, ...]] = field(default_factory=dict)
    locked_joints: tuple[str, ...] = ()


def example_robot_data_dir() -> Path:
    """Folder of example-robot-data's robots, where the installed distribution puts it."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:
        raise ModelFileError(
            "example-robot-data is not installed; install it with: pip install example-robot-data"
        ) from exc
    return Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))


def _jaco2_urdf() -> Path:
    return Path(__file__).with_name("jaco2_j2n6s300_dh.urdf")


_JACO2_OWNERS = ("joint_2", "joint_3", "joint_4", "joint_5", "joint_6", "end_effector")
_JACO2_AXES = (2, 0, 2, 2, 2, 2)  # d1 -> z of joint 2's origin, a2 -> x of joint 3's, ...

ROBOTS: dict[str, RobotDefinition] = {
    "jaco2": RobotDefinition(
        name="jaco2",
        description="Kinova JACO2 j2n6s300 (60° wrist) from the chapter's DH table",
        urdf=_jaco2_urdf,
        frame="end_effector",
        default_theta=(0.5, 0.0, 1.5, 0.0, 0.0, 0.0),
        parameters=tuple(
            ParameterSpec(label, owner, axis)
            for label, owner, axis in zip(
                jaco2.PARAMETER_LABELS, _JACO2_OWNERS, _JACO2_AXES, strict=True
            )
        ),
        parameter_sets={"nominal": jaco2.NOMINAL_LENGTHS, "firmware": jaco2.FIRMWARE_LENGTHS},
    ),
    "kinova": RobotDefinition(
        name="kinova",
        description="example-robot-data kinova.urdf (JACO2 j2s6s200, spherical wrist)",
        urdf=lambda: example_robot_data_dir() / "kinova_description" / "robots" / "kinova.urdf",
        frame="j2s6s200_end_effector",
        default_theta=(0.0, 2.9, 1.3, -2.07, 1.4, 0.0),
    ),
    "panda": RobotDefinition(
        name="panda",
        description="example-robot-data panda.urdf (Franka Panda, 7 DOF, fingers locked)",
        urdf=lambda: example_robot_data_dir() / "panda_description" / "urdf" / "panda.urdf",
        frame="panda_hand_tcp",
        default_theta=(0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785),
        locked_joints=("panda_finger_joint1", "panda_finger_joint2"),
    ),
}


def get_definition(name: str) -> RobotDefinition:
    """Return the definition of robot ``name`` or raise :class:`UnknownNameError`."""
    try:
        return ROBOTS[name]
    except KeyError:
        raise UnknownNameError("robot", name, ROBOTS) from None
