"""``rr-toolkit export-qps``: record closed-loop QPs and write them as a qpbenchmark test set.

The command line of :mod:`rr_toolkit.analysis.qp_export`: the flags, then
:func:`~rr_toolkit.analysis.qp_export.export_runs` once every argument is checked.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rr_toolkit.core.errors import InvalidInputError

__all__ = ["register", "run_export"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``export-qps`` verb to the CLI's sub-parsers."""
    from rr_toolkit.analysis.qp_export import TEST_SET_CLASS, TEST_SET_MODULE
    from rr_toolkit.runner.arguments import add_scenario_arguments

    p = sub.add_parser(
        "export-qps",
        help="record the QPs of closed-loop runs and write them as a qpbenchmark test set",
        description="Run each --scenario closed loop (the exact solver closing the loop), keep "
        "every K-th QP (2.10) the controller poses, and write DIR/problems/NAME.npz (qpsolvers "
        "format: P = W, q = 0, A = J_hat, b = b0, lb, ub), DIR/index.csv (where each QP was "
        f"recorded), DIR/{TEST_SET_MODULE}.py (a qpbenchmark TestSet subclass "
        f"{TEST_SET_CLASS} yielding the problems) and DIR/README.md. Then: pip install "
        f"qpbenchmark; qpbenchmark DIR/{TEST_SET_MODULE}.py run.",
    )
    add_scenario_arguments(p, repeatable=True)
    p.add_argument(
        "--every",
        type=int,
        default=10,
        metavar="K",
        help="keep every K-th control period's QP (default 10: 2000 QPs per 20 s run)",
    )
    p.add_argument("--duration", type=float, help="override each run's length [s]")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the files of an earlier export in DIR (index.csv, README.md, the test "
        "set, problems/NAME.npz) and remove the problems its index listed; other files are "
        "never touched. Without it an existing file export-qps would write is refused",
    )
    p.set_defaults(handler=run_export)


def run_export(args: argparse.Namespace) -> int:
    """The ``export-qps`` handler: every argument and the output folder checked before any run."""
    from rr_toolkit.analysis.qp_export import check_export_folder, export_runs
    from rr_toolkit.loop.scenarios import load_scenario
    from rr_toolkit.runner.arguments import robot_from_args, say

    if args.every < 1:
        raise InvalidInputError(f"--every must be >= 1, got {args.every}")
    check_export_folder(args.out, what="--out", overwrite=args.overwrite)
    scenarios = []
    specs: list[str | None] = list(args.scenario or [None])
    for spec in specs:
        scenario = load_scenario(spec or "regulation").with_overrides(
            robot=robot_from_args(args), duration_s=args.duration
        )
        scenario.check()
        scenarios.append(scenario)
    done = export_runs(scenarios, specs, args.out, args.every, args.overwrite, what="--out")
    if done is None:
        print("rr-toolkit export-qps: the runs recorded no QP (exit 1)", file=sys.stderr)
        return 1
    count, module = done
    say(f"wrote {count} QPs to {args.out / 'problems'}; test set: {module}")
    return 0
