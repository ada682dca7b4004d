"""The recorded QPs of ``studies/solver_comparison.py``: record them, load them, replay them.

:func:`record` keeps the QPs of the runs and their exact optima u*; :func:`prepare_qps` does so
once per results folder (``--resume`` reuses them when their recipe matches); :func:`replay`
solves every recorded QP with one configuration and checks each answer against u* and the QP's
own residuals (:class:`Answers`), the sweep's function.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rr_toolkit.studies._comparison_configs import TIERS, ComparisonRow, Config

from rr_toolkit import runner
from rr_toolkit.analysis.recording import RecordedQP, load_records, record_qps, save_records
from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.loop.scenarios import Scenario
from rr_toolkit.qp.registry import get_solver
from rr_toolkit.qp.result import Status
from rr_toolkit.viz.reporting import write_text_atomic

#: The dual columns of a row whose solver returned no multiplier on any feasible QP.
NOT_APPLICABLE = "n/a"
#: Time charged to a QP not solved, in the shifted geometric mean: one control period [µs].
TIME_LIMIT_US = 1000.0
#: Shift of the shifted geometric mean (qpbenchmark's), here in µs.
SHIFT = 10.0
_LOADED: dict[str, tuple[list[RecordedQP], list[np.ndarray | None]]] = {}


def _load(data: str) -> tuple[list[RecordedQP], list[np.ndarray | None]]:
    """The recorded QPs and their u* (``None`` = infeasible), loaded once per process."""
    if data not in _LOADED:
        folder = Path(data)
        records = load_records(folder / "recorded_qps.npz")
        with np.load(folder / "reference.npz", allow_pickle=False) as ref:
            u_star, feasible = ref["u_star"], ref["feasible"]
        if len(records) != len(feasible):
            raise InvalidInputError(
                f"{folder}: {len(records)} recorded QPs but {len(feasible)} reference optima"
            )
        stars = [u_star[i, : r.qp.n].copy() if feasible[i] else None for i, r in enumerate(records)]
        _LOADED.clear()
        _LOADED[data] = (records, stars)
    return _LOADED[data]


def shgeom(values: np.ndarray, shift: float = SHIFT) -> float:
    """The shifted geometric mean of qpbenchmark ``exp(mean(log(v + sh))) − sh`` (v ≥ 0)."""
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return math.nan
    return float(np.exp(np.mean(np.log(values + shift))) - shift)


def _success(found: np.ndarray, judged: np.ndarray, tol: float) -> float:
    """Fraction with ``found`` and every judged quantity ≤ tol (NaN fails)."""
    if found.size == 0:
        return math.nan
    ok = found & np.all(np.nan_to_num(judged, nan=np.inf) <= tol, axis=1)
    return float(np.mean(ok))


def _nanmax(values: list[float]) -> float:
    finite = [v for v in values if not math.isnan(v)]
    return max(finite) if finite else math.nan


@dataclass
class Answers:
    """What one configuration's solver returned on the recorded QPs (feasible ones only)."""

    found: list[bool] = dataclasses.field(default_factory=list)
    times_us: list[float] = dataclasses.field(default_factory=list)
    iterations: list[float] = dataclasses.field(default_factory=list)
    dist: list[float] = dataclasses.field(default_factory=list)
    eq: list[float] = dataclasses.field(default_factory=list)
    box: list[float] = dataclasses.field(default_factory=list)
    residuals: list[tuple[float, float, float]] = dataclasses.field(default_factory=list)
    judged: list[tuple[float, float, float]] = dataclasses.field(default_factory=list)
    infeasible: int = 0
    reported: int = 0
    nonfinite: int = 0
    no_multiplier: int = 0

    def add(self, config: Config, qp: Any, result: Any, star: np.ndarray | None) -> None:
        """Check one answer against u* and the QP's own residuals (module docstring).

        ``judged`` holds what success is decided on: (primal, dual, gap), or with no
        multiplier (primal, ‖u − u*‖∞, ‖u − u*‖∞).
        """
        if star is None:
            self.infeasible += 1
            self.reported += result.status is Status.INFEASIBLE
            return
        self.found.append(result.status is Status.OPTIMAL)
        self.times_us.append(result.solve_time_us / config.periods_per_solve)
        self.iterations.append(float(result.iterations))
        u = result.u
        self.no_multiplier += result.lam is None
        if not np.all(np.isfinite(u)):
            self.nonfinite += 1
            self.residuals.append((math.nan, math.nan, math.nan))
            self.judged.append((math.nan, math.nan, math.nan))
            return
        dist = float(np.max(np.abs(u - star)))
        self.dist.append(dist)
        self.eq.append(qp.equality_residual(u))
        self.box.append(qp.box_violation(u))
        primal = qp.primal_residual(u)
        if result.lam is None:  # no multiplier: judged by the primal residual and u*
            self.residuals.append((primal, math.nan, math.nan))
            self.judged.append((primal, dist, dist))
            return
        if np.all(np.isfinite(result.lam)):
            dual = qp.dual_residual(u, result.lam, result.z_box)
            gap = qp.duality_gap(u, result.lam, result.z_box)
        else:
            dual = gap = math.nan
        self.residuals.append((primal, dual, gap))
        self.judged.append((primal, dual, gap))


def _solve_all(config: Config, solver: Any) -> Answers:
    """Every ``stride``-th recorded QP through ``solver`` in the configuration's mode.

    ``cold``: ``reset()`` before every QP (the adapters drop their backend objects);
    ``hot`` and ``warm``: ``reset()`` only between runs; ``warm`` with ``explicit_warm`` also
    passes the previous result.
    """
    records, stars = _load(config.data)
    answers = Answers()
    previous = None
    sequence = None
    for record, star in list(zip(records, stars, strict=True))[:: config.stride]:
        if config.mode == "cold" or (record.scenario, record.robot) != sequence:
            solver.reset()
            previous = None
        sequence = (record.scenario, record.robot)
        result = solver.solve(record.qp, previous if config.explicit_warm else None)
        previous = result
        answers.add(config, record.qp, result, star)
    return answers


def _median(values: list[float]) -> float:
    return float(np.median(values)) if values else math.nan


def replay(config: Config) -> ComparisonRow:
    """Solve every recorded QP with one configuration and summarise (the sweep's function)."""
    wall = time.perf_counter()
    solver = get_solver(config.solver, **dict(config.solver_settings))
    answers = _solve_all(config, solver)
    found = np.array(answers.found, dtype=bool)
    res = np.array(answers.residuals, dtype=float).reshape(-1, 3)
    judged = np.array(answers.judged, dtype=float).reshape(-1, 3)
    times = np.array(answers.times_us, dtype=float)
    dual_na = answers.no_multiplier == len(found) and len(found) > 0
    return runner.config_row(
        ComparisonRow,
        config,
        status="ok",
        settings=solver.settings_label(),
        problems=len(found),
        infeasible_problems=answers.infeasible,
        infeasible_reported=answers.reported,
        optimal_rate=float(np.mean(found)) if found.size else math.nan,
        success_rate=_success(found, judged, config.tolerance),
        success_rate_low=_success(found, judged, TIERS["low"]),
        success_rate_mid=_success(found, judged, TIERS["mid"]),
        success_rate_high=_success(found, judged, TIERS["high"]),
        median_solve_time_us=_median(answers.times_us),
        p95_solve_time_us=float(np.percentile(times, 95)) if times.size else math.nan,
        shgeom_time_us=shgeom(np.where(found, times, TIME_LIMIT_US)),
        median_dist_to_exact_rad_s=_median(answers.dist),
        max_dist_to_exact_rad_s=_nanmax(answers.dist),
        max_equality_residual_m_s=_nanmax(answers.eq),
        max_box_violation_rad_s=_nanmax(answers.box),
        max_primal_residual=_nanmax(res[:, 0].tolist()),
        max_dual_residual=NOT_APPLICABLE if dual_na else _nanmax(res[:, 1].tolist()),
        max_duality_gap=NOT_APPLICABLE if dual_na else _nanmax(res[:, 2].tolist()),
        no_multiplier=answers.no_multiplier,
        nonfinite_u=answers.nonfinite,
        median_iterations=_median(answers.iterations),
        wall_time_s=time.perf_counter() - wall,
    )


def record(folder: Path, runs: Sequence[Scenario], every: int) -> int:
    """Record the QPs of ``runs`` and their exact optima into ``folder``; returns the count."""
    records: list[RecordedQP] = []
    for scenario in runs:
        records += record_qps(scenario, every=every, solver="exact")
    exact = get_solver("exact", warm_start=False)
    n_max = max(r.qp.n for r in records)
    u_star = np.full((len(records), n_max), np.nan)
    feasible = np.zeros(len(records), dtype=bool)
    for i, r in enumerate(records):
        result = exact.solve(r.qp)
        if result.status is Status.OPTIMAL:
            u_star[i, : r.qp.n] = result.u
            feasible[i] = True
        elif result.status is not Status.INFEASIBLE:
            raise InvalidInputError(
                f"exact returned {result.status} on {r.name}: no reference optimum"
            )
    folder.mkdir(parents=True, exist_ok=True)
    save_records(folder / "recorded_qps.npz", records)
    np.savez_compressed(folder / "reference.npz", u_star=u_star, feasible=feasible)
    return len(records)


def prepare_qps(
    folder: Path, runs: Sequence[Scenario], recipe: dict[str, Any], resume: bool
) -> None:
    """Record the QPs into ``folder/qps`` (``resume``: reuse them if their recipe matches)."""
    data = folder / "qps"
    recipe_path = data / "recipe.json"
    if resume and (data / "reference.npz").exists():
        found = json.loads(recipe_path.read_text()) if recipe_path.exists() else None
        if found != recipe:
            raise runner.UsageError(
                f"cannot resume: {data} holds QPs recorded with {found}, this run asks for "
                f"{recipe}; rerun without --resume or use another --out"
            )
    else:
        record(data, runs, int(recipe["every"]))
        write_text_atomic(recipe_path, json.dumps(recipe))
    _LOADED.pop(str(data), None)
