"""The built-in robots: one :class:`~rr_toolkit.model.definition.RobotDefinition` each.

Each definition is registered as an entry point in the group ``rr_toolkit.robots`` of this
project's ``pyproject.toml`` (the same table a third-party robot package uses), and
:func:`rr_toolkit.load_robot` finds them there.  A definition says where the URDF is, which
frame is the end effector, which joint-placement translation components are the uncertain
kinematic parameters, and the named parameter sets.  ``jaco2`` is generated from the chapter's
DH table (committed URDF + ``generate_jaco2_urdf.py``) and carries the chapter's Sect. 2.4
paths as its own built-in scenarios; ``kinova`` and ``panda`` are example-robot-data's URDFs,
found where the installed wheel puts them (never copied), whose built-in scenarios are derived
from their θ(0) and reach (:func:`rr_toolkit.loop.scenarios.robot_trajectory`).
"""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

from rr_toolkit.core.errors import ModelFileError
from rr_toolkit.model.definition import ParameterSpec, RobotDefinition

from . import jaco2

__all__ = ["JACO2", "KINOVA", "PANDA", "example_robot_data_dir"]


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


def _kinova_urdf() -> Path:
    return example_robot_data_dir() / "kinova_description" / "robots" / "kinova.urdf"


def _panda_urdf() -> Path:
    return example_robot_data_dir() / "panda_description" / "urdf" / "panda.urdf"


_JACO2_OWNERS = ("joint_2", "joint_3", "joint_4", "joint_5", "joint_6", "end_effector")
_JACO2_AXES = (2, 0, 2, 2, 2, 2)  # d1 -> z of joint 2's origin, a2 -> x of joint 3's, ...

#: Kinova JACO2 j2n6s300 from the chapter's DH table (SPEC §2).
JACO2 = RobotDefinition(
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
    # The chapter's Sect. 2.4 numbers are the JACO2's own built-in scenarios (SPEC §3).
    scenario_trajectories=jaco2.CHAPTER_TRAJECTORIES,
    # The chapter's runs fall back (undamped) in their first 0.3 s with sigma_min(J_hat) down
    # to 1.9e-3 m/rad, inside the damped range of every other robot: the JACO2 keeps the
    # chapter's undamped fallback, so its results stay the chapter reproduction's.
    fallback_damping_sigma=0.0,
)

#: example-robot-data's kinova.urdf (a JACO2 j2s6s200 with the spherical wrist).
KINOVA = RobotDefinition(
    name="kinova",
    description="example-robot-data kinova.urdf (JACO2 j2s6s200, spherical wrist)",
    urdf=_kinova_urdf,
    frame="j2s6s200_end_effector",
    default_theta=(0.0, 2.9, 1.3, -2.07, 1.4, 0.0),
)

#: example-robot-data's panda.urdf with the two finger joints locked.
PANDA = RobotDefinition(
    name="panda",
    description="example-robot-data panda.urdf (Franka Panda, 7 DOF, fingers locked)",
    urdf=_panda_urdf,
    frame="panda_hand_tcp",
    default_theta=(0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785),
    locked_joints=("panda_finger_joint1", "panda_finger_joint2"),
)
