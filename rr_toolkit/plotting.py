"""Figures mirroring the chapter's Figs 2.3–2.5, and cross-solver comparisons (matplotlib).

matplotlib is an optional extra (``pip install rr-toolkit[plot]``); the functions import it
lazily and raise a clear error without it.  Figures are written with the non-interactive Agg
backend.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .errors import RRToolkitError
from .robot import Robot
from .simulator import SimulationLog

__all__ = ["plot_comparison", "plot_run", "pyplot"]


def pyplot() -> Any:
    """matplotlib.pyplot on the non-interactive Agg backend (clear error without matplotlib)."""
    try:
        import matplotlib
    except ImportError as exc:
        raise RRToolkitError(
            "figures need matplotlib; install it with: pip install 'rr-toolkit[plot]'"
        ) from exc
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_run(log: SimulationLog, robot: Robot, path: str | Path, title: str = "") -> Path:
    """The chapter's panels for one run, as one PNG.

    (a) end-effector path in 3-D with a few arm configurations; (b) error per axis vs time;
    (c) joint angles; (d) joint velocities with the Ω bounds; (e–g) b₀ against Ĵu per axis;
    (h) ‖u‖².
    """
    plt = pyplot()
    path = Path(path)
    fig = plt.figure(figsize=(16, 10), constrained_layout=True)
    grid = fig.add_gridspec(3, 4)
    ax3d = fig.add_subplot(grid[0:2, 0], projection="3d")
    ax3d.plot(*log.x.T, color="tab:red", lw=1.5, label="x(t)")
    ax3d.plot(*log.x_d.T, color="tab:blue", lw=0.8, ls="--", label="x_d(t)")
    for index in np.linspace(0, log.cycles - 1, 6).astype(int):
        pts = robot.true_model.joint_positions(log.theta[index])
        ax3d.plot(*pts.T, color="0.4", lw=1.0, marker="o", ms=2, alpha=0.7)
    ax3d.set(xlabel="x [m]", ylabel="y [m]", zlabel="z [m]", title="(a) path and arm")
    ax3d.legend(loc="upper left", fontsize=7)
    t = log.t
    panels: list[tuple[Any, str]] = []
    ax = fig.add_subplot(grid[0, 1])
    ax.plot(t, log.e)
    ax.legend(["e_x", "e_y", "e_z"], fontsize=7)
    panels.append((ax, "(b) error e [m]"))
    ax = fig.add_subplot(grid[0, 2])
    ax.plot(t, log.theta)
    panels.append((ax, "(c) joint angles θ [rad]"))
    ax = fig.add_subplot(grid[0, 3])
    ax.plot(t, log.u, lw=0.9)
    ax.plot(t, log.ub.max(axis=1), "k--", lw=0.8)
    ax.plot(t, log.lb.min(axis=1), "k--", lw=0.8)
    panels.append((ax, "(d) joint velocities u [rad/s], Ω dashed"))
    for axis, name in enumerate("xyz"):
        ax = fig.add_subplot(grid[1 + axis // 3, 1 + axis])
        ax.plot(t, log.b0[:, axis], color="tab:blue", label="b₀")
        ax.plot(t, log.J_hat_u[:, axis], color="tab:red", ls="--", label="Ĵu")
        ax.legend(fontsize=7)
        panels.append((ax, f"({'efg'[axis]}) b₀ and Ĵu, {name} [m/s]"))
    ax = fig.add_subplot(grid[2, 0])
    ax.plot(t, np.sum(log.u**2, axis=1))
    panels.append((ax, "(h) ‖u‖² [rad²/s²]"))
    ax = fig.add_subplot(grid[2, 1])
    ax.semilogy(t, np.maximum(log.error_norm(), 1e-12))
    ax.axhline(1e-3, color="k", ls=":", lw=0.8)
    panels.append((ax, "‖e‖ [m], 1 mm dotted"))
    ax = fig.add_subplot(grid[2, 2])
    ax.plot(t, log.a_hat)
    panels.append((ax, "â(t) [m]"))
    ax = fig.add_subplot(grid[2, 3])
    ax.semilogy(t, np.maximum(log.step_time_s * 1e6, 1e-3), lw=0.5)
    panels.append((ax, "whole-step time [µs]"))
    for ax, label in panels:
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("t [s]", fontsize=8)
        ax.tick_params(labelsize=7)
    fig.suptitle(title)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_comparison(logs: Mapping[str, SimulationLog], path: str | Path, title: str = "") -> Path:
    """‖e(t)‖ (log scale) and max |u| per solver for one scenario, side by side."""
    plt = pyplot()
    path = Path(path)
    fig, (left, right) = plt.subplots(1, 2, figsize=(14, 5), constrained_layout=True)
    for name, log in logs.items():
        left.semilogy(log.t, np.maximum(log.error_norm(), 1e-12), lw=0.9, label=name)
        right.plot(log.t, np.abs(log.u).max(axis=1), lw=0.7, label=name)
    left.axhline(1e-3, color="k", ls=":", lw=0.8)
    left.set(xlabel="t [s]", ylabel="‖e‖ [m]", title="tracking error (1 mm dotted)")
    right.set(xlabel="t [s]", ylabel="max_i |u_i| [rad/s]", title="largest joint speed")
    left.legend(fontsize=7, ncol=2)
    fig.suptitle(title)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
