"""The ``rr-toolkit`` command line: one verb per capability, ``--help`` on each.

Exit codes (:data:`EXIT_CODES`): 0 done; 1 the run finished but failed (it diverged, or the
solver solved no cycle and every cycle fell back); 2 usage error or bad input (a one-line
message on stderr, before any work); 74 an output could not be written (a full disk, a folder
removed during the run, stdout full or closed: one line on stderr, the previous file intact);
130 interrupted; 141 stdout closed early (``| head``).
stdout carries only the verb's documented output (JSON, tables), written once the verb is done;
messages go to stderr.  JSON is strict: a non-finite number is written as ``null``.

One module a verb: :mod:`~rr_toolkit.cli.listings` (``robots``, ``solvers``,
``trajectories``), :mod:`~rr_toolkit.cli.kinematics`, :mod:`~rr_toolkit.cli.simulate`
(its outputs: :mod:`~rr_toolkit.cli.simulate_outputs`), :mod:`~rr_toolkit.cli.reproduce`,
:mod:`~rr_toolkit.cli.export` (``export-qps``); the argparse layer they share is
:mod:`rr_toolkit.cli._parsing`, the robot and scenario flags :mod:`rr_toolkit.runner.arguments`.
This module joins them into one parser and runs the verb.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import signal
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from rr_toolkit import __version__
from rr_toolkit.cli import export, kinematics, listings, reproduce, simulate
from rr_toolkit.cli._parsing import (
    EXIT_CODES,
    EXIT_OUTPUT_FAILED,
    EXTRA_VERBS,
    Handler,
    Parser,
    StdoutError,
    emit,
    join_negative_values,
    json_text,
    output_file,
    verb,
)
from rr_toolkit.cli.simulate_outputs import TEX_SYSTEMS
from rr_toolkit.core.errors import RRToolkitError
from rr_toolkit.core.outputs import OutputWriteError

if TYPE_CHECKING:
    from rr_toolkit.runner.arguments import (
        add_robot_arguments,
        add_scenario_arguments,
        looks_like_path,
        parse_setting,
        robot_from_args,
        say,
    )

__all__ = [
    "BLAS_THREADS",
    "EXIT_CODES",
    "EXIT_OUTPUT_FAILED",
    "TEX_SYSTEMS",
    "add_robot_arguments",
    "add_scenario_arguments",
    "build_parser",
    "json_text",
    "looks_like_path",
    "main",
    "output_file",
    "parse_command_line",
    "parse_setting",
    "robot_from_args",
    "say",
    "verb",
]

#: Names of :mod:`rr_toolkit.runner.arguments` that ``rr_toolkit.cli`` re-exports, imported on
#: first use: the runner package imports the whole study runner (numpy, Pinocchio), which
#: ``import rr_toolkit.cli`` does not.
_FROM_ARGUMENTS = (
    "add_robot_arguments",
    "add_scenario_arguments",
    "looks_like_path",
    "parse_setting",
    "robot_from_args",
    "say",
)


def __getattr__(name: str) -> Any:
    """The names of :data:`_FROM_ARGUMENTS`, from :mod:`rr_toolkit.runner.arguments`."""
    if name in _FROM_ARGUMENTS:
        from rr_toolkit.runner import arguments

        return getattr(arguments, name)
    raise AttributeError(f"module 'rr_toolkit.cli' has no attribute {name!r}")


#: The built-in verbs, in the order ``rr-toolkit --help`` lists them (then any :func:`verb`).
BUILT_IN_VERBS = (
    listings.register_robots,
    kinematics.register,
    listings.register_solvers,
    listings.register_trajectories,
    simulate.register,
    reproduce.register,
    export.register,
)


# ------------------------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    """The full argument parser: the built-in verbs, then those registered with :func:`verb`."""
    codes = "; ".join(f"{code} {meaning}" for code, meaning in EXIT_CODES.items())
    parser = Parser(
        prog="rr-toolkit",
        description="Velocity-level redundancy resolution under uncertain kinematics: robots, "
        "solvers, the chapter's closed loop, and studies. Run 'rr-toolkit VERB --help'.",
        epilog=f"Exit codes: {codes}.",
    )
    parser.add_argument("--version", action="version", version=f"rr-toolkit {__version__}")
    sub = parser.add_subparsers(dest="verb", metavar="VERB", required=True, parser_class=Parser)
    for register in (*BUILT_IN_VERBS, *EXTRA_VERBS):
        register(sub)
    return parser


def parse_command_line(argv: Sequence[str]) -> argparse.Namespace:
    """The parsed arguments of every verb but ``reproduce`` (negative number values joined)."""
    parser = build_parser()
    return parser.parse_args(join_negative_values(parser, list(argv)))


def _dispatch(argv: list[str]) -> int:
    """Run the verb: its stdout is held until it is done (nothing printed on an error).

    Errors: bad input exits 2 (:class:`RRToolkitError`), an output that could not be written
    (:class:`OutputWriteError`, another :class:`OSError`) exits :data:`EXIT_OUTPUT_FAILED`.
    """
    if argv[:1] == ["reproduce"]:
        return reproduce.run_reproduce(argv[1:])
    held = io.StringIO()
    try:  # --help and --version too: argparse itself ignores a failed write to stdout
        with contextlib.redirect_stdout(held):
            args = parse_command_line(argv)
    except SystemExit:
        emit(held.getvalue())
        raise
    from rr_toolkit.runner.arguments import HELD_OUTPUT

    handler: Handler = args.handler
    output = io.StringIO()
    HELD_OUTPUT.append(output)
    try:  # stray prints (a plugin's, a library's) go to stderr: stdout is the verb's alone
        with contextlib.redirect_stdout(sys.stderr):
            code = handler(args)
    except OutputWriteError as exc:
        print(f"rr-toolkit {args.verb}: error: {exc}", file=sys.stderr)
        return EXIT_OUTPUT_FAILED
    except RRToolkitError as exc:
        print(f"rr-toolkit {args.verb}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # found while working (a folder removed, a device failing...)
        where = f": {exc.filename}" if exc.filename else ""
        print(f"rr-toolkit {args.verb}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return EXIT_OUTPUT_FAILED
    finally:
        HELD_OUTPUT.remove(output)
    emit(output.getvalue())
    return code


#: OpenBLAS's thread-count variable: the command line sets it to 1 unless it is set already.
BLAS_THREADS = "OPENBLAS_NUM_THREADS"


def _one_blas_thread() -> None:
    """Run OpenBLAS on this thread only, unless :data:`BLAS_THREADS` says otherwise.

    The toolkit's matrices are a few dozen entries: OpenBLAS's worker threads (one per extra
    core, in numpy's and in scipy's copy of the library) never share the work, but wait for
    it spinning, 0.2 s of CPU in a 1 s ``simulate``, taken from the figure process's core.
    """
    os.environ.setdefault(BLAS_THREADS, "1")


def _draws_a_run(argv: Sequence[str]) -> bool:
    """Whether ``argv`` looks like ``simulate ... --plot FILE`` (a guess, made before parsing)."""
    return argv[:1] == ["simulate"] and any(
        token == "--plot" or token.startswith("--plot=") for token in argv
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``rr-toolkit`` console script; returns the exit code (EXIT_CODES).

    ``simulate --plot`` starts its figure process first of all, before the parser's imports
    (:func:`rr_toolkit.viz.figure_process.started_ahead`); it is ended if the guess was wrong.
    """
    if argv is None:  # this process's own command line, before numpy is imported
        _one_blas_thread()
    args = list(sys.argv[1:] if argv is None else argv)
    code, refusal = _environment_refusal()
    if refusal:
        print(f"rr-toolkit: error: {refusal}", file=sys.stderr)
        return code
    try:
        from rr_toolkit.viz.figure_process import started_ahead

        with started_ahead(_draws_a_run(args)):
            code = _dispatch(args)
        sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
        return code
    except KeyboardInterrupt:
        print("rr-toolkit: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader left (``| head``): send the rest of stdout nowhere, as a killed process.
        _stdout_to_devnull()
        return 128 + signal.SIGPIPE  # 141, what a process killed by SIGPIPE reports
    except StdoutError as exc:
        _stdout_to_devnull()
        print(f"rr-toolkit: error: cannot write to stdout ({exc})", file=sys.stderr)
        return EXIT_OUTPUT_FAILED


def _environment_refusal() -> tuple[int, str]:
    """Why the command cannot start here, with its exit code, or ``(0, "")``.

    With stdout closed (``>&-``) the output would be lost, and the next file opened would take
    descriptor 1 and receive it: refused before any work (74).  A current folder that was
    removed makes every relative path meaningless (2).
    """
    if sys.stdout is None:
        message = "stdout is closed (>&-): the output would be lost; redirect it to a file instead"
        return EXIT_OUTPUT_FAILED, message
    try:
        os.getcwd()
    except FileNotFoundError:
        return 2, "the current folder was removed; cd to an existing folder and run again"
    return 0, ""


def _stdout_to_devnull() -> None:
    """Point stdout at /dev/null: what is still buffered goes nowhere at interpreter exit."""
    try:
        fileno = sys.stdout.fileno()
    except (OSError, ValueError, AttributeError):
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, fileno)
    os.close(devnull)


if __name__ == "__main__":
    raise SystemExit(main())
