"""Scenarios as configuration: the chapter's set-up as defaults, overridable from CLI and TOML.

A :class:`Scenario` holds everything a closed-loop run needs except the solver.  The built-ins
``regulation``, ``circle`` and ``square`` are Sect. 2.4 of the chapter (SPEC §3): θ(0) =
[0.5, 0, 1.5, 0, 0, 0] rad, u(0) = 0, λ(0) = 0, â(0) = a⁰, Ω = [−2, 2]⁶ rad/s, k = 8, Γ = 0.5 I,
ε = 0.008 s, 20 s.  ``panda-pose`` is the circle scaled to Panda with a fixed tool orientation
(a pose task, m = 6); ``panda-limits`` drives Panda's joint 1 to its angle limit.  The robot is
a name or a URDF table, ``robot = { urdf = "arm.urdf", frame = "tool0" }``; on robots whose
true parameters equal the nominal ones the plant is perturbed by default (σ = 0.01 m, seeded),
and URDF angle limits enter Ω through (2.10c) by default (``alpha = "auto"``).

A TOML file gives the same keys at top level and the trajectory in a ``[trajectory]`` table, e.g.::

    name = "my-circle"
    robot = "jaco2"
    duration_s = 5.0
    k = 4.0
    [trajectory]
    kind = "circle"          # rr_toolkit.loop.trajectories.trajectory_kinds() lists every kind
    center = [0.3, 0.3, 0.3]
    radius_m = 0.1
    omega_rad_s = 1.0

Every key is declared once in :data:`rr_toolkit.loop.settings.SETTINGS` and checked where the
Scenario is built, strictly (a bool is a bool, a number is not a
bool, ``seed`` an integer >= 0); lengths against the robot by :meth:`Scenario.check`.  In a file,
``base = "other.toml"`` (or a built-in name) starts from that scenario, a path is read relative
to the file that names it, and a cycle of ``base`` files is an error naming the files.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from rr_toolkit.loop.robot_paths import circle_table, robot_trajectory
from rr_toolkit.loop.scenario import (
    DEFAULT_ALPHA_PER_S,
    DEFAULT_FALLBACK_DAMPING_SIGMA,
    DEFAULT_PERTURB_SIGMA_M,
    Scenario,
)
from rr_toolkit.loop.scenario_files import scenario_from
from rr_toolkit.loop.scenario_run import failure_hint, make_solver, run_scenario
from rr_toolkit.loop.settings import MAX_DT_S, SCENARIO_KEYS, TASKS
from rr_toolkit.loop.trajectories import CHAPTER_TRAJECTORIES

__all__ = [
    "BUILTIN_SCENARIOS",
    "CHAPTER_SCENARIOS",
    "CHAPTER_TRAJECTORIES",
    "DEFAULT_ALPHA_PER_S",
    "DEFAULT_FALLBACK_DAMPING_SIGMA",
    "DEFAULT_PERTURB_SIGMA_M",
    "MAX_DT_S",
    "SCENARIO_KEYS",
    "TASKS",
    "Scenario",
    "failure_hint",
    "load_scenario",
    "make_solver",
    "robot_trajectory",
    "run_scenario",
    "scenario_names",
]

#: The chapter's three JACO2 scenarios (Sect. 2.4.1-2.4.3), the set the studies run by default.
CHAPTER_SCENARIOS = ("regulation", "circle", "square")


def _chapter(name: str, trajectory: dict[str, Any]) -> Scenario:
    return Scenario(name=name, trajectory=trajectory)


BUILTIN_SCENARIOS: dict[str, Scenario] = {
    # Relative to the robot (robot_trajectory): the JACO2's own tables are the chapter's
    # Sect. 2.4 numbers (CHAPTER_TRAJECTORIES), every other arm's are derived from x(θ(0)).
    "regulation": _chapter("regulation", {"kind": "robot", "scenario": "regulation"}),
    "circle": _chapter("circle", {"kind": "robot", "scenario": "circle"}),
    "square": _chapter("square", {"kind": "robot", "scenario": "square"}),
    # Sect. 2.4.3's circle scaled to Panda's workspace (radius 0.15 m about a point 0.45 m above
    # the table in front of the arm), tool orientation held at the one of theta(0): m = 6.
    # theta(0) puts the hand on the circle's start [0.55, 0, 0.45] m with the orientation of
    # Panda's default pose (found by a pose regulation from it, to 1e-11 m and 1e-11 rad).
    "panda-pose": Scenario(
        name="panda-pose",
        robot="panda",
        task="pose",
        theta0_rad=[0.466, -0.046, -0.455, -1.803, -0.021, 1.761, 0.8],
        trajectory=circle_table([0.4, 0.0, 0.45], 0.15, math.pi / 4),
    ),
    # A horizontal circle about Panda's base axis: joint 1 turns with it until it reaches its
    # limit (2.8973 rad, at t ~ 12 s), where (2.10c) holds it (and joints 2 and 6) inside.
    "panda-limits": Scenario(
        name="panda-limits",
        robot="panda",
        trajectory=circle_table([0.0, 0.0, 0.5], 0.3, 0.0),
        duration_s=16.0,
    ),
}


def scenario_names() -> list[str]:
    """Names of the built-in scenarios."""
    return list(BUILTIN_SCENARIOS)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name, or a scenario from a TOML file (every key validated).

    Errors name the file and the key; ``base`` chains are followed relative to each file, and
    a cycle among them is an error.
    """
    return scenario_from(str(name_or_path), BUILTIN_SCENARIOS)
