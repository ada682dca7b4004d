"""The comparison figure: one scenario, every controller, side by side (:func:`plot_comparison`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rr_toolkit.viz.figure_style import (
    MARKERS,
    draw_lines,
    gc_paused,
    legend_right,
    new_figure,
    style_panel,
    time_us_text,
    write_figure,
)

if TYPE_CHECKING:  # annotations only
    from rr_toolkit.loop.simulator import SimulationLog

__all__ = ["SAME_TRAJECTORY_M", "plot_comparison", "same_trajectories"]


#: Two runs' error trajectories are one line when every sample agrees to this [m].
SAME_TRAJECTORY_M = 1e-9


def same_trajectories(logs: Mapping[str, SimulationLog]) -> list[list[str]]:
    """The names of ``logs`` grouped where e(t) agrees to :data:`SAME_TRAJECTORY_M` (in order)."""
    groups: list[list[str]] = []
    for name, log in logs.items():
        for group in groups:
            other = logs[group[0]]
            if other.e.shape == log.e.shape and np.allclose(
                other.e, log.e, rtol=0.0, atol=SAME_TRAJECTORY_M
            ):
                group.append(name)
                break
        else:
            groups.append([name])
    return groups


def _group_name(names: Sequence[str]) -> str:
    """A legend entry for runs drawn once: the names, wrapped two to a line."""
    rows = [", ".join(names[i : i + 2]) for i in range(0, len(names), 2)]
    return ",\n".join(rows) + (" (identical)" if len(names) > 1 else "")


def _step_times_us(log: SimulationLog) -> tuple[np.ndarray, float]:
    """The controller step times [µs] after the first call, and the first call's [µs]."""
    times = np.asarray(log.step_time_s, dtype=float) * 1e6
    if times.size == 0:
        return times, float("nan")
    rest = times[1:]
    return rest[np.isfinite(rest) & (rest > 0)], float(times[0])


@gc_paused
def plot_comparison(
    logs: Mapping[str, SimulationLog], path: str | Path | None = None, title: str = ""
) -> Any:
    """One scenario, every controller: what differs between them, side by side.

    (a) ‖e(t)‖ (log scale) and (b) max |u| over time, runs with identical trajectories
    (:func:`same_trajectories`) drawn once and named together; (c) the time per cycle of each
    controller as a box plot (log axis; the first call, which holds imports and set-up, is left
    out and written under its name); (d) accuracy against time: each controller one point, its
    median step time against its RMS ‖e‖ over the last half, bars from the 25th to the 75th
    percentile of each.  Legends sit outside the panels, inside the figure.  Returns the Figure
    (and writes it at ``path``).
    """
    groups = same_trajectories(logs)
    timed = {name: _step_times_us(log) for name, log in logs.items()}
    timed = {name: value for name, value in timed.items() if value[0].size}
    fig = new_figure(15.0, 10.0 if timed else 5.5)
    top = 0.45 if timed else 0.12
    grid = fig.add_gridspec(1, 2, left=0.06, right=0.8, bottom=top + 0.08, top=0.9, wspace=0.3)
    left, right = fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[0, 1])
    colours = {n: f"C{i % 10}" for i, names in enumerate(groups) for n in names}
    for index, names in enumerate(groups):
        log = logs[names[0]]
        style = {"color": colours[names[0]], "ls": ("-", "--", ":", "-.")[index // 10 % 4]}
        label = _group_name(names)
        draw_lines(left, log.t, np.maximum(log.error_norm(), 1e-12), [label], lw=0.9, **style)
        draw_lines(right, log.t, np.abs(log.u).max(axis=1), [label], lw=0.7, **style)
    left.set_yscale("log")
    left.axhline(1e-3, color="k", ls=":", lw=0.8)
    style_panel(left, "(a) tracking error (1 mm dotted)", "‖e‖ [m]")
    style_panel(right, "(b) largest joint speed", "max_i |u_i| [rad/s]")
    legend_right(right, 1 if len(groups) <= 12 else 2)
    if timed:
        low = fig.add_gridspec(1, 2, left=0.16, right=0.8, bottom=0.06, top=top, wspace=0.3)
        _timing_panel(fig.add_subplot(low[0, 0]), timed, colours)
        _accuracy_time_panel(fig.add_subplot(low[0, 1]), logs, timed, colours)
    fig.suptitle(title, fontsize=12)
    write_figure(fig, path, tight=True)
    return fig


def _timing_panel(
    ax: Any, timed: Mapping[str, tuple[np.ndarray, float]], colours: Mapping[str, str]
) -> None:
    """(c): a box per controller, the first call apart in its tick label."""
    import inspect

    names = list(timed)
    sideways = (  # matplotlib >= 3.10 names it orientation; vert is deprecated there
        {"orientation": "horizontal"}
        if "orientation" in inspect.signature(ax.boxplot).parameters
        else {"vert": False}
    )
    ax.set_xscale("log")
    style_panel(ax, "(c) time per cycle (whiskers 5-95 %)", "", "controller step time [µs]")
    boxes = ax.boxplot(
        [timed[n][0] for n in names],
        **sideways,
        whis=(5, 95),
        showfliers=False,
        medianprops={"color": "k"},
        patch_artist=True,
    )
    for box, name in zip(boxes["boxes"], names, strict=True):
        box.set(facecolor=colours[name], alpha=0.6)
    labels = [f"{n}\n(first call {time_us_text(timed[n][1])})" for n in names]
    ax.set_yticks(range(1, len(names) + 1), labels, fontsize=7)
    ax.set_ylim(len(names) + 0.5, 0.5)


def _accuracy_time_panel(
    ax: Any,
    logs: Mapping[str, SimulationLog],
    timed: Mapping[str, tuple[np.ndarray, float]],
    colours: Mapping[str, str],
) -> None:
    """(d): per controller, median step time against RMS ‖e‖ over the last half, with spreads."""
    for index, (name, (times, _)) in enumerate(timed.items()):
        style = {"color": colours[name], "marker": MARKERS[index % 12]}
        log = logs[name]
        norm = log.error_norm()[log.t >= log.t[-1] / 2]
        rms = max(float(np.sqrt(np.mean(norm**2))), 1e-12)
        t25, t50, t75 = np.percentile(times, (25, 50, 75))
        e25, e75 = np.maximum(np.percentile(norm, (25, 75)), 1e-12)
        ax.errorbar(
            [t50],
            [rms],
            xerr=[[t50 - t25], [t75 - t50]],
            yerr=[[max(rms - e25, 0.0)], [max(e75 - rms, 0.0)]],
            ls="",
            capsize=3,
            ms=6,
            label=name,
            **style,
        )
    ax.set_xscale("log")
    ax.set_yscale("log")
    style_panel(
        ax,
        "(d) accuracy against time (bars: 25-75 %)",
        "RMS ‖e‖, last half [m]",
        "median step time [µs]",
    )
    legend_right(ax, 1 if len(timed) <= 12 else 2)
