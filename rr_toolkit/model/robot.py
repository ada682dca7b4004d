"""A serial arm with uncertain joint placements: :class:`Robot`.

A :class:`Robot` is read from a URDF (:func:`~rr_toolkit.model.urdf.read_urdf`), by a
registered :class:`~rr_toolkit.model.definition.RobotDefinition`
(:mod:`rr_toolkit.model.registry`) or by path.  It owns a *true*
:class:`~rr_toolkit.model.kinematics.KinematicModel` (the plant), a scratch model for queries
with arbitrary ``params``, and hands out separate *estimated* models to controllers
(:meth:`Robot.model`), so updating an estimate never touches the plant;
:meth:`Robot.dynamics_model` is the same with rigid-body dynamics
(:class:`~rr_toolkit.model.dynamics.DynamicModel`).  It also holds the parameter sets, the
joint-angle and speed limits, the home pose (:mod:`rr_toolkit.model.home_pose`) and the
kinematic regressor of (2.3) (:mod:`rr_toolkit.model.regressor`): ``J(θ, a) u == Y(θ, u) a``.

For the pose task (m = 6) :meth:`Robot.frame_jacobian` gives ``[J_v; J_ω]`` in world-aligned
axes and :meth:`Robot.pose_regressor` the 6-row ``[Y_v; Y_ω]``, whose angular rows are zero:
a frame's angular velocity depends on the joint axes only, never on placement translations.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from rr_toolkit.core._validation import as_vector
from rr_toolkit.core.errors import InvalidInputError, RRToolkitError, UnknownNameError
from rr_toolkit.core.limits import MAX_JOINTS
from rr_toolkit.model.chain import FastKinematics, SerialChain
from rr_toolkit.model.definition import Limits, ParameterSpec, RobotDefinition
from rr_toolkit.model.dynamics import DynamicModel
from rr_toolkit.model.home_pose import home_pose
from rr_toolkit.model.kinematics import KinematicModel, _AngleMap, _resolve_slots
from rr_toolkit.model.regressor import AUGMENTED_REGRESSOR_MAX_NV, _BodyRegressor, _make_regressor
from rr_toolkit.model.urdf import read_urdf

__all__ = ["Robot"]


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
        #: The compiled kinematics of the true parameters (:mod:`rr_toolkit.model.chain`), built
        #: and checked against Pinocchio on first use; ``None``: Pinocchio answers.
        self._fast: FastKinematics | None = None
        self._fast_built = False
        self._chain: SerialChain | None = None

    @property
    def chain(self) -> SerialChain:
        """The robot's compiled kinematic chain, built and checked against Pinocchio on first use.

        Its :attr:`~rr_toolkit.model.chain.SerialChain.reason` says why the compiled path is not
        used (``""`` when it is): :attr:`kinematics_path`.
        """
        if self._chain is None:
            self._chain = SerialChain.from_model(self._model, self._frame_id, self._slots)
        return self._chain

    @property
    def kinematics_path(self) -> str:
        """``compiled`` (the checked chain answers), or ``pinocchio: <why>``."""
        reason = self.chain.reason
        return "compiled" if not reason else f"pinocchio: {reason}"

    def _compiled(self) -> FastKinematics | None:
        """The compiled kinematics of the true parameters, or None (built on first use)."""
        if not self._fast_built:
            chain = self.chain
            self._fast = FastKinematics(chain, self.true_parameters) if chain.supported else None
            self._fast_built = True
        return self._fast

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
        model = read_urdf(urdf, definition.locked_joints)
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
        model = read_urdf(path, locked_joints)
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
        robot._chain = self._chain  # the same model and parameter slots: its check holds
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

    # The default (true) parameters are answered by the compiled chain when it represents the
    # robot (:mod:`rr_toolkit.model.chain`, equal to Pinocchio to 1e-12) and θ, u are float64
    # (n,) arrays, their finiteness tested inside the compiled call; anything else (other
    # parameters, a list, a wrong shape, a non-finite value) takes the checked Pinocchio path,
    # which converts the input or raises the error naming it.
    def position(self, theta: object, params: np.ndarray | None = None) -> np.ndarray:
        """End-effector position x = f(θ, a) [m] in the base frame (default a: true values)."""
        fast = self._fast if self._fast_built else self._compiled()
        if fast is not None and params is None:
            x = fast.position(theta)
            if x is not None:
                return x
        return self._with(params).position(self.check_theta(theta))

    def jacobian(self, theta: object, params: np.ndarray | None = None) -> np.ndarray:
        """(3, n) position Jacobian J(θ, a) [m/rad] in the base frame (default a: true)."""
        fast = self._fast if self._fast_built else self._compiled()
        if fast is not None and params is None:
            jac = fast.jacobian(theta)
            if jac is not None:
                return jac
        return self._with(params).jacobian(self.check_theta(theta)).copy()

    def regressor(self, theta: object, u: object) -> np.ndarray:
        """Kinematic regressor Y(θ, u), shape (3, l): ``J(θ, a) u == Y(θ, u) a`` for all a (2.3)."""
        fast = self._fast if self._fast_built else self._compiled()
        if fast is not None:
            y = fast.regressor(theta, u)
            if y is not None:
                return y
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
