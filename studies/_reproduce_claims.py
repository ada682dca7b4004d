"""The chapter's claims of Sect. 2.4, measured on one run of ``studies/reproduce_chapter.py``.

Regulation and circle converge in about 0.5 s, the square's corner error peaks per axis, u
never leaves Ω, u saturates at the start of regulation: each a :class:`ClaimRow` with the
chapter's value, the measured one, the verdict and the rule that decided it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from dataclasses import dataclass

from rr_toolkit.studies._reproduce_run import SATURATION_WINDOW_S, SummaryRow

CHAPTER_CONVERGENCE_S = 0.5
CHAPTER_SQUARE_PEAKS_M = (4e-3, 2e-3, 1.5e-3)


#: "about 0.5 s" is read as 0.25–0.75 s; "peaks about [...]" as each axis within a factor 2.
CONVERGENCE_AGREE_S = (0.25, 0.75)
PEAK_AGREE_FACTOR = 2.0


#: u counts as inside Ω when no component exceeds a bound by more than this [rad/s].
BOX_TOL_RAD_S = 1e-9


@dataclass
class ClaimRow:
    """One chapter claim measured for one solver; ``claim_id`` names the kind of claim."""

    claim_id: str
    claim: str
    scenario: str
    solver: str
    chapter_value: str
    measured_value: str
    verdict: str
    rule: str
    plant: str = "kinematic"


#: The verdicts of a claim that holds: on the chapter's arm it ``agrees`` with the chapter; on
#: another arm the chapter's threshold is only applied to it, and ``meets`` (else ``misses``).
PASSING = ("agrees", "meets")


def _applied(claim: ClaimRow, arm: str) -> ClaimRow:
    """``claim`` as the chapter's (JACO2) threshold applied to ``arm``: no claim about that arm."""
    return dataclasses.replace(
        claim,
        claim=f"{claim.claim} (the chapter's JACO2 threshold)",
        chapter_value=f"{claim.chapter_value} (on the JACO2)",
        verdict="meets" if claim.verdict == "agrees" else "misses",
        rule=f"{claim.rule}; the chapter's JACO2 threshold applied to {arm}",
    )


def claim_rows(row: SummaryRow, applied_to: str | None = None) -> Iterator[ClaimRow]:
    """The chapter's claims that concern this row's scenario, measured on this run.

    Runs on the dynamic plant say so in the claim's text and ``plant`` column, so their
    verdicts are grouped apart from the chapter's kinematic plant.  ``applied_to``: the label
    of the arm and task the run is on when they are not the chapter's (the JACO2's position
    task): the chapter made no claim about that arm, so each claim is its JACO2 threshold
    applied to it, said in the text and values, with the verdict ``meets`` or ``misses``.
    """
    for claim in _claims(row):
        if applied_to is not None:
            claim = _applied(claim, applied_to)
        if row.plant == "kinematic":
            yield claim
        else:
            yield dataclasses.replace(
                claim, claim=f"{claim.claim} [{row.plant} plant]", plant=row.plant
            )


def _claims(row: SummaryRow) -> Iterator[ClaimRow]:
    if row.status == "error":
        return
    lo, hi = CONVERGENCE_AGREE_S
    if row.scenario in ("regulation", "circle"):
        t = row.convergence_time_s
        yield ClaimRow(
            "convergence",
            f"{row.scenario}: error converges in about 0.5 s",
            row.scenario,
            row.solver,
            f"{CHAPTER_CONVERGENCE_S} s",
            "never below 1 mm" if math.isnan(t) else f"{t:.3f} s",
            "agrees" if lo <= t <= hi else "disagrees",
            f"convergence_time_s (||e|| stays < 1 mm) in [{lo}, {hi}] s",
        )
    if row.scenario == "square":
        peaks = (row.peak_e_x_m, row.peak_e_y_m, row.peak_e_z_m)
        ok = all(
            c / PEAK_AGREE_FACTOR <= p <= c * PEAK_AGREE_FACTOR
            for p, c in zip(peaks, CHAPTER_SQUARE_PEAKS_M, strict=True)
        )
        yield ClaimRow(
            "corner_peaks",
            "square: corner error peaks per axis",
            row.scenario,
            row.solver,
            "[4e-3, 2e-3, 1.5e-3] m",
            "[" + ", ".join(f"{p:.2e}" for p in peaks) + "] m",
            "agrees" if ok else "disagrees",
            f"each axis' max |e| after t = 1 s within a factor {PEAK_AGREE_FACTOR} of the "
            "chapter's",
        )
    yield ClaimRow(
        "inside_omega",
        f"{row.scenario}: u never leaves Omega",
        row.scenario,
        row.solver,
        "0 rad/s",
        f"{row.max_box_violation_rad_s:.2e} rad/s",
        "agrees" if row.max_box_violation_rad_s <= BOX_TOL_RAD_S else "disagrees",
        f"max box violation <= {BOX_TOL_RAD_S} rad/s at every cycle",
    )
    if row.scenario == "regulation":
        peak, limit = row.early_max_abs_u_rad_s, row.speed_limit_rad_s
        yield ClaimRow(
            "saturation",
            "regulation: u saturates at the start",
            row.scenario,
            row.solver,
            "|u_i| reaches the limit",
            f"max |u| in first {SATURATION_WINDOW_S} s = {peak:.3f} rad/s (limit {limit:g})",
            "agrees" if peak >= 0.999 * limit else "disagrees",
            f"max |u_i| over t <= {SATURATION_WINDOW_S} s reaches 99.9 % of the speed limit",
        )
