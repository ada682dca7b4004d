"""studies/servo_bandwidth.py: rows from the dataclass, both plants agree, the claim table."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("mujoco", reason="pip install 'rr-toolkit[mujoco]'")
from rr_toolkit.studies import servo_bandwidth  # noqa: E402

from rr_toolkit.runner.sweep import columns  # noqa: E402


def test_a_small_grid_writes_rows_and_the_lowest_bandwidths(tmp_path: Path) -> None:
    argv = ["--quick", "--bandwidths-hz", "20", "--duration", "0.7", "--out", str(tmp_path)]
    assert servo_bandwidth.main(argv) == 0
    with open(tmp_path / "servo_bandwidth.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert list(rows[0]) == columns(servo_bandwidth.Row)  # the fields but no-column settings
    assert {r["plant"] for r in rows} == {"dynamic", "mujoco"}
    assert all(r["status"] == "ok" for r in rows)
    conv = {r["plant"]: float(r["convergence_time_s"]) for r in rows}
    # The same run on two engines (tests/loop/test_mujoco_plant.py: 1e-6 rad apart): same cycle.
    assert conv["dynamic"] == conv["mujoco"] and conv["dynamic"] < 0.7
    report = (tmp_path / "servo_bandwidth.md").read_text()
    claim = (
        "| regulation | converges below 1 mm within 0.7 s | computed-torque | dynamic | 0 | 20 |"
    )
    assert claim in report


def test_the_lowest_bandwidth_needs_every_higher_one_to_hold() -> None:
    def row(bw: float, conv: str) -> dict[str, str]:
        cells = {"solver": "exact", "scenario": "regulation", "servo": "computed-torque"}
        cells.update(plant="dynamic", delay_periods="0", status="ok", error_rms_last_half_m="0")
        return {**cells, "bandwidth_hz": str(bw), "convergence_time_s": conv}

    rows = [row(5, "0.9"), row(10, "0.65"), row(20, ""), row(30, "0.6"), row(500, "")]
    rows[-1]["status"] = "error"  # refused (legacy at 500 Hz): measured nothing, left out
    (lowest,) = servo_bandwidth.lowest_bandwidths(rows)
    assert lowest.lowest_bandwidth_hz == "30"  # 10 Hz holds, but 20 Hz never converged
    rows[2]["convergence_time_s"] = "0.61"
    assert servo_bandwidth.lowest_bandwidths(rows)[0].lowest_bandwidth_hz == "10"
    rows[3]["status"] = "diverged"
    assert servo_bandwidth.lowest_bandwidths(rows)[0].lowest_bandwidth_hz == "none"


def test_a_grid_without_exact_still_draws_its_lines(
    tmp_path: Path, recwarn: pytest.WarningsRecorder
) -> None:
    """``--solvers dls osqp`` (no ``exact``): the figure draws those solvers' runs, with a
    legend, instead of empty panels (matplotlib warned "No artists with labels")."""
    pytest.importorskip("matplotlib")
    import matplotlib.pyplot as plt

    def row(solver: str, bandwidth: str) -> dict[str, str]:
        return {
            "solver": solver, "status": "ok", "scenario": "circle", "plant": "dynamic",
            "servo": "computed-torque", "delay_periods": "0", "bandwidth_hz": bandwidth,
            "convergence_time_s": "", "error_rms_last_half_m": "0.005",
        }  # fmt: skip

    rows = [row(s, b) for s in ("dls", "osqp") for b in ("10.0", "30.0")]
    drawn = []
    original = plt.Figure.savefig

    def keep(fig: plt.Figure, *args: Any, **kwargs: Any) -> None:
        drawn.append(sum(len(ax.get_lines()) for ax in fig.axes))
        original(fig, *args, **kwargs)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(plt.Figure, "savefig", keep)
        servo_bandwidth.plot(tmp_path / "servo_bandwidth.csv", rows)
    assert drawn == [4]  # two solvers x two panels
    assert not [w for w in recwarn if "No artists" in str(w.message)]
