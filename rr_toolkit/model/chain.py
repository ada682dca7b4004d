"""A compiled kinematics path for chains of revolute and prismatic joints, checked by Pinocchio.

:class:`SerialChain` reads a Pinocchio model once — each joint's placement in its parent, its
type and axis, the end-effector frame's placement — into three small arrays, and answers the
frame's forward kinematics (position, rotation), its ``LOCAL_WORLD_ALIGNED`` Jacobian (position
rows, m = 3, or ``[J_v; J_ω]``, m = 6) and the kinematic regressor Y(θ, u) of (2.3) in one
compiled call each (:mod:`rr_toolkit.model._chain_kernels`), about the cost of one Pinocchio
Python call where the toolkit's Pinocchio path makes three.

Pinocchio stays the reference.  :meth:`SerialChain.from_model` reads the model and
:meth:`SerialChain.check` holds the kernels equal to Pinocchio at random configurations (and
random translation parameters) to :data:`CHAIN_TOLERANCE`; a model the chain cannot represent
(a joint type other than the revolute and prismatic ones of :data:`SUPPORTED_JOINTS`) or that
fails the check keeps the Pinocchio path, and the chain's :attr:`SerialChain.reason` says why
(``""``: the compiled path is in use).  A joint off the frame's support (a branch) is handled:
its Jacobian column is zero, as Pinocchio's.

θ is the toolkit's plain joint-angle vector (continuous joints by their angle, not Pinocchio's
``(cos, sin)``); the parameters a are translation components of placements, written into
:attr:`SerialChain.array`'s placement translations by :meth:`SerialChain.with_parameters`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from types import ModuleType
from typing import Any, Protocol, cast

import numpy as np
import pinocchio as pin

from rr_toolkit.core._validation import FLOAT64
from rr_toolkit.core.compiled import Refusals, strict
from rr_toolkit.model._chain_layout import (
    AXIS,
    FIXED,
    KIND,
    PARENT,
    PRISMATIC,
    REVOLUTE,
    THETA,
    TRANSLATION,
    WIDTH,
)

__all__ = [
    "AXIS",
    "FIXED",
    "KIND",
    "PARENT",
    "PRISMATIC",
    "REVOLUTE",
    "THETA",
    "TRANSLATION",
    "WIDTH",
    "CHAIN_TOLERANCE",
    "CHECK_CONFIGURATIONS",
    "SUPPORTED_JOINTS",
    "ChainSlot",
    "FastKinematics",
    "SerialChain",
    "chain_kernels",
    "pinocchio_configuration",
]

#: Largest difference [m, m/rad, rad] between the compiled path and Pinocchio accepted at build.
CHAIN_TOLERANCE = 1e-12

#: Random configurations at which :meth:`SerialChain.check` compares the two paths.
CHECK_CONFIGURATIONS = 8

#: Pinocchio joint types the chain represents -> ``(kind, fixed axis or None: read the model's)``.
#: (``JointModelRevoluteUnboundedUnaligned`` is not among them: its Python binding does not
#: expose its axis; such a model keeps the Pinocchio path.)
SUPPORTED_JOINTS: dict[str, tuple[str, tuple[float, float, float] | None]] = {
    "JointModelRX": ("revolute", (1.0, 0.0, 0.0)),
    "JointModelRY": ("revolute", (0.0, 1.0, 0.0)),
    "JointModelRZ": ("revolute", (0.0, 0.0, 1.0)),
    "JointModelRUBX": ("revolute", (1.0, 0.0, 0.0)),
    "JointModelRUBY": ("revolute", (0.0, 1.0, 0.0)),
    "JointModelRUBZ": ("revolute", (0.0, 0.0, 1.0)),
    "JointModelRevoluteUnaligned": ("revolute", None),
    "JointModelPX": ("prismatic", (1.0, 0.0, 0.0)),
    "JointModelPY": ("prismatic", (0.0, 1.0, 0.0)),
    "JointModelPZ": ("prismatic", (0.0, 0.0, 1.0)),
    "JointModelPrismaticUnaligned": ("prismatic", None),
}


#: The strict kernels of :class:`FastKinematics` (:func:`~rr_toolkit.core.compiled.strict`),
#: made on first use.
_STRICT: dict[str, Any] = {}


def chain_kernels() -> ModuleType:
    """:mod:`rr_toolkit.model._chain_kernels`, imported on first use (it imports numba)."""
    from rr_toolkit.model import _chain_kernels

    return _chain_kernels


class ChainSlot(Protocol):
    """Where parameter ``c`` lives (the fields of a robot's parameter slots).

    Translation ``axis`` of joint ``index``'s placement, or (``is_frame``) of the frame's;
    ``parent_joint`` is the body whose axes that translation is expressed in.
    """

    @property
    def is_frame(self) -> bool: ...  # noqa: D102

    @property
    def index(self) -> int: ...  # noqa: D102

    @property
    def axis(self) -> int: ...  # noqa: D102

    @property
    def parent_joint(self) -> int: ...  # noqa: D102


def pinocchio_configuration(model: pin.Model, theta: np.ndarray) -> np.ndarray:
    """Pinocchio's q for plain joint angles θ: ``(cos, sin)`` for continuous joints."""
    q = pin.neutral(model)
    for jid in range(1, model.njoints):
        joint = model.joints[jid]
        angle = float(theta[joint.idx_v])
        if joint.nq == 2:
            q[joint.idx_q], q[joint.idx_q + 1] = np.cos(angle), np.sin(angle)
        else:
            q[joint.idx_q] = angle
    return q


class SerialChain:
    """A Pinocchio model's joints and end-effector frame as one array for the compiled kernels.

    Build with :meth:`from_model`; :attr:`reason` is ``""`` when the compiled path represents
    the model (read and checked against Pinocchio), else why it does not (then only
    :attr:`reason` and :attr:`supported` are meaningful).  :attr:`array` is the layout of
    :mod:`rr_toolkit.model._chain_kernels` at the model's own parameter values; an array carrying
    other values comes from :meth:`with_parameters`.
    """

    def __init__(self, array: np.ndarray, n: int, l: int, reason: str = "") -> None:  # noqa: E741
        #: The chain array (rows: joints, frame, parameters; see the kernels' module).
        self.array = array
        #: Number of joint coordinates (θ's length).
        self.n = n
        #: Number of parameters.
        self.l = l  # noqa: E741 - the chapter's name for the parameter count
        #: Why the compiled path is not used (``""``: it is).
        self.reason = reason
        #: Per parameter, ``(row, column)`` of its value in :attr:`array`.
        self.cells: tuple[np.ndarray, np.ndarray] = (np.empty(0, int), np.empty(0, int))

    @property
    def supported(self) -> bool:
        """Whether the compiled path represents the model (:attr:`reason` is empty)."""
        return not self.reason

    @classmethod
    def unsupported(cls, reason: str) -> SerialChain:
        """A chain that represents nothing, saying ``reason``."""
        return cls(np.empty((0, WIDTH)), 0, 0, reason)

    @classmethod
    def from_model(
        cls,
        model: pin.Model,
        frame_id: int,
        slots: Sequence[ChainSlot] = (),
        *,
        check: bool = True,
        seed: int = 0,
    ) -> SerialChain:
        """Read ``model`` (its joints, frame ``frame_id`` and the parameters' ``slots``), check it.

        Never raises for a model it cannot represent: the chain's :attr:`reason` says why.
        """
        nj = model.njoints
        array = np.zeros((nj + 1 + len(slots), WIDTH))
        array[0, [0, 4, 8]] = 1.0
        array[0, PARENT] = nj
        for jid in range(1, nj):
            joint = model.joints[jid]
            name = joint.shortname()
            if name not in SUPPORTED_JOINTS or joint.nv != 1:
                return cls.unsupported(
                    f"joint {model.names[jid]!r} is a {name}: the compiled chain takes only "
                    f"{', '.join(SUPPORTED_JOINTS)}"
                )
            kind, fixed = SUPPORTED_JOINTS[name]
            axis = joint.extract().axis if fixed is None else fixed
            placement = model.jointPlacements[jid]
            array[jid, :AXIS] = placement.rotation.reshape(9)
            array[jid, AXIS:TRANSLATION] = axis
            array[jid, TRANSLATION:PARENT] = placement.translation
            array[jid, PARENT:] = (
                model.parents[jid],
                REVOLUTE if kind == "revolute" else PRISMATIC,
                joint.idx_v,
            )
        frame = model.frames[frame_id]
        array[nj, :AXIS] = frame.placement.rotation.reshape(9)
        array[nj, TRANSLATION:PARENT] = frame.placement.translation
        array[nj, PARENT] = frame.parentJoint
        for c, slot in enumerate(slots):
            array[nj + 1 + c, PARENT:] = (
                slot.parent_joint,
                slot.axis,
                nj if slot.is_frame else slot.index,
            )
        chain = cls(array, int(model.nv), len(slots))
        chain.cells = (
            np.array([nj if s.is_frame else s.index for s in slots], dtype=int),
            np.array([TRANSLATION + s.axis for s in slots], dtype=int),
        )
        if check:
            chain.reason = chain.check(model, frame_id, seed)
        return chain

    @property
    def frame_row(self) -> int:
        """Row of the end-effector frame in :attr:`array` (Pinocchio's ``njoints``)."""
        return int(self.array[0, PARENT])

    def with_parameters(self, params: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The chain array carrying ``params`` [m] (unchecked; written into ``out`` if given)."""
        out = self.array.copy() if out is None else out
        out[self.cells] = params
        return out

    def parameters(self, array: np.ndarray | None = None) -> np.ndarray:
        """The parameter values a [m] that ``array`` (default: :attr:`array`) carries."""
        return (self.array if array is None else array)[self.cells].copy()

    # ------------------------------------------------------------------ the kernels, wrapped
    def position(self, theta: np.ndarray, array: np.ndarray | None = None) -> np.ndarray:
        """x(θ, a) [m] of the frame (unchecked θ; a fresh array)."""
        out = np.empty(3)
        chain_kernels().position(theta, self.array if array is None else array, out)
        return out

    def pose_and_jacobian(
        self, theta: np.ndarray, array: np.ndarray | None = None, rows: int = 6
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x, R, J)``: the frame's position, rotation and (rows, n) Jacobian, one call."""
        x, rotation, jac = np.empty(3), np.empty((3, 3)), np.empty((rows, self.n))
        chain_kernels().pose_jacobian(
            theta, self.array if array is None else array, x, rotation, jac
        )
        return x, rotation, jac

    def jacobian(
        self, theta: np.ndarray, array: np.ndarray | None = None, rows: int = 3
    ) -> np.ndarray:
        """(rows, n) frame Jacobian (``LOCAL_WORLD_ALIGNED``; unchecked θ; a fresh array)."""
        jac = np.empty((rows, self.n))
        chain_kernels().frame_jacobian(theta, self.array if array is None else array, jac)
        return jac

    def regressor(self, theta: np.ndarray, u: np.ndarray, rows: int = 3) -> np.ndarray:
        """Y(θ, u), shape (rows, l): ``J(θ, a) u = Y(θ, u) a`` (unchecked; a fresh array)."""
        out = np.empty((rows, self.l))
        chain_kernels().regressor(theta, u, self.array, out)
        return out

    # ------------------------------------------------------------------ the check at build
    def check(self, model: pin.Model, frame_id: int, seed: int = 0) -> str:
        """``""`` if every kernel equals Pinocchio on ``model``, else the first difference.

        At :data:`CHECK_CONFIGURATIONS` random θ (uniform in ±π, or the joint limits when
        tighter), u and parameter offsets (±0.05 m, written into a copy of ``model`` too):
        position, rotation, the 6-row frame Jacobian and the regressor (from Pinocchio's body
        velocities, ``ω_p × R_p e_j``), each to :data:`CHAIN_TOLERANCE`.
        """
        try:
            kernels = chain_kernels()
        except ImportError as exc:  # pragma: no cover - numba is a dependency
            return f"numba cannot be imported ({exc})"
        rng = np.random.default_rng(seed)
        reference = pin.Model(model)
        data = reference.createData()
        for _ in range(CHECK_CONFIGURATIONS):
            theta = self._random_theta(model, rng)
            u = rng.uniform(-1.0, 1.0, self.n)
            params = self.parameters() + rng.uniform(-0.05, 0.05, self.l)
            array = self.with_parameters(params)
            self._write(reference, frame_id, array)
            x, rotation, jac = np.empty(3), np.empty((3, 3)), np.empty((6, self.n))
            kernels.pose_jacobian(theta, array, x, rotation, jac)
            y = np.empty((6, self.l))
            kernels.regressor(theta, u, array, y)
            q = pinocchio_configuration(reference, theta)
            pin.computeJointJacobians(reference, data, q)
            pin.forwardKinematics(reference, data, q, u)
            placement = pin.updateFramePlacement(reference, data, frame_id)
            expected = {
                "position": (x, placement.translation),
                "rotation": (rotation, placement.rotation),
                "frame Jacobian": (
                    jac,
                    pin.getFrameJacobian(reference, data, frame_id, pin.LOCAL_WORLD_ALIGNED),
                ),
                "regressor": (y, self._regressor_reference(data)),
            }
            for what, (mine, theirs) in expected.items():
                gap = float(np.max(np.abs(mine - theirs), initial=0.0))
                if not gap <= CHAIN_TOLERANCE:
                    return (
                        f"the compiled {what} differs from Pinocchio's by {gap:.3g} "
                        f"(> {CHAIN_TOLERANCE:g}) at theta = {np.round(theta, 6).tolist()}"
                    )
        return ""

    @staticmethod
    def _random_theta(model: pin.Model, rng: np.random.Generator) -> np.ndarray:
        """Uniform angles in ±π (±0.5 m for prismatic joints), within finite joint limits."""
        theta = rng.uniform(-np.pi, np.pi, model.nv)
        for jid in range(1, model.njoints):
            joint = model.joints[jid]
            if joint.nq != 1:
                continue
            low = float(model.lowerPositionLimit[joint.idx_q])
            high = float(model.upperPositionLimit[joint.idx_q])
            span = np.pi if joint.shortname().startswith("JointModelR") else 0.5
            low, high = max(low, -span), min(high, span)
            if low < high:
                theta[joint.idx_v] = rng.uniform(low, high)
        return theta

    def _write(self, model: pin.Model, frame_id: int, array: np.ndarray) -> None:
        """Write the translations of ``array`` into ``model``'s placements (for :meth:`check`)."""
        nj = model.njoints
        for jid in range(1, nj):
            model.jointPlacements[jid].translation = array[jid, TRANSLATION:PARENT]
        frame = model.frames[frame_id]
        placement = frame.placement
        placement.translation = array[nj, TRANSLATION:PARENT]
        frame.placement = placement
        model.frames[frame_id] = frame

    def _regressor_reference(self, data: pin.Data) -> np.ndarray:
        """Pinocchio's Y: column c is ``ω_p × R_p e_j`` from its body velocities (6 rows)."""
        y = np.zeros((6, self.l))
        rows = self.array[self.frame_row + 1 :, PARENT:THETA].astype(int).tolist()
        for c, (body, axis) in enumerate(rows):
            rotation = data.oMi[body].rotation
            omega = rotation @ data.v[body].angular
            y[:3, c] = np.cross(omega, rotation[:, axis])
        return y


class _ChainKernel:
    """A class attribute holding kernel ``name`` of the chain kernels, bound on first access.

    The first access imports :mod:`rr_toolkit.model._chain_kernels` (numba) and puts the
    kernel on the class as a plain static attribute, so every later call is the kernel's own
    dispatch (as :class:`rr_toolkit.core.compiled.LazyKernel` does for the core kernels).
    """

    def __init__(self, name: str) -> None:
        self.name = name
        self.attribute = ""

    def __set_name__(self, owner: type, attribute: str) -> None:
        self.attribute = attribute

    def __get__(self, instance: object, owner: type) -> Callable[..., Any]:
        fn = getattr(chain_kernels(), self.name)
        setattr(owner, self.attribute, staticmethod(fn))
        return cast("Callable[..., Any]", fn)


class FastKinematics:
    """A robot's compiled kinematics with cheap checks: one chain array, the kernels bound.

    Each method answers only for θ (and u) given as float64 NumPy arrays of shape (n,); their
    finiteness is tested inside the compiled call.  It returns ``None`` for anything else (a
    list, another dtype or shape, a non-finite value): the caller then takes its fully checked
    Pinocchio path, which converts the input or raises the error that names it.  So a caller
    that validates with its own checks on ``None`` keeps every check of its Pinocchio path
    for about the cost of one type test.
    """

    def __init__(self, chain: SerialChain, params: np.ndarray) -> None:
        self.chain = chain
        #: The chain array carrying the parameters the answers are for (:meth:`set_parameters`).
        self.array = chain.with_parameters(params)
        self._shape = (chain.n,)
        self._jacobian_shape = (3, chain.n)
        self._pose_shape = (6, chain.n)
        self._regressor_shape = (3, chain.l)
        self._pose_regressor_shape = (6, chain.l)
        self._refusals = Refusals()

    _position = _ChainKernel("position")
    _jacobian = _ChainKernel("frame_jacobian")
    _pose_jacobian = _ChainKernel("pose_jacobian")
    _regressor = _ChainKernel("regressor")

    def set_parameters(self, params: np.ndarray) -> None:
        """Carry ``params`` [m] (unchecked: l finite values, as the caller validated)."""
        self.chain.with_parameters(params, self.array)

    def _fits(self, value: object) -> bool:
        return (
            type(value) is np.ndarray
            and value.dtype is FLOAT64
            and value.shape == self._shape
            and value.flags.carray  # a strided or read-only view would compile the kernel anew
        )

    def position(self, theta: object) -> np.ndarray | None:
        """x(θ, a) [m], a fresh (3,) array, or ``None`` (see the class docstring)."""
        if not self._fits(theta):
            return None
        out = np.empty(3)
        return out if self._position(theta, self.array, out) else None

    def jacobian(self, theta: object) -> np.ndarray | None:
        """(3, n) position Jacobian [m/rad], a fresh array, or ``None``."""
        if not self._fits(theta):
            return None
        out = np.empty(self._jacobian_shape)
        return out if self._jacobian(theta, self.array, out) else None

    def pose(self, theta: object) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """``(x, R, J)``: position, rotation and (6, n) frame Jacobian, fresh, or ``None``."""
        if not self._fits(theta):
            return None
        x, rotation, jac = np.empty(3), np.empty((3, 3)), np.empty(self._pose_shape)
        if self._pose_jacobian(theta, self.array, x, rotation, jac):
            return x, rotation, jac
        return None

    def regressor(self, theta: object, u: object, rows: int = 3) -> np.ndarray | None:
        """Y(θ, u) of ``rows`` (3, or 6 for the pose task) rows, a fresh array, or ``None``.

        The checks are the compiled call's (:func:`~rr_toolkit.core.compiled.strict`: its
        dispatcher takes only float64 C-contiguous writable vectors, the kernel checks their
        lengths and finiteness); anything else is ``None``, after a refused type for a while
        (:class:`~rr_toolkit.core.compiled.Refusals`).
        """
        refusals = self._refusals
        if refusals.waiting and refusals.skip():
            return None
        out = np.empty(self._regressor_shape if rows == 3 else self._pose_regressor_shape)
        n = self._shape[0]
        kernel = _STRICT.get("regressor")
        if kernel is None:
            example = (np.empty(n), np.empty(n), self.array, out, n)
            kernel = _STRICT["regressor"] = strict(chain_kernels().regressor_checked, example)
        try:
            done = kernel(theta, u, self.array, out, n)
        except TypeError:  # not float64 C-contiguous writable vectors
            refusals.refused()
            return None
        return out if done else None
