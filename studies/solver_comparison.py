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
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from rr_toolkit.studies._comparison_configs import (
    HOT_SETTINGS,
    MODES,
    TIERS,
    ComparisonRow,
    Config,
    configurations,
    error_row,
    mode_settings,
)
from rr_toolkit.studies._comparison_replay import NOT_APPLICABLE, prepare_qps, replay
from rr_toolkit.studies._comparison_report import write_figure, write_summary

from rr_toolkit import runner
from rr_toolkit.analysis.recording import load_records
from rr_toolkit.loop.scenarios import CHAPTER_SCENARIOS, Scenario, load_scenario
from rr_toolkit.qp.registry import available_solvers, get_solver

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

#: Recording period in control cycles (full form, --quick).
EVERY = 10
EVERY_QUICK = 20
#: Run length of the recorded scenarios under --quick [s].
QUICK_DURATION_S = 0.6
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
    sweep = runner.Sweep(
        replay, configs, lambda c: c.key, ComparisonRow, error_row, name="solver_comparison"
    )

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
