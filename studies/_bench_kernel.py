"""Compiled against NumPy kernels, and the RNN per integrator (``kernel``, ``rnn_track`` rows).

``rnn`` per track call, converge solve and integration step; ``exact`` against its NumPy twin
and DAQP's one-shot call; the whole ``exact`` step against every raw call it makes; the circle
per kernel and engine, against one raw Pinocchio FK + frame Jacobian call
(``studies/_bench_circle.py``; ``studies/bench_cycle.py``).
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial
from typing import Any

import numpy as np
from rr_toolkit.solvers._backend import RawCall
from rr_toolkit.studies._bench_circle import run_engines, run_rows
from rr_toolkit.studies._bench_recording import Recorded, time_steps
from rr_toolkit.studies._bench_rows import Rows, solve_item, stats_us, time_calls
from rr_toolkit.studies._bench_solver import PinocchioRaw

from rr_toolkit.core.compiled import kernel
from rr_toolkit.loop.controller import ENGINES, Controller
from rr_toolkit.loop.scenarios import Scenario, make_solver
from rr_toolkit.qp.registry import available_solvers, get_solver


def _kernel_pair(rows: Rows, label: str, pair: Sequence[Any], rec: Recorded, reps: int) -> None:
    """Two solvers that differ only in ``kernel`` (compiled, numpy), timed interleaved."""
    samples = time_calls([partial(solve_item, s, rec.qps) for s in pair], len(rec), reps)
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
    pin_raw: PinocchioRaw,
) -> None:
    """Compiled vs NumPy kernels of ``rnn`` and ``exact`` (their ``kernel`` setting).

    ``exact`` is also timed beside ``daqp.solve`` when DAQP is installed; the whole circle
    with ``exact`` per kernel and engine (:func:`circle_rows`).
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
        from rr_toolkit.solvers import daqp_

        daqp_solve = daqp_.raw_calls(rec.qps)[2][1]
        samples = time_calls([partial(solve_item, exact[0], rec.qps), daqp_solve], len(rec), reps)
        rows.add(
            "kernel",
            "exact (compiled) vs daqp.solve",
            samples[0],
            stats_us(samples[0])[0] / stats_us(samples[1])[0],
            "exact / daqp.solve one-shot",
        )
    kernel_ns = [exact[0].solve(qp).backend_time_s * 1e9 for qp in rec.qps]
    # The Python engine: these rows weigh the Python between the raw calls it makes (the
    # compiled engine's one-call step is the ``step`` group's "controller step: exact").
    config = scenario.controller_config()
    controller = Controller(scenario.build_robot(), exact[0], config, engine="python")
    steps = time_steps(controller, rec, reps)
    kernel_us, pin_raw_us = stats_us(kernel_ns)[0], pin_raw.step_us
    rows.add(
        "kernel",
        "controller step: exact (compiled kernel, python engine)",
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
    circle_rows(rows, scenario.with_overrides(duration_s=scenario_s), pin_raw.fk_jacobian_us)


def circle_rows(rows: Rows, run: Scenario, fk_jacobian_us: float) -> None:
    """The whole ``run`` with ``exact``: compiled kernel on both engines, NumPy kernel.

    The NumPy kernel runs on the Python engine (the compiled period and loop are the compiled
    kernel's); ratios against ``fk_jacobian_us`` (:func:`run_rows`).  Under ``--engine`` every
    run is on that engine (:func:`run_engines`).
    """
    wanted = (("compiled", "compiled"), ("compiled", "python"), ("numpy", "python"))
    forced = run_engines(ENGINES)
    runs = dict.fromkeys((k, e if e in forced else forced[0]) for k, e in wanted)
    for k, engine in runs:
        label = f"{run.name} {run.duration_s:g} s: exact, {k} kernel, {engine} engine"
        engine_run = run.with_overrides(engine=engine)
        run_rows(rows, "kernel", label, engine_run, "exact", fk_jacobian_us, {"kernel": k})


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
            out = time_calls([partial(solve_item, rnn, rec.qps)], len(rec), reps)
            rows.add(
                "rnn_track",
                f"rnn {integrator} h={step_s:g} s",
                out[0],
                note=f"{round(1e-3 / step_s)} steps per 1 ms period, epsilon=0.008",
            )
