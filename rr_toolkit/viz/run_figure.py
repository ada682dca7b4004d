"""The run figure: the chapter's Figs 2.3–2.5 for one run (:func:`plot_run`).

What it costs (``studies/bench_plot.py`` measures it as ``simulate --plot`` against
``simulate``): importing matplotlib is about 0.3 s; building the 11 panels (:func:`run_axes`)
about 0.08 s; drawing and writing them about 0.28 s.

A run figure is drawn in two parts.  Its frame (:class:`_RunFrame`: the time axes, legends
and titles) does not depend on the run's values; it is drawn first, with the lines empty and
the value axes hidden, and the canvas is kept.  The values then set the lines' data and the
value axes' limits, and only those (value axes, lines, spines, panel (a)) are drawn over the
kept canvas, which is written as the PNG.  The pixels are those of a whole draw of the same
figure (a test holds them equal).  ``simulate --plot`` moves the import, the panels and the
frame off the run's path: :mod:`rr_toolkit.viz.figure_process` does them in a second process
while the run goes on (the frame is known before the run: :func:`_planned_frame`), and draws
the values there while the run's CSV is written (about 0.15 s of the 0.28 s).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any

import numpy as np

from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.viz.figure_style import (
    LEGEND_ROWS,
    LEGEND_STYLE,
    decimate,
    decimated,
    gc_paused,
    in_view,
    legend_right,
    new_figure,
    panel_title,
    style_panel,
    time_us_text,
    write_figure,
)

if TYPE_CHECKING:  # annotations only: the figure process draws without importing them
    from rr_toolkit.loop.simulator import SimulationLog
    from rr_toolkit.model.robot import Robot

__all__ = ["plot_run", "run_axes"]


#: Arm configurations drawn in panel (a), evenly spaced over the run.
_ARM_POSES = 6


#: What of a :class:`~rr_toolkit.loop.log.SimulationLog` the run figure draws.
_RUN_FIELDS = (
    *("t", "x", "x_d", "e", "theta", "u", "lb", "ub", "b0", "J_hat_u", "a_hat", "step_time_s"),
    *("n", "m", "l", "cycles"),
)


def _run_data(log: SimulationLog) -> SimpleNamespace:
    """The part of ``log`` the run figure draws, as plain arrays and numbers.

    What the figure process is sent: unpickling it imports nothing of the toolkit.
    """
    return SimpleNamespace(**{name: getattr(log, name) for name in _RUN_FIELDS})


def _robot_inputs(log: SimulationLog, robot: Robot) -> tuple[list[np.ndarray], list[str]]:
    """What :func:`plot_run` needs of the robot: the drawn poses' joint positions, the names.

    Raises:
        InvalidInputError: the log has no cycles (nothing to plot).
    """
    if log.cycles == 0:
        raise InvalidInputError("the log has no cycles: nothing to plot")
    poses = np.linspace(0, log.cycles - 1, _ARM_POSES).astype(int)
    arm = [robot.true_model.joint_positions(log.theta[index]) for index in poses]
    return arm, list(robot.parameter_names)


def _arm_axes(fig: Any, grid: Any) -> Any:
    """(a)'s 3-D axes without data: title, unit labels, few ticks."""
    from matplotlib.ticker import MaxNLocator

    ax = fig.add_subplot(grid, projection="3d", label="path3d")
    ax.set_title("(a) path and arm (6 poses)", fontsize=9, loc="left")
    for name, axis in (("x", ax.xaxis), ("y", ax.yaxis), ("z", ax.zaxis)):
        axis.set_label_text(f"{name} [m]", fontsize=8)
        axis.labelpad = 0
        axis.set_major_locator(in_view(MaxNLocator(4)))  # more would crowd the slanted axes
    ax.tick_params(labelsize=6, pad=0)
    ax.set_box_aspect(None, zoom=0.8)  # keeps the tick and z labels inside the panel
    return ax


#: The run figure's 2-D panels: (key, grid cell, title, y label, log scale).
_RUN_PANELS = (
    ("error", (0, 1), "(b) tracking error e = x_d − x", "e [m]", False),
    ("theta", (0, 2), "(c) joint angles", "θ [rad]", False),
    ("u", (0, 3), "(d) joint velocities", "u [rad/s]", False),
    ("b0_x", (1, 1), "(e) task velocity, x", "x velocity [m/s]", False),
    ("b0_y", (1, 2), "(f) task velocity, y", "y velocity [m/s]", False),
    ("b0_z", (1, 3), "(g) task velocity, z", "z velocity [m/s]", False),
    ("u_norm", (2, 0), "(h) squared joint speed ‖u‖²", "‖u‖² [rad²/s²]", False),
    ("error_norm", (2, 1), "(i) error norm", "‖e‖ [m]", True),
    ("a_hat", (2, 2), "(j) parameter estimate â", "â [m]", False),
    ("step_time", (2, 3), "(k) controller step time", "time [µs]", True),
)


#: Ticks built per 2-D axis with the panels (a tick is five artists, about 1 ms to build): at
#: least as many as the locators ask for; those a draw does not need are not drawn.
_TICKS_BUILT = 5


@gc_paused
def run_axes() -> tuple[Any, dict[str, Any]]:
    """The run figure of :func:`plot_run` before its data: ``(figure, {panel key: axes})``.

    Its 11 panels are placed, titled, labelled and scaled; nothing here depends on the run,
    so the figure process (:mod:`rr_toolkit.viz.figure_process`) builds it while the run goes on.
    """
    fig = new_figure(17.0, 10.5)
    grid = fig.add_gridspec(
        3, 4, left=0.04, right=0.93, bottom=0.06, top=0.92, wspace=0.75, hspace=0.42
    )
    axes = {"path3d": _arm_axes(fig, grid[0:2, 0])}
    for key, (row, column), title, ylabel, log_scale in _RUN_PANELS:
        ax = axes[key] = fig.add_subplot(grid[row, column], label=key)
        if log_scale:
            ax.set_yscale("log")
        style_panel(ax, title, ylabel)
        for axis in (ax.xaxis, ax.yaxis):
            axis.get_major_ticks(_TICKS_BUILT)  # built now, reused by the draw
    return fig, axes


def plot_run(
    log: SimulationLog, robot: Robot, path: str | Path | None = None, title: str = ""
) -> Any:
    """The chapter's panels for one run; returns the Figure (and writes a PNG at ``path``).

    (a) end-effector path in 3-D with a few arm configurations; (b) error per axis; (c) joint
    angles θ1..θn; (d) joint velocities u1..un with the Ω bounds; (e–g) b₀ against Ĵu per axis;
    (h) ‖u‖²; (i) ‖e‖ on a log scale; (j) â with the robot's parameter names; (k) the time of
    each controller step.
    """
    return _draw_run(log, *_robot_inputs(log, robot), path, title)


@dataclass(frozen=True)
class _RunFrame:
    """What a run figure shows that does not depend on the run's values.

    Its time axis, legends and titles, drawn before the values are known (:func:`_prepare`).
    """

    t_last: float  # the last cycle's time [s]; the first is at 0
    n: int
    m: int
    parameter_names: tuple[str, ...]
    named: tuple[int, ...]  # the columns of â named in (j)'s legend, ascending
    title: str


def _frame_of(log: SimulationLog, parameter_names: Sequence[str], title: str) -> _RunFrame:
    """The frame of ``log``'s figure."""
    named = tuple(sorted(_most_adapted(log.a_hat, LEGEND_ROWS)))
    return _RunFrame(float(log.t[-1]), log.n, log.m, tuple(parameter_names), named, title)


def _planned_frame(robot: Robot, m: int, cycles: int, dt_s: float, title: str) -> _RunFrame | None:
    """The frame of a run of ``cycles`` periods, known before it runs; ``None`` when it is not.

    With more parameters than (j)'s legend holds, the named ones are those that moved most
    in the run.  A run that ends early has another frame: :func:`_draw_run` then starts over.
    """
    if robot.l > LEGEND_ROWS:
        return None
    names = tuple(robot.parameter_names)
    return _RunFrame((cycles - 1) * dt_s, robot.n, m, names, tuple(range(robot.l)), title)


#: One group of a panel's lines: (panel key, line labels, style, the values from the log).
_Series = tuple[str, list[str], dict[str, Any], Callable[[Any], np.ndarray]]


def _run_series(frame: _RunFrame) -> list[_Series]:
    """The 2-D panels' lines, in the order they are made (colours follow it)."""
    joints = [str(i + 1) for i in range(frame.n)]
    named = list(frame.named)
    others = [i for i in range(len(frame.parameter_names)) if i not in frame.named]
    series: list[_Series] = [
        ("error", ["e_x", "e_y", "e_z"][: frame.m], {"lw": 0.9}, lambda log: log.e),
        ("theta", [f"θ{j}" for j in joints], {"lw": 0.9}, lambda log: log.theta),
        ("u", [f"u{j}" for j in joints], {"lw": 0.8}, lambda log: log.u),
        (
            "u",
            ["Ω bounds", "_lower"],
            {"color": "k", "ls": "--", "lw": 0.8},
            lambda log: np.column_stack([log.ub.max(axis=1), log.lb.min(axis=1)]),
        ),
    ]
    for axis, name in enumerate("xyz"[: frame.m]):
        b0, ju = (lambda log, a=axis: log.b0[:, a]), (lambda log, a=axis: log.J_hat_u[:, a])
        series.append((f"b0_{name}", ["b₀"], {"color": "tab:blue", "lw": 1.0}, b0))
        series.append((f"b0_{name}", ["Ĵu"], {"color": "tab:red", "ls": "--", "lw": 1.0}, ju))
    series += [
        ("u_norm", ["‖u‖²"], {"lw": 0.9}, lambda log: np.sum(log.u**2, axis=1)),
        # SimulationLog.error_norm, from the fields; a floor for the log scale
        ("error_norm", ["‖e‖"], {"lw": 0.9}, lambda log: _floor(np.linalg.norm(log.e, axis=1))),
        (
            "a_hat",
            [frame.parameter_names[i] for i in named],
            {"lw": 0.9},
            lambda log: log.a_hat[:, named],
        ),
    ]
    if others:
        grey = {"color": "0.7", "lw": 0.6}
        series.append(("a_hat", ["_"] * len(others), grey, lambda log: log.a_hat[:, others]))
    step = ("step_time", ["step"], {"lw": 0.5}, _later_steps_us)
    return [*series, step]


def _later_steps_us(log: Any) -> np.ndarray:
    """Step times [µs] with the first call left out (NaN): it is written apart, not drawn."""
    times = _floor(np.asarray(log.step_time_s, dtype=float) * 1e6, 1e-3)
    times[:1] = np.nan  # imports and set-up: up to a second, which would set the axis
    return times


def _floor(values: np.ndarray, floor: float = 1e-12) -> np.ndarray:
    return np.maximum(values, floor)


#: The panels whose legend sits at their right, and whether it takes two columns for many
#: joints.
_LEGENDS = {"error": False, "theta": True, "u": True, "error_norm": False, "a_hat": False}


@dataclass
class _Prepared:
    """A run figure with its frame drawn (:func:`_prepare`), waiting for the run's values."""

    fig: Any
    axes: dict[str, Any]
    frame: _RunFrame
    lines: list[tuple[_Series, list[Any]]]
    background: Any


@gc_paused
def _prepare(built: tuple[Any, dict[str, Any]], frame: _RunFrame) -> _Prepared:
    """Draw the part of the figure ``frame`` decides: the time axes, legends and titles.

    The lines exist, labelled and styled but empty; they, the value axes and panel (a) are
    hidden while the canvas is drawn and kept (``copy_from_bbox``), for :func:`_fill`.
    """
    fig, axes = built
    span = frame.t_last
    limits = (-0.05 * span, 1.05 * span) if span > 0 else (-0.5, 0.5)  # autoscale's margins
    lines = []
    for series in _run_series(frame):
        key, names, style, _ = series
        ax = axes[key]
        lines.append((series, [ax.plot([], [], label=name, **style)[0] for name in names]))
    ncol = 1 if frame.n < LEGEND_ROWS else 2
    named, total = len(frame.named), len(frame.parameter_names)
    if named < total:
        axes["a_hat"].plot([], [], color="0.7", lw=0.6, label=f"{total - named} others")
        title = axes["a_hat"].get_title(loc="left")
        panel_title(axes["a_hat"], f"{title} ({named} that moved most named)")
    axes["error_norm"].axhline(1e-3, color="k", ls=":", lw=0.8, label="1 mm")
    for key, ax in axes.items():
        if key == "path3d":
            ax.set_visible(False)
            continue
        ax.set_xlim(*limits)
        if key in _LEGENDS or key.startswith("b0_"):
            legend_right(ax, ncol if _LEGENDS.get(key) else 1)
        ax.yaxis.set_visible(False)
        for line in ax.lines:
            line.set_visible(False)
    fig.suptitle(frame.title, fontsize=12)
    fig.canvas.draw()
    return _Prepared(fig, axes, frame, lines, fig.canvas.copy_from_bbox(fig.bbox))


@gc_paused
def _fill(prepared: _Prepared, log: SimulationLog, arm: Sequence[np.ndarray]) -> Any:
    """Give the prepared figure the run's values and draw what they decide over its frame."""
    fig, axes = prepared.fig, prepared.axes
    for (_, _, _, values_of), lines in prepared.lines:
        for line, (x, y) in zip(lines, decimated(log.t, values_of(log)), strict=True):
            line.set_data(x, y)
    ax = axes["path3d"]
    rows = decimate(log.x)
    ax.computed_zorder = False  # draw in zorder: the desired path over the actual one
    for pts in arm:
        ax.plot(*pts.T, color="0.4", lw=1.0, marker="o", ms=2, alpha=0.7, zorder=1)
    ax.plot(*log.x[rows].T, color="tab:red", lw=2.2, alpha=0.8, label="x(t)", zorder=2)
    ax.plot(*log.x_d[rows].T, color="tab:blue", lw=1.2, ls=(0, (4, 2)), label="x_d(t)", zorder=3)
    first = _first_call_text(axes["step_time"], log)
    ax.legend(loc="upper left", **LEGEND_STYLE)
    ax.set_visible(True)
    canvas = fig.canvas
    canvas.restore_region(prepared.background)
    renderer = canvas.get_renderer()
    for key, ax in axes.items():
        if key == "path3d":
            continue
        ax.relim()
        ax.autoscale_view(scalex=False)
        ax.yaxis.set_visible(True)
        ax.yaxis.draw(renderer)  # its grid under the lines, as in a whole draw
        for line in ax.lines:
            line.set_visible(True)
            line.draw(renderer)
        for spine in ax.spines.values():  # over the lines' ends, as in a whole draw
            spine.draw(renderer)
    first.draw(renderer)
    axes["path3d"].draw(renderer)
    return fig


def _first_call_text(ax: Any, log: Any) -> Any:
    """Panel (k)'s note of the first call's time, which its line leaves out."""
    first_us = float(log.step_time_s[0]) * 1e6 if len(log.step_time_s) else float("nan")
    shown = time_us_text(first_us)
    return ax.text(
        0.98,
        0.95,
        f"first call {shown} (not drawn)",
        transform=ax.transAxes,
        ha="right",
        va="top",
        fontsize=7,
        color="0.3",
    )


@gc_paused
def _draw_run(
    log: SimulationLog,
    arm: Sequence[np.ndarray],
    parameter_names: Sequence[str],
    path: str | Path | None,
    title: str,
    ready: tuple[Any, dict[str, Any]] | _Prepared | None = None,
) -> Any:
    """:func:`plot_run` from the robot's part already taken (:func:`_robot_inputs`).

    ``ready`` is made beforehand: a :func:`run_axes` figure, or one prepared with its frame
    (:func:`_prepare`), used when that frame is this run's.  Default: made here.
    """
    frame = _frame_of(log, parameter_names, title)
    if not isinstance(ready, _Prepared) or ready.frame != frame:
        built = ready if isinstance(ready, tuple) else run_axes()
        ready = _prepare(built, frame)
    fig = _fill(ready, log, arm)
    write_figure(fig, path, drawn=True)
    return fig


def _most_adapted(a_hat: np.ndarray, count: int) -> set[int]:
    """Columns of â whose value moved most over the run (all of them when they are few)."""
    moved = np.abs(a_hat[-1] - a_hat[0])
    return set(np.argsort(-moved, kind="stable")[:count].tolist())
