"""Joint servo laws: the torque τ a dynamic plant's velocity loop applies to track u.

Two laws, named by :data:`SERVO_LAWS` (the plant setting ``servo``):

``computed-torque`` (the default) — computed torque on the controller's ESTIMATED model ::

    a = K_v (u − θ̇) + K_i ∫(u − θ̇) dt,   K_v = 2ζω, K_i = ω², ω = 2π·bandwidth
    τ = M̂(θ) s·a + ĥ(θ, θ̇),              s ∈ [0, 1] the largest with |τ| ≤ τ_max

With M̂ = M and ĥ = h every joint's velocity error obeys ë + K_v ė + K_i e = 0, so all 2n
modes of the linearised loop sit at −ζω ± ω√(ζ²−1) — for ζ = 1 a double pole at −ω — at
ANY pose: the law decouples the joints through M̂(θ) recomputed every inner step.  The
acceleration is the backward-Euler (implicit) discretisation of that loop over the inner
step h, solved in closed form per joint (:func:`implicit_acceleration`): stable at any
bandwidth, and computed from the state at the step's start, so τ is held over the step as a
digital servo holds it and the effort-limit scaling is exact for the torque the arm receives.
The saturation scales the whole acceleration demand (:func:`saturation_scale`) instead of
clipping joints one by one, which keeps the decoupling; while it scales (s < 1) the integral
pauses (conditional integration, no wind-up).

``pi-diagonal-legacy`` — the former design, kept for comparison: a PI loop per joint ::

    τ = clip( ĝ(θ) + K_p ⊙ (u − θ̇) + K_i ⊙ ∫(u − θ̇) dt,  ±τ_max )

with gains from :func:`legacy_gains`: K_p = 2ω m_i, K_i = ω² m_i, m_i = 1/(M(θ₀)⁻¹)_ii of the
true robot at one pose.  Why it fails: m_i is the inertia joint i feels with every other joint
free, far below M_ii where the joints couple (35× and 28× on jaco2's wrist joints 4 and 5 at
θ(0)), and fixed at θ₀ while M(θ) changes.  The generalised eigenproblem of (M(θ), diag m)
then puts modes far from the design: linearised at θ(0) the "20 Hz" jaco2 loop has a 2.6 Hz
mode with damping ratio 0.13, slower than the task gain k = 8 s⁻¹, and since the gains scale
as ω the ratio stays 0.13 at every bandwidth.  Its integration is explicit, its joints are
clipped one by one at τ_max (a clipped joint's integral pauses).
"""

from __future__ import annotations

import math

import numpy as np

from rr_toolkit.model.dynamics import DynamicModel
from rr_toolkit.model.robot import Robot

__all__ = [
    "DEFAULT_DAMPING_RATIO",
    "SERVO_LAWS",
    "ComputedTorqueServo",
    "PIDiagonalServo",
    "implicit_acceleration",
    "legacy_gains",
    "saturation_scale",
    "servo_gains",
]

#: Names of the servo laws (the plant setting ``servo``); the first is the default.
SERVO_LAWS = ("computed-torque", "pi-diagonal-legacy")
#: ζ of ``computed-torque``: 1, critically damped (the fastest response without overshoot).
DEFAULT_DAMPING_RATIO = 1.0


def servo_gains(
    bandwidth_hz: float, damping_ratio: float = DEFAULT_DAMPING_RATIO
) -> tuple[float, float]:
    """``(K_v [1/s], K_i [1/s²])`` of ``computed-torque``: K_v = 2ζω, K_i = ω², ω = 2π·bandwidth.

    The velocity error's loop is then s² + 2ζω s + ω² (a double pole at −ω for ζ = 1).
    """
    omega = 2.0 * math.pi * bandwidth_hz
    return 2.0 * damping_ratio * omega, omega * omega


def implicit_acceleration(
    error: np.ndarray, integral: np.ndarray, kv: float, ki: float, h: float
) -> np.ndarray:
    """The servo acceleration a [rad/s²] of the backward-Euler step of ë + K_v ė + K_i e = 0.

    With e = u − θ̇ (u held over the step), z = ∫e dt: a = K_v e⁺ + K_i z⁺, e⁺ = e − h a,
    z⁺ = z + h e⁺, whose solution is e⁺ = (e − h K_i z) / (1 + h K_v + h² K_i) and
    a = (e − e⁺)/h.  As h → 0 it is K_v e + K_i z; for any h it is A-stable.
    """
    after = (error - h * ki * integral) / (1.0 + h * kv + h * h * ki)
    return (error - after) / h


def saturation_scale(demand: np.ndarray, bias: np.ndarray, limit: np.ndarray) -> float:
    """The largest s ∈ [0, 1] with |bias + s·demand| ≤ limit for every joint.

    ``demand`` = M̂ a, ``bias`` = ĥ [N·m].  Per joint the bound is linear in s (closed form);
    s is the smallest over the joints.  A joint whose bias alone exceeds its limit gives 0.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        room = np.where(demand > 0, limit - bias, -limit - bias) / demand
    room = np.where(demand == 0, np.inf, room)
    return float(min(1.0, max(0.0, float(np.min(room, initial=np.inf)))))


def legacy_gains(
    robot: Robot, bandwidth_hz: float, theta: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Gains ``(K_p [N·m·s/rad], K_i [N·m/rad])`` of ``pi-diagonal-legacy`` (module doc).

    Each joint tuned as a critically damped PI on a pure inertia m_i = 1/(M(θ)⁻¹)_ii of the
    TRUE robot at ``theta`` (default the robot's default pose): K_p = 2ωm_i, K_i = ω²m_i.
    """
    pose = robot.default_theta if theta is None else robot.check_theta(theta)
    inertia = robot.dynamics_model(robot.true_parameters).mass_matrix(pose)
    effective = 1.0 / np.diag(np.linalg.inv(inertia))
    omega = 2.0 * math.pi * bandwidth_hz
    return 2.0 * omega * effective, omega**2 * effective


class ComputedTorqueServo:
    """``computed-torque`` on a model (module doc); :meth:`torque` per inner step.

    Args:
        model: the servo's model (M̂, ĥ): the controller's estimate, or the true robot's.
        bandwidth_hz: ω/2π [Hz]; damping_ratio: ζ.
        limits_Nm: τ_max per joint [N·m] (``inf``: none).
        compensate: add ĥ (False: only M̂ s a; the integral then holds the arm up).
    """

    def __init__(
        self,
        model: DynamicModel,
        bandwidth_hz: float,
        damping_ratio: float,
        limits_Nm: np.ndarray,
        compensate: bool = True,
    ) -> None:
        self.model = model
        self.kv, self.ki = servo_gains(bandwidth_hz, damping_ratio)
        self.limits_Nm = limits_Nm
        self.compensate = compensate
        self._zero = np.zeros(limits_Nm.shape)
        self._h = math.nan
        self._alpha = self._beta = math.nan

    def coefficients(self, h: float) -> tuple[float, float]:
        """``(α [1/s], β [1/s²])``: :func:`implicit_acceleration` = α e + β z at step ``h`` [s]."""
        if h != self._h:
            ones = np.ones(1)
            zeros = np.zeros(1)
            self._alpha = float(implicit_acceleration(ones, zeros, self.kv, self.ki, h)[0])
            self._beta = float(implicit_acceleration(zeros, ones, self.kv, self.ki, h)[0])
            self._h = h
        return self._alpha, self._beta

    def torque(
        self, theta: np.ndarray, v: np.ndarray, u: np.ndarray, integral: np.ndarray, h: float
    ) -> tuple[np.ndarray, bool]:
        """τ [N·m] for the inner step of length ``h`` [s], and whether it was scaled (s < 1).

        One RNEA gives M̂a + ĥ; only when that exceeds a limit does a second give ĥ, and
        τ(s) = ĥ + s·(M̂a) is affine in s.
        """
        alpha, beta = self.coefficients(h)
        a = alpha * (u - v) + beta * integral
        if not self.compensate:
            full = self.model.inverse_dynamics(theta, v, a) - self.model.nonlinear_effects(theta, v)
        else:
            full = self.model.inverse_dynamics(theta, v, a)
        if not (np.abs(full) > self.limits_Nm).any():
            return full, False
        bias = self.model.nonlinear_effects(theta, v) if self.compensate else self._zero
        demand = full - bias
        tau = bias + saturation_scale(demand, bias, self.limits_Nm) * demand
        # The bias alone can exceed a limit (s = 0): then clip, as an amplifier would.
        np.clip(tau, -self.limits_Nm, self.limits_Nm, out=tau)
        return tau, True


class PIDiagonalServo:
    """``pi-diagonal-legacy``: explicit per-joint PI, gravity compensated, clipped (module doc)."""

    def __init__(
        self,
        kp_Nms_per_rad: np.ndarray,
        ki_Nm_per_rad: np.ndarray,
        gravity_model: DynamicModel | None,
        limits_Nm: np.ndarray,
    ) -> None:
        self.kp_Nms_per_rad = kp_Nms_per_rad
        self.ki_Nm_per_rad = ki_Nm_per_rad
        self.gravity_model = gravity_model
        self.limits_Nm = limits_Nm

    def torque(
        self, theta: np.ndarray, v: np.ndarray, u: np.ndarray, integral: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """τ [N·m] (integral in rad: ∫(u − θ̇)dt), and which joints it clipped (or None)."""
        tau = self.kp_Nms_per_rad * (u - v) + self.ki_Nm_per_rad * integral
        if self.gravity_model is not None:
            tau += self.gravity_model.gravity(theta)
        clipped = np.abs(tau) > self.limits_Nm
        if not clipped.any():
            return tau, None
        return np.clip(tau, -self.limits_Nm, self.limits_Nm), clipped
