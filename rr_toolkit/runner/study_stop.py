"""How a study stops: SIGINT, SIGTERM and the death of its process end every worker.

* In the study's process, :func:`stop_signals` turns SIGTERM into :class:`Stopped` (SIGINT is
  Python's :class:`KeyboardInterrupt`); both derive from :class:`BaseException`, so a
  configuration's ``except Exception`` cannot swallow them.  :func:`exit_status` is the exit
  status of either: 128 + the signal's number (130 SIGINT, 143 SIGTERM).
* :func:`deferred_signals` holds both signals back in the main thread while a row is written
  (handled right after the write); a signal another thread takes can still land between two
  partial writes, so the results writer cuts a row it did not finish back off.
* A worker process starts with :func:`start_worker`: SIGINT ignored (a Ctrl-C at the terminal
  reaches the whole process group; the study stops its workers itself), SIGTERM at its default
  (die), and it dies with the study: on Linux ``prctl(PR_SET_PDEATHSIG, SIGKILL)``, everywhere a
  watchdog thread that ends the worker once the study's process is gone (SIGKILL of the study
  included).
* :func:`stop_workers` ends the workers of a pool at once (the study was stopped): SIGTERM,
  then SIGKILL after :data:`WORKER_GRACE_S`.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import ctypes
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from types import FrameType

__all__ = [
    "STOP_SIGNALS",
    "WATCHDOG_PERIOD_S",
    "WORKER_GRACE_S",
    "Stopped",
    "deferred_signals",
    "exit_status",
    "start_worker",
    "stop_signals",
    "stop_workers",
]

#: The signals that stop a study.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: How often a worker's watchdog looks for the study's process [s].
WATCHDOG_PERIOD_S = 0.5
#: How long a stopped worker has to end after SIGTERM before SIGKILL [s].
WORKER_GRACE_S = 3.0
_PR_SET_PDEATHSIG = 1


class Stopped(BaseException):
    """The study received a stop signal (SIGTERM); ``signum`` is its number."""

    def __init__(self, signum: int) -> None:
        super().__init__(f"stopped by {signal.Signals(signum).name}")
        self.signum = signum


def exit_status(exc: BaseException) -> int:
    """128 + the number of the signal that stopped the study (130 for a KeyboardInterrupt)."""
    return 128 + (exc.signum if isinstance(exc, Stopped) else int(signal.SIGINT))


def _raise_stopped(signum: int, frame: FrameType | None) -> None:
    raise Stopped(signum)


@contextlib.contextmanager
def stop_signals() -> Iterator[None]:
    """SIGTERM raises :class:`Stopped` inside (main thread only; restored afterwards)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_stopped)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def deferred_signals() -> Iterator[None]:
    """SIGINT and SIGTERM held back inside (delivered on leaving): a write is never split."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def _die_with_parent_linux() -> None:
    """``prctl(PR_SET_PDEATHSIG, SIGKILL)``: the kernel kills this process when its parent dies."""
    if not sys.platform.startswith("linux"):
        return
    with contextlib.suppress(OSError, AttributeError):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _watchdog(study_pid: int, parent_pid: int) -> None:
    while os.getppid() == parent_pid and _alive(study_pid):
        time.sleep(WATCHDOG_PERIOD_S)
    os._exit(128 + int(signal.SIGTERM))


def start_worker(study_pid: int, then: Callable[[], None] | None = None) -> None:
    """A worker process's initializer: signals, death with the study (module docstring).

    ``study_pid`` is the study's process id, taken before the pool started; ``then`` runs last
    (the runner drops the study's lock descriptors there).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # the study's own handler came with the fork
    _die_with_parent_linux()
    parent_pid = os.getppid()
    if not _alive(study_pid):  # the study died before the kernel was asked to tell us
        os._exit(128 + int(signal.SIGTERM))
    threading.Thread(
        target=_watchdog, args=(study_pid, parent_pid), name="study-watchdog", daemon=True
    ).start()
    if then is not None:
        then()


def stop_workers(pool: cf.ProcessPoolExecutor) -> None:
    """End every worker of ``pool`` now (SIGTERM, then SIGKILL) and shut the pool down."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    for process in processes:
        with contextlib.suppress(OSError, ValueError, AttributeError):
            process.terminate()
    deadline = time.monotonic() + WORKER_GRACE_S
    for process in processes:
        with contextlib.suppress(OSError, ValueError, AttributeError):
            process.join(max(0.0, deadline - time.monotonic()))
            if process.is_alive():
                process.kill()
                process.join(1.0)
    pool.shutdown(wait=False, cancel_futures=True)
    # The pool's manager thread closes its wake-up pipe on its way out; the interpreter's exit
    # hook writes to that pipe, so an exit racing the close printed "Exception ignored ...
    # OSError: [Errno 9] Bad file descriptor" after the one-line stop message.  Its workers are
    # gone, so it ends at once: wait for it (bounded).
    manager = getattr(pool, "_executor_manager_thread", None)
    if manager is not None:
        manager.join(WORKER_GRACE_S)
