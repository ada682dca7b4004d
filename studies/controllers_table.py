"""The chapter's Table 2.2 as measurements: which controller needs what, and what it delivers.

Question: the chapter's Table 2.2 compares tracking controllers by *properties* — needs the
exact kinematic model?  computes a pseudo-inverse?  keeps the command bounded (in Ω)?  does
regulation converge?  does it track?  must it start on the path?  This study measures each of
those on the same closed loop, for JMPI, DLS, the chapter's RNN (ε = 0.008 s, RK4, one 1 ms step
per period) and QP solvers of (2.10) (``exact``, OSQP, ProxSuite, DAQP), each with and without
the adaptation (2.9), on regulation and on tracking (circle, square), started on and off the
path.

Set-up: the chapter's (Sect. 2.4.1: k = 8, Γ = 0.5 I, Ω = [−2, 2]⁶ rad/s, dt = 1 ms, 20 s, one
fallback policy — the scenario default, ``least_squares`` — for every discrete solver), plant =
the true JACO2.

* **Off-path start** (``start = off``): the chapter's θ(0) = [0.5, 0, 1.5, 0, 0, 0] rad
  (‖e(0)‖ ≈ 0.27–0.42 m).
* **On-path start** (``start = on``): θ(0) with x(θ(0)) = x_d(0) for the TRUE model, computed
  by damped Gauss–Newton from the chapter's θ(0): θ ← θ + Jᵀ(JJᵀ + μ²I)⁻¹(x_d(0) − x(θ)),
  μ = 1e-3 m/rad, each step scaled down to at most 0.05 rad per joint, until
  ‖x_d(0) − x(θ)‖ < 1e-12 m (at most 200 steps; the steps are minimum-norm and short, so θ(0)
  stays near the chapter's).  ``theta0_rad`` gives it.

Each configuration (controller × adapt × task × start) runs twice: with â(0) = a⁰ (the
chapter's nominal lengths) and with â(0) = a (the true lengths).

* **needs exact model?** — measured: ``no`` if it converges with â(0) = a⁰; ``yes`` if it
  converges only with the true a; ``fails with both`` if it converges with neither.
  "Converges": ‖e‖ stays below ``threshold_m`` from some time on — 1 mm for regulation and the
  circle, 10 mm for the square (whose corners make ẋ_d jump by design: the chapter's own corner
  peaks are ≈ 4 mm).
* **pseudo-inverse?** — a *property of the method*, not a measurement: a constant per
  controller (``PSEUDO_INVERSE``): JMPI computes Ĵ⁺b₀, DLS the damped Ĵᵀ(ĴĴᵀ + μ²I)⁻¹b₀; the
  RNN only multiplies by Ĵ and Ĵᵀ and projects onto Ω; the QP solvers solve (2.10) with Ω
  (linear solves on KKT / active-set systems, no Ĵ⁺ formed).
* **respects Ω** — measured: the largest distance of the applied u outside Ω over both runs
  (``max_box_violation_rad_s``); ``respects_omega`` when it is ≤ 1e-9 rad/s.
* **regulation converges** — measured convergence time (``convergence_time_*_s``).
* **tracking error** — measured RMS of ‖e‖ over the last half (``error_rms_last_half_*_m``).

Columns (``_s`` seconds, ``_m`` metres, ``_rad_s`` rad/s, ``_us`` microseconds; the suffix
``_nominal`` is the run with â(0) = a⁰, ``_true`` with â(0) = a):

* ``run_key``, ``status`` (``ok`` / ``diverged`` / ``error``), ``message``.
* ``controller``, ``adapt``, ``task``, ``start``, ``duration_s``, ``threshold_m``,
  ``theta0_rad`` (θ(0), ';'-separated), ``e0_m`` (‖e(0)‖).
* ``pseudo_inverse`` (bool, constant per controller), ``method`` (what it computes).
* ``needs_exact_model``, ``respects_omega``, ``max_box_violation_rad_s`` (both runs).
* per run: ``converges_*``, ``convergence_time_*_s``, ``error_rms_last_half_*_m``,
  ``error_max_last_half_*_m``, ``final_error_*_m``, ``fallback_count_*`` (cycles the fallback
  replaced an unsolved QP), ``max_abs_u_*_rad_s``, ``median_solve_time_*_us``.
* ``wall_time_s`` (both runs).

Written into ``--out``: ``controllers_table.csv`` (the rows), ``controllers_table.md`` (the
table in the chapter's layout: one line per
controller × adaptation) and ``controllers_table.png`` (tracking error and convergence time per
controller).

Run: ``python studies/controllers_table.py --workers 2 --out results/controllers_table``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from rr_toolkit import runner
from rr_toolkit.core.errors import RRToolkitError
from rr_toolkit.loop.scenarios import CHAPTER_SCENARIOS, Scenario, load_scenario, run_scenario
from rr_toolkit.model.robot import Robot
from rr_toolkit.viz.figure_style import pyplot
from rr_toolkit.viz.reporting import markdown_table, save_figure, to_float, write_markdown

CONTROLLERS = ("jmpi", "dls", "rnn", "exact", "osqp", "proxsuite", "qpsolvers:daqp")
QUICK_CONTROLLERS = ("jmpi", "rnn", "exact")
TASKS = CHAPTER_SCENARIOS
QUICK_TASKS = ("regulation", "circle")
STARTS = ("off", "on")
DURATION_S = 20.0
QUICK_DURATION_S = 1.5
#: Convergence threshold per task [m] (see the module docstring).
THRESHOLD_M = {"regulation": 1e-3, "circle": 1e-3, "square": 1e-2}
#: u counts as inside Ω when no component exceeds a bound by more than this [rad/s].
BOX_TOL_RAD_S = 1e-9
#: Damped Gauss–Newton for the on-path start: damping [m/rad], tolerance [m], step cap.
GN_DAMPING = 1e-3
GN_TOL_M = 1e-12
GN_MAX_STEPS = 200
#: Largest joint change per Gauss–Newton step [rad] (keeps θ(0) near the chapter's).
GN_MAX_STEP_RAD = 0.05

#: "pseudo-inverse?" of Table 2.2 — a property of the method: (computes one?, what it computes).
PSEUDO_INVERSE: dict[str, tuple[bool, str]] = {
    "jmpi": (True, "Ĵ⁺b₀, then clipped to Ω"),
    "dls": (True, "damped Ĵᵀ(ĴĴᵀ + μ²I)⁻¹b₀, then clipped to Ω"),
    "rnn": (False, "integrates (2.12a,b): products with Ĵ, Ĵᵀ and a projection onto Ω"),
}
_QP_METHOD = (False, "solves the QP (2.10) with Ω: KKT / active-set linear solves, no Ĵ⁺")


#: The per-run measurements: (name, unit suffix) -> Row field ``{name}_{nominal|true}{unit}``.
PER_RUN_COLUMNS = (
    ("converges", ""),
    ("convergence_time", "_s"),
    ("error_rms_last_half", "_m"),
    ("error_max_last_half", "_m"),
    ("final_error", "_m"),
    ("fallback_count", ""),
    ("max_abs_u", "_rad_s"),
    ("median_solve_time", "_us"),
)


def method_of(controller: str) -> tuple[bool, str]:
    """(pseudo-inverse?, what the controller computes) — a constant per controller."""
    return PSEUDO_INVERSE.get(controller, _QP_METHOD)


@dataclass(frozen=True)
class Config:
    """One table cell group: a controller × adaptation × task × start (two runs)."""

    controller: str
    adapt: bool
    task: str
    start: str
    duration_s: float
    seed: int = dataclasses.field(default=0, metadata=runner.NOT_A_COLUMN)
    #: The robot and task (m) of ``--robot``/``--task`` (no column; in the key when given).
    choice: runner.RobotChoice = dataclasses.field(
        default=runner.OWN_ROBOTS, metadata=runner.NOT_A_COLUMN
    )

    def scenario(self) -> Scenario:
        """The built-in scenario ``task`` with this run's settings, robot and task."""
        return load_scenario(self.task).with_overrides(
            **self.choice.overrides(), adapt=self.adapt, duration_s=self.duration_s, seed=self.seed
        )


@dataclass(frozen=True, kw_only=True)
class Row(Config, runner.RunRow):
    """Both runs of one configuration (see the module docstring for every column)."""

    threshold_m: float
    theta0_rad: str
    e0_m: float
    pseudo_inverse: bool
    method: str
    needs_exact_model: str
    respects_omega: bool
    max_box_violation_rad_s: float
    converges_nominal: bool
    convergence_time_nominal_s: float
    error_rms_last_half_nominal_m: float
    error_max_last_half_nominal_m: float
    final_error_nominal_m: float
    fallback_count_nominal: int
    max_abs_u_nominal_rad_s: float
    median_solve_time_nominal_us: float
    converges_true: bool
    convergence_time_true_s: float
    error_rms_last_half_true_m: float
    error_max_last_half_true_m: float
    final_error_true_m: float
    fallback_count_true: int
    max_abs_u_true_rad_s: float
    median_solve_time_true_us: float
    wall_time_s: float


def run_key(config: Config) -> str:
    """Unique key of a configuration (the CSV's first column)."""
    adapt = "adapt" if config.adapt else "fixed"
    key = f"{config.controller}/{adapt}/{config.task}/{config.start}/T={config.duration_s:g}"
    return key if config.choice.default else f"{key}/{config.choice.key}"


def configurations(
    controllers: Sequence[str],
    tasks: Sequence[str],
    starts: Sequence[str],
    duration_s: float,
    adapts: Sequence[bool] = (True, False),
    seed: int = 0,
    choice: runner.RobotChoice = runner.OWN_ROBOTS,
) -> list[Config]:
    """Controller × adaptation × task × start (on ``choice``'s robot when given)."""
    return [
        Config(c, a, t, s, duration_s, seed, choice)
        for c in controllers
        for a in adapts
        for t in tasks
        for s in starts
    ]


def on_path_theta0(robot: Robot, theta: np.ndarray, x_target: np.ndarray) -> np.ndarray:
    """θ with x(θ) = x_target for the TRUE model: damped Gauss–Newton from ``theta``."""
    theta = np.asarray(theta, dtype=float).copy()
    for _ in range(GN_MAX_STEPS):
        residual = x_target - robot.position(theta)
        if np.linalg.norm(residual) < GN_TOL_M:
            return theta
        J = robot.jacobian(theta)
        step = J.T @ np.linalg.solve(J @ J.T + GN_DAMPING**2 * np.eye(robot.m), residual)
        theta += step * min(1.0, GN_MAX_STEP_RAD / float(np.abs(step).max()))
    raise RRToolkitError(
        f"on-path start: damped Gauss–Newton left ‖x_d(0) − x(θ)‖ = "
        f"{np.linalg.norm(x_target - robot.position(theta)):.2e} m after {GN_MAX_STEPS} steps"
    )


def _measure(scenario: Scenario, controller: str, threshold_m: float) -> dict[str, Any]:
    log, summary = run_scenario(scenario, controller)
    conv = log.convergence_time_s(threshold_m) if log.cycles else None
    norm = log.error_norm()
    return {
        "converges": conv is not None and not summary["diverged"],
        "convergence_time_s": to_float(conv),
        "error_rms_last_half_m": to_float(summary["error_rms_last_half_m"]),
        "error_max_last_half_m": to_float(summary["error_max_last_half_m"]),
        "final_error_m": float(norm[-1]) if norm.size else math.nan,
        "fallback_count": int(summary["fallback_count"]),
        "max_abs_u_rad_s": to_float(summary["max_abs_u_rad_s"]),
        "median_solve_time_us": to_float(summary["median_solve_time_us"]),
        "max_box_violation_rad_s": to_float(summary["max_box_violation_rad_s"]),
        "diverged": bool(summary["diverged"]),
        "e0_m": float(norm[0]) if norm.size else math.nan,
    }


def run_one(config: Config) -> Row:
    """Both runs of one configuration (module-level: picklable for worker processes)."""
    start = time.perf_counter()
    base = config.scenario()
    robot = base.build_robot()
    theta0 = robot.default_theta if base.theta0_rad is None else np.asarray(base.theta0_rad)
    if config.start == "on":
        x_d0, _ = base.build_trajectory()(0.0)
        theta0 = on_path_theta0(robot, theta0, x_d0)
    base = base.with_overrides(theta0_rad=[float(v) for v in theta0])
    threshold = THRESHOLD_M[config.task]
    nominal = _measure(base.with_overrides(a_hat0="nominal"), config.controller, threshold)
    true = _measure(base.with_overrides(a_hat0="true"), config.controller, threshold)
    if nominal["converges"]:
        needs = "no"
    elif true["converges"]:
        needs = "yes"
    else:
        needs = "fails with both"
    violation = max(nominal["max_box_violation_rad_s"], true["max_box_violation_rad_s"])
    pinv, method = method_of(config.controller)
    per_run = {
        f"{name}_{tag}{unit}": run[name + unit]
        for tag, run in (("nominal", nominal), ("true", true))
        for name, unit in PER_RUN_COLUMNS
    }
    return runner.config_row(
        Row,
        config,
        status="diverged" if nominal["diverged"] or true["diverged"] else "ok",
        threshold_m=threshold,
        theta0_rad=";".join(f"{v:.6f}" for v in theta0),
        e0_m=nominal["e0_m"],
        pseudo_inverse=pinv,
        method=method,
        needs_exact_model=needs,
        respects_omega=bool(violation <= BOX_TOL_RAD_S),
        max_box_violation_rad_s=violation,
        wall_time_s=time.perf_counter() - start,
        **per_run,
    )


def error_row(config: Config, key: str, message: str) -> Row:
    """The row of a configuration that raised: status ``error``, the message, rest empty."""
    pinv, method = method_of(config.controller)
    values = {
        "threshold_m": THRESHOLD_M.get(config.task, math.nan),
        "theta0_rad": "",
        "pseudo_inverse": pinv,
        "method": method,
        "needs_exact_model": "",
        "respects_omega": False,
        "converges_nominal": False,
        "converges_true": False,
        "fallback_count_nominal": 0,
        "fallback_count_true": 0,
    }
    return runner.empty_row(Row, key, message, config, **values)


# ------------------------------------------------------------------------------ the writer
@dataclass
class TableRow:
    """One line of the chapter-style table: a controller × adaptation over tasks and starts."""

    controller: str
    adapt: bool
    pseudo_inverse: str
    needs_exact_model: str
    max_box_violation_rad_s: float
    regulation_convergence_s: str
    circle_rms_m: str
    square_rms_m: str
    needs_on_path_start: str


def _fmt(value: float) -> str:
    return "never" if math.isnan(value) else f"{value:.3g}"


def chapter_table(rows: Sequence[dict[str, str]]) -> list[TableRow]:
    """Aggregate the CSV rows into one line per controller × adaptation.

    Regulation/circle/square cells: the off-path run with â(0) = a⁰ (the chapter's case), with
    the on-path value after a slash.  ``needs_exact_model`` lists the task-wise verdicts of the
    off-path runs; ``needs_on_path_start`` is "yes" where a task converges on the path but not
    off it (with â(0) = a⁰).
    """
    by: dict[tuple[str, str], dict[tuple[str, str], dict[str, str]]] = {}
    for row in rows:
        by.setdefault((row["controller"], row["adapt"]), {})[(row["task"], row["start"])] = row
    table = []
    for (controller, adapt), cells in by.items():
        pinv, _ = method_of(controller)

        def cell(task: str, column: str, cells: dict = cells) -> str:
            values = [
                to_float(cells[(task, s)][column]) if (task, s) in cells else None for s in STARTS
            ]
            shown = [_fmt(v) for v in values if v is not None]
            return " / ".join(shown) if shown else "—"

        verdicts = [
            f"{task}: {cells[(task, 'off')]['needs_exact_model']}"
            for task in TASKS
            if (task, "off") in cells and cells[(task, "off")]["status"] != "error"
        ]
        on_only = [
            task
            for task in TASKS
            if (task, "on") in cells
            and (task, "off") in cells
            and cells[(task, "on")]["converges_nominal"] == "True"
            and cells[(task, "off")]["converges_nominal"] != "True"
        ]
        table.append(
            TableRow(
                controller=controller,
                adapt=adapt == "True",
                pseudo_inverse="yes" if pinv else "no",
                needs_exact_model="; ".join(verdicts) or "—",
                max_box_violation_rad_s=max(
                    (to_float(r["max_box_violation_rad_s"]) for r in cells.values()),
                    default=math.nan,
                ),
                regulation_convergence_s=cell("regulation", "convergence_time_nominal_s"),
                circle_rms_m=cell("circle", "error_rms_last_half_nominal_m"),
                square_rms_m=cell("square", "error_rms_last_half_nominal_m"),
                needs_on_path_start=("yes: " + ", ".join(on_only)) if on_only else "no",
            )
        )
    return table


def write_report(out: Path, rows: Sequence[dict[str, str]], robot: str | None = None) -> Path:
    """``<stem>.md``: the chapter-style table, the on-path starts, failures.

    ``robot``: the robot and task ``--robot`` chose, named in the title (``None``: the JACO2).
    """
    errors = [r for r in rows if r["status"] == "error"]
    starts = {r["task"]: r["theta0_rad"] for r in rows if r["start"] == "on" and r["theta0_rad"]}
    lines = [
        "# The chapter's Table 2.2, measured" + ("" if robot is None else f" on {robot}"),
        "",
        f"{', '.join(sorted({r['duration_s'] for r in rows}))} s per run, the chapter's set-up "
        "(see the study's docstring). Cells: "
        "off-path start / on-path start, â(0) = a⁰. `pseudo_inverse` is a property of the "
        "method; every other column is measured. Convergence: ‖e‖ stays below "
        + ", ".join(f"{1e3 * v:g} mm ({k})" for k, v in THRESHOLD_M.items())
        + "; `never` = not within the run.",
        "",
        markdown_table(chapter_table(rows), [f.name for f in dataclasses.fields(TableRow)]),
        "",
        "On-path θ(0) [rad] (damped Gauss–Newton on the true model from the chapter's θ(0)):",
        "",
    ]
    lines += [f"- {task}: [{theta.replace(';', ', ')}]" for task, theta in starts.items()]
    lines += ["", f"{len(rows)} rows, {len(errors)} failed."]
    return write_markdown(out, lines, "controllers", rows)


def plot(out: Path, rows: Sequence[dict[str, str]]) -> Path:
    """``<stem>.png``: per task, RMS error (â(0) = a⁰ and = a) per controller, off-path start."""
    plt = pyplot()

    tasks = list(dict.fromkeys(r["task"] for r in rows))
    fig, axes = plt.subplots(1, len(tasks), figsize=(5 * len(tasks), 4.5), squeeze=False)
    for ax, task in zip(axes[0], tasks, strict=True):
        mine = [r for r in rows if r["task"] == task and r["start"] == "off"]
        labels = [
            f"{r['controller']}\n{'adapt' if r['adapt'] == 'True' else 'fixed'}" for r in mine
        ]
        x = np.arange(len(mine))
        for offset, tag in ((-0.2, "nominal"), (0.2, "true")):
            values = [to_float(r[f"error_rms_last_half_{tag}_m"]) for r in mine]
            ax.bar(
                x + offset, values, width=0.4, label=f"â(0) = {'a⁰' if tag == 'nominal' else 'a'}"
            )
        ax.set_yscale("log")
        ax.set_xticks(x, labels, rotation=90, fontsize=7)
        ax.set_title(f"{task}, off-path start")
        ax.set_ylabel("RMS ‖e‖, last half [m]")
        ax.legend(fontsize=8)
    return save_figure(fig, out.with_suffix(".png"))


def build_parser() -> runner.StudyParser:
    """The study's command line."""
    parser = runner.study_parser("controllers_table", __doc__, "results/controllers_table")
    runner.add_grid_argument(parser, "--controllers", CONTROLLERS, QUICK_CONTROLLERS)
    runner.add_grid_argument(parser, "--tasks", TASKS, QUICK_TASKS, choices=TASKS)
    runner.add_duration_argument(parser, DURATION_S, QUICK_DURATION_S)
    runner.add_robot_arguments(parser)
    return parser


def _run(args: Any) -> int:
    runner.check_solvers(args.controllers)
    choice = runner.robot_choice(args)
    adapts = (True,) if args.quick else (True, False)
    configs = configurations(
        args.controllers, args.tasks, STARTS, args.duration, adapts, args.seed, choice
    )
    sweep = runner.Sweep(run_one, configs, run_key, Row, error_row)
    robot = None if choice.default else choice.label(configs[0].scenario().task)
    return runner.run_study(sweep, args, partial(write_report, robot=robot), plot)


#: ``main(argv=None) -> int``: run the study (``--help`` lists its flags and exit status).
main = runner.study_entry(build_parser, _run)

if __name__ == "__main__":
    raise SystemExit(runner.run_as_script(__file__))
