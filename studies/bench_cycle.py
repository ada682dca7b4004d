"""Time per control cycle: raw library calls and the toolkit's pieces, side by side.

Question: how much does one control period cost with each solver, and how much of that is the
toolkit's own overhead rather than the libraries it calls?  A benchmark, not a test: every
figure is measured in one process, many repetitions after a warm-up; a ratio compares figures
of one configuration, timed interleaved in the same process (same QP, same moment).  The QPs
are the ones the chapter's circle scenario produces (recorded along a closed-loop run with the
``exact`` solver, after the first second); the infeasible ones are the first ≈ 300 periods of
``regulation`` (the chapter's θ(0)).

**Configurations** (one ``run_key`` each, the unit ``--resume`` keeps or runs; every ratio is
computed inside one configuration, so rows resumed from another run never meet in a ratio):

* ``ROBOT/pieces`` — the raw Pinocchio calls and the toolkit's pieces of a step (the ratio of
  ``Robot.position``/``jacobian``/``regressor`` to the raw call each wraps: the two timed again
  as an alternating pair);
* ``ROBOT/solver/NAME`` — one solver: its raw backend call(s) and the adapter timed
  interleaved (``raw``, ``solver`` rows), the distribution over the recorded QPs of
  ``solve_time_s − raw call`` (``overhead``: per QP the median over its reps, then median,
  p10, p90 and p95 over the QPs, and the per-QP adapter/raw ratio), its whole controller step
  with the raw Pinocchio calls of the step's reference timed again in this configuration
  (``step``; ``exact`` on both engines: its ``step_time_s``, and the whole ``Controller.step``
  call alone, over one FK + frame Jacobian call), its step on infeasible against feasible QPs
  (``infeasible``) and a whole scenario after a warm-up run (``scenario``; ``exact`` and
  ``rnn`` on both engines, and the step inside the compiled loop where it ran:
  ``studies/_bench_circle.py``);
* ``jaco2/peers/NAMES`` — Pink's and mink's whole ``solve_ik`` period (``studies/_peers.py``:
  same URDF, for mink through MuJoCo; same position task and speed box; DAQP) beside the
  toolkit's whole ``Controller.step`` call and, separately, its ``step_time_s``, all timed
  interleaved, with the peers' distance from the optimum of (2.10) and task residual (when
  pin-pink or mink and DAQP are installed and one of ``daqp``, ``qpsolvers:daqp``, ``exact``
  is benched);
* ``ROBOT/baselines/jmpi+dls+exact`` — the JMPI and DLS baselines' ``solve_time_s`` against
  ``exact``'s on the same QPs, timed interleaved, on the circle's feasible QPs and on the
  infeasible QPs of ``regulation``'s start (``baseline`` rows, always run);
* ``ROBOT/kernel`` — compiled against NumPy kernels of ``rnn`` (per track call, per converge
  solve and per integration step) and ``exact``, the whole ``exact`` step against its raw
  calls, and the 20 s circle with ``exact`` per kernel and engine, with its own raw Pinocchio
  reference;
* ``ROBOT/rnn_track`` — the RNN per integrator and step (when ``rnn`` is benched).

The key also names ``--reps``, ``--qps`` and ``--scenario-s``: resuming with other values is
refused.  ``--seed`` is accepted (every study takes it) and changes nothing: the bench is
deterministic.

**Workers.** ``--workers N > 1`` (or ``--scheduler``) is accepted with a one-line warning on
stderr: N configurations are timed at once and compete for the machine's cores and caches, so
the absolute figures are perturbed (the ratios, timed interleaved within one configuration,
less so).  Run with ``--workers 1`` (the default) for figures to report.

**Raw backend call** (the reference of a solver's ratio), two figures per direct adapter:

* ``raw`` — the library's own call(s) the adapter makes, on inputs already in the library's
  format (prepared before timing), reading the answer the adapter reads (u, multipliers,
  status): DAQP ``Model.update`` + ``Model.solve``; ``quadprog.solve_qp``; PIQP
  ``DenseSolver.update`` + ``solve``; Clarabel ``DefaultSolver.update`` + ``solve``; HiGHS
  row/bound replacement + ``setSolution`` + ``run`` + ``getSolution``; OSQP ``update`` +
  ``solve``; ProxQP ``update`` + ``solve``.  Each on its own persistent backend object with the
  adapter's settings, written next to its adapter (``raw_calls`` in ``solvers/<name>_.py``).
* ``raw+conv`` — the same calls plus the minimal conversion from the QP's arrays a direct user
  would write inside the loop (``np.concatenate`` of the bounds, ``np.hstack`` of quadprog's
  C, the CSC values of Clarabel's/OSQP's A).

For ``qpsolvers:<backend>`` the reference is ``qpsolvers.solve_qp`` on prepared matrices
(``solvers/qpsolvers_.py``'s ``raw_calls``).

Written into ``--out DIR``: ``bench_cycle.csv`` (the rows), ``bench_cycle.md`` (the table and
the machine) and ``bench_cycle.png`` (per solver: raw call, adapter and whole step); the table
is printed on stdout too.  Columns:

* ``run_key``, ``status`` (``ok`` / ``error``: the configuration raised, ``message`` says why).
* ``robot``; ``group`` — ``raw`` (a library called directly), ``piece`` (a toolkit piece),
  ``solver`` (a solver through the toolkit), ``step`` (the whole controller step, its own
  ``step_time_s``), ``infeasible`` (a step on infeasible QPs against one on feasible QPs, same
  solver), ``overhead`` (``solve_time_s − raw call`` over the QPs), ``peers`` (Pink's and
  mink's ``solve_ik`` and the toolkit step's whole call on the same position task),
  ``baseline`` (JMPI/DLS against ``exact``), ``kernel`` (compiled vs NumPy kernels),
  ``rnn_track``, ``scenario`` (a whole chapter scenario); ``name``.
* ``median_us``, ``p95_us`` — per call [µs] (``solver`` rows: ``solve_time_s``; a whole run,
  ``scenario`` and the circle's ``kernel`` rows: the loop's wall time per cycle, p95 of
  ``step_time_s``; the step in the compiled loop: its ``step_time_s`` over the cycles the
  compiled loop ran).
* ``backend_us`` — ``solver`` rows: median ``backend_time_s`` (``median_us − backend_us`` is
  the interface cost).
* ``calls`` — timed calls.
* ``ratio`` / ``ratio_of`` — what the ratio compares (``solver``: solve_time_s / raw; ``step``:
  step / (raw Pinocchio Jacobian + regressor + the solver's raw call); ``infeasible``:
  infeasible step / feasible step; ``overhead``: adapter/raw per QP, median over the QPs;
  ``peers``: a peer's whole call / the toolkit step's whole call, or the step's whole call /
  its ``step_time_s``; ``baseline``: baseline / exact ``solve_time_s``; a whole run: loop wall /
  (cycles × 4 × one raw Pinocchio FK + frame Jacobian call), issue 29's target ≤ 1; the step
  in the compiled loop: its median / one such call, target ≤ 3, as the ``step`` rows' note);
  ``note`` (a run's: its engine, ``log.meta["loop"]``, ``compiled_loop_cycles``).  The FK +
  frame Jacobian call is timed once per configuration, so a ``step`` row and the runs of its
  configuration share it.
* ``machine`` — where the configuration ran (CPU, cores, Python, NumPy, Pinocchio).

Run: ``python studies/bench_cycle.py --out results/bench_cycle`` (``--quick``: jaco2, ``daqp``
and ``exact``, few repetitions, 0.5 s scenarios: past the chapter's infeasible start, so the
compiled loop runs).
"""

from __future__ import annotations

import importlib.util
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rr_toolkit.studies._bench_kernel import kernel_rows, rnn_rows
from rr_toolkit.studies._bench_peers import peer_rows
from rr_toolkit.studies._bench_recording import Recorded, recording, scenario_for
from rr_toolkit.studies._bench_rows import BenchRow, Rows
from rr_toolkit.studies._bench_solver import (
    BASELINES,
    baseline_rows,
    infeasible_rows,
    piece_rows,
    pinocchio_raw,
    scenario_rows,
    solver_rows,
    step_rows,
)

from rr_toolkit import runner
from rr_toolkit.core.errors import UnknownNameError
from rr_toolkit.loop.scenarios import Scenario
from rr_toolkit.qp.registry import available_solvers, get_solver, solver_class
from rr_toolkit.viz.reporting import (
    failed_runs,
    markdown_table,
    row_from_csv,
    save_figure,
    write_text_atomic,
)

#: The solvers with a direct adapter (and a raw row), then the persistent built-ins.
DIRECT = ("daqp", "quadprog", "piqp", "clarabel", "highs", "osqp", "proxsuite")
#: The robots the bench has a scenario for (:func:`scenario_for`); the default list.
ROBOTS = ("jaco2", "panda")
#: Timed calls per item, recorded QPs cycled through, scenario length [s] (full run).
REPS, QPS, SCENARIO_S = 4000, 100, 20.0
#: The --quick form: one robot, two solvers, few repetitions, short scenarios.
QUICK_ROBOTS, QUICK_SOLVERS = ("jaco2",), ("daqp", "exact")
QUICK_REPS, QUICK_QPS, QUICK_SCENARIO_S = 60, 10, 0.5
#: The toolkit steps Pink's and mink's ``solve_ik`` are compared with (those benched).
PEER_STEPS = ("daqp", "qpsolvers:daqp", "exact")


# ------------------------------------------------------------------------ the study
@dataclass(frozen=True)
class Config:
    """One configuration: a part of the bench for one robot (module docstring).

    ``part`` is a key of :data:`PARTS`; ``solvers`` the solver(s) it times (``solver``: one;
    ``peers``: the toolkit steps compared; ``baselines``: the baselines and ``exact``; else
    empty).
    """

    robot: str
    part: str
    solvers: tuple[str, ...]
    reps: int
    qps: int
    scenario_s: float


def run_key(config: Config) -> str:
    """``ROBOT/PART[/SOLVERS]/reps=R/qps=Q/T=S``: every setting the figures depend on."""
    named = f"/{'+'.join(config.solvers)}" if config.solvers else ""
    return (
        f"{config.robot}/{config.part}{named}/reps={config.reps}/qps={config.qps}/"
        f"T={config.scenario_s:g}"
    )


def _circle(config: Config) -> tuple[Scenario, Recorded]:
    """The robot's circle scenario and its recorded feasible QPs (shared in a process)."""
    rec = recording(config.robot, "circle", config.qps, (1.0, 3.0), False)
    return scenario_for(config.robot), rec


def _pieces(rows: Rows, config: Config) -> None:
    scenario, rec = _circle(config)
    piece_rows(rows, scenario, rec, config.reps)


def _solver(rows: Rows, config: Config) -> None:
    """A solver's raw calls, adapter, step, infeasible step and scenario, in one process."""
    scenario, rec = _circle(config)
    solvers = list(config.solvers)
    pin_raw = pinocchio_raw(scenario, rec, config.reps)
    raw_us = solver_rows(rows, solvers, rec, config.reps)
    step_rows(rows, scenario, solvers, rec, config.reps, raw_us, pin_raw)
    discrete = [s for s in solvers if not solver_class(s).continuous]
    infeasible_rows(rows, scenario, discrete, config.reps, config.qps)
    scenario_rows(rows, scenario, solvers, config.scenario_s, pin_raw.fk_jacobian_us)


def _peers_part(rows: Rows, config: Config) -> None:
    scenario, rec = _circle(config)
    peer_rows(rows, scenario, rec, config.reps, config.solvers)


def _baselines(rows: Rows, config: Config) -> None:
    scenario, rec = _circle(config)
    bad = recording(config.robot, "regulation", config.qps, (0.0, 0.3), True)
    baseline_rows(rows, rec, bad, config.reps)


def _kernel(rows: Rows, config: Config) -> None:
    scenario, rec = _circle(config)
    pin_raw = pinocchio_raw(scenario, rec, config.reps)
    kernel_rows(rows, scenario, rec, config.reps, config.scenario_s, pin_raw)


def _rnn_track(rows: Rows, config: Config) -> None:
    rnn_rows(rows, _circle(config)[1], config.reps)


#: What each part times (module docstring).
PARTS: dict[str, Callable[[Rows, Config], None]] = {
    "pieces": _pieces,
    "solver": _solver,
    "peers": _peers_part,
    "baselines": _baselines,
    "kernel": _kernel,
    "rnn_track": _rnn_track,
}


def run_one(config: Config) -> list[BenchRow]:
    """The sweep's function: every row of one configuration."""
    rows = Rows(config.robot)
    PARTS[config.part](rows, config)
    return list(rows)


def error_row(config: Config, key: str, message: str) -> BenchRow:
    """The row of a configuration that raised: its robot, part and solvers kept."""
    return runner.empty_row(
        BenchRow,
        key,
        message,
        config,
        group=config.part,
        name="+".join(config.solvers) or config.part,
        ratio_of="",
        note="",
        machine=runner.machine_label(),
    )


def configurations(
    robots: Sequence[str], solvers: Sequence[str], reps: int, qps: int, scenario_s: float
) -> list[Config]:
    """The grid: per robot its pieces, each solver, the peers, the baselines, kernels, RNN."""
    # Pink's and mink's only path to a QP solver is qpsolvers; their backend here is DAQP.
    installed = any(importlib.util.find_spec(p) is not None for p in ("pink", "mink"))
    peer_lib = installed and "daqp" in available_solvers()
    peers = tuple(s for s in PEER_STEPS if s in solvers)
    configs: list[Config] = []
    for robot in robots:

        def part(name: str, named: tuple[str, ...] = (), robot: str = robot) -> Config:
            return Config(robot, name, named, reps, qps, scenario_s)

        configs += [part("pieces"), *(part("solver", (s,)) for s in solvers)]
        if peer_lib and peers and robot == "jaco2":
            configs.append(part("peers", peers))
        configs.append(part("baselines", (*BASELINES, "exact")))
        configs.append(part("kernel"))
        if "rnn" in solvers:
            configs.append(part("rnn_track"))
    return configs


# ----------------------------------------------------------------------- the report
#: Table order: the pieces, then each group across solvers, as one robot's table reads.
_SECTION = {"raw": 1, "solver": 1, "overhead": 1, "step": 2, "infeasible": 3, "peers": 4}
_SECTION |= {"baseline": 5, "kernel": 6, "rnn_track": 7, "scenario": 8}


def table_rows(rows: Sequence[dict[str, str]]) -> list[BenchRow]:
    """The CSV rows as :class:`BenchRow`, in table order (robot, then section, then as run)."""
    bench = [row_from_csv(BenchRow, r) for r in rows]
    robots = list(dict.fromkeys(r.robot for r in bench))

    def order(row: BenchRow) -> tuple[int, int]:
        part = row.run_key.split("/")[1] if "/" in row.run_key else ""
        section = 0 if part == "pieces" else _SECTION.get(row.group, 9)
        return robots.index(row.robot), section

    return sorted(bench, key=order)


def print_table(rows: Sequence[BenchRow]) -> None:
    """The rows as an aligned text table."""
    head = (
        f"{'robot':6} {'group':10} {'name':60} {'median_us':>10} {'p95_us':>9} "
        f"{'backend':>8} {'ratio':>7}"
    )
    print(head + "  ratio_of / note")
    for r in rows:
        if r.status == "error":
            print(f"{r.robot:6} {r.group:10} {r.name[:60]:60} ERROR: {r.message}")
            continue
        ratio = "" if math.isnan(r.ratio) else f"{r.ratio:7.2f}"
        backend = "" if math.isnan(r.backend_us) else f"{r.backend_us:8.2f}"
        cells = (
            f"{r.robot:6} {r.group:10} {r.name[:60]:60} {r.median_us:10.2f} "
            f"{r.p95_us:9.2f} {backend:>8} {ratio:>7}"
        )
        print(f"{cells}  {r.ratio_of}{' | ' + r.note if r.note else ''}")


def write_report(results: Path, rows: list[dict[str, str]]) -> Path:
    """Print the table; ``bench_cycle.md`` next to the results file (read from the rows)."""
    table = table_rows(rows)
    print_table(table)
    machines = sorted({r.machine for r in table if r.machine})
    columns = ["robot", "group", "name", "median_us", "p95_us", "backend_us", "ratio", "ratio_of"]
    lines = [
        "# Time per control cycle",
        "",
        "Medians and 95th percentiles per call [µs]; a ratio compares figures timed "
        "interleaved in one configuration (`run_key`).",
        "",
        *(f"Measured on: {m}" for m in machines),
        "",
        markdown_table([r for r in table if r.status != "error"], [*columns, "note"]),
        "",
        *(["## Failed configurations", "", *failed_runs(rows)] if failed_runs(rows) else []),
        "",
        f"![raw call, adapter and whole step per solver]({results.with_suffix('.png').name})",
        "",
    ]
    return write_text_atomic(results.with_suffix(".md"), "\n".join(lines))


def plot(results: Path, rows: list[dict[str, str]]) -> Path:
    """``bench_cycle.png``: per robot and solver, its raw call, adapter and whole step [µs]."""
    from rr_toolkit.viz.figure_style import pyplot

    table = [r for r in table_rows(rows) if r.status == "ok"]
    robots = list(dict.fromkeys(r.robot for r in table)) or ["(no rows)"]
    fig, axes = pyplot().subplots(1, len(robots), figsize=(6 * len(robots), 5), squeeze=False)
    for ax, robot in zip(axes[0], robots, strict=True):
        mine = [r for r in table if r.robot == robot]
        names = [r.name for r in mine if r.group == "solver"]
        raw = {r.name.split(": ")[0]: r.median_us for r in reversed(mine) if r.group == "raw"}
        figures = {
            "raw call": [raw.get(n, math.nan) for n in names],
            "adapter solve_time_s": [r.median_us for r in mine if r.group == "solver"],
            "whole step": [
                next((r.median_us for r in mine if r.name == f"controller step: {n}"), math.nan)
                for n in names
            ],
        }
        y = np.arange(len(names))
        for k, (label, values) in enumerate(figures.items()):
            ax.barh(y + (k - 1) * 0.27, values, height=0.27, label=label)
        ax.set_yticks(y, names)
        ax.set_xscale("log")
        ax.set_xlabel("median per call [µs]")
        ax.set_title(robot)
        ax.legend(fontsize="small")
    return save_figure(fig, results.with_suffix(".png"))


# ---------------------------------------------------------------------- command line
def build_parser() -> runner.StudyParser:
    """The study's command line: the shared flags and the bench's own."""
    parser = runner.study_parser("bench_cycle", __doc__, "results/bench_cycle")
    parser.description = (parser.description or "") + (
        runner.TIMING_NOTE + " --seed changes nothing (the bench is deterministic)."
    )
    parser.add_argument(
        "--robots", nargs="+", help=f"robots, of {', '.join(ROBOTS)} (default: all; quick: jaco2)"
    )
    parser.add_argument(
        "--solvers", nargs="+", help="solvers (default: every available; quick: daqp exact)"
    )
    runner.add_grid_argument(
        parser, "--reps", REPS, QUICK_REPS, runner.positive_int, "timed calls per item"
    )
    runner.add_grid_argument(
        parser, "--qps", QPS, QUICK_QPS, runner.positive_int, "recorded QPs cycled through"
    )
    runner.add_grid_argument(
        parser,
        "--scenario-s",
        SCENARIO_S,
        QUICK_SCENARIO_S,
        runner.positive_float,
        "whole-scenario length [s]",
    )
    return parser


def _names(args: Any) -> tuple[list[str], list[str]]:
    """The robots and solvers benched, every name checked (an unknown one: exit 2)."""
    robots = list(dict.fromkeys(args.robots or (QUICK_ROBOTS if args.quick else ROBOTS)))
    for robot in robots:
        if robot not in ROBOTS:
            hint = "the bench has a scenario for these only"
            raise UnknownNameError("robot", robot, ROBOTS, hint)
    if args.solvers:
        solvers = list(dict.fromkeys(args.solvers))
        for name in solvers:
            get_solver(name)  # unknown or not installed: the error names the choices
    elif args.quick:
        solvers = [s for s in QUICK_SOLVERS if s in available_solvers()]
    else:
        solvers = available_solvers()
    return robots, solvers


def _run(args: Any) -> int:
    with runner.usage_checks():
        robots, solvers = _names(args)
    configs = configurations(robots, solvers, args.reps, args.qps, args.scenario_s)
    sweep = runner.Sweep(run_one, configs, run_key, BenchRow, error_row)
    return runner.run_study(sweep, args, write_report, plot, timing=True)


#: ``main(argv=None) -> int``: run the bench (``--help`` lists its flags and exit status).
main = runner.study_entry(build_parser, _run)

if __name__ == "__main__":
    raise SystemExit(runner.run_as_script(__file__))
