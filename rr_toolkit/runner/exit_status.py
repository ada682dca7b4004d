"""How a study ends: its exit statuses, the errors behind them, the name it prints under.

**Exit status** of a study's ``main`` (:data:`EXIT_STATUS_HELP`): 0 it ran, 1 every
configuration failed (or a worker process died: :class:`WorkerDiedError`), 2 a usage error
found before any work (:class:`UsageError`), 74 a file could not be written
(:class:`StudyWriteError`), 130 / 143 stopped by SIGINT / SIGTERM
(:mod:`rr_toolkit.runner.study_stop`; the rows written stay resumable).  Each is one line on
stderr at most (:func:`rr_toolkit.runner.study.study_main`), under the study's name
(:func:`program_name`).
"""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Iterator

from rr_toolkit.core.errors import InvalidInputError, RRToolkitError

__all__ = [
    "EXIT_ALL_FAILED",
    "EXIT_OK",
    "EXIT_STATUS_HELP",
    "EXIT_STOPPED_HELP",
    "EXIT_USAGE",
    "EXIT_WRITE_FAILED",
    "StudyWriteError",
    "UsageError",
    "WorkerDiedError",
    "program_name",
    "study_program",
    "usage_checks",
]

EXIT_OK = 0
EXIT_ALL_FAILED = 1
EXIT_USAGE = 2
#: A file of the study could not be written (``EX_IOERR``, as ``rr-toolkit`` gives).
EXIT_WRITE_FAILED = 74
EXIT_STATUS_HELP = (
    "exit status: 0 the study ran (a configuration that failed is a row with status 'error', "
    "listed in the report); 1 every configuration failed, or a worker process died (the rows "
    "written stay); 2 usage error (a bad option or name, "
    "an output folder in use or holding files the study must not touch, a scheduler that does "
    "not answer): nothing was run; 74 a file of the study could not be written (a full disk): "
    "the rows written before stay; 130 / 143 stopped by SIGINT (Ctrl-C) / SIGTERM: the rows "
    "written stay, --resume continues"
)
#: What the exit statuses 130 and 143 mean (part of :data:`EXIT_STATUS_HELP`).
EXIT_STOPPED_HELP = "130 / 143 stopped by SIGINT (Ctrl-C) / SIGTERM"

#: The program name errors are printed under (set by :func:`study_program`).
_PROG: contextvars.ContextVar[str] = contextvars.ContextVar("study_prog")


class WorkerDiedError(RRToolkitError):
    """A worker process died under a configuration (killed, out of memory): exit status 1."""


class StudyWriteError(RRToolkitError):
    """A file of the study could not be written (a full disk...): one line, exit status 74."""


class UsageError(InvalidInputError):
    """A bad command line or output folder, found before any work (exit status 2)."""


@contextlib.contextmanager
def usage_checks() -> Iterator[None]:
    """Turn every toolkit error raised inside into a :class:`UsageError` (checks before work)."""
    try:
        yield
    except UsageError:
        raise
    except RRToolkitError as exc:
        raise UsageError(str(exc)) from exc


@contextlib.contextmanager
def study_program(prog: str) -> Iterator[None]:
    """Inside, the study's messages are printed under ``prog`` (:func:`program_name`)."""
    token = _PROG.set(prog)
    try:
        yield
    finally:
        _PROG.reset(token)


def program_name(default: str = "study") -> str:
    """The name a study's messages start with: its parser's ``prog``, else ``default``."""
    return _PROG.get(default)
