"""Where the compiled period's numbers sit in its arrays (:mod:`rr_toolkit.loop._step_kernels`).

Their own module, imported by :mod:`rr_toolkit.loop.compiled_step` (which fills the arrays and
imports no numba) and by the kernels.  (The kernels freeze these constants when they compile:
after an edit here, remove ``rr_toolkit/loop/__pycache__/_step_kernels.*.nb*``.)
"""

from __future__ import annotations

__all__ = [
    "ADAPT",
    "ADAPTED",
    "CLIP",
    "GAIN",
    "LAW_CODES",
    "RNN_SETTINGS",
    "SETTINGS",
    "STATS",
    "settings_size",
]

#: Positions in the ``settings`` array: the gains, the ``exact`` Newton's cap and tolerance,
#: the answer check's ``(a, r, floor)``, flags (warm start, adapt, clip policy), the
#: baselines' μ² and exact tolerance (−1: never optimal).  ``adapt`` is the adaptation law's
#: code (:data:`LAW_CODES`; 0: no adaptation).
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
#: Where the law's code sits in ``settings``.
ADAPT = SETTINGS.index("adapt")
#: Where the gain dt Γ (l) of the adaptation law starts in ``settings``; the law's own numbers
#: follow it, at ``GAIN + l``: ``dead-zone`` its threshold [m]; ``sigma`` the leakage
#: factors exp(−dt Γ σ) (l), then the centre a⁰ (l); ``projection`` the box's lower (l), then
#: upper (l) bounds.  These are :meth:`rr_toolkit.loop.adaptation.AdaptationLaw.compiled_form`'s
#: numbers, in its order.
GAIN = len(SETTINGS)
#: The compiled adaptation rules by code (the ``adapt`` setting): the built-in laws whose
#: ``update`` the kernel runs (:meth:`~rr_toolkit.loop.adaptation.AdaptationLaw.compiled_form`).
LAW_CODES = {
    "off": 0,
    "chapter": 1,
    "feasible-only": 2,
    "dead-zone": 3,
    "sigma": 4,
    "projection": 5,
}
#: Positions in the ``stats`` output: the answer check's equality residual and box violation,
#: the amount clipped [rad/s], then the solver's own numbers (``exact``: Newton iterations and
#: residual; the baselines: their kernel's ``(clipped, amount, ‖Ju − b‖∞, ‖Ju_raw − b‖∞,
#: proof)``; the RNN: steps, kkt_residual, its run's box violation, status (0 OPTIMAL,
#: 1 INACCURATE)), then whether the adaptation law updated â (1.0) or held it (0.0) — the
#: Python ``update``'s return value (not written by the RNN's period).
STATS = ("eq", "box", "clip", "s0", "s1", "s2", "s3", "s4", "adapted")
#: Where that flag sits in ``stats``.
ADAPTED = STATS.index("adapted")
#: Where the amount clipped onto Ω [rad/s] sits in ``stats`` (0.0: the answer was in Ω).
CLIP = STATS.index("clip")
#: Positions in the RNN's own array (the ``rnn`` of ``_rnn_step_kernels.rnn_period``): the
#: step ratio k = h/ε, the integrator's code (the order of ``rnn.INTEGRATORS``), converge (0/1),
#: the steps of a call (track: per period; converge: the cap), check_every, tol, warm_start (0/1).
RNN_SETTINGS = ("k", "integrator", "converge", "steps", "check_every", "tol", "warm_start")


def settings_size(l: int) -> int:
    """The length of ``settings`` for ``l`` parameters: room for every law's numbers."""
    return GAIN + 3 * l


#: The outcomes of the compiled period (``_step_kernels.period``) and of the compiled loop's
#: call (``_loop_kernels.cycles``): done, the Python path runs the next period, the state left
#: the run's sane range (the loop's only).
DONE, PYTHON_PATH, DIVERGED = 0, 1, 2
#: The compiled loop's solver codes (``_loop_kernels.cycles``' ``kind``): the period kernel's
#: EXACT and BASELINE, and the RNN's own period (``_rnn_step_kernels.rnn_period``).
KIND_CODES = {"exact": 0, "baseline": 1, "rnn": 2}
