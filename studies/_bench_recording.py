"""The QPs and states the bench times on: one closed-loop run with ``exact``, recorded.

:func:`scenario_for` gives the robot's scenario (the chapter's for jaco2, a reachable circle for
panda); :func:`recording` keeps the feasible or infeasible cycles of a window, once per process;
:func:`time_steps` times the controller step over them (``studies/bench_cycle.py``).
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass

import numpy as np

from rr_toolkit.loop.controller import Controller
from rr_toolkit.loop.scenarios import Scenario, load_scenario, run_scenario
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.registry import get_solver

#: A reachable circle for the Panda (its workspace is not the JACO2's): centre below the default
#: tool position, radius 0.1 m, plane turned 45° about x, 0.5 rad/s.
PANDA_CIRCLE = {
    "kind": "circle",
    "center": [0.4, 0.0, 0.4],
    "radius_m": 0.1,
    "omega_rad_s": 0.5,
    "tilt_rad": math.pi / 4,
}


def scenario_for(robot: str, name: str = "circle") -> Scenario:
    """The chapter's scenario for jaco2; a reachable circle for panda (same gains)."""
    base = load_scenario(name)
    if robot == "jaco2":
        return base
    if name != "circle":
        return base.with_overrides(robot=robot, speed_limit_rad_s=None)
    return base.with_overrides(
        name="panda-circle", robot=robot, trajectory=dict(PANDA_CIRCLE), speed_limit_rad_s=None
    )


@dataclass
class Recorded:
    """States, estimates and QPs of one closed-loop run (inputs of the controller step)."""

    theta: list[np.ndarray]
    x: list[np.ndarray]
    x_d: list[np.ndarray]
    xd_dot: list[np.ndarray]
    a_hat: list[np.ndarray]
    qps: list[VelocityQP]

    def __len__(self) -> int:
        return len(self.qps)


def record(
    scenario: Scenario, count: int, window_s: tuple[float, float], infeasible: bool
) -> Recorded:
    """Run ``scenario`` with ``exact``; keep ``count`` cycles of ``window_s`` [s].

    The cycles kept are the infeasible ones (the controller fell back) or the feasible ones,
    as ``infeasible`` asks.
    """
    log, _ = run_scenario(scenario.with_overrides(duration_s=window_s[1]), "exact")
    robot = scenario.build_robot()
    trajectory = scenario.build_trajectory()
    controller = Controller(robot, get_solver("exact"), scenario.controller_config())
    wanted = log.fallback if infeasible else ~log.fallback
    index = np.flatnonzero((log.t >= window_s[0]) & (log.t < window_s[1]) & wanted)
    index = index[index > 0]
    if index.size == 0:
        return Recorded([], [], [], [], [], [])
    index = index[np.linspace(0, index.size - 1, min(count, index.size)).astype(int)]
    rec = Recorded([], [], [], [], [], [])
    for k in index:
        theta = log.theta[k].copy()
        a_hat = log.a_hat[k - 1].copy()  # the estimate the controller held at cycle k
        controller.estimate.set_parameters(a_hat)
        x = robot.true_model.position(theta)
        x_d, xd_dot = trajectory(float(log.t[k]))
        rec.theta.append(theta)
        rec.x.append(x)
        rec.x_d.append(np.array(x_d))
        rec.xd_dot.append(np.array(xd_dot))
        rec.a_hat.append(a_hat)
        rec.qps.append(controller.build_qp(theta, x_d - x, xd_dot).copy())
    return rec


@functools.lru_cache(maxsize=8)
def recording(
    robot: str, name: str, count: int, window_s: tuple[float, float], infeasible: bool
) -> Recorded:
    """:func:`record` of :func:`scenario_for` ``(robot, name)``, once per process.

    The recording is deterministic (``exact``, no noise), so the configurations of a process
    share it; the timed functions only read it.
    """
    return record(scenario_for(robot, name), count, window_s, infeasible)


def exact_answers(rec: Recorded) -> list[np.ndarray]:
    """The ``exact`` solver's u [rad/s] of each recorded QP (the regressor's input)."""
    exact = get_solver("exact")
    return [exact.solve(qp).u for qp in rec.qps]


def time_steps(
    controller: Controller, rec: Recorded, reps: int, warmup: int = 50, whole: bool = False
) -> list[float]:
    """``step_time_s`` [ns] of controller steps over the recorded states.

    ``whole``: the whole ``Controller.step`` call instead (``time.perf_counter_ns`` around it,
    with its input checks and the building of its result).  Before each step (outside the timed
    region) the estimate is set back to the one recorded with the state, so repeated steps do
    not drift the adaptation away from the recorded run.
    """
    samples: list[float] = []
    clock = time.perf_counter_ns
    for r in range(warmup + reps):
        i = r % len(rec)
        controller.a_hat[:] = rec.a_hat[i]
        controller.estimate.set_parameters(rec.a_hat[i])
        theta, x, x_d, xd_dot = rec.theta[i], rec.x[i], rec.x_d[i], rec.xd_dot[i]
        start = clock()
        out = controller.step(theta, x, x_d, xd_dot)
        stop = clock()
        if r >= warmup:
            samples.append(float(stop - start) if whole else out.step_time_s * 1e9)
    return samples
