"""One solver's cost against its raw backend call(s), and the pieces of a step.

The raw calls are the adapters' own (``raw_calls`` in ``solvers/<name>_.py``, looked up by
:func:`raw_calls`); the rows are ``raw``, ``solver``, ``overhead``, ``piece``, ``step``,
``infeasible``, ``baseline`` and ``scenario`` of ``studies/bench_cycle.py``.
"""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np
import pinocchio as pin
from rr_toolkit.solvers._backend import RawCall
from rr_toolkit.studies._bench_circle import run_engines, run_rows
from rr_toolkit.studies._bench_recording import (
    Recorded,
    exact_answers,
    recording,
    scenario_for,
    time_steps,
)
from rr_toolkit.studies._bench_rows import Rows, solve_into, stats_us, time_calls

from rr_toolkit.loop.controller import ENGINES, Controller
from rr_toolkit.loop.scenarios import Scenario, make_solver
from rr_toolkit.model.robot import Robot
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.registry import get_solver, solver_class

#: The baselines timed against ``exact`` on the same QPs (``ROBOT/baselines``).
BASELINES = ("jmpi", "dls")
#: The solvers whose whole scenario runs on both engines (issue 29; the chapter's RNN).
BOTH_ENGINES = ("exact", "rnn")


def calls_for(name: str, reps: int) -> int:
    """Timed calls for solver ``name``: fewer for the slow ones (HiGHS, through qpsolvers)."""
    return max(reps // 8, 100) if name.startswith("qpsolvers:") or "highs" in name else reps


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
    model, data, fid = robot.true_model.pinocchio()
    qs = [robot.true_model.configuration(t) for t in rec.theta]
    pieces: list[RawCall] = [
        *_pinocchio_raw(robot, rec, us),
        (
            "pinocchio position (raw)",
            lambda i: (
                pin.forwardKinematics(model, data, qs[i]),
                pin.updateFramePlacement(model, data, fid),
            ),
        ),
        ("Robot.position (checked)", lambda i: robot.position(rec.theta[i])),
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
    raw = {name: stats_us(s)[0] for (name, _), s in zip(pieces, samples, strict=True)}
    paired = _paired_ratios(dict(pieces), len(rec), reps)
    for (name, _), sample in zip(pieces, samples, strict=True):
        of = WRAPS.get(name, "")
        ratio, note = paired.get(name, (float("nan"), ""))
        note = f"kinematics: {robot.kinematics_path}; {note}" if of else ""
        rows.add("raw" if "(raw)" in name else "piece", name, sample, ratio, of, note)
    return raw["pinocchio position+jacobian (raw)"] + raw["pinocchio regressor dJ call (raw)"]


#: The public API against the raw Pinocchio calls it wraps (issue 29.5: <= 1.5).
WRAPS = {
    "Robot.position (checked)": "pinocchio position (raw)",
    "Robot.jacobian (checked)": "pinocchio position+jacobian (raw)",
    "Robot.regressor (checked)": "pinocchio regressor dJ call (raw)",
}


def _paired_ratios(calls: dict[str, Any], items: int, reps: int) -> dict[str, tuple[float, str]]:
    """Per :data:`WRAPS` entry: (public / raw median, note), the two timed as a pair.

    In the pieces' interleave a call runs after whichever piece precedes it (the raw FK + J
    after the heaviest, the adaptation update: caches cold, Panda's median 2-3x its paired
    one), so a ratio of two of its medians weighs their places; two calls alternating share
    one context.
    """
    out: dict[str, tuple[float, str]] = {}
    for name, of in WRAPS.items():
        raw, public = (stats_us(s)[0] for s in time_calls([calls[of], calls[name]], items, reps))
        note = f"ratio timed as a pair, alternating: {public:.2f} vs {raw:.2f} us"
        out[name] = (public / raw, note)
    return out


@dataclass(frozen=True)
class PinocchioRaw:
    """The raw Pinocchio calls of a step, medians [µs] timed interleaved in one configuration.

    ``fk_jacobian_us`` is ONE forward kinematics + frame Jacobian call (``pinocchio
    position+jacobian (raw)``): issue 29's reference for the step and for a whole run.
    """

    fk_jacobian_us: float
    regressor_us: float

    @property
    def step_us(self) -> float:
        """Both calls [µs]: the Pinocchio part of a step's reference."""
        return self.fk_jacobian_us + self.regressor_us


def pinocchio_raw(scenario: Scenario, rec: Recorded, reps: int) -> PinocchioRaw:
    """The raw Pinocchio calls of a step (as in :func:`piece_rows`), timed interleaved here.

    Measured in the configuration whose rows they are the reference of.
    """
    raws = _pinocchio_raw(scenario.build_robot(), rec, exact_answers(rec))
    samples = time_calls([fn for _, fn in raws], len(rec), reps)
    fk_jacobian_us, regressor_us = (stats_us(s)[0] for s in samples)
    return PinocchioRaw(fk_jacobian_us, regressor_us)


def step_rows(
    rows: Rows,
    scenario: Scenario,
    solvers: Sequence[str],
    rec: Recorded,
    reps: int,
    raw_us: dict[str, float],
    pin_raw: PinocchioRaw,
) -> dict[str, float]:
    """Whole controller steps per solver (``exact``: both engines); returns their medians [µs].

    The ratio is against the step's raw calls; the note gives the step over ONE Pinocchio FK +
    frame Jacobian call (issue 29's reference, ``pin_raw.fk_jacobian_us``).
    """
    robot = scenario.build_robot()
    out: dict[str, float] = {}
    fk_jacobian_us = pin_raw.fk_jacobian_us
    for name in solvers:
        for engine in ENGINES if name == "exact" else ENGINES[:1]:
            solver = make_solver(scenario, name)
            controller = Controller(robot, solver, scenario.controller_config(), engine=engine)
            samples = time_steps(controller, rec, calls_for(name, reps))
            reference = pin_raw.step_us + raw_us.get(name, 0.0)
            what = "pinocchio jacobian + regressor"
            what += " + solver raw call" if name in raw_us else ""
            label = f"controller step: {name}" + ("" if engine == "compiled" else " (python)")
            note = solver.settings_label() + f"; engine={engine}"
            if engine == "compiled" and controller.engine_note:
                note += f" ({controller.engine_note})"
            note += (
                f"; {stats_us(samples)[0] / fk_jacobian_us:.2f}x one pinocchio FK+J call "
                f"(issue 29: <= 3); FK+J {fk_jacobian_us:.3f} us (this configuration's reference)"
            )
            median = rows.add(
                "step",
                label,
                samples,
                stats_us(samples)[0] / reference,
                f"whole step / ({what})",
                note,
            )
            if engine == "compiled":
                out[name] = median
            if name == "exact":  # issue 29's figure: the whole public call, alone
                whole = time_steps(controller, rec, calls_for(name, reps), whole=True)
                rows.add(
                    "step",
                    label.replace("controller step", "Controller.step whole call"),
                    whole,
                    stats_us(whole)[0] / fk_jacobian_us,
                    "whole Controller.step call / one pinocchio FK+J call; issue 29: <= 3",
                    f"engine={engine}; perf_counter_ns around the call (its checks, its "
                    f"result); FK+J {fk_jacobian_us:.3f} us (this configuration's reference)",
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
            partial(solve_into, solver, rec.qps, results[name]) for name, solver in solvers.items()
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


def scenario_rows(
    rows: Rows, scenario: Scenario, solvers: Sequence[str], seconds: float, fk_jacobian_us: float
) -> None:
    """A whole chapter scenario per solver and engine (:func:`run_rows`: after a warm-up).

    ``exact`` and ``rnn`` (the chapter's method, track use) run on both engines, the others on
    the default; a run the compiled loop covered also gives its in-loop step row.  The ratios
    are against ``fk_jacobian_us``, ONE raw Pinocchio FK + frame Jacobian call timed in this
    configuration (the ``step`` rows' reference too).
    """
    run = scenario.with_overrides(duration_s=seconds)
    for name in solvers:
        for engine in run_engines(ENGINES if name in BOTH_ENGINES else ENGINES[:1]):
            label = f"{run.name} {seconds:g} s: {name}, {engine} engine"
            run_rows(
                rows,
                "scenario",
                label,
                run.with_overrides(engine=engine),
                name,
                fk_jacobian_us,
                step_label=f"{run.name} {seconds:g} s: {name} step in the compiled loop",
            )


#: The solvers whose adapter module (``solvers/<module>.py``) has ``raw_calls(qps)``.
_RAW_MODULES = {
    "daqp": "daqp_",
    "quadprog": "quadprog_",
    "piqp": "piqp_",
    "clarabel": "clarabel_",
    "highs": "highs_",
    "osqp": "osqp_",
    "proxsuite": "proxsuite_",
}


def raw_calls(name: str, qps: Sequence[VelocityQP]) -> list[RawCall]:
    """The raw backend call(s) of solver ``name``: its adapter module's ``raw_calls``; [] if none.

    ``qpsolvers:<backend>``: :func:`rr_toolkit.solvers.qpsolvers_.raw_calls` of the backend.
    """
    if name.startswith("qpsolvers:"):
        from rr_toolkit.solvers import qpsolvers_

        return qpsolvers_.raw_calls(name.split(":", 1)[1], qps)
    module = _RAW_MODULES.get(name)
    if module is None:
        return []
    adapter = importlib.import_module(f"rr_toolkit.solvers.{module}")
    calls: list[RawCall] = adapter.raw_calls(qps)
    return calls
