"""The kinematic regressor Y(θ, u) of (2.3), formed fast from one Pinocchio call.

For fixed joint angles ``θ`` the end-effector position is affine in the placement parameters
``a`` and the Jacobian satisfies (2.3)::

    J(θ, a) u = Y(θ, u) a        for every a,

where column ``c`` of ``Y`` (translation component ``j`` of a placement whose parent body is
``p``) is ``ω_p × (R_p e_j)``: the world angular velocity of body ``p`` under ``θ̇ = u`` crossed
with that body's ``j``-th axis in the world.  Neither ``ω_p`` nor ``R_p`` depends on ``a``.

For the pose task (m = 6) the 6-row ``[Y_v; Y_ω]`` has zero angular rows: a frame's angular
velocity depends on the joint axes only, never on placement translations.

:func:`_make_regressor` picks the one-call augmented :class:`_Regressor` for small models and
the linear-memory :class:`_BodyRegressor` for large ones; :class:`~rr_toolkit.model.robot.Robot`
holds one (its :meth:`~rr_toolkit.model.robot.Robot.regressor` is the public face).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from rr_toolkit.core.compiled import LazyKernel
from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.model.kinematics import _AngleMap, _Slot

#: Nothing public: :class:`~rr_toolkit.model.robot.Robot`'s regressor methods are the interface.
__all__: list[str] = []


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
