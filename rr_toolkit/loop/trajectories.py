"""Desired end-effector paths x_d(t), ẋ_d(t) [m, m/s]: every trajectory kind, registered.

Importing this module registers the built-in kinds; their homes are
:mod:`~rr_toolkit.loop.trajectory_registry` (the protocol and the registry),
:mod:`~rr_toolkit.loop.trajectory_keys` (the typed keys), :mod:`~rr_toolkit.loop.path_kinds`
(fixed, circle, waypoints, square, robot), :mod:`~rr_toolkit.loop.waypoint_files` (csv) and
:mod:`~rr_toolkit.loop.function_trajectory` (python).

Every trajectory is a callable ``traj(t) -> (x_d, xd_dot)``.  A trajectory *kind* — what a
scenario's ``[trajectory]`` table names with ``kind = "..."`` — is one class registered with
:func:`register_trajectory`, which declares its TOML keys and their types in ``KEYS`` (a
:class:`Key` each); :func:`build_trajectory` checks a table against them and builds the object,
:func:`trajectory_kinds` (and ``rr-toolkit trajectories``) lists them.  The key types
(:func:`vector3`, :func:`number`, :func:`positive`, :func:`points3`, :func:`durations`,
:func:`boolean`, :func:`text`) are public for new kinds.

The built-in kinds: ``fixed`` (:class:`FixedPoint`), ``circle`` (:class:`Circle`), ``square``
(:class:`Square`, the chapter's), ``waypoints`` (:class:`Waypoints`), ``csv``
(:class:`WaypointFile`) and ``python`` (:class:`FunctionTrajectory`: ``function =
"package.module:callable"`` or ``"file.py:callable"``).  A new kind, in one file::

    @register_trajectory
    class Line:
        KIND = "line"
        KEYS = {"start": Key(vector3, "start [m]"), "speed_m_s": Key(number, "[m/s]", 0.1)}

        @classmethod
        def from_keys(cls, **values): ...
        def __call__(self, t): ...
"""

from __future__ import annotations

from rr_toolkit.loop.function_trajectory import FunctionTrajectory
from rr_toolkit.loop.path_kinds import (
    Circle,
    FixedPoint,
    RobotScenarioPath,
    Square,
    Waypoints,
    chapter_square,
)
from rr_toolkit.loop.trajectory_keys import (
    REQUIRED,
    Key,
    boolean,
    durations,
    number,
    points3,
    positive,
    text,
    vector3,
)
from rr_toolkit.loop.trajectory_registry import (
    TRAJECTORY_KINDS,
    OrientationPath,
    PoseTrajectory,
    Trajectory,
    build_trajectory,
    check_trajectory_table,
    register_trajectory,
    resolve_paths,
    sample_path,
    trajectory_kinds,
)
from rr_toolkit.loop.waypoint_files import WaypointFile, waypoints_from_csv
from rr_toolkit.robots.jaco2 import CHAPTER_TRAJECTORIES, SQUARE_CORNERS

__all__ = [
    "CHAPTER_TRAJECTORIES",
    "REQUIRED",
    "SQUARE_CORNERS",
    "TRAJECTORY_KINDS",
    "Circle",
    "FixedPoint",
    "FunctionTrajectory",
    "Key",
    "OrientationPath",
    "PoseTrajectory",
    "RobotScenarioPath",
    "Square",
    "Trajectory",
    "WaypointFile",
    "Waypoints",
    "boolean",
    "build_trajectory",
    "chapter_square",
    "check_trajectory_table",
    "durations",
    "number",
    "points3",
    "positive",
    "register_trajectory",
    "resolve_paths",
    "sample_path",
    "text",
    "trajectory_kinds",
    "vector3",
    "waypoints_from_csv",
]
