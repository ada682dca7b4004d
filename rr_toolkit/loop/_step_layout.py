"""Where the compiled period's numbers sit in its arrays (:mod:`rr_toolkit.loop._step_kernels`).

Their own module, imported by :mod:`rr_toolkit.loop.compiled_step` (which fills the arrays and
imports no numba) and by the kernels.
"""

from __future__ import annotations

__all__ = ["GAIN", "SETTINGS", "STATS"]

#: Positions in the ``settings`` array: the gains, the ``exact`` Newton's cap and tolerance,
#: the answer check's ``(a, r, floor)``, flags (warm start, adapt, clip policy), the
#: baselines' μ² and exact tolerance (−1: never optimal).
SETTINGS = (
    "k",
    "rho",
    "k_o",
    "max_iter",
    "tol",
    "check_a",
    "check_r",
    "check_floor",
    "warm_start",
    "adapt",
    "clip",
    "mu2",
    "exact_tol",
)
#: Where the gain dt Γ (l) of the adaptation law starts in ``settings``.
GAIN = len(SETTINGS)
#: Positions in the ``stats`` output: the answer check's equality residual and box violation,
#: the amount clipped [rad/s], then the solver's own numbers (``exact``: Newton iterations and
#: residual; the baselines: their kernel's ``(clipped, amount, ‖Ju − b‖∞, ‖Ju_raw − b‖∞,
#: proof)``).
STATS = ("eq", "box", "clip", "s0", "s1", "s2", "s3", "s4")
