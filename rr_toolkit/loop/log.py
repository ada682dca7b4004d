"""The log of a closed-loop run: one row per control period, its CSV file and its summary.

:class:`SimulationLog` is what :func:`rr_toolkit.loop.simulator.simulate` fills; it writes
itself to CSV (:meth:`SimulationLog.write_csv`, with ``meta=True`` also the CSV's sidecar
``<csv name>.meta.json``: the run's identity, :meth:`SimulationLog.describe`) and summarises
itself.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.core.outputs import atomic_output
from rr_toolkit.qp.result import Status

__all__ = [
    "CSV_META_KEYS",
    "CSV_META_SUFFIX",
    "STATUSES",
    "STATUS_CODES",
    "SimulationLog",
    "csv_meta_path",
    "log_bytes",
]

#: The statuses in the order of their integer codes in :attr:`SimulationLog.status`.
STATUSES: tuple[Status, ...] = tuple(Status)
#: Status -> integer code stored per cycle in :attr:`SimulationLog.status`.
STATUS_CODES: dict[Status, int] = {status: i for i, status in enumerate(STATUSES)}
#: Rows formatted at a time by :meth:`SimulationLog.write_csv`.
_CSV_CHUNK_ROWS = 4096
#: What the per-cycle CSV's sidecar adds to the CSV's name: ``run.csv`` -> ``run.csv.meta.json``
#: (never ``run.json``, a name a user may give the JSON summary).
CSV_META_SUFFIX = ".meta.json"
#: The run's identity in the sidecar (:meth:`SimulationLog.describe`): keys of
#: :attr:`SimulationLog.meta` (``None`` where the run did not set one).
CSV_META_KEYS = (
    "robot",
    "frame",
    "task",
    "scenario",
    "solver",
    "solver_settings",
    "theta0_rad",
    "theta0_source",
    "trajectory",
    "dt_s",
    "plant",
    "adapt",
    "adaptation",
)


def csv_meta_path(csv_path: str | os.PathLike[str]) -> Path:
    """The sidecar of the per-cycle CSV ``csv_path``: the same path + ``.meta.json``."""
    return Path(os.fspath(csv_path) + CSV_META_SUFFIX)


def _strict_json(payload: object) -> str:
    """Strict JSON (RFC 8259) of ``payload``: NaN and ±inf become ``null``, arrays lists."""

    def plain(value: object) -> object:
        return value.tolist() if isinstance(value, (np.ndarray, np.generic)) else str(value)

    loose = json.dumps(payload, default=plain)  # NaN / Infinity tokens, read back as None
    return json.dumps(json.loads(loose, parse_constant=lambda _: None), indent=2) + "\n"


def log_bytes(cycles: int, n: int, l: int, m: int = 3) -> int:
    """Memory [bytes] of a :class:`SimulationLog` of ``cycles`` rows (estimated before a run)."""
    one_row = SimulationLog(1, n, l, m)
    return cycles * sum(a.nbytes for a in vars(one_row).values() if isinstance(a, np.ndarray))


class SimulationLog:
    """Per-cycle arrays (one row per control period), the CSV writer and the summary."""

    def __init__(self, cycles: int, n: int, l: int, m: int = 3) -> None:
        if m not in (3, 6):
            raise InvalidInputError(f"m must be 3 (position) or 6 (pose), got {m!r}")
        self.n, self.l, self.m = n, l, m
        self.t = np.zeros(cycles)
        # Position rows: x_d, x, e; the pose task (m = 6) adds the orientation error e_o.
        self.x_d = np.zeros((cycles, 3))
        self.x = np.zeros((cycles, 3))
        self.e = np.zeros((cycles, 3))
        #: Orientation error log₃(R_d Rᵀ) per cycle [rad] (pose task; zero rows otherwise).
        self.e_o = np.zeros((cycles, 3 if m == 6 else 0))
        self.theta = np.zeros((cycles, n))
        self.u = np.zeros((cycles, n))
        self.lb = np.zeros((cycles, n))
        self.ub = np.zeros((cycles, n))
        self.b0 = np.zeros((cycles, m))
        self.J_hat_u = np.zeros((cycles, m))
        self.a_hat = np.zeros((cycles, l))
        self.status = np.zeros(cycles, dtype=int)
        self.iterations = np.zeros(cycles, dtype=int)
        self.solve_time_s = np.zeros(cycles)
        self.step_time_s = np.zeros(cycles)
        self.fallback = np.zeros(cycles, dtype=bool)
        #: How far the solver's answer was outside Ω before the controller clipped it [rad/s].
        self.clip = np.zeros(cycles)
        #: ‖θ̇ − u‖ at the end of each period [rad/s] (0 for the kinematic plant).
        self.velocity_error = np.zeros(cycles)
        self.box_violation = np.zeros(cycles)
        self.equality_residual = np.zeros(cycles)
        self.dist_to_exact = np.full(cycles, np.nan)
        self.cycles = 0
        self.diverged = False
        self.meta: dict[str, Any] = {}

    def trimmed(self) -> SimulationLog:
        """Drop unused rows (a diverged run stops early)."""
        k = self.cycles
        for name, value in vars(self).items():
            if isinstance(value, np.ndarray):
                setattr(self, name, value[:k])
        return self

    # ---------------------------------------------------------------------- CSV and tables
    def columns(self) -> list[str]:
        """CSV header: units in the names."""
        return [name for names, _, _ in self._blocks() for name in names]

    def _blocks(self) -> list[tuple[list[str], np.ndarray, str]]:
        """(column names, 2-D values, CSV format) of every column group, in CSV order."""
        axes = "xyz"
        task_rows = [f"{a}_m_s" for a in axes]
        if self.m == 6:
            task_rows += [f"w{a}_rad_s" for a in axes]
        joints = range(1, self.n + 1)
        numeric = [
            (["t_s"], self.t[:, None]),
            ([f"xd_{a}_m" for a in axes], self.x_d),
            ([f"x_{a}_m" for a in axes], self.x),
            ([f"e_{a}_m" for a in axes], self.e),
            ([f"e_o_{a}_rad" for a in axes if self.m == 6], self.e_o),
            ([f"theta_{i}_rad" for i in joints], self.theta),
            ([f"u_{i}_rad_s" for i in joints], self.u),
            ([f"b0_{r}" for r in task_rows], self.b0),
            ([f"Jhat_u_{r}" for r in task_rows], self.J_hat_u),
            ([f"a_hat_{i}_m" for i in range(1, self.l + 1)], self.a_hat),
        ]
        blocks = [(names, values, ".9g") for names, values in numeric]
        blocks += [
            (["status"], self.status_names()[:, None], "s"),
            (["iterations"], self.iterations[:, None], "d"),
            (["solve_time_us"], self.solve_time_s[:, None] * 1e6, ".2f"),
            (["step_time_us"], self.step_time_s[:, None] * 1e6, ".2f"),
            (["fallback"], self.fallback[:, None].astype(int), "d"),
            (
                ["box_violation_rad_s", "equality_residual_m_s", "dist_to_exact_rad_s"],
                np.column_stack([self.box_violation, self.equality_residual, self.dist_to_exact]),
                ".3g",
            ),
            (["velocity_error_rad_s"], self.velocity_error[:, None], ".3g"),
        ]
        return blocks

    def status_names(self) -> np.ndarray:
        """Per-cycle status as its name (``"optimal"``, ``"infeasible"``...; see STATUSES)."""
        names = np.array([status.value for status in STATUSES], dtype=object)
        return names[self.status]

    def to_dict(self) -> dict[str, np.ndarray]:
        """Column name (the CSV header's, units in the names) -> 1-D array of one row per cycle.

        ``status`` holds the names; :attr:`meta` (scenario, solver, dt_s...) is not included.
        """
        return {
            name: values[:, i]
            for names, values, _ in self._blocks()
            for i, name in enumerate(names)
        }

    def to_dataframe(self) -> Any:
        """The log as a ``pandas.DataFrame`` (columns of :meth:`to_dict`; ``attrs`` = meta).

        Raises:
            ImportError: pandas is not installed (``pip install pandas``).
        """
        try:
            import pandas as pd
        except ImportError as exc:
            raise ImportError(
                "SimulationLog.to_dataframe needs pandas: pip install pandas"
            ) from exc
        frame = pd.DataFrame(self.to_dict())
        frame.attrs.update(self.meta)
        return frame

    def describe(self, every: int = 1) -> dict[str, Any]:
        """The per-cycle CSV's sidecar: which run wrote it, and its columns.

        Every key of :data:`CSV_META_KEYS` from :attr:`meta` (``None`` where the run did not
        set one: :func:`~rr_toolkit.loop.scenario_run.run_scenario` sets them all), then
        ``cycles`` (of the run), ``csv_every`` (every ``every``-th cycle is a row) and
        ``columns`` (the CSV's header, :meth:`columns`).
        """
        return {
            **{key: self.meta.get(key) for key in CSV_META_KEYS},
            "cycles": int(self.cycles),
            "csv_every": every,
            "columns": self.columns(),
        }

    def write_csv(
        self, path: str | Path, every: int = 1, meta: bool | str | os.PathLike[str] = False
    ) -> Path:
        """Write the log (every ``every``-th cycle; 1 = all), atomically: never a partial file.

        The destination rule is :mod:`rr_toolkit.core.outputs` (a regular file or a new path;
        symbolic links followed; the umask respected).  The CSV is plain: one header line, one
        row per kept cycle (``pandas.read_csv`` and :class:`csv.DictReader` read it as is).

        ``meta=True`` also writes its sidecar :func:`csv_meta_path` (``run.csv.meta.json``
        beside ``path`` as given), ``meta=PATH`` writes it at PATH: the strict JSON (NaN as
        ``null``) of :meth:`describe`, under the same rule.  Both destinations are checked
        before either is written, and both files are complete before either replaces its
        target.  Returns the CSV file written.
        """
        if isinstance(every, bool) or not isinstance(every, int) or every < 1:
            raise InvalidInputError(f"every must be an integer >= 1, got {every!r}")
        sidecar: str | os.PathLike[str] | None = None
        if meta is True:
            sidecar = csv_meta_path(path)
        elif not isinstance(meta, bool):
            sidecar = meta
        with contextlib.ExitStack() as stack:  # both checked and complete, then both renamed
            handle = stack.enter_context(atomic_output(path, what="CSV file"))
            meta_handle = (
                None
                if sidecar is None
                else stack.enter_context(atomic_output(sidecar, what="the CSV's sidecar"))
            )
            self._write_rows(handle, every)
            if meta_handle is not None:
                meta_handle.write(_strict_json(self.describe(every)))
        return Path(os.path.realpath(path))

    def _write_rows(self, handle: Any, every: int) -> None:
        """The CSV text: the header, then every ``every``-th row in chunks of rows."""
        blocks = self._blocks()
        writer = csv.writer(handle)
        writer.writerow(self.columns())
        # In chunks of rows: the text of a long run never sits in memory all at once.
        for start in range(0, self.t.shape[0], _CSV_CHUNK_ROWS * every):
            rows = slice(start, start + _CSV_CHUNK_ROWS * every, every)
            cells = [
                [format(v, fmt) for v in column]
                for _, values, fmt in blocks
                for column in values[rows].T.tolist()
            ]
            writer.writerows(zip(*cells, strict=True))

    # -------------------------------------------------------------------------- summary
    def error_norm(self) -> np.ndarray:
        """‖e(t)‖ per cycle [m]."""
        return np.linalg.norm(self.e, axis=1)

    def convergence_time_s(self, threshold_m: float = 1e-3) -> float | None:
        """First time after which ‖e‖ stays below ``threshold_m``; None if it never does."""
        above = np.flatnonzero(self.error_norm() >= threshold_m)
        if above.size == 0:
            return float(self.t[0]) if self.cycles else None
        last = above[-1]
        if last + 1 >= self.cycles:
            return None
        return float(self.t[last + 1])

    def lyapunov_v3(self, true_parameters: np.ndarray, gamma: np.ndarray) -> np.ndarray:
        """V₃ = ½eᵀe + ½ãᵀΓ⁻¹ã per cycle (2.26), with ã = â − a."""
        a_tilde = self.a_hat - true_parameters
        return 0.5 * np.sum(self.e**2, axis=1) + 0.5 * np.sum(a_tilde**2 / gamma, axis=1)

    def summary(self, threshold_m: float = 1e-3, transient_s: float = 1.0) -> dict[str, Any]:
        """The JSON summary of the run (SPEC §4 closed-loop metrics).

        ``error_*_last_half`` are over t ≥ duration/2; ``peak_abs_error_after_transient_m`` per
        axis over t ≥ ``transient_s`` (where the chapter reads its square-corner peaks).
        """
        norm = self.error_norm()
        last_half = self.t >= self.t[-1] / 2 if self.cycles else np.zeros(0, dtype=bool)
        orientation = self._orientation_summary(last_half)
        after = self.t >= transient_s
        dt = float(self.t[1] - self.t[0]) if self.cycles > 1 else 0.0
        step_us = self.step_time_s * 1e6
        statuses = {s.value: int(np.sum(self.status == c)) for s, c in STATUS_CODES.items()}
        return {
            **self.meta,
            "cycles": int(self.cycles),
            "diverged": bool(self.diverged),
            "convergence_time_s": self.convergence_time_s(threshold_m),
            "convergence_threshold_m": threshold_m,
            "error_rms_last_half_m": float(np.sqrt(np.mean(norm[last_half] ** 2)))
            if last_half.any()
            else None,
            "error_max_last_half_m": float(norm[last_half].max()) if last_half.any() else None,
            "peak_abs_error_after_transient_m": (
                np.abs(self.e[after]).max(axis=0).tolist() if after.any() else None
            ),
            "transient_s": transient_s,
            "max_abs_u_rad_s": float(np.abs(self.u).max()) if self.cycles else None,
            "max_box_violation_rad_s": float(self.box_violation.max()) if self.cycles else None,
            "time_outside_omega_s": float(np.sum(self.box_violation > 1e-9) * dt),
            "max_equality_residual_m_s": float(self.equality_residual.max())
            if self.cycles
            else None,
            "max_dist_to_exact_rad_s": (
                float(np.nanmax(self.dist_to_exact))
                if np.isfinite(self.dist_to_exact).any()
                else None
            ),
            "fallback_count": int(self.fallback.sum()),
            "clipped_count": int(np.sum(self.clip > 0.0)),
            "status_counts": {k: v for k, v in statuses.items() if v},
            "final_a_hat_m": self.a_hat[-1].tolist() if self.cycles else None,
            "median_step_time_us": float(np.median(step_us)) if self.cycles else None,
            "p95_step_time_us": float(np.percentile(step_us, 95)) if self.cycles else None,
            "median_solve_time_us": float(np.median(self.solve_time_s) * 1e6)
            if self.cycles
            else None,
            **orientation,
        }

    def _orientation_summary(self, last_half: np.ndarray) -> dict[str, Any]:
        """Orientation-error metrics of a pose run [rad] (empty for a position run)."""
        if self.m != 6:
            return {}
        norm = np.linalg.norm(self.e_o, axis=1)
        some = bool(last_half.any())
        return {
            "orientation_error_rms_last_half_rad": float(np.sqrt(np.mean(norm[last_half] ** 2)))
            if some
            else None,
            "orientation_error_max_last_half_rad": float(norm[last_half].max()) if some else None,
        }
