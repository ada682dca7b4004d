"""Recording the QPs (2.10) that a closed-loop run poses, for replay by other solvers.

A :class:`RecordingSolver` wraps the solver a :class:`~rr_toolkit.loop.controller.Controller` calls
once per control period: it stores ``qp.copy()`` every ``every``-th call and delegates the solve
to the inner solver unchanged, so the run is the same run with or without the recorder.
:func:`record_qps` runs a scenario that way and returns the QPs as :class:`RecordedQP` (labelled
with scenario, robot, cycle and time); :func:`save_records` / :func:`load_records` keep them in
one ``.npz`` file (no pickles), so a study records once and its workers load the file.
"""

from __future__ import annotations

import json
import os
import zipfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.core.outputs import atomic_output, check_output_file
from rr_toolkit.loop.controller import Controller
from rr_toolkit.loop.scenarios import Scenario, make_solver
from rr_toolkit.loop.simulator import simulate
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.result import SolveResult

__all__ = ["RecordedQP", "RecordingSolver", "load_records", "record_qps", "save_records"]

#: Format tag stored in the ``.npz`` (bumped if the layout changes).
FORMAT = "rr-toolkit-recorded-qps/1"


@dataclass
class RecordedQP:
    """One QP posed by the controller in a closed-loop run.

    Attributes:
        scenario: the scenario's name.
        robot: the robot's name.
        cycle: control cycle index k (0-based) at which the QP was posed.
        t_s: time of that cycle, ``k · dt_s`` [s].
        qp: the QP (a deep copy; W = ``None`` means the chapter's W = I).
    """

    scenario: str
    robot: str
    cycle: int
    t_s: float
    qp: VelocityQP

    @property
    def name(self) -> str:
        """A unique, file-name-safe label: ``SCENARIO-ROBOT-CYCLE`` (cycle zero-padded)."""
        return f"{_safe(self.scenario)}-{_safe(self.robot)}-{self.cycle:06d}"


def _safe(text: str) -> str:
    return "".join(c if c.isalnum() or c in "_." else "_" for c in text)


class RecordingSolver:
    """A proxy solver: stores ``qp.copy()`` on every ``every``-th call, then delegates.

    Attributes:
        inner: the solver doing the work (its results are returned unchanged).
        every: recording period in calls (1 = every control period).
        records: ``(call index, QP)`` pairs recorded so far.
    """

    def __init__(self, inner: Any, every: int = 1) -> None:
        if isinstance(every, bool) or not (isinstance(every, int) and every >= 1):
            raise InvalidInputError(f"every must be an integer >= 1, got {every!r}")
        self.inner = inner
        self.every = every
        self.records: list[tuple[int, VelocityQP]] = []
        self.calls = 0

    @property
    def name(self) -> str:
        """The inner solver's name."""
        return str(getattr(self.inner, "name", type(self.inner).__name__))

    @property
    def continuous(self) -> bool:
        """The inner solver's ``continuous`` flag (the controller reads it)."""
        return bool(getattr(self.inner, "continuous", False))

    @property
    def settings(self) -> dict[str, Any]:
        """The inner solver's settings."""
        return dict(getattr(self.inner, "settings", {}))

    def settings_label(self) -> str:
        """The inner solver's settings label."""
        label = getattr(self.inner, "settings_label", None)
        return label() if callable(label) else ""

    def solve(self, qp: VelocityQP, warm_start: SolveResult | None = None) -> SolveResult:
        """Record ``qp`` if this call is due, then return the inner solver's result."""
        if self.calls % self.every == 0:
            self.records.append((self.calls, qp.copy()))
        self.calls += 1
        return self.inner.solve(qp, warm_start)

    def reset(self) -> None:
        """Reset the inner solver (the records and the call count are kept)."""
        self.inner.reset()


def record_qps(
    scenario: Scenario,
    every: int = 1,
    solver: str = "exact",
    settings: dict[str, Any] | None = None,
    progress: Callable[[int], None] | None = None,
) -> list[RecordedQP]:
    """Run ``scenario`` closed loop with ``solver`` and return every ``every``-th QP it posed.

    The run is :func:`~rr_toolkit.loop.scenarios.run_scenario`'s (same robot, trajectory, â(0),
    controller and simulation settings); the recorder only copies QPs.  The QP of cycle k is the
    one the controller built from θ(k dt), x(k dt), x_d(k dt) and â at that time.
    ``progress`` is called now and then with the cycles done (see :func:`simulate`).
    """
    robot = scenario.check()
    theta0 = scenario.initial_theta(robot)
    trajectory = scenario.build_task_trajectory(robot, theta0)
    recorder = RecordingSolver(make_solver(scenario, solver, settings), every)
    a0 = scenario.parameter_values(robot, scenario.a_hat0, "a_hat0")
    config = scenario.controller_config(robot)
    controller = Controller(robot, recorder, config, a0)  # type: ignore[arg-type]
    simulate(controller, trajectory, theta0, scenario.simulation_config(), progress)
    dt = scenario.dt_s
    return [
        RecordedQP(scenario.name, scenario.robot_name, cycle, cycle * dt, qp)
        for cycle, qp in recorder.records
    ]


# ------------------------------------------------------------------------------- files
def save_records(path: str | Path, records: Sequence[RecordedQP]) -> Path:
    """Write ``records`` to one ``.npz`` (grouped by problem size; no pickled objects).

    Layout: ``meta`` (a JSON string: format tag and one entry per group with its scenario/
    robot labels), and per group g the stacked arrays ``g{g}_J`` (N, m, n), ``g{g}_b`` (N, m),
    ``g{g}_lb``/``g{g}_ub`` (N, n), ``g{g}_cycle`` (N,), ``g{g}_t_s`` (N,) and, if any QP of the
    group has weights, ``g{g}_W`` (N, n, n).  Record order is kept within a group, and groups
    are consecutive runs of records with the same scenario, robot and size.  The file is
    written by :func:`rr_toolkit.core.outputs.atomic_output` (links followed, the umask kept).
    """
    check_output_file(path, what="recorded-QP file")
    groups: list[list[RecordedQP]] = []
    for record in records:
        last = groups[-1][-1] if groups else None
        if (
            last is not None
            and (last.scenario, last.robot) == (record.scenario, record.robot)
            and (last.qp.m, last.qp.n) == (record.qp.m, record.qp.n)
        ):
            groups[-1].append(record)
        else:
            groups.append([record])
    arrays: dict[str, np.ndarray] = {}
    meta: dict[str, Any] = {"format": FORMAT, "groups": []}
    for g, group in enumerate(groups):
        meta["groups"].append({"scenario": group[0].scenario, "robot": group[0].robot})
        arrays[f"g{g}_J"] = np.stack([r.qp.J for r in group])
        arrays[f"g{g}_b"] = np.stack([r.qp.b for r in group])
        arrays[f"g{g}_lb"] = np.stack([r.qp.lb for r in group])
        arrays[f"g{g}_ub"] = np.stack([r.qp.ub for r in group])
        arrays[f"g{g}_cycle"] = np.array([r.cycle for r in group], dtype=np.int64)
        arrays[f"g{g}_t_s"] = np.array([r.t_s for r in group], dtype=float)
        if any(r.qp.W is not None for r in group):
            arrays[f"g{g}_W"] = np.stack([r.qp.P for r in group])
    arrays["meta"] = np.array(json.dumps(meta))
    with atomic_output(path, binary=True, what="recorded-QP file") as handle:
        np.savez_compressed(handle, **arrays)  # type: ignore[arg-type]
    return Path(os.path.realpath(path))


def load_records(path: str | Path) -> list[RecordedQP]:
    """The records :func:`save_records` wrote, in the same order.

    Raises:
        InvalidInputError: the file is missing, is not an ``.npz`` of this format, or is
            damaged (a missing array, an unreadable archive).
    """
    path = Path(path)
    if not path.is_file():
        raise InvalidInputError(f"recorded-QP file not found: {path}")
    try:
        data = np.load(path, allow_pickle=False)
        if not hasattr(data, "files"):  # a bare .npy array
            raise InvalidInputError(f"{path} is not a recorded-QP file (an .npy array)")
        with data:
            if "meta" not in data.files:
                raise InvalidInputError(f"{path} is not a recorded-QP file (no 'meta' entry)")
            return _read_records(path, data)
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
        if isinstance(exc, InvalidInputError):
            raise
        raise InvalidInputError(
            f"{path} is not a readable recorded-QP file ({type(exc).__name__}: {exc})"
        ) from None


def _read_records(path: Path, data: Any) -> list[RecordedQP]:
    meta = json.loads(str(data["meta"]))
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        found = meta.get("format") if isinstance(meta, dict) else meta
        raise InvalidInputError(
            f"{path} is not a recorded-QP file of format {FORMAT!r} (found {found!r})"
        )
    out: list[RecordedQP] = []
    for g, labels in enumerate(meta["groups"]):
        J, b = data[f"g{g}_J"], data[f"g{g}_b"]
        lb, ub = data[f"g{g}_lb"], data[f"g{g}_ub"]
        cycles, times = data[f"g{g}_cycle"], data[f"g{g}_t_s"]
        W = data[f"g{g}_W"] if f"g{g}_W" in data.files else None
        for i in range(J.shape[0]):
            weights = None if W is None else W[i]
            if weights is not None and np.array_equal(weights, np.eye(weights.shape[0])):
                weights = None
            qp = VelocityQP.trusted(J[i].copy(), b[i].copy(), lb[i].copy(), ub[i].copy(), weights)
            out.append(
                RecordedQP(labels["scenario"], labels["robot"], int(cycles[i]), float(times[i]), qp)
            )
    return out
