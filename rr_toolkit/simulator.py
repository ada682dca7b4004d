"""The closed loop: the TRUE robot as the plant, a controller, a trajectory, and the log.

The per-cycle :class:`SimulationLog` writes itself to CSV and summarises itself.

Plant: ``θ̇ = u`` with u held over each control period (so ``θ ← θ + u dt`` is exact), x from the
TRUE model f(θ, a), optionally plus seeded Gaussian measurement noise.  The controller only sees
θ, the measured x, x_d and ẋ_d.
"""

from __future__ import annotations

import csv
import math
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .controller import Controller
from .errors import InvalidInputError
from .result import Status
from .trajectories import Trajectory

__all__ = ["SimulationConfig", "SimulationLog", "simulate"]

_STATUS_CODES = {status: i for i, status in enumerate(Status)}
_STATUS_NAMES = list(Status)


@dataclass
class SimulationConfig:
    """Run length and measurement model.

    Attributes:
        duration_s: simulated time [s].
        noise_std_m: standard deviation of the Gaussian noise on the measured x [m].
        seed: seed of the noise.
        record_accuracy: also solve every cycle's QP with the ``exact`` solver and log
            ‖u − u*‖∞ (outside the timed step; off in timing runs).
    """

    duration_s: float = 20.0
    noise_std_m: float = 0.0
    seed: int = 0
    record_accuracy: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise InvalidInputError(f"duration_s must be > 0, got {self.duration_s}")
        if not (math.isfinite(self.noise_std_m) and self.noise_std_m >= 0):
            raise InvalidInputError(f"noise_std_m must be >= 0, got {self.noise_std_m}")


class SimulationLog:
    """Per-cycle arrays (one row per control period), the CSV writer and the summary."""

    def __init__(self, cycles: int, n: int, l: int, m: int = 3) -> None:
        self.n, self.l, self.m = n, l, m
        self.t = np.zeros(cycles)
        self.x_d = np.zeros((cycles, m))
        self.x = np.zeros((cycles, m))
        self.e = np.zeros((cycles, m))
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

    # ------------------------------------------------------------------------------ CSV
    def columns(self) -> list[str]:
        """CSV header: units in the names."""
        axes = "xyz"[: self.m]
        cols = ["t_s"]
        cols += [f"xd_{a}_m" for a in axes] + [f"x_{a}_m" for a in axes]
        cols += [f"e_{a}_m" for a in axes]
        cols += [f"theta_{i + 1}_rad" for i in range(self.n)]
        cols += [f"u_{i + 1}_rad_s" for i in range(self.n)]
        cols += [f"b0_{a}_m_s" for a in axes] + [f"Jhat_u_{a}_m_s" for a in axes]
        cols += [f"a_hat_{i + 1}_m" for i in range(self.l)]
        cols += ["status", "iterations", "solve_time_us", "step_time_us", "fallback"]
        cols += ["box_violation_rad_s", "equality_residual_m_s", "dist_to_exact_rad_s"]
        return cols

    def write_csv(self, path: str | Path, every: int = 1) -> Path:
        """Write the log (every ``every``-th cycle; 1 = all), atomically: never a partial file."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        if every < 1:
            raise InvalidInputError(f"every must be >= 1, got {every}")
        rows = slice(None, None, every)
        numeric = np.column_stack(
            [self.t, self.x_d, self.x, self.e, self.theta, self.u, self.b0, self.J_hat_u]
            + [self.a_hat]
        )[rows]
        status = [_STATUS_NAMES[c].value for c in self.status[rows]]
        tail = np.column_stack([self.box_violation, self.equality_residual, self.dist_to_exact])[
            rows
        ]
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "w", newline="") as handle:
                writer = csv.writer(handle)
                writer.writerow(self.columns())
                for row, st, it, ts, tw, fb, tl in zip(
                    numeric.tolist(),
                    status,
                    self.iterations[rows].tolist(),
                    (self.solve_time_s[rows] * 1e6).tolist(),
                    (self.step_time_s[rows] * 1e6).tolist(),
                    self.fallback[rows].astype(int).tolist(),
                    tail.tolist(),
                    strict=True,
                ):
                    writer.writerow(
                        [
                            *(f"{v:.9g}" for v in row),
                            st,
                            it,
                            f"{ts:.2f}",
                            f"{tw:.2f}",
                            fb,
                            *(f"{v:.3g}" for v in tl),
                        ]
                    )
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path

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
        after = self.t >= transient_s
        dt = float(self.t[1] - self.t[0]) if self.cycles > 1 else 0.0
        step_us = self.step_time_s * 1e6
        statuses = {s.value: int(np.sum(self.status == c)) for s, c in _STATUS_CODES.items()}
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
        }


def simulate(
    controller: Controller,
    trajectory: Trajectory,
    theta0: np.ndarray,
    config: SimulationConfig | None = None,
) -> SimulationLog:
    """Run the closed loop for ``config.duration_s`` and return the log.

    A run whose state goes non-finite (a diverging integrator, say) stops there with
    ``log.diverged = True``; the log holds the cycles before it.
    """
    cfg = config or SimulationConfig()
    robot = controller.robot
    dt = controller.config.dt_s
    theta = robot.check_theta(theta0).copy()
    cycles = int(round(cfg.duration_s / dt))
    log = SimulationLog(cycles, robot.n, robot.l, robot.m)
    plant = robot.true_model
    rng = np.random.default_rng(cfg.seed)
    exact = None
    if cfg.record_accuracy:
        from .solver import get_solver

        exact = get_solver("exact")
    codes = _STATUS_CODES
    wall = time.perf_counter()
    for k in range(cycles):
        t = k * dt
        x_d, xd_dot = trajectory(t)
        x_true = plant.position(theta)
        x = x_true + rng.normal(0.0, cfg.noise_std_m, 3) if cfg.noise_std_m else x_true
        out = controller.step(theta, x, x_d, xd_dot)
        u, qp, result = out.u, out.qp, out.result
        if not np.isfinite(u).all():
            log.diverged = True
            break
        log.t[k] = t
        log.x_d[k] = x_d
        log.x[k] = x_true
        log.e[k] = x_d - x_true
        log.theta[k] = theta
        log.u[k] = u
        log.lb[k] = qp.lb
        log.ub[k] = qp.ub
        log.b0[k] = qp.b
        log.J_hat_u[k] = out.J_hat_u
        log.a_hat[k] = out.a_hat
        log.status[k] = codes[result.status]
        log.iterations[k] = result.iterations
        log.solve_time_s[k] = result.solve_time_s
        log.step_time_s[k] = out.step_time_s
        log.fallback[k] = out.fallback_used
        log.clip[k] = out.clip_rad_s
        if exact is not None:
            star = exact.solve(qp)
            if star.ok:
                log.dist_to_exact[k] = float(np.max(np.abs(u - star.u)))
        log.cycles = k + 1
        theta = theta + u * dt
    log.meta["wall_time_s"] = time.perf_counter() - wall
    log.meta["dt_s"] = dt
    log.trimmed()
    # Residuals of the applied command, vectorised over the run (kept out of the cycle).
    # The solver's answer's violation: what it left outside Ω, even where the controller's
    # Ω policy clipped it before the plant (then the applied u itself is inside).
    log.box_violation = np.maximum(
        log.clip, np.maximum(log.lb - log.u, log.u - log.ub).max(axis=1, initial=0.0)
    )
    log.equality_residual = np.abs(log.J_hat_u - log.b0).max(axis=1, initial=0.0)
    return log
