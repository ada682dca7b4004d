"""What does ``--plot`` add to ``rr-toolkit simulate``?  Whole processes, side by side.

Question: issue 13 asks that plotting a run cost at most a quarter of simulating it.  A
benchmark, not a test: for each duration, every round runs ``python -m rr_toolkit simulate
--duration D --solver S --out run.csv`` and then the same command with ``--plot run.png``, each
as its own process, so matplotlib's import is counted as a user pays it; the two alternate
round after round (after one warm-up of each), so a machine whose load drifts slows both alike,
and each round's pair gives one ratio.  Figures are medians over the rounds.  The scenario is
the chapter's circle unless ``--scenario`` names another; the figure is checked to be written.

A study on the shared runner (``--out DIR`` writes ``DIR/bench_plot.csv`` and ``.md``;
``--resume``, ``--overwrite``, ``--quick``, exit status 0/1/2); one configuration per duration,
its rounds timed in one process.  Columns, one row per duration (printed as a table too):

* ``run_key``, ``status``, ``message`` — the runner's; ``scenario``, ``duration_s`` — what was
  simulated, for how long [s]; ``solver`` — the ``--solver``; ``reps`` — rounds timed.
* ``simulate_wall_s``, ``plot_wall_s`` — median wall time of the process without and with
  ``--plot`` [s].
* ``simulate_cpu_s``, ``plot_cpu_s`` — median CPU time (user + system) of the same processes
  [s], the figure process that ``simulate --plot`` waits for included
  (:mod:`rr_toolkit.viz.figure_process`): steadier than wall time on a shared machine.  That
  process takes the drawing off the run's path (wall time), not off the CPU.
* ``added_wall_s``, ``added_cpu_s`` — median over rounds of (with ``--plot`` − without) [s].
* ``added_ratio_wall``, ``added_ratio_cpu`` — median over rounds of that difference over the
  round's time without ``--plot`` (issue 13's target: ≤ 0.25).
* ``machine`` — where the configuration was timed.
"""

from __future__ import annotations

import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rr_toolkit import runner
from rr_toolkit.core.errors import RRToolkitError
from rr_toolkit.loop.scenarios import load_scenario
from rr_toolkit.viz.reporting import markdown_table, row_from_csv, save_figure, write_markdown

__all__ = ["Config", "PlotCostRow", "build_parser", "main", "measure", "run_one"]

DURATIONS_S = (5.0, 20.0)
QUICK_DURATIONS_S = (0.2,)
#: Timed rounds per duration (``--quick``: one, and no warm-up round).
REPS, QUICK_REPS = 7, 1


@dataclass(frozen=True)
class Config:
    """One duration: the ``simulate`` command line timed with and without ``--plot``."""

    scenario: str
    duration_s: float
    solver: str
    reps: int
    warmup: int = 1


@dataclass(frozen=True, kw_only=True)
class PlotCostRow(Config, runner.RunRow):
    """One duration's figures (see the module docstring for the columns)."""

    simulate_wall_s: float
    plot_wall_s: float
    simulate_cpu_s: float
    plot_cpu_s: float
    added_wall_s: float
    added_cpu_s: float
    added_ratio_wall: float
    added_ratio_cpu: float
    machine: str


def run_key(config: Config) -> str:
    """``SCENARIO/SOLVER/T=D/reps=R/warmup=W``: every setting that makes the figures."""
    return (
        f"{config.scenario}/{config.solver}/T={config.duration_s:g}/reps={config.reps}"
        f"/warmup={config.warmup}"
    )


def _timed(argv: Sequence[str]) -> tuple[float, float]:
    """Run ``argv`` to its end; its (wall, CPU) time [s].  A failed run is an error."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(argv, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        tail = done.stderr.strip().splitlines()[-1:] or ["(no message)"]
        raise RRToolkitError(f"{' '.join(argv[2:])} exited {done.returncode}: {tail[0]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def measure(config: Config) -> dict[str, float]:
    """Time ``simulate`` with and without ``--plot``, interleaved, ``config.reps`` rounds."""
    with tempfile.TemporaryDirectory(prefix="bench_plot.") as folder:
        csv_path, png = Path(folder) / "run.csv", Path(folder) / "run.png"
        base = [sys.executable, "-m", "rr_toolkit", "simulate", "--scenario", config.scenario]
        base += ["--duration", f"{config.duration_s:g}", "--solver", config.solver]
        base += ["--out", str(csv_path)]
        plotted = [*base, "--plot", str(png)]
        for _ in range(config.warmup):
            _timed(base)
            _timed(plotted)
        without, with_plot = [], []
        for _ in range(config.reps):
            without.append(_timed(base))
            png.unlink(missing_ok=True)
            with_plot.append(_timed(plotted))
            if not png.is_file() or png.stat().st_size == 0:
                raise RRToolkitError(f"simulate --plot wrote no figure at {png}")
    med = statistics.median
    added = [(b[0] - a[0], b[1] - a[1]) for a, b in zip(without, with_plot, strict=True)]
    return {
        "simulate_wall_s": med(a[0] for a in without),
        "plot_wall_s": med(b[0] for b in with_plot),
        "simulate_cpu_s": med(a[1] for a in without),
        "plot_cpu_s": med(b[1] for b in with_plot),
        "added_wall_s": med(d[0] for d in added),
        "added_cpu_s": med(d[1] for d in added),
        "added_ratio_wall": med(d[0] / a[0] for d, a in zip(added, without, strict=True)),
        "added_ratio_cpu": med(d[1] / a[1] for d, a in zip(added, without, strict=True)),
    }


def run_one(config: Config) -> PlotCostRow:
    """The sweep's function: one duration's rounds, timed in this process."""
    return runner.config_row(
        PlotCostRow, config, status="ok", machine=runner.machine_label(), **measure(config)
    )


def error_row(config: Config, key: str, message: str) -> PlotCostRow:
    """The row of a duration whose runs failed (its settings kept, figures empty)."""
    return runner.empty_row(PlotCostRow, key, message, config, machine=runner.machine_label())


#: Issue 13's bound on the time ``--plot`` adds, relative to the run without it.
TARGET = 0.25
COLUMNS = (
    *("scenario", "duration_s", "solver", "reps", "simulate_wall_s", "plot_wall_s"),
    *("added_wall_s", "added_ratio_wall", "added_cpu_s", "added_ratio_cpu"),
)


def write_report(results: Path, rows: list[dict[str, str]]) -> Path:
    """``bench_plot.md``: the table (also printed), the target, the failed durations."""
    ok = [row_from_csv(PlotCostRow, r) for r in rows if r["status"] == "ok"]
    table = markdown_table(ok, COLUMNS)
    print(table)
    lines = [
        "# What --plot adds to simulate (whole processes, medians)",
        "",
        f"Issue 13's target: added / simulate ≤ {TARGET}.",
        "",
        table,
    ]
    return write_markdown(results, lines, "added / simulate per duration", rows)


def plot(results: Path, rows: list[dict[str, str]]) -> Path:
    """``bench_plot.png``: added / simulate (wall and CPU) per duration, against the target."""
    from rr_toolkit.viz.figure_style import pyplot

    ok = [row_from_csv(PlotCostRow, r) for r in rows if r["status"] == "ok"]
    fig, ax = pyplot().subplots(figsize=(5, 3))
    places = range(len(ok))
    ax.bar([i - 0.2 for i in places], [r.added_ratio_wall for r in ok], 0.4, label="wall")
    ax.bar([i + 0.2 for i in places], [r.added_ratio_cpu for r in ok], 0.4, label="CPU")
    ax.axhline(TARGET, color="k", ls="--", lw=1, label=f"target {TARGET}")
    ax.set_xticks(list(places), [f"{r.scenario} {r.duration_s:g} s" for r in ok])
    ax.set_ylabel("added by --plot / simulate [-]")
    ax.legend()
    return save_figure(fig, results.with_suffix(".png"))


def build_parser() -> runner.StudyParser:
    """The study's command line: the shared flags and its own (``--help``)."""
    parser = runner.study_parser("bench_plot", __doc__, "results/bench_plot")
    parser.description = (parser.description or "") + runner.TIMING_NOTE
    durations = (DURATIONS_S, QUICK_DURATIONS_S)
    runner.add_grid_argument(
        parser, "--durations", *durations, runner.positive_float, "simulated durations [s]"
    )
    parser.add_argument("--scenario", default="circle", help="simulate's --scenario (circle)")
    parser.add_argument("--solver", default="rnn", help="simulate's --solver (default rnn)")
    runner.add_grid_argument(
        parser, "--reps", REPS, QUICK_REPS, runner.positive_int, "timed rounds per duration"
    )
    return parser


def _run(args: Any) -> int:
    with runner.usage_checks():  # names checked before any work: exit 2
        load_scenario(args.scenario)
        runner.check_solvers([args.solver])
    warmup = 0 if args.quick else 1
    configs = [Config(args.scenario, d, args.solver, args.reps, warmup) for d in args.durations]
    sweep = runner.Sweep(run_one, configs, run_key, PlotCostRow, error_row)
    return runner.run_study(sweep, args, write_report, plot, timing=True)


#: ``main(argv=None) -> int``: run the benchmark (``--help`` lists its flags and exit status).
main = runner.study_entry(build_parser, _run)

if __name__ == "__main__":
    raise SystemExit(runner.run_as_script(__file__))
