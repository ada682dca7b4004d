"""The bench's rows and its interleaved timer (``studies/bench_cycle.py``).

:class:`BenchRow` is one timed item (the CSV columns of the study's docstring); :class:`Rows`
adds one from samples [ns]; :func:`time_calls` times several callables side by side, item by
item, so a ratio between them compares figures of the same QP at the same moment.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rr_toolkit import runner
from rr_toolkit.qp.problem import VelocityQP


@dataclass
class BenchRow:
    """One timed item (see the module docstring for the columns)."""

    run_key: str
    status: str
    message: str
    robot: str
    group: str
    name: str
    median_us: float
    p95_us: float
    backend_us: float
    calls: int
    ratio: float
    ratio_of: str
    note: str
    machine: str


class Rows(list[BenchRow]):
    """The rows of one robot, with a shorthand to add one from samples [ns]."""

    def __init__(self, robot: str) -> None:
        super().__init__()
        self.robot = robot

    def add(
        self,
        group: str,
        name: str,
        samples_ns: Sequence[float],
        ratio: float = math.nan,
        ratio_of: str = "",
        note: str = "",
        backend_ns: Sequence[float] = (),
    ) -> float:
        """Append a row; returns its median [µs]."""
        med, p95 = stats_us(samples_ns)
        backend = stats_us(backend_ns)[0] if len(backend_ns) else math.nan
        self.timed(group, name, med, p95, len(samples_ns), ratio, ratio_of, note, backend)
        return med

    def timed(
        self,
        group: str,
        name: str,
        median_us: float,
        p95_us: float,
        calls: int,
        ratio: float,
        ratio_of: str,
        note: str,
        backend_us: float = math.nan,
    ) -> None:
        """Append a row of figures already in µs."""
        values = (self.robot, group, name, median_us, p95_us, backend_us, calls, ratio, ratio_of)
        self.append(BenchRow("", "ok", "", *values, note, runner.machine_label()))


def stats_us(samples_ns: Sequence[float]) -> tuple[float, float]:
    """``(median, p95)`` [µs] of samples in nanoseconds."""
    arr = np.asarray(samples_ns, dtype=float) / 1e3
    return float(np.median(arr)), float(np.percentile(arr, 95))


def time_calls(
    fns: Sequence[Callable[[int], Any]], items: int, reps: int, warmup: int = 200
) -> list[list[int]]:
    """Time several callables side by side: each rep calls every fn on item i in turn.

    Interleaving pairs the measurements (same item, same moment), so a ratio between two
    callables is not skewed by load drifting between blocks.  The warm-up is ``warmup`` calls
    of each, or ``reps`` when fewer (a slow item timed a few times is not warmed 200 times).
    """
    for k in range(min(warmup, reps)):
        for fn in fns:
            fn(k % items)
    samples: list[list[int]] = [[] for _ in fns]
    clock = time.perf_counter_ns
    for r in range(reps):
        i = r % items
        for slot, fn in zip(samples, fns, strict=True):
            t0 = clock()
            fn(i)
            slot.append(clock() - t0)
    return samples


def solve_into(solver: Any, qps: Sequence[VelocityQP], out: list[Any], i: int) -> None:
    out.append(solver.solve(qps[i]))


def solve_item(solver: Any, qps: Sequence[VelocityQP], i: int) -> Any:
    return solver.solve(qps[i])
