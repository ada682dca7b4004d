"""The built-in scenarios' paths relative to the robot: :func:`robot_trajectory`.

A ``kind = "robot"`` trajectory table (``scenario = "regulation" | "circle" | "square"``) is
resolved here for the robot and its θ(0): the robot's own table if it carries one (the JACO2's
are the chapter's Sect. 2.4 numbers), else a path derived from x(θ(0)) and the arm's reach.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np

from rr_toolkit.core.errors import UnknownNameError
from rr_toolkit.model.robot import Robot
from rr_toolkit.robots.jaco2 import CHAPTER_TRAJECTORIES, SQUARE_CORNERS

__all__ = [
    "CIRCLE_RADIUS_PER_REACH",
    "REGULATION_OFFSET_PER_REACH",
    "SQUARE_SCALE_PER_REACH",
    "circle_table",
    "robot_trajectory",
]


def circle_table(center: list[float], radius_m: float, tilt_rad: float) -> dict[str, Any]:
    """A ``circle`` trajectory table at the chapter's 0.5 rad/s."""
    return {
        "kind": "circle",
        "center": center,
        "radius_m": radius_m,
        "omega_rad_s": 0.5,
        "tilt_rad": tilt_rad,
    }


#: Sizes of the derived (robot-relative) paths, as fractions of the arm's reach L
#: (:func:`rr_toolkit.model.home_pose.reach_m`): the regulation target's distance from x(θ(0)), the
#: circle's radius, and the square's scale (the chapter's corners relative to its first one,
#: times ``SQUARE_SCALE_PER_REACH · L`` per metre).
REGULATION_OFFSET_PER_REACH = 0.1
CIRCLE_RADIUS_PER_REACH = 0.1
SQUARE_SCALE_PER_REACH = 0.4


def robot_trajectory(robot: Robot, theta0: np.ndarray, scenario: str) -> dict[str, Any]:
    """The absolute trajectory table of built-in ``scenario`` on ``robot`` started at ``theta0``.

    The robot's own table if it carries one (:attr:`Robot.scenario_trajectories`: the JACO2's are
    :data:`CHAPTER_TRAJECTORIES`), else derived from x0 = x(θ(0)) (nominal parameters, base
    frame) and the reach L:

    * ``regulation``: the fixed point x0 + 0.1 L (1, 1, 1)/√3;
    * ``circle``: radius r = 0.1 L, 0.5 rad/s, plane turned π/4 about x, centred at
      x0 − r e_x so that it starts at x0;
    * ``square``: the chapter's corners moved to start at x0 and scaled by 0.4 L per metre, each
      side in a quarter of the chapter's 12.56 s lap.

    Raises:
        UnknownNameError: ``scenario`` is not regulation, circle or square.
    """
    own = robot.scenario_trajectories.get(scenario)
    if own is not None:
        return copy.deepcopy(dict(own))
    if scenario not in CHAPTER_TRAJECTORIES:
        raise UnknownNameError(
            "robot-relative scenario", scenario, CHAPTER_TRAJECTORIES, hint="(trajectory.scenario)"
        )
    from rr_toolkit.model.home_pose import reach_m

    x0 = robot.position(theta0, robot.nominal_parameters)
    length = reach_m(robot)
    if scenario == "regulation":
        offset = REGULATION_OFFSET_PER_REACH * length * np.ones(3) / math.sqrt(3.0)
        return {"kind": "fixed", "point": (x0 + offset).tolist()}
    if scenario == "circle":
        radius = CIRCLE_RADIUS_PER_REACH * length
        return circle_table((x0 - [radius, 0.0, 0.0]).tolist(), radius, math.pi / 4)
    corners = np.array(SQUARE_CORNERS)
    points = x0 + SQUARE_SCALE_PER_REACH * length * (corners - corners[0])
    quarter = CHAPTER_TRAJECTORIES["square"]["period_s"] / 4
    return {
        "kind": "waypoints",
        "points": points.tolist(),
        "durations_s": [quarter] * 4,
        "loop": True,
    }
