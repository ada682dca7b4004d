"""Solver comparison on the control loop's own QPs.

Question: which solver should my control loop use?  The QPs (2.10) a control loop actually
poses are recorded once along closed-loop runs, then replayed for every available solver in
every mode a control loop can run it in (cold, hot, warm), at qpbenchmark's tolerance tiers,
and every answer is checked with the QP's own self-checks (:class:`rr_toolkit.VelocityQP`).

**Recorded QPs.**  The chapter's three scenarios on the JACO2 (``regulation``, ``circle``,
``square``: SPEC §3, 20 s at 1 kHz) and one Panda run, :data:`PANDA_SCENARIO`
(``panda-circle``): a horizontal circle, centre [0.4, 0.0, 0.45] m, radius 0.1 m, 0.5 rad/s,
started from the Panda's default pose (x(0) ≈ [0.307, 0, 0.487] m, 0.2 m off the path), the
URDF speed limits (±2.175/±2.61 rad/s) and the angle limits in Ω with α = 5 1/s (2.10c), the
plant's 24 joint-placement translations perturbed with σ = 5 mm (seed ``--seed``) while the
controller starts from the nominal ones, k = 8, Γ = 0.5 I, 20 s; and the built-in
``panda-pose`` scenario (the chapter's circle scaled to the Panda with the tool orientation
held: m = 6, the 6×7 frame Jacobian, seeded 1 cm perturbation).  Each run is closed by the
``exact`` solver (the reference loop) and every ``EVERY``-th QP is kept (every 10th: one per
10 ms, 2000 per run, 10000 in all; ``--quick``: 0.6 s runs, every 20th, 150 QPs).  They are
written once per run to ``OUT/qps/recorded_qps.npz`` with their reference optima u*
(``exact``, KKT residual ≤ 1e-12) in ``OUT/qps/reference.npz``; workers load these files,
nothing is re-simulated per configuration (on a Dask cluster OUT must be on a file system the
workers see).  ``--resume`` reuses them if ``OUT/qps/recipe.json`` (seed, quick, every) matches
the run, and refuses otherwise.  A QP that ``exact`` certifies infeasible (b₀ out of reach
inside Ω, the start of each run) stays in the sequence (a warm-started solver meets it in the
loop too) but is left out of every accuracy and time statistic; ``infeasible_reported`` counts
how many of them the solver said were infeasible.

**Your robot.**  ``--robot NAME|FILE.urdf`` (with ``--frame``, ``--lock-joint``) and ``--task
position|pose`` record the chapter's three scenarios, relative to that robot, on it instead of
the JACO2 and Panda runs; the report's title names the robot and task, and
``qps/recipe.json`` records them (``--resume`` refuses QPs of another robot).

**Configurations** (one sweep run each; :func:`rr_toolkit.runner.sweep.run_sweep`, so ``--workers``,
``--scheduler`` and ``--resume`` work): every available solver × tier × mode.

* Tiers (qpbenchmark's): ``low`` 1e-3, ``mid`` 1e-6, ``high`` 1e-9, set through the solver's
  own tolerance settings as qpbenchmark's ``SolverSettings.set_eps_abs(tol)`` /
  ``set_eps_rel(0)`` name them (each adapter's ``tolerance_settings(tol)``: OSQP
  ``eps_abs``/``eps_rel``;
  ProxSuite and ``qpsolvers:proxqp`` ``eps_abs``/``eps_rel`` and ``eps_duality_gap_abs``/
  ``_rel``; Clarabel ``tol_feas``/``tol_gap_abs``/``tol_gap_rel``; DAQP ``primal_tol``/
  ``dual_tol``; HiGHS ``primal_``/``dual_feasibility_tolerance``; PIQP ``eps_abs``/``eps_rel``/
  ``eps_duality_gap_abs``/``_rel`` with ``check_duality_gap``; RNN in converge use ``tol``, its
  KKT-residual stopping rule).  A solver without a tolerance setting (``exact``, quadprog, the
  JMPI/DLS baselines, the RNN in track use, plugins) runs once at its defaults, tier
  ``default``, and is judged at every tier from that one run (``success_rate_low/mid/high``).
* Modes (:data:`MODES`, :func:`mode_settings`), named the same way everywhere:

  - ``cold`` — a fresh backend object per QP: ``reset()`` before every QP (the adapters drop
    their backend objects and carried results) and ``warm_start = False`` where the solver
    has that setting;
  - ``hot`` — one object reused through each run, no starting point: ``reset()`` only between
    runs, ``warm_start = False`` (DAQP, HiGHS, ``exact``: the object stays, nothing seeds
    it), or for OSQP and ProxSuite, whose adapters set up afresh when ``warm_start`` is off,
    :data:`HOT_SETTINGS` (OSQP's own ``warm_starting = False``; ProxSuite's
    ``initial_guess = equality_constrained_initial_guess``).  This is how the controller runs
    a solver without warm start (quadprog, PIQP, Clarabel): one instance, no ``reset()``;
  - ``warm`` — reused and warm-started where the backend can: state carried through each
    run (persistent solvers through their own ``warm_start`` setting, qpsolvers backends whose
    interface takes a primal guess through the previous result), ``reset()`` between runs.

  A mode that does not apply is not run: a solver that carries nothing between calls (its
  ``reset()`` is the base class's no-op: JMPI, DLS, the qpsolvers backends, which rebuild
  their backend inside every call) runs cold only, as reusing it changes nothing; the RNN
  has no backend object (its state is its starting point: cold or warm); a solver with
  nothing to seed runs no warm mode.
* The RNN (2.12a,b) twice: ``rnn[converge]``, integrated (its defaults: RK4, 1 ms steps,
  h/ε = 0.125) until its KKT residual is ≤ the tier, with a step cap ``max_steps`` = 3000
  steps = 3 s of network time = 375 ε (``--quick``: 200), on every recorded QP (``stride`` 1:
  with the compiled integration loop a capped solve costs ~1 ms, 0.1 s in NumPy); many solves
  hit the cap: the network's slow modes decay like exp(−σ²t/ε) along the small singular
  values σ of Ĵ; and
  ``rnn[track]``, the chapter's controller: warm only, state carried, each call integrating the
  ``EVERY`` control periods (``horizon_s = EVERY · dt``) that separate two recorded QPs with the
  recorded QP held over them — its ``dist`` columns are its lag ‖u − u*‖∞ behind the optimum
  and its time columns the cost per control period (call time / ``periods_per_solve``).

**Success** at a tolerance (qpbenchmark's rule): status ``optimal`` and qpbenchmark's primal
residual, dual residual and duality gap (as :class:`~rr_toolkit.VelocityQP` defines them, with
the solver's own box multipliers where it returns them) all ≤ the tolerance.  An answer with no
multiplier (``lam = None``: JMPI, DLS, a plugin without one) has no dual residual or gap: it
is judged by status ``optimal``, the primal residual and the distance ``‖u − u*‖∞`` to the
reference optimum, all ≤ the tolerance (u* is the optimum, so this is the stricter test), and
the row's dual columns read ``n/a`` when no answer had a multiplier.

**Columns** of ``OUT/solver_comparison.csv`` (one row per configuration, :class:`ComparisonRow`):

* ``run_key`` — ``LABEL|TIER|MODE``; ``status`` — ``ok`` or ``error`` (then ``message``);
* ``solver`` (registry name), ``label`` (``rnn[converge]``/``rnn[track]`` for the two RNN uses,
  the solver name otherwise), ``use`` (``qp``, ``converge``, ``track``), ``settings`` (every
  setting of the solver instance, ``key=value;...``), ``tier`` (low/mid/high/default),
  ``tolerance`` (the tier's, default 1.0 as qpbenchmark's default tier), ``mode`` (cold, hot,
  warm);
* ``problems`` — feasible QPs replayed; ``infeasible_problems``; ``infeasible_reported``;
  ``stride`` — every stride-th recorded QP was replayed (1 but for the RNN's converge use);
  ``periods_per_solve`` — control periods one call covers (``EVERY`` for track use, else 1);
* ``optimal_rate`` — fraction of the feasible QPs with status optimal;
* ``success_rate`` — at ``tolerance``; ``success_rate_low``/``_mid``/``_high`` — at 1e-3, 1e-6,
  1e-9, from this row's answers (fractions in [0, 1]);
* ``median_solve_time_us``, ``p95_solve_time_us`` [µs] — the solver call alone
  (``SolveResult.solve_time_s``; per control period for track use);
* ``shgeom_time_us`` [µs] — qpbenchmark's shifted geometric mean
  ``exp(mean(log(t + sh))) − sh`` with sh = 10 and a QP not solved (status not optimal) counted
  at the time limit, here one control period (1000 µs).  qpbenchmark applies sh = 10 to times in
  seconds; with µs-scale solves that makes every solver 10 s ± 1e-5 (ratio 1.000), so the
  same formula is applied to microseconds;
* ``median_dist_to_exact_rad_s``, ``max_dist_to_exact_rad_s`` [rad/s] — ‖u − u*‖∞;
* ``max_equality_residual_m_s`` [m/s] — ‖Ĵu − b₀‖∞; ``max_box_violation_rad_s`` [rad/s];
* ``max_primal_residual`` (max of the two above, mixed units as qpbenchmark), ``max_dual_residual``
  [rad/s] — ‖u + Ĵᵀλ + z‖∞, ``max_duality_gap`` [rad²/s²] — |uᵀu + b₀ᵀλ + lbᵀz⁻ + ubᵀz⁺|;
  maxima over the feasible QPs whose u is finite (``n/a``: no answer had a multiplier);
  ``no_multiplier`` counts the answers with ``lam = None``; ``nonfinite_u`` those whose u is
  not finite;
* ``median_iterations`` — the backend's iteration count (RNN: integration steps; 0 where the
  backend reports none);
* ``wall_time_s`` [s] — the whole configuration, metrics included.

Also written: ``OUT/solver_comparison.md`` (the answer and the ranking at 1e-6 first, then
per tier, each solver in its fastest mode with success rate 1 — the mode a control loop
would run it in, named in the ``mode`` column, with its cold time beside it — ranked by
``shgeom_time_us``; the RNN's track use; the settings) and
``OUT/solver_comparison.png`` (median solve time against max ‖u − u*‖∞, one point per
configuration of the modes a loop runs: hot and warm, cold only where it is the only one).

Run: ``python studies/solver_comparison.py --out results/solver_comparison --workers 2``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rr_toolkit import runner
from rr_toolkit.analysis.recording import RecordedQP, load_records, record_qps, save_records
from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.loop.scenarios import CHAPTER_SCENARIOS, Scenario, load_scenario
from rr_toolkit.qp.result import Status
from rr_toolkit.qp.solver import BaseSolver, available_solvers, get_solver, solver_class
from rr_toolkit.viz.report_tables import Column, quantity, readable, study_report, table
from rr_toolkit.viz.reporting import markdown_table, to_float, write_text_atomic

__all__ = [
    "HOT_SETTINGS",
    "MODES",
    "NOT_APPLICABLE",
    "ComparisonRow",
    "Config",
    "PANDA_SCENARIO",
    "POSE_SCENARIO",
    "TIERS",
    "configurations",
    "main",
    "mode_settings",
    "replay",
]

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
#: The dual columns of a row whose solver returned no multiplier on any feasible QP.
NOT_APPLICABLE = "n/a"
#: qpbenchmark's "default" tier validates at 1.0 (primal, dual and gap).
DEFAULT_TOLERANCE = 1.0
#: Time charged to a QP not solved, in the shifted geometric mean: one control period [µs].
TIME_LIMIT_US = 1000.0
#: Shift of the shifted geometric mean (qpbenchmark's), here in µs.
SHIFT = 10.0
#: Recording period in control cycles (full form, --quick).
EVERY = 10
EVERY_QUICK = 20
#: Run length of the recorded scenarios under --quick [s].
QUICK_DURATION_S = 0.6
#: RNN converge use: step cap (full form, --quick) and the stride through the recorded QPs.
RNN_MAX_STEPS = 3000
RNN_MAX_STEPS_QUICK = 200
RNN_STRIDE = 1
RNN_STRIDE_QUICK = 1
JACO2_SCENARIOS = CHAPTER_SCENARIOS
#: The built-in pose-tracking scenario (m = 6: position and orientation) recorded on the Panda.
POSE_SCENARIO = "panda-pose"

#: The Panda run (values in the module docstring); ``perturb_seed`` is set from ``--seed``.
PANDA_SCENARIO = Scenario(
    name="panda-circle",
    robot="panda",
    trajectory={
        "kind": "circle",
        "center": [0.4, 0.0, 0.45],
        "radius_m": 0.1,
        "omega_rad_s": 0.5,
        "tilt_rad": 0.0,
    },
    speed_limit_rad_s=None,
    alpha=5.0,
    perturb_sigma_m=0.005,
)


# ------------------------------------------------------------------------------------ rows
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


# ------------------------------------------------------------------------- configurations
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


# -------------------------------------------------------------------------------- replay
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


# ----------------------------------------------------------------------------- recording
def scenarios(
    seed: int, quick: bool, choice: runner.RobotChoice = runner.OWN_ROBOTS
) -> list[Scenario]:
    """The recorded runs: the chapter's three, :data:`PANDA_SCENARIO`, :data:`POSE_SCENARIO`.

    With a ``--robot``/``--task`` ``choice``: the chapter's three (relative to the robot) on
    that robot and task only, in place of the JACO2 and Panda runs.
    """
    runs = [load_scenario(name).with_overrides(**choice.overrides()) for name in JACO2_SCENARIOS]
    if choice.default:
        runs.append(dataclasses.replace(PANDA_SCENARIO, perturb_seed=seed))
        runs.append(load_scenario(POSE_SCENARIO).with_overrides(perturb_seed=seed))
    if quick:
        runs = [s.with_overrides(duration_s=QUICK_DURATION_S) for s in runs]
    return [s.with_overrides(seed=seed) for s in runs]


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


# ------------------------------------------------------------------------------- reports
@dataclass
class RankRow:
    """One line of a tier's ranking in the Markdown summary (the label's fastest mode)."""

    rank: int
    label: str
    mode: str
    run_at: str
    shgeom_time_us: float
    median_solve_time_us: float
    p95_solve_time_us: float
    max_dist_to_exact_rad_s: float
    median_iterations: float
    cold_shgeom_time_us: float
    modes_succeeding: str


def ranking(rows: Sequence[dict[str, str]], tier: str) -> tuple[list[RankRow], list[str]]:
    """Per label, its fastest mode succeeding on every feasible QP at ``tier``, ranked by time.

    Rows run at ``tier`` or at defaults are candidates.  A label is ranked by the fastest of
    its modes (by ``shgeom_time_us``) with success rate 1: the mode a control loop would run
    it in; the line also gives the cold time and every mode that succeeded.  Returns the
    ranking and one line per candidate row that did not succeed.
    """
    key = f"success_rate_{tier}"
    candidates = [r for r in rows if r["status"] == "ok" and r["tier"] in (tier, "default")]
    passed = [r for r in candidates if to_float(r[key]) >= 1.0]
    best: dict[str, dict[str, str]] = {}
    for r in sorted(passed, key=lambda r: to_float(r["shgeom_time_us"])):
        best.setdefault(r["label"], r)
    cold = {r["label"]: to_float(r["shgeom_time_us"]) for r in candidates if r["mode"] == "cold"}
    out = [
        RankRow(
            i + 1,
            r["label"],
            r["mode"],
            r["tier"],
            to_float(r["shgeom_time_us"]),
            to_float(r["median_solve_time_us"]),
            to_float(r["p95_solve_time_us"]),
            to_float(r["max_dist_to_exact_rad_s"]),
            to_float(r["median_iterations"]),
            cold.get(r["label"], math.nan),
            ",".join(p["mode"] for p in passed if p["label"] == r["label"]),
        )
        for i, r in enumerate(best.values())
    ]
    failed = [
        f"{r['label']} ({r['tier']}, {r['mode']}): {100 * to_float(r[key]):.1f} %"
        for r in candidates
        if not to_float(r[key]) >= 1.0
    ]
    return out, failed


#: The tier the answer and the main table rank at (a control loop's accuracy: 1e-6).
ANSWER_TIER = "mid"
#: The main table's columns (units chosen per column).
RANK_COLUMNS = (
    Column("mode", lambda r: r.mode),
    Column("time per QP, shifted geometric mean", lambda r: 1e-6 * r.shgeom_time_us, "s"),
    Column("median", lambda r: 1e-6 * r.median_solve_time_us, "s"),
    Column("95th percentile", lambda r: 1e-6 * r.p95_solve_time_us, "s"),
    Column("cold (a fresh object per QP)", lambda r: 1e-6 * r.cold_shgeom_time_us, "s"),
    Column("largest ‖u − u*‖∞", lambda r: r.max_dist_to_exact_rad_s, unit="rad/s"),
)


def answer(rows: Sequence[dict[str, str]]) -> list[str]:
    """What the comparison found: the fastest solver succeeding at each tier, the recommendation."""
    fastest = {tier: ranking(rows, tier)[0] for tier in TIERS}
    tolerance = readable(TIERS[ANSWER_TIER], 1)
    lines: list[str] = []
    ranked = fastest[ANSWER_TIER]
    if ranked:
        best = ranked[0]
        text = (
            f"**Recommendation: {best.label} ({best.mode} mode)** for a control loop that needs "
            f"{tolerance}: it solves every feasible recorded QP to that tolerance in "
            f"{quantity(1e-6 * best.shgeom_time_us, 's')} (shifted geometric mean; "
            f"{quantity(1e-6 * best.median_solve_time_us, 's')} median), "
            f"{len(ranked)} solvers succeed there"
        )
        if len(ranked) > 1:
            second = ranked[1]
            text += (
                f"; next: {second.label} ({second.mode}, "
                f"{quantity(1e-6 * second.shgeom_time_us, 's')})"
            )
        lines.append(text + ".")
    else:
        lines.append(f"**No solver succeeded on every feasible QP at {tolerance}.**")
    others = [
        f"at {readable(tol, 1)}, {top[0].label} ({quantity(1e-6 * top[0].shgeom_time_us, 's')})"
        if top
        else f"at {readable(tol, 1)}, none succeeds"
        for (tier, tol), top in zip(TIERS.items(), fastest.values(), strict=True)
        if tier != ANSWER_TIER
    ]
    lines += ["", "Fastest at the other tiers: " + "; ".join(others) + "."]
    lines += [
        "",
        "The table ranks every solver that succeeds at "
        f"{tolerance}, each in its fastest mode (`hot` = one backend object reused, "
        "`warm` = reused and warm-started, `cold` = a fresh object per QP).",
    ]
    return lines


def write_summary(
    path: Path, rows: Sequence[dict[str, str]], header: Sequence[str], robot: str | None = None
) -> Path:
    """The Markdown summary: the answer and the ranking at 1e-6, then the details.

    Details: per-tier rankings, the RNN's track use, failed configurations, settings.
    ``robot``: the robot and task ``--robot`` chose, named in the title (``None``: the
    study's own, the JACO2 and the Panda).
    """
    ranked, _ = ranking(rows, ANSWER_TIER)
    first = Column("rank: solver", lambda r: f"{r.rank}. {r.label}")
    main = table(ranked, RANK_COLUMNS, first) if ranked else ""
    lines = [*header, ""]
    for tier, tol in TIERS.items():
        ranked, failed = ranking(rows, tier)
        lines += [
            f"### Tier {tier} ({tol:g}): success rate 1, ranked by shifted geometric mean time",
            "",
            "Each solver in its fastest mode that succeeds (`mode`: `hot` = one backend object "
            "reused, no starting point; `warm` = reused and warm-started; `cold` = a fresh "
            "object per QP); `cold_shgeom_time_us` is its cold time for comparison.",
            "",
            markdown_table(ranked, [f.name for f in dataclasses.fields(RankRow)])
            if ranked
            else "No solver succeeded on every feasible QP.",
            "",
        ]
        if failed:
            lines += ["Success rate below 1 at this tier: " + "; ".join(failed) + ".", ""]
    track = [r for r in rows if r["use"] == "track" and r["status"] == "ok"]
    if track:
        r = track[0]
        lines += [
            "### The RNN in track use (the chapter's controller)",
            "",
            f"Per control period: median {to_float(r['median_solve_time_us']):.1f} µs, p95 "
            f"{to_float(r['p95_solve_time_us']):.1f} µs; lag behind u*: median "
            f"{to_float(r['median_dist_to_exact_rad_s']):.2e} rad/s, max "
            f"{to_float(r['max_dist_to_exact_rad_s']):.2e} rad/s (state carried through each "
            f"run, {r['periods_per_solve']} periods integrated per recorded QP).",
            "",
        ]
    errors = [r for r in rows if r["status"] == "error"]
    if errors:
        lines += ["### Failed configurations", ""]
        lines += [f"- {r['run_key']}: {r['message']}" for r in errors]
        lines.append("")
    lines += ["### Settings", "", "| run_key | settings |", "|---|---|"]
    lines += [f"| {r['run_key']} | {r['settings']} |" for r in rows]
    figure = path.with_suffix(".png").name if any(r["status"] == "ok" for r in rows) else None
    title = "Which solver should my control loop use?"
    if robot is not None:
        title += f" On {robot}"
    page = study_report(title, answer(rows), main, lines, figure)
    return write_text_atomic(path, "\n".join(page) + "\n")


def write_figure(path: Path, rows: Sequence[dict[str, str]]) -> Path | None:
    """Solve time against accuracy and success rate, one colour and marker per solver.

    :func:`rr_toolkit.viz.plotting.plot_solver_comparison` of the modes a control loop runs
    (``hot`` unfilled, ``warm`` filled; ``cold`` only for a solver with no other mode);
    ``None`` when no configuration ran.
    """
    from rr_toolkit.viz.plotting import plot_solver_comparison

    if not any(r["status"] == "ok" for r in rows):
        return None
    looped = {r["label"] for r in rows if r["status"] == "ok" and r["mode"] != "cold"}
    shown = [
        {**r, "warm_start": str(r["mode"] == "warm")}
        for r in rows
        if r["mode"] != "cold" or r["label"] not in looped
    ]
    plot_solver_comparison(shown, path)
    return path


# ---------------------------------------------------------------------------------- main
def iter_solvers(requested: Sequence[str] | None) -> Iterator[str]:
    """The requested solvers (each checked: unknown or not installed fails), or every one."""
    if not requested:
        yield from available_solvers()
        return
    for name in dict.fromkeys(requested):
        get_solver(name)  # unknown or not installed: fails here, before anything runs
        yield name


def build_parser() -> runner.StudyParser:
    """The study's command line."""
    parser = runner.StudyParser(
        prog="solver_comparison",
        description="Record the control loop's QPs (chapter scenarios on the JACO2 and a Panda "
        "run), replay them for every solver in every mode (cold, hot, warm) at qpbenchmark's "
        "tolerance tiers, and rank the solvers. Writes OUT/solver_comparison.{csv,md,png} and "
        "OUT/qps/.",
    )
    runner.add_study_arguments(parser, "results/solver_comparison")
    runner.add_robot_arguments(parser)
    parser.add_argument(
        "--solvers", nargs="+", help="solver names to compare (default: every available)"
    )
    return parser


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


def _summary_header(folder: Path, every: int, configs: int, args: Any, start: float) -> list[str]:
    records = load_records(folder / "qps" / "recorded_qps.npz")
    counts: dict[str, int] = {}
    for r in records:
        counts[r.scenario] = counts.get(r.scenario, 0) + 1
    return [
        f"{len(records)} QPs recorded every {every} control periods along "
        + ", ".join(f"{name} ({k})" for name, k in counts.items())
        + f"{' (--quick)' if args.quick else ''}; {configs} configurations; "
        f"wall time {time.perf_counter() - start:.1f} s with {args.workers} worker(s). Columns: "
        "see the module docstring of studies/solver_comparison.py.",
    ]


def _run(args: Any) -> int:
    start = time.perf_counter()
    choice = runner.robot_choice(args)
    with runner.usage_checks():
        solvers = list(iter_solvers(args.solvers))
    folder = Path(args.out)
    runs = scenarios(args.seed, args.quick, choice)
    every = EVERY_QUICK if args.quick else EVERY
    recipe: dict[str, Any] = {"seed": args.seed, "quick": args.quick, "every": every}
    if not choice.default:  # the study's own robots: the recipe of older runs, unchanged
        recipe["robot"] = choice.key
    robot = None if choice.default else choice.label(runs[0].task)
    data = folder / "qps"
    configs = configurations(solvers, data, every, runs[0].dt_s, runs[0].epsilon_s, args.quick)
    sweep = runner.Sweep(replay, configs, lambda c: c.key, ComparisonRow, error_row)

    def report(results: Path, rows: list[dict[str, str]]) -> Path:
        header = _summary_header(folder, every, len(configs), args, start)
        return write_summary(results.with_suffix(".md"), rows, header, robot)

    return runner.run_study(
        sweep,
        args,
        report,
        lambda results, rows: write_figure(results.with_suffix(".png"), rows),
        prepare=lambda out: prepare_qps(out, runs, recipe, args.resume),
    )


#: ``main(argv=None) -> int``: run the study (``--help`` lists its flags and exit status).
main = runner.study_entry(build_parser, _run)

if __name__ == "__main__":
    raise SystemExit(runner.run_as_script(__file__))
