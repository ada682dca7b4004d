"""Where the compiled period's numbers sit in its arrays (:mod:`rr_toolkit.loop._step_kernels`).

Their own module, imported by :mod:`rr_toolkit.loop.compiled_step` (which fills the arrays and
imports no numba) and by the kernels.  (The kernels freeze these constants when they compile:
after an edit here, remove ``rr_toolkit/loop/__pycache__/_step_kernels.*.nb*``.)
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = [
    "ADAPT",
    "ADAPTED",
    "CLIP",
    "GAIN",
    "HEADER",
    "LAW_CODES",
    "RNN_SETTINGS",
    "SETTINGS",
    "STATS",
    "packed",
    "rnn_settings",
    "settings_size",
    "views",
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
#: The public step's kernel's further outcomes (``_step_kernels.period_public``): an input of
#: the wrong length (the checked step names it), and a done period whose command was clipped.
WRONG_INPUT, CLIPPED = 3, 4
#: The compiled loop's solver codes (``_loop_kernels.cycles``' ``kind``): the period kernel's
#: EXACT and BASELINE, and the RNN's own period (``_rnn_step_kernels.rnn_period``).
KIND_CODES = {"exact": 0, "baseline": 1, "rnn": 2}


#: The integer header of a compiled period's packed arrays (:func:`packed`; read by
#: ``_step_kernels.period_public``): the kind's code, n, the chain's rows and width, the length
#: of ``settings``, how many parameters the estimate's joint and frame blocks hold, and whether
#: Ω has angle limits (1: computed from ``floats``' limits each period; 0: its fixed rows).
HEADER = ("kind", "n", "rows", "width", "settings", "joints", "frames", "limits")


def packed(
    kind: int,
    chain: np.ndarray,
    settings: int,
    n: int,
    l: int,  # noqa: E741
) -> tuple[np.ndarray, np.ndarray]:
    """A compiled period's own arrays in two buffers ``(floats, ints)``, so that a call takes two.

    ``floats`` = [the chain array (a copy of ``chain``) | ``settings`` zeros | Ω's fixed rows
    (2, n) | room for the speed and angle limits (4, n: speed lower, upper, angle lower,
    upper) and α], ``ints`` = [:data:`HEADER` | the exact solver's pattern (2, n) zeros | room
    for the estimate's placement index pairs (2 per parameter)]; the hot path
    (:mod:`rr_toolkit.loop.hot_step`) writes the rooms.  The arrays themselves are
    :func:`views` into them.
    """
    rows, width = chain.shape
    floats = np.zeros(rows * width + settings + 6 * n + 1)
    floats[: rows * width] = chain.ravel()
    ints = np.zeros(len(HEADER) + 2 * n + 2 * l, dtype=np.int64)
    ints[: len(HEADER)] = (kind, n, rows, width, settings, 0, 0, 0)
    return floats, ints


def views(
    floats: np.ndarray, ints: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(chain, settings, box, pattern)``: the views into :func:`packed`'s buffers.

    (A pickled or copied period gets its buffers back as arrays of their own: these are made
    again from them; the kernels index every one by its own shape.)
    """
    _, n, rows, width, settings = (int(v) for v in ints[:5])
    at, head = rows * width, len(HEADER)
    return (
        floats[:at].reshape(rows, width),
        floats[at : at + settings],
        floats[at + settings : at + settings + 2 * n].reshape(2, n),
        ints[head : head + 2 * n].reshape(2, n),
    )


def rnn_settings(solver: Any) -> np.ndarray:
    """The RNN's ``rnn`` array of :func:`~rr_toolkit.loop._rnn_step_kernels.rnn_period`.

    Converge use: the cap of one call is the steps its Python solve runs before it first reads
    the clock (a first check period, then one chunk), so that a done period is the Python
    path's whatever its time limit.
    """
    from rr_toolkit.solvers.rnn import _CHUNK_STEPS, INTEGRATORS

    s = solver.settings
    converge = s["mode"] == "converge"
    every = int(s["check_every"])
    if converge:
        steps = min(int(s["max_steps"]), every + every * max(1, _CHUNK_STEPS // every))
        k = float(s["step_s"]) / float(s["epsilon"])
    else:
        steps, h = solver._track_steps()
        k = h / float(s["epsilon"])
    values = {
        "k": k,
        "integrator": INTEGRATORS.index(s["integrator"]),
        "converge": converge,
        "steps": steps,
        "check_every": every,
        "tol": float(s["tol"]),
        "warm_start": bool(s["warm_start"]),
    }
    return np.array([float(values[name]) for name in RNN_SETTINGS])
