"""Seeded families of velocity QPs from real robot configurations (tests, studies, benchmarks).

Four categories, each built so that its label is true by construction, not by a solver:

* ``box_inactive`` — ``b = J u₀`` with ``u₀`` small; the minimum-norm solution ``J⁺b`` lies
  strictly inside Ω, so it is the optimum.
* ``box_active`` — ``b = J u₀`` with ``u₀`` near a vertex of Ω (feasible by construction) and
  ``J⁺b`` outside Ω, so some bounds are active at the optimum.
* ``near_singular`` — configurations whose Jacobian has ``σ_min/σ_max`` below 5e-3, found by
  sampling; ``b = J u₀`` with ``u₀ ∈ Ω``, so still feasible.
* ``infeasible`` — ``b = s d`` with ``dᵀb = 1.5 h(d)`` where ``h(d) = max_{u∈Ω} dᵀJu`` is the
  support function of the box image (:func:`rr_toolkit.qp.kernels.support`): no ``u ∈ Ω`` reaches b.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rr_toolkit.model.registry import load_robot
from rr_toolkit.model.robot import Robot
from rr_toolkit.qp.kernels import support
from rr_toolkit.qp.problem import VelocityQP

__all__ = ["CATEGORIES", "FamilyQP", "qp_family"]

CATEGORIES = ("box_inactive", "box_active", "near_singular", "infeasible")


@dataclass(frozen=True)
class FamilyQP:
    """One problem of a family: its label, where it came from, and the QP."""

    label: str
    robot: str
    category: str
    theta: np.ndarray
    qp: VelocityQP

    @property
    def feasible(self) -> bool:
        """True for every category but ``infeasible``."""
        return self.category != "infeasible"


def _near_singular_thetas(robot: Robot, rng: np.random.Generator, count: int) -> list[np.ndarray]:
    """Real configurations with ``σ_min/σ_max < 5e-3``.

    Random starts, then a seeded local search that accepts only moves lowering the ratio (and
    stays inside the angle limits).
    """
    lower = np.where(np.isfinite(robot.joint_limits.lower), robot.joint_limits.lower, -np.pi)
    upper = np.where(np.isfinite(robot.joint_limits.upper), robot.joint_limits.upper, np.pi)
    model = robot.true_model

    def ratio(theta: np.ndarray) -> float:
        s = np.linalg.svd(model.jacobian(theta), compute_uv=False)
        return float(s[-1] / s[0])

    found: list[np.ndarray] = []
    while len(found) < count:
        theta = rng.uniform(lower, upper)
        best = ratio(theta)
        step = 0.3
        for _ in range(400):
            trial = np.clip(theta + rng.normal(0.0, step, robot.n), lower, upper)
            value = ratio(trial)
            if value < best:
                theta, best = trial, value
            else:
                step = max(step * 0.97, 1e-3)
            if best < 5e-3:
                found.append(theta)
                break
    return found


def _robot_family(name: str, per_category: int, rng: np.random.Generator) -> list[FamilyQP]:
    robot = load_robot(name)
    lb, ub = robot.speed_limits.lower, robot.speed_limits.upper
    lower = np.where(np.isfinite(robot.joint_limits.lower), robot.joint_limits.lower, -np.pi)
    upper = np.where(np.isfinite(robot.joint_limits.upper), robot.joint_limits.upper, np.pi)
    model = robot.true_model
    out: list[FamilyQP] = []

    def add(category: str, theta: np.ndarray, J: np.ndarray, b: np.ndarray) -> None:
        index = sum(item.category == category for item in out)
        qp = VelocityQP(J, b, lb, ub)
        out.append(FamilyQP(f"{name}-{category}-{index}", name, category, theta, qp))

    while sum(item.category == "box_inactive" for item in out) < per_category:
        theta = rng.uniform(lower, upper)
        J = model.jacobian(theta).copy()
        b = J @ (rng.uniform(-0.1, 0.1, robot.n) * ub)
        if np.all(np.abs(np.linalg.pinv(J) @ b) < 0.9 * ub):
            add("box_inactive", theta, J, b)
    while sum(item.category == "box_active" for item in out) < per_category:
        theta = rng.uniform(lower, upper)
        J = model.jacobian(theta).copy()
        u0 = rng.choice([-1.0, 1.0], robot.n) * rng.uniform(0.85, 0.99, robot.n) * ub
        b = J @ u0
        if np.any(np.abs(np.linalg.pinv(J) @ b) > ub * (1 + 1e-6)):
            add("box_active", theta, J, b)
    for theta in _near_singular_thetas(robot, rng, per_category):
        J = model.jacobian(theta).copy()
        add("near_singular", theta, J, J @ (rng.uniform(-0.5, 0.5, robot.n) * ub))
    for _ in range(per_category):
        theta = rng.uniform(lower, upper)
        J = model.jacobian(theta).copy()
        d = rng.normal(size=robot.m)
        d /= np.linalg.norm(d)
        add("infeasible", theta, J, 1.5 * support(J, lb, ub, d) * d)
    return out


def qp_family(
    per_category: int = 30, seed: int = 0, robots: tuple[str, ...] = ("jaco2", "panda")
) -> list[FamilyQP]:
    """``per_category`` problems of each category for each robot (default 2 × 4 × 30 = 240).

    The box is the robot's speed box; J is the true Jacobian at a random configuration inside the
    angle limits.  Deterministic for a given seed.
    """
    rng = np.random.default_rng(seed)
    return [item for name in robots for item in _robot_family(name, per_category, rng)]
