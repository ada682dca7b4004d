"""Time per control cycle: raw library calls and the toolkit's pieces, side by side.

Question: how much does one control period cost with each solver, and how much of that is the
toolkit's own overhead rather than the libraries it calls?  A benchmark, not a test: every
figure below is measured in this one process, in one run, many repetitions after a warm-up;
ratios compare figures from the same run.  The QPs are the ones the chapter's circle scenario
produces (recorded along a closed-loop run with the ``exact`` solver, after the first second).

Rows (``--out``, default ``bench_cycle.csv``; printed as a table too):

* ``robot`` — jaco2 or panda.
* ``group`` — ``raw`` (a library called directly: Pinocchio, a backend's own API), ``piece``
  (one toolkit piece), ``solver`` (a solver through the toolkit interface), ``step`` (the whole
  controller step), ``rnn_track`` (the RNN's cost per 1 ms period in track use), ``scenario``
  (a whole 20 s chapter scenario at 1 kHz).
* ``name`` — what was timed.
* ``median_us``, ``p95_us`` — per call [µs]; for ``scenario`` rows ``median_us`` is the mean wall
  time per cycle of the whole loop (plant, trajectory and logging included) and ``p95_us`` the
  95th percentile of the controller step alone.
* ``calls`` — timed calls.
* ``ratio`` and ``ratio_of`` — ``solver``: interface / raw backend call (paired, same QPs);
  ``step``: whole step / sum of the raw calls it makes (Pinocchio Jacobian + Pinocchio
  regressor + the solver's raw call); ``scenario``: simulated seconds per wall second.
* ``note`` — settings or caveats.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from rr_toolkit.controller import Controller
from rr_toolkit.problem import VelocityQP
from rr_toolkit.reporting import write_rows
from rr_toolkit.scenarios import Scenario, load_scenario, make_solver, run_scenario
from rr_toolkit.solver import available_solvers, get_solver

#: A reachable circle for the Panda (its workspace is not the JACO2's): centre below the default
#: tool position, radius 0.1 m, plane turned 45° about x, 0.5 rad/s.
PANDA_CIRCLE = {
    "kind": "circle",
    "center": [0.4, 0.0, 0.4],
    "radius_m": 0.1,
    "omega_rad_s": 0.5,
    "tilt_rad": math.pi / 4,
}


@dataclass
class BenchRow:
    """One timed item (see the module docstring for the columns)."""

    robot: str
    group: str
    name: str
    median_us: float
    p95_us: float
    calls: int
    ratio: float
    ratio_of: str
    note: str


def _stats(samples_ns: Sequence[int]) -> tuple[float, float]:
    arr = np.asarray(samples_ns, dtype=float) / 1e3
    return float(np.median(arr)), float(np.percentile(arr, 95))


def time_calls(
    fns: Sequence[Callable[[int], Any]], items: int, reps: int, warmup: int = 200
) -> list[list[int]]:
    """Time several callables side by side: each rep calls every fn on item i in turn.

    Interleaving pairs the measurements (same item, same moment), so a ratio between two
    callables is not skewed by load drifting between blocks.
    """
    for k in range(warmup):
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


def scenario_for(robot: str) -> Scenario:
    """The chapter's circle for jaco2; a reachable circle for panda (same gains)."""
    base = load_scenario("circle")
    if robot == "jaco2":
        return base
    return base.with_overrides(
        name="panda-circle", robot=robot, trajectory=dict(PANDA_CIRCLE), speed_limit_rad_s=None
    )


@dataclass
class Recorded:
    """States and QPs of one closed-loop run (inputs of the controller step)."""

    theta: list[np.ndarray]
    x: list[np.ndarray]
    x_d: list[np.ndarray]
    xd_dot: list[np.ndarray]
    qps: list[VelocityQP]


def record(scenario: Scenario, count: int) -> Recorded:
    """Run the scenario with ``exact`` for 3 s; keep ``count`` feasible cycles after t = 1 s."""
    log, _ = run_scenario(scenario.with_overrides(duration_s=3.0), "exact")
    robot = scenario.build_robot()
    trajectory = scenario.build_trajectory()
    controller = Controller(robot, get_solver("exact"), scenario.controller_config())
    index = np.flatnonzero((log.t >= 1.0) & ~log.fallback)
    index = index[np.linspace(0, index.size - 1, count).astype(int)]
    rec = Recorded([], [], [], [], [])
    for k in index:
        theta = log.theta[k].copy()
        controller.estimate.set_parameters(log.a_hat[k - 1] if k else robot.nominal_parameters)
        x = robot.true_model.position(theta)
        x_d, xd_dot = trajectory(float(log.t[k]))
        rec.theta.append(theta)
        rec.x.append(x)
        rec.x_d.append(np.array(x_d))
        rec.xd_dot.append(np.array(xd_dot))
        rec.qps.append(controller.build_qp(theta, x_d - x, xd_dot).copy())
    return rec


# ------------------------------------------------------------------------------ raw calls
def _quadprog_raw(qps: Sequence[VelocityQP]) -> Callable[[int], Any]:
    import quadprog

    data = []
    for qp in qps:
        C = np.hstack([qp.J.T, np.eye(qp.n), -np.eye(qp.n)])
        data.append((np.eye(qp.n), np.zeros(qp.n), C, np.concatenate([qp.b, qp.lb, -qp.ub]), qp.m))
    return lambda i: quadprog.solve_qp(*data[i])


def _daqp_raw(qps: Sequence[VelocityQP]) -> Callable[[int], Any]:
    import ctypes

    import daqp

    data = []
    for qp in qps:
        sense = np.zeros(qp.n + qp.m, dtype=ctypes.c_int)
        sense[qp.n :] = 5  # equality rows
        upper = np.concatenate([qp.ub, qp.b])
        lower = np.concatenate([qp.lb, qp.b])
        data.append((np.eye(qp.n), np.zeros(qp.n), qp.J.copy(), upper, lower, sense))
    return lambda i: daqp.solve(*data[i])


def raw_backends(name: str, qps: Sequence[VelocityQP]) -> list[tuple[str, Callable[[int], Any]]]:
    """The backend calls a solver's adapter makes, inputs prepared beforehand.

    First entry: the call a user makes without the toolkit, the reference of the interface
    ratio: for OSQP/ProxSuite exactly the adapter's backend call sequence on its persistent
    object; for ``qpsolvers:<backend>`` ``qpsolvers.solve_qp`` (which builds the Problem the
    adapter builds); for ``qpsolvers:daqp``/``qpsolvers:quadprog`` also the library's own
    function, which shows what qpsolvers' conversion costs.
    """
    out: list[tuple[str, Callable[[int], Any]]] = []
    if name.startswith("qpsolvers:"):
        import qpsolvers

        backend = name.split(":", 1)[1]
        sparse = backend in ("clarabel", "ecos", "highs", "osqp", "qpalm", "scs")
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

        out.append(("qpsolvers.solve_qp", solve_qp))
        if backend == "daqp":
            out.append(("daqp.solve", _daqp_raw(qps)))
        if backend == "quadprog":
            out.append(("quadprog.solve_qp", _quadprog_raw(qps)))
    elif name == "osqp":
        from rr_toolkit.solvers.osqp_ import OSQPSolver

        qp0 = qps[0]
        osqp_solver = OSQPSolver()
        osqp_solver.solve(qp0)
        backend_obj = osqp_solver._slots[(qp0.m, qp0.n)].backend  # the adapter's own set-up
        data = [
            (
                np.concatenate([qp.b, qp.lb]),
                np.concatenate([qp.b, qp.ub]),
                np.vstack([qp.J, np.ones((1, qp.n))]).T.ravel(),
            )
            for qp in qps
        ]

        def call(i: int) -> Any:
            lo, hi, ax = data[i]
            backend_obj.update(l=lo, u=hi, Ax=ax)
            res = backend_obj.solve(raise_error=False)
            return res.x, res.y, res.info.status_val  # reading the answer is part of the call

        out.append(("OSQP update+solve", call))
    elif name == "proxsuite":
        from rr_toolkit.solvers.proxsuite_ import ProxSuiteSolver

        qp0 = qps[0]
        prox_solver = ProxSuiteSolver()
        prox_solver.solve(qp0)
        backend_obj = prox_solver._slots[(qp0.m, qp0.n)].backend  # the adapter's own settings
        rho, mu_eq, mu_in = prox_solver._proximal

        def call(i: int) -> Any:
            qp = qps[i]
            backend_obj.update(
                None,
                None,
                qp.J,
                qp.b,
                None,
                None,
                None,
                qp.lb,
                qp.ub,
                update_preconditioner=False,
                rho=rho,
                mu_eq=mu_eq,
                mu_in=mu_in,
            )
            backend_obj.solve()
            res = backend_obj.results
            return res.x, res.y, res.info.status  # reading the answer is part of the call

        out.append(("ProxQP update+solve", call))
    return out


def pinocchio_raw(
    robot_name: str, thetas: Sequence[np.ndarray], us: Sequence[np.ndarray]
) -> tuple[Callable[[int], Any], Callable[[int], Any]]:
    """Raw Pinocchio: position + frame Jacobian, and the regressor's one dJ call, on prepared q."""
    scenario = scenario_for(robot_name)
    robot = scenario.build_robot()
    est = robot.model(robot.nominal_parameters)
    model, data, fid = est._model, est._data, est._frame_id
    qs = [est._angles(t).copy() for t in thetas]
    reg = robot._regressor
    qa = [reg._angles(t).copy() for t in thetas]
    vs = []
    for u in us:
        v = np.zeros(reg._model.nv)
        v[reg._base_v] = u
        vs.append(v)

    def jac(i: int) -> Any:
        pin.computeJointJacobians(model, data, qs[i])
        pin.updateFramePlacement(model, data, fid)
        return pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)

    def regressor(i: int) -> Any:
        return pin.computeJointJacobiansTimeVariation(reg._model, reg._data, qa[i], vs[i])

    return jac, regressor


# ---------------------------------------------------------------------------------- bench
def _solve_item(solver: Any, qps: Sequence[VelocityQP], i: int) -> Any:
    return solver.solve(qps[i])


def bench_robot(
    robot_name: str, solvers: Sequence[str], reps: int, count: int, scenario_s: float
) -> list[BenchRow]:
    """Every row for one robot."""
    rows: list[BenchRow] = []
    scenario = scenario_for(robot_name)
    rec = record(scenario, count)
    robot = scenario.build_robot()
    exact = get_solver("exact")
    us = [exact.solve(qp).u for qp in rec.qps]
    n_items = len(rec.qps)

    def add(
        group: str,
        name: str,
        samples: Sequence[int],
        ratio: float = math.nan,
        ratio_of: str = "",
        note: str = "",
    ) -> None:
        med, p95 = _stats(samples)
        rows.append(
            BenchRow(robot_name, group, name, med, p95, len(samples), ratio, ratio_of, note)
        )

    jac_raw, reg_raw = pinocchio_raw(robot_name, rec.theta, us)
    est = robot.model(robot.nominal_parameters)
    controller = Controller(robot, get_solver("exact"), scenario.controller_config())
    errors = [xd - x for xd, x in zip(rec.x_d, rec.x, strict=True)]
    a_hat = robot.nominal_parameters
    pieces: dict[str, Callable[[int], Any]] = {
        "pinocchio position+jacobian (raw)": jac_raw,
        "pinocchio regressor dJ call (raw)": reg_raw,
        "Robot.jacobian (checked)": lambda i: robot.jacobian(rec.theta[i]),
        "KinematicModel.jacobian": lambda i: est.jacobian(rec.theta[i]),
        "Robot.regressor (checked)": lambda i: robot.regressor(rec.theta[i], us[i]),
        "Robot.regressor_transpose_times": lambda i: robot.regressor_transpose_times(
            rec.theta[i], us[i], errors[i]
        ),
        "Controller.build_qp": lambda i: controller.build_qp(
            rec.theta[i], errors[i], rec.xd_dot[i]
        ),
        "adaptation update (Y^T e, a_hat, set_parameters)": lambda i: est.set_parameters(
            a_hat
            - controller._dt_gamma * robot.regressor_transpose_times(rec.theta[i], us[i], errors[i])
        ),
    }
    samples = time_calls(list(pieces.values()), n_items, reps)
    for (name, _), s in zip(pieces.items(), samples, strict=True):
        add("raw" if "(raw)" in name else "piece", name, s)
    pin_raw_us = rows[0].median_us + rows[1].median_us

    raw_us: dict[str, float] = {}
    for name in solvers:
        if name == "rnn":
            continue
        solver = get_solver(name)
        raws = raw_backends(name, rec.qps)
        fns: list[Callable[[int], Any]] = [partial(_solve_item, solver, rec.qps)]
        fns += [fn for _, fn in raws]
        calls = max(reps // 4, 200) if name.startswith("qpsolvers:") else reps
        out = time_calls(fns, n_items, calls)
        if not raws:
            raw_us[name] = _stats(out[0])[0]  # the toolkit's own solver: no library below it
            add("solver", name, out[0], note="pure Python/NumPy: no library call below it")
            continue
        reference = _stats(out[1])[0]
        raw_us[name] = reference
        for (label, _), samples_raw in zip(raws, out[1:], strict=True):
            add("raw", f"{name}: {label}", samples_raw)
        add("solver", name, out[0], _stats(out[0])[0] / reference, f"interface / {raws[0][0]}")

    for name in solvers:
        qp_solver = make_solver(scenario, name)
        ctrl = Controller(robot, qp_solver, scenario.controller_config())

        def step(i: int, c: Controller = ctrl) -> Any:
            return c.step(rec.theta[i], rec.x[i], rec.x_d[i], rec.xd_dot[i])

        out = time_calls(
            [step], n_items, max(reps // 4, 200) if name.startswith("qpsolvers:") else reps
        )
        med = _stats(out[0])[0]
        if name in raw_us:
            add(
                "step",
                f"controller step: {name}",
                out[0],
                med / (pin_raw_us + raw_us[name]),
                "whole step / (pinocchio jacobian + regressor + solver raw call)",
            )
        else:
            add(
                "step",
                f"controller step: {name}",
                out[0],
                med / pin_raw_us,
                "whole step / (pinocchio jacobian + regressor); solver: its own integration",
                note=qp_solver.settings_label(),
            )

    if "rnn" in solvers:
        for integrator in ("euler", "heun", "rk4"):
            for step_s in (1e-3, 5e-4, 2.5e-4):
                rnn = get_solver("rnn", integrator=integrator, step_s=step_s, horizon_s=1e-3)
                out = time_calls([partial(_solve_item, rnn, rec.qps)], n_items, reps)
                add(
                    "rnn_track",
                    f"rnn {integrator} h={step_s:g} s",
                    out[0],
                    note=f"{round(1e-3 / step_s)} steps per 1 ms period, epsilon=0.008",
                )

    for name in solvers:
        run = scenario.with_overrides(duration_s=scenario_s)
        log, summary = run_scenario(run, name)
        wall = summary["wall_time_s"]
        per_cycle = log.step_time_s * 1e6
        rows.append(
            BenchRow(
                robot_name,
                "scenario",
                f"{run.name} {scenario_s:g} s: {name}",
                wall / log.cycles * 1e6,
                float(np.percentile(per_cycle, 95)),
                log.cycles,
                scenario_s / wall,
                "simulated s per wall s",
                f"wall {wall:.2f} s for {log.cycles} cycles (whole loop incl. plant+log)",
            )
        )
    return rows


def print_table(rows: Sequence[BenchRow]) -> None:
    """The rows as an aligned text table."""
    head = f"{'robot':6} {'group':9} {'name':58} {'median_us':>10} {'p95_us':>10} {'ratio':>8}"
    print(head + "  ratio_of")
    for r in rows:
        ratio = "" if math.isnan(r.ratio) else f"{r.ratio:8.2f}"
        cells = f"{r.robot:6} {r.group:9} {r.name[:58]:58} {r.median_us:10.2f} {r.p95_us:10.2f}"
        print(f"{cells} {ratio:>8}  {r.ratio_of}")


def main(argv: Sequence[str] | None = None) -> int:
    """Command line (``--help``)."""
    parser = argparse.ArgumentParser(prog="bench_cycle", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("bench_cycle.csv"), help="CSV output")
    parser.add_argument("--robots", nargs="+", default=["jaco2", "panda"], help="robots")
    parser.add_argument("--solvers", nargs="+", help="solvers (default: every available)")
    parser.add_argument(
        "--reps", type=int, default=4000, help="timed calls per item (default 4000)"
    )
    parser.add_argument("--qps", type=int, default=100, help="recorded QPs cycled through")
    parser.add_argument("--scenario-s", type=float, default=20.0, help="scenario length [s]")
    parser.add_argument("--quick", action="store_true", help="few repetitions, 2 s scenarios")
    parser.add_argument(
        "--seed", type=int, default=0, help="unused (the benchmark is deterministic)"
    )
    args = parser.parse_args(argv)
    if args.quick:
        args.reps, args.qps, args.scenario_s = 300, 30, 2.0
    solvers = args.solvers or available_solvers()
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, "
        f"{platform.python_implementation()} {platform.python_version()}, "
        f"numpy {np.__version__}, pinocchio {pin.__version__}"
    )
    rows: list[BenchRow] = []
    for robot in args.robots:
        rows.extend(bench_robot(robot, solvers, args.reps, args.qps, args.scenario_s))
    print_table(rows)
    write_rows(args.out, rows, BenchRow)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
