"""Figures people can read: legends name the lines, every axis has a unit, nothing overlaps."""

from __future__ import annotations

import csv
import dataclasses
import gc
import io
import itertools
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from rr_toolkit.cli import TEX_SYSTEMS  # noqa: E402
from rr_toolkit.core.errors import InvalidInputError  # noqa: E402
from rr_toolkit.loop.controller import TASK_DIMENSIONS  # noqa: E402
from rr_toolkit.loop.scenarios import load_scenario, run_scenario  # noqa: E402
from rr_toolkit.loop.simulator import SimulationLog  # noqa: E402
from rr_toolkit.viz.comparison_figure import plot_comparison  # noqa: E402
from rr_toolkit.viz.figure_style import (  # noqa: E402
    FIGURE_SUFFIXES,
    MAX_POINTS,
    _power_of_ten,
    decimate,
    gc_paused,
)
from rr_toolkit.viz.run_figure import _frame_of, _planned_frame, plot_run  # noqa: E402
from rr_toolkit.viz.solver_figure import plot_solver_comparison  # noqa: E402

# Two boxes "overlap" when they share more than this many pixels each way: text boxes carry
# about a pixel of antialiasing margin, so touching edges are not an overlap.
OVERLAP_PX = 1.0


@pytest.fixture(scope="module", params=["jaco2", "panda"])
def run(request: pytest.FixtureRequest) -> tuple[SimulationLog, Any]:
    """A 1 s chapter circle (6 joints / 6 parameters on jaco2; 7 / 24 on panda)."""
    scenario = load_scenario("circle").with_overrides(robot=request.param, duration_s=1.0)
    log, _ = run_scenario(scenario, "exact")
    return log, scenario.build_robot()


@pytest.fixture(scope="module")
def run_figure(run: tuple[SimulationLog, Any]) -> Any:
    """The run's figure, drawn once for the read-only checks."""
    log, robot = run
    return plot_run(log, robot, title="circle - exact")


def _texts(fig: Any) -> Iterator[tuple[int, str, Any]]:
    """(axes index, text, window bbox) of every visible non-empty text and legend frame."""
    renderer = fig.canvas.get_renderer()
    for index, ax in enumerate(fig.axes):
        if hasattr(ax, "zaxis"):  # a 3-D panel's tick labels report no usable extent of
            yield index, "3-D panel", ax.get_tightbbox(renderer)  # their own: take it whole
            continue
        artists: list[Any] = [ax.title, ax._left_title, ax._right_title]
        for axis in (ax.xaxis, ax.yaxis):
            artists += [axis.label, axis.get_offset_text()]  # "1e-5", "+5e-1" over an axis
            scale = axis.get_transform()  # compare in scale space (log axes)
            low, high = sorted(scale.transform(np.asarray(axis.get_view_interval())))
            span = 1e-9 * (high - low)
            locs = scale.transform(np.asarray(axis.get_majorticklocs()))
            artists += [  # labels of ticks outside the view are not drawn
                label
                for loc, label in zip(locs, axis.get_ticklabels(), strict=True)
                if low - span <= loc <= high + span
            ]
        legend = ax.get_legend()
        if legend is not None:
            yield index, "legend", legend.get_window_extent(renderer)
        for text in artists:
            if text.get_visible() and text.get_text().strip():
                yield index, text.get_text(), text.get_window_extent(renderer)


def _overlap(a: Any, b: Any) -> bool:
    dx = min(a.x1, b.x1) - max(a.x0, b.x0)
    dy = min(a.y1, b.y1) - max(a.y0, b.y0)
    return dx > OVERLAP_PX and dy > OVERLAP_PX


def _collisions(fig: Any) -> list[str]:
    """Every pair of texts (or text and another panel) drawn on top of each other."""
    fig.canvas.draw()
    items = list(_texts(fig))
    found = []
    for (i, name_a, box_a), (j, name_b, box_b) in itertools.combinations(items, 2):
        if i == j and {name_a, name_b} & {"legend", "3-D panel"}:
            continue  # a legend frame holds its own texts; the 3-D panel box holds all its own
        if _overlap(box_a, box_b):
            found.append(f"{name_a!r} (axes {i}) overlaps {name_b!r} (axes {j})")
    for i, name, box in items:
        for j, ax in enumerate(fig.axes):
            if j != i and not hasattr(ax, "zaxis") and _overlap(box, ax.bbox):
                found.append(f"{name!r} (axes {i}) runs into panel {ax.get_label()!r}")
    figure = fig.bbox
    for i, name, box in items:
        if box.x0 < figure.x0 - 1 or box.x1 > figure.x1 + 1 or box.y0 < -1 or box.y1 > figure.y1:
            found.append(f"{name!r} (axes {i}) is cut by the figure's edge")
    return found


def _legend(fig: Any, label: str) -> list[str]:
    (ax,) = [ax for ax in fig.axes if ax.get_label() == label]
    return [t.get_text() for t in ax.get_legend().get_texts()]


def test_run_figure_names_joints_and_parameters(
    run: tuple[SimulationLog, Any], run_figure: Any
) -> None:
    _, robot = run
    fig = run_figure
    joints = [str(i + 1) for i in range(robot.n)]
    assert _legend(fig, "theta") == [f"θ{j}" for j in joints]
    assert _legend(fig, "u") == [f"u{j}" for j in joints] + ["Ω bounds"]
    named = _legend(fig, "a_hat")
    if robot.l <= 9:
        assert named == list(robot.parameter_names)
    else:  # the ones that moved most, then "N others" in grey
        assert set(named[:-1]) <= set(robot.parameter_names)
        assert named[-1] == f"{robot.l - len(named) + 1} others"


def test_run_figure_has_units_and_no_overlap(run_figure: Any) -> None:
    fig = run_figure
    for ax in fig.axes:
        labels = [ax.get_xlabel(), ax.get_ylabel()]
        if hasattr(ax, "get_zlabel"):
            labels.append(ax.get_zlabel())
        for label in labels:
            assert "[" in label and label.endswith("]"), (ax.get_label(), label)
    assert _collisions(fig) == []


def test_a_run_that_barely_moves_has_no_overlap(short_run: tuple[SimulationLog, Any]) -> None:
    """Values that hardly change get an offset or a power of ten over their axis ("1e-5",
    "+5e-1"); it must not run into the panel's title (it once did)."""
    import pickle

    log, robot = short_run
    still = pickle.loads(pickle.dumps(log))
    drift = 1e-9 * np.arange(still.cycles)[:, None]
    still.theta[:] = 0.5 + drift
    still.u[:] = 2e-3 + drift
    still.a_hat[:] = 0.2 + drift
    still.e[:] = 0.1 + drift
    fig = plot_run(still, robot, title="at rest")
    assert _collisions(fig) == []
    (ax,) = [ax for ax in fig.axes if ax.get_label() == "theta"]
    labels = [text.get_text() for text in ax.yaxis.get_ticklabels() if text.get_visible()]
    assert any(label.startswith("0.5000") for label in labels), labels  # the digits, no offset


def test_run_figure_builds_only_ticks_it_draws(run_figure: Any) -> None:
    """Every tick location is inside the view (matplotlib builds a tick object per location)
    and log axes are labelled in plain text (mathtext labels cost a parser per run)."""
    fig = run_figure
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis, *([ax.zaxis] if hasattr(ax, "zaxis") else [])):
            low, high = sorted(axis.get_view_interval())
            locs = axis.get_majorticklocs()
            assert len(locs) >= 2, (ax.get_label(), axis.axis_name)
            slack = 1e-6 * (high - low)
            assert np.all((locs >= low - slack) & (locs <= high + slack)), ax.get_label()
    (ax,) = [ax for ax in fig.axes if ax.get_label() == "error_norm"]
    labels = [t.get_text() for t in ax.yaxis.get_ticklabels()]
    assert labels and all(label.startswith("10") and "$" not in label for label in labels)


def test_figures_pause_the_garbage_collector_and_restore_it() -> None:
    seen: list[bool] = []

    def record(fail: bool) -> float:
        seen.append(gc.isenabled())
        return 1 / 0 if fail else 1.0

    watched = gc_paused(record)
    assert gc.isenabled()
    assert watched(False) == 1
    with pytest.raises(ZeroDivisionError):
        watched(True)
    assert seen == [False, False] and gc.isenabled()
    gc.disable()
    try:
        watched(False)
        assert not gc.isenabled()  # left as the caller had it
    finally:
        gc.enable()


def test_a_log_panel_within_one_decade_keeps_two_labels() -> None:
    fig = plot_comparison({"flat": _flat_log(20e-3, 80e-3)})
    left = fig.axes[0]
    labels = [t.get_text() for t in left.yaxis.get_ticklabels()]
    assert len(labels) >= 2 and all(labels), labels  # 1-2-5 steps: 0.02, 0.05
    assert _collisions(fig) == []


def _flat_log(low_m: float, high_m: float) -> SimulationLog:
    """A log whose error norm goes from ``high_m`` down to ``low_m`` [m] (one decade)."""
    scenario = load_scenario("circle").with_overrides(duration_s=0.05)
    log, _ = run_scenario(scenario, "exact")
    scale = np.linspace(high_m, low_m, log.cycles) / np.maximum(log.error_norm(), 1e-12)
    log.e *= scale[:, None]
    return log


def test_power_of_ten_labels() -> None:
    assert _power_of_ten(1e-3) == "10⁻³"
    assert _power_of_ten(100.0) == "10²"
    assert _power_of_ten(1.0) == "10⁰"
    assert _power_of_ten(2e-3) == "0.002"


def test_overlap_check_can_fail(run: tuple[SimulationLog, Any]) -> None:
    log, robot = run
    fig = plot_run(log, robot)
    fig.axes[1].set_title("a title long enough to run over the next panel " * 3)
    assert _collisions(fig)


def test_the_figure_drawn_in_two_parts_is_the_figure_drawn_whole(
    run: tuple[SimulationLog, Any], tmp_path: Path
) -> None:
    """plot_run draws the frame (time axes, legends, titles), then the values over it, and
    writes the canvas: the pixels equal matplotlib's own drawing of the finished figure."""
    from PIL import Image

    log, robot = run
    fig = plot_run(log, robot, tmp_path / "parts.png", "circle - exact")
    fig.savefig(tmp_path / "whole.png", dpi=fig.dpi)  # draws every artist afresh
    parts, whole = (
        np.asarray(Image.open(tmp_path / f"{name}.png").convert("RGBA"))
        for name in ("parts", "whole")
    )
    assert parts.shape == whole.shape
    assert np.count_nonzero(np.any(parts != whole, axis=2)) == 0
    assert len({tuple(p) for p in parts.reshape(-1, 4)[::97]}) > 20  # a figure, not a blank


def test_the_frame_planned_before_a_run_is_the_runs_frame(
    run: tuple[SimulationLog, Any],
) -> None:
    """What the command line tells the figure process before the run is what the run's log
    gives (else the process draws the frame twice); none for more parameters than (j)'s
    legend names; a run that stopped early has another frame."""
    import pickle

    log, robot = run
    names, dt = robot.parameter_names, load_scenario("circle").dt_s
    planned = _planned_frame(robot, TASK_DIMENSIONS["position"], log.cycles, dt, "t")
    if robot.l > 9:
        assert planned is None
        return
    assert planned == _frame_of(log, names, "t")
    stopped = pickle.loads(pickle.dumps(log))
    stopped.cycles = log.cycles // 2
    assert planned != _frame_of(stopped.trimmed(), names, "t")


def test_plot_run_saves_when_given_a_path(run: tuple[SimulationLog, Any], tmp_path: Path) -> None:
    log, robot = run
    path = tmp_path / "sub" / "run.png"
    fig = plot_run(log, robot, path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert fig.get_size_inches()[0] * 90 == pytest.approx(1530)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")  # the returned figure is still usable (notebooks)
    assert buffer.getvalue()[:4] == b"\x89PNG"


def test_decimate_keeps_peaks_and_ends() -> None:
    rng = np.random.default_rng(0)
    values = rng.normal(size=(20_000, 3))
    values[12_345, 1] = 50.0  # a one-sample spike
    values[777, 2] = -50.0
    rows = decimate(values)
    assert rows[0] == 0 and rows[-1] == len(values) - 1
    assert np.all(np.diff(rows) > 0)
    assert 12_345 in rows and 777 in rows
    assert len(rows) <= 3 * MAX_POINTS
    assert np.array_equal(decimate(values[:100]), np.arange(100))
    with pytest.raises(InvalidInputError, match="max_points"):
        decimate(values, max_points=2)


def _with_times(log: SimulationLog, first_s: float, later_s: float) -> SimulationLog:
    """A copy of ``log`` whose first step took ``first_s`` and the others about ``later_s``."""
    import copy

    timed = copy.deepcopy(log)
    rng = np.random.default_rng(1)
    timed.step_time_s = later_s * (1.0 + 0.1 * rng.random(log.cycles))
    timed.step_time_s[0] = first_s
    return timed


def test_comparison_draws_identical_trajectories_once_and_compares_time(
    run: tuple[SimulationLog, Any],
) -> None:
    """Five controllers, three with one trajectory: (a)/(b) draw three lines, named together;
    (c) boxes leave the 1 s first call out (written in the label); (d) one point each."""
    import copy

    log, _ = run
    other = copy.deepcopy(log)
    other.e = 2.0 * log.e
    logs = {
        "exact": _with_times(log, 1.0, 60e-6),
        "qpsolvers:clarabel": _with_times(log, 0.2, 300e-6),
        "qpsolvers:daqp": _with_times(log, 0.1, 40e-6),
        "jmpi": _with_times(other, 0.05, 30e-6),
        "rnn": _with_times(other, 0.02, 35e-6),  # rnn and jmpi: one trajectory, too
    }
    logs["jmpi"].e = logs["jmpi"].e + 1e-12  # below SAME_TRAJECTORY_M: still the same line
    fig = plot_comparison(logs, title="circle")
    error, speed, timing, accuracy = fig.axes
    legend = [t.get_text() for t in speed.get_legend().get_texts()]
    assert legend == [
        "exact, qpsolvers:clarabel,\nqpsolvers:daqp (identical)",
        "jmpi, rnn (identical)",
    ]
    assert len(error.lines) == 3  # two groups and the 1 mm line
    assert timing.get_xscale() == "log"
    assert timing.get_xlim()[1] < 1e4, "the first call (1e6 µs) must not set the time axis"
    labels = [t.get_text() for t in timing.get_yticklabels()]
    assert labels[0] == "exact\n(first call 1 s)"
    assert labels[2] == "qpsolvers:daqp\n(first call 100 ms)"
    assert [t.get_text() for t in accuracy.get_legend().get_texts()] == list(logs)
    assert _collisions(fig) == []


def test_comparison_separates_trajectories_that_differ(run: tuple[SimulationLog, Any]) -> None:
    import copy

    log, _ = run
    moved = copy.deepcopy(log)
    moved.e = log.e + 1e-6  # a micrometre: visible on a log axis of the error
    fig = plot_comparison({"exact": log, "osqp": moved}, title="circle")
    assert [t.get_text() for t in fig.axes[1].get_legend().get_texts()] == ["exact", "osqp"]
    assert _collisions(fig) == []


def test_run_figure_leaves_the_first_call_out_and_the_desired_path_on_top(
    run: tuple[SimulationLog, Any],
) -> None:
    log, robot = run
    spiked = _with_times(log, 1.0, 50e-6)
    spiked.t = log.t * 20.0 / log.t[-1]  # as long as the chapter's 20 s runs
    fig = plot_run(spiked, robot, title="circle - exact")
    (step,) = [ax for ax in fig.axes if ax.get_label() == "step_time"]
    assert step.get_ylim()[1] < 1e3, "the 1 s first call must not set the step-time axis"
    assert [t.get_text() for t in step.texts] == ["first call 1 s (not drawn)"]
    ticks = [t for t in step.get_xticks() if 0 <= t <= 20]
    assert ticks == [0, 5, 10, 15, 20]  # round steps, not 0, 8, 16
    (path3d,) = [ax for ax in fig.axes if ax.get_label() == "path3d"]
    lines = {line.get_label(): line for line in path3d.lines}
    assert not path3d.computed_zorder
    assert lines["x_d(t)"].get_zorder() > lines["x(t)"].get_zorder()
    assert lines["x_d(t)"].get_linestyle() == "--"


def _comparison_rows() -> list[dict[str, str]]:
    """Rows shaped like solver_comparison.csv (strings, as csv.DictReader gives them)."""
    header = (
        "label,status,tier,warm_start,median_solve_time_us,max_dist_to_exact_rad_s,success_rate"
    )
    lines = [header, "exact,ok,default,False,7.4,0.0,1.0", "dls,ok,default,False,9.3,1.34,0.0"]
    for k, label in enumerate(["osqp", "proxsuite", "qpsolvers:daqp", "qpsolvers:clarabel"]):
        for tier, tol in (("low", 1e-3), ("mid", 1e-6), ("high", 1e-9)):
            for warm in ("False", "True"):
                lines.append(f"{label},ok,{tier},{warm},{10.0 * (k + 1) / tol**0.05},{tol},1.0")
    lines.append("qpsolvers:highs,error,low,False,nan,nan,nan")
    lines.append("rnn[converge],ok,low,False,7726.2,1.27,0.0625")
    return list(csv.DictReader(io.StringIO("\n".join(lines))))


def test_solver_comparison_one_style_per_solver(tmp_path: Path) -> None:
    rows = _comparison_rows()
    fig = plot_solver_comparison(rows, tmp_path / "cmp.png")
    assert (tmp_path / "cmp.png").stat().st_size > 0
    left, right = fig.axes
    labels = sorted({r["label"] for r in rows if r["status"] == "ok"})
    legend = [t.get_text() for t in left.get_legend().get_texts()]
    assert legend[: len(labels)] == labels
    handles = left.get_legend().legend_handles[: len(labels)]
    styles = {(str(h.get_color()), h.get_marker()) for h in handles}
    assert len(styles) == len(labels), "two solvers share a colour and marker"
    assert [t.get_text() for t in right.get_yticklabels()] == labels
    assert _collisions(fig) == []


def test_solver_comparison_rejects_rows_without_results() -> None:
    with pytest.raises(InvalidInputError, match="nothing to plot"):
        plot_solver_comparison([{"label": "x", "status": "error", "median_solve_time_us": "nan"}])


def test_a_figure_prepared_with_the_runs_frame_is_drawn_on_as_it_is(
    run: tuple[SimulationLog, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The figure process's saving: a prepared frame that is the run's is not drawn again;
    another frame is, on a new figure."""
    from rr_toolkit.viz import run_figure as figure_module

    log, robot = run
    arm, names = figure_module._robot_inputs(log, robot)
    frame = _frame_of(log, names, "t")
    prepared = figure_module._prepare(figure_module.run_axes(), frame)
    other = figure_module._prepare(figure_module.run_axes(), dataclasses.replace(frame, t_last=9.0))
    calls: list[Any] = []
    prepare = figure_module._prepare

    def counted(*args: Any) -> Any:
        calls.append(args)
        return prepare(*args)

    monkeypatch.setattr(figure_module, "_prepare", counted)
    assert figure_module._draw_run(log, arm, names, None, "t", prepared) is prepared.fig
    assert calls == []
    assert figure_module._draw_run(log, arm, names, None, "t", other) is not other.fig
    assert len(calls) == 1 and calls[0][1] == frame


@pytest.fixture(scope="module")
def short_run() -> tuple[SimulationLog, Any]:
    """A 0.2 s chapter circle on jaco2."""
    scenario = load_scenario("circle").with_overrides(duration_s=0.2)
    log, _ = run_scenario(scenario, "exact")
    return log, scenario.build_robot()


@pytest.mark.parametrize("suffix", FIGURE_SUFFIXES)
def test_every_suffix_the_command_line_accepts_is_written(
    suffix: str, short_run: tuple[SimulationLog, Any], tmp_path: Path
) -> None:
    """``--plot`` accepts these without asking matplotlib: each must be written (SVG, PDF and
    the other vector formats once failed on the PNG-only options)."""
    log, robot = short_run
    if suffix == ".pgf" and not any(shutil.which(tex) for tex in TEX_SYSTEMS):
        pytest.skip("PGF is written through LaTeX; the command line refuses it without one")
    path = tmp_path / f"run{suffix}"
    plot_run(log, robot, path, "formats")
    assert path.stat().st_size > 1000
