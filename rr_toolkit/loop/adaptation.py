"""Adaptation laws for â, and what a run can identify of a at all.

**Laws** (one per class, found by name in :data:`ADAPTATION_LAWS`).  Each is the explicit
Euler step over one control period (u held) of a continuous law; Γ is the positive diagonal gain
(2.9), ``Yᵀe = Y(θ, u)ᵀ e`` (:meth:`rr_toolkit.Robot.regressor_transpose_times`), ``a⁰`` is the
controller's initial estimate â(0) (the chapter's nominal a⁰ by default; ``sigma`` and
``projection`` take another as their setting ``center_m``), and ``solved`` says
whether this cycle's QP (2.10) was solved (no fallback fired and the solver's status was
``optimal``, so Ĵu = b₀ to the solver's tolerance):

* ``chapter`` — (2.9)/(2.12c): ``â ← â − dt Γ Yᵀe``.  Its Lyapunov argument (V₃ of (2.26),
  V̇₃ = −k|e|²) needs Ĵu = b₀ on every cycle.
* ``feasible-only`` — (2.9) on solved cycles only, ``â`` held otherwise: the update runs exactly
  where the chapter's proof holds (while (2.10) is infeasible, Ĵu ≠ b₀ and a large e can drive
  â away from a).  The RNN in track use reports ``optimal`` only when its KKT residual is below
  its ``tol`` (1e-9), which it does not reach within one period on the chapter's circle (every
  cycle ``inaccurate``): with the RNN this law leaves â at â(0).
* ``dead-zone`` — (2.9) only while ``‖e‖ > threshold_m``: the classical dead zone against noise
  and small unmodelled residuals (Peterson & Narendra, "Bounded error adaptive control", IEEE
  TAC 27(6), 1982; Ioannou & Sun, *Robust Adaptive Control*, 1996, §8.5.4).
* ``sigma`` — fixed σ-modification, leakage toward a⁰: ``dâ/dt = −Γ (Yᵀe + σ (â − a⁰))``
  (Ioannou & Kokotović, Automatica 20(5), 1984; Ioannou & Sun §8.5.2).  The leakage part is
  integrated exactly over the period, ``â − a⁰ ← exp(−dt Γ σ)(â − a⁰)``, so any σ ≥ 0 is
  stable; σ = 0 is ``chapter``.
* ``projection`` — (2.9) projected onto a box around a⁰, ``â ← clip(â − dt Γ Yᵀe, lower,
  upper)`` (Ioannou & Sun §4.11.3 and §8.5.3; for a diagonal Γ the Γ⁻¹-metric projection onto
  a box is the component-wise clip).  Bounds: ``radius_m`` (half-width, scalar or one per
  parameter, around a⁰) or absolute ``lower_m`` and ``upper_m``.
* ``off`` — no adaptation: â stays at â(0) (``ControllerConfig(adapt=False)``, ``--no-adapt``).

Settings are validated where a law is built (:func:`make_adaptation`); unknown names and keys
raise :class:`~rr_toolkit.core.errors.UnknownNameError` listing the valid ones.

:data:`ADAPTATION_LAWS` is a :class:`~rr_toolkit.core.registry.Registry` of the entry-point group
:data:`ADAPTATION_ENTRY_POINT_GROUP`: the built-ins are declared in ``pyproject.toml``, and a new
law is one :class:`AdaptationLaw` subclass (its ``name`` the entry point's) plus one entry point.
What a run can identify of a at all is :mod:`rr_toolkit.loop.identifiability`.
"""

from __future__ import annotations

import functools
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from rr_toolkit.core._validation import as_vector
from rr_toolkit.core.errors import InvalidInputError, RRToolkitError, UnknownNameError
from rr_toolkit.core.registry import Registry

__all__ = [
    "ADAPTATION_ENTRY_POINT_GROUP",
    "ADAPTATION_LAWS",
    "AdaptationLaw",
    "ChapterLaw",
    "CompiledForm",
    "DeadZoneLaw",
    "FeasibleOnlyLaw",
    "OffLaw",
    "ProjectionLaw",
    "RULES",
    "SigmaLaw",
    "adaptation_names",
    "check_adaptation",
    "make_adaptation",
]


# ------------------------------------------------------------------------------- settings
def _number(law: str, key: str, value: Any, low: float, strict: bool) -> float:
    """``value`` as a finite float ≥ ``low`` (> ``low`` if ``strict``); strings are parsed."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = math.nan
    ok = math.isfinite(number) and (number > low if strict else number >= low)
    if not ok or isinstance(value, bool):
        bound = f"> {low:g}" if strict else f">= {low:g}"
        raise InvalidInputError(
            f"adaptation law {law!r}: setting {key!r} must be a finite number {bound}, "
            f"got {value!r}"
        )
    return number


def _numbers(law: str, key: str, value: Any) -> float | list[float]:
    """A finite number or a list of finite numbers (lengths checked when l is known)."""
    if isinstance(value, str) and "," in value:
        value = value.split(",")
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_number(law, key, v, -math.inf, strict=True) for v in value]
    return _number(law, key, value, -math.inf, strict=True)


@dataclass(frozen=True)
class _Setting:
    """One setting of a law: its default, its check, and the help text naming its range."""

    default: Any
    check: Callable[[str, str, Any], Any]
    help: str


#: The centre a⁰ of the laws that pull toward it (``sigma``, ``projection``).
_CENTER = _Setting(
    None,
    lambda law, key, v: _numbers(law, key, v),
    "centre a⁰ [m], one value per parameter (default: the controller's â(0))",
)


#: :meth:`AdaptationLaw.compiled_form`: ``(rule, numbers)``.
CompiledForm = tuple[str, np.ndarray]


class AdaptationLaw(ABC):
    """One update rule for â per control period.

    Subclasses set :attr:`name`, :attr:`SETTINGS` and implement :meth:`update`.

    Args:
        gamma: diagonal of Γ, shape (l,), > 0.
        a0: the centre a⁰ of leakage and projection (the controller's â(0)) [m], shape (l,).
        settings: the law's settings (keys of :attr:`SETTINGS`); missing keys take defaults.
    """

    #: Registry name.
    name: ClassVar[str] = ""
    #: Whether the law ever changes â (``off`` does not: the controller skips Yᵀe).
    adapts: ClassVar[bool] = True
    #: Setting name -> default, check and help (the valid keys of ``settings``).
    SETTINGS: ClassVar[dict[str, _Setting]] = {}
    #: :meth:`compiled_form`'s kept ``(key, form)`` (dropped by :meth:`reset`).
    _compiled: tuple[tuple[float, Any, type], CompiledForm] | None = None

    def __init__(
        self, gamma: np.ndarray, a0: np.ndarray, settings: Mapping[str, Any] | None = None
    ) -> None:
        self.gamma = np.asarray(gamma, dtype=float).copy()
        if self.gamma.ndim != 1 or np.any(~np.isfinite(self.gamma)) or np.any(self.gamma <= 0):
            raise InvalidInputError(f"gamma must be a vector of finite values > 0, got {gamma}")
        self.l = self.gamma.size
        self.settings = self.check_settings(settings or {})
        self.reset(a0)

    @classmethod
    def check_settings(cls, settings: Mapping[str, Any]) -> dict[str, Any]:
        """``settings`` checked (unknown keys, ranges) and completed with the defaults."""
        out = {}
        for key in settings:
            if key not in cls.SETTINGS:
                raise UnknownNameError(f"setting of adaptation law {cls.name!r}", key, cls.SETTINGS)
        for key, spec in cls.SETTINGS.items():
            value = settings.get(key, spec.default)
            out[key] = None if value is None else spec.check(cls.name, key, value)
        return out

    def reset(self, a0: np.ndarray) -> None:
        """Start again from â(0) = ``a0`` [m]: the centre a⁰, unless ``center_m`` sets it."""
        center = self.settings.get("center_m")
        self.a0 = as_vector(
            a0 if center is None else center, self.l, "a0 (centre of the adaptation law)"
        ).copy()
        self._compiled = None

    @abstractmethod
    def update(
        self, a_hat: np.ndarray, yte: np.ndarray, e: np.ndarray, dt_s: float, solved: bool
    ) -> bool:
        """One period: update ``a_hat`` in place; return whether it changed.

        Args:
            a_hat: the estimate â [m], shape (l,), updated in place.
            yte: ``Y(θ, u)ᵀ e``, shape (l,).
            e: the position error x_d − x [m], shape (m,).
            dt_s: the control period [s].
            solved: this cycle's QP was solved (no fallback, status ``optimal``).
        """

    def euler_gain(self, dt_s: float) -> np.ndarray | None:
        """``G`` when every update of this law is exactly ``â ← â − G Y(θ, u)ᵀ e``, else None.

        The controller then runs the update as one compiled pass over the regressor's
        Pinocchio output (:func:`~rr_toolkit.core.compiled.adaptation_step`) instead of forming
        Yᵀe and calling :meth:`update`: the same arithmetic, fewer calls per cycle.
        """
        del dt_s
        return None

    def compiled_form(self, dt_s: float) -> CompiledForm | None:
        """The law's update as ``(rule, numbers)`` for a compiled period, or None.

        ``rule`` names the built-in law whose :meth:`update` this law runs (:data:`RULES`): a
        built-in law, or a subclass that keeps its :meth:`update` (the rule of
        :meth:`euler_gain`); None when the class's own :meth:`update` is not a built-in one.
        ``numbers``: the gain ``dt Γ`` (l), then the rule's own numbers — ``dead-zone``:
        ``threshold_m``; ``sigma``: ``exp(−dt Γ σ)`` (l) and a⁰ (l); ``projection``: ``lower``
        (l) and ``upper`` (l); none for the others (``off``: no gain either).  A compiled period
        (:mod:`rr_toolkit.loop.compiled_step`) runs the rule with :meth:`update`'s arithmetic.
        The form is kept per period ``dt_s`` (and threshold) until :meth:`reset`: the same tuple
        while nothing changed.
        """
        key = (dt_s, self.settings.get("threshold_m"), type(self))
        kept = self._compiled
        if kept is None or kept[0] != key:  # the class is in the key: its owner is too
            owner = _owner(type(self))
            if owner is None:
                return None
            numbers = owner._own_numbers(self, dt_s)
            kept = self._compiled = (key, (RULES[owner], np.concatenate(numbers)))
        return kept[1]

    def _own_numbers(self, dt_s: float) -> list[np.ndarray]:
        """:meth:`compiled_form`'s numbers of this class's rule (``update``'s expressions)."""
        return [dt_s * self.gamma]

    def describe(self) -> dict[str, Any]:
        """Name and settings, JSON-ready."""
        return {"adaptation": self.name, "adaptation_settings": dict(self.settings)}


class ChapterLaw(AdaptationLaw):
    """(2.9)/(2.12c): ``â ← â − dt Γ Y(θ, u)ᵀ e`` every cycle."""

    name = "chapter"
    #: The period ``_dt_gamma = dt Γ`` was computed for [s].
    _dt_s = math.nan
    _dt_gamma = np.ones(0)

    def update(
        self, a_hat: np.ndarray, yte: np.ndarray, e: np.ndarray, dt_s: float, solved: bool
    ) -> bool:
        """See :meth:`AdaptationLaw.update`."""
        a_hat -= self._gain(dt_s) * yte
        return True

    def euler_gain(self, dt_s: float) -> np.ndarray | None:
        """``dt Γ`` for (2.9) itself; None for a subclass that changes :meth:`update`."""
        return self._gain(dt_s) if type(self).update is ChapterLaw.update else None

    def _gain(self, dt_s: float) -> np.ndarray:
        if dt_s != self._dt_s:  # dt Γ, kept: the period rarely changes
            self._dt_s, self._dt_gamma = dt_s, dt_s * self.gamma
        return self._dt_gamma


class FeasibleOnlyLaw(ChapterLaw):
    """(2.9) on the cycles whose QP (2.10) was solved (Ĵu = b₀), where the proof holds."""

    name = "feasible-only"

    def update(
        self, a_hat: np.ndarray, yte: np.ndarray, e: np.ndarray, dt_s: float, solved: bool
    ) -> bool:
        """See :meth:`AdaptationLaw.update`; no change when ``solved`` is False."""
        return solved and super().update(a_hat, yte, e, dt_s, solved)


class DeadZoneLaw(ChapterLaw):
    """(2.9) only while ``‖e‖ > threshold_m`` (Peterson & Narendra 1982)."""

    name = "dead-zone"
    SETTINGS = {
        "threshold_m": _Setting(
            1e-3,
            lambda law, key, v: _number(law, key, v, 0.0, strict=False),
            "no update while ‖e‖ ≤ threshold_m [m]; >= 0 (default 1e-3)",
        )
    }

    def update(
        self, a_hat: np.ndarray, yte: np.ndarray, e: np.ndarray, dt_s: float, solved: bool
    ) -> bool:
        """See :meth:`AdaptationLaw.update`; no change while ‖e‖ ≤ ``threshold_m``."""
        if float(np.linalg.norm(e)) <= self.settings["threshold_m"]:
            return False
        return super().update(a_hat, yte, e, dt_s, solved)

    def _own_numbers(self, dt_s: float) -> list[np.ndarray]:
        return [dt_s * self.gamma, np.array([self.settings["threshold_m"]], dtype=float)]


class SigmaLaw(AdaptationLaw):
    """σ-modification: ``dâ/dt = −Γ (Yᵀe + σ (â − a⁰))`` (Ioannou & Kokotović 1984).

    The leakage is integrated exactly over the period (``exp(−dt Γ σ)``), the Yᵀe term by Euler.
    """

    name = "sigma"
    SETTINGS = {
        "sigma": _Setting(
            0.1,
            lambda law, key, v: _number(law, key, v, 0.0, strict=False),
            "leakage rate σ [1/s per unit Γ]; >= 0 (default 0.1: time constant 1/(Γσ) = 20 s at "
            "Γ = 0.5)",
        ),
        "center_m": _CENTER,
    }

    #: The period the leakage factor ``exp(−dt Γ σ)`` was computed for [s].
    _dt_s = math.nan
    _decay = np.ones(0)

    def update(
        self, a_hat: np.ndarray, yte: np.ndarray, e: np.ndarray, dt_s: float, solved: bool
    ) -> bool:
        """See :meth:`AdaptationLaw.update`."""
        if dt_s != self._dt_s:
            self._dt_s = dt_s
            self._decay = np.exp(-dt_s * self.gamma * self.settings["sigma"])
        a_hat[:] = self.a0 + self._decay * (a_hat - self.a0) - dt_s * self.gamma * yte
        return True

    def _own_numbers(self, dt_s: float) -> list[np.ndarray]:
        decay = np.exp(-dt_s * self.gamma * self.settings["sigma"])
        return [dt_s * self.gamma, decay, self.a0]


class ProjectionLaw(ChapterLaw):
    """(2.9) projected onto the box ``lower ≤ â ≤ upper`` (component-wise clip, Γ diagonal)."""

    name = "projection"
    SETTINGS = {
        "radius_m": _Setting(
            0.25,
            lambda law, key, v: _numbers(law, key, v),
            "half-width of the box around a⁰ [m], a number or one per parameter, > 0 "
            "(default 0.25; ignored where lower_m/upper_m are given)",
        ),
        "lower_m": _Setting(
            None, lambda law, key, v: _numbers(law, key, v), "absolute lower bounds [m]"
        ),
        "upper_m": _Setting(
            None, lambda law, key, v: _numbers(law, key, v), "absolute upper bounds [m]"
        ),
        "center_m": _CENTER,
    }

    def reset(self, a0: np.ndarray) -> None:
        """New centre ``a0`` [m]; the box moves with it (unless absolute bounds were given)."""
        super().reset(a0)
        s = self.settings
        radius = self._per_parameter("radius_m")
        if np.any(radius <= 0):
            raise InvalidInputError(
                f"adaptation law 'projection': radius_m must be > 0, got {radius}"
            )
        bounds = []
        for key, default in (("lower_m", self.a0 - radius), ("upper_m", self.a0 + radius)):
            if s[key] is None:
                bounds.append(default)
                continue
            bounds.append(self._per_parameter(key))
        self.lower, self.upper = bounds
        if np.any(self.lower >= self.upper):
            raise InvalidInputError(
                f"adaptation law 'projection': lower_m must be < upper_m, got {self.lower} and "
                f"{self.upper}"
            )

    def _per_parameter(self, key: str) -> np.ndarray:
        """Setting ``key`` as l values: one number for all, or one per parameter."""
        value = np.asarray(self.settings[key], dtype=float)
        if value.ndim == 0:
            return np.full(self.l, float(value))
        return as_vector(value, self.l, f"adaptation law 'projection' setting {key!r}").copy()

    def update(
        self, a_hat: np.ndarray, yte: np.ndarray, e: np.ndarray, dt_s: float, solved: bool
    ) -> bool:
        """See :meth:`AdaptationLaw.update`; â is clipped to the box afterwards."""
        super().update(a_hat, yte, e, dt_s, solved)
        np.clip(a_hat, self.lower, self.upper, out=a_hat)
        return True

    def _own_numbers(self, dt_s: float) -> list[np.ndarray]:
        return [dt_s * self.gamma, self.lower, self.upper]


class OffLaw(AdaptationLaw):
    """No adaptation: â stays at â(0)."""

    name = "off"
    adapts = False

    def update(
        self, a_hat: np.ndarray, yte: np.ndarray, e: np.ndarray, dt_s: float, solved: bool
    ) -> bool:
        """See :meth:`AdaptationLaw.update`: never changes ``a_hat``."""
        return False

    def _own_numbers(self, dt_s: float) -> list[np.ndarray]:
        return [np.zeros(0)]


#: The built-in laws by the rule of their own :meth:`~AdaptationLaw.update`
#: (:meth:`AdaptationLaw.compiled_form`).
RULES: dict[type[AdaptationLaw], str] = {
    law: law.name
    for law in (ChapterLaw, FeasibleOnlyLaw, DeadZoneLaw, SigmaLaw, ProjectionLaw, OffLaw)
}


@functools.cache
def _owner(cls: type[AdaptationLaw]) -> type[AdaptationLaw] | None:
    """The built-in law whose ``update`` ``cls`` runs, or None (``cls`` has its own update)."""
    owner = next(c for c in cls.__mro__ if "update" in vars(c))
    return owner if owner in RULES else None


#: The entry-point group of adaptation laws.
ADAPTATION_ENTRY_POINT_GROUP = "rr_toolkit.adaptation_laws"


def _law(name: str, value: str, obj: object) -> type[AdaptationLaw]:
    """What an adaptation-law entry point must hold: an AdaptationLaw subclass named ``name``."""
    if not (isinstance(obj, type) and issubclass(obj, AdaptationLaw)):
        raise RRToolkitError(
            f"adaptation-law entry point {name!r} ({value}) holds {obj!r}, not a subclass of "
            "rr_toolkit.loop.adaptation.AdaptationLaw"
        )
    if obj.name != name:
        raise RRToolkitError(
            f"adaptation-law entry point {name!r} ({value}) holds the law named {obj.name!r}: "
            "the class's name must be the entry point's"
        )
    return obj


#: Adaptation laws by name (the ``--adaptation`` choices).
ADAPTATION_LAWS: Registry[type[AdaptationLaw]] = Registry(
    ADAPTATION_ENTRY_POINT_GROUP, "adaptation law", check=_law
)


def adaptation_names() -> list[str]:
    """Names of the adaptation laws, sorted."""
    return ADAPTATION_LAWS.names()


def _law_class(name: str) -> type[AdaptationLaw]:
    return ADAPTATION_LAWS.get(name)


def check_adaptation(name: str, settings: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Check a law's name and settings before any robot exists; returns the completed settings."""
    return _law_class(name).check_settings(settings or {})


def make_adaptation(
    name: str,
    gamma: np.ndarray,
    a0: np.ndarray,
    settings: Mapping[str, Any] | None = None,
) -> AdaptationLaw:
    """The law ``name`` of :data:`ADAPTATION_LAWS` with diagonal Γ ``gamma`` and centre ``a0``."""
    return _law_class(name)(gamma, a0, settings)
