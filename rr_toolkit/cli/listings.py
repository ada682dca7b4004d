"""``rr-toolkit robots``, ``solvers`` and ``trajectories``: what the toolkit knows, listed.

Each prints a table, or with ``--json`` the JSON-ready rows
(:func:`~rr_toolkit.cli._parsing.listing`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

from rr_toolkit.cli._parsing import listing

__all__ = ["register_robots", "register_solvers", "register_trajectories"]


# ------------------------------------------------------------------------------------ robots
def _robot_rows() -> list[dict[str, Any]]:
    from rr_toolkit.model.registry import load_robot, robot_names

    return [load_robot(name).describe() for name in robot_names()]


def _robot_table(robots: list[dict[str, Any]]) -> None:
    from rr_toolkit.runner.arguments import say

    say(f"{'robot':8} {'n':>2} {'m':>2} {'l':>3}  frame")
    for r in robots:
        say(f"{r['name']:8} {r['n']:>2} {r['m']:>2} {r['l']:>3}  {r['frame']}")


register_robots = listing(
    "robots",
    _robot_rows,
    _robot_table,
    help="list the robots with n, m, l and end-effector frame",
    description="List the robots load_robot() knows: joints n, task dimension m, "
    "parameters l, end-effector frame. --json prints each robot's full description.",
)


# ----------------------------------------------------------------------------------- solvers
def _solver_rows() -> list[dict[str, Any]]:
    from rr_toolkit.qp.registry import known_solvers

    return [dataclasses.asdict(info) for info in known_solvers()]


def _solver_table(infos: list[dict[str, Any]]) -> None:
    from rr_toolkit.runner.arguments import say

    width = max(len(info["name"]) for info in infos)
    for info in infos:
        state = "available" if info["available"] else f"unavailable ({info['install']})"
        say(f"{info['name']:{width}}  {state:40}  {info['description']}")


register_solvers = listing(
    "solvers",
    _solver_rows,
    _solver_table,
    help="list every known solver: available or not, with the install command",
    description="List the solvers registered in the entry-point group rr_toolkit.solvers "
    "(built-ins and plugins alike): whether the backend is installed, and if not, the "
    "pip command that installs it.",
)


# ------------------------------------------------------------------------------ trajectories
def _trajectory_rows() -> dict[str, dict[str, str]]:
    from rr_toolkit.loop.trajectories import trajectory_kinds

    return trajectory_kinds()


def _trajectory_table(kinds: dict[str, dict[str, str]]) -> None:
    from rr_toolkit.runner.arguments import say

    for kind, keys in kinds.items():
        say(kind)
        for name, doc in keys.items():
            say(f"  {name:12} {doc}")


register_trajectories = listing(
    "trajectories",
    _trajectory_rows,
    _trajectory_table,
    help="list the trajectory kinds a scenario's [trajectory] table can name, with keys",
    description="List every registered trajectory kind (rr_toolkit.loop.trajectories."
    "register_trajectory) with the keys its [trajectory] table takes: type, meaning, unit "
    'and default. A scenario file names one with kind = "...".',
)
