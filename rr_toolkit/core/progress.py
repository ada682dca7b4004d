"""A progress bar for long command-line runs: on stderr, only on a terminal, only after a delay."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator
from typing import Any

__all__ = ["PROGRESS_DELAY_S", "progress_bar", "terminal_progress"]

#: A bar appears only once a run has lasted this long [s] (short runs stay quiet).
PROGRESS_DELAY_S = 3.0


def _on_a_terminal() -> bool:
    """Whether stderr is a terminal (a closed or replaced stderr is not one)."""
    stream = sys.stderr
    try:
        return stream is not None and bool(stream.isatty())
    except (AttributeError, OSError, ValueError):
        return False


def progress_bar(
    total: int,
    desc: str,
    unit: str,
    *,
    terminal_only: bool = True,
    delay_s: float = 0.0,
    leave: bool | None = None,
) -> Any:
    """A tqdm bar of ``total`` ``unit``s on stderr, or ``None``.

    ``None`` when tqdm is not installed (``pip install 'rr-toolkit[plot]'``) or, with
    ``terminal_only`` (every command and study uses it), when stderr is not a terminal: a log
    file or a pipe never gets a bar's carriage returns.  It appears after ``delay_s`` seconds;
    ``leave`` keeps it as the last line at the end (default: only when not terminal-only; a
    study's bar stays).
    """
    if terminal_only and not _on_a_terminal():
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(
        total=total,
        desc=desc,
        unit=unit,
        delay=delay_s,
        file=sys.stderr,
        leave=not terminal_only if leave is None else leave,
        dynamic_ncols=True,
    )


@contextlib.contextmanager
def terminal_progress(total: int, desc: str) -> Iterator[Callable[[int], None] | None]:
    """Yield ``update(done)`` driving a bar of ``total`` cycles, or ``None``.

    Only on a terminal, after :data:`PROGRESS_DELAY_S` (:func:`progress_bar`); stdout is never
    written.
    """
    bar = progress_bar(total, desc, "cycle", delay_s=PROGRESS_DELAY_S)
    if bar is None:
        yield None
        return

    def update(done: int) -> None:
        bar.update(done - bar.n)

    try:
        yield update
    finally:
        bar.close()
