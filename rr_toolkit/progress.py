"""A progress bar for long command-line runs: on stderr, only on a terminal, only after a delay."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator

__all__ = ["PROGRESS_DELAY_S", "terminal_progress"]

#: A bar appears only once a run has lasted this long [s] (short runs stay quiet).
PROGRESS_DELAY_S = 3.0


@contextlib.contextmanager
def terminal_progress(total: int, desc: str) -> Iterator[Callable[[int], None] | None]:
    """Yield ``update(done)`` driving a tqdm bar of ``total`` steps, or ``None``.

    ``None`` (no bar) when stderr is not a terminal or tqdm is not installed
    (``pip install 'rr-toolkit[plot]'``); stdout is never written.
    """
    if not sys.stderr.isatty():
        yield None
        return
    try:
        from tqdm import tqdm
    except ImportError:
        yield None
        return
    bar = tqdm(
        total=total, desc=desc, unit="cycle", delay=PROGRESS_DELAY_S, file=sys.stderr, leave=False
    )

    def update(done: int) -> None:
        bar.update(done - bar.n)

    try:
        yield update
    finally:
        bar.close()
