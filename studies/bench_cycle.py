"""Time per control cycle: raw library calls and the toolkit's pieces, side by side.

Question: how much does one control period cost with each solver, and how much of that is the
toolkit's own overhead rather than the libraries it calls?  A benchmark, not a test: every
figure is measured in one process, many repetitions after a warm-up; a ratio compares figures
of one configuration, timed interleaved in the same process (same QP, same moment).  The QPs
are the ones the chapter's circle scenario produces (recorded along a closed-loop run with the
``exact`` solver, after the first second); the infeasible ones are the first ≈ 300 periods of
``regulation`` (the chapter's θ(0)).

**Configurations** (one ``run_key`` each, the unit ``--resume`` keeps or runs; every ratio is
computed inside one configuration, so rows resumed from another run never meet in a ratio):

* ``ROBOT/pieces`` — the raw Pinocchio calls and the toolkit's pieces of a step;
* ``ROBOT/solver/NAME`` — one solver: its raw backend call(s) and the adapter timed
  interleaved (``raw``, ``solver`` rows), the distribution over the recorded QPs of
  ``solve_time_s − raw call`` (``overhead``: per QP the median over its reps, then median,
  p10, p90 and p95 over the QPs, and the per-QP adapter/raw ratio), its whole controller step
  with the raw Pinocchio calls of the step's reference timed again in this configuration
  (``step``), its step on infeasible against feasible QPs (``infeasible``) and a whole
  scenario (``scenario``);
* ``jaco2/peers/NAMES`` — Pink's and mink's whole ``solve_ik`` period (``studies/_peers.py``:
  same URDF, for mink through MuJoCo; same position task and speed box; DAQP) beside the
  toolkit's whole ``Controller.step`` call and, separately, its ``step_time_s``, all timed
  interleaved, with the peers' distance from the optimum of (2.10) and task residual (when
  pin-pink or mink and DAQP are installed and one of ``daqp``, ``qpsolvers:daqp``, ``exact``
  is benched);
* ``ROBOT/baselines/jmpi+dls+exact`` — the JMPI and DLS baselines' ``solve_time_s`` against
  ``exact``'s on the same QPs, timed interleaved, on the circle's feasible QPs and on the
  infeasible QPs of ``regulation``'s start (``baseline`` rows, always run);
* ``ROBOT/kernel`` — compiled against NumPy kernels of ``rnn`` (per track call, per converge
  solve and per integration step) and ``exact``, the whole ``exact`` step against its raw
  calls, and the 20 s circle, with its own raw Pinocchio reference;
* ``ROBOT/rnn_track`` — the RNN per integrator and step (when ``rnn`` is benched).

The key also names ``--reps``, ``--qps`` and ``--scenario-s``: resuming with other values is
refused.  ``--seed`` is accepted (every study takes it) and changes nothing: the bench is
deterministic.

**Workers.** ``--workers N > 1`` (or ``--scheduler``) is accepted with a one-line warning on
stderr: N configurations are timed at once and compete for the machine's cores and caches, so
the absolute figures are perturbed (the ratios, timed interleaved within one configuration,
less so).  Run with ``--workers 1`` (the default) for figures to report.

**Raw backend call** (the reference of a solver's ratio), two figures per direct adapter:

* ``raw`` — the library's own call(s) the adapter makes, on inputs already in the library's
  format (prepared before timing), reading the answer the adapter reads (u, multipliers,
  status): DAQP ``Model.update`` + ``Model.solve``; ``quadprog.solve_qp``; PIQP
  ``DenseSolver.update`` + ``solve``; Clarabel ``DefaultSolver.update`` + ``solve``; HiGHS
  row/bound replacement + ``setSolution`` + ``run`` + ``getSolution``; OSQP ``update`` +
  ``solve``; ProxQP ``update`` + ``solve``.  Each on its own persistent backend object with the
  adapter's settings.
* ``raw+conv`` — the same calls plus the minimal conversion from the QP's arrays a direct user
  would write inside the loop (``np.concatenate`` of the bounds, ``np.hstack`` of quadprog's
  C, the CSC values of Clarabel's/OSQP's A).

For ``qpsolvers:<backend>`` the reference is ``qpsolvers.solve_qp`` on prepared matrices.

Written into ``--out DIR``: ``bench_cycle.csv`` (the rows), ``bench_cycle.md`` (the table and
the machine) and ``bench_cycle.png`` (per solver: raw call, adapter and whole step); the table
is printed on stdout too.  Columns:

* ``run_key``, ``status`` (``ok`` / ``error``: the configuration raised, ``message`` says why).
* ``robot``; ``group`` — ``raw`` (a library called directly), ``piece`` (a toolkit piece),
  ``solver`` (a solver through the toolkit), ``step`` (the whole controller step, its own
  ``step_time_s``), ``infeasible`` (a step on infeasible QPs against one on feasible QPs, same
  solver), ``overhead`` (``solve_time_s − raw call`` over the QPs), ``peers`` (Pink's and
  mink's ``solve_ik`` and the toolkit step's whole call on the same position task),
  ``baseline`` (JMPI/DLS against ``exact``), ``kernel`` (compiled vs NumPy kernels),
  ``rnn_track``, ``scenario`` (a whole chapter scenario); ``name``.
* ``median_us``, ``p95_us`` — per call [µs] (``solver`` rows: ``solve_time_s``; ``scenario``:
  wall time per cycle of the whole loop, p95 of the step alone).
* ``backend_us`` — ``solver`` rows: median ``backend_time_s`` (``median_us − backend_us`` is
  the interface cost).
* ``calls`` — timed calls.
* ``ratio`` / ``ratio_of`` — what the ratio compares (``solver``: solve_time_s / raw; ``step``:
  step / (raw Pinocchio Jacobian + regressor + the solver's raw call); ``infeasible``:
  infeasible step / feasible step; ``overhead``: adapter/raw per QP, median over the QPs;
  ``peers``: a peer's whole call / the toolkit step's whole call, or the step's whole call /
  its ``step_time_s``; ``baseline``: baseline / exact ``solve_time_s``); ``note``.
* ``machine`` — where the configuration ran (CPU, cores, Python, NumPy, Pinocchio).

Run: ``python studies/bench_cycle.py --out results/bench_cycle`` (``--quick``: jaco2, ``daqp``
and ``exact``, few repetitions, 0.2 s scenarios).
"""

from __future__ import annotations

import functools
import importlib.util
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from rr_toolkit.studies import _peers

from rr_toolkit import runner
from rr_toolkit.core.compiled import kernel
from rr_toolkit.core.errors import UnknownNameError
from rr_toolkit.loop.controller import Controller
from rr_toolkit.loop.scenarios import Scenario, load_scenario, make_solver, run_scenario
from rr_toolkit.model.robot import Robot
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.solver import available_solvers, get_solver, solver_class
from rr_toolkit.viz.reporting import (
    failed_runs,
    markdown_table,
    row_from_csv,
    save_figure,
    write_text_atomic,
)

#: A reachable circle for the Panda (its workspace is not the JACO2's): centre below the default
#: tool position, radius 0.1 m, plane turned 45° about x, 0.5 rad/s.
PANDA_CIRCLE = {
    "kind": "circle",
    "center": [0.4, 0.0, 0.4],
    "radius_m": 0.1,
    "omega_rad_s": 0.5,
    "tilt_rad": math.pi / 4,
}

#: The solvers with a direct adapter (and a raw row), then the persistent built-ins.
DIRECT = ("daqp", "quadprog", "piqp", "clarabel", "highs", "osqp", "proxsuite")
#: The robots the bench has a scenario for (:func:`scenario_for`); the default list.
ROBOTS = ("jaco2", "panda")
#: Timed calls per item, recorded QPs cycled through, scenario length [s] (full run).
REPS, QPS, SCENARIO_S = 4000, 100, 20.0
#: The --quick form: one robot, two solvers, few repetitions, short scenarios.
QUICK_ROBOTS, QUICK_SOLVERS = ("jaco2",), ("daqp", "exact")
QUICK_REPS, QUICK_QPS, QUICK_SCENARIO_S = 60, 10, 0.2
#: The toolkit steps Pink's and mink's ``solve_ik`` are compared with (those benched).
PEER_STEPS = ("daqp", "qpsolvers:daqp", "exact")
#: The baselines timed against ``exact`` on the same QPs (``ROBOT/baselines``).
BASELINES = ("jmpi", "dls")


@dataclass
class BenchRow:
    """One timed item (see the module docstring for the columns)."""

    run_key: str
    status: str
    message: str
    robot: str
    group: str
    name: str
    median_us: float
    p95_us: float
    backend_us: float
    calls: int
    ratio: float
    ratio_of: str
    note: str
    machine: str


class Rows(list[BenchRow]):
    """The rows of one robot, with a shorthand to add one from samples [ns]."""

    def __init__(self, robot: str) -> None:
        super().__init__()
        self.robot = robot

    def add(
        self,
        group: str,
        name: str,
        samples_ns: Sequence[float],
        ratio: float = math.nan,
        ratio_of: str = "",
        note: str = "",
        backend_ns: Sequence[float] = (),
    ) -> float:
        """Append a row; returns its median [µs]."""
        med, p95 = stats_us(samples_ns)
        backend = stats_us(backend_ns)[0] if len(backend_ns) else math.nan
        self.timed(group, name, med, p95, len(samples_ns), ratio, ratio_of, note, backend)
        return med

    def timed(
        self,
        group: str,
        name: str,
        median_us: float,
        p95_us: float,
        calls: int,
        ratio: float,
        ratio_of: str,
        note: str,
        backend_us: float = math.nan,
    ) -> None:
        """Append a row of figures already in µs."""
        values = (self.robot, group, name, median_us, p95_us, backend_us, calls, ratio, ratio_of)
        self.append(BenchRow("", "ok", "", *values, note, runner.machine_label()))


def stats_us(samples_ns: Sequence[float]) -> tuple[float, float]:
    """``(median, p95)`` [µs] of samples in nanoseconds."""
    arr = np.asarray(samples_ns, dtype=float) / 1e3
    return float(np.median(arr)), float(np.percentile(arr, 95))


def time_calls(
    fns: Sequence[Callable[[int], Any]], items: int, reps: int, warmup: int = 200
) -> list[list[int]]:
    """Time several callables side by side: each rep calls every fn on item i in turn.

    Interleaving pairs the measurements (same item, same moment), so a ratio between two
    callables is not skewed by load drifting between blocks.  The warm-up is ``warmup`` calls
    of each, or ``reps`` when fewer (a slow item timed a few times is not warmed 200 times).
    """
    for k in range(min(warmup, reps)):
        for fn in fns:
            fn(k % items)
    samples: list[list[int]] = [[] for _ in fns]
    clock = time.perf_counter_ns
    for r in range(reps):
        i = r % items
        for slot, fn in zip(samples, fns, strict=True):
            t0 = clock()
            fn(i)
            slot.append(clock() - t0)
    return samples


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


def calls_for(name: str, reps: int) -> int:
    """Timed calls for solver ``name``: fewer for the slow ones (HiGHS, through qpsolvers)."""
    return max(reps // 8, 100) if name.startswith("qpsolvers:") or "highs" in name else reps


def exact_answers(rec: Recorded) -> list[np.ndarray]:
    """The ``exact`` solver's u [rad/s] of each recorded QP (the regressor's input)."""
    exact = get_solver("exact")
    return [exact.solve(qp).u for qp in rec.qps]


def time_steps(controller: Controller, rec: Recorded, reps: int, warmup: int = 50) -> list[float]:
    """``step_time_s`` [ns] of controller steps over the recorded states.

    Before each step (outside the timed region) the estimate is set back to the one recorded
    with the state, so repeated steps do not drift the adaptation away from the recorded run.
    """
    samples: list[float] = []
    for r in range(warmup + reps):
        i = r % len(rec)
        controller.a_hat[:] = rec.a_hat[i]
        controller.estimate.set_parameters(rec.a_hat[i])
        out = controller.step(rec.theta[i], rec.x[i], rec.x_d[i], rec.xd_dot[i])
        if r >= warmup:
            samples.append(out.step_time_s * 1e9)
    return samples


# ---------------------------------------------------------------------------------- rows
def solver_rows(rows: Rows, solvers: Sequence[str], rec: Recorded, reps: int) -> dict[str, float]:
    """``solver`` rows (solve_time_s, backend_time_s, ratio to the raw call); raw medians [µs]."""
    raw_us: dict[str, float] = {}
    for name in solvers:
        if solver_class(name).continuous:
            continue
        solver = get_solver(name)
        raws = raw_calls(name, rec.qps)
        results: list[Any] = []

        def adapter(i: int, s: Any = solver, out: list[Any] = results) -> None:
            out.append(s.solve(rec.qps[i]))

        calls = calls_for(name, reps)
        samples = time_calls([adapter, *(fn for _, fn in raws)], len(rec), calls)
        results = results[-calls:]
        solve_ns = [r.solve_time_s * 1e9 for r in results]
        backend_ns = [r.backend_time_s * 1e9 for r in results]
        if not raws:
            raw_us[name] = stats_us(solve_ns)[0]
            rows.add(
                "solver", name, solve_ns, note="the toolkit's own kernel", backend_ns=backend_ns
            )
            continue
        medians = [
            rows.add("raw", f"{name}: {label}", s)
            for (label, _), s in zip(raws, samples[1:], strict=True)
        ]
        raw_us[name] = medians[0]
        solve_med = stats_us(solve_ns)[0]
        ratios = "; ".join(
            f"{solve_med / m:.2f}x {label}" for (label, _), m in zip(raws, medians, strict=True)
        )
        rows.add(
            "solver",
            name,
            solve_ns,
            solve_med / medians[0],
            f"solve_time_s / {raws[0][0]}",
            note=ratios,
            backend_ns=backend_ns,
        )
        overhead_rows(rows, name, solve_ns, samples[1], len(rec))
    return raw_us


def _pinocchio_raw(robot: Robot, rec: Recorded, us: Sequence[np.ndarray]) -> list[RawCall]:
    """Raw Pinocchio calls of a step: position + frame Jacobian, and the regressor's dJ call.

    Through the public hooks ``KinematicModel.pinocchio()``/``configuration()`` and
    ``Robot.regressor_pinocchio()``, inputs prepared beforehand.
    """
    est = robot.model(robot.nominal_parameters)
    model, data, fid = est.pinocchio()
    qs = [est.configuration(t) for t in rec.theta]
    calls = [robot.regressor_pinocchio(t, u) for t, u in zip(rec.theta, us, strict=True)]
    reg_model, reg_data = calls[0][0], calls[0][1]
    qa = [c[2] for c in calls]
    vs = [c[3] for c in calls]

    def jac(i: int) -> Any:
        pin.computeJointJacobians(model, data, qs[i])
        pin.updateFramePlacement(model, data, fid)
        return pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)

    def regressor(i: int) -> Any:
        return pin.computeJointJacobiansTimeVariation(reg_model, reg_data, qa[i], vs[i])

    return [
        ("pinocchio position+jacobian (raw)", jac),
        ("pinocchio regressor dJ call (raw)", regressor),
    ]


def piece_rows(rows: Rows, scenario: Scenario, rec: Recorded, reps: int) -> float:
    """Pinocchio and toolkit pieces of a step; returns the raw Pinocchio sum [µs]."""
    robot = scenario.build_robot()
    us = exact_answers(rec)
    est = robot.model(robot.nominal_parameters)
    controller = Controller(robot, get_solver("exact"), scenario.controller_config())
    errors = [xd - x for xd, x in zip(rec.x_d, rec.x, strict=True)]
    a_hat = robot.nominal_parameters
    dt_gamma = controller.config.dt_s * controller.gamma
    pieces: list[RawCall] = [
        *_pinocchio_raw(robot, rec, us),
        ("Robot.jacobian (checked)", lambda i: robot.jacobian(rec.theta[i])),
        ("KinematicModel.jacobian", lambda i: est.jacobian(rec.theta[i])),
        ("Robot.regressor (checked)", lambda i: robot.regressor(rec.theta[i], us[i])),
        (
            "Robot.regressor_transpose_times",
            lambda i: robot.regressor_transpose_times(rec.theta[i], us[i], errors[i]),
        ),
        (
            "Controller.build_qp",
            lambda i: controller.build_qp(rec.theta[i], errors[i], rec.xd_dot[i]),
        ),
        (
            "adaptation update (Y^T e, a_hat, set_parameters)",
            lambda i: est.set_parameters(
                a_hat - dt_gamma * robot.regressor_transpose_times(rec.theta[i], us[i], errors[i])
            ),
        ),
    ]
    samples = time_calls([fn for _, fn in pieces], len(rec), reps)
    medians = [
        rows.add("raw" if "(raw)" in name else "piece", name, s)
        for (name, _), s in zip(pieces, samples, strict=True)
    ]
    return medians[0] + medians[1]


def pinocchio_raw_us(scenario: Scenario, rec: Recorded, reps: int) -> float:
    """The raw Pinocchio calls of a step (as in :func:`piece_rows`), timed interleaved here.

    Returns the sum of their medians [µs]: the Pinocchio part of a step's reference, measured
    in the configuration whose step it is the reference of.
    """
    raws = _pinocchio_raw(scenario.build_robot(), rec, exact_answers(rec))
    samples = time_calls([fn for _, fn in raws], len(rec), reps)
    return sum(stats_us(s)[0] for s in samples)


def step_rows(
    rows: Rows,
    scenario: Scenario,
    solvers: Sequence[str],
    rec: Recorded,
    reps: int,
    raw_us: dict[str, float],
    pin_raw_us: float,
) -> dict[str, float]:
    """Whole controller steps per solver; returns their medians [µs]."""
    robot = scenario.build_robot()
    out: dict[str, float] = {}
    for name in solvers:
        solver = make_solver(scenario, name)
        controller = Controller(robot, solver, scenario.controller_config())
        samples = time_steps(controller, rec, calls_for(name, reps))
        reference = pin_raw_us + raw_us.get(name, 0.0)
        what = "pinocchio jacobian + regressor" + (" + solver raw call" if name in raw_us else "")
        out[name] = rows.add(
            "step",
            f"controller step: {name}",
            samples,
            stats_us(samples)[0] / reference,
            f"whole step / ({what})",
            note=solver.settings_label(),
        )
    return out


def infeasible_rows(
    rows: Rows, scenario: Scenario, solvers: Sequence[str], reps: int, count: int
) -> None:
    """A step on the infeasible QPs at the chapter's θ(0) vs one on feasible QPs, per solver.

    Both sets come from ``regulation`` with ``exact``: the infeasible cycles of its first
    0.3 s, and feasible cycles after it.  The same controller runs both, interleaved.
    """
    regulation = scenario_for(scenario.robot_name, "regulation")
    bad = recording(scenario.robot_name, "regulation", count, (0.0, 0.3), True)
    good = recording(scenario.robot_name, "regulation", count, (0.3, 1.0), False)
    if not len(bad) or not len(good):
        return
    robot = regulation.build_robot()
    for name in solvers:
        controller = Controller(
            robot, make_solver(regulation, name), regulation.controller_config()
        )
        block = max(calls_for(name, reps) // 4, 1)
        slow: list[float] = []
        fast: list[float] = []
        for _ in range(4):  # alternate blocks so load drift hits both sets alike
            slow += time_steps(controller, bad, block, warmup=10)
            fast += time_steps(controller, good, block, warmup=10)
        ratio = stats_us(slow)[0] / stats_us(fast)[0]
        rows.add(
            "infeasible",
            f"infeasible step: {name}",
            slow,
            ratio,
            "infeasible step / feasible step (same solver)",
            note=f"feasible step median {stats_us(fast)[0]:.1f} us",
        )


def _peer_calls(scenario: Scenario, rec: Recorded) -> dict[str, _peers.PeerCall]:
    """Pink's and mink's period calls (:mod:`._peers`), those installed."""
    makers = {"pink": _peers.pink_call, "mink": _peers.mink_call}
    return {
        name: make(scenario, rec.theta, rec.qps)
        for name, make in makers.items()
        if importlib.util.find_spec(name) is not None
    }


def _time_peers(
    controllers: dict[str, Controller],
    peers: dict[str, _peers.PeerCall],
    rec: Recorded,
    reps: int,
    warmup: int = 50,
) -> tuple[dict[str, list[float]], dict[str, list[float]]]:
    """Whole calls [ns] of each toolkit step and peer call, interleaved; and each step_time_s.

    A toolkit step is timed around the whole ``Controller.step`` call; its estimate is set
    back to the recorded one before it, outside the timed region (as :func:`time_steps`).
    """
    whole: dict[str, list[float]] = {name: [] for name in [*controllers, *peers]}
    own: dict[str, list[float]] = {name: [] for name in controllers}
    clock = time.perf_counter_ns
    for r in range(warmup + reps):
        i = r % len(rec)
        for name, controller in controllers.items():
            controller.a_hat[:] = rec.a_hat[i]
            controller.estimate.set_parameters(rec.a_hat[i])
            t0 = clock()
            out = controller.step(rec.theta[i], rec.x[i], rec.x_d[i], rec.xd_dot[i])
            t1 = clock()
            if r >= warmup:
                whole[name].append(t1 - t0)
                own[name].append(out.step_time_s * 1e9)
        for name, call in peers.items():
            t0 = clock()
            call(i)
            t1 = clock()
            if r >= warmup:
                whole[name].append(t1 - t0)
    return whole, own


def peer_rows(
    rows: Rows, scenario: Scenario, rec: Recorded, reps: int, solvers: Sequence[str]
) -> None:
    """Pink and mink beside the toolkit's whole ``Controller.step`` call, on equal boundaries.

    Per toolkit solver: its whole step call and its ``step_time_s`` (the step's own timer,
    which leaves out the step's input checks and output copies).  Per peer: its whole period
    call (:mod:`._peers`), the ratio to each toolkit step (whole call and ``step_time_s``) and
    its answers' distance from the optimum of (2.10) and task residual.
    """
    robot = scenario.build_robot()
    controllers = {
        name: Controller(robot, make_solver(scenario, name), scenario.controller_config())
        for name in solvers
    }
    peers = _peer_calls(scenario, rec)
    whole, own = _time_peers(controllers, peers, rec, max(reps // 4, 100))
    medians = {name: stats_us(samples)[0] for name, samples in whole.items()}
    for name in controllers:
        own_us = stats_us(own[name])[0]
        rows.add(
            "peers",
            f"Controller.step whole call: {name}",
            whole[name],
            medians[name] / own_us,
            "whole call / step_time_s",
            note=f"step_time_s median {own_us:.1f} us",
        )
        rows.add("peers", f"Controller.step step_time_s: {name}", own[name])
    references = _peers.reference_qps(scenario, rec.theta, rec.qps)
    for peer, call in peers.items():
        quality = _peers.answer_quality(call, references).note()
        rows.add("peers", f"{peer} solve_ik whole call (daqp)", whole[peer], note=quality)
        for name in controllers:
            own_us = stats_us(own[name])[0]
            rows.add(
                "peers",
                f"{peer} / Controller.step {name}",
                whole[peer],
                medians[peer] / medians[name],
                f"{peer} whole call / whole Controller.step: {name}",
                note=f"{medians[peer] / own_us:.2f}x its step_time_s",
            )


def baseline_rows(rows: Rows, feasible: Recorded, infeasible: Recorded, reps: int) -> None:
    """JMPI and DLS against ``exact`` on the same QPs: ``solve_time_s``, timed interleaved.

    Two sets: the circle's feasible QPs and the infeasible QPs of ``regulation``'s start (where
    the baselines' certificate search runs).  The ratio is the baseline's median over exact's.
    """
    solvers = {name: get_solver(name) for name in (*BASELINES, "exact")}
    for label, rec in (("feasible", feasible), ("infeasible", infeasible)):
        if not len(rec):
            continue
        results: dict[str, list[Any]] = {name: [] for name in solvers}
        fns = [
            partial(_solve_into, solver, rec.qps, results[name]) for name, solver in solvers.items()
        ]
        time_calls(fns, len(rec), reps)
        times = {n: [r.solve_time_s * 1e9 for r in out[-reps:]] for n, out in results.items()}
        exact_us = stats_us(times["exact"])[0]
        for name in BASELINES:
            rows.add(
                "baseline",
                f"{name} / exact ({label} QPs)",
                times[name],
                stats_us(times[name])[0] / exact_us,
                f"{name} solve_time_s / exact solve_time_s (medians)",
                note=f"exact median {exact_us:.2f} us on the same {len(rec)} QPs",
            )


def overhead_rows(
    rows: Rows, name: str, solve_ns: Sequence[float], raw_ns: Sequence[float], items: int
) -> None:
    """The distribution over the recorded QPs of ``solve_time_s − raw call`` [µs].

    ``solve_ns[r]`` and ``raw_ns[r]`` are timed in the same rep r, on item ``r % items``; per
    QP the median over its reps, then over the QPs: median (``median_us``), p95 (``p95_us``),
    p10 and p90 (note), and the per-QP adapter/raw ratio (median as ``ratio``, max in note).
    """
    diff = np.asarray(solve_ns, dtype=float) - np.asarray(raw_ns, dtype=float)
    ratio = np.asarray(solve_ns, dtype=float) / np.asarray(raw_ns, dtype=float)
    per_qp = [np.median(diff[i::items]) / 1e3 for i in range(min(items, diff.size))]
    per_ratio = [float(np.median(ratio[i::items])) for i in range(len(per_qp))]
    p10, med, p90, p95 = np.percentile(per_qp, [10, 50, 90, 95])
    rows.timed(
        "overhead",
        f"{name}: solve_time_s - raw call",
        float(med),
        float(p95),
        diff.size,
        float(np.median(per_ratio)),
        "solve_time_s / raw call, median over the QPs",
        f"over {len(per_qp)} QPs: p10 {p10:.2f} us, p90 {p90:.2f} us; "
        f"adapter/raw per QP max {max(per_ratio):.2f}",
    )


def _solve_into(solver: Any, qps: Sequence[VelocityQP], out: list[Any], i: int) -> None:
    out.append(solver.solve(qps[i]))


def _solve_item(solver: Any, qps: Sequence[VelocityQP], i: int) -> Any:
    return solver.solve(qps[i])


def _kernel_pair(rows: Rows, label: str, pair: Sequence[Any], rec: Recorded, reps: int) -> None:
    """Two solvers that differ only in ``kernel`` (compiled, numpy), timed interleaved."""
    samples = time_calls([partial(_solve_item, s, rec.qps) for s in pair], len(rec), reps)
    compiled_us = stats_us(samples[0])[0]
    rows.add("kernel", f"{label}: compiled", samples[0])
    rows.add(
        "kernel",
        f"{label}: numpy",
        samples[1],
        stats_us(samples[1])[0] / compiled_us,
        "numpy / compiled",
    )


def _integration_step_pair(rows: Rows, integrator: str, rec: Recorded, solves: int) -> None:
    """One step of the RNN's integration, compiled against NumPy, ``solves`` converge solves.

    The step's time is a converge solve's kernel time over its steps (``backend_time_s /
    iterations``), the two kernels interleaved on the same QPs.  A converge solve takes
    thousands of steps, so the call's fixed cost is spread thin: this is the loop's own
    speed-up (issue 16's "RNN step ≥ 20×"), where a track call's ratio keeps the few µs of
    Python around its 1 ms of integration.
    """
    pair = [
        get_solver("rnn", mode="converge", integrator=integrator, kernel=k)
        for k in ("compiled", "numpy")
    ]
    for solver in pair:
        solver.solve(rec.qps[0])  # compiled or loaded before timing
    samples: list[list[float]] = [[], []]
    for r in range(solves):
        for solver, out in zip(pair, samples, strict=True):
            result = solver.solve(rec.qps[r % len(rec)])
            out.append(result.backend_time_s * 1e9 / max(result.iterations, 1))
    label = f"rnn integration step {integrator}"
    rows.add("kernel", f"{label}: compiled", samples[0])
    ratio = stats_us(samples[1])[0] / stats_us(samples[0])[0]
    rows.add("kernel", f"{label}: numpy", samples[1], ratio, "numpy / compiled, per step")


def kernel_rows(
    rows: Rows,
    scenario: Scenario,
    rec: Recorded,
    reps: int,
    scenario_s: float,
    pin_raw_us: float,
) -> None:
    """Compiled vs NumPy kernels of ``rnn`` and ``exact`` (their ``kernel`` setting).

    ``exact`` is also timed beside ``daqp.solve`` when DAQP is installed.
    """
    kernels = ("compiled", "numpy")
    for integrator in ("euler", "heun", "rk4"):
        pair = [
            make_solver(scenario, "rnn", {"integrator": integrator, "kernel": k}) for k in kernels
        ]
        _kernel_pair(rows, f"rnn track {integrator}", pair, rec, reps)
    pair = [get_solver("rnn", mode="converge", kernel=k) for k in kernels]
    _kernel_pair(rows, "rnn converge", pair, rec, max(reps // 20, 2))
    for integrator in ("euler", "heun", "rk4"):
        _integration_step_pair(rows, integrator, rec, max(reps // 400, 3))
    exact = [get_solver("exact", kernel=k) for k in kernels]
    _kernel_pair(rows, "exact", exact, rec, reps)
    if "daqp" in available_solvers():
        daqp_solve = _raw_daqp(rec.qps)[2][1]
        samples = time_calls([partial(_solve_item, exact[0], rec.qps), daqp_solve], len(rec), reps)
        rows.add(
            "kernel",
            "exact (compiled) vs daqp.solve",
            samples[0],
            stats_us(samples[0])[0] / stats_us(samples[1])[0],
            "exact / daqp.solve one-shot",
        )
    kernel_ns = [exact[0].solve(qp).backend_time_s * 1e9 for qp in rec.qps]
    controller = Controller(scenario.build_robot(), exact[0], scenario.controller_config())
    steps = time_steps(controller, rec, reps)
    kernel_us = stats_us(kernel_ns)[0]
    rows.add(
        "kernel",
        "controller step: exact (compiled)",
        steps,
        stats_us(steps)[0] / (pin_raw_us + kernel_us),
        "whole step / (pinocchio jacobian + regressor + exact kernel)",
    )
    glue = time_calls([fn for _, fn in _step_kernels(controller, rec)], len(rec), reps)
    every_us = pin_raw_us + kernel_us + sum(stats_us(g)[0] for g in glue)
    rows.add(
        "kernel",
        "controller step: exact / every raw call it makes",
        steps,
        stats_us(steps)[0] / every_us,
        "whole step / (pinocchio calls + exact kernel + the step's other compiled kernels)",
        note=f"raw calls {every_us:.2f} us; the rest is Python between them",
    )
    for k in kernels:
        run = scenario.with_overrides(duration_s=scenario_s)
        log, summary = run_scenario(run, "exact", {"kernel": k})
        wall = summary["wall_time_s"]
        rows.add(
            "kernel",
            f"{run.name} {scenario_s:g} s at 1 kHz: exact ({k})",
            [wall / log.cycles * 1e9],
            scenario_s / wall,
            "simulated s per wall s",
            note=f"wall {wall:.2f} s",
        )


def _step_kernels(controller: Controller, rec: Recorded) -> list[RawCall]:
    """The compiled kernels one controller step calls besides the solver's, on their inputs.

    (e, b₀) of (2.6), the two (cos, sin) angle maps (estimate and regressor), the answer
    check of the solver's result, the (2.9) update over dJ and the write of â into the
    estimate's placements; each called through :func:`rr_toolkit.core.compiled.kernel` as the
    step calls it.
    """
    robot = controller.robot
    est = robot.model(robot.nominal_parameters)
    us = [controller.solver.solve(qp).u for qp in rec.qps]
    errors = [xd - x for xd, x in zip(rec.x_d, rec.x, strict=True)]
    dJs = [
        robot.regressor_time_variation(t, u)[0].copy() for t, u in zip(rec.theta, us, strict=True)
    ]
    columns = robot.regressor_time_variation(rec.theta[0], us[0])[1]
    gain, a_hat = controller.config.dt_s * controller.gamma, robot.nominal_parameters.copy()
    q = est.configuration(rec.theta[0])
    task, cos_sin = kernel("task_velocity"), kernel("cos_sin")
    check, adapt = kernel("residuals"), kernel("adaptation_step")
    strided = est.strided_angles
    calls: list[RawCall] = [
        (
            "task velocity",
            lambda i: task(rec.x_d[i], rec.x[i], rec.xd_dot[i], 8.0, 1.0, *np.empty((2, 3))),
        ),
        (
            "answer check",
            lambda i: check(rec.qps[i].J, us[i], rec.qps[i].b, rec.qps[i].lb, rec.qps[i].ub),
        ),
        ("adaptation", lambda i: adapt(a_hat, gain, dJs[i], columns, errors[i])),
    ]
    if strided is not None:  # all-continuous arms (jaco2): two compiled angle maps per step
        calls += [("angles", lambda i: cos_sin(rec.theta[i], q, *strided))] * 2
    blocks = est._blocks
    if blocks is not None:  # â written into the estimate's placements in one call
        scatter, kept = kernel("scatter"), np.empty(robot.l)
        calls.append(("parameter write", lambda i: scatter(rec.a_hat[i], *blocks, kept)))
    return calls


def rnn_rows(rows: Rows, rec: Recorded, reps: int) -> None:
    """The RNN's cost per 1 ms period in track use, per integrator and step."""
    for integrator in ("euler", "heun", "rk4"):
        for step_s in (1e-3, 5e-4, 2.5e-4):
            rnn = get_solver("rnn", integrator=integrator, step_s=step_s, horizon_s=1e-3)
            out = time_calls([partial(_solve_item, rnn, rec.qps)], len(rec), reps)
            rows.add(
                "rnn_track",
                f"rnn {integrator} h={step_s:g} s",
                out[0],
                note=f"{round(1e-3 / step_s)} steps per 1 ms period, epsilon=0.008",
            )


def scenario_rows(rows: Rows, scenario: Scenario, solvers: Sequence[str], seconds: float) -> None:
    """A whole chapter scenario per solver: wall time per cycle, simulated s per wall s."""
    run = scenario.with_overrides(duration_s=seconds)
    for name in solvers:
        log, summary = run_scenario(run, name)
        wall = summary["wall_time_s"]
        rows.timed(
            "scenario",
            f"{run.name} {seconds:g} s: {name}",
            wall / log.cycles * 1e6,
            float(np.percentile(log.step_time_s * 1e6, 95)),
            log.cycles,
            seconds / wall,
            "simulated s per wall s",
            f"wall {wall:.2f} s for {log.cycles} cycles (whole loop incl. plant+log)",
        )


# ----------------------------------------------------------------------- raw backend calls
RawCall = tuple[str, Callable[[int], Any]]


def _raw_daqp(qps: Sequence[VelocityQP]) -> list[RawCall]:
    import daqp

    n, m = qps[0].n, qps[0].m
    sense = np.zeros(n + m, dtype=np.intc)
    sense[n:] = 5  # equality rows
    upper = [np.concatenate([qp.ub, qp.b]) for qp in qps]
    lower = [np.concatenate([qp.lb, qp.b]) for qp in qps]
    # DAQP's Cython interface refuses read-only buffers, and a VelocityQP's are read-only: a
    # direct user's J is their own writable array, so writable copies are prepared here.
    jacobians = [np.array(qp.J) for qp in qps]
    model = daqp.Model()
    model.setup(np.eye(n), np.zeros(n), jacobians[0], upper[0], lower[0], sense)
    model.settings = {"time_limit": get_solver("daqp").settings["time_limit"]}
    H, f = np.eye(n), np.zeros(n)

    def native(i: int) -> Any:
        model.update(A=jacobians[i], bupper=upper[i], blower=lower[i])
        x, _, flag, info = model.solve()
        return x, info["lam"], flag

    def converted(i: int) -> Any:
        qp = qps[i]
        up, lo = np.concatenate([qp.ub, qp.b]), np.concatenate([qp.lb, qp.b])
        model.update(A=jacobians[i], bupper=up, blower=lo)
        x, _, flag, info = model.solve()
        return x, info["lam"], flag

    def one_shot(i: int) -> Any:
        qp = qps[i]
        up, lo = np.concatenate([qp.ub, qp.b]), np.concatenate([qp.lb, qp.b])
        x, _, flag, info = daqp.solve(H, f, jacobians[i], up, lo, sense)
        return x, info["lam"], flag

    return [
        ("Model.update+solve", native),
        ("raw+conv", converted),
        ("daqp.solve one-shot+conv", one_shot),
    ]


def _raw_quadprog(qps: Sequence[VelocityQP]) -> list[RawCall]:
    import quadprog

    n, m = qps[0].n, qps[0].m
    G, a, eye = np.eye(n), np.zeros(n), np.eye(n)
    C = [np.hstack([qp.J.T, -eye, eye]) for qp in qps]
    rhs = [np.concatenate([qp.b, -qp.ub, qp.lb]) for qp in qps]

    def native(i: int) -> Any:
        x, _, _, _, lagrangian, _ = quadprog.solve_qp(G, a, C[i], rhs[i], m)
        return x, lagrangian

    def converted(i: int) -> Any:
        qp = qps[i]
        C_i = np.hstack([qp.J.T, -eye, eye])
        x, _, _, _, lagrangian, _ = quadprog.solve_qp(
            G, a, C_i, np.concatenate([qp.b, -qp.ub, qp.lb]), m
        )
        return x, lagrangian

    return [("quadprog.solve_qp", native), ("raw+conv", converted)]


def _raw_piqp(qps: Sequence[VelocityQP]) -> list[RawCall]:
    import piqp

    n = qps[0].n
    J_f = [np.asfortranarray(qp.J) for qp in qps]
    solver = piqp.DenseSolver()
    qp0 = qps[0]
    solver.setup(np.eye(n, order="F"), np.zeros(n), J_f[0], qp0.b, None, None, None, qp0.lb, qp0.ub)

    def read() -> Any:
        res = solver.result
        return res.x, res.y, res.z_bu - res.z_bl, res.info.iter

    def native(i: int) -> Any:
        qp = qps[i]
        solver.update(A=J_f[i], b=qp.b, x_l=qp.lb, x_u=qp.ub)
        return solver.solve(), read()

    def converted(i: int) -> Any:
        qp = qps[i]
        solver.update(A=qp.J, b=qp.b, x_l=qp.lb, x_u=qp.ub)  # PIQP converts C-ordered J
        return solver.solve(), read()

    return [("DenseSolver.update+solve", native), ("raw+conv", converted)]


def _raw_clarabel(qps: Sequence[VelocityQP]) -> list[RawCall]:
    import clarabel
    import scipy.sparse as spa

    n, m = qps[0].n, qps[0].m
    ones = np.ones((1, n))

    def values(qp: VelocityQP) -> np.ndarray:
        return np.vstack([qp.J, ones, -ones]).T.ravel()

    def rhs(qp: VelocityQP) -> np.ndarray:
        return np.concatenate([qp.b, qp.ub, -qp.lb])

    qp0 = qps[0]
    indices = np.concatenate([np.r_[np.arange(m), m + j, m + n + j] for j in range(n)])
    A = spa.csc_matrix(
        (values(qp0), indices, np.arange(0, (m + 2) * n + 1, m + 2)), shape=(m + 2 * n, n)
    )
    settings = clarabel.DefaultSettings()
    settings.verbose = settings.presolve_enable = settings.input_sparse_dropzeros = False
    settings.time_limit = get_solver("clarabel").settings["time_limit"]
    cones = [clarabel.ZeroConeT(m), clarabel.NonnegativeConeT(2 * n)]
    solver = clarabel.DefaultSolver(
        spa.csc_matrix(np.eye(n)), np.zeros(n), A, rhs(qp0), cones, settings
    )
    prepared = [(values(qp), rhs(qp)) for qp in qps]

    def native(i: int) -> Any:
        solver.update(A=prepared[i][0], b=prepared[i][1])
        solution = solver.solve()
        return solution.x, solution.z, solution.status

    def converted(i: int) -> Any:
        solver.update(A=values(qps[i]), b=rhs(qps[i]))
        solution = solver.solve()
        return solution.x, solution.z, solution.status

    return [("DefaultSolver.update+solve", native), ("raw+conv", converted)]


def _raw_highs(qps: Sequence[VelocityQP]) -> list[RawCall]:
    from rr_toolkit.solvers import highs_

    qp0 = qps[0]
    backend = highs_.new_highs(highs_.HiGHSSolver().backend_settings())
    backend.passModel(highs_.build_model(qp0))
    backend.run()
    slot = highs_.Slot(backend, qp0.m, qp0.n)
    last: list[Any] = [backend.getSolution()]

    def native(i: int) -> Any:
        highs_.replace_and_run(backend, slot, qps[i], last[0])
        solution = last[0] = backend.getSolution()
        return backend.getModelStatus(), solution.col_value, solution.row_dual

    return [("rows+bounds+setSolution+run", native)]


def _osqp_matrices(qp: VelocityQP) -> tuple[Any, Any]:
    """OSQP's P (upper triangle of I) and A = [J; I] as CSC with every entry of J stored."""
    import scipy.sparse as spa

    m, n = qp.m, qp.n
    P = spa.csc_matrix(np.eye(n))
    data = np.vstack([qp.J, np.ones((1, n))]).T.ravel()
    indices = np.concatenate([np.r_[np.arange(m), m + j] for j in range(n)])
    A = spa.csc_matrix((data, indices, np.arange(0, (m + 1) * n + 1, m + 1)), shape=(m + n, n))
    return P, A


def _raw_osqp(qps: Sequence[VelocityQP]) -> list[RawCall]:
    import osqp

    qp0 = qps[0]
    n = qp0.n
    P, A = _osqp_matrices(qp0)
    solver = osqp.OSQP()
    solver.setup(
        P=P,
        q=np.zeros(n),
        A=A,
        l=np.concatenate([qp0.b, qp0.lb]),
        u=np.concatenate([qp0.b, qp0.ub]),
        verbose=False,
        time_limit=get_solver("osqp").settings["time_limit"],
    )
    ones = np.ones((1, n))
    prepared = [
        (
            np.concatenate([qp.b, qp.lb]),
            np.concatenate([qp.b, qp.ub]),
            np.vstack([qp.J, ones]).T.ravel(),
        )
        for qp in qps
    ]

    def native(i: int) -> Any:
        lo, hi, ax = prepared[i]
        solver.update(l=lo, u=hi, Ax=ax)
        res = solver.solve(raise_error=False)
        return res.x, res.y, res.info.status_val

    def converted(i: int) -> Any:
        qp = qps[i]
        solver.update(
            l=np.concatenate([qp.b, qp.lb]),
            u=np.concatenate([qp.b, qp.ub]),
            Ax=np.vstack([qp.J, ones]).T.ravel(),
        )
        res = solver.solve(raise_error=False)
        return res.x, res.y, res.info.status_val

    return [("OSQP update+solve", native), ("raw+conv", converted)]


def _raw_proxsuite(qps: Sequence[VelocityQP]) -> list[RawCall]:
    from proxsuite import proxqp

    qp0 = qps[0]
    solver = proxqp.dense.QP(qp0.n, qp0.m, 0, True)
    solver.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
    solver.settings.check_duality_gap = True
    solver.init(np.eye(qp0.n), None, qp0.J, qp0.b, None, None, None, qp0.lb, qp0.ub)
    s = solver.settings
    proximal = {"rho": s.default_rho, "mu_eq": s.default_mu_eq, "mu_in": s.default_mu_in}

    def native(i: int) -> Any:
        qp = qps[i]
        box = {"l_box": qp.lb, "u_box": qp.ub}
        solver.update(A=qp.J, b=qp.b, **box, update_preconditioner=False, **proximal)
        solver.solve()
        res = solver.results
        return res.x, res.y, res.z, res.info.status

    return [("ProxQP update+solve", native)]


def _raw_qpsolvers(backend: str, qps: Sequence[VelocityQP]) -> list[RawCall]:
    import qpsolvers
    from rr_toolkit.solvers.qpsolvers_ import BACKENDS

    sparse = BACKENDS[backend].sparse
    inputs = []
    for qp in qps:
        P, J = np.eye(qp.n), qp.J
        if sparse:
            import scipy.sparse as spa

            P, J = spa.csc_matrix(P), spa.csc_matrix(J)
        inputs.append((P, np.zeros(qp.n), J, qp.b, qp.lb, qp.ub))

    def solve_qp(i: int) -> Any:
        P, q, J, b, lb, ub = inputs[i]
        return qpsolvers.solve_qp(P, q, A=J, b=b, lb=lb, ub=ub, solver=backend)

    return [("qpsolvers.solve_qp", solve_qp)]


_RAW: dict[str, Callable[[Sequence[VelocityQP]], list[RawCall]]] = {
    "daqp": _raw_daqp,
    "quadprog": _raw_quadprog,
    "piqp": _raw_piqp,
    "clarabel": _raw_clarabel,
    "highs": _raw_highs,
    "osqp": _raw_osqp,
    "proxsuite": _raw_proxsuite,
}


def raw_calls(name: str, qps: Sequence[VelocityQP]) -> list[RawCall]:
    """The raw backend call(s) of solver ``name`` (see the module docstring); [] if none."""
    if name.startswith("qpsolvers:"):
        return _raw_qpsolvers(name.split(":", 1)[1], qps)
    make = _RAW.get(name)
    return [] if make is None else make(qps)


# ------------------------------------------------------------------------ the study
@dataclass(frozen=True)
class Config:
    """One configuration: a part of the bench for one robot (module docstring).

    ``part`` is a key of :data:`PARTS`; ``solvers`` the solver(s) it times (``solver``: one;
    ``peers``: the toolkit steps compared; ``baselines``: the baselines and ``exact``; else
    empty).
    """

    robot: str
    part: str
    solvers: tuple[str, ...]
    reps: int
    qps: int
    scenario_s: float


def run_key(config: Config) -> str:
    """``ROBOT/PART[/SOLVERS]/reps=R/qps=Q/T=S``: every setting the figures depend on."""
    named = f"/{'+'.join(config.solvers)}" if config.solvers else ""
    return (
        f"{config.robot}/{config.part}{named}/reps={config.reps}/qps={config.qps}/"
        f"T={config.scenario_s:g}"
    )


def _circle(config: Config) -> tuple[Scenario, Recorded]:
    """The robot's circle scenario and its recorded feasible QPs (shared in a process)."""
    rec = recording(config.robot, "circle", config.qps, (1.0, 3.0), False)
    return scenario_for(config.robot), rec


def _pieces(rows: Rows, config: Config) -> None:
    scenario, rec = _circle(config)
    piece_rows(rows, scenario, rec, config.reps)


def _solver(rows: Rows, config: Config) -> None:
    """A solver's raw calls, adapter, step, infeasible step and scenario, in one process."""
    scenario, rec = _circle(config)
    solvers = list(config.solvers)
    pin_raw_us = pinocchio_raw_us(scenario, rec, config.reps)
    raw_us = solver_rows(rows, solvers, rec, config.reps)
    step_rows(rows, scenario, solvers, rec, config.reps, raw_us, pin_raw_us)
    discrete = [s for s in solvers if not solver_class(s).continuous]
    infeasible_rows(rows, scenario, discrete, config.reps, config.qps)
    scenario_rows(rows, scenario, solvers, config.scenario_s)


def _peers_part(rows: Rows, config: Config) -> None:
    scenario, rec = _circle(config)
    peer_rows(rows, scenario, rec, config.reps, config.solvers)


def _baselines(rows: Rows, config: Config) -> None:
    scenario, rec = _circle(config)
    bad = recording(config.robot, "regulation", config.qps, (0.0, 0.3), True)
    baseline_rows(rows, rec, bad, config.reps)


def _kernel(rows: Rows, config: Config) -> None:
    scenario, rec = _circle(config)
    pin_raw_us = pinocchio_raw_us(scenario, rec, config.reps)
    kernel_rows(rows, scenario, rec, config.reps, config.scenario_s, pin_raw_us)


def _rnn_track(rows: Rows, config: Config) -> None:
    rnn_rows(rows, _circle(config)[1], config.reps)


#: What each part times (module docstring).
PARTS: dict[str, Callable[[Rows, Config], None]] = {
    "pieces": _pieces,
    "solver": _solver,
    "peers": _peers_part,
    "baselines": _baselines,
    "kernel": _kernel,
    "rnn_track": _rnn_track,
}


def run_one(config: Config) -> list[BenchRow]:
    """The sweep's function: every row of one configuration."""
    rows = Rows(config.robot)
    PARTS[config.part](rows, config)
    return list(rows)


def error_row(config: Config, key: str, message: str) -> BenchRow:
    """The row of a configuration that raised: its robot, part and solvers kept."""
    return runner.empty_row(
        BenchRow,
        key,
        message,
        config,
        group=config.part,
        name="+".join(config.solvers) or config.part,
        ratio_of="",
        note="",
        machine=runner.machine_label(),
    )


def configurations(
    robots: Sequence[str], solvers: Sequence[str], reps: int, qps: int, scenario_s: float
) -> list[Config]:
    """The grid: per robot its pieces, each solver, the peers, the baselines, kernels, RNN."""
    # Pink's and mink's only path to a QP solver is qpsolvers; their backend here is DAQP.
    installed = any(importlib.util.find_spec(p) is not None for p in ("pink", "mink"))
    peer_lib = installed and "daqp" in available_solvers()
    peers = tuple(s for s in PEER_STEPS if s in solvers)
    configs: list[Config] = []
    for robot in robots:

        def part(name: str, named: tuple[str, ...] = (), robot: str = robot) -> Config:
            return Config(robot, name, named, reps, qps, scenario_s)

        configs += [part("pieces"), *(part("solver", (s,)) for s in solvers)]
        if peer_lib and peers and robot == "jaco2":
            configs.append(part("peers", peers))
        configs.append(part("baselines", (*BASELINES, "exact")))
        configs.append(part("kernel"))
        if "rnn" in solvers:
            configs.append(part("rnn_track"))
    return configs


# ----------------------------------------------------------------------- the report
#: Table order: the pieces, then each group across solvers, as one robot's table reads.
_SECTION = {"raw": 1, "solver": 1, "overhead": 1, "step": 2, "infeasible": 3, "peers": 4}
_SECTION |= {"baseline": 5, "kernel": 6, "rnn_track": 7, "scenario": 8}


def table_rows(rows: Sequence[dict[str, str]]) -> list[BenchRow]:
    """The CSV rows as :class:`BenchRow`, in table order (robot, then section, then as run)."""
    bench = [row_from_csv(BenchRow, r) for r in rows]
    robots = list(dict.fromkeys(r.robot for r in bench))

    def order(row: BenchRow) -> tuple[int, int]:
        part = row.run_key.split("/")[1] if "/" in row.run_key else ""
        section = 0 if part == "pieces" else _SECTION.get(row.group, 9)
        return robots.index(row.robot), section

    return sorted(bench, key=order)


def print_table(rows: Sequence[BenchRow]) -> None:
    """The rows as an aligned text table."""
    head = (
        f"{'robot':6} {'group':10} {'name':56} {'median_us':>10} {'p95_us':>9} "
        f"{'backend':>8} {'ratio':>7}"
    )
    print(head + "  ratio_of / note")
    for r in rows:
        if r.status == "error":
            print(f"{r.robot:6} {r.group:10} {r.name[:56]:56} ERROR: {r.message}")
            continue
        ratio = "" if math.isnan(r.ratio) else f"{r.ratio:7.2f}"
        backend = "" if math.isnan(r.backend_us) else f"{r.backend_us:8.2f}"
        cells = (
            f"{r.robot:6} {r.group:10} {r.name[:56]:56} {r.median_us:10.2f} "
            f"{r.p95_us:9.2f} {backend:>8} {ratio:>7}"
        )
        print(f"{cells}  {r.ratio_of}{' | ' + r.note if r.note else ''}")


def write_report(results: Path, rows: list[dict[str, str]]) -> Path:
    """Print the table; ``bench_cycle.md`` next to the results file (read from the rows)."""
    table = table_rows(rows)
    print_table(table)
    machines = sorted({r.machine for r in table if r.machine})
    columns = ["robot", "group", "name", "median_us", "p95_us", "backend_us", "ratio", "ratio_of"]
    lines = [
        "# Time per control cycle",
        "",
        "Medians and 95th percentiles per call [µs]; a ratio compares figures timed "
        "interleaved in one configuration (`run_key`).",
        "",
        *(f"Measured on: {m}" for m in machines),
        "",
        markdown_table([r for r in table if r.status != "error"], [*columns, "note"]),
        "",
        *(["## Failed configurations", "", *failed_runs(rows)] if failed_runs(rows) else []),
        "",
        f"![raw call, adapter and whole step per solver]({results.with_suffix('.png').name})",
        "",
    ]
    return write_text_atomic(results.with_suffix(".md"), "\n".join(lines))


def plot(results: Path, rows: list[dict[str, str]]) -> Path:
    """``bench_cycle.png``: per robot and solver, its raw call, adapter and whole step [µs]."""
    from rr_toolkit.viz.plotting import pyplot

    table = [r for r in table_rows(rows) if r.status == "ok"]
    robots = list(dict.fromkeys(r.robot for r in table)) or ["(no rows)"]
    fig, axes = pyplot().subplots(1, len(robots), figsize=(6 * len(robots), 5), squeeze=False)
    for ax, robot in zip(axes[0], robots, strict=True):
        mine = [r for r in table if r.robot == robot]
        names = [r.name for r in mine if r.group == "solver"]
        raw = {r.name.split(": ")[0]: r.median_us for r in reversed(mine) if r.group == "raw"}
        figures = {
            "raw call": [raw.get(n, math.nan) for n in names],
            "adapter solve_time_s": [r.median_us for r in mine if r.group == "solver"],
            "whole step": [
                next((r.median_us for r in mine if r.name == f"controller step: {n}"), math.nan)
                for n in names
            ],
        }
        y = np.arange(len(names))
        for k, (label, values) in enumerate(figures.items()):
            ax.barh(y + (k - 1) * 0.27, values, height=0.27, label=label)
        ax.set_yticks(y, names)
        ax.set_xscale("log")
        ax.set_xlabel("median per call [µs]")
        ax.set_title(robot)
        ax.legend(fontsize="small")
    return save_figure(fig, results.with_suffix(".png"))


# ---------------------------------------------------------------------- command line
def build_parser() -> runner.StudyParser:
    """The study's command line: the shared flags and the bench's own."""
    parser = runner.study_parser("bench_cycle", __doc__, "results/bench_cycle")
    parser.description = (parser.description or "") + (
        runner.TIMING_NOTE + " --seed changes nothing (the bench is deterministic)."
    )
    parser.add_argument(
        "--robots", nargs="+", help=f"robots, of {', '.join(ROBOTS)} (default: all; quick: jaco2)"
    )
    parser.add_argument(
        "--solvers", nargs="+", help="solvers (default: every available; quick: daqp exact)"
    )
    runner.add_grid_argument(
        parser, "--reps", REPS, QUICK_REPS, runner.positive_int, "timed calls per item"
    )
    runner.add_grid_argument(
        parser, "--qps", QPS, QUICK_QPS, runner.positive_int, "recorded QPs cycled through"
    )
    runner.add_grid_argument(
        parser,
        "--scenario-s",
        SCENARIO_S,
        QUICK_SCENARIO_S,
        runner.positive_float,
        "whole-scenario length [s]",
    )
    return parser


def _names(args: Any) -> tuple[list[str], list[str]]:
    """The robots and solvers benched, every name checked (an unknown one: exit 2)."""
    robots = list(dict.fromkeys(args.robots or (QUICK_ROBOTS if args.quick else ROBOTS)))
    for robot in robots:
        if robot not in ROBOTS:
            hint = "the bench has a scenario for these only"
            raise UnknownNameError("robot", robot, ROBOTS, hint)
    if args.solvers:
        solvers = list(dict.fromkeys(args.solvers))
        for name in solvers:
            get_solver(name)  # unknown or not installed: the error names the choices
    elif args.quick:
        solvers = [s for s in QUICK_SOLVERS if s in available_solvers()]
    else:
        solvers = available_solvers()
    return robots, solvers


def _run(args: Any) -> int:
    with runner.usage_checks():
        robots, solvers = _names(args)
    configs = configurations(robots, solvers, args.reps, args.qps, args.scenario_s)
    sweep = runner.Sweep(run_one, configs, run_key, BenchRow, error_row)
    return runner.run_study(sweep, args, write_report, plot, timing=True)


#: ``main(argv=None) -> int``: run the bench (``--help`` lists its flags and exit status).
main = runner.study_entry(build_parser, _run)

if __name__ == "__main__":
    raise SystemExit(runner.run_as_script(__file__))
