"""Where a sweep's configurations run: this process, a local process pool or a Dask cluster.

* ``workers = 1``: runs in this process (deterministic, easiest to debug).
* ``workers = N > 1``: a :class:`concurrent.futures.ProcessPoolExecutor` on this machine,
  capped at the cores this process may use (a one-line warning) and at the configurations to
  run (:func:`worker_count`).  Its workers die with the study
  (:mod:`rr_toolkit.runner.study_stop`: SIGKILL of the study included) and ignore SIGINT; the
  study ends them when it is stopped.
* ``scheduler = "tcp://HOST:PORT"`` (or a ``distributed.Client``): a Dask distributed cluster,
  through the ``concurrent.futures`` executor Dask's Client provides (``pip install
  'rr-toolkit[dask]'``).  An address that is none, or a scheduler that does not answer within
  :data:`SCHEDULER_TIMEOUT_S`, is a usage error before the results file is touched.
"""

from __future__ import annotations

import concurrent.futures as cf
import os
import sys
from collections.abc import Callable
from typing import Any

from rr_toolkit.runner import study_files, study_stop
from rr_toolkit.runner.exit_status import UsageError, program_name

__all__ = ["SCHEDULER_TIMEOUT_S", "open_executor", "worker_count"]

#: How long ``--scheduler ADDRESS`` may take to answer before it is refused [s].
SCHEDULER_TIMEOUT_S = 5.0


def _cores() -> int:
    """The cores this process may run on (its CPU affinity where the system tells it)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def worker_count(workers: int, configs: int) -> int:
    """``workers`` capped at the cores (with a one-line warning) and at the configurations."""
    cores = _cores()
    if workers > cores:
        print(
            f"{program_name()}: warning: --workers {workers} capped at {cores}, the cores "
            "this process may use (more workers than cores only compete for them)",
            file=sys.stderr,
        )
    return max(1, min(workers, cores, configs))


def _client(scheduler: Any) -> Any:
    """A Dask ``Client`` of ``scheduler`` (an address or a client), checked to answer.

    Raises :class:`UsageError` for an address that is not one, or a scheduler that does not
    answer within :data:`SCHEDULER_TIMEOUT_S`.
    """
    try:
        from distributed import Client
        from distributed.comm import registry
        from distributed.comm.addressing import parse_address
    except ImportError as exc:
        raise UsageError(
            "--scheduler needs Dask distributed; install it with: pip install 'rr-toolkit[dask]'"
        ) from exc
    if isinstance(scheduler, Client):
        return scheduler
    text = str(scheduler)
    try:
        scheme, _ = parse_address(text, strict=True)
    except ValueError:
        scheme = ""
    schemes = sorted(registry.backends)
    if scheme not in schemes:
        raise UsageError(
            f"--scheduler {text!r} is not a scheduler address; give SCHEME://HOST:PORT with "
            f"SCHEME one of: {', '.join(schemes)} (e.g. tcp://10.0.0.5:8786)"
        )
    try:
        return Client(text, timeout=SCHEDULER_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        raise UsageError(
            f"--scheduler {text}: no Dask scheduler could be reached (the wait is at most "
            f"{SCHEDULER_TIMEOUT_S:g} s): {' '.join(str(exc).split())[:120]}"
        ) from None


def open_executor(
    workers: int, scheduler: Any
) -> tuple[cf.Executor | None, Callable[[bool], None]]:
    """The executor of a sweep and ``close(stopped)``, which ends its workers when stopped."""
    if scheduler is not None:
        client = _client(scheduler)
        own = client is not scheduler
        return client.get_executor(), lambda stopped: client.close() if own else None
    if workers > 1:
        pool = cf.ProcessPoolExecutor(
            max_workers=workers,
            initializer=study_stop.start_worker,
            initargs=(os.getpid(), study_files.close_inherited_locks),
        )

        def close(stopped: bool) -> None:
            if stopped:
                study_stop.stop_workers(pool)
            else:
                pool.shutdown(cancel_futures=True)

        return pool, close
    return None, lambda stopped: None
