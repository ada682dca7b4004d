"""``rr-toolkit simulate``'s outputs: ``--plot`` checked before the run, then drawn beside it.

The figure process (:class:`rr_toolkit.viz.figure_process.RunFigureProcess`) draws while the
per-cycle CSV (``--out``) and its sidecar (``<--out>.meta.json``, the run's identity:
:meth:`rr_toolkit.loop.log.SimulationLog.describe`) are written; ``--animate`` writes the 3-D
animation after the run.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.core.outputs import atomic_path, check_output_file

__all__ = [
    "TEX_SYSTEMS",
    "csv_meta_target",
    "figure_inputs",
    "plot_target",
    "write_animation",
    "write_outputs",
]


#: The LaTeX programs matplotlib's PGF backend can measure text with (``pgf.texsystem``).
TEX_SYSTEMS = ("xelatex", "lualatex", "pdflatex")


def plot_target(path: Path) -> Path:
    """``--plot``: checked before the run (matplotlib installed, a known extension).

    The formats every supported matplotlib writes are known without importing it (0.3 s,
    which the figure process pays beside the run); another suffix asks the installed one.
    """
    from rr_toolkit.viz.figure_style import FIGURE_SUFFIXES

    if importlib.util.find_spec("matplotlib") is None:
        raise InvalidInputError("--plot needs matplotlib: pip install 'rr-toolkit[plot]'")
    suffixes: Sequence[str] = FIGURE_SUFFIXES
    if path.suffix.lower() not in FIGURE_SUFFIXES:
        from matplotlib.backend_bases import FigureCanvasBase

        suffixes = [f".{ext}" for ext in FigureCanvasBase.get_supported_filetypes()]
    checked = check_output_file(path, what="--plot", suffixes=suffixes)
    if path.suffix.lower() == ".pgf" and not any(shutil.which(tex) for tex in TEX_SYSTEMS):
        raise InvalidInputError(
            f"--plot {path}: matplotlib writes .pgf through LaTeX, and none of "
            f"{', '.join(TEX_SYSTEMS)} is on PATH; write .pdf or .svg instead"
        )
    return checked


def csv_meta_target(out: Path) -> Path:
    """``--out``'s sidecar ``OUT.meta.json``, checked before the run as ``--out`` is."""
    from rr_toolkit.loop.log import csv_meta_path

    return check_output_file(csv_meta_path(out), what="--out's sidecar")


def figure_inputs(
    args: argparse.Namespace, scenario: Any, cycles: int, figure: Any
) -> tuple[Any, str]:
    """``--plot``'s robot and title, before the run; the figure process is told its frame."""
    robot, title = scenario.build_robot(), f"{scenario.name} - {args.solver}"
    if figure is not None:
        from rr_toolkit.loop.controller import TASK_DIMENSIONS
        from rr_toolkit.viz.run_figure import _planned_frame

        m = TASK_DIMENSIONS[scenario.task]
        frame = _planned_frame(robot, m, cycles, scenario.dt_s, title)
        if frame is not None:
            figure.prepare(frame)
    return robot, title


def write_outputs(
    args: argparse.Namespace,
    run: tuple[Any, dict[str, Any]],
    csv: tuple[Path | None, Path | None],
    plot: Path | None,
    drawing: tuple[Any, str],
    figure: Any,
) -> None:
    """``--out`` and ``--plot``: the figure process (if any) draws while the CSV is written.

    ``csv`` is the checked ``--out`` and its sidecar (:func:`csv_meta_target`), both written
    or neither; ``drawing`` is :func:`figure_inputs`'s robot and title (unused without
    ``--plot``).
    """
    from rr_toolkit.loop.log import csv_meta_path

    log, summary = run
    out, out_meta = csv
    target = plot if plot is not None and log.cycles > 0 else None
    with contextlib.ExitStack() as stack:
        if target is not None:
            tmp = stack.enter_context(atomic_path(target, what="--plot"))
            robot, title = drawing
            if figure is not None:
                figure.submit(log, robot, tmp, title)
        if out is not None:
            log.write_csv(out, meta=out_meta or True)
            summary["csv"] = str(args.out)
            summary["csv_meta"] = str(csv_meta_path(args.out))
        if target is not None and figure is not None:
            figure.wait()
        elif target is not None:
            from rr_toolkit.viz.run_figure import plot_run

            plot_run(log, robot, tmp, title)
    if target is not None:
        summary["plot"] = str(args.plot)
    elif plot is not None:
        print("rr-toolkit simulate: no cycle to plot; --plot not written", file=sys.stderr)


def write_animation(args: argparse.Namespace, log: Any, scenario: Any, path: Path) -> str:
    """``--animate``: the self-contained 3-D animation of the run at ``path``; its name."""
    from rr_toolkit.viz.animation import mesh_source
    from rr_toolkit.viz.animation import write_animation as write_html

    write_html(
        log,
        scenario.build_robot(),
        path,
        title=f"{scenario.name} - {args.solver}",
        **mesh_source(scenario.robot),  # a robot by path: its URDF's meshes
    )
    return str(args.animate)
