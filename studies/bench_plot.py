"""What does ``--plot`` add to ``rr-toolkit simulate``?  Whole processes, side by side.

Question: issue 13 asks that plotting a run cost at most a quarter of simulating it.  A
benchmark, not a test: for each duration, every round runs ``python -m rr_toolkit simulate
--duration D --solver S --out run.csv`` and then the same command with ``--plot run.png``, each
as its own process, so matplotlib's import is counted as a user pays it; the two alternate
round after round (after one warm-up of each), so a machine whose load drifts slows both alike,
and each round's pair gives one ratio.  Figures are medians over the rounds.  The scenario is
the chapter's circle unless ``--scenario`` names another; the figure is checked to be written.

Rows (``--out``, default ``bench_plot.csv``; printed as a table too), one per duration:

* ``scenario``, ``duration_s`` — what was simulated, for how long [s]; ``solver`` — the
  ``--solver``; ``reps`` — rounds timed.
* ``simulate_wall_s``, ``plot_wall_s`` — median wall time of the process without and with
  ``--plot`` [s].
* ``simulate_cpu_s``, ``plot_cpu_s`` — median CPU time (user + system) of the same processes
  [s]: steadier than wall time on a shared machine.
* ``added_wall_s``, ``added_cpu_s`` — median over rounds of (with ``--plot`` − without) [s].
* ``added_ratio_wall``, ``added_ratio_cpu`` — median over rounds of that difference over the
  round's time without ``--plot`` (issue 13's target: ≤ 0.25).
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from rr_toolkit.errors import RRToolkitError
from rr_toolkit.reporting import write_rows

DURATIONS_S = (5.0, 20.0)
QUICK_DURATIONS_S = (0.2,)


@dataclass
class PlotCostRow:
    """One duration's figures (see the module docstring for the columns)."""

    scenario: str
    duration_s: float
    solver: str
    reps: int
    simulate_wall_s: float
    plot_wall_s: float
    simulate_cpu_s: float
    plot_cpu_s: float
    added_wall_s: float
    added_cpu_s: float
    added_ratio_wall: float
    added_ratio_cpu: float


def _positive(kind: type[int] | type[float]) -> Callable[[str], float]:
    """An argparse ``type`` accepting numbers of ``kind`` above 0 only."""

    def parse(text: str) -> float:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if not value > 0:
            raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
        return value

    parse.__name__ = kind.__name__
    return parse


def build_parser() -> argparse.ArgumentParser:
    """The benchmark's command line (``--help``); exit status 2 on a bad option."""
    parser = argparse.ArgumentParser(
        prog="bench_plot", description=__doc__.split("\n\n")[0], allow_abbrev=False
    )
    parser.add_argument("--out", type=Path, default=Path("bench_plot.csv"), help="CSV output")
    parser.add_argument(
        "--durations",
        type=_positive(float),
        nargs="+",
        help="simulated durations [s] (default: 5 20)",
    )
    parser.add_argument("--scenario", default="circle", help="simulate's --scenario (circle)")
    parser.add_argument("--solver", default="rnn", help="simulate's --solver (default rnn)")
    parser.add_argument(
        "--reps", type=_positive(int), default=7, help="timed rounds per duration (7)"
    )
    parser.add_argument(
        "--quick", action="store_true", help="one 0.2 s duration, one round, no warm-up"
    )
    return parser


def _run(argv: Sequence[str]) -> tuple[float, float]:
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


def measure(
    scenario: str, duration_s: float, solver: str, reps: int, warmup: int = 1
) -> PlotCostRow:
    """Time ``simulate`` with and without ``--plot``, interleaved, ``reps`` rounds."""
    with tempfile.TemporaryDirectory(prefix="bench_plot.") as folder:
        csv_path, png = Path(folder) / "run.csv", Path(folder) / "run.png"
        base = [sys.executable, "-m", "rr_toolkit", "simulate", "--scenario", scenario]
        base += ["--duration", f"{duration_s:g}", "--solver", solver, "--out", str(csv_path)]
        plotted = [*base, "--plot", str(png)]
        for _ in range(warmup):
            _run(base)
            _run(plotted)
        without, with_plot = [], []
        for _ in range(reps):
            without.append(_run(base))
            png.unlink(missing_ok=True)
            with_plot.append(_run(plotted))
            if not png.is_file() or png.stat().st_size == 0:
                raise RRToolkitError(f"simulate --plot wrote no figure at {png}")
    med = statistics.median
    added = [(b[0] - a[0], b[1] - a[1]) for a, b in zip(without, with_plot, strict=True)]
    return PlotCostRow(
        scenario=scenario,
        duration_s=duration_s,
        solver=solver,
        reps=reps,
        simulate_wall_s=med(a[0] for a in without),
        plot_wall_s=med(b[0] for b in with_plot),
        simulate_cpu_s=med(a[1] for a in without),
        plot_cpu_s=med(b[1] for b in with_plot),
        added_wall_s=med(d[0] for d in added),
        added_cpu_s=med(d[1] for d in added),
        added_ratio_wall=med(d[0] / a[0] for d, a in zip(added, without, strict=True)),
        added_ratio_cpu=med(d[1] / a[1] for d, a in zip(added, without, strict=True)),
    )


def print_table(rows: Sequence[PlotCostRow]) -> None:
    """The rows as a fixed-width table on stdout."""
    print(
        f"{'scenario':>12} {'duration':>9} {'simulate':>9} {'+plot':>9} {'added':>8} {'ratio':>6}"
        f" | {'sim cpu':>8} {'+plot cpu':>9} {'added':>8} {'ratio':>6}   (s; medians)"
    )
    for r in rows:
        print(
            f"{r.scenario:>12} {r.duration_s:>8g}s {r.simulate_wall_s:>9.3f} {r.plot_wall_s:>9.3f}"
            f" {r.added_wall_s:>8.3f} {r.added_ratio_wall:>6.2f}"
            f" | {r.simulate_cpu_s:>8.3f} {r.plot_cpu_s:>9.3f} {r.added_cpu_s:>8.3f}"
            f" {r.added_ratio_cpu:>6.2f}"
        )


def main(argv: Sequence[str] | None = None) -> int:
    """Command line (``--help``): 0 when every run was timed, 1 when a run failed."""
    args = build_parser().parse_args(argv)
    durations = QUICK_DURATIONS_S if args.quick else tuple(args.durations or DURATIONS_S)
    reps, warmup = (1, 0) if args.quick else (args.reps, 1)
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, "
        f"{platform.python_implementation()} {platform.python_version()}; "
        f"{reps} rounds of simulate / simulate --plot, interleaved"
    )
    try:
        rows = [measure(args.scenario, d, args.solver, reps, warmup) for d in durations]
    except RRToolkitError as exc:
        print(f"bench_plot: error: {exc}", file=sys.stderr)
        return 1
    print_table(rows)
    write_rows(args.out, rows, PlotCostRow)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
