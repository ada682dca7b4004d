"""One Pinocchio model whose joint placements carry the uncertain parameters ``a``.

The uncertain parameters ``a`` are translation components of joint placements (and of the
end-effector frame's placement), expressed in the parent joint's frame
(:class:`~rr_toolkit.model.definition.ParameterSpec`).  A parameter's *slot* is where it lives
in a Pinocchio model (:func:`_resolve_slots`); :class:`KinematicModel` is one Pinocchio
``Model``/``Data`` pair whose placements carry one parameter vector, written in place by
:meth:`KinematicModel.set_parameters`, and answers position, orientation and Jacobian queries
for plain joint angles ``θ`` (continuous joints map to ``(cos θ, sin θ)`` through
:class:`_AngleMap`).

A :class:`~rr_toolkit.model.robot.Robot` owns a *true* model (the plant), a scratch model for
queries with arbitrary ``params``, and hands out separate *estimated* models to controllers, so
updating an estimate never touches the plant.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from rr_toolkit.core._validation import FLOAT64, as_shaped
from rr_toolkit.core.compiled import LazyKernel
from rr_toolkit.core.errors import ModelFileError, UnknownNameError
from rr_toolkit.model.definition import ParameterSpec

__all__ = ["KinematicModel"]

_AXES = "xyz"


@dataclass(frozen=True)
class _Slot:
    """Where parameter ``c`` lives in a Pinocchio model."""

    is_frame: bool
    index: int  # joint id, or frame id when is_frame
    axis: int
    parent_joint: int  # joint whose body the translation is expressed in


def _resolve_slots(
    model: pin.Model, frame_id: int, specs: tuple[ParameterSpec, ...] | None
) -> tuple[tuple[_Slot, ...], tuple[str, ...]]:
    """``(slots, labels)`` of the parameters ``specs`` in ``model`` (its frame ``frame_id``).

    ``None``: every joint-placement translation component, then the frame's offset.  An owner
    that is neither a joint nor the frame raises naming the valid ones.
    """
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
        if not (  # written by length; a strided or integer θ would compile the kernel anew
            type(theta) is np.ndarray
            and theta.dtype is FLOAT64
            and theta.shape == self.shape
            and theta.flags.carray
        ):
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
        fits = (
            type(params) is np.ndarray
            and params.shape == self._params.shape
            and params.flags.carray
        )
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
