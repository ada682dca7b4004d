"""A whole closed-loop run per engine, against issue 29's Pinocchio reference (``scenario`` rows).

Issue 29's done-when measures the controller against ONE raw Python Pinocchio call, forward
kinematics + frame Jacobian (``pinocchio position+jacobian (raw)``, timed in the configuration
whose rows it is the reference of):

* a whole run: its loop's wall time (``log.meta["wall_time_s"]``) over ``cycles × 4`` such
  calls (the 20 s chapter circle at 1 kHz: ≤ 20 000 × 4 calls, so ``ratio ≤ 1``);
* the step inside the compiled loop: the median ``step_time_s`` of the cycles the compiled loop
  ran (there the time-stamp counter around Ω + the period, scaled by the call's
  ``perf_counter`` time) over one such call (``ratio ≤ 3``).

Each timed run follows a warm-up run of the same scenario, solver and engine (at most
:data:`WARMUP_S` long: numba's cache loaded, first calls made), so the wall is steady-state
(``studies/bench_cycle.py``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from rr_toolkit.studies._bench_rows import Rows, stats_us

from rr_toolkit.loop.log import SimulationLog
from rr_toolkit.loop.scenarios import Scenario, run_scenario
from rr_toolkit.loop.setting_kinds import engine_override

#: The warm-up run before each timed one is this long at most [s].
WARMUP_S = 0.5
#: Issue 29's budget of one whole-loop cycle, in raw Pinocchio FK + frame Jacobian calls.
FK_J_PER_CYCLE = 4
#: What a run row's ratio is.
RUN_RATIO = "loop wall / (cycles x 4 x one pinocchio FK+J call); issue 29: <= 1"
#: What the in-loop step row's ratio is.
STEP_RATIO = "median step_time_s in the compiled loop / one pinocchio FK+J call; issue 29: <= 3"


def run_engines(wanted: Sequence[str]) -> tuple[str, ...]:
    """The engines the runs can have: ``wanted``, or the one ``--engine`` forces.

    ``--engine`` (``RR_TOOLKIT_ENGINE``) gives every scenario's controller its engine, so a
    row named for another engine would not be what ran.
    """
    forced = engine_override()
    return (forced,) if forced else tuple(wanted)


def compiled_cycles(log: SimulationLog) -> np.ndarray:
    """The cycles the compiled loop ran (a bool mask over ``log.cycles``).

    There a cycle's ``solve_time_s`` is its ``step_time_s`` (the period is one call,
    :mod:`rr_toolkit.loop.compiled_loop`); a Python-loop cycle's step includes more than its
    solve.
    """
    k = log.cycles
    return np.asarray(log.solve_time_s[:k] == log.step_time_s[:k])


def run_rows(
    rows: Rows,
    group: str,
    label: str,
    run: Scenario,
    solver: str,
    fk_jacobian_us: float,
    settings: dict[str, Any] | None = None,
    step_label: str = "",
) -> None:
    """Time ``run`` with ``solver`` on its engine (``run.engine``), after a warm-up run.

    One row: the loop's wall per cycle (``median_us``), the p95 of ``step_time_s``, the ratio
    :data:`RUN_RATIO`.  With ``step_label`` and cycles run by the compiled loop, a second row:
    their ``step_time_s`` (median, p95), the ratio :data:`STEP_RATIO`.
    """
    warmup_s = min(run.duration_s, WARMUP_S)
    run_scenario(run.with_overrides(duration_s=warmup_s), solver, settings)
    log, summary = run_scenario(run, solver, settings)
    wall_s, cycles = float(summary["wall_time_s"]), log.cycles
    compiled = int(summary["compiled_loop_cycles"])
    reference = f"FK+J {fk_jacobian_us:.3f} us (this configuration's reference)"
    rows.timed(
        group,
        label,
        wall_s / cycles * 1e6,
        float(np.percentile(log.step_time_s[:cycles] * 1e6, 95)),
        cycles,
        wall_s * 1e6 / (cycles * FK_J_PER_CYCLE * fk_jacobian_us),
        RUN_RATIO,
        f"engine={run.engine}; loop: {summary['loop']}; compiled_loop_cycles {compiled} of "
        f"{cycles}; loop wall {wall_s:.3f} s after a {warmup_s:g} s warm-up run (numba cache, "
        f"first calls); {run.duration_s / wall_s:.1f} simulated s per wall s; {reference}",
    )
    mask = compiled_cycles(log)
    if not step_label or not mask.any():
        return
    steps_ns = log.step_time_s[:cycles][mask] * 1e9
    python = int(np.sum(~mask))
    fallbacks = int(np.sum(log.fallback[:cycles][~mask]))
    rows.add(
        group,
        step_label,
        steps_ns,
        stats_us(steps_ns)[0] / fk_jacobian_us,
        STEP_RATIO,
        f"the {int(mask.sum())} compiled-loop cycles of the run above (the Python loop ran the "
        f"other {python}, {fallbacks} of them fallback periods); step_time_s = time-stamp "
        f"counter around Omega + the period, scaled by the call's perf_counter time; {reference}",
    )
