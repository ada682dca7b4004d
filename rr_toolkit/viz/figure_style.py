"""The toolkit's figure style: matplotlib loaded lazily, fixed layouts, few ticks, decimation.

Shared by the figures (:mod:`rr_toolkit.viz.run_figure`, :mod:`rr_toolkit.viz.comparison_figure`,
:mod:`rr_toolkit.viz.solver_figure`).  matplotlib is an optional extra (``pip install
rr-toolkit[plot]``); :func:`import_matplotlib` imports it lazily and raises a clear error
without it.  A figure is a :class:`matplotlib.figure.Figure` without pyplot (:func:`new_figure`:
nothing is left open and no backend is switched; in a notebook the returned figure shows
itself), written by suffix when given a path (:func:`write_figure`).

Every axis carries its unit, every line with a name is in a legend, and the layout is fixed (no
constrained layout, which costs more than the drawing).  Long runs are decimated before
drawing: each panel keeps at most about :data:`MAX_POINTS` samples per line, taken as the
first, smallest and largest value of equal time buckets, so saturation and corner spikes
survive (:func:`decimate`).

What keeps a figure cheap (most of its cost is per-artist Python work in matplotlib, a tick,
five artists, is about 1 ms, not pixels): a locator builds only the ticks inside the view with
3 intervals per axis (:func:`in_view`), log axes are labelled in plain text (``10⁻³``: mathtext
labels would build a parser), the garbage collector is paused while a figure is built
(:func:`gc_paused`), and a PNG is written at zlib level 1.
"""

from __future__ import annotations

import functools
import gc
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar, cast

import numpy as np

from rr_toolkit.core.errors import InvalidInputError, RRToolkitError

__all__ = [
    "FIGURE_SUFFIXES",
    "LEGEND_ROWS",
    "LEGEND_STYLE",
    "MARKERS",
    "MAX_POINTS",
    "decimate",
    "decimated",
    "draw_lines",
    "gc_paused",
    "import_matplotlib",
    "in_view",
    "legend_right",
    "new_figure",
    "panel_title",
    "pyplot",
    "style_panel",
    "time_us_text",
    "write_figure",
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
LEGEND_ROWS = 9
LEGEND_STYLE = {"fontsize": 7, "framealpha": 0.8, "handlelength": 1.5, "borderaxespad": 0.3}
#: Markers of the points of one figure's series (controllers, solvers), in order.
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "h", "*", "p")


#: The multiples a linear axis's ticks may step by (times a power of ten).
_TICK_STEPS = (1, 2, 2.5, 5, 10)

_F = TypeVar("_F", bound=Callable[..., Any])


def gc_paused(fn: _F) -> _F:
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


def import_matplotlib() -> Any:
    """The matplotlib package; :class:`RRToolkitError` naming the install command without it."""
    try:
        import matplotlib
    except ImportError as exc:
        raise RRToolkitError(
            "figures need matplotlib; install it with: pip install 'rr-toolkit[plot]'"
        ) from exc
    return matplotlib


def pyplot() -> Any:
    """matplotlib.pyplot on the non-interactive Agg backend (clear error without matplotlib)."""
    matplotlib = import_matplotlib()
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def new_figure(width_in: float, height_in: float) -> Any:
    """A pyplot-free Figure with an Agg canvas (savefig works without a backend switch)."""
    import_matplotlib()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=_DPI)
    FigureCanvasAgg(fig)
    return fig


def write_figure(
    fig: Any, path: str | Path | None, drawn: bool = False, tight: bool = False
) -> None:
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


def decimated(t: np.ndarray, values: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(t, column)`` of each column of ``values`` (n,) or (n, k), at the rows to draw."""
    rows = decimate(values)
    return [(t[rows], column[rows]) for column in np.atleast_2d(values.T)]


def draw_lines(
    ax: Any, t: np.ndarray, values: np.ndarray, names: Sequence[str], **style: Any
) -> None:
    """One decimated line per column of ``values``, labelled ``names``."""
    for (x, y), name in zip(decimated(t, values), names, strict=True):
        ax.plot(x, y, label=name, **style)


def style_panel(ax: Any, title: str, ylabel: str, xlabel: str = "t [s]") -> None:
    """Title, unit-carrying axis labels, and few ticks (drawing ticks is most of the cost)."""
    from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator, NullLocator

    panel_title(ax, title)
    ax.set_xlabel(xlabel, fontsize=8, labelpad=1)
    ax.set_ylabel(ylabel, fontsize=8, labelpad=2)
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_minor_locator(NullLocator())
        if axis.get_scale() != "log":
            # Round steps only (a 20 s run: 0, 5, 10, 15, 20; matplotlib's default allows
            # multiples of 8 and 6: 0, 8, 16); the time axis takes one tick more.
            bins = 5 if axis is ax.xaxis else 3
            axis.set_major_locator(in_view(MaxNLocator(bins, steps=_TICK_STEPS)))
            continue
        # Decades, or 1-2-5 steps when fewer than two powers of ten are in view; labelled in
        # plain text (the default labels are mathtext: parsing them costs 0.1 s).
        axis.set_major_locator(
            in_view(LogLocator(numticks=5), LogLocator(subs=(1, 2, 5), numticks=5))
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


def panel_title(ax: Any, title: str) -> None:
    """A panel's title, at its left."""
    # A fixed title height spares matplotlib a search for top tick labels on every draw.
    ax.set_title(title, fontsize=9, loc="left", y=1.0, pad=4)


def in_view(*locators: Any) -> Any:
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


def legend_right(ax: Any, ncol: int = 1) -> None:
    """The legend outside the panel's right edge (the layout leaves room for it)."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), ncol=ncol, **LEGEND_STYLE)


def time_us_text(us: float) -> str:
    """A time given in µs, with 3 significant digits in µs, ms or s."""
    if not np.isfinite(us):
        return "–"
    for unit, size in (("s", 1e6), ("ms", 1e3)):
        if us >= size:
            return f"{us / size:.3g} {unit}"
    return f"{us:.3g} µs"
