"""What a robot is made of, as plain data: its limits, its uncertain parameters, its definition.

A :class:`RobotDefinition` is what a robot entry point holds (the registry,
:mod:`rr_toolkit.model.registry`, loads it; :meth:`rr_toolkit.model.robot.Robot.from_definition`
builds the robot from it).  :class:`ParameterSpec` names one uncertain parameter ``a_c``: a
translation component of a joint's (or the end-effector frame's) placement.  :class:`Limits`
are the element-wise bounds a robot's joint angles and speeds carry.  Nothing here reads a file
or imports Pinocchio.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["Limits", "ParameterSpec", "RobotDefinition"]


@dataclass(frozen=True)
class Limits:
    """Element-wise bounds ``lower <= value <= upper`` (infinite where there is no bound)."""

    lower: np.ndarray
    upper: np.ndarray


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
    """Everything needed to build a :class:`Robot` from a URDF: what a robot entry point holds.

    ``name`` must equal the entry point's name.  ``urdf`` is called when the robot is loaded
    (so a definition can point into an installed package without touching the disk at import).
    """

    name: str
    description: str
    urdf: Callable[[], Path]
    frame: str
    #: θ(0) [rad]; ``None``: the home pose of :mod:`rr_toolkit.model.home_pose` (SRDF or search).
    default_theta: tuple[float, ...] | None
    #: Explicit parameter list, or ``None`` for "every joint-placement translation component plus
    #: the end-effector frame offset" (the scheme of ``kinova`` and ``panda``).
    parameters: tuple[ParameterSpec, ...] | None = None
    #: Named parameter sets besides ``true``; ``nominal`` defaults to the URDF values.
    parameter_sets: Mapping[str, tuple[float, ...]] = field(default_factory=dict)
    locked_joints: tuple[str, ...] = ()
    #: The robot's own trajectory table for a built-in scenario (``{"circle": {...}}``): what a
    #: scenario whose trajectory is ``{kind = "robot"}`` runs on it instead of the derived one
    #: (:func:`rr_toolkit.loop.scenarios.robot_trajectory`); the JACO2 carries the chapter's.
    scenario_trajectories: Mapping[str, Mapping[str, object]] = field(default_factory=dict)
    #: ε [m/rad] of the damped least-squares fallback on this robot
    #: (:class:`rr_toolkit.loop.controller.ControllerConfig`); ``None``: the scenarios' default.
    fallback_damping_sigma: float | None = None
