"""One run of ``studies/reproduce_chapter.py``: its configuration, its log and figures, its row.

:class:`Config` is one scenario × solver run (plain values, picklable for worker processes);
:func:`run_one` runs it, writes its per-cycle CSV (and the CSV's sidecar, the run's identity)
and (for :func:`panel_solvers`) the chapter's panels, and returns its :class:`SummaryRow`: the
settings the run used and every measurement the claims and the report need, computed from all
cycles in the worker.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rr_toolkit import runner
from rr_toolkit.loop.scenarios import Scenario, load_scenario, run_scenario
from rr_toolkit.loop.simulator import SimulationLog
from rr_toolkit.viz.reporting import to_float

#: "u saturates at the start": max |u_i| over t ≤ this [s] reaches 99.9 % of the bound.
SATURATION_WINDOW_S = 0.2
#: σ_min(Ĵ) is sampled at this many cycles over the first DIAGNOSTIC_WINDOW_S [s].
DIAGNOSTIC_WINDOW_S = 2.0
DIAGNOSTIC_SAMPLES = 50


@dataclass(frozen=True)
class Config:
    """One scenario × solver run (plain values: picklable for worker processes).

    Attributes:
        scenario, solver: built-in scenario and registry name.
        duration_s, noise_std_m, seed: the simulation settings of the run.
        csv_every: keep every k-th cycle in runs/*.csv.
        figure: draw the chapter's panels of this run (no column).
        out: the output folder (no column: the rows name files relative to it).
        plant: ``kinematic`` (the chapter's), ``dynamic``
            (rr_toolkit.loop.dynamic_plant.DynamicPlant) or ``mujoco``
            (rr_toolkit.loop.mujoco_plant.MujocoPlant).
        choice: the robot and task of ``--robot/--frame/--lock-joint/--task`` (no column:
            the ``robot`` column names the robot; in the run key when given).
    """

    scenario: str
    solver: str
    duration_s: float
    noise_std_m: float
    seed: int
    csv_every: int
    figure: bool = dataclasses.field(default=False, metadata=runner.NOT_A_COLUMN)
    out: str = dataclasses.field(default=".", metadata=runner.NOT_A_COLUMN)
    plant: str = "kinematic"
    choice: runner.RobotChoice = dataclasses.field(
        default=runner.OWN_ROBOTS, metadata=runner.NOT_A_COLUMN
    )

    def build(self) -> Scenario:
        """The scenario with this run's settings (and the robot and task of ``--robot``)."""
        return load_scenario(self.scenario).with_overrides(
            **self.choice.overrides(),
            duration_s=self.duration_s,
            noise_std_m=self.noise_std_m,
            seed=self.seed,
            plant=self.plant,
        )


@dataclass(frozen=True, kw_only=True)
class SummaryRow(Config, runner.RunRow):
    """One scenario × solver run: its configuration, the settings it ran with, its measurements.

    (All cycles; a row read back from ``summary.csv`` has ``figure`` and ``out`` at their
    defaults: they are no columns.)
    """

    settings: str
    adapt: bool
    robot: str
    dt_s: float
    k: float
    gamma: str
    epsilon_s: float
    speed_limit_rad_s: float
    theta0_rad: str
    a_hat0: str
    cycles: int
    convergence_time_s: float
    error_rms_last_half_m: float
    error_max_last_half_m: float
    peak_e_x_m: float
    peak_e_y_m: float
    peak_e_z_m: float
    max_abs_u_rad_s: float
    early_max_abs_u_rad_s: float
    max_box_violation_rad_s: float
    time_outside_omega_s: float
    max_equality_residual_m_s: float
    max_dist_to_exact_rad_s: float
    fallback_count: int
    e0_m: float
    model_mismatch_m_s: float
    max_xd_jump_m_s: float
    sigma_min_0: float
    sigma_min_median_2s: float
    final_a_hat_m: str
    median_step_time_us: float
    p95_step_time_us: float
    median_solve_time_us: float
    wall_time_s: float
    csv: str


def panel_solvers(solvers: Sequence[str]) -> list[str]:
    """The solvers whose runs get the chapter's panels: the RNN and exact (else the first)."""
    return [s for s in ("rnn", "exact") if s in solvers] or list(solvers[:1])


def _sigma_min(scenario: Scenario, log: SimulationLog) -> tuple[float, float]:
    """σ_min(Ĵ) at the first cycle and its median over the first DIAGNOSTIC_WINDOW_S."""
    robot = scenario.build_robot()
    estimate = robot.model(robot.nominal_parameters)
    index = np.flatnonzero(log.t <= DIAGNOSTIC_WINDOW_S)
    index = index[np.linspace(0, index.size - 1, min(DIAGNOSTIC_SAMPLES, index.size)).astype(int)]
    sigmas = []
    for k in index:
        estimate.set_parameters(log.a_hat[k])
        sigmas.append(np.linalg.svd(estimate.jacobian(log.theta[k]), compute_uv=False)[-1])
    return float(sigmas[0]), float(np.median(sigmas))


def _measurements(scenario: Scenario, log: SimulationLog) -> dict[str, float]:
    """What the claims and the report need beyond the run's summary (from all cycles)."""
    if log.cycles < 2:
        return {}
    xdot = np.diff(log.x, axis=0) / scenario.dt_s
    half = log.t[:-1] >= log.t[-1] / 2
    early = log.t <= SATURATION_WINDOW_S
    b0, j_hat_u = log.b0[:, :3], log.J_hat_u[:, :3]  # the position rows (a pose task has 6)
    xd_dot = b0 - scenario.k * log.e  # ẋ_d (ρ = 1)
    sigma0, sigma_median = _sigma_min(scenario, log)
    return {
        "e0_m": float(np.linalg.norm(log.e[0])),
        "early_max_abs_u_rad_s": float(np.abs(log.u[early]).max()),
        "speed_limit_rad_s": float(np.min(log.ub[0])),
        "model_mismatch_m_s": float(
            np.mean(np.linalg.norm(xdot[half] - j_hat_u[:-1][half], axis=1))
        ),
        "max_xd_jump_m_s": float(np.linalg.norm(np.diff(xd_dot, axis=0), axis=1).max()),
        "sigma_min_0": sigma0,
        "sigma_min_median_2s": sigma_median,
    }


def _settings_columns(scenario: Scenario) -> dict[str, Any]:
    gamma = scenario.gamma
    robot = scenario.build_robot()
    theta0 = robot.default_theta if scenario.theta0_rad is None else scenario.theta0_rad
    a_hat0 = scenario.a_hat0
    return {
        "robot": scenario.robot_name,
        "dt_s": scenario.dt_s,
        "k": scenario.k,
        "gamma": f"{gamma:g} I" if isinstance(gamma, (int, float)) else str(list(gamma)),
        "epsilon_s": scenario.epsilon_s,
        "theta0_rad": ", ".join(f"{v:g}" for v in theta0),
        "a_hat0": f"the {a_hat0!r} set" if isinstance(a_hat0, str) else str(list(a_hat0)),
        "adapt": scenario.adapt,
    }


def summary_row(
    config: Config, scenario: Scenario, summary: dict[str, Any], log: SimulationLog, csv: str
) -> SummaryRow:
    """Turn a run's summary and log into a table row."""
    peaks = summary["peak_abs_error_after_transient_m"] or [math.nan] * 3
    measured: dict[str, Any] = dict.fromkeys(_MEASURED, math.nan)
    measured.update(_measurements(scenario, log))
    measured.update(
        (name, to_float(summary[name]))
        for name in (
            "convergence_time_s",
            "error_rms_last_half_m",
            "error_max_last_half_m",
            "max_abs_u_rad_s",
            "max_box_violation_rad_s",
            "time_outside_omega_s",
            "max_equality_residual_m_s",
            "max_dist_to_exact_rad_s",
            "median_step_time_us",
            "p95_step_time_us",
            "median_solve_time_us",
            "wall_time_s",
        )
    )
    return runner.config_row(
        SummaryRow,
        config,
        status="diverged" if summary["diverged"] else "ok",
        settings=summary.get("solver_settings", ""),
        cycles=summary["cycles"],
        peak_e_x_m=peaks[0],
        peak_e_y_m=peaks[1],
        peak_e_z_m=peaks[2],
        fallback_count=summary["fallback_count"],
        final_a_hat_m=";".join(f"{v:.5f}" for v in summary["final_a_hat_m"] or []),
        csv=csv,
        **_settings_columns(scenario),
        **measured,
    )


_MEASURED = (
    "e0_m",
    "early_max_abs_u_rad_s",
    "speed_limit_rad_s",
    "model_mismatch_m_s",
    "max_xd_jump_m_s",
    "sigma_min_0",
    "sigma_min_median_2s",
)


#: The arm and task the chapter's Sect. 2.4 is about: its claims are claims about these only.
CHAPTER_ARM = ("jaco2", "position")


def on_chapter_arm(scenario: Scenario) -> bool:
    """Whether ``scenario`` runs on the chapter's arm and task (the registered jaco2, position)."""
    return (scenario.robot, scenario.task) == CHAPTER_ARM


def arm_label(scenario: Scenario) -> str:
    """``ur5_robot (tool0), position task``: the robot, its frame (a URDF by path), the task."""
    spec = scenario.robot
    robot = spec if isinstance(spec, str) else f"{scenario.robot_name} ({spec['frame']})"
    return f"{robot}, {scenario.task} task"


def file_tag(scenario: Scenario, choice: runner.RobotChoice) -> str:
    """What the run's file names add for ``--robot``/``--task``: ``-ROBOT-TASK``, or nothing.

    Nothing without the flags or on the chapter's arm and task (today's names: the chapter's
    reproduction is unchanged); else the robot's short name (and frame, for a URDF by path)
    and the task, e.g. ``-ur5_robot_tool0-position``.
    """
    if choice.default or on_chapter_arm(scenario):
        return ""
    spec = scenario.robot
    robot = (
        scenario.robot_name if isinstance(spec, str) else f"{scenario.robot_name}_{spec['frame']}"
    )
    return "".join("-" + re.sub(r"[^\w.]+", "_", part) for part in (robot, scenario.task))


def run_stem(scenario: str, tag: str, solver: str, plant: str = "kinematic") -> str:
    """A run's file name without suffix: ``SCENARIO[-ROBOT-TASK]-SOLVER[-PLANT]``."""
    stem = f"{scenario}{tag}-{solver.replace(':', '_')}"
    return stem if plant == "kinematic" else f"{stem}-{plant}"


def run_one(config: Config) -> SummaryRow:
    """One scenario × solver run: its per-cycle CSV, its panels, its row (picklable).

    Files: ``runs/STEM.csv``, its sidecar ``runs/STEM.csv.meta.json`` (robot, frame, θ(0),
    trajectory, solver... of the run: :meth:`SimulationLog.describe`) and ``figures/STEM.png``
    (:func:`run_stem`; the robot and task in the name for ``--robot``/``--task``,
    :func:`file_tag`).
    """
    scenario = config.build()
    log, summary = run_scenario(scenario, config.solver, record_accuracy=True)
    out = Path(config.out)
    tag = file_tag(scenario, config.choice)
    stem = run_stem(scenario.name, tag, config.solver, config.plant)
    path = log.write_csv(out / "runs" / f"{stem}.csv", every=config.csv_every, meta=True)
    if config.figure and log.cycles:
        from rr_toolkit.viz.run_figure import plot_run

        robot = scenario.build_robot()
        where = f" on {arm_label(scenario)}" if tag else ""
        plot_run(
            log,
            robot,
            out / "figures" / f"{stem}.png",
            f"{scenario.name}{where}: {config.solver} (cf. the chapter's Figs 2.3-2.5)",
        )
        if importlib.util.find_spec("meshcat") is not None:  # the viz extra
            from rr_toolkit.viz.animation import mesh_source, write_animation

            write_animation(
                log,
                robot,
                out / "figures" / f"{stem}.html",
                title=f"{scenario.name}: {config.solver}",
                **mesh_source(scenario.robot),  # a robot by path: its URDF's meshes
            )
    return summary_row(config, scenario, summary, log, str(path.relative_to(out)))


def error_row(config: Config, key: str, message: str) -> SummaryRow:
    """The row of a run that raised: status error and the message, measurements empty."""
    values = {
        "settings": "",
        "robot": "",
        "gamma": "",
        "theta0_rad": "",
        "a_hat0": "",
        "cycles": 0,
        "fallback_count": 0,
        "final_a_hat_m": "",
        "csv": "",
    }
    return runner.empty_row(SummaryRow, key, message, config, **values)
