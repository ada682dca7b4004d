"""The solver figure: time against accuracy, and success rate (:func:`plot_solver_comparison`)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.viz.figure_style import (
    LEGEND_STYLE,
    MARKERS,
    gc_paused,
    import_matplotlib,
    new_figure,
    style_panel,
    write_figure,
)

__all__ = ["DISTANCE_FLOOR_RAD_S", "plot_solver_comparison"]


#: Tolerance tiers in the order a solver's points are joined (qpbenchmark's low/mid/high).
_TIERS = ("low", "mid", "high", "default")
_TIER_MARKERS = {"low": "o", "mid": "s", "high": "^", "default": "D"}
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
        label: {"color": f"C{i}" if i < 10 else _tab20(i), "marker": MARKERS[i % 12]}
        for i, label in enumerate(sorted(labels))
    }


def _tab20(index: int) -> Any:
    return import_matplotlib().colormaps["tab20"]((2 * (index - 10) + 1) % 20)


@gc_paused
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
    fig = new_figure(15.0, 0.6 + max(5.0, 0.32 * len(styles)))
    left, right = fig.subplots(
        1, 2, gridspec_kw={"left": 0.06, "right": 0.91, "wspace": 0.55, "width_ratios": [3, 2]}
    )
    _time_accuracy_panel(left, usable, styles)
    _success_panel(right, usable, styles)
    fig.suptitle(title or "Solvers on the recorded control-loop QPs", fontsize=12)
    write_figure(fig, path)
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
    style_panel(ax, "(a) time against accuracy", "max ‖u − u*‖∞ [rad/s]", "median solve time [µs]")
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
        **LEGEND_STYLE,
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
    style_panel(ax, "(b) success rate at the row's tolerance", "solver", "success rate [fraction]")
    ax.set_yticks(range(len(labels)), labels, fontsize=8)  # after style_panel: it sets locators
    ax.set_ylim(len(labels) - 0.5, -0.5)
    ax.set_xlim(-0.05, 1.05)
    ax.set_xticks([0.0, 0.5, 1.0])  # a fraction: its ends labelled
    handles = [
        Line2D([], [], color="0.3", marker=m, ls="", label=f"tier {tier}")
        for tier, m in _TIER_MARKERS.items()
    ]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), **LEGEND_STYLE)
