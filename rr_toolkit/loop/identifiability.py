"""What a run can identify of a at all: the excitation matrix ``M = ∫ Yᵀ(θ, u) Y(θ, u) dt``.

(2.9) moves â only inside the span of the Y(θ, u)ᵀ seen along the run.
:class:`ExcitationAccumulator` builds M (sampled every ``every``-th cycle, weight ``every·dt``);
:class:`Excitation` gives its eigen-decomposition, rank, the excited subspace, the parameters
never excited (d1 on the ``jaco2``: its column of Y is identically zero) and the parameter error
in full and projected onto the excited subspace.  :func:`excitation_from_log` computes it from a
:class:`~rr_toolkit.loop.log.SimulationLog`, :func:`excitation_summary` the lines a run's JSON
summary carries.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from rr_toolkit.core.errors import InvalidInputError

if TYPE_CHECKING:
    from rr_toolkit.loop.log import SimulationLog
    from rr_toolkit.model.robot import Robot

__all__ = [
    "EXCITATION_EVERY",
    "RANK_RTOL",
    "Excitation",
    "ExcitationAccumulator",
    "excitation_from_log",
    "excitation_summary",
]

#: square of the robustness study's 1e-3 on singular values of the stacked regressor.
RANK_RTOL = 1e-6
#: Default sampling of Y along a logged run: every 10th control cycle (10 ms at 1 kHz).
EXCITATION_EVERY = 10


@dataclass(frozen=True)
class Excitation:
    """The excitation matrix ``M = ∫ YᵀY dt`` of a run and what follows from it.

    Attributes:
        matrix: M, shape (l, l) [1/s] (Y is in m/s per m, so YᵀY dt is in 1/s).
        eigenvalues: of M, descending, shape (l,).
        eigenvectors: the matching unit eigenvectors as columns, shape (l, l).
        rtol: eigenvalues ≥ ``rtol`` × the largest are excited.
        parameter_names: labels of the l parameters.
    """

    matrix: np.ndarray
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    rtol: float
    parameter_names: tuple[str, ...]

    @classmethod
    def from_matrix(
        cls, matrix: np.ndarray, parameter_names: Sequence[str], rtol: float = RANK_RTOL
    ) -> Excitation:
        """Eigen-decompose a symmetric positive semi-definite M."""
        if not 0 < rtol < 1:
            raise InvalidInputError(f"rtol must be in (0, 1), got {rtol}")
        values, vectors = np.linalg.eigh(0.5 * (matrix + matrix.T))
        order = np.argsort(values)[::-1]
        return cls(
            matrix.copy(),
            np.maximum(values[order], 0.0),
            vectors[:, order],
            rtol,
            tuple(parameter_names),
        )

    @property
    def threshold(self) -> float:
        """The smallest eigenvalue that counts as excited [1/s]."""
        top = float(self.eigenvalues[0]) if self.eigenvalues.size else 0.0
        return self.rtol * top if top > 0 else math.inf

    @property
    def rank(self) -> int:
        """Number of excited directions."""
        return int(np.sum(self.eigenvalues >= self.threshold))

    @property
    def smallest_excited_eigenvalue(self) -> float:
        """The smallest eigenvalue above the threshold [1/s]; NaN when nothing is excited."""
        return float(self.eigenvalues[self.rank - 1]) if self.rank else math.nan

    @property
    def basis(self) -> np.ndarray:
        """Orthonormal basis of the excited subspace, shape (l, rank)."""
        return self.eigenvectors[:, : self.rank]

    def projector(self) -> np.ndarray:
        """P onto the excited subspace, shape (l, l)."""
        basis = self.basis
        return basis @ basis.T

    @property
    def unexcited_parameters(self) -> list[str]:
        """Parameters whose own column of Y stayed (relatively) zero: ``M_ii < threshold``."""
        return [
            name
            for name, value in zip(self.parameter_names, np.diag(self.matrix), strict=True)
            if value < self.threshold
        ]

    def parameter_errors(self, a_hat: np.ndarray, a_true: np.ndarray) -> tuple[float, float]:
        """``(‖â − a‖, ‖P(â − a)‖)`` [m]: in full and in the excited subspace."""
        error = np.asarray(a_hat, dtype=float) - np.asarray(a_true, dtype=float)
        return float(np.linalg.norm(error)), float(np.linalg.norm(self.basis.T @ error))

    def describe(self) -> dict[str, Any]:
        """JSON-ready summary: eigenvalues, rank, smallest excited eigenvalue, unexcited."""
        return {
            "eigenvalues": self.eigenvalues.tolist(),
            "rank": self.rank,
            "rtol": self.rtol,
            "smallest_excited_eigenvalue": self.smallest_excited_eigenvalue,
            "unexcited_parameters": self.unexcited_parameters,
        }


class ExcitationAccumulator:
    """Running ``M = Σ Yᵀ(θ_k, u_k) Y(θ_k, u_k) · dt_k`` over a run (:class:`Excitation`)."""

    def __init__(self, parameter_names: Sequence[str]) -> None:
        self.parameter_names = tuple(parameter_names)
        l = len(self.parameter_names)
        self.matrix = np.zeros((l, l))
        self.duration_s = 0.0

    def add(self, Y: np.ndarray, dt_s: float) -> None:
        """Add one sample ``Yᵀ Y dt_s`` (Y of shape (m, l), held for ``dt_s`` [s])."""
        self.matrix += dt_s * (Y.T @ Y)
        self.duration_s += dt_s

    def result(self, rtol: float = RANK_RTOL) -> Excitation:
        """The excitation so far."""
        return Excitation.from_matrix(self.matrix, self.parameter_names, rtol)


def excitation_from_log(
    log: SimulationLog,
    robot: Robot,
    every: int = EXCITATION_EVERY,
    rtol: float = RANK_RTOL,
    start: int = 0,
) -> Excitation:
    """``∫ YᵀY dt`` of a logged run, from cycle ``start`` on, sampling every ``every``-th cycle.

    Y(θ_k, u_k) from ``robot.regressor`` on ``log.theta[k]``, ``log.u[k]``; each sample stands
    for ``every`` periods (weight ``every · dt``), so M does not depend on ``every`` beyond the
    sampling error.
    """
    if every < 1:
        raise InvalidInputError(f"every must be >= 1, got {every}")
    dt = float(log.t[1] - log.t[0]) if log.cycles > 1 else 0.0
    acc = ExcitationAccumulator(robot.parameter_names)
    for k in range(start, log.cycles, every):
        acc.add(robot.regressor(log.theta[k], log.u[k]), every * dt)
    return acc.result(rtol)


def excitation_summary(
    log: SimulationLog, robot: Robot, every: int = EXCITATION_EVERY
) -> dict[str, Any]:
    """What a run identified, for its JSON summary (all values strict JSON: no NaN).

    ``excitation_rank`` (excited directions of ``∫YᵀY dt``, :data:`RANK_RTOL`),
    ``smallest_excited_eigenvalue_per_s`` (``None`` when nothing was excited),
    ``unexcited_parameters`` (names whose own column of Y stayed relatively zero),
    ``parameter_error_m`` and ``excited_parameter_error_m`` (``‖â − a‖`` in full and projected
    on the excited subspace, at the last cycle; a is the TRUE robot's parameters) and
    ``excitation_sample_every`` (Y is evaluated on every ``every``-th cycle).  An empty log has
    rank 0 and no errors.
    """
    if log.cycles == 0:
        return {
            "excitation_rank": 0,
            "smallest_excited_eigenvalue_per_s": None,
            "unexcited_parameters": list(robot.parameter_names),
            "parameter_error_m": None,
            "excited_parameter_error_m": None,
            "excitation_sample_every": every,
        }
    excitation = excitation_from_log(log, robot, every)
    full, excited = excitation.parameter_errors(log.a_hat[-1], robot.true_parameters)
    smallest = excitation.smallest_excited_eigenvalue
    return {
        "excitation_rank": excitation.rank,
        "smallest_excited_eigenvalue_per_s": None if math.isnan(smallest) else smallest,
        "unexcited_parameters": excitation.unexcited_parameters,
        "parameter_error_m": full,
        "excited_parameter_error_m": excited,
        "excitation_sample_every": every,
    }
