"""Every scenario setting declared once: name (= TOML key), kind, unit, default, help, flags.

:data:`SETTINGS` is the one table.  From it come the :class:`~rr_toolkit.loop.scenario.Scenario`
field defaults (:func:`scenario_field`), the checks of its TOML keys and Python values
(:data:`SCENARIO_KEYS`), and the ``rr-toolkit simulate`` flags with their help
(:mod:`rr_toolkit.loop.setting_flags`).
``ControllerConfig`` takes its defaults and checks from it too (:func:`config_field`,
:func:`check_config`); ``SimulationConfig`` keeps its own, which tests/loop/test_settings.py
holds equal to the table's (:attr:`Setting.config`, :attr:`Setting.lower_default`).  How each
kind of value is parsed, from a file or a flag alike: :mod:`rr_toolkit.loop.setting_kinds`.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rr_toolkit.loop.fallbacks import FALLBACK_POLICIES
from rr_toolkit.loop.plant import PLANTS
from rr_toolkit.loop.setting_kinds import (
    ALPHA,
    ANGULAR_VELOCITY,
    BOOL,
    CHECKED_LATER,
    ENGINE,
    ENGINES,
    FALLBACK,
    GAMMA,
    JOINT_ANGLES,
    LAW,
    MAX_DT_S,
    NON_NEGATIVE,
    OMEGA,
    OMEGA_POLICIES,
    OPTIONAL_DAMPING,
    OPTIONAL_POSITIVE,
    OPTIONAL_SIGMA,
    ORIENTATION,
    PARAMETERS,
    PERIOD,
    PLANT,
    PLANT_SETTINGS,
    POSITIVE,
    ROBOT,
    SEED,
    SPEED_LIMIT,
    TABLE,
    TASK,
    TASKS,
    TEXT,
    TRAJECTORY,
    ValueKind,
)
from rr_toolkit.qp.registry import solver_class

__all__ = [
    "BY_NAME",
    "FACTORY",
    "MAX_DT_S",
    "SCENARIO_KEYS",
    "SETTINGS",
    "TASKS",
    "Flag",
    "Setting",
    "ValueKind",
    "check_config",
    "config_field",
    "scenario_field",
]


# --------------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class Flag:
    """How a setting is given on ``rr-toolkit simulate``.

    Attributes:
        name: the flag (``--k``).
        metavar: its value's name in ``--help`` (``None``: argparse's).
        style: ``value`` (one value of the setting's kind), ``off`` (a switch giving ``False``),
            ``on`` (a switch giving ``True``), ``repeat`` (``KEY=VALUE`` each time, into the
            setting's table), ``item`` (one entry ``key`` of the setting's table, an integer)
            or ``robot`` (the robot flags, added and read by the command line's robot arguments).
        help: the flag's help (``None``: the setting's, with its default).
        key: the table entry an ``item`` flag sets.
        choices: argparse lists the kind's choices (and refuses others itself).
    """

    name: str
    metavar: str | None = None
    style: str = "value"
    help: str | None = None
    key: str = ""
    choices: bool = False


#: Marks a setting without a default in the table: :attr:`Setting.default_factory` gives it.
FACTORY: Any = object()


@dataclass(frozen=True)
class Setting:
    """One scenario setting: its one declaration (see :data:`SETTINGS`).

    Attributes:
        name: the Scenario field and the TOML key.
        kind: how its values are checked and parsed (:class:`ValueKind`).
        default: the Scenario's default (copied for a table or a list).
        help: what it means, with its unit and range, as ``SCENARIO_KEYS`` and ``--help`` say.
        unit: its unit (``"1/s"``, ``"m"``...; ``""`` for none).
        flags: its ``simulate`` flags (none: TOML and Python only).
        config: the lower-level dataclass holding it too (``controller``: ``ControllerConfig``,
            ``simulation``: ``SimulationConfig``), under the same name; ``""`` for none.
        config_default: that dataclass's default where the scenario resolves it per robot
            (``alpha``: ``"auto"`` here, ``None`` there); :data:`FACTORY` = the same.
        config_kind: that dataclass's kind where it differs (``None``: :attr:`kind`).
        default_factory: gives the default when ``default`` is :data:`FACTORY`.
        default_text: the default as ``--help`` says it (``None``: ``default`` itself).
        merge: a flag's table entries are merged into the scenario's (else they replace it).
    """

    name: str
    kind: ValueKind
    default: Any
    help: str
    unit: str = ""
    flags: tuple[Flag, ...] = ()
    config: str = ""
    config_default: Any = FACTORY
    config_kind: ValueKind | None = None
    default_factory: Callable[[], Any] | None = None
    default_text: str | None = None
    merge: bool = False

    @property
    def toml_key(self) -> str:
        """The key of this setting in a scenario file (the field's name)."""
        return self.name

    def default_value(self) -> Any:
        """The Scenario's default (a fresh copy)."""
        if self.default is FACTORY:
            assert self.default_factory is not None
            return self.default_factory()
        return copy.deepcopy(self.default)

    @property
    def lower_default(self) -> Any:
        """The default of the same field in :attr:`config`'s dataclass."""
        return self.default if self.config_default is FACTORY else self.config_default

    def flag_help(self, flag: Flag) -> str:
        """``flag``'s ``--help`` text: its own, or the setting's help with the default."""
        if flag.help is not None:
            return flag.help
        default = self.default_text
        if default is None:
            default = f"{self.default:g}" if isinstance(self.default, float) else str(self.default)
        return f"{self.help} (default {default})"


@functools.cache
def _rnn_epsilon_s() -> float:
    """The RNN solver's default ε [s], read once from its own defaults (no second copy here)."""
    return float(solver_class("rnn").defaults["epsilon"])


def _value(
    name: str, metavar: str | None = None, help: str | None = None, choices: bool = False
) -> tuple[Flag, ...]:
    return (Flag(name, metavar, help=help, choices=choices),)


#: The table: every Scenario field, in the Scenario's order.
SETTINGS: tuple[Setting, ...] = (
    Setting("name", TEXT, "custom", "label used in file names and tables"),
    Setting(
        "robot",
        ROBOT,
        "jaco2",
        "robot name (rr-toolkit robots) or a table {urdf, frame, lock_joints}",
        flags=(Flag("--robot", style="robot"),),
    ),
    Setting(
        "task",
        TASK,
        "position",
        "position (m = 3) or pose (m = 6)",
        flags=_value(
            "--task",
            help="position (m = 3, default) or pose: position and orientation (m = 6, n >= 6)",
        ),
        config="controller",
    ),
    Setting(
        "k_o",
        POSITIVE,
        8.0,
        "orientation gain k_o [1/s] of the pose task",
        "1/s",
        _value("--k-o"),
        "controller",
    ),
    Setting(
        "orientation_rpy_rad",
        ORIENTATION,
        None,
        "desired orientation at t = 0, roll-pitch-yaw [rad] (absent: the orientation at theta0)",
        "rad",
    ),
    Setting(
        "angular_velocity_rad_s",
        ANGULAR_VELOCITY,
        None,
        "constant world angular velocity of the desired orientation [rad/s] (absent: fixed)",
        "rad/s",
    ),
    Setting(
        "trajectory",
        TRAJECTORY,
        {"kind": "fixed", "point": [0.3, 0.4, 0.4]},
        "the desired path: a table with 'kind' and the kind's keys",
    ),
    Setting(
        "theta0_rad",
        JOINT_ANGLES,
        None,
        "initial joint angles [rad], n values",
        "rad",
        _value("--theta0", help="initial joint angles [rad], comma-separated"),
    ),
    Setting(
        "a_hat0",
        PARAMETERS,
        "nominal",
        "initial estimate: a parameter-set name or l values [m]",
        "m",
        _value("--a-hat0", help="initial estimate: set name (nominal, true, ...) or values"),
    ),
    Setting(
        "plant_params",
        PARAMETERS,
        "true",
        "plant parameters: a set name or l values [m]",
        "m",
        _value("--plant-params", help="plant parameters: set name or values (default true)"),
    ),
    Setting(
        "perturb_sigma_m",
        OPTIONAL_SIGMA,
        None,
        "draw the plant's parameters around the URDF's [m] (absent: 0.01 where true = nominal)",
        "m",
        _value(
            "--perturb",
            "SIGMA",
            "std [m] of the seeded perturbation of the plant's joint placements (default "
            "0.01 on robots whose true parameters equal the nominal ones, i.e. all but jaco2; "
            "0 for none)",
        ),
    ),
    Setting(
        "perturb_seed",
        SEED,
        0,
        "seed of that draw (integer >= 0)",
        flags=_value("--perturb-seed", help="seed of that perturbation (default 0)"),
    ),
    Setting("k", POSITIVE, 8.0, "position-loop gain k [1/s]", "1/s", _value("--k"), "controller"),
    Setting(
        "rho",
        POSITIVE,
        1.0,
        "finite-time exponent rho (1 = (2.6))",
        flags=_value("--rho", help="finite-time exponent rho (default 1 = (2.6))"),
        config="controller",
    ),
    Setting(
        "gamma",
        GAMMA,
        0.5,
        "adaptation gain: one number > 0 or l of them",
        flags=_value("--gamma", help="adaptation gain, Gamma = gamma I (default 0.5)"),
        config="controller",
        config_kind=CHECKED_LATER,  # the Controller checks it against l
    ),
    Setting(
        "adapt",
        BOOL,
        True,
        "run the adaptation law (true/false; false = adaptation 'off')",
        flags=(Flag("--no-adapt", style="off", help="switch the adaptation law (2.9) off"),),
        config="controller",
    ),
    Setting(
        "adaptation",
        LAW,
        "chapter",
        "the adaptation law: chapter (2.9, default), feasible-only, dead-zone, sigma, "
        "projection, off (rr_toolkit.loop.adaptation)",
        flags=_value(
            "--adaptation",
            "NAME",
            "adaptation law: chapter ((2.9), default), feasible-only, dead-zone, sigma, "
            "projection, off (equations: rr_toolkit.loop.adaptation)",
        ),
        config="controller",
    ),
    Setting(
        "adaptation_settings",
        TABLE,
        {},
        "settings of the adaptation law (a table)",
        flags=(
            Flag(
                "--adaptation-setting",
                "KEY=VALUE",
                "repeat",
                "adaptation-law setting, repeatable (e.g. --adaptation-setting threshold_m=0.002)",
            ),
        ),
        config="controller",
    ),
    Setting(
        "speed_limit_rad_s",
        SPEED_LIMIT,
        2.0,
        "speed box +-value [rad/s] or 'urdf'",
        "rad/s",
        _value(
            "--speed-limit",
            help="speed box: +-VALUE [rad/s], or 'urdf' for the robot's URDF limits (default 2, "
            "the chapter's)",
        ),
        "controller",
    ),
    Setting(
        "alpha",
        ALPHA,
        "auto",
        "angle-limit gain [1/s], 'off', or 'auto' (10 where the URDF has limits)",
        "1/s",
        _value(
            "--alpha",
            help="angle-limit gain alpha [1/s] of (2.10c), 'off', or 'auto' (default: 10 on "
            "robots whose URDF has angle limits, off on the others)",
        ),
        "controller",
        config_default=None,
        config_kind=OPTIONAL_POSITIVE,
    ),
    Setting(
        "fallback",
        FALLBACK,
        "least_squares",
        "fallback policy: " + ", ".join(FALLBACK_POLICIES),
        flags=_value(
            "--fallback",
            help="fallback policy for unsolved cycles: least_squares (default), "
            "box_least_squares, task_scaling, zero",
        ),
        config="controller",
    ),
    Setting(
        "fallback_for_baselines",
        BOOL,
        False,
        "put the JMPI/DLS baselines behind the fallback policy too (default false)",
        flags=(
            Flag(
                "--baselines-behind-fallback",
                style="on",
                help="put the JMPI/DLS baselines behind the fallback policy too (default: they "
                "apply their own clipped answer every cycle, as published)",
            ),
        ),
        config="controller",
    ),
    Setting(
        "outside_omega",
        OMEGA,
        "clip",
        "a usable answer outside Omega: " + ", ".join(OMEGA_POLICIES) + " (default clip)",
        flags=_value(
            "--outside-omega",
            help="a usable answer outside Omega is clipped onto it and counted (clip, default) "
            "or replaced by the fallback (fallback)",
            choices=True,
        ),
        config="controller",
    ),
    Setting(
        "engine",
        ENGINE,
        "compiled",
        "how the run is computed: " + ", ".join(ENGINES) + " (default compiled: one compiled "
        "call per period where it applies, many cycles per call on the kinematic plant; python: "
        "the reference path, the same run to round-off)",
        flags=_value(
            "--engine",
            help="compiled (default: the controller's period as one compiled call for exact, "
            "jmpi, dls and rnn, and on the kinematic plant many cycles per call) or python "
            "(the reference path; the same run to round-off, slower)",
            choices=True,
        ),
        config="controller",
    ),
    Setting(
        "fallback_damping_sigma",
        OPTIONAL_DAMPING,
        None,
        "epsilon [m/rad]: the least_squares fallback is damped while sigma_min(J_hat) < epsilon "
        "(0 = never; absent: the robot's own, else 0.2)",
        "m/rad",
        config="controller",
        config_default=0.0,
        config_kind=NON_NEGATIVE,
    ),
    Setting(
        "fallback_damping_max",
        NON_NEGATIVE,
        0.05,
        "lambda_max [m/rad]: the fallback's damping at a singularity, lambda^2 = "
        "lambda_max^2 (1 - (sigma_min/epsilon)^2)",
        "m/rad",
        config="controller",
    ),
    Setting(
        "dt_s",
        PERIOD,
        1e-3,
        f"control period [s], at most {MAX_DT_S:g}",
        "s",
        _value("--dt", help="control period [s] (default 0.001)"),
        "controller",
    ),
    Setting(
        "epsilon_s",
        POSITIVE,
        FACTORY,
        "the RNN's time constant epsilon [s]",
        "s",
        _value("--epsilon", help="RNN time constant epsilon [s] (default 0.008)"),
        default_factory=_rnn_epsilon_s,
    ),
    Setting(
        "duration_s",
        POSITIVE,
        20.0,
        "simulated time [s], at least dt_s",
        "s",
        _value("--duration", help="simulated time [s] (default 20)"),
        "simulation",
    ),
    Setting(
        "noise_std_m",
        NON_NEGATIVE,
        0.0,
        "measurement noise std on x [m]",
        "m",
        _value("--noise"),
        "simulation",
    ),
    Setting(
        "seed",
        SEED,
        0,
        "seed of the measurement noise (integer >= 0)",
        flags=_value("--seed", help="seed of the measurement noise (default 0)"),
        config="simulation",
    ),
    Setting(
        "plant",
        PLANT,
        "kinematic",
        "the plant: " + ", ".join(PLANTS) + " (default kinematic, the chapter's)",
        flags=_value(
            "--plant",
            help="kinematic (default, the chapter's theta <- theta + u dt), dynamic (the true "
            "arm's rigid-body dynamics at 10 kHz under a computed-torque joint servo, URDF "
            "torque limits) or mujoco (the same arm simulated by MuJoCo); see "
            "rr_toolkit.loop.plant",
            choices=True,
        ),
    ),
    Setting(
        "plant_settings",
        PLANT_SETTINGS,
        {},
        "settings of the dynamic plant (rr_toolkit.loop.dynamic_plant.DynamicPlant), "
        "e.g. delay_periods",
        flags=(
            Flag(
                "--plant-setting",
                "KEY=VALUE",
                "repeat",
                "dynamic-plant setting, repeatable (inner_rate_hz, integrator=euler|rk4, "
                "bandwidth_hz, gravity=estimated|true|none, torque_limits=urdf|none, ...)",
            ),
            Flag(
                "--delay-periods",
                None,
                "item",
                "dynamic plant: u reaches the joints this many control periods late (default 0)",
                key="delay_periods",
            ),
        ),
        merge=True,
    ),
)

#: Setting name -> its declaration.
BY_NAME: dict[str, Setting] = {setting.name: setting for setting in SETTINGS}

#: Every scenario key: ``(check(value, key) -> value, meaning)``, from :data:`SETTINGS`; a check
#: raises an error naming the key (load_scenario adds the file).
SCENARIO_KEYS: dict[str, tuple[Callable[[Any, str], Any], str]] = {
    setting.name: (setting.kind.check, setting.help) for setting in SETTINGS
}


def scenario_field(name: str) -> Any:
    """The ``dataclasses.field`` of Scenario field ``name``: its default from :data:`SETTINGS`."""
    setting = BY_NAME[name]
    if setting.default is FACTORY or isinstance(setting.default, (dict, list)):
        return dataclasses.field(default_factory=setting.default_value)
    return dataclasses.field(default=setting.default)


def config_field(name: str) -> Any:
    """The ``dataclasses.field`` of ``ControllerConfig``/``SimulationConfig`` field ``name``.

    Its default is the table's :attr:`Setting.lower_default`.
    """
    default = BY_NAME[name].lower_default
    if isinstance(default, (dict, list)):
        return dataclasses.field(default_factory=lambda: copy.deepcopy(default))
    return dataclasses.field(default=default)


def check_config(config: Any, owner: str) -> None:
    """Check (and normalise) every field of ``config`` the table marks as ``owner``'s.

    Each by its setting's lower-level kind (:attr:`Setting.config_kind`, else its kind): the
    same checks and messages as a scenario's key.
    """
    for setting in SETTINGS:
        if setting.config == owner:
            kind = setting.config_kind or setting.kind
            setattr(config, setting.name, kind.check(getattr(config, setting.name), setting.name))
