"""Pink's and mink's whole ``solve_ik`` period beside the toolkit's step (``peers`` rows).

Same URDF, task and speed box (:mod:`rr_toolkit.studies._peers`), timed interleaved with the
toolkit's whole ``Controller.step`` call and its ``step_time_s`` (``studies/bench_cycle.py``).
"""

from __future__ import annotations

import importlib
import importlib.util
import time
from collections.abc import Sequence

from rr_toolkit.studies import _peers
from rr_toolkit.studies._bench_recording import Recorded
from rr_toolkit.studies._bench_rows import Rows, stats_us

from rr_toolkit.loop.controller import Controller
from rr_toolkit.loop.scenarios import Scenario, make_solver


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
