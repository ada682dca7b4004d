"""The dynamic plant simulated by MuJoCo: ``--plant mujoco`` (``pip install 'rr-toolkit[mujoco]'``).

:class:`MujocoPlant` is :class:`~rr_toolkit.loop.dynamic_plant.DynamicPlant` with MuJoCo, not
Pinocchio, integrating the TRUE arm: the same servo laws (:mod:`rr_toolkit.loop.servo`) compute
τ from the controller's estimated model each inner step and MuJoCo applies it
(``qfrc_applied``, held over the step), integrating with ``implicitfast`` (viscous friction as
joint damping, which that integrator treats implicitly) at ``timestep = 1/inner_rate_hz``.

The MuJoCo model is compiled from the robot's URDF as Pinocchio read it (:func:`mjcf_from_model`):
one body per joint, placed by the TRUE joint placements (the parameters â estimates; a URDF
file carries only the nominal ones), with the URDF's inertias (links fixed to a moving link
merged into it, as Pinocchio merges them: the same rigid body), hinge or slide joints on the
URDF axes, armature, gravity.  No meshes are needed for the dynamics, so no geometry is
written; contacts and joint limits are disabled (the Pinocchio plant has neither).  Joint i of
θ is MuJoCo's dof i.  ``tests/loop/test_mujoco_plant.py`` checks ``mj_fullM`` and ``qfrc_bias``
against Pinocchio's CRBA and RNEA at random poses, and the URDF compiled by MuJoCo's own
parser against this model.
"""

from __future__ import annotations

import importlib
import inspect
from types import ModuleType
from typing import Any
from xml.sax.saxutils import quoteattr

import numpy as np
import pinocchio as pin

from rr_toolkit.core.errors import InvalidInputError, SolverUnavailableError
from rr_toolkit.loop.dynamic_plant import _ServoPlant
from rr_toolkit.model.dynamics import DynamicModel

__all__ = ["MUJOCO_INTEGRATORS", "MujocoPlant", "mjcf_from_model", "mujoco_module"]

#: MuJoCo integrators the plant accepts (``implicitfast`` the default).
MUJOCO_INTEGRATORS = ("implicitfast", "euler", "rk4", "implicit")
_INTEGRATOR_NAMES = {"implicitfast": "implicitfast", "euler": "Euler", "rk4": "RK4"}
_INTEGRATOR_NAMES["implicit"] = "implicit"
# MJCF's fullinertia order: Ixx Iyy Izz Ixy Ixz Iyz.
_UPPER = (np.array([0, 1, 2, 0, 0, 1]), np.array([0, 1, 2, 1, 2, 2]))


def mujoco_module() -> ModuleType:
    """``import mujoco``, or an error naming the pip command that installs it."""
    try:
        return importlib.import_module("mujoco")
    except ImportError as exc:
        raise SolverUnavailableError(
            f"--plant mujoco needs the MuJoCo package ({exc}); install with "
            "pip install 'rr-toolkit[mujoco]'"
        ) from exc


def _fmt(values: Any) -> str:
    return " ".join(repr(float(x)) for x in np.ravel(values))


def _joint_axes(model: pin.Model) -> list[tuple[str, np.ndarray]]:
    """(``hinge``/``slide``, axis in the joint frame) per joint, from its motion subspace."""
    data = model.createData()
    pin.computeJointJacobians(model, data, pin.neutral(model))
    axes = []
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if joint.nv != 1:
            raise InvalidInputError(
                f"--plant mujoco handles 1-dof joints only; joint {model.names[j]!r} is "
                f"{joint.shortname()} with {joint.nv} dofs"
            )
        column = pin.getJointJacobian(model, data, j, pin.LOCAL)[:, joint.idx_v]
        linear, angular = column[:3], column[3:]
        if np.linalg.norm(angular) > 1e-12 and np.linalg.norm(linear) < 1e-12:
            axes.append(("hinge", angular / np.linalg.norm(angular)))
        elif np.linalg.norm(angular) < 1e-12:
            axes.append(("slide", linear / np.linalg.norm(linear)))
        else:
            raise InvalidInputError(
                f"--plant mujoco: joint {model.names[j]!r} ({joint.shortname()}) is neither a "
                "pure rotation nor a pure translation"
            )
    return axes


def mjcf_from_model(model: DynamicModel, friction_Nms_per_rad: np.ndarray) -> str:
    """An MJCF document of ``model`` (its current placements, inertias, armature, gravity).

    Bodies nest as Pinocchio's joints do; body ``j`` sits at ``jointPlacements[j]`` in its
    parent's frame and carries the joint and the inertia (mass, centre ``lever``, 3×3 inertia
    about it).  ``friction_Nms_per_rad`` becomes the joints' damping.
    """
    pm = model.model
    axes = _joint_axes(pm)
    children: dict[int, list[int]] = {}
    for j in range(1, pm.njoints):
        children.setdefault(pm.parents[j], []).append(j)

    def body(j: int, depth: int) -> list[str]:
        placement, inertia = pm.jointPlacements[j], pm.inertias[j]
        quat = pin.Quaternion(placement.rotation)
        kind, axis = axes[j - 1]
        full = inertia.inertia
        pad = "  " * depth
        lines = [
            f"{pad}<body name={quoteattr(pm.names[j])} "
            f'pos="{_fmt(placement.translation)}" quat="{_fmt([quat.w, quat.x, quat.y, quat.z])}">',
            f'{pad}  <joint name={quoteattr(pm.names[j])} type="{kind}" axis="{_fmt(axis)}" '
            f'damping="{float(friction_Nms_per_rad[j - 1])!r}" '
            f'armature="{float(pm.armature[pm.joints[j].idx_v])!r}" limited="false"/>',
            f'{pad}  <inertial pos="{_fmt(inertia.lever)}" mass="{float(inertia.mass)!r}" '
            f'fullinertia="{_fmt(full[_UPPER])}"/>',
        ]
        for child in children.get(j, []):
            lines += body(child, depth + 1)
        lines.append(f"{pad}</body>")
        return lines

    world = [line for j in children.get(0, []) for line in body(j, 2)]
    gravity = _fmt(pm.gravity.linear)
    return "\n".join(
        [
            '<mujoco model="rr_toolkit_plant">',
            '  <compiler angle="radian" balanceinertia="false" boundmass="0" boundinertia="0"/>',
            f'  <option gravity="{gravity}">',
            '    <flag contact="disable" limit="disable"/>',
            "  </option>",
            "  <worldbody>",
            *world,
            "  </worldbody>",
            "</mujoco>",
        ]
    )


class MujocoPlant(_ServoPlant):
    """The TRUE arm simulated by MuJoCo under the same joint servo (module doc).

    Settings: those of :class:`~rr_toolkit.loop.dynamic_plant.DynamicPlant`; ``integrator`` is
    one of :data:`MUJOCO_INTEGRATORS` (default ``implicitfast``).

    Raises:
        SolverUnavailableError: MuJoCo is not installed (names the pip command).
        InvalidInputError: as :class:`~rr_toolkit.loop.dynamic_plant.DynamicPlant`, or a joint
            MuJoCo's hinge/slide cannot express.
    """

    name = "mujoco"
    integrators = MUJOCO_INTEGRATORS

    #: Its settings are the servo plant's (what make_plant checks a plant's settings against).
    __signature__ = inspect.signature(_ServoPlant)

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self._mujoco = mujoco_module()
        super().__init__(*args, **kwargs)

    def _build(self) -> None:
        mujoco = self._mujoco
        self.mj_model = mujoco.MjModel.from_xml_string(
            mjcf_from_model(self._true, self.friction_Nms_per_rad)
        )
        self.mj_model.opt.timestep = 1.0 / self.inner_rate_hz
        self.mj_model.opt.integrator = getattr(
            mujoco.mjtIntegrator, f"mjINT_{_INTEGRATOR_NAMES[self.integrator].upper()}"
        )
        self.mj_data = mujoco.MjData(self.mj_model)

    def _restart(self, theta: np.ndarray) -> None:
        """MuJoCo's state at rest at ``theta`` (the model is compiled on first use)."""
        if not hasattr(self, "mj_model"):
            self._build()
        self._mujoco.mj_resetData(self.mj_model, self.mj_data)
        self.mj_data.qpos[:] = theta
        self._mujoco.mj_forward(self.mj_model, self.mj_data)

    def _integrate(self, tau: np.ndarray, h: float) -> None:
        model, data = self.mj_model, self.mj_data
        if model.opt.timestep != h:
            model.opt.timestep = h
        data.qfrc_applied[:] = tau
        self._mujoco.mj_step(model, data)
        self._theta = data.qpos.copy()
        self._v = data.qvel.copy()
