"""Scenarios as configuration: the chapter's set-up as defaults, overridable from CLI and TOML.

A :class:`Scenario` holds everything a closed-loop run needs except the solver.  The built-ins
``regulation``, ``circle`` and ``square`` are Sect. 2.4 of the chapter (SPEC §3): θ(0) =
[0.5, 0, 1.5, 0, 0, 0] rad, u(0) = 0, λ(0) = 0, â(0) = a⁰, Ω = [−2, 2]⁶ rad/s, k = 8, Γ = 0.5 I,
ε = 0.008 s, 20 s.  ``panda-pose`` is the circle scaled to Panda with a fixed tool orientation
(a pose task, m = 6); ``panda-limits`` drives Panda's joint 1 to its angle limit.  The robot is
a name or a URDF table, ``robot = { urdf = "arm.urdf", frame = "tool0" }``; on robots whose
true parameters equal the nominal ones the plant is perturbed by default (σ = 0.01 m, seeded),
and URDF angle limits enter Ω through (2.10c) by default (``alpha = "auto"``).

A TOML file gives the same keys at top level and the trajectory in a ``[trajectory]`` table, e.g.::

    name = "my-circle"
    robot = "jaco2"
    duration_s = 5.0
    k = 4.0
    [trajectory]
    kind = "circle"          # rr_toolkit.loop.trajectories.trajectory_kinds() lists every kind
    center = [0.3, 0.3, 0.3]
    radius_m = 0.1
    omega_rad_s = 1.0

Every key is checked where the Scenario is built, strictly (a bool is a bool, a number is not a
bool, ``seed`` an integer >= 0); lengths against the robot by :meth:`Scenario.check`.  In a file,
``base = "other.toml"`` (or a built-in name) starts from that scenario, a path is read relative
to the file that names it, and a cycle of ``base`` files is an error naming the files.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import sys
from collections.abc import Callable, Collection
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from rr_toolkit.core._validation import (
    check_bool,
    check_int,
    check_number,
    check_numbers,
    check_str,
)
from rr_toolkit.core.errors import InvalidInputError, RRToolkitError, UnknownNameError
from rr_toolkit.core.limits import (
    MAX_BASE_DEPTH,
    MAX_CONTROL_CYCLES,
    MAX_SCENARIO_FILE_BYTES,
    MAX_TOML_DEPTH,
    nesting_depth,
    toml_nesting_bound,
)
from rr_toolkit.loop.adaptation import excitation_summary
from rr_toolkit.loop.controller import (
    FALLBACK_POLICIES,
    OMEGA_POLICIES,
    Controller,
    ControllerConfig,
)
from rr_toolkit.loop.plant import DYNAMIC_PLANT_SETTINGS, PLANTS, Plant, make_plant
from rr_toolkit.loop.simulator import (
    THETA_LIMIT_RAD,
    SimulationConfig,
    SimulationLog,
    cycle_count,
    parameter_limit_m,
    simulate,
)
from rr_toolkit.loop.trajectories import (
    CHAPTER_TRAJECTORIES,
    SQUARE_CORNERS,
    OrientationPath,
    PoseTrajectory,
    Trajectory,
    build_trajectory,
    check_trajectory_table,
    resolve_paths,
)
from rr_toolkit.model.robot import Robot, check_robot_spec, load_robot_spec, robot_label
from rr_toolkit.qp.solver import get_solver, solver_class

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = [
    "BUILTIN_SCENARIOS",
    "CHAPTER_SCENARIOS",
    "CHAPTER_TRAJECTORIES",
    "DEFAULT_ALPHA_PER_S",
    "DEFAULT_FALLBACK_DAMPING_SIGMA",
    "failure_hint",
    "DEFAULT_PERTURB_SIGMA_M",
    "MAX_DT_S",
    "TASKS",
    "SCENARIO_KEYS",
    "Scenario",
    "load_scenario",
    "make_solver",
    "robot_trajectory",
    "run_scenario",
    "scenario_names",
]

_CONTROLLER = ControllerConfig()
_SIMULATION = SimulationConfig()

#: σ [m] of the seeded perturbation of the plant's joint placements on robots whose true
#: parameters equal their nominal ones (every robot but jaco2, whose chapter set differs from
#: a⁰ already): without it such a robot would have no kinematic uncertainty at all.
DEFAULT_PERTURB_SIGMA_M = 0.01

#: Angle-limit gain α [1/s] of (2.10c) used by default on robots whose URDF has position
#: limits: a joint approaches its limit no faster than α (θ_max − θ), time constant 0.1 s.
DEFAULT_ALPHA_PER_S = 10.0

#: ε [m/rad] of the damped least-squares fallback
#: (:func:`rr_toolkit.loop.controller.fallback_damping`) on robots that carry none: above the
#: smallest singular values of Ĵ met on the fallback cycles of a UR5 started straight (1.6e-2 to
#: 1.3e-1 m/rad), where the undamped fallback flipped the wrist ±2 rad/s; damped (λ_max = 0.05
#: m/rad) the mean |Δu| there is 0.004 rad/s per cycle.
DEFAULT_FALLBACK_DAMPING_SIGMA = 0.2

#: The tasks a scenario can name: ``position`` (m = 3) and ``pose`` (m = 6).
TASKS = ("position", "pose")
#: The chapter's three JACO2 scenarios (Sect. 2.4.1-2.4.3), the set the studies run by default.
CHAPTER_SCENARIOS = ("regulation", "circle", "square")


def _shared(config_type: type, source: Any, **extra: Any) -> Any:
    """``config_type`` built from the fields ``source`` has under the same names."""
    names = {f.name for f in dataclasses.fields(config_type)} - set(extra)
    values = {name: getattr(source, name) for name in names if hasattr(source, name)}
    return config_type(**values, **extra)


@functools.cache
def _rnn_epsilon_s() -> float:
    """The RNN solver's default ε [s], read once from its own defaults (no second copy here)."""
    return float(solver_class("rnn").defaults["epsilon"])


@dataclass
class Scenario:
    """One closed-loop experiment (defaults: the chapter's, Sect. 2.4.1).

    Attributes:
        name: label used in file names and tables.
        robot: robot name (:func:`rr_toolkit.robot_names`) or a table ``{urdf, frame,
            lock_joints}`` (:func:`rr_toolkit.model.robot.load_robot_spec`; in a TOML file the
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

    Every field is type-checked when the scenario is built (:data:`SCENARIO_KEYS` says how);
    :meth:`check` adds the checks that need the robot (lengths, parameter-set names).
    """

    name: str = "custom"
    robot: str | dict[str, Any] = "jaco2"
    task: str = "position"
    k_o: float = _CONTROLLER.k_o
    orientation_rpy_rad: list[float] | None = None
    angular_velocity_rad_s: list[float] | None = None
    trajectory: dict[str, Any] = field(
        default_factory=lambda: {"kind": "fixed", "point": [0.3, 0.4, 0.4]}
    )
    theta0_rad: list[float] | None = None
    a_hat0: str | list[float] = "nominal"
    plant_params: str | list[float] = "true"
    perturb_sigma_m: float | None = None
    perturb_seed: int = 0
    # Controller and simulation settings: their defaults are ControllerConfig's and
    # SimulationConfig's own, read from there so the two cannot drift apart.
    k: float = _CONTROLLER.k
    rho: float = _CONTROLLER.rho
    gamma: float | list[float] = _CONTROLLER.gamma
    adapt: bool = _CONTROLLER.adapt
    adaptation: str = _CONTROLLER.adaptation
    adaptation_settings: dict[str, Any] = field(default_factory=dict)
    speed_limit_rad_s: float | None = _CONTROLLER.speed_limit_rad_s
    alpha: float | str = "auto"
    fallback: str = _CONTROLLER.fallback
    fallback_for_baselines: bool = _CONTROLLER.fallback_for_baselines
    outside_omega: str = _CONTROLLER.outside_omega
    fallback_damping_sigma: float | None = None
    fallback_damping_max: float = _CONTROLLER.fallback_damping_max
    dt_s: float = _CONTROLLER.dt_s
    epsilon_s: float = field(default_factory=_rnn_epsilon_s)
    duration_s: float = _SIMULATION.duration_s
    noise_std_m: float = _SIMULATION.noise_std_m
    seed: int = _SIMULATION.seed
    plant: str = "kinematic"
    plant_settings: dict[str, Any] = field(default_factory=dict)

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
        _check_adaptation(self.adaptation, self.adaptation_settings)  # keys, types, ranges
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
        :class:`rr_toolkit.loop.plant.DynamicPlant` with ``plant_settings``, its gravity model
        starting from â(0).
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


def _positive(value: Any, name: str) -> float:
    return check_number(value, name, minimum=0.0, strict=True)


def _non_negative(value: Any, name: str) -> float:
    return check_number(value, name, minimum=0.0)


#: Longest control period a scenario accepts [s] (the chapter's is 1 ms; a period over a second
#: is no velocity control loop, and a continuous solver would integrate for that long a cycle).
MAX_DT_S = 1.0


def _period(value: Any, name: str) -> float:
    period = _positive(value, name)
    if period > MAX_DT_S:
        raise InvalidInputError(f"{name} must be at most {MAX_DT_S:g} s, got {value!r}")
    return period


def _seed(value: Any, name: str) -> int:
    return check_int(value, name, minimum=0)


def _optional(check: Any) -> Any:
    def optional(value: Any, name: str) -> Any:
        return None if value is None else check(value, name)

    return optional


def _numbers(value: Any, name: str) -> list[float]:
    return check_numbers(value, name)


def _parameter_spec(value: Any, name: str) -> str | list[float]:
    if isinstance(value, str):
        return check_str(value, name)
    if isinstance(value, (list, tuple, np.ndarray)):
        return check_numbers(value, name)
    raise InvalidInputError(
        f"{name} must be a parameter-set name (a string) or a list of numbers [m], got {value!r}"
    )


def _gamma(value: Any, name: str) -> float | list[float]:
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_positive(v, f"{name}[{i}]") for i, v in enumerate(list(value))]
    return _positive(value, name)


def _speed_limit(value: Any, name: str) -> float | None:
    if value is None or (isinstance(value, str) and value.lower() == "urdf"):
        return None
    if isinstance(value, str):
        raise InvalidInputError(f"{name} must be a number > 0 [rad/s] or 'urdf', got {value!r}")
    return _positive(value, name)


def _task(value: Any, name: str) -> str:
    if not isinstance(value, str) or value not in TASKS:
        raise UnknownNameError(name, str(value), TASKS)
    return value


def _vector3(value: Any, name: str) -> list[float]:
    return check_numbers(value, name, 3)


def _alpha(value: Any, name: str) -> float | str:
    if value is None:
        return "off"
    if isinstance(value, str):
        if value.lower() in ("auto", "off"):
            return value.lower()
        raise InvalidInputError(
            f"{name} must be a number > 0 [1/s], 'off' or 'auto', got {value!r}"
        )
    return _positive(value, name)


def _one_of(choices: Callable[[], Any]) -> Callable[[Any, str], str]:
    """A key check: a string among ``choices()`` (read when checked: registries can grow)."""

    def check(value: Any, name: str) -> str:
        valid = choices()
        if not isinstance(value, str) or value not in valid:
            raise UnknownNameError(name, str(value), valid)
        return value

    return check


def _choice_key(
    meaning: str, choices: Collection[str], note: str = ""
) -> tuple[Callable[[Any, str], str], str]:
    """A :data:`SCENARIO_KEYS` entry naming one of the fixed ``choices``.

    Its check is :func:`_one_of` and its meaning ``"MEANING: a, b, c NOTE"`` lists them.
    """
    return _one_of(lambda: choices), f"{meaning}: {', '.join(choices)}{note}"


def _adaptation_names() -> list[str]:
    from rr_toolkit.loop.adaptation import adaptation_names

    return adaptation_names()


def _check_adaptation(name: str, settings: dict[str, Any]) -> None:
    """The law's settings, checked by :func:`~rr_toolkit.loop.adaptation.check_adaptation`."""
    from rr_toolkit.loop.adaptation import check_adaptation as check

    check(name, settings)


def _settings_table(value: Any, name: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise InvalidInputError(f"{name} must be a table of settings, got {value!r}")
    return dict(value)


def _plant_settings(value: Any, name: str) -> dict[str, Any]:
    table = _settings_table(value, name)
    unknown = sorted(set(table) - set(DYNAMIC_PLANT_SETTINGS))
    if unknown:
        raise UnknownNameError(f"key of {name}", unknown[0], DYNAMIC_PLANT_SETTINGS)
    return table


def _table(value: Any, name: str) -> dict[str, Any]:
    if not isinstance(value, dict) or "kind" not in value:
        raise InvalidInputError(f"{name} must be a table with a 'kind' key, got {value!r}")
    check_trajectory_table(value, name)  # kind, keys and types; files are read by check()
    return dict(value)


#: Every scenario key: ``(check(value, key) -> value, meaning)``; a check raises an error
#: naming the key (load_scenario adds the file).
SCENARIO_KEYS: dict[str, tuple[Any, str]] = {
    "name": (check_str, "label used in file names and tables"),
    "robot": (
        check_robot_spec,
        "robot name (rr-toolkit robots) or a table {urdf, frame, lock_joints}",
    ),
    "task": (_task, "position (m = 3) or pose (m = 6)"),
    "k_o": (_positive, "orientation gain k_o [1/s] of the pose task"),
    "orientation_rpy_rad": (
        _optional(_vector3),
        "desired orientation at t = 0, roll-pitch-yaw [rad] (absent: the orientation at theta0)",
    ),
    "angular_velocity_rad_s": (
        _optional(_vector3),
        "constant world angular velocity of the desired orientation [rad/s] (absent: fixed)",
    ),
    "trajectory": (_table, "the desired path: a table with 'kind' and the kind's keys"),
    "theta0_rad": (_optional(_numbers), "initial joint angles [rad], n values"),
    "a_hat0": (_parameter_spec, "initial estimate: a parameter-set name or l values [m]"),
    "plant_params": (_parameter_spec, "plant parameters: a set name or l values [m]"),
    "perturb_sigma_m": (
        _optional(_non_negative),
        "draw the plant's parameters around the URDF's [m] (absent: 0.01 where true = nominal)",
    ),
    "perturb_seed": (_seed, "seed of that draw (integer >= 0)"),
    "k": (_positive, "position-loop gain k [1/s]"),
    "rho": (_positive, "finite-time exponent rho (1 = (2.6))"),
    "gamma": (_gamma, "adaptation gain: one number > 0 or l of them"),
    "adapt": (check_bool, "run the adaptation law (true/false; false = adaptation 'off')"),
    "adaptation": (
        _one_of(_adaptation_names),
        "the adaptation law: chapter (2.9, default), feasible-only, dead-zone, sigma, "
        "projection, off (rr_toolkit.loop.adaptation)",
    ),
    "adaptation_settings": (_settings_table, "settings of the adaptation law (a table)"),
    "speed_limit_rad_s": (_speed_limit, "speed box +-value [rad/s] or 'urdf'"),
    "alpha": (_alpha, "angle-limit gain [1/s], 'off', or 'auto' (10 where the URDF has limits)"),
    "fallback": _choice_key("fallback policy", FALLBACK_POLICIES),
    "fallback_for_baselines": (
        check_bool,
        "put the JMPI/DLS baselines behind the fallback policy too (default false)",
    ),
    "outside_omega": _choice_key(
        "a usable answer outside Omega", OMEGA_POLICIES, " (default clip)"
    ),
    "fallback_damping_sigma": (
        _optional(_non_negative),
        "epsilon [m/rad]: the least_squares fallback is damped while sigma_min(J_hat) < epsilon "
        "(0 = never; absent: the robot's own, else 0.2)",
    ),
    "fallback_damping_max": (
        _non_negative,
        "lambda_max [m/rad]: the fallback's damping at a singularity, lambda^2 = "
        "lambda_max^2 (1 - (sigma_min/epsilon)^2)",
    ),
    "dt_s": (_period, f"control period [s], at most {MAX_DT_S:g}"),
    "epsilon_s": (_positive, "the RNN's time constant epsilon [s]"),
    "duration_s": (_positive, "simulated time [s], at least dt_s"),
    "noise_std_m": (_non_negative, "measurement noise std on x [m]"),
    "seed": (_seed, "seed of the measurement noise (integer >= 0)"),
    "plant": _choice_key("the plant", PLANTS, " (default kinematic, the chapter's)"),
    "plant_settings": (
        _plant_settings,
        "settings of the dynamic plant (rr_toolkit.loop.plant.DynamicPlant), e.g. delay_periods",
    ),
}


def _chapter(name: str, trajectory: dict[str, Any]) -> Scenario:
    return Scenario(name=name, trajectory=trajectory)


def _circle(center: list[float], radius_m: float, tilt_rad: float) -> dict[str, Any]:
    """A ``circle`` trajectory table at the chapter's 0.5 rad/s."""
    return {
        "kind": "circle",
        "center": center,
        "radius_m": radius_m,
        "omega_rad_s": 0.5,
        "tilt_rad": tilt_rad,
    }


#: Sizes of the derived (robot-relative) paths, as fractions of the arm's reach L
#: (:func:`rr_toolkit.model.home_pose.reach_m`): the regulation target's distance from x(θ(0)), the
#: circle's radius, and the square's scale (the chapter's corners relative to its first one,
#: times ``SQUARE_SCALE_PER_REACH · L`` per metre).
REGULATION_OFFSET_PER_REACH = 0.1
CIRCLE_RADIUS_PER_REACH = 0.1
SQUARE_SCALE_PER_REACH = 0.4


def robot_trajectory(robot: Robot, theta0: np.ndarray, scenario: str) -> dict[str, Any]:
    """The absolute trajectory table of built-in ``scenario`` on ``robot`` started at ``theta0``.

    The robot's own table if it carries one (:attr:`Robot.scenario_trajectories`: the JACO2's are
    :data:`CHAPTER_TRAJECTORIES`), else derived from x0 = x(θ(0)) (nominal parameters, base
    frame) and the reach L:

    * ``regulation``: the fixed point x0 + 0.1 L (1, 1, 1)/√3;
    * ``circle``: radius r = 0.1 L, 0.5 rad/s, plane turned π/4 about x, centred at
      x0 − r e_x so that it starts at x0;
    * ``square``: the chapter's corners moved to start at x0 and scaled by 0.4 L per metre, each
      side in a quarter of the chapter's 12.56 s lap.

    Raises:
        UnknownNameError: ``scenario`` is not regulation, circle or square.
    """
    own = robot.scenario_trajectories.get(scenario)
    if own is not None:
        return copy.deepcopy(dict(own))
    if scenario not in CHAPTER_TRAJECTORIES:
        raise UnknownNameError(
            "robot-relative scenario", scenario, CHAPTER_TRAJECTORIES, hint="(trajectory.scenario)"
        )
    from rr_toolkit.model.home_pose import reach_m

    x0 = robot.position(theta0, robot.nominal_parameters)
    length = reach_m(robot)
    if scenario == "regulation":
        offset = REGULATION_OFFSET_PER_REACH * length * np.ones(3) / math.sqrt(3.0)
        return {"kind": "fixed", "point": (x0 + offset).tolist()}
    if scenario == "circle":
        radius = CIRCLE_RADIUS_PER_REACH * length
        return _circle((x0 - [radius, 0.0, 0.0]).tolist(), radius, math.pi / 4)
    corners = np.array(SQUARE_CORNERS)
    points = x0 + SQUARE_SCALE_PER_REACH * length * (corners - corners[0])
    quarter = CHAPTER_TRAJECTORIES["square"]["period_s"] / 4
    return {
        "kind": "waypoints",
        "points": points.tolist(),
        "durations_s": [quarter] * 4,
        "loop": True,
    }


BUILTIN_SCENARIOS: dict[str, Scenario] = {
    # Relative to the robot (robot_trajectory): the JACO2's own tables are the chapter's
    # Sect. 2.4 numbers (CHAPTER_TRAJECTORIES), every other arm's are derived from x(θ(0)).
    "regulation": _chapter("regulation", {"kind": "robot", "scenario": "regulation"}),
    "circle": _chapter("circle", {"kind": "robot", "scenario": "circle"}),
    "square": _chapter("square", {"kind": "robot", "scenario": "square"}),
    # Sect. 2.4.3's circle scaled to Panda's workspace (radius 0.15 m about a point 0.45 m above
    # the table in front of the arm), tool orientation held at the one of theta(0): m = 6.
    # theta(0) puts the hand on the circle's start [0.55, 0, 0.45] m with the orientation of
    # Panda's default pose (found by a pose regulation from it, to 1e-11 m and 1e-11 rad).
    "panda-pose": Scenario(
        name="panda-pose",
        robot="panda",
        task="pose",
        theta0_rad=[0.466, -0.046, -0.455, -1.803, -0.021, 1.761, 0.8],
        trajectory=_circle([0.4, 0.0, 0.45], 0.15, math.pi / 4),
    ),
    # A horizontal circle about Panda's base axis: joint 1 turns with it until it reaches its
    # limit (2.8973 rad, at t ~ 12 s), where (2.10c) holds it (and joints 2 and 6) inside.
    "panda-limits": Scenario(
        name="panda-limits",
        robot="panda",
        trajectory=_circle([0.0, 0.0, 0.5], 0.3, 0.0),
        duration_s=16.0,
    ),
}


def scenario_names() -> list[str]:
    """Names of the built-in scenarios."""
    return list(BUILTIN_SCENARIOS)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name, or a scenario from a TOML file (every key validated).

    Errors name the file and the key; ``base`` chains are followed relative to each file, and
    a cycle among them is an error.
    """
    return _load(str(name_or_path), ())


def _load(key: str, chain: tuple[Path, ...]) -> Scenario:
    if key in BUILTIN_SCENARIOS:
        return dataclasses.replace(BUILTIN_SCENARIOS[key])
    path = Path(key)
    if not path.suffix and not path.exists():
        raise UnknownNameError("scenario", key, BUILTIN_SCENARIOS, hint="or give a .toml file")
    if not path.is_file():
        raise InvalidInputError(f"scenario file not found: {path}")
    resolved = path.resolve()
    if resolved in chain:
        cycle = " -> ".join(str(p) for p in (*chain, resolved))
        raise InvalidInputError(f"scenario files form a cycle through 'base': {cycle}")
    if len(chain) >= MAX_BASE_DEPTH:
        raise _BaseChainTooLong(
            f"scenario file {chain[0]} starts a chain of more than {MAX_BASE_DEPTH} 'base' files "
            f"(reached {path}): the limit is rr_toolkit.core.limits.MAX_BASE_DEPTH"
        )
    data = _read_toml(path)
    try:
        base = data.pop("base", None)
        if base is not None and not isinstance(base, str):
            raise InvalidInputError(f"base must be a scenario name or a file, got {base!r}")
        if base is not None and base not in BUILTIN_SCENARIOS:
            base = str(_relative_to(path, base))
        if isinstance(data.get("trajectory"), dict):
            data["trajectory"] = resolve_paths(data["trajectory"], path.parent)
        if isinstance(data.get("robot"), dict) and isinstance(data["robot"].get("urdf"), str):
            urdf = _relative_to(path, data["robot"]["urdf"])
            data["robot"] = {**data["robot"], "urdf": str(urdf)}
        data.setdefault("name", path.stem)
    except RRToolkitError as exc:
        raise _in_file(exc, path) from None
    try:
        scenario = _load(base, (*chain, resolved)) if base else Scenario(name=path.stem)
        scenario = scenario.with_overrides(**data)
        scenario.check()  # lengths against the robot and the trajectory: now, not in a run
    except RRToolkitError as exc:
        raise _in_file(exc, path) from None
    return scenario


def _read_toml(path: Path) -> dict[str, Any]:
    """A scenario file's table, its size and nesting checked against :mod:`~rr_toolkit.core.limits`.

    The size is checked before the file is read, the nesting before it is parsed
    (:func:`~rr_toolkit.core.limits.toml_nesting_bound`: the parser recurses on brackets and is
    quadratic in a dotted key's length) and again, exactly and iteratively, after.
    """
    size = path.stat().st_size
    if size > MAX_SCENARIO_FILE_BYTES:
        raise InvalidInputError(
            f"scenario file {path} has {size} bytes, over the limit of "
            f"{MAX_SCENARIO_FILE_BYTES} (rr_toolkit.core.limits.MAX_SCENARIO_FILE_BYTES)"
        )
    deep = (
        f"scenario file {path} nests tables or arrays deeper than {MAX_TOML_DEPTH} levels "
        "(rr_toolkit.core.limits.MAX_TOML_DEPTH)"
    )
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise InvalidInputError(f"scenario file {path} is not valid TOML: {exc}") from None
    if toml_nesting_bound(text, MAX_TOML_DEPTH) > MAX_TOML_DEPTH:
        raise InvalidInputError(deep)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InvalidInputError(f"scenario file {path} is not valid TOML: {exc}") from None
    except RecursionError:  # the parser recurses on nested inline arrays and tables
        raise InvalidInputError(deep) from None
    if nesting_depth(data, MAX_TOML_DEPTH + 1) > MAX_TOML_DEPTH:
        raise InvalidInputError(deep)
    return data


def _relative_to(path: Path, name: str) -> Path:
    """``name`` read relative to the folder of the file ``path`` (absolute paths kept)."""
    other = Path(name)
    return other if other.is_absolute() else path.parent / other


class _BaseChainTooLong(InvalidInputError):
    """A ``base`` chain over the limit: its message names the first and last file already."""


def _in_file(exc: RRToolkitError, path: Path) -> RRToolkitError:
    """The same error with the file name in front of its message.

    (Not a too long ``base`` chain's: every file of it would be prefixed in turn.)
    """
    if isinstance(exc, _BaseChainTooLong):
        return exc
    located: RRToolkitError
    if isinstance(exc, UnknownNameError):
        located = UnknownNameError(exc.kind, exc.name, exc.choices)
    else:
        located = type(exc)()
    located.args = (f"{path}: {exc}",)
    return located


def make_solver(scenario: Scenario, solver: str, settings: dict[str, Any] | None = None) -> Any:
    """The solver for a run: continuous solvers get ε and one control period as horizon."""
    settings = dict(settings or {})
    if solver_class(solver).continuous:
        settings.setdefault("epsilon", scenario.epsilon_s)
        settings.setdefault("horizon_s", scenario.dt_s)
    return get_solver(solver, **settings)


def run_scenario(
    scenario: Scenario,
    solver: str,
    settings: dict[str, Any] | None = None,
    record_accuracy: bool = False,
    progress: Callable[[int], None] | None = None,
) -> tuple[SimulationLog, dict[str, Any]]:
    """Run one scenario with one solver; returns the log and its summary.

    ``progress`` is called now and then with the cycles done (see :func:`simulate`).
    """
    robot = scenario.check()
    theta0 = scenario.initial_theta(robot)
    trajectory = scenario.build_task_trajectory(robot, theta0)
    qp_solver = make_solver(scenario, solver, settings)
    config = scenario.controller_config(robot)
    controller = Controller(robot, qp_solver, config, scenario.initial_estimate(robot))
    log = simulate(
        controller,
        trajectory,
        theta0,
        scenario.simulation_config(record_accuracy),
        progress,
        plant=scenario.build_plant(robot),
    )
    log.meta.update(
        scenario=scenario.name,
        frame=robot.frame,
        theta0_rad=np.asarray(theta0).tolist(),
        theta0_source="given" if scenario.theta0_rad is not None else robot.default_theta_source,
        trajectory=scenario.resolved_trajectory(robot, theta0),
        solver=solver,
        solver_settings=qp_solver.settings_label(),
        adapt=scenario.adapt,
        adaptation=controller.config.adaptation_law,
        robot=robot.name,
        task=scenario.task,
        perturb_sigma_m=scenario.perturbation_sigma_m(load_robot_spec(scenario.robot)),
        perturb_seed=scenario.perturb_seed,
        alpha_per_s=config.alpha,
    )
    log.meta.update(
        fallback_damping_sigma=config.fallback_damping_sigma,
        fallback_damping_max=config.fallback_damping_max,
        damped_fallback_count=controller.damped_fallback_count,
    )
    summary = log.summary()
    summary["true_parameters_m"] = robot.true_parameters.tolist()
    summary["excitation"] = excitation_summary(log, robot)
    if log.cycles and summary.get("fallback_count", 0) >= log.cycles:
        last = log.cycles - 1
        summary["failure_hint"] = failure_hint(
            robot, theta0, (log.theta[last], log.a_hat[last]), trajectory(0.0)[0][:3]
        )
    return log, summary


def failure_hint(
    robot: Robot,
    theta0: np.ndarray,
    end: tuple[np.ndarray, np.ndarray],
    x_d0: np.ndarray,
) -> str:
    """Why every cycle may have fallen back, and what to try (one sentence, for the CLI).

    Looks at θ(0) (the smallest singular value of the nominal position Jacobian, against 1 %
    of the reach per radian), at the last ``(θ, â)`` (the same for Ĵ = J(θ, â)), and at x_d(0)
    (its distance from the first joint against the reach).
    """
    from rr_toolkit.model.home_pose import reach_m

    length = reach_m(robot)

    def sigma_min(theta: np.ndarray, params: np.ndarray) -> float:
        return float(np.linalg.svd(robot.jacobian(theta, params), compute_uv=False)[-1])

    start, last = sigma_min(theta0, robot.nominal_parameters), sigma_min(*end)
    first_joint = robot.true_model.joint_positions(theta0)[1]
    distance = float(np.linalg.norm(np.asarray(x_d0) - first_joint))
    causes = []
    if start < 0.01 * length:
        causes.append(f"theta(0) is (near) singular: sigma_min(J) = {start:.2g} m/rad")
    elif last < 0.01 * length:
        causes.append(
            f"J_hat = J(theta, a_hat) ended (near) singular, sigma_min = {last:.2g} m/rad, the "
            "estimate adapted while no cycle was solved (--adaptation feasible-only holds it)"
        )
    if distance > length:
        causes.append(
            f"the target is {distance:.3g} m from the first joint, beyond the reach {length:.3g} m"
        )
    cause = "; ".join(causes) or "the target asks for more than Omega allows from theta(0)"
    return (
        f" (likely cause: {cause}; try another --theta0 or none for the robot's home pose, "
        "--solver dls, --fallback task_scaling, a nearer target or a smaller --k)"
    )
