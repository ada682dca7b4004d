"""Scenarios as configuration: the chapter's set-up as defaults, overridable from CLI and TOML.

A :class:`Scenario` holds everything a closed-loop run needs except the solver.  The built-ins
``regulation``, ``circle`` and ``square`` are Sect. 2.4 of the chapter (SPEC §3): θ(0) =
[0.5, 0, 1.5, 0, 0, 0] rad, u(0) = 0, λ(0) = 0, â(0) = a⁰, Ω = [−2, 2]⁶ rad/s, k = 8, Γ = 0.5 I,
ε = 0.008 s, 20 s.  A TOML file gives the same keys at top level and the trajectory in a
``[trajectory]`` table, e.g.::

    name = "my-circle"
    robot = "jaco2"
    duration_s = 5.0
    k = 4.0
    [trajectory]
    kind = "circle"          # fixed | circle | square | waypoints | csv
    center = [0.3, 0.3, 0.3]
    radius_m = 0.1
    omega_rad_s = 1.0
"""

from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .controller import Controller, ControllerConfig
from .errors import InvalidInputError, UnknownNameError
from .robot import Robot, load_robot
from .simulator import SimulationConfig, SimulationLog, simulate
from .solver import get_solver, solver_class
from .trajectories import (
    Circle,
    FixedPoint,
    Trajectory,
    Waypoints,
    chapter_square,
    waypoints_from_csv,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = [
    "BUILTIN_SCENARIOS",
    "Scenario",
    "load_scenario",
    "run_scenario",
    "scenario_names",
]

#: Trajectory kinds and the keys each one accepts.
_TRAJECTORY_KEYS: dict[str, tuple[str, ...]] = {
    "fixed": ("point",),
    "circle": ("center", "radius_m", "omega_rad_s", "tilt_rad"),
    "square": ("period_s",),
    "waypoints": ("points", "durations_s", "loop"),
    "csv": ("path", "loop"),
}


_CONTROLLER = ControllerConfig()
_SIMULATION = SimulationConfig()


def _shared(config_type: type, source: Any, **extra: Any) -> Any:
    """``config_type`` built from the fields ``source`` has under the same names."""
    names = {f.name for f in dataclasses.fields(config_type)}
    values = {name: getattr(source, name) for name in names if hasattr(source, name)}
    return config_type(**values, **extra)


@dataclass
class Scenario:
    """One closed-loop experiment (defaults: the chapter's, Sect. 2.4.1).

    Attributes:
        name: label used in file names and tables.
        robot: robot name (:func:`rr_toolkit.robot_names`).
        trajectory: ``{"kind": ..., parameters...}``; kinds: fixed (point), circle (center,
            radius_m, omega_rad_s, tilt_rad), square (period_s), waypoints (points,
            durations_s, loop), csv (path, loop).
        theta0_rad: initial joint angles; ``None`` = the robot's default.
        a_hat0: â(0): a parameter-set name (``nominal``, ``true``, ``firmware``...) or values [m].
        plant_params: the plant's true parameters: a set name or values [m].
        perturb_sigma_m, perturb_seed: if sigma > 0, the plant's parameters are drawn around the
            URDF values (:meth:`Robot.perturbed`), overriding ``plant_params``.
        k, rho, gamma, adapt, speed_limit_rad_s, alpha, fallback, dt_s: controller settings
            (:class:`~rr_toolkit.controller.ControllerConfig`).
        epsilon_s: the RNN's ε (used by continuous solvers only).
        duration_s, noise_std_m, seed: simulation settings.
    """

    name: str = "custom"
    robot: str = "jaco2"
    trajectory: dict[str, Any] = field(
        default_factory=lambda: {"kind": "fixed", "point": [0.3, 0.4, 0.4]}
    )
    theta0_rad: list[float] | None = None
    a_hat0: str | list[float] = "nominal"
    plant_params: str | list[float] = "true"
    perturb_sigma_m: float = 0.0
    perturb_seed: int = 0
    # Controller and simulation settings: their defaults are ControllerConfig's and
    # SimulationConfig's own, read from there so the two cannot drift apart.
    k: float = _CONTROLLER.k
    rho: float = _CONTROLLER.rho
    gamma: float | list[float] = _CONTROLLER.gamma
    adapt: bool = _CONTROLLER.adapt
    speed_limit_rad_s: float | None = _CONTROLLER.speed_limit_rad_s
    alpha: float | None = _CONTROLLER.alpha
    fallback: str = _CONTROLLER.fallback
    dt_s: float = _CONTROLLER.dt_s
    epsilon_s: float = 0.008
    duration_s: float = _SIMULATION.duration_s
    noise_std_m: float = _SIMULATION.noise_std_m
    seed: int = _SIMULATION.seed

    # ----------------------------------------------------------------------------- building
    def with_overrides(self, **values: Any) -> Scenario:
        """A copy with fields replaced (``None`` values are ignored); unknown keys rejected."""
        names = {f.name for f in dataclasses.fields(self)}
        for key in values:
            if key not in names:
                raise UnknownNameError("scenario key", key, names)
        return dataclasses.replace(self, **{k: v for k, v in values.items() if v is not None})

    def build_robot(self) -> Robot:
        """The plant robot (true parameters as configured)."""
        robot = load_robot(self.robot)
        if self.perturb_sigma_m > 0:
            return robot.perturbed(self.perturb_sigma_m, self.perturb_seed)
        if self.plant_params != "true":
            values = self._params(robot, self.plant_params, "plant_params")
            return robot.with_true_parameters(values)
        return robot

    @staticmethod
    def _params(robot: Robot, spec: str | list[float], key: str) -> np.ndarray:
        if isinstance(spec, str):
            return robot.parameter_set(spec)
        return robot.check_parameters(np.asarray(spec, dtype=float))

    def build_trajectory(self) -> Trajectory:
        """The desired path from the ``trajectory`` table."""
        spec = dict(self.trajectory)
        kind = spec.pop("kind", None)
        if kind not in _TRAJECTORY_KEYS:
            raise UnknownNameError("trajectory kind", str(kind), _TRAJECTORY_KEYS)
        for key in spec:
            if key not in _TRAJECTORY_KEYS[kind]:
                raise UnknownNameError(
                    f"key of trajectory kind {kind!r}", key, _TRAJECTORY_KEYS[kind]
                )
        try:
            if kind == "fixed":
                return FixedPoint(np.asarray(spec.pop("point"), dtype=float))
            if kind == "circle":
                return Circle(
                    np.asarray(spec.pop("center"), dtype=float),
                    float(spec.pop("radius_m")),
                    float(spec.pop("omega_rad_s")),
                    float(spec.pop("tilt_rad", math.pi / 4)),
                )
            if kind == "square":
                return chapter_square(float(spec.pop("period_s", 12.56)))
            if kind == "waypoints":
                return Waypoints(
                    np.asarray(spec.pop("points"), dtype=float),
                    np.asarray(spec.pop("durations_s"), dtype=float),
                    bool(spec.pop("loop", True)),
                )
            return waypoints_from_csv(spec.pop("path"), bool(spec.pop("loop", False)))
        except KeyError as exc:
            raise InvalidInputError(
                f"scenario {self.name!r}: trajectory kind {kind!r} needs the key {exc.args[0]!r}"
            ) from None
        except (TypeError, ValueError) as exc:
            if isinstance(exc, InvalidInputError):
                raise
            raise InvalidInputError(f"scenario {self.name!r}: bad trajectory value: {exc}") from exc

    def controller_config(self) -> ControllerConfig:
        """The controller settings of this scenario."""
        return _shared(ControllerConfig, self)

    def simulation_config(self, record_accuracy: bool = False) -> SimulationConfig:
        """The simulation settings of this scenario."""
        return _shared(SimulationConfig, self, record_accuracy=record_accuracy)

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form (JSON/TOML-ready)."""
        return dataclasses.asdict(self)


def _chapter(name: str, trajectory: dict[str, Any]) -> Scenario:
    return Scenario(name=name, trajectory=trajectory)


BUILTIN_SCENARIOS: dict[str, Scenario] = {
    "regulation": _chapter("regulation", {"kind": "fixed", "point": [0.3, 0.4, 0.4]}),
    "circle": _chapter(
        "circle",
        {
            "kind": "circle",
            "center": [0.3, 0.3, 0.3],
            "radius_m": 0.1732,
            "omega_rad_s": 0.5,
            "tilt_rad": math.pi / 4,
        },
    ),
    "square": _chapter("square", {"kind": "square", "period_s": 12.56}),
}


def scenario_names() -> list[str]:
    """Names of the built-in scenarios."""
    return list(BUILTIN_SCENARIOS)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name, or a scenario from a TOML file (validated)."""
    key = str(name_or_path)
    if key in BUILTIN_SCENARIOS:
        return dataclasses.replace(BUILTIN_SCENARIOS[key])
    path = Path(key)
    if not path.suffix and not path.exists():
        raise UnknownNameError("scenario", key, BUILTIN_SCENARIOS, hint="or give a .toml file")
    if not path.is_file():
        raise InvalidInputError(f"scenario file not found: {path}")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InvalidInputError(f"scenario file {path} is not valid TOML: {exc}") from exc
    base = data.pop("base", None)
    scenario = load_scenario(base) if base else Scenario(name=path.stem)
    if "trajectory" in data and not isinstance(data["trajectory"], dict):
        raise InvalidInputError(f"{path}: 'trajectory' must be a table ([trajectory])")
    data.setdefault("name", path.stem)
    scenario = scenario.with_overrides(**data)
    scenario.build_trajectory()  # validate now, not deep inside a run
    return scenario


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
) -> tuple[SimulationLog, dict[str, Any]]:
    """Run one scenario with one solver; returns the log and its summary."""
    robot = scenario.build_robot()
    trajectory = scenario.build_trajectory()
    qp_solver = make_solver(scenario, solver, settings)
    a0 = Scenario._params(robot, scenario.a_hat0, "a_hat0")
    controller = Controller(robot, qp_solver, scenario.controller_config(), a0)
    theta0 = robot.default_theta if scenario.theta0_rad is None else scenario.theta0_rad
    log = simulate(
        controller,
        trajectory,
        np.asarray(theta0, dtype=float),
        scenario.simulation_config(record_accuracy),
    )
    log.meta.update(
        scenario=scenario.name,
        solver=solver,
        solver_settings=qp_solver.settings_label(),
        adapt=scenario.adapt,
    )
    summary = log.summary()
    summary["true_parameters_m"] = robot.true_parameters.tolist()
    return log, summary
