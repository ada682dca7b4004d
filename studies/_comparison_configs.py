"""The configurations ``studies/solver_comparison.py`` replays: solver × tier × mode, and its rows.

:class:`Config` is one configuration (plain values, picklable), :class:`ComparisonRow` its
statistics over the recorded QPs (the CSV columns of the study's docstring);
:func:`mode_settings` says how a solver runs ``cold``, ``hot`` or ``warm``, and
:func:`configurations` makes the grid.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rr_toolkit import runner
from rr_toolkit.qp.contract import BaseSolver
from rr_toolkit.qp.registry import solver_class

#: qpbenchmark's tolerance tiers (its low/mid/high_accuracy settings).
TIERS: dict[str, float] = {"low": 1e-3, "mid": 1e-6, "high": 1e-9}
#: The modes a solver can be run in by a control loop (module docstring, "Modes").
MODES = ("cold", "hot", "warm")
#: Settings that give ``hot`` (object reused, no starting point) where ``warm_start = False``
#: would not: OSQP's and ProxSuite's adapters set up a fresh object when it is off.
HOT_SETTINGS: dict[str, dict[str, Any]] = {
    "osqp": {"warm_start": True, "warm_starting": False},
    "proxsuite": {"warm_start": True, "initial_guess": "equality_constrained_initial_guess"},
}


#: Solvers without a ``hot`` mode: the RNN has no backend object, its state is its start.
NO_HOT = ("rnn",)
#: qpbenchmark's "default" tier validates at 1.0 (primal, dual and gap).
DEFAULT_TOLERANCE = 1.0
#: RNN converge use: step cap (full form, --quick) and the stride through the recorded QPs.
RNN_MAX_STEPS = 3000
RNN_MAX_STEPS_QUICK = 200


RNN_STRIDE = 1
RNN_STRIDE_QUICK = 1


@dataclass(frozen=True)
class Config:
    """One configuration of the sweep (picklable: plain values only).

    Attributes:
        solver: registry name; label: name in the tables; use: qp | converge | track.
        tier, tolerance: the tolerance tier and its value (default: 1.0, no setting changed).
        mode: ``cold`` (reset before every QP: a fresh backend object), ``hot`` (one object
            reused through each run, no starting point) or ``warm`` (reused and warm-started).
        solver_settings: solver settings as ``(key, value)`` pairs (no column: the rows'
            ``settings`` is the solver's own label of them).
        explicit_warm: pass the previous result to ``solve`` (solvers that do not carry
            state themselves; no column).
        periods_per_solve: control periods one call covers (track use: EVERY).
        data: folder with ``recorded_qps.npz`` and ``reference.npz`` (no column).
        stride: replay every stride-th recorded QP (RNN converge use), in order.
    """

    solver: str
    label: str
    use: str
    tier: str
    tolerance: float
    mode: str
    solver_settings: tuple[tuple[str, Any], ...] = dataclasses.field(metadata=runner.NOT_A_COLUMN)
    explicit_warm: bool = dataclasses.field(metadata=runner.NOT_A_COLUMN)
    periods_per_solve: int
    data: str = dataclasses.field(metadata=runner.NOT_A_COLUMN)
    stride: int = 1

    @property
    def key(self) -> str:
        """``LABEL|TIER|MODE``."""
        return f"{self.label}|{self.tier}|{self.mode}"


@dataclass(frozen=True, kw_only=True)
class ComparisonRow(Config, runner.RunRow):
    """One configuration and its statistics over the recorded QPs (columns: module docstring)."""

    settings: str
    problems: int
    infeasible_problems: int
    infeasible_reported: int
    optimal_rate: float
    success_rate: float
    success_rate_low: float
    success_rate_mid: float
    success_rate_high: float
    median_solve_time_us: float
    p95_solve_time_us: float
    shgeom_time_us: float
    median_dist_to_exact_rad_s: float
    max_dist_to_exact_rad_s: float
    max_equality_residual_m_s: float
    max_box_violation_rad_s: float
    max_primal_residual: float
    max_dual_residual: float | str
    max_duality_gap: float | str
    no_multiplier: int
    nonfinite_u: int
    median_iterations: float
    wall_time_s: float


def error_row(config: Config, key: str, message: str) -> ComparisonRow:
    """The row of a configuration that raised: its labels, the message, NaN statistics."""
    values = {
        "settings": ";".join(f"{k}={v}" for k, v in config.solver_settings),
        "problems": 0,
        "infeasible_problems": 0,
        "infeasible_reported": 0,
        "no_multiplier": 0,
        "nonfinite_u": 0,
    }
    return runner.empty_row(ComparisonRow, key, message, config, **values)


def _can_warm_start(solver: str) -> tuple[bool, bool]:
    """``(can warm-start, needs the previous result passed in)`` for a registry name."""
    cls = solver_class(solver)
    if "warm_start" in cls.defaults:
        return True, False
    backend = getattr(cls, "backend", None)
    if backend is not None and getattr(backend, "initvals", False):
        return True, True
    return False, False


def mode_settings(solver: str, mode: str) -> tuple[dict[str, Any], bool] | None:
    """``(settings, pass the previous result)`` that run ``solver`` in ``mode``, or ``None``.

    ``cold``: ``warm_start = False`` where the solver has that setting (the study resets it
    before every QP).  ``hot``: :data:`HOT_SETTINGS`, else ``warm_start = False``; none for a
    solver that carries nothing (its ``reset`` is the base class's no-op: reusing it is cold)
    or is in :data:`NO_HOT`.  ``warm``: ``warm_start = True``, or the previous result passed in
    for a qpsolvers backend that takes a primal guess; none for a solver with neither.
    """
    cls = solver_class(solver)
    has_setting = "warm_start" in cls.defaults
    off = {"warm_start": False} if has_setting else {}
    if mode == "cold":
        return off, False
    if mode == "hot":
        if cls.reset is BaseSolver.reset or solver in NO_HOT:
            return None
        return dict(HOT_SETTINGS.get(solver, off)), False
    can_warm, explicit = _can_warm_start(solver)
    if not can_warm:
        return None
    return ({"warm_start": True} if has_setting else {}), explicit


def _variants(
    solver: str,
    label: str,
    use: str,
    tier: str,
    tol: float,
    settings: dict[str, Any],
    data: Path,
    modes: tuple[str, ...] = MODES,
    periods: int = 1,
    stride: int = 1,
) -> list[Config]:
    """The configurations of one setting in every mode of ``modes`` that applies."""
    out = []
    for mode in modes:
        applies = mode_settings(solver, mode)
        if applies is None:
            continue
        values = {**settings, **applies[0]}
        out.append(
            Config(
                solver=solver,
                label=label,
                use=use,
                tier=tier,
                tolerance=tol,
                mode=mode,
                solver_settings=tuple(sorted(values.items())),
                explicit_warm=applies[1],
                periods_per_solve=periods,
                data=str(data),
                stride=stride,
            )
        )
    return out


def configurations(
    solvers: Sequence[str], data: Path, every: int, dt_s: float, epsilon_s: float, quick: bool
) -> list[Config]:
    """Every solver × tier × mode (see the module docstring)."""
    out: list[Config] = []
    cap = RNN_MAX_STEPS_QUICK if quick else RNN_MAX_STEPS
    stride = RNN_STRIDE_QUICK if quick else RNN_STRIDE
    for solver in solvers:
        if solver == "rnn":
            base = {"epsilon": epsilon_s}
            for tier, tol in TIERS.items():
                settings = {**base, "mode": "converge", "tol": tol, "max_steps": cap}
                out += _variants(
                    solver, "rnn[converge]", "converge", tier, tol, settings, data, stride=stride
                )
            track = {**base, "mode": "track", "horizon_s": every * dt_s}
            out += _variants(
                solver,
                "rnn[track]",
                "track",
                "default",
                DEFAULT_TOLERANCE,
                track,
                data,
                modes=("warm",),
                periods=every,
            )
        elif solver_class(solver).tolerance_settings(1e-6) is not None:
            for tier, tol in TIERS.items():
                settings = solver_class(solver).tolerance_settings(tol) or {}
                out += _variants(solver, solver, "qp", tier, tol, settings, data)
        else:
            out += _variants(solver, solver, "qp", "default", DEFAULT_TOLERANCE, {}, data)
    return out
