"""Figures mirroring the chapter's Figs 2.3–2.5, and cross-solver comparisons (matplotlib).

matplotlib is an optional extra (``pip install rr-toolkit[plot]``); the functions import it
lazily and raise a clear error without it.  :func:`plot_run`, :func:`plot_comparison` and
:func:`plot_solver_comparison` build a :class:`matplotlib.figure.Figure` without pyplot (so
nothing is left open and no backend is switched: in a notebook the returned figure shows
itself) and also write it as a PNG when given a path.

Every axis carries its unit, every line with a name is in a legend (θ1..θn, u1..un, the
robot's parameter names for â), and the layout is fixed (no constrained layout, which costs
more than the drawing).  Long runs are decimated before drawing: each panel keeps at most
about :data:`MAX_POINTS` samples per line, taken as the first, smallest and largest value of
equal time buckets, so saturation and corner spikes survive.

What a run figure costs, and what keeps it down (``studies/bench_plot.py`` measures it as
``simulate --plot`` against ``simulate``): importing matplotlib is about 0.3 s; building the
11 panels (:func:`run_axes`) about 0.08 s; drawing and writing them about 0.28 s, most of it
per-artist Python work in matplotlib (a tick, five artists, is about 1 ms), not pixels.  So a
locator builds only the ticks inside the view with 3 intervals per axis, log axes are labelled
in plain text (``10⁻³``: mathtext labels would build a parser), the garbage collector is paused
while a figure is built, and a PNG is written at zlib level 1.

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

import functools
import gc
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any, TypeVar, cast

import numpy as np

from rr_toolkit.core.errors import InvalidInputError, RRToolkitError

if TYPE_CHECKING:  # annotations only: the figure process draws without importing them
    from rr_toolkit.loop.simulator import SimulationLog
    from rr_toolkit.model.robot import Robot

__all__ = [
    "DISTANCE_FLOOR_RAD_S",
    "FIGURE_SUFFIXES",
    "MAX_POINTS",
    "SAME_TRAJECTORY_M",
    "decimate",
    "plot_comparison",
    "plot_run",
    "plot_solver_comparison",
    "pyplot",
    "same_trajectories",
    "run_axes",
]

#: Suffixes every supported matplotlib (>= 3.7) writes with ``savefig``: ``--plot`` accepts
#: them without importing matplotlib (a test holds them among the installed one's formats).
FIGURE_SUFFIXES = (
    *(".eps", ".jpeg", ".jpg", ".pdf", ".pgf", ".png", ".ps", ".raw", ".rgba", ".svg"),
    *(".svgz", ".tif", ".tiff", ".webp"),
)
#: Samples per line kept for drawing: a panel is a few hundred pixels wide, so 1500 points
#: (500 buckets x first/min/max) resolve every visible feature.
MAX_POINTS = 1500
_DPI = 90
#: Entries a legend beside a panel can hold without running past it (panels are ~3 in tall).
_LEGEND_ROWS = 9
_LEGEND = {"fontsize": 7, "framealpha": 0.8, "handlelength": 1.5, "borderaxespad": 0.3}


#: The multiples a linear axis's ticks may step by (times a power of ten).
_TICK_STEPS = (1, 2, 2.5, 5, 10)

_F = TypeVar("_F", bound=Callable[..., Any])


def _gc_paused(fn: _F) -> _F:
    """``fn`` with Python's cyclic garbage collector paused while it runs.

    A figure is tens of thousands of small objects (matplotlib's import as many again): each
    batch of them started a collection walking the whole heap, the run's log and everything
    imported, about an eighth of the time of a run figure.  Collection resumes afterwards.
    """

    @functools.wraps(fn)
    def paused(*args: Any, **kwargs: Any) -> Any:
        enabled = gc.isenabled()
        gc.disable()
        try:
            return fn(*args, **kwargs)
        finally:
            if enabled:
                gc.enable()

    return cast(_F, paused)


def _matplotlib() -> Any:
    try:
        import matplotlib
    except ImportError as exc:
        raise RRToolkitError(
            "figures need matplotlib; install it with: pip install 'rr-toolkit[plot]'"
        ) from exc
    return matplotlib


def pyplot() -> Any:
    """matplotlib.pyplot on the non-interactive Agg backend (clear error without matplotlib)."""
    matplotlib = _matplotlib()
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _figure(width_in: float, height_in: float) -> Any:
    """A pyplot-free Figure with an Agg canvas (savefig works without a backend switch)."""
    _matplotlib()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=_DPI)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Any, path: str | Path | None, drawn: bool = False, tight: bool = False) -> None:
    """Write ``fig`` at ``path``, its format chosen by the suffix.

    A PNG is compressed at zlib level 1, not 6: about 10 % larger, encoded in half the time.
    ``drawn``: the canvas holds the figure as it is; a PNG is then written from its pixels,
    as ``savefig`` writes them after drawing it again (other formats draw it again).
    ``tight``: cropped to what is drawn (``bbox_inches="tight"``): a legend outside the panels
    is never cut.
    """
    if path is not None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        crop = {"bbox_inches": "tight", "pad_inches": 0.15} if tight else {}
        if path.suffix.lower() != ".png":
            fig.savefig(path, dpi=_DPI, **crop)  # only PIL's formats take pil_kwargs
            return
        pil_kwargs = {"compress_level": 1}
        if drawn:
            from matplotlib.image import imsave

            pixels = fig.canvas.buffer_rgba()
            imsave(path, pixels, format="png", origin="upper", dpi=fig.dpi, pil_kwargs=pil_kwargs)
        else:
            fig.savefig(path, dpi=_DPI, pil_kwargs=pil_kwargs, **crop)


def decimate(values: np.ndarray, max_points: int = MAX_POINTS) -> np.ndarray:
    """Sorted row indices of ``values`` (n,) or (n, k) to draw: at most ~``max_points`` per column.

    The rows are cut into ``max_points // 3`` equal buckets; each keeps its first row and, for
    every column, its smallest and largest one, so no peak disappears.  The last row is kept.
    """
    if max_points < 3:
        raise InvalidInputError(f"max_points must be >= 3, got {max_points}")
    data = values.reshape(len(values), -1)
    n = len(data)
    if n <= max_points:
        return np.arange(n)
    buckets = max_points // 3
    size = -(-n // buckets)  # ceil
    padded = np.concatenate([data, np.repeat(data[-1:], buckets * size - n, axis=0)])
    blocks = padded.reshape(buckets, size, -1)
    starts = np.arange(buckets)[:, None] * size
    picks = [starts[:, 0], (starts + blocks.argmin(axis=1)).ravel()]
    picks.append((starts + blocks.argmax(axis=1)).ravel())
    return np.unique(np.minimum(np.concatenate([*picks, [n - 1]]), n - 1))


def _decimated(t: np.ndarray, values: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(t, column)`` of each column of ``values`` (n,) or (n, k), at the rows to draw."""
    rows = decimate(values)
    return [(t[rows], column[rows]) for column in np.atleast_2d(values.T)]


def _lines(ax: Any, t: np.ndarray, values: np.ndarray, names: Sequence[str], **style: Any) -> None:
    """One decimated line per column of ``values``, labelled ``names``."""
    for (x, y), name in zip(_decimated(t, values), names, strict=True):
        ax.plot(x, y, label=name, **style)


def _panel(ax: Any, title: str, ylabel: str, xlabel: str = "t [s]") -> None:
    """Title, unit-carrying axis labels, and few ticks (drawing ticks is most of the cost)."""
    from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator, NullLocator

    _title(ax, title)
    ax.set_xlabel(xlabel, fontsize=8, labelpad=1)
    ax.set_ylabel(ylabel, fontsize=8, labelpad=2)
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_minor_locator(NullLocator())
        if axis.get_scale() != "log":
            # Round steps only (a 20 s run: 0, 5, 10, 15, 20; matplotlib's default allows
            # multiples of 8 and 6: 0, 8, 16); the time axis takes one tick more.
            bins = 5 if axis is ax.xaxis else 3
            axis.set_major_locator(_in_view(MaxNLocator(bins, steps=_TICK_STEPS)))
            continue
        # Decades, or 1-2-5 steps when fewer than two powers of ten are in view; labelled in
        # plain text (the default labels are mathtext: parsing them costs 0.1 s).
        axis.set_major_locator(
            _in_view(LogLocator(numticks=5), LogLocator(subs=(1, 2, 5), numticks=5))
        )
        axis.set_major_formatter(FuncFormatter(_power_of_ten))
    ax.tick_params(labelsize=7, pad=2)
    ax.grid(True, alpha=0.25)
    # Values that hardly change got an offset over the value axis ("1e−7+1e−1", as long as a
    # title), which ran into the title: their labels carry the digits instead.  A power of
    # ten alone ("1e−5") is still drawn, at the right, away from the left-aligned title.
    if ax.get_yscale() == "linear":
        ax.ticklabel_format(axis="y", useOffset=False)
    offset = ax.yaxis.get_offset_text()
    offset.set_x(1.0)
    offset.set_horizontalalignment("right")


def _title(ax: Any, title: str) -> None:
    """A panel's title, at its left."""
    # A fixed title height spares matplotlib a search for top tick labels on every draw.
    ax.set_title(title, fontsize=9, loc="left", y=1.0, pad=4)


def _in_view(*locators: Any) -> Any:
    """The ticks inside the view of the first of ``locators`` giving two or more there.

    matplotlib builds a tick (five artists) for every location a locator returns, drawn or
    not: a third of them fell outside the view.  A later locator is the fallback for a view
    the first leaves with fewer than two labelled ticks (a log axis within one decade).
    """
    from matplotlib.ticker import Locator

    class InView(Locator):
        def set_axis(self, axis: Any) -> None:
            super().set_axis(axis)
            for locator in locators:
                locator.set_axis(axis)

        def __call__(self) -> Any:
            low, high = sorted(self.axis.get_view_interval())  # type: ignore[union-attr]
            slack = 1e-9 * (high - low)
            for locator in locators:
                locs = np.asarray(locator())
                locs = locs[(locs >= low - slack) & (locs <= high + slack)]
                if len(locs) >= 2:
                    break
            return locs

    return InView()


_SUPERSCRIPTS = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def _power_of_ten(value: float, _position: int | None = None) -> str:
    """A log axis's tick label as plain text: ``10⁻³`` for a power of ten, else ``%g``."""
    exponent = round(float(np.log10(value))) if value > 0 else 0
    if value > 0 and np.isclose(value, 10.0**exponent):
        return "10" + str(exponent).translate(_SUPERSCRIPTS)
    return f"{value:g}"


def _legend_right(ax: Any, ncol: int = 1) -> None:
    """The legend outside the panel's right edge (the layout leaves room for it)."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), ncol=ncol, **_LEGEND)


#: Arm configurations drawn in panel (a), evenly spaced over the run.
_ARM_POSES = 6


#: What of a :class:`~rr_toolkit.loop.simulator.SimulationLog` the run figure draws.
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
        axis.set_major_locator(_in_view(MaxNLocator(4)))  # more would crowd the slanted axes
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


@_gc_paused
def run_axes() -> tuple[Any, dict[str, Any]]:
    """The run figure of :func:`plot_run` before its data: ``(figure, {panel key: axes})``.

    Its 11 panels are placed, titled, labelled and scaled; nothing here depends on the run,
    so the figure process (:mod:`rr_toolkit.viz.figure_process`) builds it while the run goes on.
    """
    fig = _figure(17.0, 10.5)
    grid = fig.add_gridspec(
        3, 4, left=0.04, right=0.93, bottom=0.06, top=0.92, wspace=0.75, hspace=0.42
    )
    axes = {"path3d": _arm_axes(fig, grid[0:2, 0])}
    for key, (row, column), title, ylabel, log_scale in _RUN_PANELS:
        ax = axes[key] = fig.add_subplot(grid[row, column], label=key)
        if log_scale:
            ax.set_yscale("log")
        _panel(ax, title, ylabel)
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
    named = tuple(sorted(_most_adapted(log.a_hat, _LEGEND_ROWS)))
    return _RunFrame(float(log.t[-1]), log.n, log.m, tuple(parameter_names), named, title)


def _planned_frame(robot: Robot, m: int, cycles: int, dt_s: float, title: str) -> _RunFrame | None:
    """The frame of a run of ``cycles`` periods, known before it runs; ``None`` when it is not.

    With more parameters than (j)'s legend holds, the named ones are those that moved most
    in the run.  A run that ends early has another frame: :func:`_draw_run` then starts over.
    """
    if robot.l > _LEGEND_ROWS:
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


@_gc_paused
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
    ncol = 1 if frame.n < _LEGEND_ROWS else 2
    named, total = len(frame.named), len(frame.parameter_names)
    if named < total:
        axes["a_hat"].plot([], [], color="0.7", lw=0.6, label=f"{total - named} others")
        title = axes["a_hat"].get_title(loc="left")
        _title(axes["a_hat"], f"{title} ({named} that moved most named)")
    axes["error_norm"].axhline(1e-3, color="k", ls=":", lw=0.8, label="1 mm")
    for key, ax in axes.items():
        if key == "path3d":
            ax.set_visible(False)
            continue
        ax.set_xlim(*limits)
        if key in _LEGENDS or key.startswith("b0_"):
            _legend_right(ax, ncol if _LEGENDS.get(key) else 1)
        ax.yaxis.set_visible(False)
        for line in ax.lines:
            line.set_visible(False)
    fig.suptitle(frame.title, fontsize=12)
    fig.canvas.draw()
    return _Prepared(fig, axes, frame, lines, fig.canvas.copy_from_bbox(fig.bbox))


@_gc_paused
def _fill(prepared: _Prepared, log: SimulationLog, arm: Sequence[np.ndarray]) -> Any:
    """Give the prepared figure the run's values and draw what they decide over its frame."""
    fig, axes = prepared.fig, prepared.axes
    for (_, _, _, values_of), lines in prepared.lines:
        for line, (x, y) in zip(lines, _decimated(log.t, values_of(log)), strict=True):
            line.set_data(x, y)
    ax = axes["path3d"]
    rows = decimate(log.x)
    ax.computed_zorder = False  # draw in zorder: the desired path over the actual one
    for pts in arm:
        ax.plot(*pts.T, color="0.4", lw=1.0, marker="o", ms=2, alpha=0.7, zorder=1)
    ax.plot(*log.x[rows].T, color="tab:red", lw=2.2, alpha=0.8, label="x(t)", zorder=2)
    ax.plot(*log.x_d[rows].T, color="tab:blue", lw=1.2, ls=(0, (4, 2)), label="x_d(t)", zorder=3)
    first = _first_call_text(axes["step_time"], log)
    ax.legend(loc="upper left", **_LEGEND)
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
    shown = _first_call(first_us)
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


@_gc_paused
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
    _save(fig, path, drawn=True)
    return fig


def _most_adapted(a_hat: np.ndarray, count: int) -> set[int]:
    """Columns of â whose value moved most over the run (all of them when they are few)."""
    moved = np.abs(a_hat[-1] - a_hat[0])
    return set(np.argsort(-moved, kind="stable")[:count].tolist())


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


@_gc_paused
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
    fig = _figure(15.0, 10.0 if timed else 5.5)
    top = 0.45 if timed else 0.12
    grid = fig.add_gridspec(1, 2, left=0.06, right=0.8, bottom=top + 0.08, top=0.9, wspace=0.3)
    left, right = fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[0, 1])
    colours = {n: f"C{i % 10}" for i, names in enumerate(groups) for n in names}
    for index, names in enumerate(groups):
        log = logs[names[0]]
        style = {"color": colours[names[0]], "ls": ("-", "--", ":", "-.")[index // 10 % 4]}
        label = _group_name(names)
        _lines(left, log.t, np.maximum(log.error_norm(), 1e-12), [label], lw=0.9, **style)
        _lines(right, log.t, np.abs(log.u).max(axis=1), [label], lw=0.7, **style)
    left.set_yscale("log")
    left.axhline(1e-3, color="k", ls=":", lw=0.8)
    _panel(left, "(a) tracking error (1 mm dotted)", "‖e‖ [m]")
    _panel(right, "(b) largest joint speed", "max_i |u_i| [rad/s]")
    _legend_right(right, 1 if len(groups) <= 12 else 2)
    if timed:
        low = fig.add_gridspec(1, 2, left=0.16, right=0.8, bottom=0.06, top=top, wspace=0.3)
        _timing_panel(fig.add_subplot(low[0, 0]), timed, colours)
        _accuracy_time_panel(fig.add_subplot(low[0, 1]), logs, timed, colours)
    fig.suptitle(title, fontsize=12)
    _save(fig, path, tight=True)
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
    _panel(ax, "(c) time per cycle (whiskers 5-95 %)", "", "controller step time [µs]")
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
    labels = [f"{n}\n(first call {_first_call(timed[n][1])})" for n in names]
    ax.set_yticks(range(1, len(names) + 1), labels, fontsize=7)
    ax.set_ylim(len(names) + 0.5, 0.5)


def _first_call(us: float) -> str:
    """A time given in µs, with 3 significant digits in µs, ms or s."""
    if not np.isfinite(us):
        return "–"
    for unit, size in (("s", 1e6), ("ms", 1e3)):
        if us >= size:
            return f"{us / size:.3g} {unit}"
    return f"{us:.3g} µs"


def _accuracy_time_panel(
    ax: Any,
    logs: Mapping[str, SimulationLog],
    timed: Mapping[str, tuple[np.ndarray, float]],
    colours: Mapping[str, str],
) -> None:
    """(d): per controller, median step time against RMS ‖e‖ over the last half, with spreads."""
    for index, (name, (times, _)) in enumerate(timed.items()):
        style = {"color": colours[name], "marker": _SOLVER_MARKERS[index % 12]}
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
    _panel(
        ax,
        "(d) accuracy against time (bars: 25-75 %)",
        "RMS ‖e‖, last half [m]",
        "median step time [µs]",
    )
    _legend_right(ax, 1 if len(timed) <= 12 else 2)


#: Tolerance tiers in the order a solver's points are joined (qpbenchmark's low/mid/high).
_TIERS = ("low", "mid", "high", "default")
_TIER_MARKERS = {"low": "o", "mid": "s", "high": "^", "default": "D"}
_SOLVER_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "h", "*", "p")
#: Vertical offsets in a solver's row of panel (b): (low, mid, high, default) x (cold, warm).
_SLOT_OFFSETS = (-0.33, -0.23, -0.11, -0.01, 0.11, 0.21, 0.05, 0.15)
#: ‖u − u*‖∞ of exactly 0 (the ``exact`` reference itself) is drawn here on the log axis.
DISTANCE_FLOOR_RAD_S = 1e-16


def _number(row: Mapping[str, Any], key: str) -> float:
    try:
        return float(row[key])
    except (KeyError, TypeError, ValueError):
        return float("nan")


def _is_warm(row: Mapping[str, Any]) -> bool:
    return str(row.get("warm_start", "")).strip().lower() in ("true", "1", "yes")


def _solver_styles(labels: Iterable[str]) -> dict[str, dict[str, Any]]:
    """One colour (tab20) and one marker per solver label, stable in sorted order."""
    return {
        label: {"color": f"C{i}" if i < 10 else _tab20(i), "marker": _SOLVER_MARKERS[i % 12]}
        for i, label in enumerate(sorted(labels))
    }


def _tab20(index: int) -> Any:
    return _matplotlib().colormaps["tab20"]((2 * (index - 10) + 1) % 20)


@_gc_paused
def plot_solver_comparison(
    rows: Sequence[Mapping[str, Any]], path: str | Path | None = None, title: str = ""
) -> Any:
    """The solver comparison: time against accuracy, and success rate, one style per solver.

    ``rows`` are the rows of ``solver_comparison.csv`` (dicts as :class:`csv.DictReader`
    gives them, or with numbers): columns ``label``, ``tier``, ``warm_start``,
    ``median_solve_time_us``, ``max_dist_to_exact_rad_s``, ``success_rate`` (``status`` other
    than ``ok`` is skipped).  Left: median solve time [µs] against max ‖u − u*‖∞ [rad/s], a
    solver's tiers joined low → mid → high; filled = warm-started.  Right: success rate per
    solver, marker = tier.  Returns the Figure (and writes a PNG at ``path``).
    """
    usable = [
        r
        for r in rows
        if str(r.get("status", "ok")) == "ok" and _number(r, "median_solve_time_us") > 0
    ]
    if not usable:
        raise InvalidInputError("no row with status 'ok' and a solve time: nothing to plot")
    styles = _solver_styles({str(r["label"]) for r in usable})
    fig = _figure(15.0, 0.6 + max(5.0, 0.32 * len(styles)))
    left, right = fig.subplots(
        1, 2, gridspec_kw={"left": 0.06, "right": 0.91, "wspace": 0.55, "width_ratios": [3, 2]}
    )
    _time_accuracy_panel(left, usable, styles)
    _success_panel(right, usable, styles)
    fig.suptitle(title or "Solvers on the recorded control-loop QPs", fontsize=12)
    _save(fig, path)
    return fig


def _time_accuracy_panel(
    ax: Any, rows: Sequence[Mapping[str, Any]], styles: Mapping[str, dict[str, Any]]
) -> None:
    from matplotlib.lines import Line2D

    for label, style in styles.items():
        for warm in (False, True):
            mine = [r for r in rows if r["label"] == label and _is_warm(r) == warm]
            mine.sort(key=lambda r: _TIERS.index(r["tier"]) if r["tier"] in _TIERS else 9)
            x = [_number(r, "median_solve_time_us") for r in mine]
            y = [max(_number(r, "max_dist_to_exact_rad_s"), DISTANCE_FLOOR_RAD_S) for r in mine]
            face = style["color"] if warm else "white"
            ax.plot(x, y, color=style["color"], lw=0.8, alpha=0.6, ls="-" if warm else ":")
            ax.scatter(
                x,
                y,
                s=42,
                marker=style["marker"],
                edgecolors=style["color"],
                facecolors=face,
                linewidths=1.2,
                zorder=3,
            )
    ax.set_xscale("log")
    ax.set_yscale("log")
    _panel(ax, "(a) time against accuracy", "max ‖u − u*‖∞ [rad/s]", "median solve time [µs]")
    ax.text(
        0.01,
        0.01,
        f"0 drawn at {DISTANCE_FLOOR_RAD_S:g}",
        transform=ax.transAxes,
        fontsize=7,
        color="0.4",
    )
    handles = [
        Line2D([], [], color=s["color"], marker=s["marker"], ls="", label=label)
        for label, s in styles.items()
    ]
    handles += [
        Line2D([], [], color="0.3", marker="o", ls="-", label="warm start (filled)"),
        Line2D([], [], color="0.3", marker="o", mfc="white", ls=":", label="cold start"),
    ]
    ax.legend(
        handles=handles,
        title="solver",
        title_fontsize=8,
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        **_LEGEND,
    )


def _success_panel(
    ax: Any, rows: Sequence[Mapping[str, Any]], styles: Mapping[str, dict[str, Any]]
) -> None:
    from matplotlib.lines import Line2D

    labels = list(styles)
    for r in rows:
        label, tier = str(r["label"]), str(r["tier"])
        slot = 2 * _TIERS.index(tier) + _is_warm(r) if tier in _TIERS else 7
        y = labels.index(label) + _SLOT_OFFSETS[slot]  # side by side, not on top of each other
        color = styles[label]["color"]
        ax.scatter(
            _number(r, "success_rate"),
            y,
            marker=_TIER_MARKERS.get(tier, "x"),
            s=36,
            edgecolors=color,
            facecolors=color if _is_warm(r) else "white",
            zorder=3,
        )
    _panel(ax, "(b) success rate at the row's tolerance", "solver", "success rate [fraction]")
    ax.set_yticks(range(len(labels)), labels, fontsize=8)  # after _panel: it sets locators
    ax.set_ylim(len(labels) - 0.5, -0.5)
    ax.set_xlim(-0.05, 1.05)
    ax.set_xticks([0.0, 0.5, 1.0])  # a fraction: its ends labelled
    handles = [
        Line2D([], [], color="0.3", marker=m, ls="", label=f"tier {tier}")
        for tier, m in _TIER_MARKERS.items()
    ]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), **_LEGEND)
