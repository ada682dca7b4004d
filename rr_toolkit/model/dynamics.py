"""Rigid-body dynamics of a robot with uncertain joint placements: :class:`DynamicModel`.

The same Pinocchio model as :class:`~rr_toolkit.model.kinematics.KinematicModel`, with the
URDF's masses and inertias kept, answering ABA, RNEA, gravity and the mass matrix for a plant
with mass (:mod:`rr_toolkit.loop.plant`).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from rr_toolkit.model.kinematics import KinematicModel

__all__ = ["DynamicModel"]


class DynamicModel(KinematicModel):
    """A :class:`KinematicModel` that also answers rigid-body dynamics questions.

    Its Pinocchio model keeps the URDF's masses and inertias, its joint placements carry the
    parameter vector ``a`` (``set_parameters`` updates them, as for kinematics).  Every vector
    is a plain n-vector: joint angles θ [rad], velocities θ̇ [rad/s], accelerations θ̈
    [rad/s²], joint torques τ [N·m] (continuous joints map to ``(cos, sin)`` inside).  Arguments
    are unchecked: callers validate, as the plant does once where it is built.
    """

    @property
    def model(self) -> pin.Model:
        """The Pinocchio model itself (placements carry the current parameters)."""
        return self._model

    @property
    def effort_limits_Nm(self) -> np.ndarray:
        """Joint torque limits τ_max [N·m] from the URDF (``inf`` where the URDF gives none)."""
        effort = np.asarray(self._model.effortLimit, dtype=float).copy()
        effort[effort <= 0] = np.inf
        return effort

    @property
    def damping_Nms_per_rad(self) -> np.ndarray:
        """Viscous joint damping from the URDF's ``<dynamics damping>`` [N·m·s/rad]."""
        return np.asarray(self._model.damping, dtype=float).copy()

    def forward_dynamics(self, theta: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """θ̈ = M(θ)⁻¹ (τ − h(θ, θ̇)) by Pinocchio's ABA [rad/s²] (a fresh array)."""
        return pin.aba(self._model, self._data, self._angles(theta), v, tau).copy()

    def inverse_dynamics(self, theta: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """τ = M(θ) θ̈ + h(θ, θ̇) by Pinocchio's RNEA [N·m] (a fresh array)."""
        return pin.rnea(self._model, self._data, self._angles(theta), v, a).copy()

    def gravity(self, theta: np.ndarray) -> np.ndarray:
        """Generalized gravity g(θ) [N·m]: the torque that holds the arm still at θ."""
        return pin.computeGeneralizedGravity(self._model, self._data, self._angles(theta)).copy()

    def mass_matrix(self, theta: np.ndarray) -> np.ndarray:
        """Joint-space inertia M(θ), shape (n, n) [kg·m²], symmetric (CRBA)."""
        upper = pin.crba(self._model, self._data, self._angles(theta))
        return np.triu(upper) + np.triu(upper, 1).T

    def nonlinear_effects(self, theta: np.ndarray, v: np.ndarray) -> np.ndarray:
        """h(θ, θ̇) = C(θ, θ̇) θ̇ + g(θ) [N·m]."""
        return pin.nonLinearEffects(self._model, self._data, self._angles(theta), v).copy()
