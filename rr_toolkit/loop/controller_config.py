"""The controller's settings: :class:`ControllerConfig` (the chapter's set-up as defaults).

Its fields are the controller settings of :data:`rr_toolkit.loop.settings.SETTINGS` under the
same names: their defaults and checks come from the table; a scenario builds one with
:meth:`rr_toolkit.loop.scenario.Scenario.controller_config`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from rr_toolkit.loop.adaptation import check_adaptation
from rr_toolkit.loop.setting_kinds import (
    ENGINE_ENVIRONMENT,
    ENGINES,
    OMEGA_POLICIES,
    TASK_DIMENSIONS,
    engine_override,
)
from rr_toolkit.loop.settings import check_config, config_field

__all__ = [
    "ENGINES",
    "ENGINE_ENVIRONMENT",
    "OMEGA_POLICIES",
    "TASK_DIMENSIONS",
    "ControllerConfig",
    "engine_override",
]


@dataclass
class ControllerConfig:
    """Gains and options; defaults are the chapter's set-up (Sect. 2.4.1).

    Attributes:
        k: position-loop gain [1/s] (2.6).
        rho: exponent of the finite-time variant ``k |e|^ρ sgn(e)``; 1 is (2.6).
        gamma: adaptation gain Γ (scalar or diagonal, length l) (2.9).
        adapt: run the adaptation law; False is the law ``off`` whatever ``adaptation`` says.
        adaptation: name in :data:`rr_toolkit.loop.adaptation.ADAPTATION_LAWS` (``chapter``: (2.9),
            ``feasible-only``, ``dead-zone``, ``sigma``, ``projection``, ``off``).
        adaptation_settings: the law's settings (e.g. ``{"threshold_m": 1e-3}``), checked here.
        speed_limit_rad_s: symmetric speed box ±value; ``None`` uses the robot's URDF limits.
        alpha: angle-limit gain α [1/s] of (2.10c); ``None`` = speed box only (the chapter).
        fallback: name in :data:`FALLBACK_POLICIES`, applied to every discrete solver alike:
            ``least_squares`` (default: box least squares on the task, regularised by
            1e-8‖Ĵ‖²‖u‖²), ``box_least_squares`` (lexicographic, exact but slower),
            ``task_scaling`` (largest feasible fraction of b₀, bisection), ``zero`` (stop).
            ``least_squares`` is damped near singularities: ``+ λ²‖u‖²`` with
            λ² = λ_max²(1 − (σ_min(Ĵ)/ε)²) while σ_min(Ĵ) < ε (:func:`fallback_damping`;
            ε = ``fallback_damping_sigma``, λ_max = ``fallback_damping_max``, 0 = off).
            It replaces u when the solver returns no usable answer: a status other than
            optimal/inaccurate, a non-finite or malformed u, or an exception (counted, the
            first message kept).
        fallback_for_baselines: put the JMPI/DLS baselines (solvers that always answer) behind
            the fallback policy too; default ``False``: they apply their own clipped answer
            every cycle, as published.
        outside_omega: what to do with a usable answer outside Ω (by more than 1e-12 rad/s):
            ``clip`` (default: project it onto Ω and count the cycle and the amount) or
            ``fallback`` (treat it as unusable).  The plant never receives u outside Ω.
        fallback_damping_sigma: ε [Ĵ's units, m/rad] below which σ_min(Ĵ) damps the
            ``least_squares`` fallback; default 0 (undamped, as before).  Scenarios resolve it
            per robot (:meth:`rr_toolkit.loop.scenarios.Scenario.controller_config`: 0.2 m/rad on
            every robot but the chapter's JACO2).
        fallback_damping_max: λ_max [m/rad], the damping at a singularity (default 0.05).
        dt_s: control period [s].
        task: ``position`` (m = 3) or ``pose`` (m = 6: position and orientation, SPEC §5).
        k_o: orientation-loop gain [1/s] of the pose task (``ω_d + k_o e_o``).
    """

    k: float = config_field("k")
    rho: float = config_field("rho")
    gamma: float | list[float] = config_field("gamma")
    adapt: bool = config_field("adapt")
    adaptation: str = config_field("adaptation")
    adaptation_settings: dict[str, Any] = config_field("adaptation_settings")
    speed_limit_rad_s: float | None = config_field("speed_limit_rad_s")
    alpha: float | None = config_field("alpha")
    fallback: str = config_field("fallback")
    fallback_for_baselines: bool = config_field("fallback_for_baselines")
    outside_omega: str = config_field("outside_omega")
    engine: str = config_field("engine")
    fallback_damping_sigma: float = config_field("fallback_damping_sigma")
    fallback_damping_max: float = config_field("fallback_damping_max")
    dt_s: float = config_field("dt_s")
    task: str = config_field("task")
    k_o: float = config_field("k_o")

    def __post_init__(self) -> None:
        check_adaptation(self.adaptation, self.adaptation_settings)  # the law and its settings
        check_config(self, "controller")  # each field by its setting's kind

    @property
    def adaptation_law(self) -> str:
        """The law the controller runs: ``adaptation``, or ``off`` when ``adapt`` is False."""
        return self.adaptation if self.adapt else "off"
