"""The :class:`Scenario`: one closed-loop experiment as configuration (SPEC §3).

A Scenario holds everything a closed-loop run needs except the solver; its defaults are the
chapter's set-up (Sect. 2.4.1).  Every field is one entry of
:data:`rr_toolkit.loop.settings.SETTINGS` (default, unit, range, help and check); the built-in
scenarios and the TOML files are :mod:`rr_toolkit.loop.scenarios`'s, running one is
:mod:`rr_toolkit.loop.scenario_run`'s.  On robots whose true parameters equal the nominal ones
the plant is perturbed by default (σ = 0.01 m, seeded), and URDF angle limits enter Ω through
(2.10c) by default (``alpha = "auto"``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from rr_toolkit.core.errors import InvalidInputError, UnknownNameError
from rr_toolkit.core.limits import MAX_CONTROL_CYCLES
from rr_toolkit.loop.adaptation import check_adaptation
from rr_toolkit.loop.controller_config import ControllerConfig
from rr_toolkit.loop.plant import Plant, make_plant
from rr_toolkit.loop.robot_paths import robot_trajectory
from rr_toolkit.loop.settings import SCENARIO_KEYS, scenario_field
from rr_toolkit.loop.simulator import (
    THETA_LIMIT_RAD,
    SimulationConfig,
    cycle_count,
    parameter_limit_m,
)
from rr_toolkit.loop.trajectories import (
    OrientationPath,
    PoseTrajectory,
    Trajectory,
    build_trajectory,
)
from rr_toolkit.model.registry import load_robot_spec, robot_label
from rr_toolkit.model.robot import Robot

__all__ = [
    "DEFAULT_ALPHA_PER_S",
    "DEFAULT_FALLBACK_DAMPING_SIGMA",
    "DEFAULT_PERTURB_SIGMA_M",
    "Scenario",
]

#: σ [m] of the seeded perturbation of the plant's joint placements on robots whose true
#: parameters equal their nominal ones (every robot but jaco2, whose chapter set differs from
#: a⁰ already): without it such a robot would have no kinematic uncertainty at all.
DEFAULT_PERTURB_SIGMA_M = 0.01

#: Angle-limit gain α [1/s] of (2.10c) used by default on robots whose URDF has position
#: limits: a joint approaches its limit no faster than α (θ_max − θ), time constant 0.1 s.
DEFAULT_ALPHA_PER_S = 10.0

#: ε [m/rad] of the damped least-squares fallback
#: (:func:`rr_toolkit.loop.fallbacks.fallback_damping`) on robots that carry none: above the
#: smallest singular values of Ĵ met on the fallback cycles of a UR5 started straight (1.6e-2 to
#: 1.3e-1 m/rad), where the undamped fallback flipped the wrist ±2 rad/s; damped (λ_max = 0.05
#: m/rad) the mean |Δu| there is 0.004 rad/s per cycle.
DEFAULT_FALLBACK_DAMPING_SIGMA = 0.2


def _shared(config_type: type, source: Any, **extra: Any) -> Any:
    """``config_type`` built from the fields ``source`` has under the same names."""
    names = {f.name for f in dataclasses.fields(config_type)} - set(extra)
    values = {name: getattr(source, name) for name in names if hasattr(source, name)}
    return config_type(**values, **extra)


@dataclass
class Scenario:
    """One closed-loop experiment (defaults: the chapter's, Sect. 2.4.1).

    Attributes:
        name: label used in file names and tables.
        robot: robot name (:func:`rr_toolkit.robot_names`) or a table ``{urdf, frame,
            lock_joints}`` (:func:`rr_toolkit.model.registry.load_robot_spec`; in a TOML file the
            path is relative to the file).
        task: ``position`` (m = 3, the chapter's) or ``pose`` (m = 6: position and orientation,
            SPEC §5); ``k_o`` is the orientation gain [1/s], ``orientation_rpy_rad`` the desired
            orientation at t = 0 (``None``: the orientation at θ(0)), ``angular_velocity_rad_s``
            a constant world angular velocity of the desired orientation (default: fixed).
        trajectory: ``{"kind": ..., key: value...}``: a kind registered in
            :mod:`rr_toolkit.loop.trajectories` with its keys (``rr-toolkit trajectories`` lists
            them).
        theta0_rad: initial joint angles; ``None`` = the robot's default.
        a_hat0: â(0): a parameter-set name (``nominal``, ``true``, ``firmware``...) or values [m].
        plant_params: the plant's true parameters: a set name or values [m].
        perturb_sigma_m, perturb_seed: if sigma > 0, the plant's parameters are drawn around the
            URDF values (:meth:`Robot.perturbed`), overriding ``plant_params``.  ``None`` (the
            default): :data:`DEFAULT_PERTURB_SIGMA_M` on robots whose true parameters equal
            their nominal ones when ``plant_params`` is ``"true"``, else 0.
        alpha: angle-limit gain [1/s] of (2.10c), ``"off"`` (speed box only), or ``"auto"``
            (the default: :data:`DEFAULT_ALPHA_PER_S` on robots whose URDF has angle limits).
        k, rho, gamma, adapt, speed_limit_rad_s, alpha, fallback, dt_s: controller settings
            (:class:`~rr_toolkit.loop.controller.ControllerConfig`).
        fallback_damping_sigma: ε [m/rad] of the damped least-squares fallback; ``None`` (the
            default): the robot's own (the JACO2's is 0, undamped), else
            :data:`DEFAULT_FALLBACK_DAMPING_SIGMA`.
        fallback_damping_max: λ_max [m/rad], that fallback's damping at a singularity.
        epsilon_s: the RNN's ε [s] (used by continuous solvers only); default: the RNN
            solver's own default (``solver_class("rnn").defaults["epsilon"]``).
        duration_s, noise_std_m, seed: simulation settings (seed an integer >= 0).

    Every field is declared once, in :data:`rr_toolkit.loop.settings.SETTINGS` (its default,
    unit, range and help; :data:`~rr_toolkit.loop.settings.SCENARIO_KEYS` its check), and
    type-checked when the scenario is built; :meth:`check` adds the checks that need the robot
    (lengths, parameter-set names).
    """

    name: str = scenario_field("name")
    robot: str | dict[str, Any] = scenario_field("robot")
    task: str = scenario_field("task")
    k_o: float = scenario_field("k_o")
    orientation_rpy_rad: list[float] | None = scenario_field("orientation_rpy_rad")
    angular_velocity_rad_s: list[float] | None = scenario_field("angular_velocity_rad_s")
    trajectory: dict[str, Any] = scenario_field("trajectory")
    theta0_rad: list[float] | None = scenario_field("theta0_rad")
    a_hat0: str | list[float] = scenario_field("a_hat0")
    plant_params: str | list[float] = scenario_field("plant_params")
    perturb_sigma_m: float | None = scenario_field("perturb_sigma_m")
    perturb_seed: int = scenario_field("perturb_seed")
    k: float = scenario_field("k")
    rho: float = scenario_field("rho")
    gamma: float | list[float] = scenario_field("gamma")
    adapt: bool = scenario_field("adapt")
    adaptation: str = scenario_field("adaptation")
    adaptation_settings: dict[str, Any] = scenario_field("adaptation_settings")
    speed_limit_rad_s: float | None = scenario_field("speed_limit_rad_s")
    alpha: float | str = scenario_field("alpha")
    fallback: str = scenario_field("fallback")
    fallback_for_baselines: bool = scenario_field("fallback_for_baselines")
    outside_omega: str = scenario_field("outside_omega")
    engine: str = scenario_field("engine")
    fallback_damping_sigma: float | None = scenario_field("fallback_damping_sigma")
    fallback_damping_max: float = scenario_field("fallback_damping_max")
    dt_s: float = scenario_field("dt_s")
    epsilon_s: float = scenario_field("epsilon_s")
    duration_s: float = scenario_field("duration_s")
    noise_std_m: float = scenario_field("noise_std_m")
    seed: int = scenario_field("seed")
    plant: str = scenario_field("plant")
    plant_settings: dict[str, Any] = scenario_field("plant_settings")

    def __post_init__(self) -> None:
        for name, (check, _) in SCENARIO_KEYS.items():
            setattr(self, name, check(getattr(self, name), name))
        self._check_cycles()

    def _check_cycles(self) -> None:
        """At least one control period, at most :data:`~rr_toolkit.core.limits.MAX_CONTROL_CYCLES`.

        ``duration_s / dt_s`` is compared as a float (it may be ``inf``: 1e308 / 1e-308), never
        converted to an integer before it is known to be in range.
        """
        if self.duration_s < self.dt_s:
            raise InvalidInputError(
                f"duration_s = {self.duration_s:g} s is shorter than one control period "
                f"dt_s = {self.dt_s:g} s: the run would have no full cycle (give duration_s >= "
                "dt_s)"
            )
        cycles = self.duration_s / self.dt_s
        if not cycles <= MAX_CONTROL_CYCLES:
            raise InvalidInputError(
                f"duration_s / dt_s = {self.duration_s:g} s / {self.dt_s:g} s = {cycles:.3g} "
                f"control cycles, over the limit of {MAX_CONTROL_CYCLES:.3g} "
                "(rr_toolkit.core.limits.MAX_CONTROL_CYCLES): shorten duration_s or lengthen dt_s"
            )
        cycle_count(self.duration_s, self.dt_s)  # the simulator's own count: now in range

    # ----------------------------------------------------------------------------- building
    def with_overrides(self, **values: Any) -> Scenario:
        """A copy with fields replaced (``None`` values are ignored); unknown keys rejected."""
        for key in values:
            if key not in SCENARIO_KEYS:
                raise UnknownNameError("scenario key", key, SCENARIO_KEYS)
        return dataclasses.replace(self, **{k: v for k, v in values.items() if v is not None})

    @property
    def robot_name(self) -> str:
        """The robot's short name: its registered name, or the URDF file's stem."""
        return robot_label(self.robot)

    def perturbation_sigma_m(self, robot: Robot) -> float:
        """σ [m] of the plant's perturbation for ``robot`` (:attr:`perturb_sigma_m` resolved)."""
        if self.perturb_sigma_m is not None:
            return self.perturb_sigma_m
        no_uncertainty = np.array_equal(robot.true_parameters, robot.nominal_parameters)
        return DEFAULT_PERTURB_SIGMA_M if no_uncertainty and self.plant_params == "true" else 0.0

    def alpha_per_s(self, robot: Robot | None) -> float | None:
        """α [1/s] for ``robot`` (:attr:`alpha` resolved); ``None`` = no angle-limit term.

        ``robot`` is needed only when :attr:`alpha` is ``"auto"``.
        """
        if self.alpha == "auto":
            if robot is None:
                raise InvalidInputError("alpha = 'auto' needs the robot to resolve it")
            return DEFAULT_ALPHA_PER_S if robot.has_position_limits else None
        return None if self.alpha == "off" else float(self.alpha)

    def build_robot(self) -> Robot:
        """The plant robot (true parameters as configured)."""
        robot = load_robot_spec(self.robot)
        sigma = self.perturbation_sigma_m(robot)
        if sigma > 0:
            return robot.perturbed(sigma, self.perturb_seed)
        if self.plant_params != "true":
            return robot.with_true_parameters(
                self.parameter_values(robot, self.plant_params, "plant_params")
            )
        return robot

    @staticmethod
    def parameter_values(
        robot: Robot, spec: str | list[float], name: str = "parameters"
    ) -> np.ndarray:
        """The parameter vector [m] that ``spec`` names for ``robot``.

        Args:
            robot: the robot whose parameters these are.
            spec: a parameter-set name (``"nominal"``, ``"true"``, ``"firmware"``...) or l values.
            name: the scenario key it came from, for the error message (``"a_hat0"``...).

        Raises:
            UnknownNameError: an unknown set name (the robot's sets listed).
            InvalidInputError: values that are not l finite numbers.
        """
        if isinstance(spec, str):
            if spec not in robot.parameter_sets:
                raise UnknownNameError(
                    "parameter set", spec, robot.parameter_sets, hint=f"(given as {name})"
                )
            return robot.parameter_set(spec)
        values = np.asarray(spec, dtype=float)
        if values.shape != (robot.l,):
            raise InvalidInputError(
                f"{name} must have {robot.l} entries for {robot.name} "
                f"({', '.join(robot.parameter_names)}), got {values.size}"
            )
        return robot.check_parameters(values)

    #: Deprecated alias of :meth:`parameter_values` (kept while studies still call it).
    _params = parameter_values

    def initial_estimate(self, robot: Robot) -> np.ndarray:
        """â(0) [m] for ``robot`` (:attr:`a_hat0` resolved)."""
        return self.parameter_values(robot, self.a_hat0, "a_hat0")

    @staticmethod
    def _in_sane_range(robot: Robot, values: np.ndarray, name: str) -> None:
        """Parameters beyond the run's sane range (:func:`parameter_limit_m`) are an error."""
        limit = parameter_limit_m(robot.nominal_parameters)
        drift = float(np.max(np.abs(values - robot.nominal_parameters)))
        if drift > limit:
            raise InvalidInputError(
                f"{name} is {drift:.3g} m from {robot.name}'s nominal parameters, beyond the "
                f"sane range of {limit:.3g} m"
            )

    def initial_theta(self, robot: Robot) -> np.ndarray:
        """θ(0) [rad]: :attr:`theta0_rad`, or the robot's default when it is ``None``."""
        if self.theta0_rad is None:
            return robot.default_theta.copy()
        if len(self.theta0_rad) != robot.n:
            raise InvalidInputError(
                f"theta0_rad must have {robot.n} entries for {robot.name} (n = {robot.n}), "
                f"got {len(self.theta0_rad)}"
            )
        theta = robot.check_theta(self.theta0_rad)
        if np.max(np.abs(theta)) > THETA_LIMIT_RAD:
            raise InvalidInputError(
                f"theta0_rad must lie within +-{THETA_LIMIT_RAD:g} rad (the run's sane range)"
            )
        return theta

    def check(self) -> Robot:
        """Validate what needs the robot (lengths, set names, trajectory); return the plant.

        Raises:
            RRToolkitError: the first problem found, naming the key.
        """
        robot = self.build_robot()
        self.initial_theta(robot)
        self._in_sane_range(robot, self.initial_estimate(robot), "a_hat0")
        self._in_sane_range(robot, robot.true_parameters, "plant_params")
        if isinstance(self.gamma, list) and len(self.gamma) != robot.l:
            raise InvalidInputError(
                f"gamma must be one number or {robot.l} (l of {robot.name}), "
                f"got {len(self.gamma)} values"
            )
        self.build_trajectory(robot)
        self._check_urdf_speed_limits(robot)
        check_adaptation(self.adaptation, self.adaptation_settings)  # keys, types, ranges
        if self.task == "pose" and robot.n < 6:
            raise InvalidInputError(
                f"task 'pose' needs n >= 6 joints (m = 6); {robot.name} has n = {robot.n}"
            )
        return robot

    def _check_urdf_speed_limits(self, robot: Robot) -> None:
        """``speed_limit_rad_s = "urdf"`` needs a finite URDF speed limit on every joint.

        A URDF ``velocity="0"`` (or none) means "no limit" to URDF and Pinocchio; taken as the
        box it would leave Ω unbounded on that joint, so it is refused here, not run.
        """
        if self.speed_limit_rad_s is not None:
            return
        unlimited = ~np.isfinite(robot.speed_limits.upper)
        if unlimited.any():
            names = [robot.joint_names[i] for i in np.flatnonzero(unlimited)]
            raise InvalidInputError(
                f"speed_limit_rad_s = 'urdf', but the URDF of {robot.name} gives no speed limit "
                f"(velocity 0 or absent, which URDF reads as unlimited) for joints {names}: give "
                "a number instead (--speed-limit 2.0, speed_limit_rad_s = 2.0) [rad/s]"
            )

    def resolved_trajectory(
        self, robot: Robot | None = None, theta0: np.ndarray | None = None
    ) -> dict[str, Any]:
        """The absolute trajectory table: a ``kind = "robot"`` one resolved for ``robot``.

        ``robot`` defaults to :meth:`build_robot`'s, ``theta0`` to :meth:`initial_theta`'s
        (both needed only for a robot-relative table, :func:`robot_trajectory`).
        """
        if self.trajectory.get("kind") != "robot":
            return dict(self.trajectory)
        robot = self.build_robot() if robot is None else robot
        theta0 = self.initial_theta(robot) if theta0 is None else theta0
        return robot_trajectory(robot, theta0, str(self.trajectory.get("scenario")))

    def build_trajectory(
        self, robot: Robot | None = None, theta0: np.ndarray | None = None
    ) -> Trajectory:
        """The desired path from the ``trajectory`` table (:meth:`resolved_trajectory`)."""
        table = self.resolved_trajectory(robot, theta0)
        return build_trajectory(table, f"scenario {self.name!r}: trajectory")

    def build_plant(self, robot: Robot) -> Plant:
        """The plant of this scenario for ``robot`` (its TRUE parameters; SPEC §5 "Plants").

        ``kinematic`` is the chapter's θ ← θ + u·dt; ``dynamic`` the arm with mass of
        :class:`rr_toolkit.loop.dynamic_plant.DynamicPlant` with ``plant_settings``, its gravity
        model starting from â(0).
        """
        if self.plant == "kinematic":
            if self.plant_settings:
                raise InvalidInputError(
                    f"scenario {self.name!r}: plant_settings apply to the dynamic plant only"
                )
            return make_plant("kinematic", robot)
        settings = dict(self.plant_settings)
        settings.setdefault("estimate", self.initial_estimate(robot))
        return make_plant(self.plant, robot, **settings)

    def build_task_trajectory(self, robot: Robot, theta0: np.ndarray) -> Trajectory:
        """The trajectory the task follows: the position path, plus for ``pose`` its rotation.

        For ``pose`` the desired orientation starts at :attr:`orientation_rpy_rad` (default: the
        plant's orientation at ``theta0``) and turns at :attr:`angular_velocity_rad_s`.
        """
        path = self.build_trajectory(robot, theta0)
        if self.task == "position":
            return path
        if self.orientation_rpy_rad is None:
            start = robot.rotation(theta0)
        else:
            start = pin.rpy.rpyToMatrix(np.array(self.orientation_rpy_rad))
        omega = np.zeros(3) if self.angular_velocity_rad_s is None else self.angular_velocity_rad_s
        return PoseTrajectory(path, OrientationPath(start, np.asarray(omega, dtype=float)))

    def controller_config(self, robot: Robot | None = None) -> ControllerConfig:
        """The controller settings of this scenario (``alpha``, the damping resolved for ``robot``).

        ``robot`` defaults to :meth:`build_robot`'s (built only when ``alpha`` is ``auto`` or
        ``fallback_damping_sigma`` is ``None``).
        """
        if robot is None and self.alpha == "auto":
            robot = self.build_robot()
        if robot is None and self.fallback_damping_sigma is None:
            robot = self.build_robot()
        return _shared(
            ControllerConfig,
            self,
            alpha=self.alpha_per_s(robot),
            fallback_damping_sigma=self.damping_sigma_m(robot),
        )

    def damping_sigma_m(self, robot: Robot | None) -> float:
        """ε [m/rad] of the damped fallback for ``robot`` (:attr:`fallback_damping_sigma`).

        ``None`` resolves to the robot's own value (the JACO2's is 0: the chapter's undamped
        fallback) or :data:`DEFAULT_FALLBACK_DAMPING_SIGMA`.
        """
        if self.fallback_damping_sigma is not None:
            return self.fallback_damping_sigma
        own = None if robot is None else robot.fallback_damping_sigma
        return DEFAULT_FALLBACK_DAMPING_SIGMA if own is None else own

    def simulation_config(self, record_accuracy: bool = False) -> SimulationConfig:
        """The simulation settings of this scenario."""
        return _shared(SimulationConfig, self, record_accuracy=record_accuracy)

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form (JSON/TOML-ready)."""
        return dataclasses.asdict(self)
