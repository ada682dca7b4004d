"""Pink and mink on the toolkit's robot, task and limits: the peers of ``bench_cycle``.

Both libraries solve differential IK as a damped least-squares QP, ``min ‖J v − b₀‖² +
damping`` subject to the velocity box, not (2.10); ``studies/bench_cycle.py`` times their whole
call beside the toolkit's whole ``Controller.step`` call and reports, with this module, how far
their answers are from the optimum of (2.10) and what task residual they leave.

* **The same robot.**  Pink: a ``pin.Model`` from the robot's URDF.  mink: a MuJoCo model
  compiled from the same URDF (:func:`mujoco_model`: ``<visual>`` and ``<collision>`` stripped,
  so no mesh file is needed; ``fusestatic`` off so the end-effector link stays a body).
* **The same task.**  Each recorded period's target is the current frame pose moved by
  ``dt · b₀`` (the toolkit's task velocity of that period, orientation kept), so the peer's
  ``v = Δq/dt`` aims at ``J v = b₀``; a ``FrameTask`` with position cost 1, orientation cost 0.
* **The same limits.**  A ``VelocityLimit`` at the controller's speed box, nothing else (the
  recorded runs have no angle limits in Ω).  Backend DAQP through qpsolvers (their only path).
* **One period's call** (what is timed): ``Configuration.update(q)`` (the library's
  kinematics), ``set_target``, ``solve_ik``; it returns v [rad/s].
* **Their answers**, on :func:`reference_qps`: the QP (2.10) of the period with the URDF's own
  Jacobian (the peers' model; the toolkit's Ĵ carries its estimate â instead), the recorded b₀
  and box; u* by ``exact``.  :func:`answer_quality` gives ``‖v − u*‖∞`` and ``‖J v − b₀‖∞``.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from rr_toolkit.loop.scenarios import Scenario
from rr_toolkit.model.registry import robot_definition
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.registry import get_solver

__all__ = [
    "AnswerQuality",
    "PeerCall",
    "answer_quality",
    "mink_call",
    "mujoco_model",
    "pink_call",
    "reference_qps",
]

#: One period's call of a peer: recorded item index -> v [rad/s].
PeerCall = Callable[[int], np.ndarray]


def _speed_rad_s(scenario: Scenario) -> float:
    """The controller's speed box [rad/s] (the chapter's ±2 rad/s when none is set)."""
    return float(scenario.controller_config().speed_limit_rad_s or 2.0)


def _pinocchio_q(model: Any, theta: np.ndarray) -> np.ndarray:
    """Pinocchio's q of joint angles θ (a continuous joint is (cos, sin))."""
    q = pin.neutral(model)
    for joint, angle in zip(model.joints[1:], theta, strict=True):
        if joint.nq == 2:
            q[joint.idx_q : joint.idx_q + 2] = np.cos(angle), np.sin(angle)
        else:
            q[joint.idx_q] = angle
    return q


def pink_call(
    scenario: Scenario, thetas: Sequence[np.ndarray], qps: Sequence[VelocityQP]
) -> PeerCall:
    """Pink's period (module docstring) on the recorded states ``thetas`` and QPs ``qps``."""
    from pink import Configuration, solve_ik
    from pink.limits import VelocityLimit
    from pink.tasks import FrameTask

    model = pin.buildModelFromUrdf(str(robot_definition(scenario.robot_name).urdf()))
    frame = scenario.build_robot().frame
    qs = [_pinocchio_q(model, t) for t in thetas]
    configuration = Configuration(model, model.createData(), qs[0])
    targets = []
    for q, qp in zip(qs, qps, strict=True):
        configuration.update(q)
        target = configuration.get_transform_frame_to_world(frame).copy()
        target.translation = target.translation + scenario.dt_s * qp.b
        targets.append(target)
    limit = VelocityLimit(model, np.full(model.nv, _speed_rad_s(scenario)))
    task = FrameTask(frame, position_cost=1.0, orientation_cost=0.0)
    dt = scenario.dt_s

    def call(i: int) -> np.ndarray:
        configuration.update(qs[i])
        task.set_target(targets[i])
        v: np.ndarray = solve_ik(configuration, [task], dt, solver="daqp", limits=[limit])
        return v

    return call


def mujoco_model(urdf_text: str) -> Any:
    """A ``mujoco.MjModel`` compiled from URDF text, meshes stripped, static bodies kept."""
    import mujoco

    text = re.sub(r"<(visual|collision)\b.*?</\1>", "", urdf_text, flags=re.S)
    text = re.sub(r"<(visual|collision)\b[^>]*/>", "", text)
    compiler = '<mujoco><compiler fusestatic="false" discardvisual="true"/></mujoco>'
    text = re.sub(r"(<robot\b[^>]*>)", r"\1" + compiler, text, count=1)
    return mujoco.MjModel.from_xml_string(text)


def mink_call(
    scenario: Scenario, thetas: Sequence[np.ndarray], qps: Sequence[VelocityQP]
) -> PeerCall:
    """The period of mink (module docstring) on the recorded states and QPs."""
    import mink

    text = robot_definition(scenario.robot_name).urdf().read_text(encoding="utf-8")
    model = mujoco_model(text)
    frame = scenario.build_robot().frame
    configuration = mink.Configuration(model)
    qs = [np.asarray(t, dtype=float).copy() for t in thetas]  # hinges: qpos = θ
    targets = []
    for q, qp in zip(qs, qps, strict=True):
        configuration.update(q)
        pose = configuration.get_transform_frame_to_world(frame, "body")
        shifted = pose.translation() + scenario.dt_s * qp.b
        targets.append(mink.SE3.from_rotation_and_translation(pose.rotation(), shifted))
    speed = _speed_rad_s(scenario)
    joints = [model.joint(j).name for j in range(model.njnt)]
    limit = mink.VelocityLimit(model, {name: speed for name in joints})
    task = mink.FrameTask(frame, "body", position_cost=1.0, orientation_cost=0.0)
    dt = scenario.dt_s

    def call(i: int) -> np.ndarray:
        configuration.update(qs[i])
        task.set_target(targets[i])
        v: np.ndarray = mink.solve_ik(configuration, [task], dt, solver="daqp", limits=[limit])
        return v

    return call


def reference_qps(
    scenario: Scenario, thetas: Sequence[np.ndarray], qps: Sequence[VelocityQP]
) -> list[VelocityQP]:
    """Each period's QP (2.10) with the URDF's own Jacobian (the peers' model), b₀ and box."""
    true_model = scenario.build_robot().true_model
    return [
        VelocityQP(true_model.jacobian(np.asarray(t, dtype=float)), qp.b, qp.lb, qp.ub)
        for t, qp in zip(thetas, qps, strict=True)
    ]


@dataclass(frozen=True)
class AnswerQuality:
    """How far a peer's answers are from (2.10)'s optimum, over the recorded periods."""

    median_dist_rad_s: float  #: median ‖v − u*‖∞ [rad/s]
    max_dist_rad_s: float  #: max ‖v − u*‖∞ [rad/s]
    max_task_residual_m_s: float  #: max ‖J v − b₀‖∞ [m/s] (J: the URDF's)
    max_box_violation_rad_s: float  #: max violation of the speed box [rad/s]

    def note(self) -> str:
        """The figures as one note for a bench row."""
        return (
            f"|v-u*|inf median {self.median_dist_rad_s:.2e} max {self.max_dist_rad_s:.2e} rad/s; "
            f"|Jv-b0|inf max {self.max_task_residual_m_s:.2e} m/s; "
            f"box violation max {self.max_box_violation_rad_s:.1e} rad/s"
        )


def answer_quality(call: PeerCall, qps: Sequence[VelocityQP]) -> AnswerQuality:
    """:class:`AnswerQuality` of ``call`` on :func:`reference_qps` ``qps`` (u* by ``exact``)."""
    exact = get_solver("exact")
    dist, residual, box = [], [], []
    for i, qp in enumerate(qps):
        v = np.asarray(call(i), dtype=float)
        star = exact.solve(qp)
        reference = star.u if star.ok else np.full(qp.n, np.nan)  # infeasible: no u*
        dist.append(float(np.max(np.abs(v - reference))))
        residual.append(qp.equality_residual(v))
        box.append(qp.box_violation(v))
    finite = [d for d in dist if np.isfinite(d)]
    return AnswerQuality(
        float(np.median(finite)) if finite else float("nan"),
        max(finite) if finite else float("nan"),
        max(residual),
        max(box),
    )
