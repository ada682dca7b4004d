"""Pinocchio kinematics of a robot with uncertain joint placements, and its kinematic regressor.

The uncertain parameters ``a`` are translation components of joint placements (and of the
end-effector frame's placement), expressed in the parent joint's frame.  For fixed joint angles
``θ`` the end-effector position is affine in ``a`` and the Jacobian satisfies (2.3)::

    J(θ, a) u = Y(θ, u) a        for every a,

where column ``c`` of ``Y`` (translation component ``j`` of a placement whose parent body is
``p``) is ``ω_p × (R_p e_j)``: the world angular velocity of body ``p`` under ``θ̇ = u`` crossed
with that body's ``j``-th axis in the world.  Neither ``ω_p`` nor ``R_p`` depends on ``a``.

:class:`KinematicModel` is one Pinocchio ``Model``/``Data`` pair whose placements carry one
parameter vector; a :class:`Robot` owns a *true* model (the plant), a scratch model for queries
with arbitrary ``params``, and hands out separate *estimated* models to controllers, so updating
an estimate never touches the plant.  :class:`DynamicModel` is the same with rigid-body dynamics
(ABA, RNEA, gravity) for a plant with mass (:mod:`rr_toolkit.loop.plant`).

For the pose task (m = 6) :meth:`Robot.frame_jacobian` gives ``[J_v; J_ω]`` in world-aligned
axes and :meth:`Robot.pose_regressor` the 6-row ``[Y_v; Y_ω]``, whose angular rows are zero:
a frame's angular velocity depends on the joint axes only, never on placement translations.

Robots are found by name in one registry: entry points in the group ``rr_toolkit.robots`` whose
value is a :class:`RobotDefinition` (the built-ins are listed in this project's
``pyproject.toml``, exactly as a third-party robot package lists its own).  An entry point that
fails to import raises naming it; it never vanishes from :func:`robot_names`.  Any other URDF is
loaded by path: :func:`load_robot_spec` with a table ``{urdf, frame, lock_joints}``.
"""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import cast

import numpy as np
import pinocchio as pin

from rr_toolkit.core._entry_points import entry_points, load_entry_point
from rr_toolkit.core._validation import FLOAT64, as_shaped, as_vector
from rr_toolkit.core.compiled import LazyKernel
from rr_toolkit.core.errors import (
    InvalidInputError,
    ModelFileError,
    RRToolkitError,
    UnknownNameError,
)
from rr_toolkit.core.limits import MAX_JOINTS, MAX_URDF_BYTES
from rr_toolkit.model.urdf_checks import check_urdf

__all__ = [
    "ROBOT_ENTRY_POINT_GROUP",
    "DynamicModel",
    "KinematicModel",
    "Limits",
    "ParameterSpec",
    "Robot",
    "RobotDefinition",
    "ROBOT_TABLE_KEYS",
    "check_robot_spec",
    "load_robot",
    "load_robot_spec",
    "robot_definition",
    "robot_label",
    "robot_names",
]

_AXES = "xyz"

#: Entry-point group in which every robot, built-in or third-party, is registered: the value
#: is a :class:`RobotDefinition` (built-ins are listed in this project's ``pyproject.toml``).
ROBOT_ENTRY_POINT_GROUP = "rr_toolkit.robots"


@dataclass(frozen=True)
class Limits:
    """Element-wise bounds ``lower <= value <= upper`` (infinite where there is no bound)."""

    lower: np.ndarray
    upper: np.ndarray


@dataclass(frozen=True)
class ParameterSpec:
    """One uncertain parameter: component ``axis`` (0=x, 1=y, 2=z) of a placement translation.

    ``owner`` is a joint name (the joint's placement in its parent joint's frame) or the
    end-effector frame's name (its placement on its parent joint).  ``label`` is the name users
    see, e.g. ``"d4"`` or ``"panda_joint3.y"``.
    """

    label: str
    owner: str
    axis: int


@dataclass(frozen=True)
class RobotDefinition:
    """Everything needed to build a :class:`Robot` from a URDF: what a robot entry point holds.

    ``name`` must equal the entry point's name.  ``urdf`` is called when the robot is loaded
    (so a definition can point into an installed package without touching the disk at import).
    """

    name: str
    description: str
    urdf: Callable[[], Path]
    frame: str
    #: θ(0) [rad]; ``None``: the home pose of :mod:`rr_toolkit.model.home_pose` (SRDF or search).
    default_theta: tuple[float, ...] | None
    #: Explicit parameter list, or ``None`` for "every joint-placement translation component plus
    #: the end-effector frame offset" (the scheme of ``kinova`` and ``panda``).
    parameters: tuple[ParameterSpec, ...] | None = None
    #: Named parameter sets besides ``true``; ``nominal`` defaults to the URDF values.
    parameter_sets: Mapping[str, tuple[float, ...]] = field(default_factory=dict)
    locked_joints: tuple[str, ...] = ()
    #: The robot's own trajectory table for a built-in scenario (``{"circle": {...}}``): what a
    #: scenario whose trajectory is ``{kind = "robot"}`` runs on it instead of the derived one
    #: (:func:`rr_toolkit.loop.scenarios.robot_trajectory`); the JACO2 carries the chapter's.
    scenario_trajectories: Mapping[str, Mapping[str, object]] = field(default_factory=dict)
    #: ε [m/rad] of the damped least-squares fallback on this robot
    #: (:class:`rr_toolkit.loop.controller.ControllerConfig`); ``None``: the scenarios' default.
    fallback_damping_sigma: float | None = None


def robot_names() -> list[str]:
    """Names of the registered robots (entry points in ``rr_toolkit.robots``), sorted."""
    return sorted(entry_points(ROBOT_ENTRY_POINT_GROUP))


def robot_definition(name: str) -> RobotDefinition:
    """The :class:`RobotDefinition` registered as ``name`` (its entry point is loaded).

    Raises:
        UnknownNameError: no robot of that name (lists the registered ones).
        RRToolkitError: the entry point cannot be imported or holds something else.
    """
    points = entry_points(ROBOT_ENTRY_POINT_GROUP)
    if name not in points:
        raise UnknownNameError("robot", name, points)
    ep = points[name]
    definition = load_entry_point(ep, "robot")
    if not isinstance(definition, RobotDefinition):
        raise RRToolkitError(
            f"robot entry point {name!r} ({ep.value}) holds a {type(definition).__name__}, "
            "not a RobotDefinition"
        )
    if definition.name != name:
        raise RRToolkitError(
            f"robot entry point {name!r} ({ep.value}) holds the definition of "
            f"{definition.name!r}; the two names must agree"
        )
    return definition


def load_robot(name: str) -> Robot:
    """Load robot ``name`` (see :func:`robot_names`) with its true parameters."""
    return Robot.from_definition(robot_definition(name))


#: Keys of a robot given as a table (TOML ``robot = { urdf = "...", frame = "..." }``).
ROBOT_TABLE_KEYS = {
    "urdf": "path of the URDF file (in TOML: relative to the scenario file)",
    "frame": "end-effector frame name",
    "lock_joints": "joints held fixed at their neutral value (list of names; default none)",
}


def check_robot_spec(value: object, name: str = "robot") -> str | dict[str, object]:
    """A robot given by name (a string) or as a table ``{urdf, frame, lock_joints}``, checked.

    The table is checked for its keys and their types only; the file is read by
    :func:`load_robot_spec`.  Returns the name, or a new dict with ``lock_joints`` a list.
    """
    if isinstance(value, str) and value:
        return value
    if not isinstance(value, Mapping):
        raise InvalidInputError(
            f"{name} must be a robot name or a table {{urdf = ..., frame = ...}}, got {value!r}"
        )
    for key in value:
        if key not in ROBOT_TABLE_KEYS:
            raise UnknownNameError(f"key of {name}", str(key), ROBOT_TABLE_KEYS)
    for key in ("urdf", "frame"):
        if not isinstance(value.get(key), str) or not value[key]:
            raise InvalidInputError(
                f"{name}.{key} must be a non-empty string, got {value.get(key)!r}"
            )
    locked = value.get("lock_joints", [])
    if (
        isinstance(locked, str)
        or not isinstance(locked, (list, tuple))
        or not all(isinstance(j, str) and j for j in locked)
    ):
        raise InvalidInputError(f"{name}.lock_joints must be a list of joint names, got {locked!r}")
    return {"urdf": value["urdf"], "frame": value["frame"], "lock_joints": list(locked)}


def load_robot_spec(spec: str | Mapping[str, object]) -> Robot:
    """The robot a scenario's ``robot`` value names: a registered name or a URDF table.

    A table ``{urdf, frame, lock_joints}`` is read by :meth:`Robot.from_urdf` (its
    parameters: every joint-placement translation plus the frame's offset).
    """
    checked = check_robot_spec(spec)
    if isinstance(checked, str):
        if checked.lower().endswith(".urdf"):
            raise InvalidInputError(
                f"robot {checked!r} is a URDF file: give it as a table with its end-effector "
                f'frame, robot = {{ urdf = "{checked}", frame = "..." }}'
            )
        return load_robot(checked)
    locked = cast("list[str]", checked["lock_joints"])
    return Robot.from_urdf(str(checked["urdf"]), str(checked["frame"]), locked_joints=tuple(locked))


def robot_label(spec: str | Mapping[str, object]) -> str:
    """A short name for a robot spec: the name, or the URDF file's stem for a table."""
    if isinstance(spec, str):
        return spec
    return Path(str(spec.get("urdf", "robot"))).stem


def _read_urdf(path: Path, locked_joints: tuple[str, ...]) -> pin.Model:
    """The Pinocchio model of a URDF file, checked first (:func:`.urdf_checks.check_urdf`)."""
    if not path.is_file():
        raise ModelFileError(f"URDF file not found: {path}")
    size = path.stat().st_size
    if size > MAX_URDF_BYTES:
        raise InvalidInputError(
            f"URDF file {path} has {size} bytes, over the limit of {MAX_URDF_BYTES} "
            "(rr_toolkit.core.limits.MAX_URDF_BYTES)"
        )
    try:
        tree = ElementTree.parse(path)
    except ElementTree.ParseError as exc:
        raise ModelFileError(f"URDF file {path} is not well-formed XML: {exc}") from exc
    check_urdf(tree.getroot(), path, locked_joints)
    try:
        model = pin.buildModelFromUrdf(str(path))
    except (ValueError, RuntimeError) as exc:
        raise ModelFileError(f"Pinocchio cannot read URDF {path}: {exc}") from exc
    if len(set(locked_joints)) != len(locked_joints):
        twice = next(j for j in locked_joints if locked_joints.count(j) > 1)
        raise InvalidInputError(f"joint {twice!r} is locked twice (lock_joints of {path})")
    if locked_joints:
        names = list(model.names)
        missing = [j for j in locked_joints if j not in names]
        if missing:
            raise UnknownNameError("joint", missing[0], names[1:])
        ids = [model.getJointId(j) for j in locked_joints]
        model = pin.buildReducedModel(model, ids, pin.neutral(model))
    return model


class _AngleMap:
    """Maps plain joint angles θ (length n) to Pinocchio's configuration q (length nq).

    Revolute/prismatic joints copy θ; continuous joints (``nq = 2``, ``nv = 1``) take
    ``(cos θ, sin θ)``.  ``joints`` lists the joint ids that θ drives, in θ's order (default:
    every joint); the others stay at their neutral value.  Built once per model; ``q`` is a
    reused buffer, and when θ's continuous joints sit at evenly spaced q indices (every joint
    continuous, as on jaco2) the map is two ufunc calls writing through strided views.
    """

    def __init__(self, model: pin.Model, joints: list[int] | None = None) -> None:
        joints = list(range(1, model.njoints)) if joints is None else joints
        plain_q, plain_t, cont_q, cont_t = [], [], [], []
        for t_index, jid in enumerate(joints):
            joint = model.joints[jid]
            if joint.nq == joint.nv == 1:
                plain_q.append(joint.idx_q)
                plain_t.append(t_index)
            elif joint.nq == 2 and joint.nv == 1:
                cont_q.append(joint.idx_q)
                cont_t.append(t_index)
            else:
                raise ModelFileError(
                    f"joint {joint.shortname()} (nq={joint.nq}, nv={joint.nv}) is not supported: "
                    "rr-toolkit handles 1-DOF revolute, prismatic and continuous joints"
                )
        self.plain_q = np.array(plain_q, dtype=int)
        self.plain_v = np.array(plain_t, dtype=int)
        self.cos_q = np.array(cont_q, dtype=int)
        self.sin_q = self.cos_q + 1
        self.cont_v = np.array(cont_t, dtype=int)
        self.q = pin.neutral(model)
        #: ``(start, stride)`` of θ's (cos, sin) pairs in q when every joint of θ is continuous
        #: and evenly spaced (jaco2): then one compiled call writes them all.
        self.strided: tuple[int, int] | None = None
        n = len(joints)
        self.shape = (n,)  # θ's
        if not plain_q and cont_t == list(range(n)) and n > 0:
            steps = np.diff(self.cos_q)
            if n == 1 or np.all(steps == steps[0]):
                self.strided = (int(self.cos_q[0]), int(steps[0]) if n > 1 else 2)

    #: The compiled (cos, sin) map (reference: :func:`rr_toolkit.core.compiled.cos_sin_reference`).
    _cos_sin = LazyKernel("cos_sin")

    def __call__(self, theta: np.ndarray) -> np.ndarray:
        if not (type(theta) is np.ndarray and theta.shape == self.shape):  # written by length
            theta = as_shaped(theta, self.shape, "theta", " (one angle per joint)")
        q = self.q
        strided = self.strided
        if strided is not None:
            self._cos_sin(theta, q, *strided)
            return q
        if self.plain_q.size:
            q[self.plain_q] = theta[self.plain_v]
        if self.cont_v.size:
            angles = theta[self.cont_v]
            q[self.cos_q] = np.cos(angles)
            q[self.sin_q] = np.sin(angles)
        return q


def _placement_blocks(
    targets: list[tuple[np.ndarray, int]], slots: tuple[_Slot, ...]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """``(joints, joints_at, frames, frames_at)`` for the compiled parameter write, or ``None``.

    ``targets`` are views into Pinocchio's placements (joint placements live in one array of
    SE3, frames in one array of Frame).  Each group becomes one flat float64 view spanning
    its targets, from the first to the last, inside that one array, with the (2, k) array of
    (element offset, parameter index) pairs; ``None`` if a target's address is not a whole
    number of float64 from its group's first (then the plain stores are used).
    """
    groups: dict[bool, list[tuple[int, int, np.ndarray]]] = {False: [], True: []}
    for c, ((translation, axis), slot) in enumerate(zip(targets, slots, strict=True)):
        if translation.dtype != np.float64 or translation.strides != (8,):
            return None
        address = translation.__array_interface__["data"][0] + 8 * axis
        groups[slot.is_frame].append((address, c, translation))
    blocks: list[np.ndarray] = []
    for members in groups.values():
        if not members:
            blocks += [np.empty(0), np.empty((2, 0), dtype=np.int64)]
            continue
        low = min(members, key=lambda m: m[0])
        offsets = [address - low[0] for address, _, _ in members]
        if any(offset % 8 for offset in offsets):
            return None
        base = low[2]
        first = (low[0] - base.__array_interface__["data"][0]) // 8  # the axis of the lowest
        span = max(offsets) // 8 + 1
        block = np.lib.stride_tricks.as_strided(base[first:], shape=(span,), strides=(8,))
        at = np.array([[o // 8 for o in offsets], [c for _, c, _ in members]], dtype=np.int64)
        blocks += [block, at]
    return blocks[0], blocks[1], blocks[2], blocks[3]


@dataclass(frozen=True)
class _Slot:
    """Where parameter ``c`` lives in a Pinocchio model."""

    is_frame: bool
    index: int  # joint id, or frame id when is_frame
    axis: int
    parent_joint: int  # joint whose body the translation is expressed in


class KinematicModel:
    """One Pinocchio model/data whose placements carry one parameter vector ``a``.

    Position and Jacobian are of the end-effector frame's origin, position rows only, in the base
    (world) frame.  ``set_parameters`` writes the translations in place; nothing else changes.
    """

    def __init__(
        self, model: pin.Model, frame_id: int, slots: tuple[_Slot, ...], params: np.ndarray
    ) -> None:
        self._model = model
        self._data = model.createData()
        self._frame_id = frame_id
        self._slots = slots
        self._angles = _AngleMap(model)
        self._views()
        self._params = np.empty(len(slots))
        self._store_parameters(params)  # numba is not imported to build a model

    def _views(self) -> None:
        """The views into the model and data the hot path writes and reads (rebuilt on load)."""
        self._targets = self._placement_views()
        self._blocks = _placement_blocks(self._targets, self._slots)
        self._translation = self._data.oMf[self._frame_id].translation  # live: updated in place

    def _placement_views(self) -> list[tuple[np.ndarray, int]]:
        """Views into the placements' translation vectors (Pinocchio returns references).

        Writing a parameter is then one scalar store, not two binding look-ups.
        """
        model = self._model
        return [
            (
                model.frames[slot.index].placement.translation
                if slot.is_frame
                else model.jointPlacements[slot.index].translation,
                slot.axis,
            )
            for slot in self._slots
        ]

    def __getstate__(self) -> dict[str, object]:
        """Pickle/copy the model; its data and the views into it are rebuilt on load.

        (A copied view would no longer write into the copied model.)
        """
        views = ("_targets", "_blocks", "_data", "_translation")
        return {k: v for k, v in self.__dict__.items() if k not in views}

    def __setstate__(self, state: dict[str, object]) -> None:
        """Restore a pickled or copied model: new data, views into the restored placements."""
        self.__dict__.update(state)
        self._data = self._model.createData()
        self._views()

    @property
    def n(self) -> int:
        """Number of joints (velocity dimension)."""
        return int(self._model.nv)

    @property
    def parameters(self) -> np.ndarray:
        """A copy of the parameter vector the placements carry [m]."""
        return self._params.copy()

    def set_parameters(self, params: np.ndarray) -> None:
        """Write ``params`` [m] into the placements (unchecked: callers validate).

        One compiled call (:func:`~rr_toolkit.core.compiled.scatter_reference`) when the
        placements the parameters live in form at most two evenly laid out blocks (the joints'
        and the frames': :func:`_placement_blocks`), else one store per parameter.
        """
        fits = type(params) is np.ndarray and params.shape == self._params.shape
        if self._blocks is not None and fits and params.dtype is FLOAT64:
            self._scatter(params, *self._blocks, self._params)  # indexes by the lengths: checked
        else:
            self._store_parameters(params)

    def _store_parameters(self, params: np.ndarray) -> None:
        """:meth:`set_parameters` by one store per parameter (no compiled kernel)."""
        params = as_shaped(params, self._params.shape, "params", " (one per uncertain parameter)")
        for (translation, axis), value in zip(self._targets, params.tolist(), strict=True):
            translation[axis] = value
        self._params = params.astype(float)  # a copy

    _scatter = LazyKernel("scatter")

    def position(self, theta: np.ndarray) -> np.ndarray:
        """End-effector position x(θ, a) [m] (unchecked θ of length n)."""
        pin.forwardKinematics(self._model, self._data, self._angles(theta))
        pin.updateFramePlacement(self._model, self._data, self._frame_id)
        return self._translation.copy()  # the view into data.oMf it has just updated

    def position_and_jacobian(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(x, J)``: position [m] and (3, n) position Jacobian [m/rad], one kinematics pass."""
        model, data, fid = self._model, self._data, self._frame_id
        pin.computeJointJacobians(model, data, self._angles(theta))
        x = pin.updateFramePlacement(model, data, fid).translation.copy()
        jac = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        return x, jac

    def pose_and_jacobian(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x, R, J)``: position [m], rotation (3, 3) and (6, n) frame Jacobian, one pass.

        J is Pinocchio's ``LOCAL_WORLD_ALIGNED`` frame Jacobian: rows 0-2 the linear velocity
        of the frame's origin J_v [m/rad], rows 3-5 its angular velocity J_ω [rad/rad], both
        in world axes.
        """
        model, data, fid = self._model, self._data, self._frame_id
        pin.computeJointJacobians(model, data, self._angles(theta))
        placement = pin.updateFramePlacement(model, data, fid)
        jac = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        return placement.translation.copy(), placement.rotation.copy(), jac

    def rotation(self, theta: np.ndarray) -> np.ndarray:
        """End-effector orientation R(θ) (3, 3) in the base frame (unchecked θ)."""
        pin.forwardKinematics(self._model, self._data, self._angles(theta))
        return pin.updateFramePlacement(self._model, self._data, self._frame_id).rotation.copy()

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        """(3, n) position Jacobian [m/rad] in the base frame (unchecked θ; a fresh array).

        ``getFrameJacobian`` composes the frame's placement with its parent joint's itself, so
        no ``updateFramePlacement`` is needed here.
        """
        model, data = self._model, self._data
        pin.computeJointJacobians(model, data, self._angles(theta))
        return pin.getFrameJacobian(model, data, self._frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]

    def pinocchio(self) -> tuple[pin.Model, pin.Data, int]:
        """``(model, data, frame_id)``: this model's Pinocchio objects (for raw-call benchmarks).

        They are the live objects the methods above use: calling Pinocchio on them is exactly
        what :meth:`jacobian` does, minus the angle map and the checks.
        """
        return self._model, self._data, self._frame_id

    @property
    def strided_angles(self) -> tuple[int, int] | None:
        """``(start, stride)`` of θ's (cos, sin) pairs in q, or None.

        Set when every joint is continuous and evenly spaced in q (jaco2): then one compiled
        call maps θ to q.
        """
        return self._angles.strided

    def configuration(self, theta: np.ndarray) -> np.ndarray:
        """Pinocchio's configuration q for plain joint angles θ (a copy; cos/sin of continuous)."""
        return self._angles(theta).copy()

    def joint_positions(self, theta: np.ndarray) -> np.ndarray:
        """World positions of the base, every joint and the end effector, shape (n + 2, 3) [m]."""
        x = self.position(theta)  # runs forward kinematics
        joints = [self._data.oMi[i].translation.copy() for i in range(self._model.njoints)]
        return np.vstack([*joints, x])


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


def _strided_view(values: np.ndarray, indices: np.ndarray) -> np.ndarray | None:
    """``values[indices]`` as a view when the indices are evenly spaced and ascending, else None."""
    if indices.size == 0:
        return None
    step = int(indices[1] - indices[0]) if indices.size > 1 else 1
    if step <= 0 or np.any(np.diff(indices) != step):
        return None
    start = int(indices[0])
    return values[start : start + step * (indices.size - 1) + 1 : step]


class _Regressor:
    """Fast Y(θ, u): one Pinocchio call on a model with a prismatic joint per parameter.

    The augmented model inserts, before each joint that carries parameters (and after the
    end-effector frame's parent joint), prismatic joints along the parent frame's axes with
    identity placements; held at zero displacement it has the base model's kinematics.  The
    world-frame Jacobian column of the prismatic joint of parameter ``c`` is ``[R_p e_j; 0]``,
    and its time derivative under ``θ̇ = u`` is ``[ω_p × R_p e_j; 0]`` — exactly column ``c`` of
    Y.  So ``computeJointJacobiansTimeVariation`` gives the whole regressor in one call (its
    ``dJ``), with no per-joint Python loop; :meth:`transpose_times` gives ``Yᵀe`` directly.
    """

    def __init__(self, base: pin.Model, slots: tuple[_Slot, ...]) -> None:
        aug = pin.Model()
        before_joint: dict[int, list[int]] = {}  # joint id -> params on its placement
        after_joint: dict[int, list[int]] = {}  # joint id -> params on a frame it carries
        for c, slot in enumerate(slots):
            table = after_joint if slot.is_frame else before_joint
            table.setdefault(slot.parent_joint if slot.is_frame else slot.index, []).append(c)
        prismatic = (pin.JointModelPX, pin.JointModelPY, pin.JointModelPZ)
        param_joint = [0] * len(slots)

        def add_prismatic(parent: int, params: list[int]) -> int:
            for c in params:
                parent = aug.addJoint(
                    parent, prismatic[slots[c].axis](), pin.SE3.Identity(), f"_param_{c}"
                )
                param_joint[c] = parent
            return parent

        new_id = {0: 0}
        for jid in range(1, base.njoints):
            parent = add_prismatic(new_id[base.parents[jid]], before_joint.get(jid, []))
            new_id[jid] = aug.addJoint(
                parent, base.joints[jid], base.jointPlacements[jid], base.names[jid]
            )
            add_prismatic(new_id[jid], after_joint.get(jid, []))
        base_joints = [new_id[jid] for jid in range(1, base.njoints)]
        self._model = aug
        self._data = aug.createData()
        self._angles = _AngleMap(aug, base_joints)
        self._v = np.zeros(aug.nv)
        self._base_v = np.array([aug.joints[j].idx_v for j in base_joints], dtype=int)
        self._param_v = np.array([aug.joints[j].idx_v for j in param_joint], dtype=int)
        # θ's velocities sit at evenly spaced v indices on every built-in robot: then writing
        # u is one strided copy, not a fancy-index scatter.
        self._v_base = _strided_view(self._v, self._base_v)
        self._dJ_view = self._live_view()

    #: Yᵀe from ``dJ`` (reference: :func:`rr_toolkit.core.compiled.columns_times_reference`).
    _columns_times = LazyKernel("columns_times")
    _DERIVED = ("_data", "_v_base", "_dJ_view")

    def __getstate__(self) -> dict[str, object]:
        """Pickle/copy without the views into ``_v`` and Pinocchio's data (rebuilt on load)."""
        return {k: v for k, v in self.__dict__.items() if k not in self._DERIVED}

    def __setstate__(self, state: dict[str, object]) -> None:
        """Restore: new data, the strided view into the restored ``_v``, a fresh live dJ."""
        self.__dict__.update(state)
        self._data = self._model.createData()
        self._v_base = _strided_view(self._v, self._base_v)
        self._dJ_view = self._live_view()

    def _live_view(self) -> np.ndarray | None:
        """``data.dJ`` kept once if it is a view of Pinocchio's live matrix, else None.

        Each access of ``data.dJ`` builds a new array object; Pinocchio's binding returns a
        view, and the test here keeps a binding that returned copies correct.
        """
        view = self._data.dJ
        v = np.linspace(0.5, 1.5, self._model.nv)
        pin.computeJointJacobiansTimeVariation(self._model, self._data, pin.neutral(self._model), v)
        fresh = self._data.dJ
        live = view.shape == fresh.shape and bool(np.array_equal(view, fresh)) and fresh.any()
        return view if live else None

    def _dJ(self, theta: np.ndarray, u: np.ndarray) -> np.ndarray:
        if self._v_base is not None:
            self._v_base[:] = u
        else:
            self._v[self._base_v] = u
        pin.computeJointJacobiansTimeVariation(
            self._model, self._data, self._angles(theta), self._v
        )
        return self._data.dJ if self._dJ_view is None else self._dJ_view

    def __call__(self, theta: np.ndarray, u: np.ndarray, rows: int = 3) -> np.ndarray:
        """Y(θ, u), shape (rows, l) (a new array); ``rows = 6`` adds the angular rows."""
        return self._dJ(theta, u)[:rows, self._param_v]

    def transpose_times(self, theta: np.ndarray, u: np.ndarray, e: np.ndarray) -> np.ndarray:
        """``Y(θ, u)ᵀ e``, shape (l,), without forming Y: what the adaptation law (2.9) needs.

        One compiled pass over Pinocchio's ``dJ`` (:func:`~rr_toolkit.core.compiled.columns_times`;
        its reference is ``(e @ dJ[:3])[columns]``).
        """
        if getattr(e, "shape", None) not in ((3,), (6,)):  # the pass reads dJ's rows by e's
            raise InvalidInputError(
                f"e must be a position (3,) or pose (6,) error, got shape {np.shape(e)}"
            )
        return self._columns_times(
            self._dJ(theta, u), self._param_v, e, np.empty(self._param_v.size)
        )


class _BodyRegressor(_Regressor):
    """Y(θ, u) from the base model's bodies: memory linear in the joints, for large models.

    :class:`_Regressor`'s augmented model has ``nv = n + l`` (about 4n on a URDF given by
    path), and every Pinocchio ``Data`` holds four ``nv³`` tensors, so its memory grows as
    (4n)³: 4.3 GB at 100 joints.  This one keeps a copy of the base model (``nv = n``) and
    forms column ``c`` (axis ``j`` of body ``p``) as ``R_p (ω_p × e_j)``, ``ω_p`` the body's
    angular velocity in its own axes, from one ``forwardKinematics`` call and one pass over
    the bodies that carry parameters.  Its ``dJ`` is ``[Y; 0]`` (6, l), its columns all of l.
    """

    def __init__(self, base: pin.Model, slots: tuple[_Slot, ...]) -> None:
        self._model = pin.Model(base)
        self._data = self._model.createData()
        self._angles = _AngleMap(self._model)
        self._v = np.zeros(self._model.nv)
        self._base_v = np.arange(self._model.nv)
        self._param_v = np.arange(len(slots))
        parents = [slot.parent_joint for slot in slots]
        self._bodies = sorted(set(parents))
        where = {body: i for i, body in enumerate(self._bodies)}
        self._body_of = np.array([where[p] for p in parents], dtype=int)
        self._axis_of = np.array([slot.axis for slot in slots], dtype=int)
        self._out = np.zeros((6, len(slots)))
        self._v_base = self._v
        self._dJ_view = None

    def __setstate__(self, state: dict[str, object]) -> None:
        """Restore: new data (nothing else is derived)."""
        self.__dict__.update(state)
        self._data = self._model.createData()
        self._v_base = self._v
        self._dJ_view = None

    def _dJ(self, theta: np.ndarray, u: np.ndarray) -> np.ndarray:
        self._v[:] = u
        data = self._data
        pin.forwardKinematics(self._model, data, self._angles(theta), self._v)
        rotations = np.array([data.oMi[b].rotation for b in self._bodies])  # (B, 3, 3)
        w = np.array([data.v[b].angular for b in self._bodies])  # (B, 3), body axes
        skew = np.zeros((len(self._bodies), 3, 3))  # skew[:, :, j] = w × e_j
        skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
        skew[:, 1, 0], skew[:, 2, 0], skew[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
        columns = rotations @ skew  # columns[b, :, j] = R_b (w_b × e_j)
        self._out[:3] = columns[self._body_of, :, self._axis_of].T
        return self._out


#: Largest ``n + l`` for which the one-call augmented :class:`_Regressor` is used (its Pinocchio
#: ``Data`` is 32·(n + l)³ bytes: 8 MB here); larger models use :class:`_BodyRegressor`.
AUGMENTED_REGRESSOR_MAX_NV = 64


def _make_regressor(base: pin.Model, slots: tuple[_Slot, ...]) -> _Regressor:
    """The fast augmented regressor for small models, the linear-memory one for large ones."""
    if base.nv + len(slots) <= AUGMENTED_REGRESSOR_MAX_NV:
        return _Regressor(base, slots)
    return _BodyRegressor(base, slots)


def _resolve_slots(
    model: pin.Model, frame_id: int, specs: tuple[ParameterSpec, ...] | None
) -> tuple[tuple[_Slot, ...], tuple[str, ...]]:
    frame = model.frames[frame_id]
    if specs is None:  # every joint-placement translation, then the end-effector frame offset
        specs = tuple(
            ParameterSpec(f"{model.names[j]}.{_AXES[k]}", model.names[j], k)
            for j in range(1, model.njoints)
            for k in range(3)
        ) + tuple(ParameterSpec(f"{frame.name}.{_AXES[k]}", frame.name, k) for k in range(3))
    joint_names = list(model.names)[1:]
    slots = []
    for spec in specs:
        if spec.owner == frame.name:
            slots.append(_Slot(True, frame_id, spec.axis, frame.parentJoint))
        elif spec.owner in joint_names:
            jid = model.getJointId(spec.owner)
            slots.append(_Slot(False, jid, spec.axis, model.parents[jid]))
        else:
            raise UnknownNameError("parameter owner", spec.owner, [*joint_names, frame.name])
    return tuple(slots), tuple(spec.label for spec in specs)


class Robot:
    """A serial arm: true kinematics (the plant), parameter sets, limits and the regressor.

    Users pass plain joint-angle vectors ``theta`` of length ``n`` [rad] whatever the joint types
    (continuous joints are mapped to Pinocchio's ``(cos, sin)`` inside).  ``m = 3``: position of the
    end-effector frame's origin in the base frame [m].
    """

    m = 3

    def __init__(
        self,
        name: str,
        model: pin.Model,
        frame: str,
        default_theta: np.ndarray,
        specs: tuple[ParameterSpec, ...] | None = None,
        parameter_sets: dict[str, np.ndarray] | None = None,
        true_parameters: np.ndarray | None = None,
    ) -> None:
        if model.nv > MAX_JOINTS:  # each Pinocchio Data would hold 32·nv³ bytes
            raise InvalidInputError(
                f"robot {name!r} has {model.nv} joints, over the limit of {MAX_JOINTS} "
                "(rr_toolkit.core.limits.MAX_JOINTS)"
            )
        frames = [f.name for f in model.frames]
        if frame not in frames or model.frames[model.getFrameId(frame)].name != frame:
            raise UnknownNameError("frame", frame, frames)
        self.name = name
        self.frame = frame
        self._model = model
        self._frame_id = model.getFrameId(frame)
        self._slots, self.parameter_names = _resolve_slots(model, self._frame_id, specs)
        self._specs = specs
        self.n = int(model.nv)
        self.l = len(self._slots)
        urdf_values = self._read_parameters(model)
        #: Parameter values as written in the URDF [m].
        self.urdf_parameters = urdf_values
        sets = {"nominal": urdf_values.copy()}
        for key, values in (parameter_sets or {}).items():
            sets[key] = as_vector(values, self.l, f"parameter set {key!r} of {name}")
        true = urdf_values if true_parameters is None else true_parameters
        sets["true"] = as_vector(true, self.l, "true_parameters").copy()
        self.parameter_sets: dict[str, np.ndarray] = sets
        angles = _AngleMap(model)
        lower = np.full(self.n, -np.inf)
        upper = np.full(self.n, np.inf)
        plain = angles.plain_v
        lower[plain] = model.lowerPositionLimit[angles.plain_q]
        upper[plain] = model.upperPositionLimit[angles.plain_q]
        #: Joint-angle limits [rad]; infinite for continuous joints.
        self.joint_limits = Limits(lower, upper)
        vmax = np.asarray(model.velocityLimit, dtype=float).copy()
        vmax[vmax <= 0] = np.inf  # URDFs without a velocity limit
        #: Joint-speed limits [rad/s] from the URDF.
        self.speed_limits = Limits(-vmax, vmax)
        self.default_theta = as_vector(default_theta, self.n, f"default_theta of {name}")
        #: How :attr:`default_theta` was chosen: ``registered``, ``srdf:<state>``,
        #: ``manipulability search`` (:mod:`rr_toolkit.model.home_pose`) or ``given``.
        self.default_theta_source = "given"
        #: The robot's own built-in-scenario trajectories (:class:`RobotDefinition`'s).
        self.scenario_trajectories: dict[str, dict[str, object]] = {}
        #: The robot's own ε of the damped fallback, or ``None`` (:class:`RobotDefinition`'s).
        self.fallback_damping_sigma: float | None = None
        self.true_model = self.model(self.true_parameters)
        self._query = self.model(self.true_parameters)
        self._regressor = _make_regressor(model, self._slots)

    @property
    def joint_names(self) -> list[str]:
        """Names of the n joints, in θ's order (the URDF's joint names)."""
        return [str(name) for name in list(self._model.names)[1:]]

    @property
    def pinocchio_model(self) -> pin.Model:
        """The nominal Pinocchio model the robot was read into (do not modify it)."""
        return self._model

    @property
    def frame_id(self) -> int:
        """Pinocchio index of the end-effector frame."""
        return int(self._frame_id)

    def _keep_extras(self, source: Robot) -> Robot:
        """Copy the home pose's origin and the scenario trajectories from ``source``."""
        self.default_theta_source = source.default_theta_source
        self.fallback_damping_sigma = source.fallback_damping_sigma
        self.scenario_trajectories = {k: dict(v) for k, v in source.scenario_trajectories.items()}
        return self

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, n={self.n}, m={self.m}, l={self.l}, frame={self.frame!r})"

    # ----------------------------------------------------------------------------- building
    @classmethod
    def from_definition(cls, definition: RobotDefinition) -> Robot:
        """Build from a :class:`RobotDefinition` (what :func:`load_robot` does)."""
        urdf = definition.urdf()
        model = _read_urdf(urdf, definition.locked_joints)
        given = definition.default_theta
        robot = cls(
            definition.name,
            model,
            definition.frame,
            np.zeros(model.nv) if given is None else np.asarray(given, dtype=float),
            definition.parameters,
            {k: np.asarray(v, dtype=float) for k, v in definition.parameter_sets.items()},
        )
        robot.scenario_trajectories = {
            k: dict(v) for k, v in definition.scenario_trajectories.items()
        }
        robot.fallback_damping_sigma = definition.fallback_damping_sigma
        if given is None:
            robot._set_home_pose(urdf, definition.locked_joints)
        else:
            robot.default_theta_source = "registered"
        return robot

    def _set_home_pose(self, urdf: Path, locked_joints: tuple[str, ...]) -> None:
        """θ(0) := the home pose of :mod:`rr_toolkit.model.home_pose` (SRDF state or search)."""
        from rr_toolkit.model.home_pose import home_pose

        pose = home_pose(self, urdf, locked_joints)
        self.default_theta = np.array(pose.theta, dtype=float)
        self.default_theta_source = pose.source

    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        frame: str,
        *,
        name: str | None = None,
        default_theta: np.ndarray | None = None,
        locked_joints: tuple[str, ...] = (),
    ) -> Robot:
        """Build from any URDF; parameters: every joint-placement translation + frame offset.

        θ(0) is ``default_theta`` if given, else the home pose of :mod:`rr_toolkit.model.home_pose`
        (an SRDF state shipped with the URDF, or the cached manipulability search).
        """
        path = Path(path)
        model = _read_urdf(path, locked_joints)
        frames = [f.name for f in model.frames]
        if frame not in frames:
            raise UnknownNameError("frame", frame, frames, hint=f"(in {path})")
        if model.frames[model.getFrameId(frame)].parentJoint == 0:
            raise InvalidInputError(
                f"frame {frame!r} of {path} is fixed to the base: there is no joint between the "
                "base and it to control (name a frame on the arm)"
            )
        if default_theta is None:  # the home pose: an SRDF state or the manipulability search
            robot = cls(name or path.stem, model, frame, np.zeros(model.nv))
            robot._set_home_pose(path, locked_joints)
            return robot
        return cls(name or path.stem, model, frame, np.asarray(default_theta, dtype=float))

    def _read_parameters(self, model: pin.Model) -> np.ndarray:
        values = []
        for slot in self._slots:
            placement = (
                model.frames[slot.index].placement
                if slot.is_frame
                else model.jointPlacements[slot.index]
            )
            values.append(float(placement.translation[slot.axis]))
        return np.array(values)

    def model(self, params: np.ndarray | None = None) -> KinematicModel:
        """A new, separate Pinocchio model/data carrying ``params`` (default: nominal).

        Controllers hold one of these as their estimate ``â``; updating it changes nothing else.
        """
        values = self.nominal_parameters if params is None else self.check_parameters(params)
        return KinematicModel(pin.Model(self._model), self._frame_id, self._slots, values)

    def dynamics_model(self, params: np.ndarray) -> DynamicModel:
        """A new, separate model with the URDF's inertias whose placements carry ``params`` [m].

        ``robot.dynamics_model(robot.true_parameters)`` is the plant's forward dynamics; a
        controller's estimate ``â`` gives the model its gravity compensation is computed from.
        """
        values = self.check_parameters(params)
        return DynamicModel(pin.Model(self._model), self._frame_id, self._slots, values)

    def perturbed(self, sigma_m: float, seed: int) -> Robot:
        """The same robot whose TRUE parameters are drawn around the URDF values.

        Manufacturing error: each parameter gets independent Gaussian noise of standard
        deviation ``sigma_m`` [m] (seeded).  Named sets (``nominal`` ...) are unchanged.
        """
        if not np.isfinite(sigma_m) or sigma_m < 0:
            raise InvalidInputError(f"sigma_m must be a finite value >= 0 [m], got {sigma_m}")
        rng = np.random.default_rng(seed)
        return self.with_true_parameters(self.urdf_parameters + rng.normal(0.0, sigma_m, self.l))

    def with_true_parameters(self, params: np.ndarray) -> Robot:
        """The same robot with the plant's (true) parameters replaced by ``params`` [m]."""
        params = self.check_parameters(params)
        sets = {k: v for k, v in self.parameter_sets.items() if k not in ("true", "nominal")}
        robot = Robot(
            self.name, self._model, self.frame, self.default_theta, self._specs, sets, params
        )
        robot.parameter_sets["nominal"] = self.nominal_parameters
        return robot._keep_extras(self)

    # ----------------------------------------------------------------------------- parameters
    @property
    def true_parameters(self) -> np.ndarray:
        """The plant's parameter values a [m] (a copy)."""
        return self.parameter_sets["true"].copy()

    @property
    def nominal_parameters(self) -> np.ndarray:
        """The nominal estimate a⁰ [m] a controller starts from (a copy)."""
        return self.parameter_sets["nominal"].copy()

    def parameter_set(self, name: str) -> np.ndarray:
        """A named parameter set (``true``, ``nominal`` and robot-specific ones) [m]."""
        try:
            return self.parameter_sets[name].copy()
        except KeyError:
            raise UnknownNameError("parameter set", name, self.parameter_sets) from None

    def check_theta(self, theta: object) -> np.ndarray:
        """Validate joint angles [rad]: n finite values."""
        return as_vector(theta, self.n, f"theta (joint angles of {self.name}, n={self.n})")

    def check_velocity(self, u: object) -> np.ndarray:
        """Validate joint velocities [rad/s]: n finite values."""
        return as_vector(u, self.n, f"u (joint velocities of {self.name}, n={self.n})")

    def check_parameters(self, params: object) -> np.ndarray:
        """Validate a parameter vector [m]: l finite values."""
        return as_vector(params, self.l, f"params ({self.name} has l={self.l} parameters)")

    # ----------------------------------------------------------------------------- kinematics
    def _with(self, params: np.ndarray | None) -> KinematicModel:
        if params is None:
            return self.true_model
        self._query.set_parameters(self.check_parameters(params))
        return self._query

    def position(self, theta: object, params: np.ndarray | None = None) -> np.ndarray:
        """End-effector position x = f(θ, a) [m] in the base frame (default a: true values)."""
        return self._with(params).position(self.check_theta(theta))

    def jacobian(self, theta: object, params: np.ndarray | None = None) -> np.ndarray:
        """(3, n) position Jacobian J(θ, a) [m/rad] in the base frame (default a: true)."""
        return self._with(params).jacobian(self.check_theta(theta)).copy()

    def regressor(self, theta: object, u: object) -> np.ndarray:
        """Kinematic regressor Y(θ, u), shape (3, l): ``J(θ, a) u == Y(θ, u) a`` for all a (2.3)."""
        return self._regressor(self.check_theta(theta), self.check_velocity(u))

    def pose_regressor(self, theta: object, u: object) -> np.ndarray:
        """The 6-row regressor [Y_v; Y_ω] of the pose task, shape (6, l).

        ``[J_v; J_ω](θ, a) u`` is affine in the translation parameters a with these rows; the
        angular rows are zero: a frame's angular velocity depends on the joint axes (the
        placements' rotations) only, never on their translations (SPEC §5).
        """
        return self._regressor(self.check_theta(theta), self.check_velocity(u), rows=6)

    def rotation(self, theta: object, params: np.ndarray | None = None) -> np.ndarray:
        """End-effector orientation R(θ) (3, 3) in the base frame (default a: true values)."""
        return self._with(params).rotation(self.check_theta(theta))

    def frame_jacobian(self, theta: object, params: np.ndarray | None = None) -> np.ndarray:
        """(6, n) frame Jacobian [J_v; J_ω] in world-aligned axes (default a: true values)."""
        return self._with(params).pose_and_jacobian(self.check_theta(theta))[2].copy()

    @property
    def has_position_limits(self) -> bool:
        """Whether the URDF gives a finite angle limit for at least one joint."""
        limits = self.joint_limits
        return bool(np.isfinite(limits.lower).any() or np.isfinite(limits.upper).any())

    def regressor_pinocchio(
        self, theta: np.ndarray, u: np.ndarray
    ) -> tuple[pin.Model, pin.Data, np.ndarray, np.ndarray]:
        """``(model, data, q, v)`` of the regressor's one Pinocchio call for (θ, u).

        ``pin.computeJointJacobiansTimeVariation(model, data, q, v)`` then leaves Y(θ, u) in
        ``data.dJ`` (position rows, the parameter columns): what :meth:`regressor` does, for
        benchmarks that time the raw call.  q and v are fresh arrays.
        """
        reg = self._regressor
        if isinstance(reg, _BodyRegressor):
            raise RRToolkitError(
                f"{self.name} (n + l = {self.n + self.l} > {AUGMENTED_REGRESSOR_MAX_NV}) forms its "
                "regressor body by body, not in one Pinocchio call: there is no raw call to time"
            )
        v = np.zeros(reg._model.nv)
        v[reg._base_v] = u
        return reg._model, reg._data, reg._angles(theta).copy(), v

    def regressor_time_variation(
        self, theta: np.ndarray, u: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(dJ, columns)`` (unchecked θ, u): the regressor's one Pinocchio output, unformed.

        ``Y(θ, u) = dJ[:3, columns]`` (``dJ[:6, columns]`` for the pose rows).  ``dJ`` is
        Pinocchio's own matrix: valid until the next regressor call on this robot (copy it to
        keep it); :meth:`regressor` and :meth:`regressor_transpose_times` form Y and Yᵀe.
        """
        reg = self._regressor
        return reg._dJ(theta, u), reg._param_v

    def regressor_transpose_times(
        self, theta: np.ndarray, u: np.ndarray, e: np.ndarray
    ) -> np.ndarray:
        """``Y(θ, u)ᵀ e`` (unchecked), shape (l,): the adaptation law's (2.9) input."""
        return self._regressor.transpose_times(theta, u, e)

    def regressor_reference(self, theta: object, u: object) -> np.ndarray:
        """Y(θ, u) the slow, obvious way: body velocities from Pinocchio, one column at a time.

        Kept as the independent reference the fast :meth:`regressor` is tested against.
        """
        theta = self.check_theta(theta)
        u = self.check_velocity(u)
        model = self.true_model._model
        data = model.createData()
        pin.forwardKinematics(model, data, _AngleMap(model)(theta), u)
        columns = []
        for slot in self._slots:
            rotation = data.oMi[slot.parent_joint].rotation
            omega = rotation @ data.v[slot.parent_joint].angular
            columns.append(np.cross(omega, rotation[:, slot.axis]))
        return np.array(columns).T.reshape(3, self.l)

    def describe(self) -> dict[str, object]:
        """A JSON-ready summary: n, m, l, frame, parameter names and sets, limits."""
        return {
            "name": self.name,
            "n": self.n,
            "m": self.m,
            "l": self.l,
            "frame": self.frame,
            "parameter_names": list(self.parameter_names),
            "parameter_sets": {k: v.tolist() for k, v in self.parameter_sets.items()},
            "joint_limits_rad": [
                self.joint_limits.lower.tolist(),
                self.joint_limits.upper.tolist(),
            ],
            "speed_limits_rad_s": [
                self.speed_limits.lower.tolist(),
                self.speed_limits.upper.tolist(),
            ],
            "default_theta_rad": self.default_theta.tolist(),
            "default_theta_source": self.default_theta_source,
        }
